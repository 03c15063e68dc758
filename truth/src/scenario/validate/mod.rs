//! Validation of a scenario against the paper's assumptions and bounds.
//!
//! Every rule that fails yields one [`Violation`] naming the field, the value and the
//! equation or assumption it breaks.

mod feasible;
pub mod limits;

pub use feasible::proximity_capacity_needed;

use super::{Scenario, Violation};
use crate::motion::Motion;
use enclose_common::math::geometry::{bearing, included_angle};
use enclose_common::{ByRobot, RobotId};
use std::f64::consts::TAU;

/// Most robots a scenario may hold (the distributed mode's iceoryx2 limits are sized
/// separately, `enclose_bus::MAX_IPC_ROBOTS`).
pub const MAX_ROBOTS: usize = 256;
/// Most obstacles a scenario may hold (and a sensor reading can carry).
pub const MAX_OBSTACLES: usize = enclose_common::msg::MAX_SENSED_OBSTACLES;

pub(super) struct Checker {
    out: Vec<Violation>,
}

impl Checker {
    pub(super) fn fail(&mut self, field: impl Into<String>, value: impl ToString, rule: impl Into<String>) {
        self.out.push(Violation { field: field.into(), value: value.to_string(), rule: rule.into() });
    }

    pub(super) fn finite(&mut self, field: &str, value: f64) -> bool {
        if !value.is_finite() {
            self.fail(field, value, "must be a finite number (no NaN or infinity)");
        }
        value.is_finite()
    }

    pub(super) fn positive(&mut self, field: &str, value: f64, rule: &str) {
        if self.finite(field, value) && value <= 0.0 {
            self.fail(field, value, format!("must be > 0 ({rule})"));
        }
    }
}

/// Checks `s`; returns every violation found, or `Ok(())`.
pub fn validate(s: &Scenario) -> Result<(), Vec<Violation>> {
    let mut c = Checker { out: Vec::new() };
    check_numbers(&mut c, s);
    if !c.out.is_empty() {
        return Err(c.out); // geometry below would only repeat NaN errors
    }
    check_counts(&mut c, s);
    limits::check_limits(&mut c, s);
    if !c.out.is_empty() {
        return Err(c.out);
    }
    check_bounds(&mut c, s);
    feasible::check_safety(&mut c, s);
    if c.out.is_empty() {
        feasible::check_formation(&mut c, s);
    }
    if c.out.is_empty() {
        check_initial_state(&mut c, s);
        feasible::check_initial_discs(&mut c, s);
    }
    if c.out.is_empty() {
        limits::check_first_commands(&mut c, s);
    }
    if c.out.is_empty() {
        Ok(())
    } else {
        Err(c.out)
    }
}

fn check_numbers(c: &mut Checker, s: &Scenario) {
    c.positive("step", s.step, "the integration step");
    if let Some(cp) = s.control_period {
        c.positive("control_period", cp, "the agents' control period");
    }
    c.positive("duration", s.duration, "the simulated duration");
    if c.finite("sensor_offset", s.sensor_offset) && s.sensor_offset == 0.0 {
        c.fail("sensor_offset", s.sensor_offset, "must be non-zero: det H_i = d (3) makes H_i invertible only for d != 0");
    }
    c.positive("target.radius", s.target.radius, "safety radius r_0, Section II-A");
    check_motion(c, "target.motion", &s.target.motion);
    for (j, o) in s.obstacles.iter().enumerate() {
        c.positive(&format!("obstacles[{j}].radius"), o.radius, "geometrical radius r_ob, (18)");
        check_motion(c, &format!("obstacles[{j}].motion"), &o.motion);
    }
    let k = &s.constraints;
    c.positive("constraints.sensing_range", k.sensing_range, "maximum sensing range rho_hi, (6)");
    c.positive("constraints.desired_radius", k.desired_radius, "desired radius r_des, (7)");
    c.positive("constraints.angle_min", k.angle_min, "minimal included angle alpha_lo, (9)");
    c.positive("constraints.angle_max", k.angle_max, "maximal included angle alpha_hi, (11)");
    c.positive("constraints.desired_angle", k.desired_angle, "desired included angle alpha_des, (12)");
    c.positive("constraints.obstacle_range", k.obstacle_range, "obstacle avoidance range R_c, (20)");
    c.positive("funnel.limit", s.funnel.limit, "the funnel functions of (14) are positive");
    c.positive("funnel.rate", s.funnel.rate, "the funnel functions of (14) are decreasing");
    if let Some(v) = s.funnel.initial_lower {
        c.positive("funnel.initial_lower", v, "the funnel functions of (14) are positive");
    }
    if let Some(v) = s.funnel.initial_upper {
        c.positive("funnel.initial_upper", v, "the funnel functions of (14) are positive");
    }
    let g = &s.gains;
    c.positive("gains.k1", g.k1, "control gain k_1i of (26)-(27)");
    c.positive("gains.k2", g.k2, "control gain k_2i of (26)");
    c.positive("gains.encircling_rate", g.encircling_rate, "design parameter wbar of (27)");
    for j in 0..2 {
        c.positive(&format!("gains.observer_gamma[{j}]"), g.observer_gamma[j], "sigma_0ij of Gamma_0i in (25)");
        c.positive(&format!("gains.observer_k[{j}]"), g.observer_k[j], "k_0ij of K_0i in (25)");
    }
    for (i, r) in s.robots.iter().enumerate() {
        let f = |name: &str| format!("robots[{i}].{name}");
        for (a, v) in r.pose.iter().enumerate() {
            c.finite(&format!("robots[{i}].pose[{a}]"), *v);
        }
        c.positive(&f("radius"), r.radius, "safety radius r_i, Section II-A");
        for (name, v) in [("desired_radius", r.desired_radius), ("desired_angle", r.desired_angle), ("angle_min", r.angle_min), ("angle_max", r.angle_max)] {
            if let Some(v) = v {
                c.positive(&f(name), v, "per-robot override of the constraint of the same name");
            }
        }
        if let Some(v) = r.max_speed {
            c.positive(&f("max_speed"), v, "input limit |v_i| <= max_speed (m/s)");
        }
        if let Some(v) = r.max_turn_rate {
            c.positive(&f("max_turn_rate"), v, "input limit |omega_i| <= max_turn_rate (rad/s)");
        }
    }
    for (field, rule) in s.sensing.problems() {
        let value = toml::Value::try_from(&s.sensing).ok().and_then(|t| t.get(field).map(|v| v.to_string())).unwrap_or_default();
        c.fail(format!("sensing.{field}"), value, rule);
    }
    for (field, rule) in s.actuation.problems() {
        let value = toml::Value::try_from(&s.actuation).ok().and_then(|t| t.get(field).map(|v| v.to_string())).unwrap_or_default();
        c.fail(format!("actuation.{field}"), value, rule);
    }
}

fn check_motion(c: &mut Checker, field: &str, m: &Motion) {
    for (name, v) in m.numbers() {
        c.finite(&format!("{field}.{name}"), v);
    }
    match *m {
        Motion::Circular { radius, .. } if radius.is_finite() && radius <= 0.0 => {
            c.fail(format!("{field}.radius"), radius, "a circular motion needs a radius > 0")
        }
        Motion::SinusoidalVelocity { angular_frequency, .. } if angular_frequency == 0.0 => {
            c.fail(format!("{field}.angular_frequency"), angular_frequency, "must be non-zero (use constant_velocity for a constant velocity)")
        }
        _ => {}
    }
}

fn check_counts(c: &mut Checker, s: &Scenario) {
    let n = s.robots.len();
    if n < 2 {
        c.fail("robots", format!("{n} robot(s)"), "the paper needs n >= 2 robots (Section II)");
    }
    if n > MAX_ROBOTS {
        c.fail("robots", format!("{n} robots"), format!("at most {MAX_ROBOTS} robots are supported"));
    }
    if s.obstacles.len() > MAX_OBSTACLES {
        c.fail("obstacles", format!("{} obstacles", s.obstacles.len()), format!("at most {MAX_OBSTACLES} obstacles are supported"));
    }
    if let Some(l) = s.leader {
        if l < 1 || l > n {
            c.fail("leader", l, format!("must name a robot 1..={n} (the robot with the encircling speed, (27))"));
        }
    }
    let steps = s.duration / s.step;
    if !(1.0..=1e10).contains(&steps) {
        c.fail("duration", s.duration, format!("must hold between 1 and 1e10 steps of {} s", s.step));
    }
}

fn check_bounds(c: &mut Checker, s: &Scenario) {
    let n = s.robots.len();
    let leader = s.leader_id();
    let mut sum_max = 0.0;
    let mut funnel_reported = false;
    for id in RobotId::all(n) {
        let p = s.robot_params(id);
        let at = |name: &str, over: bool| {
            if over {
                format!("robots[{}].{name}", id.index())
            } else {
                format!("constraints.{name}")
            }
        };
        let r = s.robots.of(id);
        if !(p.rho_min < p.desired_radius && p.desired_radius < p.rho_max) {
            c.fail(
                at("desired_radius", r.desired_radius.is_some()),
                p.desired_radius,
                format!("robot {id}: must satisfy 0 < rho_lo = r_i + r_0 = {} < r_des < rho_hi = {} (8)", p.rho_min, p.rho_max),
            );
        }
        for obstacle in &s.obstacles {
            let rc = p.radius + obstacle.radius;
            if !(p.obstacle_range > rc && p.obstacle_range <= p.rho_max) {
                c.fail(
                    "constraints.obstacle_range",
                    p.obstacle_range,
                    format!("robot {id}: R_c must lie in (r_c, rho_hi] = ({rc}, {}] (below (18))", p.rho_max),
                );
                break;
            }
        }
        if id == leader {
            if p.angle_min <= 0.0 {
                c.fail(at("angle_min", r.angle_min.is_some()), p.angle_min, "must be > 0");
            }
            continue;
        }
        if !(p.angle_min < p.desired_angle && p.desired_angle < p.angle_max) {
            c.fail(
                at("desired_angle", r.desired_angle.is_some()),
                p.desired_angle,
                format!("robot {id}: must satisfy 0 < alpha_lo = {} < alpha_des < alpha_hi = {} (13)", p.angle_min, p.angle_max),
            );
        }
        sum_max += p.angle_max;
        let hard = p.angle_bounds();
        let f = s.funnel(id);
        for (name, initial, bound) in [("initial_lower", f.lower.initial, hard.lower), ("initial_upper", f.upper.initial, hard.upper)] {
            if !funnel_reported && (initial > bound + 1e-12 || initial < s.funnel.limit) {
                funnel_reported = true;
                c.fail(
                    format!("funnel.{name}"),
                    initial,
                    format!("robot {id}: must lie in [limit, hard bound] = [{}, {bound}] so that (15) holds", s.funnel.limit),
                );
            }
        }
    }
    let closing_min = s.robot_params(leader).angle_min;
    if sum_max + closing_min > TAU + 1e-9 {
        c.fail(
            "constraints.angle_max",
            format!("sum {sum_max} + alpha_lo_(n,1) {closing_min}"),
            "the n-1 upper angle bounds plus the leader's minimum angle must be at most 2 pi (condition under (10))",
        );
    }
}

fn check_initial_state(c: &mut Checker, s: &Scenario) {
    let n = s.robots.len();
    let target = s.target.motion.position(0.0);
    let bearings: Vec<f64> = RobotId::all(n).map(|id| bearing(&(s.initial_sensor_point(id) - target))).collect();
    for id in RobotId::all(n) {
        let p = s.robot_params(id);
        let field = format!("robots[{}].pose", id.index());
        let pose = s.robots.of(id).pose;
        let rho = (s.initial_sensor_point(id) - target).norm();
        if rho <= p.rho_min {
            c.fail(
                &field,
                format!("{pose:?}"),
                format!(
                    "robot {id}: its disc overlaps the target's: sensor point {rho:.4} m from the target, not above r_i + r_0 = {}: Assumption 2 / (6)",
                    p.rho_min
                ),
            );
        } else if rho >= p.rho_max {
            c.fail(
                &field,
                format!("{pose:?}"),
                format!("robot {id}: sensor point at distance {rho:.4} from the target, outside ({}, {}): Assumption 2 / (6)", p.rho_min, p.rho_max),
            );
        }
        if !p.leader {
            let next = s.next_neighbour(id);
            let alpha = included_angle(*bearings.of(id), *bearings.of(next), s.direction);
            if !(alpha > p.angle_min && alpha < p.angle_max) {
                c.fail(
                    &field,
                    format!("{pose:?}"),
                    format!(
                        "robot {id}: included angle to robot {next} is {alpha:.4} rad, outside ({}, {}): Assumption 3 / (11) (direction {:?})",
                        p.angle_min, p.angle_max, s.direction
                    ),
                );
            } else if !s.funnel(id).bounds(0.0).contains(alpha - p.desired_angle) {
                c.fail(
                    &field,
                    format!("{pose:?}"),
                    format!("robot {id}: initial angle error {:.4} rad is outside the precision funnel (14) at t = 0", alpha - p.desired_angle),
                );
            }
        }
        for (j, o) in s.obstacles.iter().enumerate() {
            let rho_0c = (o.motion.position(0.0) - target).norm();
            let rc = p.radius + o.radius;
            if rho_0c <= p.rho_min + rc {
                c.fail(
                    format!("obstacles[{j}].motion"),
                    format!("target-obstacle distance {rho_0c:.4}"),
                    format!("robot {id}: must exceed rho_lo + r_c = {}: Assumption 5", p.rho_min + rc),
                );
            } else if rho_0c - rho <= rc {
                c.fail(
                    &field,
                    format!("{pose:?}"),
                    format!("robot {id}: rho* = {:.4} to obstacle {j} is not above r_c = {rc}: (18) violated at t = 0", rho_0c - rho),
                );
            }
        }
    }
}
