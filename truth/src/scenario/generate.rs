//! Scenarios for any number of robots, built from the paper's parameters.

use super::{paper_section4, RobotSpec, Scenario};
use crate::Vec2;
use enclose_common::math::geometry::sensor_point;
use std::f64::consts::TAU;

/// Radial offsets of the generated start positions about the desired radius (m): the
/// paper-sized ring's `±25 %` of 5 m.
const START_SPREAD: f64 = 1.25;

/// Room the sensing range keeps beyond the desired radius (m), as in the paper (30 - 5).
const RANGE_BEYOND: f64 = 25.0;

/// Largest leader speed per funnel width in arc length (1/s): 1.5 times the paper's
/// `2.5 m/s / (0.005 rad * 5 m) = 100`.
const STIFFNESS: f64 = 150.0;

/// The desired radius (m) of a generated ring of `n` robots of radius `radius` that keep
/// `distance` between their discs: the paper's 5 m, grown where needed so that two
/// neighbours at the desired radius and the smallest included angle (11) allows,
/// `alpha_lo = 5/12 * 2 pi / n`, are still `2 radius + distance` apart. The paper's own
/// bounds then keep neighbouring discs apart on the desired circle.
pub fn ring_radius(n: usize, radius: f64, distance: f64) -> f64 {
    let paper = paper_section4().constraints.desired_radius;
    let alpha_lo = TAU / n as f64 * 5.0 / 12.0;
    paper.max((2.0 * radius + distance) / (2.0 * (alpha_lo / 2.0).sin()))
}

/// A valid, feasible scenario for `n >= 2` robots with the paper's target, obstacles,
/// gains and radii. Desired angles are `2 pi / n`; the angle bounds keep the paper's
/// proportions (`alpha_lo = 5/12 alpha_des`) and satisfy the condition under (10) with
/// equality: `alpha_hi = alpha_des + (alpha_des - alpha_lo) / (n - 1)`.
///
/// Up to 12 robots the scene is the paper's. Beyond, the desired radius grows
/// ([`ring_radius`]) by a factor `k = r_des / 5` and the scene with it: the sensing range
/// stays 25 m beyond `r_des`, the obstacles' positions about the target's start are
/// stretched by `k` at their own speeds ([`crate::motion::Motion::stretched_about`]),
/// and the encircling rate is set for the paper's leader speed of 2.5 m/s, or less where
/// the funnel is narrow: the condition under (10) leaves the followers only
/// `(alpha_des - alpha_lo) / (n - 1)` above `alpha_des`, the funnel's limit is half of
/// that, and the followers hold the leader's speed by pressing against the funnel; the
/// speed is capped at 150 times the funnel's width in arc length (1.5 times the paper's
/// ratio) so that the law's stiffness there stays stable at the paper's step. Robots
/// start within 1.25 m of the desired circle, with deterministic, bounded offsets in
/// radius, angle and heading.
pub fn ring_scenario(n: usize) -> Scenario {
    let mut s = paper_section4();
    s.name = format!("ring-{n}");
    s.leader = Some(n);
    let des = TAU / n.max(1) as f64;
    let min = des * 5.0 / 12.0;
    let slack = if n > 1 { (des - min) / (n as f64 - 1.0) } else { 0.0 };
    s.constraints.desired_angle = des;
    s.constraints.angle_min = min;
    s.constraints.angle_max = des + slack;
    // The funnel's final width must stay inside the (narrower, for large n) upper bound.
    if slack > 0.0 {
        s.funnel.limit = s.funnel.limit.min(slack / 2.0);
    }
    let radius = 0.5;
    let target = s.target.motion.position(0.0);
    let r_des = ring_radius(n.max(2), radius, s.safety.distance);
    let k = r_des / s.constraints.desired_radius;
    s.constraints.desired_radius = r_des;
    s.constraints.sensing_range = r_des + RANGE_BEYOND;
    // The followers hold the leader's speed by pressing e_alpha against the funnel, where
    // the barrier's stiffness grows with speed over the funnel's width in arc length: keep
    // it within 1.5 times the paper's (2.5 m/s against 0.005 rad at 5 m) so that the law
    // stays stable at the paper's step.
    let speed = (s.gains.encircling_rate * 5.0).min(STIFFNESS * s.funnel.limit * r_des);
    s.gains.encircling_rate = speed / r_des;
    for o in &mut s.obstacles {
        o.motion = o.motion.stretched_about(target, k);
    }
    let direction = s.direction.sign();
    let d = s.sensor_offset;
    // Angle offsets stay within a third of the tighter side of the hard bounds.
    let spread = slack.min(des - min) / 3.0;
    s.robots = (0..n)
        .map(|i| {
            let k = i as f64;
            let rho = r_des + START_SPREAD * (1.7 * k + 0.3).sin();
            // Next neighbour lies `des` behind against the direction of motion.
            let bearing = 0.5 - direction * (k * des + spread * (2.3 * k).sin());
            let heading = 2.0 * (0.9 * k).cos();
            let sensor = target + rho * Vec2::new(bearing.cos(), bearing.sin());
            let body = sensor - (sensor_point(&Vec2::zeros(), heading, d));
            RobotSpec::at([body.x, body.y, heading], radius)
        })
        .collect();
    s
}
