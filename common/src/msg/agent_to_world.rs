//! Agent to world: the command answering one sensor reading, with the agent's own
//! diagnostics (forwarded to the monitor by the world).

use iceoryx2::prelude::ZeroCopySend;
// Pod: plain bytes with no padding (checked when compiled), so that a bridge to another
// host can carry the very bytes iceoryx2 does.
use bytemuck::{Pod, Zeroable};

/// Status bits of [`Diagnostics::status`].
pub mod status {
    /// The sensed distance violates (6): the distance barrier was not evaluated.
    pub const DISTANCE_OUTSIDE: u32 = 1 << 0;
    /// The sensed angle error is outside the precision funnel (14).
    pub const ANGLE_OUTSIDE_FUNNEL: u32 = 1 << 1;
    /// The sensed included angle violates (11).
    pub const ANGLE_OUTSIDE_HARD: u32 = 1 << 2;
    /// The sensed orbit-to-obstacle distance violates (18).
    pub const OBSTACLE_INSIDE: u32 = 1 << 3;
    /// The target is out of sensing range.
    pub const TARGET_LOST: u32 = 1 << 4;
    /// The next neighbour is out of sensing range.
    pub const NEIGHBOUR_LOST: u32 = 1 << 5;
    /// A bounded fallback law replaced (26)/(27) this step.
    pub const FALLBACK: u32 = 1 << 6;
    /// The sampled-data guard shortened a command that would have crossed (or nearly
    /// crossed) a barrier's boundary within one step.
    pub const GUARDED: u32 = 1 << 7;
    /// The safety filter changed the command to keep clear of a disc it senses (or of
    /// what may lie beyond its proximity range).
    pub const SAFETY_AVOIDED: u32 = 1 << 8;
    /// No command kept clear of every sensed disc: the safety filter braked.
    pub const SAFETY_BRAKED: u32 = 1 << 9;
    /// The safety filter brought the command within the robot's input limits.
    pub const SAFETY_LIMITED: u32 = 1 << 10;
    /// The proximity reading held more discs than it can carry (see
    /// `SensorReading::proximity_overflow`).
    pub const PROXIMITY_OVERFLOW: u32 = 1 << 11;
    /// The reading would be older than `[safety] max_age` when its command starts: the
    /// filter certified the command at that age, with no extension (set with
    /// `SAFETY_BRAKED` when it braked, or when the age was beyond what any command can
    /// be certified at).
    pub const SAFETY_STALE: u32 = 1 << 12;
    /// The filter's first solve found nothing and its search of the whole command set
    /// found the command (set with `SAFETY_AVOIDED`).
    pub const SAFETY_SEARCHED: u32 = 1 << 13;
    /// The target's track took a measurement this step (`Diagnostics::track_nis` holds
    /// its normalised innovation squared).
    pub const TRACKED: u32 = 1 << 14;
    /// Set by the world, not an agent, in a frame's diagnostics: no command of the
    /// agent's was in force at this step (it awaited its first, or the world applied its
    /// fallback), so the rest of the diagnostics say nothing (no estimate `vhat`).
    pub const NO_COMMAND: u32 = 1 << 15;
    /// Any bit by which the safety filter changed the command.
    pub const SAFETY_CHANGED: u32 = SAFETY_AVOIDED | SAFETY_BRAKED | SAFETY_LIMITED;
}

/// The agent's view of its own constraints at one step.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct Diagnostics {
    /// `e_rho` (7) from the sensed distance (m).
    pub e_rho: f64,
    /// `e_alpha` (12) from the sensed bearings (rad); NaN for the leader.
    pub e_alpha: f64,
    /// `eta_rho` (23); NaN when not evaluated.
    pub eta_rho: f64,
    /// `eta_alpha` (23); NaN for the leader or when not evaluated.
    pub eta_alpha: f64,
    /// Observer estimate `vhat_0i` (25), m/s.
    pub vhat: [f64; 2],
    /// Sensed `rho* - r_c` (18) of the nearest obstacle (m); +inf when none is sensed.
    pub obstacle_margin: f64,
    /// Bits of [`status`].
    pub status: u32,
    pub reserved: u32,
    /// Time the agent spent computing this command (ns).
    pub compute_ns: u64,
    /// How much the safety filter changed the command: `|u - u_nominal|`, the change of
    /// the sensor point's velocity (m/s); 0 when it kept the command.
    pub safety_change: f64,
    /// The target track's normalised innovation squared at this reading (about 2 when
    /// its model fits; meaningful with status bit `TRACKED`).
    pub track_nis: f64,
}

/// The command `u_i = [v_i, omega_i]` for step `step`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
pub struct Command {
    pub version: u32,
    /// Robot number, 1-based ([`crate::RobotId::get`]; [`Command::robot_id`] reads it).
    pub robot: u32,
    /// The step of the sensor reading this command answers.
    pub step: u64,
    /// Wall clock when the agent published this command (ns since the Unix epoch; 0 when
    /// not stamped). For timing only.
    pub sent_ns: u64,
    /// Linear velocity `v_i` (m/s).
    pub v: f64,
    /// Angular velocity `omega_i` (rad/s).
    pub omega: f64,
    /// The latest world step at which the command may take effect: the agent certified it
    /// for a start no later (the world refuses it after, as late).
    pub start_by: u64,
    /// The world step at which the command expires: without a newer one by then, the
    /// world brakes the robot (a motor driver's command timeout).
    pub valid_until: u64,
    /// 1: brake as hard as the motors can (the driver's hard brake, as at an expiry: at
    /// the acceleration limits, without the lag; `v` and `omega` are then ignored): what
    /// the safety filter asks when it certifies no command. 0: follow `(v, omega)`. Any
    /// other value is refused.
    pub brake: u32,
    pub reserved: u32,
    pub diagnostics: Diagnostics,
}

impl Command {
    /// The robot it names, if a robot's (not 0).
    pub fn robot_id(&self) -> Option<crate::RobotId> {
        crate::RobotId::new(self.robot)
    }

    /// Whether both inputs are finite numbers (a NaN command never reaches the integrator).
    pub fn is_finite(&self) -> bool {
        self.v.is_finite() && self.omega.is_finite()
    }

    /// Whether the command, in force, has expired by world step `step`: the world then
    /// brakes the robot (or applies the fallback the user asked for).
    pub fn expired_at(&self, step: u64) -> bool {
        step >= self.valid_until
    }

    /// Whether the command reaches its robot at world step `step` later than it was
    /// certified to start: the world refuses it.
    pub fn late_at(&self, step: u64) -> bool {
        step > self.start_by
    }

    /// Why the world must refuse this command as robot `robot`'s answer to step `step`
    /// (the kind counted in the summary), or `None` when it is valid.
    pub fn refusal(&self, robot: crate::RobotId, step: u64) -> Option<&'static str> {
        if self.version != super::PROTOCOL_VERSION {
            Some("wrong_version")
        } else if self.robot != robot.get() {
            Some("wrong_robot")
        } else if !self.is_finite() {
            Some("non_finite_command")
        } else if self.step != step {
            Some("stale_step")
        } else if !(self.step <= self.start_by && self.start_by < self.valid_until) {
            Some("bad_certificate")
        } else if self.brake > 1 {
            Some("bad_brake")
        } else {
            None
        }
    }
}
