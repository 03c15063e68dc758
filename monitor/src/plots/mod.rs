//! The paper's Figures 2-4 from a run, as SVG (and PNG where text renders).

mod data;
mod render;

pub use data::PlotData;
pub use render::render_all;
