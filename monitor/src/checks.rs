//! Constraint margins of one frame, computed from ground truth only.

use enclose_common::math::geometry::{bearing, closing_angle, included_angle, orbit_obstacle_distance, sensor_point};
use enclose_common::math::PrecisionFunnel;
use enclose_common::msg::agent_to_world::status;
use enclose_common::spatial::SweepIndex;
use enclose_common::RobotId;
use enclose_common::Vec2;
use enclose_truth::scenario::{RobotParams, Scenario};
use enclose_truth::world_to_monitor::Frame;
use serde::{Deserialize, Serialize};

/// Every margin of one robot at one step. Positive margins mean "satisfied".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotMargins {
    pub robot: RobotId,
    /// `rho_i` (4) from the sensor point (m) and `e_rho` (7).
    pub rho: f64,
    pub e_rho: f64,
    /// Margin of (6): `min(rho - rho_lo, rho_hi - rho)` (m).
    pub distance_margin: f64,
    /// `alpha_{i,i+}` (9) and `e_alpha` (12) (rad); for the leader, the closing angle
    /// `alpha_{n,1}` (10) and its error against `2 pi - sum alpha_des`.
    pub alpha: f64,
    pub e_alpha: f64,
    /// Margin of (11) (rad); for the leader, `alpha_{n,1} - alpha_lo_{n,1}`.
    pub angle_margin: f64,
    /// Funnel (14) bounds on `e_alpha`: `(-Omega_lo(t), Omega_hi(t))`; NaN for the leader.
    pub funnel_lo: f64,
    pub funnel_hi: f64,
    /// Margin of (14) (rad); +inf for the leader.
    pub funnel_margin: f64,
    /// `min over obstacles of rho*_i - r_ci` (18) (m); +inf without obstacles.
    pub obstacle_margin: f64,
    /// Smallest `|p_si - p_sj| - r_i - r_j` over the other robots (m).
    pub clearance_robots: f64,
    /// Smallest `|p_si - p_ob| - r_i - r_ob` over the obstacles (m); +inf without obstacles.
    pub clearance_obstacles: f64,
    /// `|p_si - p_0| - r_i - r_0` to the target's disc (m).
    pub clearance_target: f64,
    /// The agent's estimate of the target's velocity (`Diagnostics::vhat`: the observer
    /// (25), or the target track with noisy sensors) and its error against the target's
    /// true velocity at the frame's time, `|vhat - v_0(t)|` (m/s).
    pub vhat: [f64; 2],
    pub vhat_error: f64,
}

impl RobotMargins {
    /// Whether a constraint is violated as the summary counts it: a margin of (6), (10) or
    /// (11), (14), (18) at or below zero, or a clearance below zero (discs touching).
    pub fn violated(&self) -> bool {
        let paper = [self.distance_margin, self.angle_margin, self.funnel_margin, self.obstacle_margin].iter().any(|&x| x <= 0.0);
        paper || self.clearance() < 0.0
    }

    /// The robot's clearance to anything: robots, obstacles and the target (m).
    pub fn clearance(&self) -> f64 {
        self.clearance_robots.min(self.clearance_obstacles).min(self.clearance_target)
    }
}

/// Precomputed per-robot parameters for checking frames.
#[derive(Debug, Clone)]
pub struct Checker {
    params: Vec<RobotParams>,
    funnels: Vec<PrecisionFunnel>,
    offset: f64,
    direction: enclose_common::math::Direction,
    closing_desired: f64,
    radii: Vec<f64>,
    r_max: f64,
    /// `r_0` (m) and the target's motion (for its true velocity).
    target_radius: f64,
    target_motion: enclose_truth::motion::Motion,
    scratch_points: Vec<Vec2>,
    scratch_bearings: Vec<f64>,
    scratch_angles: Vec<f64>,
    /// The sensor points sorted by x: each robot's nearest disc in about O(1).
    index: SweepIndex,
}

impl Checker {
    pub fn new(s: &Scenario) -> Self {
        let n = s.robot_count();
        let params: Vec<RobotParams> = RobotId::all(n).map(|id| s.robot_params(id)).collect();
        let closing_desired = closing_angle(params.iter().filter(|p| !p.leader).map(|p| p.desired_angle));
        let radii: Vec<f64> = params.iter().map(|p| p.radius).collect();
        Self {
            funnels: RobotId::all(n).map(|id| s.funnel(id)).collect(),
            r_max: radii.iter().cloned().fold(0.0, f64::max),
            radii,
            target_radius: s.target.radius,
            target_motion: s.target.motion,
            index: SweepIndex::default(),
            params,
            offset: s.sensor_offset,
            direction: s.direction,
            closing_desired,
            scratch_points: Vec::with_capacity(n),
            scratch_bearings: Vec::with_capacity(n),
            scratch_angles: Vec::with_capacity(n),
        }
    }

    /// Robots of the scenario: [`Checker::check`] takes frames of exactly this many.
    pub fn robot_count(&self) -> usize {
        self.params.len()
    }

    /// Margins of every robot in `frame`, appended to `out` (cleared first). The frame
    /// must hold [`Checker::robot_count`] robots (the monitor refuses other frames).
    pub fn check(&mut self, frame: &Frame, out: &mut Vec<RobotMargins>) {
        out.clear();
        let t = frame.header.time;
        let target = Vec2::from(frame.header.target);
        let n = self.params.len();
        self.scratch_points.clear();
        self.scratch_bearings.clear();
        for r in &frame.robots {
            let p = sensor_point(&Vec2::new(r.pose[0], r.pose[1]), r.pose[2], self.offset);
            self.scratch_points.push(p);
            self.scratch_bearings.push(bearing(&(p - target)));
        }
        self.index.update(&self.scratch_points);
        let bearings = &self.scratch_bearings;
        self.scratch_angles.clear();
        self.scratch_angles.extend((0..n).map(|i| included_angle(bearings[i], bearings[(i + 1) % n], self.direction)));
        let angles = &self.scratch_angles;
        let target_velocity = self.target_motion.velocity(t);
        let closing = closing_angle((0..n).filter(|&i| !self.params[i].leader).map(|i| angles[i]));
        for (i, p) in self.params.iter().enumerate() {
            let me = self.scratch_points[i];
            let rho = (me - target).norm();
            let (alpha, e_alpha, angle_margin, funnel_lo, funnel_hi, funnel_margin) = if p.leader {
                let a = closing;
                (a, a - self.closing_desired, a - p.angle_min, f64::NAN, f64::NAN, f64::INFINITY)
            } else {
                let a = angles[i];
                let e = a - p.desired_angle;
                let b = self.funnels[i].bounds(t);
                (a, e, (a - p.angle_min).min(p.angle_max - a), -b.lower, b.upper, b.margin(e))
            };
            let mut obstacle_margin = f64::INFINITY;
            let mut clearance_obstacles = f64::INFINITY;
            for o in frame.obstacles() {
                let c = Vec2::from(o.position);
                let rc = p.radius + o.radius;
                obstacle_margin = obstacle_margin.min(orbit_obstacle_distance(&(c - target), rho) - rc);
                clearance_obstacles = clearance_obstacles.min((c - me).norm() - rc);
            }
            let clearance_robots = self.index.min_clearance(i, &self.scratch_points, &self.radii, self.r_max);
            // A step without a command of the agent's in force has no estimate.
            let d = &frame.robots[i].diagnostics;
            let vhat = if d.status & status::NO_COMMAND != 0 { [f64::NAN; 2] } else { d.vhat };
            out.push(RobotMargins {
                robot: RobotId::from_index(i),
                rho,
                e_rho: rho - p.desired_radius,
                distance_margin: (rho - p.rho_min).min(p.rho_max - rho),
                alpha,
                e_alpha,
                angle_margin,
                funnel_lo,
                funnel_hi,
                funnel_margin,
                obstacle_margin,
                clearance_robots,
                clearance_obstacles,
                clearance_target: rho - p.radius - self.target_radius,
                vhat,
                vhat_error: (Vec2::from(vhat) - target_velocity).norm(),
            });
        }
    }
}

/// What a robot's disc touched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Other {
    /// Another robot.
    Robot(RobotId),
    /// Obstacle number, 1-based, in the scenario's order.
    Obstacle(usize),
    Target,
}

impl std::fmt::Display for Other {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Other::Robot(j) => write!(f, "robot {j}"),
            Other::Obstacle(k) => write!(f, "obstacle {k}"),
            Other::Target => write!(f, "target"),
        }
    }
}

impl Checker {
    /// Calls `found(other, clearance)` for every disc robot `i` (0-based) overlaps in the
    /// frame last passed to [`Checker::check`]: a plain scan, for the rare frame with a
    /// collision, to say what was hit.
    pub fn contacts_of(&self, frame: &Frame, i: usize, mut found: impl FnMut(Other, f64)) {
        let (me, ri) = (self.scratch_points[i], self.radii[i]);
        for (j, (p, rj)) in self.scratch_points.iter().zip(&self.radii).enumerate() {
            let c = (p - me).norm() - ri - rj;
            if j != i && c < 0.0 {
                found(Other::Robot(RobotId::from_index(j)), c);
            }
        }
        for (k, o) in frame.obstacles().iter().enumerate() {
            let c = (Vec2::from(o.position) - me).norm() - ri - o.radius;
            if c < 0.0 {
                found(Other::Obstacle(k + 1), c);
            }
        }
        let c = (Vec2::from(frame.header.target) - me).norm() - ri - self.target_radius;
        if c < 0.0 {
            found(Other::Target, c);
        }
    }
}
