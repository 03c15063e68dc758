//! The ground truth of an enclose run: the [`scenario`] (every pose, motion, obstacle and
//! robot), the motions of the target and obstacles ([`motion`]), and what the world
//! tells the monitor ([`world_to_monitor`]). The world and the monitor depend on this
//! crate; an agent never does, so its code cannot even name these types. What an agent
//! is told is a [`enclose_common::brief::RobotBrief`], made here by
//! [`scenario::Scenario::brief`].

pub mod link;
pub mod motion;
pub mod scenario;
pub mod world_to_monitor;

pub use enclose_common::Vec2;
