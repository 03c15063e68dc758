//! The paper's equations as plain functions, one per equation where that reads well.
//!
//! Equation numbers refer to `shared/paper/enclosing-control-paper.txt`; the errata and
//! conventions applied are those of `shared/PAPER-NOTES.md`.

pub mod barrier;
pub mod control;
pub mod funnel;
pub mod geometry;
pub mod motors;
pub mod observer;
pub mod potential;
pub mod sampled;

pub use barrier::BarrierBounds;
pub use funnel::{ExpFunnel, PrecisionFunnel};
pub use geometry::Direction;
pub use potential::ObstaclePotential;
