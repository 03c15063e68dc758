//! What every process of enclose shares, and what an agent may know: the paper's
//! mathematics ([`math`]), the safety layer ([`safety`]), a robot's own parameters
//! ([`brief`]), and the messages between the world and the agents ([`msg`]).
//!
//! The ground truth (the scenario, the frames the monitor checks) lives in `enclose-truth`
//! and the iceoryx2 glue in `enclose-bus`: an agent depends on neither the former nor
//! anything here that names a pose of another robot. [`msg`] only defines payloads (the
//! hot-path ones derive iceoryx2's `ZeroCopySend`); nothing here opens a service.

// `!(x > 0.0)` is how this numerical code rejects NaN along with the failing values, on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod actuation;
pub mod brief;
pub mod cli;
pub mod clock;
pub mod drops;
pub mod files;
pub mod kinematics;
pub mod logging;
pub mod math;
pub mod msg;
pub mod robot;
pub mod safety;
pub mod say;
pub mod sensing;
pub mod spatial;
pub mod timing;

/// 2-vector on the world's axes (metres, or metres per second).
pub type Vec2 = nalgebra::Vector2<f64>;

pub use robot::{ByRobot, RobotId};
