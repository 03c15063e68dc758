//! A run in the tools robotics people use: the same Foxglove channels written to an MCAP
//! file after the run ([`export`]) or served live over Foxglove's WebSocket protocol while
//! it goes ([`live`]).
//!
//! Channels, each message stamped with its simulated time:
//! - `/scene` (`foxglove.SceneUpdate`, protobuf): robots, target, obstacles, ranges, links;
//! - `/robot/<I>/state` (`enclose.RobotState`, JSON with a JSON schema): every signal of
//!   robot I (errors, funnel bounds, margins of (6), (11), (14), (18), inputs, status);
//! - `/events` (`foxglove.Log`): world restarts, outages, faults of the chaos schedule,
//!   dropped messages.

pub mod channels;
pub mod export;
pub mod live;
pub mod scene;
pub mod signals;
