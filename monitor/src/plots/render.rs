//! Rendering of the figures (placeholder until the plotting work lands).

use super::PlotData;
use std::path::{Path, PathBuf};

/// Writes every figure into `dir`; returns the files written.
pub fn render_all(_dir: &Path, _data: &PlotData) -> anyhow::Result<Vec<PathBuf>> {
    Ok(Vec::new())
}
