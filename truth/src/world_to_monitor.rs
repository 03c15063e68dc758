//! World to monitor: the run's announcement (the whole scenario), one ground-truth frame
//! per step, and the end-of-run report.

use enclose_common::msg::agent_to_world::Diagnostics;
use enclose_common::msg::MAX_SENSED_OBSTACLES;
use enclose_common::RobotId;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Sent once per run to the monitor (and kept as history for a monitor that joins late or
/// is restarted), on a topic only the world and the monitor can name: the whole scenario.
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
    /// The scenario as TOML, validated again on arrival.
    pub scenario_toml: String,
}

/// [`RobotTruth::fallback`]: the robot was stopped for want of a valid command.
pub const FALLBACK_STOP: u32 = 1;
/// [`RobotTruth::fallback`]: the robot kept its last inputs (`--fallback hold`) past the
/// certificate of the command that gave them: nothing vouches for its safety then.
pub const FALLBACK_HOLD: u32 = 2;

/// Ground truth of one obstacle.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
pub struct ObstacleTruth {
    pub position: [f64; 2],
    pub radius: f64,
}

/// Per-frame header (the iceoryx2 user header of a frame).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
pub struct FrameHeader {
    pub version: u32,
    pub robot_count: u32,
    /// Step `k`.
    pub step: u64,
    /// `t_k` (s).
    pub time: f64,
    /// Target position `p0(t_k)` (m).
    pub target: [f64; 2],
    pub obstacle_count: u32,
    /// How often the world of this run was restarted from a snapshot before sending
    /// this frame: a frame of a higher incarnation may go back in steps, one of a lower
    /// incarnation comes from a world that was replaced.
    pub incarnation: u32,
    pub obstacles: [ObstacleTruth; MAX_SENSED_OBSTACLES],
}

/// Ground truth of one robot at step `k`: its pose and the command applied over
/// `[t_k, t_k+1)`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
pub struct RobotTruth {
    /// `[x, y, theta]` of (1) at `t_k`.
    pub pose: [f64; 3],
    /// Applied `v` (m/s) and `omega` (rad/s).
    pub v: f64,
    pub omega: f64,
    /// Non-zero if the world applied its fallback because no valid command was in force:
    /// [`FALLBACK_STOP`], or [`FALLBACK_HOLD`] (`--fallback hold`: the last inputs kept,
    /// uncertified).
    pub fallback: u32,
    pub reserved: u32,
    /// What the agent reported with its command (zeroed under fallback).
    #[serde(with = "diag_serde")]
    pub diagnostics: Diagnostics,
}

/// A frame as a plain value (what the monitor consumes; the IPC form is header + slice).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub header: FrameHeader,
    pub robots: Vec<RobotTruth>,
}

impl Frame {
    pub fn obstacles(&self) -> &[ObstacleTruth] {
        &self.header.obstacles[..(self.header.obstacle_count as usize).min(MAX_SENSED_OBSTACLES)]
    }

    /// Whether every quantity the monitor checks is a finite number (a frame that is not
    /// cannot come from an integrator that refuses NaN commands, and would pass every
    /// `margin < 0` test unseen).
    pub fn is_finite(&self) -> bool {
        let h = &self.header;
        let header = h.time.is_finite()
            && h.target.iter().all(|x| x.is_finite())
            && self.obstacles().iter().all(|o| o.radius.is_finite() && o.position.iter().all(|x| x.is_finite()));
        header && self.robots.iter().all(|r| r.pose.iter().chain([&r.v, &r.omega]).all(|x| x.is_finite()))
    }
}

/// One stretch of steps in which the world stopped a robot for want of a valid command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outage {
    pub robot: RobotId,
    pub first_step: u64,
    pub last_step: u64,
    /// Why: "timeout", "invalid", ...
    pub reason: String,
}

/// Sent once by the world at the end of the run (bincode via
/// [`enclose_common::msg::codec`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    pub steps: u64,
    /// Hash of the full ground-truth trajectory (blake3 over every frame's state, hex).
    pub fingerprint: String,
    pub mode: String,
    pub wall_seconds: f64,
    /// Robot-steps in which the safe fallback was applied.
    pub fallback_steps: u64,
    pub outages: Vec<Outage>,
    /// Messages dropped by the world, by kind (wrong version, stale step, NaN, ...).
    pub dropped: Vec<(String, u64)>,
    /// Frames the world could not deliver because no monitor was connected.
    pub unmonitored_frames: u64,
    /// Steps the run was resumed from, one per world restart (empty: never restarted).
    pub resumed_from: Vec<u64>,
    /// Why the world stopped the run early because it went numerically wild (a robot,
    /// a step, a quantity), if it did.
    pub aborted: Option<String>,
    /// What a real-time run measured (none in lockstep).
    pub timing: Option<RealtimeTiming>,
    /// The link faults applied (`--link`), if any.
    pub link: Option<crate::link::LinkReport>,
}

/// p50, p99 and the largest of a set of durations (ms).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    pub count: u64,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

/// One robot's timing in a real-time run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotTiming {
    pub robot: u32,
    /// Commands the world applied (each answering a newer reading than the last).
    pub commands_applied: u64,
    /// Sensor-to-actuation latency in simulated ms: the reading's sampling step to the
    /// step its command took effect.
    pub latency_ms: Quantiles,
    /// The same in wall ms: the reading's publish to the command's application.
    pub latency_wall_ms: Quantiles,
    /// Control periods that ended with no fresh command applied in them.
    pub deadline_misses: u64,
    /// Control periods of the run (the first one, before any command, not counted).
    pub periods: u64,
    /// Commands that came after a newer one of the same robot (dropped as stale).
    pub stale_commands: u64,
    /// Simulated time the robot's first command took effect (s); until then it stood
    /// still (not a fallback).
    pub first_command_s: Option<f64>,
}

/// What a real-time run measured: per robot, its latency and deadline misses; the
/// world's lateness at its control instants; the latency distribution for the plot.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RealtimeTiming {
    /// `--clock realtime,speed=X`: the X.
    pub speed: f64,
    /// The agents' control period (simulated s).
    pub control_period: f64,
    /// When the agents answered: on their timers or on each reading (summaries written
    /// before there was a choice: timer).
    #[serde(default)]
    pub answer: enclose_common::clock::Answer,
    /// Control periods without a fresh command after which the world applies its
    /// fallback to a robot (its motor watchdog).
    pub watchdog_periods: u64,
    /// The world's tick jitter: how late (wall ms) it sensed at each control instant
    /// against the wall-clock schedule.
    pub tick_lateness_ms: Quantiles,
    /// Every robot's latency together (simulated ms).
    pub latency_ms: Quantiles,
    /// Every robot's latency together in wall ms: a reading's publish to its command's
    /// application (absent in summaries written before it was recorded).
    #[serde(default)]
    pub latency_wall_ms: Quantiles,
    pub robots: Vec<RobotTiming>,
    /// Latency histogram of all robots (simulated ms): `(upper bound of the bin, count)`.
    pub latency_histogram: Vec<(f64, u64)>,
}

mod diag_serde {
    use super::Diagnostics;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    struct D(f64, f64, f64, f64, [f64; 2], f64, u32, u64, f64, f64);

    pub fn serialize<S: Serializer>(d: &Diagnostics, s: S) -> Result<S::Ok, S::Error> {
        D(d.e_rho, d.e_alpha, d.eta_rho, d.eta_alpha, d.vhat, d.obstacle_margin, d.status, d.compute_ns, d.safety_change, d.track_nis).serialize(s)
    }

    pub fn deserialize<'de, De: Deserializer<'de>>(de: De) -> Result<Diagnostics, De::Error> {
        let D(e_rho, e_alpha, eta_rho, eta_alpha, vhat, obstacle_margin, status, compute_ns, safety_change, track_nis) = D::deserialize(de)?;
        Ok(Diagnostics { e_rho, e_alpha, eta_rho, eta_alpha, vhat, obstacle_margin, status, reserved: 0, compute_ns, safety_change, track_nis })
    }
}
