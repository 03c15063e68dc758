//! Messages between the world and the agents, grouped by direction (world to agent,
//! agent to world); world to monitor is ground truth and lives in `enclose-truth`.
//!
//! Hot-path payloads are fixed-size `#[repr(C)]` [`ZeroCopySend`] types sent every step;
//! variable data (a robot's brief, the scenario, the end-of-run report) goes through
//! [`codec`].
//!
//! [`ZeroCopySend`]: iceoryx2::prelude::ZeroCopySend

pub mod agent_to_world;
pub mod codec;
pub mod host_to_world;
pub mod world_to_agent;

/// Version of the message layouts below (and of the services they travel on: 5 gives
/// each robot its own command service, 8 puts the target's disc in the proximity reading,
/// 9 tells the brief the obstacles' speed bound and lets a command ask for the hard brake,
/// 10 tells it how often the proximity sensor misses a disc, 11 stamps a host's heartbeat
/// and answers it, for the hosts' clocks);
/// a receiver drops any other version.
pub const PROTOCOL_VERSION: u32 = 11;

/// Most obstacles one sensor reading (and one frame) can carry.
pub const MAX_SENSED_OBSTACLES: usize = 16;

/// Most discs (robots, obstacles and the target) one proximity reading can carry; validation keeps
/// every scenario's densest possible reading within it
/// (`enclose_truth::scenario::proximity_capacity_needed`).
pub const MAX_PROXIMITY_DISCS: usize = 64;
