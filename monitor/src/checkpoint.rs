//! The monitor's checkpoint (`monitor-state.bin`): what it has folded into the summary so
//! far, so that a monitor restarted after a kill resumes the same run's summary instead
//! of starting over. Written atomically (temporary file, then rename).

use crate::summary::SummaryBuilder;
use enclose_common::msg::codec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of the checkpoint in the run directory.
pub const FILE: &str = "monitor-state.bin";

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Checkpoint {
    run: String,
    scenario_toml: String,
    summary: SummaryBuilder,
}

fn path(dir: &Path) -> PathBuf {
    dir.join(FILE)
}

/// Saves the summary state of run `run`.
pub fn save(dir: &Path, run: &str, scenario_toml: &str, summary: &SummaryBuilder) -> std::io::Result<()> {
    let c = Checkpoint { run: run.to_string(), scenario_toml: scenario_toml.to_string(), summary: summary.clone() };
    let bytes = codec::encode("monitor checkpoint", &c).map_err(std::io::Error::other)?;
    let tmp = dir.join(format!("{FILE}.tmp"));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(tmp, path(dir))
}

/// The saved state, if `dir` holds a checkpoint of this very run and scenario (of `n`
/// robots) that is whole.
pub fn load(dir: &Path, run: &str, scenario_toml: &str, n: usize) -> Option<SummaryBuilder> {
    let bytes = std::fs::read(path(dir)).ok()?;
    match codec::decode::<Checkpoint>("monitor checkpoint", &bytes) {
        Ok(c) if c.run == run && c.scenario_toml == scenario_toml && c.summary.is_consistent(n) => Some(c.summary),
        Ok(c) if c.run == run && c.scenario_toml == scenario_toml => {
            tracing::warn!("ignoring {}: its state does not fit a run of {n} robots", path(dir).display());
            None
        }
        Ok(_) => None,
        Err(e) => {
            tracing::warn!("ignoring {}: {e}", path(dir).display());
            None
        }
    }
}
