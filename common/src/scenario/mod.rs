//! The scenario model: robots, target, obstacles, every constraint and gain of the paper,
//! step and duration. Scenarios are TOML files; [`paper`] builds Section IV, the default.

mod error;
mod generate;
mod paper;
mod validate;

pub use error::{ScenarioError, Violation};
pub use generate::{ring_radius, ring_scenario};
pub use paper::paper_section4;
pub use validate::{proximity_capacity_needed, MAX_OBSTACLES, MAX_ROBOTS};

use crate::math::{geometry, BarrierBounds, Direction, ExpFunnel, ObstaclePotential, PrecisionFunnel};
use crate::motion::Motion;
use crate::kinematics::Pose;
use crate::Vec2;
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
    /// Control and integration step (s).
    pub step: f64,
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
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    pub robots: Vec<RobotSpec>,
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

/// Gains of (25)-(27).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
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
/// changes the law's command as little as possible so that no two discs touch over the
/// hold (`../shared/SAFETY-NOTES.md`; `crate::safety`).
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
    /// Rate `gamma` in (0, 1] of the discrete-time barrier: over one hold a pair of discs
    /// may close at most `gamma` of the gap left beyond the safety distance, each robot
    /// taking half of it.
    pub rate: f64,
}

impl Default for SafetySpec {
    fn default() -> Self {
        Self { enabled: true, proximity_range: 1.0, distance: 0.05, rate: 1.0 }
    }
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
        Self {
            pose,
            radius,
            desired_radius: None,
            desired_angle: None,
            angle_min: None,
            angle_max: None,
            max_speed: None,
            max_turn_rate: None,
        }
    }
}

/// What one robot's controller needs, resolved from the scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotParams {
    /// Robot number, 1-based as in the paper.
    pub id: usize,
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

impl Scenario {
    /// Parses and validates a scenario; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let scenario: Scenario =
            toml::from_str(text).map_err(|e| ScenarioError::Parse { path: origin.to_string(), message: e.to_string() })?;
        scenario.validate().map_err(|violations| ScenarioError::Invalid { path: origin.to_string(), violations })?;
        Ok(scenario)
    }

    /// Reads, parses and validates a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The scenario as TOML, ready to edit.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serializes to TOML")
    }

    /// Checks every rule of the paper; see [`validate`].
    pub fn validate(&self) -> Result<(), Vec<Violation>> {
        validate::validate(self)
    }

    /// Number of robots `n`.
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }

    /// 1-based id of the robot with the encircling speed.
    pub fn leader_id(&self) -> usize {
        self.leader.unwrap_or(self.robots.len())
    }

    /// 1-based id of robot `id`'s next neighbour `i+` (robot 1 after robot n).
    pub fn next_neighbour(&self, id: usize) -> usize {
        id % self.robots.len() + 1
    }

    /// How long an agent's command is held (s): one step. The safety filter plans over
    /// exactly this.
    pub fn hold(&self) -> f64 {
        self.step
    }

    /// Number of steps of the run.
    pub fn step_count(&self) -> u64 {
        (self.duration / self.step).round() as u64
    }

    /// Resolved parameters of robot `id` (1-based). Panics if `id` is out of range:
    /// callers check ids against [`Scenario::robot_count`] first.
    pub fn robot_params(&self, id: usize) -> RobotParams {
        let r = &self.robots[id - 1];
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
    pub fn funnel(&self, id: usize) -> PrecisionFunnel {
        let hard = self.robot_params(id).angle_bounds();
        let f = &self.funnel;
        let side = |initial: Option<f64>, hard: f64| ExpFunnel {
            initial: initial.unwrap_or(hard),
            limit: f.limit,
            rate: f.rate,
            start: 0.0,
        };
        PrecisionFunnel { lower: side(f.initial_lower, hard.lower), upper: side(f.initial_upper, hard.upper) }
    }

    /// Initial pose of robot `id` (1-based).
    pub fn initial_pose(&self, id: usize) -> Pose {
        let p = self.robots[id - 1].pose;
        Pose { x: p[0], y: p[1], theta: p[2] }
    }

    /// Initial sensor point of robot `id`.
    pub fn initial_sensor_point(&self, id: usize) -> Vec2 {
        let p = self.initial_pose(id);
        geometry::sensor_point(&p.position(), p.theta, self.sensor_offset)
    }
}

#[cfg(test)]
mod tests;
