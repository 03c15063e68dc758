//! What one robot's agent is told when it joins a run ([`RobotBrief`]), and the parameter
//! types it shares with the scenario: its own constraints ([`RobotParams`]), the gains
//! ([`Gains`]) and the safety layer ([`SafetySpec`]). Nothing here describes the world:
//! no poses, no motions, no obstacles, no other robot.

use crate::math::{BarrierBounds, Direction, ObstaclePotential, PrecisionFunnel};
use serde::{Deserialize, Serialize};

/// Which control law the agents run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// The paper's (26)/(27), as printed: for reproduction (safe when the command is held
    /// for about 1e-4 s, PAPER-NOTES section 4).
    #[default]
    Paper,
    /// The sampled-data law of [`crate::math::sampled`]: the same constraints, planned over
    /// the hold, for control periods of 1e-3 to 1e-2 s and more.
    Sampled,
}

/// Gains of (25)-(27).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// The law the agents run: `paper` (default) or `sampled`. (Always written: the brief
    /// travels as bincode, which has no optional fields.)
    #[serde(default)]
    pub law: Law,
    /// `k_1i` of `u_1i`.
    pub k1: f64,
    /// `k_2i` of `u_2i`.
    pub k2: f64,
    /// Encircling rate `wbar` (rad/s) of (27).
    pub encircling_rate: f64,
    /// Diagonal of `Gamma_0i` (25).
    pub observer_gamma: [f64; 2],
    /// Diagonal of `K_0i` (25).
    pub observer_k: [f64; 2],
}

/// The safety layer (`[safety]`): a proximity sensor on every robot and a filter that
/// changes the law's command as little as possible so that no two discs touch while the
/// command may be in force, wherever the other discs may have gone meanwhile
/// ([`crate::safety`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySpec {
    /// Whether every agent filters its command (the proximity sensor reads either way).
    pub enabled: bool,
    /// Range of the proximity sensor (m): it reports every robot or obstacle disc whose
    /// clearance to the robot's own disc is at most this.
    pub proximity_range: f64,
    /// Safety distance (m) the filter keeps between two discs beyond contact.
    pub distance: f64,
    /// Rate `gamma` in (0, 1]: the share of the gap beyond the safety distance a robot
    /// may close over one command's window against the worst the other disc may do.
    pub rate: f64,
    /// `V` (m/s): the fastest any disc moves (robots' sensor points, obstacles, the
    /// target). The filter plans against discs that may have moved this fast since they
    /// were sensed; the world holds every robot's sensor point to it (a motor limit) and
    /// validation refuses a target or obstacle faster than it.
    pub speed_bound: f64,
    /// `W <= V` (m/s), when given: the fastest the target and any obstacle moves. A disc
    /// the robot's obstacle or target sensor reports where its proximity sensor has it is
    /// planned against at `W` instead of `V` (robots, and any disc not so reported, stay
    /// at `V`); validation refuses a target or obstacle faster than it.
    pub obstacle_speed_bound: Option<f64>,
    /// The largest age (s) of a reading at the moment its command starts that the filter
    /// is built for (validation checks the range against it): an older reading is stale,
    /// flagged and certified at its own age with no extension.
    pub max_age: f64,
}

impl Default for SafetySpec {
    fn default() -> Self {
        Self { enabled: true, proximity_range: 1.0, distance: 0.05, rate: 1.0, speed_bound: 20.0, obstacle_speed_bound: None, max_age: 0.015 }
    }
}

/// One robot's own constraints, resolved from the scenario: what its controller needs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotParams {
    /// Which robot: `i` of the paper.
    pub id: crate::RobotId,
    /// Whether this robot runs law (27).
    pub leader: bool,
    /// `r_i` (m).
    pub radius: f64,
    /// `rho_lo = r_i + r_0` (m), (6).
    pub rho_min: f64,
    /// `rho_hi` (m), (6).
    pub rho_max: f64,
    /// `r_des` (m), (7).
    pub desired_radius: f64,
    /// `alpha_lo`, `alpha_hi`, `alpha_des` (rad), (11)-(12).
    pub angle_min: f64,
    pub angle_max: f64,
    pub desired_angle: f64,
    /// `R_c` (m).
    pub obstacle_range: f64,
    /// Input limits `(max |v|, max |omega|)` (m/s, rad/s); None: unlimited.
    pub max_speed: Option<f64>,
    pub max_turn_rate: Option<f64>,
}

impl RobotParams {
    /// Bounds (8) of the distance error: `(-e_rho_lo, e_rho_hi)`.
    pub fn distance_bounds(&self) -> BarrierBounds {
        BarrierBounds { lower: self.desired_radius - self.rho_min, upper: self.rho_max - self.desired_radius }
    }

    /// Hard bounds (13) of the angle error: `(-e_alpha_lo, e_alpha_hi)`.
    pub fn angle_bounds(&self) -> BarrierBounds {
        BarrierBounds { lower: self.desired_angle - self.angle_min, upper: self.angle_max - self.desired_angle }
    }

    /// Obstacle potential (20) against an obstacle of radius `r_ob`: `r_c = r_i + r_ob`.
    pub fn potential(&self, obstacle_radius: f64) -> ObstaclePotential {
        ObstaclePotential { safety: self.radius + obstacle_radius, range: self.obstacle_range }
    }
}

/// Everything robot `robot`'s agent is told, and all it is told (it comes from the
/// world's scenario, which the agent never sees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotBrief {
    pub version: u32,
    pub run: String,
    /// Number of robots `n` of the run.
    pub robots: usize,
    /// Encircling direction `s` (PAPER-NOTES section 1).
    pub direction: Direction,
    /// How long each command is held (s): the control period.
    pub step: f64,
    /// World steps between two readings (the control period in steps): a reading whose
    /// step does not follow the last one by this many means a gap or a resumed world.
    pub period_steps: u64,
    /// Sensor offset `d` (m), (2)-(3).
    pub sensor_offset: f64,
    /// This robot's own constraints; `params.id` is its number, `params.leader` whether it
    /// runs (27).
    pub params: RobotParams,
    /// Its precision funnel (14) (followers; the leader's is unused).
    pub funnel: PrecisionFunnel,
    pub gains: Gains,
    pub safety: SafetySpec,
    /// The largest errors of the robot's sensors (exact: zero), as a data sheet gives them.
    pub sensing: crate::sensing::SensingBounds,
    /// What the robot's motors do to its commands, as their data sheet says.
    pub motors: crate::actuation::Motors,
    /// How the run keeps time: in lockstep the agent answers each reading as it comes;
    /// in real time it runs on its own timer at `step / speed` of wall time, or answers
    /// each reading as it arrives (`answer=reading`).
    pub clock: crate::clock::Clock,
}

impl RobotBrief {
    /// What is wrong with a brief this agent received for robot `robot`, if anything: a
    /// brief that does not fit (another robot's, non-finite or out-of-order numbers) is
    /// refused before a controller is built from it.
    pub fn problems(&self, robot: crate::RobotId) -> Vec<String> {
        let mut out = Vec::new();
        let p = &self.params;
        if self.version != crate::msg::PROTOCOL_VERSION {
            out.push(format!("protocol version {} (this program speaks {})", self.version, crate::msg::PROTOCOL_VERSION));
        }
        if let Some(p) = self.clock.problem() {
            out.push(p);
        }
        let m = &self.motors;
        let declared = crate::actuation::ActuationSpec {
            lag: m.lag,
            max_accel: m.max_accel,
            max_angular_accel: m.max_angular_accel,
            odometry_scale_error: m.scale_error,
            seed: 0,
        };
        out.extend(declared.problems().into_iter().map(|(field, rule)| format!("motors.{field}: {rule}")));
        let miss = self.sensing.proximity_miss;
        if !(0.0..1.0).contains(&miss) {
            out.push(format!("sensing.proximity_miss = {miss} must lie in [0, 1): the probability that the proximity sensor misses a disc"));
        }
        let (v, w) = (self.safety.speed_bound, self.safety.obstacle_speed_bound);
        if let Some(w) = w.filter(|w| !(*w > 0.0 && *w <= v)) {
            out.push(format!("safety.obstacle_speed_bound = {w} must be > 0 and at most safety.speed_bound = {v}"));
        }
        if self.period_steps == 0 {
            out.push("period_steps = 0: readings would never follow each other".into());
        }
        if p.id != robot || robot.index() >= self.robots {
            out.push(format!("it is for robot {} of {}, not robot {robot}", p.id, self.robots));
        }
        let positive = [
            ("step", self.step),
            ("radius", p.radius),
            ("rho_min", p.rho_min),
            ("angle_min", p.angle_min),
            ("obstacle_range", p.obstacle_range),
            ("k1", self.gains.k1),
            ("k2", self.gains.k2),
            ("encircling_rate", self.gains.encircling_rate),
            ("observer_gamma[0]", self.gains.observer_gamma[0]),
            ("observer_gamma[1]", self.gains.observer_gamma[1]),
            ("observer_k[0]", self.gains.observer_k[0]),
            ("observer_k[1]", self.gains.observer_k[1]),
            ("funnel.lower.limit", self.funnel.lower.limit),
            ("funnel.upper.limit", self.funnel.upper.limit),
            ("safety.proximity_range", self.safety.proximity_range),
            ("safety.rate", self.safety.rate),
            ("safety.speed_bound", self.safety.speed_bound),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                out.push(format!("{name} = {v} must be a finite number > 0"));
            }
        }
        let finite = [
            ("sensor_offset", self.sensor_offset),
            ("funnel.lower.initial", self.funnel.lower.initial),
            ("funnel.upper.initial", self.funnel.upper.initial),
            ("funnel.lower.rate", self.funnel.lower.rate),
            ("funnel.upper.rate", self.funnel.upper.rate),
            ("safety.distance", self.safety.distance),
            ("safety.max_age", self.safety.max_age),
        ];
        for (name, v) in finite {
            if !v.is_finite() {
                out.push(format!("{name} = {v} must be finite"));
            }
        }
        if self.sensor_offset == 0.0 {
            out.push("sensor_offset = 0: H_i of (3) would not be invertible".into());
        }
        if !(p.rho_min < p.desired_radius && p.desired_radius < p.rho_max) {
            out.push(format!("rho_lo {} < r_des {} < rho_hi {} does not hold (8)", p.rho_min, p.desired_radius, p.rho_max));
        }
        if !(p.leader || (p.angle_min < p.desired_angle && p.desired_angle < p.angle_max)) {
            out.push(format!("alpha_lo {} < alpha_des {} < alpha_hi {} does not hold (13)", p.angle_min, p.desired_angle, p.angle_max));
        }
        if self.safety.max_age < 0.0 {
            out.push(format!("safety.max_age {} must be >= 0", self.safety.max_age));
        }
        if self.safety.rate > 1.0 || self.safety.distance < 0.0 {
            out.push(format!("safety.rate {} must be in (0, 1] and safety.distance {} >= 0", self.safety.rate, self.safety.distance));
        }
        for (name, limit) in [("max_speed", p.max_speed), ("max_turn_rate", p.max_turn_rate)] {
            if limit.is_some_and(|m| !(m.is_finite() && m > 0.0)) {
                out.push(format!("{name} = {limit:?} must be a finite number > 0"));
            }
        }
        out
    }
}
