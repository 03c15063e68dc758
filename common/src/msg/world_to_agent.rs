//! World to agent: each robot's sensor reading (its brief is [`crate::brief::RobotBrief`]).

use super::{MAX_PROXIMITY_DISCS, MAX_SENSED_OBSTACLES, PROTOCOL_VERSION};
use crate::Vec2;
use iceoryx2::prelude::ZeroCopySend;
// Pod: plain bytes with no padding (checked when compiled), so that a bridge to another
// host can carry the very bytes iceoryx2 does.
use bytemuck::{Pod, Zeroable};

/// A disc as a robot's sensors see it: an obstacle (range sensor) or any robot,
/// obstacle or target disc (proximity sensor).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct SensedDisc {
    /// Vector from the robot's sensor point to the disc's centre, world axes (m).
    pub offset: [f64; 2],
    /// The disc's radius (m): `r_ob` of an obstacle, `r_j` of a robot, `r_0` of the target.
    pub radius: f64,
}

/// What robot `robot`'s onboard sensors give at step `step`, and nothing else: no
/// absolute positions, no velocities, no identities of the discs around it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct SensorReading {
    pub version: u32,
    /// Robot number, 1-based ([`crate::RobotId::get`]; [`SensorReading::robot_id`] reads it).
    pub robot: u32,
    /// Step index `k` this reading belongs to; the command must answer it.
    pub step: u64,
    /// Simulated time `t_k` (s) the reading was sampled at.
    pub time: f64,
    /// Simulated time the reading reached the agent (s), its receipt stamp: `time`, later
    /// by a link's delay. An agent answering at once (lockstep) answers at this time.
    pub sent_time: f64,
    /// Wall clock when the world published this reading (ns since the Unix epoch; 0 when
    /// not stamped, as in-process). No law reads it; in real time the agent's clock does
    /// (`sent_time` plus the wall time since, scaled by the clock's speed).
    pub published_ns: u64,
    /// Own heading `theta_i` from the compass (rad, unwrapped).
    pub heading: f64,
    /// Own velocity `(v_i, omega_i)` over the last step as the wheel encoders count it
    /// (m/s, rad/s): the true one, but for the scale error of the wheels (`[actuation]`).
    pub odometry: [f64; 2],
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
    /// Number of valid entries in `proximity`.
    pub proximity_count: u8,
    /// 1 if more discs were within proximity range than `proximity` holds (only the
    /// nearest are given; validation makes this impossible without a collision).
    pub proximity_overflow: u8,
    pub reserved: [u8; 3],
    /// Obstacles whose centres are within sensing range.
    pub obstacles: [SensedDisc; MAX_SENSED_OBSTACLES],
    /// Proximity sensor: every robot, obstacle or target disc whose clearance to this
    /// robot's disc is within the scenario's `safety.proximity_range`, nearest surface
    /// first, all round and never missed (its vectors carry the sensing noise).
    pub proximity: [SensedDisc; MAX_PROXIMITY_DISCS],
}

impl SensorReading {
    /// The robot it is for, if a robot's (not 0).
    pub fn robot_id(&self) -> Option<crate::RobotId> {
        crate::RobotId::new(self.robot)
    }

    /// An empty reading for `robot` at `step`.
    pub fn empty(robot: u32, step: u64, time: f64, heading: f64) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            robot,
            step,
            time,
            sent_time: time,
            published_ns: 0,
            heading,
            odometry: [0.0; 2],
            target: [0.0; 2],
            neighbour: [0.0; 2],
            target_visible: 0,
            neighbour_visible: 0,
            obstacle_count: 0,
            proximity_count: 0,
            proximity_overflow: 0,
            reserved: [0; 3],
            obstacles: [SensedDisc::default(); MAX_SENSED_OBSTACLES],
            proximity: [SensedDisc::default(); MAX_PROXIMITY_DISCS],
        }
    }

    /// Makes this a reading of `robot` at `step` with nothing sensed yet, without
    /// clearing the disc arrays (entries past the counts are not part of a reading): the
    /// world refills one reading per robot every step.
    pub fn reset(&mut self, robot: u32, step: u64, time: f64, heading: f64) {
        self.version = PROTOCOL_VERSION;
        self.robot = robot;
        self.step = step;
        self.time = time;
        self.sent_time = time;
        self.published_ns = 0;
        self.heading = heading;
        self.odometry = [0.0; 2];
        self.target = [0.0; 2];
        self.neighbour = [0.0; 2];
        self.target_visible = 0;
        self.neighbour_visible = 0;
        self.obstacle_count = 0;
        self.proximity_count = 0;
        self.proximity_overflow = 0;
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
    pub fn sensed_obstacles(&self) -> &[SensedDisc] {
        &self.obstacles[..(self.obstacle_count as usize).min(MAX_SENSED_OBSTACLES)]
    }

    /// The discs the proximity sensor reports.
    pub fn proximity_discs(&self) -> &[SensedDisc] {
        &self.proximity[..(self.proximity_count as usize).min(MAX_PROXIMITY_DISCS)]
    }

    /// Whether every number the agent uses is finite (a NaN taken in would stay in its
    /// observer and dead reckoning for good).
    pub fn is_finite(&self) -> bool {
        let discs = || self.sensed_obstacles().iter().chain(self.proximity_discs());
        let vectors = [self.target, self.neighbour].into_iter().chain(discs().map(|o| o.offset));
        self.time.is_finite() && self.heading.is_finite() && discs().all(|o| o.radius.is_finite()) && vectors.flatten().all(f64::is_finite)
    }
}
