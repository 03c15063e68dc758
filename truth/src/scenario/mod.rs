//! The scenario model: robots, target, obstacles, every constraint and gain of the paper,
//! step and duration. Scenarios are TOML files; [`paper`] builds Section IV, the default.

mod error;
mod generate;
mod paper;
pub mod set;
mod validate;

pub use error::{ScenarioError, Violation};
pub use generate::{ring_radius, ring_scenario};
pub use paper::paper_section4;
pub use set::{Override, SetError};
pub use validate::{limits, proximity_capacity_needed, MAX_OBSTACLES, MAX_ROBOTS};

pub use enclose_common::actuation::ActuationSpec;
pub use enclose_common::brief::{Gains, RobotParams, SafetySpec};
pub use enclose_common::sensing::SensingSpec;

use crate::motion::Motion;
use crate::Vec2;
use enclose_common::brief::RobotBrief;
use enclose_common::kinematics::Pose;
use enclose_common::math::{geometry, Direction, ExpFunnel, PrecisionFunnel};
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_common::{ByRobot, RobotId};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A complete run description. Field docs give the paper's symbol and unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free-form name, recorded in the summary.
    pub name: String,
    /// Encircling direction (PAPER-NOTES section 1).
    pub direction: Direction,
    /// Robot (1-based) that carries the encircling speed, law (27); default: robot n.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leader: Option<usize>,
    /// Integration step of the world (s): every step is integrated exactly and checked.
    pub step: f64,
    /// Each agent's control period (s), a whole multiple of `step`; default `step`. The
    /// world senses and waits for commands only at control instants and holds each
    /// command over the period.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control_period: Option<f64>,
    /// Simulated duration (s).
    pub duration: f64,
    /// Sensor offset `d` along the heading (m), (2)-(3).
    pub sensor_offset: f64,
    pub target: Target,
    pub constraints: Constraints,
    pub funnel: FunnelSpec,
    pub gains: Gains,
    /// The proximity sensor and the safety filter every agent runs after the law.
    #[serde(default)]
    pub safety: SafetySpec,
    /// Imperfect sensors: noise, biases, quantisation, dropout, field of view (absent:
    /// exact sensing).
    #[serde(default, skip_serializing_if = "SensingSpec::is_exact")]
    pub sensing: SensingSpec,
    /// Real motors: a lag, acceleration limits, a scale error of the wheels and the
    /// odometry (absent: ideal motors, the command is the motion).
    #[serde(default, skip_serializing_if = "ActuationSpec::is_ideal")]
    pub actuation: ActuationSpec,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    pub robots: Vec<RobotSpec>,
}

/// Largest scenario (or hosts) file read (bytes): a generated ring of 256 robots is about
/// 60 kB; `/dev/zero` or a log given by mistake is refused instead of read until memory
/// runs out.
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// Whether `path` is a regular file, or what it is instead (missing, a directory, a device).
pub fn regular_file(path: &Path) -> Result<(), String> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(m) if m.is_dir() => Err("it is a directory".into()),
        Ok(_) => Err("it is not a regular file".into()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err("it does not exist".into()),
        Err(e) => Err(e.to_string()),
    }
}

/// The text of the regular file `path`, if it holds at most `limit` bytes of UTF-8; else
/// what is wrong (a directory, not a regular file, too large, unreadable).
pub fn read_text_file(path: &Path, limit: u64) -> Result<String, String> {
    use std::io::Read;
    regular_file(path)?;
    let mut text = String::new();
    std::fs::File::open(path).and_then(|f| f.take(limit + 1).read_to_string(&mut text)).map_err(|e| e.to_string())?;
    if text.len() as u64 > limit {
        return Err(format!("it is larger than {limit} bytes, more than such a file may be"));
    }
    Ok(text)
}

/// The moving target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Safety radius `r_0` (m).
    pub radius: f64,
    pub motion: Motion,
}

/// One obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// Geometrical radius `r_ob` (m).
    pub radius: f64,
    pub motion: Motion,
}

/// Constraints shared by all robots unless a robot overrides them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constraints {
    /// Maximum sensing range `rho_hi` (m), (6); also the range of every onboard sensor.
    pub sensing_range: f64,
    /// Desired radius `r_des` (m), (7).
    pub desired_radius: f64,
    /// Minimal included angle `alpha_lo` (rad), (9); for the leader it is `alpha_lo_{n,1}`.
    pub angle_min: f64,
    /// Maximal included angle `alpha_hi` (rad), (11).
    pub angle_max: f64,
    /// Desired included angle `alpha_des` (rad), (12).
    pub desired_angle: f64,
    /// Obstacle avoidance range `R_c` (m), (20): `r_c < R_c <= rho_hi`.
    pub obstacle_range: f64,
}

/// The precision funnel (14) as in Section IV:
/// `Omega(t) = (Omega(0) - limit) exp(-rate t) + limit` for each side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FunnelSpec {
    /// `Omega(infinity)` of both sides (rad).
    pub limit: f64,
    /// Decay rate (1/s).
    pub rate: f64,
    /// `Omega_lo(0)` (rad); default: the hard bound `e_alpha_lo = alpha_des - alpha_lo` (13).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_lower: Option<f64>,
    /// `Omega_hi(0)` (rad); default: the hard bound `e_alpha_hi = alpha_hi - alpha_des` (13).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_upper: Option<f64>,
}

/// One robot: initial pose, safety radius and optional per-robot overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Initial `[x, y, theta]` of (1) (m, m, rad): the robot, not its sensor point.
    pub pose: [f64; 3],
    /// Safety radius `r_i` around the sensor point (m).
    pub radius: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub desired_radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub desired_angle: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_max: Option<f64>,
    /// Input limit `|v_i| <= max_speed` (m/s): the safety filter respects it and the world
    /// saturates at it. None: no limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed: Option<f64>,
    /// Input limit `|omega_i| <= max_turn_rate` (rad/s), as `max_speed`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_turn_rate: Option<f64>,
}

impl RobotSpec {
    /// A robot at `pose` of radius `radius` with no overrides and no input limits.
    pub fn at(pose: [f64; 3], radius: f64) -> Self {
        Self { pose, radius, desired_radius: None, desired_angle: None, angle_min: None, angle_max: None, max_speed: None, max_turn_rate: None }
    }
}

impl Scenario {
    /// Parses and validates a scenario; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let scenario = Self::parse(text, origin)?;
        scenario.validate().map_err(|violations| ScenarioError::Invalid { path: origin.to_string(), violations })?;
        Ok(scenario)
    }

    /// Parses a scenario without validating it: for a caller that changes it (command-line
    /// overrides) and validates what it will run.
    pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Parse { path: origin.to_string(), message: e.to_string() })
    }

    /// Reads, parses and validates a scenario file (at most [`MAX_FILE_BYTES`]).
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let scenario = Self::read(path)?;
        scenario.validate().map_err(|violations| ScenarioError::Invalid { path: path.display().to_string(), violations })?;
        Ok(scenario)
    }

    /// Reads and parses a scenario file (at most [`MAX_FILE_BYTES`]) without validating it
    /// (see [`Scenario::parse`]).
    pub fn read(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = read_text_file(path, MAX_FILE_BYTES).map_err(|message| ScenarioError::Io { path: path.display().to_string(), message })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The scenario as TOML, ready to edit.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serializes to TOML")
    }

    /// Checks every rule of the paper; see [`validate`].
    pub fn validate(&self) -> Result<(), Vec<Violation>> {
        validate::validate(self)
    }

    /// What a valid scenario may still not give: settings under which the safety layer
    /// keeps each command's window clear but cannot promise a way out after it, said
    /// before the run (the launcher prints them).
    pub fn advisories(&self) -> Vec<String> {
        let a = &self.actuation;
        let limited = a.max_accel.is_some() || a.max_angular_accel.is_some();
        let fastest = std::iter::once(&self.target.motion).chain(self.obstacles.iter().map(|o| &o.motion)).map(|m| m.top_speed()).fold(0.0, f64::max);
        let mut out = Vec::new();
        if self.safety.enabled && limited && self.safety.obstacle_speed_bound.is_none() && fastest > 0.0 {
            out.push(format!(
                "[actuation] limits the robots' acceleration and safety.obstacle_speed_bound is not given: the filter plans the target and the obstacles (the fastest goes {fastest:.3} m/s) at safety.speed_bound = {} m/s, and a robot that needs time to get going may find no certified command and be hit while braking; give obstacle_speed_bound (at least {fastest:.3})",
                self.safety.speed_bound
            ));
        }
        out
    }

    /// Number of robots `n`.
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }

    /// The robot with the encircling speed (robot n unless `leader` says otherwise).
    pub fn leader_id(&self) -> RobotId {
        let n = self.robots.len();
        // A leader outside 1..=n is refused by validation; until then robot n leads.
        match self.leader {
            Some(l) if (1..=n).contains(&l) => RobotId::from_index(l - 1),
            _ => RobotId::from_index(n.saturating_sub(1)),
        }
    }

    /// Robot `id`'s next neighbour `i+` (robot 1 after robot n).
    pub fn next_neighbour(&self, id: RobotId) -> RobotId {
        id.next(self.robots.len())
    }

    /// How long an agent's command is held (s): the control period. The agents' laws,
    /// their sampled-data guard and the safety filter plan over exactly this.
    pub fn hold(&self) -> f64 {
        self.control_period.unwrap_or(self.step)
    }

    /// World steps per control period (1 when the agents answer every step).
    pub fn steps_per_control(&self) -> u64 {
        ((self.hold() / self.step).round() as u64).max(1)
    }

    /// Whether world step `k` is a control instant (the world senses and collects).
    pub fn is_control_step(&self, k: u64) -> bool {
        k.is_multiple_of(self.steps_per_control())
    }

    /// Number of steps of the run.
    pub fn step_count(&self) -> u64 {
        (self.duration / self.step).round() as u64
    }

    /// Resolved parameters of robot `id`. Panics if `id` is out of range: callers check
    /// ids against [`Scenario::robot_count`] first.
    pub fn robot_params(&self, id: RobotId) -> RobotParams {
        let r = self.robots.of(id);
        let c = &self.constraints;
        RobotParams {
            id,
            leader: id == self.leader_id(),
            radius: r.radius,
            rho_min: r.radius + self.target.radius,
            rho_max: c.sensing_range,
            desired_radius: r.desired_radius.unwrap_or(c.desired_radius),
            angle_min: r.angle_min.unwrap_or(c.angle_min),
            angle_max: r.angle_max.unwrap_or(c.angle_max),
            desired_angle: r.desired_angle.unwrap_or(c.desired_angle),
            obstacle_range: c.obstacle_range,
            max_speed: r.max_speed,
            max_turn_rate: r.max_turn_rate,
        }
    }

    /// Precision funnel (14) of follower `id`.
    pub fn funnel(&self, id: RobotId) -> PrecisionFunnel {
        let hard = self.robot_params(id).angle_bounds();
        let f = &self.funnel;
        let side = |initial: Option<f64>, hard: f64| ExpFunnel { initial: initial.unwrap_or(hard), limit: f.limit, rate: f.rate, start: 0.0 };
        PrecisionFunnel { lower: side(f.initial_lower, hard.lower), upper: side(f.initial_upper, hard.upper) }
    }

    /// What robot `id`'s agent is told of run `run`: its own parameters, the gains, its
    /// funnel, the direction, `d`, the step, `n` and whether it leads; never a pose, a
    /// motion, an obstacle or another robot's parameters.
    pub fn brief(&self, run: &str, id: RobotId) -> RobotBrief {
        RobotBrief {
            version: PROTOCOL_VERSION,
            run: run.to_string(),
            robots: self.robot_count(),
            direction: self.direction,
            step: self.hold(),
            period_steps: self.steps_per_control(),
            sensor_offset: self.sensor_offset,
            params: self.robot_params(id),
            funnel: self.funnel(id),
            gains: self.gains.clone(),
            safety: self.safety.clone(),
            sensing: self.sensing.bounds(),
            motors: self.actuation.motors(),
            clock: Default::default(),
        }
    }

    /// Initial pose of robot `id`.
    pub fn initial_pose(&self, id: RobotId) -> Pose {
        let p = self.robots.of(id).pose;
        Pose { x: p[0], y: p[1], theta: p[2] }
    }

    /// Initial sensor point of robot `id`.
    pub fn initial_sensor_point(&self, id: RobotId) -> Vec2 {
        let p = self.initial_pose(id);
        geometry::sensor_point(&p.position(), p.theta, self.sensor_offset)
    }
}

#[cfg(test)]
mod tests;
