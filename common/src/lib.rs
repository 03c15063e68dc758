//! Shared core of enclose: the paper's mathematics, the scenario model with its
//! validation, and the message types exchanged by the world, agent and monitor processes.
//!
//! Nothing in [`math`] or [`scenario`] touches IPC; [`msg`] only defines the payloads.

pub mod cli;
pub mod drops;
pub mod ipc;
pub mod kinematics;
pub mod logging;
pub mod math;
pub mod motion;
pub mod msg;
pub mod safety;
pub mod scenario;
pub mod spatial;
pub mod watch;

/// 2-vector on the world's axes (metres, or metres per second).
pub type Vec2 = nalgebra::Vector2<f64>;
