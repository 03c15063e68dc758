//! World to agent: the run announcement and each robot's sensor reading.

use super::{MAX_SENSED_OBSTACLES, PROTOCOL_VERSION};
use crate::Vec2;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// One obstacle as a robot's range sensor sees it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
pub struct SensedObstacle {
    /// Vector from the robot's sensor point to the obstacle's centre, world axes (m).
    pub offset: [f64; 2],
    /// Obstacle radius `r_ob` (m).
    pub radius: f64,
}

/// What robot `robot`'s onboard sensors give at step `step`, and nothing else: no
/// absolute positions, no velocities.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct SensorReading {
    pub version: u32,
    /// Robot number, 1-based.
    pub robot: u32,
    /// Step index `k` this reading belongs to; the command must answer it.
    pub step: u64,
    /// Simulated time `t_k` (s).
    pub time: f64,
    /// Own heading `theta_i` from the compass (rad, unwrapped).
    pub heading: f64,
    /// Vector from the sensor point to the target, world axes (m): `p0 - p_si`.
    pub target: [f64; 2],
    /// Vector from the sensor point to the next neighbour's sensor point (m).
    pub neighbour: [f64; 2],
    /// 1 if the target is within sensing range (`target` is meaningful).
    pub target_visible: u8,
    /// 1 if the next neighbour is within sensing range (`neighbour` is meaningful).
    pub neighbour_visible: u8,
    /// Number of valid entries in `obstacles`.
    pub obstacle_count: u8,
    pub reserved: [u8; 5],
    /// Obstacles whose centres are within sensing range.
    pub obstacles: [SensedObstacle; MAX_SENSED_OBSTACLES],
}

impl SensorReading {
    /// An empty reading for `robot` at `step`.
    pub fn empty(robot: u32, step: u64, time: f64, heading: f64) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            robot,
            step,
            time,
            heading,
            target: [0.0; 2],
            neighbour: [0.0; 2],
            target_visible: 0,
            neighbour_visible: 0,
            obstacle_count: 0,
            reserved: [0; 5],
            obstacles: [SensedObstacle::default(); MAX_SENSED_OBSTACLES],
        }
    }

    /// The sensed vector to the target, if visible.
    pub fn target_vector(&self) -> Option<Vec2> {
        (self.target_visible != 0).then(|| Vec2::from(self.target))
    }

    /// The sensed vector to the next neighbour, if visible.
    pub fn neighbour_vector(&self) -> Option<Vec2> {
        (self.neighbour_visible != 0).then(|| Vec2::from(self.neighbour))
    }

    /// The sensed obstacles.
    pub fn sensed_obstacles(&self) -> &[SensedObstacle] {
        &self.obstacles[..(self.obstacle_count as usize).min(MAX_SENSED_OBSTACLES)]
    }

    /// Whether every number the agent uses is finite (a NaN taken in would stay in its
    /// observer and dead reckoning for good).
    pub fn is_finite(&self) -> bool {
        let vectors = [self.target, self.neighbour].into_iter().chain(self.sensed_obstacles().iter().map(|o| o.offset));
        self.time.is_finite()
            && self.heading.is_finite()
            && self.sensed_obstacles().iter().all(|o| o.radius.is_finite())
            && vectors.flatten().all(f64::is_finite)
    }
}

/// Sent once per run (and kept as history for late joiners): what an agent needs besides
/// its robot id. The scenario travels as its TOML text, validated again on arrival.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunAnnouncement {
    pub version: u32,
    pub run: String,
    /// Identifies this execution of the run (the first world's start time in ns, kept
    /// by a world resumed from its snapshot): a restarted monitor resumes a checkpoint
    /// only of the same execution.
    pub epoch: u64,
    /// Steps between the world's snapshots (0: none): a world restarted after a kill
    /// resumes from the latest multiple.
    pub snapshot_every: u64,
    pub scenario_toml: String,
}
