//! The paper's Figures 2-4 from a run, as SVG (and PNG where text renders); for a
//! real-time run also its latency histogram; and the figure of a sweep of runs.

mod data;
mod render;
pub mod sweep;

pub use data::{LatencyPlot, PlotData};
pub use render::{render_all, render_sweep};
