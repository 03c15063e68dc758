//! The world process: owns ground truth, integrates the kinematics (1), moves target and
//! obstacles, and runs the lockstep loop over a [`lockstep::Link`]: iceoryx2
//! ([`transport`]) or in-process ([`inprocess`]).

pub mod fingerprint;
pub mod inprocess;
pub mod lockstep;
pub mod sim;
pub mod snapshot;
pub mod transport;

pub use sim::World;
