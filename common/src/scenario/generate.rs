//! Scenarios for any number of robots, built from the paper's parameters.

use super::{paper_section4, RobotSpec, Scenario};
use crate::math::geometry::sensor_point;
use crate::Vec2;
use std::f64::consts::TAU;

/// A valid scenario for `n >= 2` robots with the paper's target, obstacles, gains and
/// radii. Desired angles are `2 pi / n`; the angle bounds keep the paper's proportions
/// (`alpha_lo = 5/12 alpha_des`) and satisfy the condition under (10) with equality:
/// `alpha_hi = alpha_des + (alpha_des - alpha_lo) / (n - 1)`. Robots start on a ring
/// around the target with deterministic, bounded offsets in radius, angle and heading.
pub fn ring_scenario(n: usize) -> Scenario {
    let mut s = paper_section4();
    s.name = format!("ring-{n}");
    s.leader = Some(n);
    let des = TAU / n as f64;
    let min = des * 5.0 / 12.0;
    let slack = if n > 1 { (des - min) / (n as f64 - 1.0) } else { 0.0 };
    s.constraints.desired_angle = des;
    s.constraints.angle_min = min;
    s.constraints.angle_max = des + slack;
    // The funnel's final width must stay inside the (narrower, for large n) upper bound.
    if slack > 0.0 {
        s.funnel.limit = s.funnel.limit.min(slack / 4.0);
    }
    let target = s.target.motion.position(0.0);
    let direction = s.direction.sign();
    let r_des = s.constraints.desired_radius;
    let d = s.sensor_offset;
    // Angle offsets stay within a third of the tighter side of the hard bounds.
    let spread = slack.min(des - min) / 3.0;
    s.robots = (0..n)
        .map(|i| {
            let k = i as f64;
            let radius = r_des * (1.0 + 0.25 * (1.7 * k + 0.3).sin());
            // Next neighbour lies `des` behind against the direction of motion.
            let bearing = 0.5 - direction * (k * des + spread * (2.3 * k).sin());
            let heading = 2.0 * (0.9 * k).cos();
            let sensor = target + radius * Vec2::new(bearing.cos(), bearing.sin());
            let body = sensor - (sensor_point(&Vec2::zeros(), heading, d));
            RobotSpec { pose: [body.x, body.y, heading], radius: 0.5, desired_radius: None, desired_angle: None, angle_min: None, angle_max: None }
        })
        .collect();
    s
}
