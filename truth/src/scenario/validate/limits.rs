//! Plausibility limits: every number of a scenario within what a physical swarm can have,
//! in SI units at robot scale, and nothing the simulation computes from them at the start
//! overflowing. A finite but absurd value (a target at 1e308 m/s, a radius of 1e-320 m, a
//! gain of 1e308) is refused here, before anything runs, instead of turning into NaN,
//! a fallback for every step, or a plot that never finishes.
//!
//! Beyond these limits, rescale the scenario's units (lengths in km, times in hours, ...)
//! so that its numbers fall within them; the constants are here, in one place.

use super::Checker;
use crate::scenario::Scenario;
use enclose_common::math::control::{radial_drive, tangential_input, TangentialInputs};
use enclose_common::math::geometry::{bearing, included_angle, orbit_obstacle_distance};
use enclose_common::math::potential::PotentialValue;
use enclose_common::RobotId;
use std::f64::consts::TAU;

/// A closed interval a number must lie in, with its unit and what it bounds.
#[derive(Debug, Clone, Copy)]
pub struct Limit {
    pub lo: f64,
    pub hi: f64,
    pub unit: &'static str,
}

/// Positions: coordinates of robots, target, obstacles, circle centres (m).
pub const POSITION: Limit = Limit { lo: -1e6, hi: 1e6, unit: "m" };
/// Headings and phases (rad).
pub const ANGLE: Limit = Limit { lo: -1e4, hi: 1e4, unit: "rad" };
/// Radii of robots, the target and obstacles, the sensor offset `|d|`, ranges (m).
pub const LENGTH: Limit = Limit { lo: 1e-3, hi: 1e5, unit: "m" };
/// The largest speed of the target and of each obstacle (m/s).
pub const SPEED: Limit = Limit { lo: 0.0, hi: 100.0, unit: "m/s" };
/// How far the target or an obstacle may travel over the run: top speed x duration (m).
pub const TRAVEL: f64 = 1e7;
/// The step (s).
pub const STEP: Limit = Limit { lo: 1e-6, hi: 1.0, unit: "s" };
/// The duration (s): about 11.6 days.
pub const DURATION: Limit = Limit { lo: 0.0, hi: 1e6, unit: "s" };
/// Gains `k_1`, `k_2` and the observer's diagonals.
pub const GAIN: Limit = Limit { lo: 1e-6, hi: 1e6, unit: "" };
/// Rates: the encircling rate, the funnel's decay, the motions' angular frequencies and
/// velocities (1/s or rad/s).
pub const RATE: Limit = Limit { lo: 1e-6, hi: 1e3, unit: "1/s" };
/// Included angles and their bounds (rad).
pub const INCLUDED_ANGLE: Limit = Limit { lo: 1e-6, hi: TAU, unit: "rad" };
/// The funnel's limit (rad).
pub const FUNNEL_LIMIT: Limit = Limit { lo: 1e-9, hi: TAU, unit: "rad" };
/// Input limits `max_speed` (m/s) and `max_turn_rate` (rad/s).
pub const MAX_SPEED: Limit = Limit { lo: 1e-6, hi: 1e3, unit: "m/s" };
pub const MAX_TURN_RATE: Limit = Limit { lo: 1e-6, hi: 1e4, unit: "rad/s" };
/// The proximity range and the safety distance (m).
pub const PROXIMITY_RANGE: Limit = Limit { lo: 1e-3, hi: 100.0, unit: "m" };
pub const SAFETY_DISTANCE: Limit = Limit { lo: 0.0, hi: 10.0, unit: "m" };
/// The safety filter's barrier rate (a share of the gap per window).
pub const SAFETY_RATE: Limit = Limit { lo: 1e-6, hi: 1.0, unit: "" };
/// The speed bound of every disc (m/s) and the largest reading age planned for (s).
pub const SPEED_BOUND: Limit = Limit { lo: 1e-6, hi: 1e3, unit: "m/s" };
pub const MAX_AGE: Limit = Limit { lo: 0.0, hi: 10.0, unit: "s" };
/// The largest sensor-point speed the law may ask for at t = 0 (m/s): a gain times a
/// barrier term beyond it is an overflow waiting to happen, not a swarm.
pub const FIRST_COMMAND: f64 = 1e9;

/// A limit as people write it: 0.001, 100, 1e6.
fn num(x: f64) -> String {
    if x == 0.0 || (1e-3..1e5).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

impl Checker {
    /// Checks `value` of `field` against `limit`; `what` says what it is.
    fn within(&mut self, field: &str, value: f64, limit: Limit, what: &str) {
        if !(value >= limit.lo && value <= limit.hi) {
            let unit = if limit.unit.is_empty() { String::new() } else { format!(" {}", limit.unit) };
            self.fail(
                field,
                value,
                format!(
                    "{what} must lie in [{}, {}]{unit}, what a physical swarm can have (for other scales, rescale the scenario's units; docs/guide/scenarios.md, \"Limits\")",
                    num(limit.lo),
                    num(limit.hi)
                ),
            );
        }
    }
}

/// Every number of `s` within its limit (numbers already checked to be finite).
pub(super) fn check_limits(c: &mut Checker, s: &Scenario) {
    c.within("step", s.step, STEP, "the step");
    if let Some(cp) = s.control_period {
        c.within("control_period", cp, STEP, "the control period");
        let k = cp / s.step;
        if !(k >= 1.0 - 1e-9 && (k - k.round()).abs() <= 1e-9 * k.max(1.0)) {
            c.fail(
                "control_period",
                cp,
                format!("must be a whole multiple of step = {} s (it is {k} steps): the world holds each command for whole steps", s.step),
            );
        }
    }
    c.within("duration", s.duration, DURATION, "the duration");
    c.within("sensor_offset", s.sensor_offset.abs(), LENGTH, "|d|, the sensor offset");
    c.within("target.radius", s.target.radius, LENGTH, "a radius");
    check_motion(c, "target.motion", &s.target.motion, s.duration);
    for (j, o) in s.obstacles.iter().enumerate() {
        c.within(&format!("obstacles[{j}].radius"), o.radius, LENGTH, "a radius");
        check_motion(c, &format!("obstacles[{j}].motion"), &o.motion, s.duration);
    }
    let k = &s.constraints;
    for (name, v) in [("sensing_range", k.sensing_range), ("desired_radius", k.desired_radius), ("obstacle_range", k.obstacle_range)] {
        c.within(&format!("constraints.{name}"), v, LENGTH, "a distance");
    }
    for (name, v) in [("angle_min", k.angle_min), ("angle_max", k.angle_max), ("desired_angle", k.desired_angle)] {
        c.within(&format!("constraints.{name}"), v, INCLUDED_ANGLE, "an included angle");
    }
    c.within("funnel.limit", s.funnel.limit, FUNNEL_LIMIT, "the funnel's limit");
    c.within("funnel.rate", s.funnel.rate, RATE, "the funnel's decay rate");
    let g = &s.gains;
    c.within("gains.k1", g.k1, GAIN, "a gain");
    c.within("gains.k2", g.k2, GAIN, "a gain");
    c.within("gains.encircling_rate", g.encircling_rate, RATE, "the encircling rate");
    for j in 0..2 {
        c.within(&format!("gains.observer_gamma[{j}]"), g.observer_gamma[j], GAIN, "a gain");
        c.within(&format!("gains.observer_k[{j}]"), g.observer_k[j], GAIN, "a gain");
    }
    c.within("safety.proximity_range", s.safety.proximity_range, PROXIMITY_RANGE, "the proximity range");
    c.within("safety.distance", s.safety.distance, SAFETY_DISTANCE, "the safety distance");
    c.within("safety.rate", s.safety.rate, SAFETY_RATE, "the barrier rate gamma");
    c.within("safety.speed_bound", s.safety.speed_bound, SPEED_BOUND, "the speed bound of every disc");
    if let Some(w) = s.safety.obstacle_speed_bound {
        c.within("safety.obstacle_speed_bound", w, SPEED_BOUND, "the speed bound of the target and the obstacles");
    }
    c.within("safety.max_age", s.safety.max_age, MAX_AGE, "the largest reading age planned for");
    for (i, r) in s.robots.iter().enumerate() {
        c.within(&format!("robots[{i}].pose[0]"), r.pose[0], POSITION, "a position");
        c.within(&format!("robots[{i}].pose[1]"), r.pose[1], POSITION, "a position");
        c.within(&format!("robots[{i}].pose[2]"), r.pose[2], ANGLE, "a heading");
        c.within(&format!("robots[{i}].radius"), r.radius, LENGTH, "a radius");
        if let Some(v) = r.desired_radius {
            c.within(&format!("robots[{i}].desired_radius"), v, LENGTH, "a distance");
        }
        for (name, v) in [("desired_angle", r.desired_angle), ("angle_min", r.angle_min), ("angle_max", r.angle_max)] {
            if let Some(v) = v {
                c.within(&format!("robots[{i}].{name}"), v, INCLUDED_ANGLE, "an included angle");
            }
        }
        if let Some(v) = r.max_speed {
            c.within(&format!("robots[{i}].max_speed"), v, MAX_SPEED, "an input limit");
        }
        if let Some(v) = r.max_turn_rate {
            c.within(&format!("robots[{i}].max_turn_rate"), v, MAX_TURN_RATE, "an input limit");
        }
    }
}

fn check_motion(c: &mut Checker, field: &str, m: &crate::motion::Motion, duration: f64) {
    use crate::motion::Motion;
    let position = |c: &mut Checker, name: &str, p: [f64; 2]| {
        for (a, v) in p.iter().enumerate() {
            c.within(&format!("{field}.{name}[{a}]"), *v, POSITION, "a position");
        }
    };
    match *m {
        Motion::Static { position: p } | Motion::ConstantVelocity { position: p, .. } => position(c, "position", p),
        Motion::SinusoidalVelocity { position: p, angular_frequency, phase, .. } => {
            position(c, "position", p);
            c.within(&format!("{field}.angular_frequency"), angular_frequency.abs(), RATE, "|angular frequency|");
            c.within(&format!("{field}.phase"), phase, ANGLE, "a phase");
        }
        Motion::Circular { center, radius, angular_velocity, phase } => {
            position(c, "center", center);
            c.within(&format!("{field}.radius"), radius, LENGTH, "a radius");
            if angular_velocity != 0.0 {
                c.within(&format!("{field}.angular_velocity"), angular_velocity.abs(), RATE, "|angular velocity|");
            }
            c.within(&format!("{field}.phase"), phase, ANGLE, "a phase");
        }
    }
    let speed = m.top_speed();
    c.within(field, speed, SPEED, "its top speed");
    let travel = speed * duration;
    if speed <= SPEED.hi && travel > TRAVEL {
        c.fail(field, format!("top speed {speed} m/s"), format!("over the duration of {duration} s it would travel {travel:e} m, more than {TRAVEL:e} m"));
    }
}

/// A bound on the sensor-point speed the law asks of robot `id` at t = 0 (m/s): `k_1` times
/// the radial barrier terms of (26) plus the tangential input's terms, at the initial state.
fn first_command(s: &Scenario, id: RobotId) -> f64 {
    let p = s.robot_params(id);
    let target = s.target.motion.position(0.0);
    let me = s.initial_sensor_point(id);
    let rho = (me - target).norm();
    let Some(distance) = p.distance_bounds().evaluate(rho - p.desired_radius) else { return 0.0 };
    let mut worst = PotentialValue { delta: 0.0, d_distance: 0.0 };
    for o in &s.obstacles {
        let rho_star = orbit_obstacle_distance(&(o.motion.position(0.0) - target), rho);
        if let Some(v) = p.potential(o.radius).evaluate(rho_star) {
            if (v.delta * v.d_distance).abs() > (worst.delta * worst.d_distance).abs() {
                worst = v;
            }
        }
    }
    let radial = s.gains.k1 * radial_drive(&distance, &worst).abs();
    if p.leader {
        return radial + s.gains.encircling_rate * rho;
    }
    let next = s.initial_sensor_point(s.next_neighbour(id));
    let alpha = included_angle(bearing(&(me - target)), bearing(&(next - target)), s.direction);
    let funnel = s.funnel(id);
    let bounds = funnel.bounds(0.0);
    let Some(angle) = bounds.evaluate(alpha - p.desired_angle) else { return radial };
    let u2 = tangential_input(&TangentialInputs { k2: s.gains.k2, rho, bounds, bound_rates: funnel.rates(0.0), angle });
    radial + u2.abs()
}

/// Nothing the law computes at t = 0 overflows or is absurd (run after the initial state
/// is known to lie inside every barrier's domain).
pub(super) fn check_first_commands(c: &mut Checker, s: &Scenario) {
    for id in RobotId::all(s.robot_count()) {
        let u = first_command(s, id);
        if !(u <= FIRST_COMMAND) {
            c.fail(
                format!("robots[{}]", id.index()),
                format!("{u:e} m/s"),
                format!("robot {id}: the law's first command (the gains times its barrier terms at t = 0) would exceed {FIRST_COMMAND:e} m/s: a gain is too large or the robot starts too close to a bound"),
            );
        }
    }
}
