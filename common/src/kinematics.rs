//! Exact sampled-data update of the unicycle (1) under a held command.

use crate::Vec2;
use serde::{Deserialize, Serialize};

/// Pose `(p_i, theta_i)` of (1); `theta` is not wrapped (it accumulates turns).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose {
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }
}

/// `sin(x)/x`, exact to rounding also near 0.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

/// Position change of (1) over `dt` with `v`, `omega` held:
/// `dp = v dt sinc(omega dt / 2) [cos(theta + omega dt/2), sin(theta + omega dt/2)]`.
///
/// where:
/// - `theta`: heading at the start of the step (rad)
/// - `v` (m/s), `omega` (rad/s): the held inputs; `dt` (s)
pub fn position_change(theta: f64, v: f64, omega: f64, dt: f64) -> Vec2 {
    let half = 0.5 * omega * dt;
    let mid = theta + half;
    v * dt * sinc(half) * Vec2::new(mid.cos(), mid.sin())
}

/// Exact update of (1) over `dt` with `v`, `omega` held.
pub fn unicycle_step(pose: &Pose, v: f64, omega: f64, dt: f64) -> Pose {
    let dp = position_change(pose.theta, v, omega, dt);
    Pose { x: pose.x + dp.x, y: pose.y + dp.y, theta: pose.theta + omega * dt }
}

/// Exact change of the sensor point `p_si = p_i + d [cos theta, sin theta]` over `dt`
/// with `v`, `omega` held: the integral of (2).
///
/// where `d` is the sensor offset (m); other symbols as in [`position_change`].
pub fn sensor_point_change(theta: f64, v: f64, omega: f64, dt: f64, offset: f64) -> Vec2 {
    let end = theta + omega * dt;
    position_change(theta, v, omega, dt) + offset * Vec2::new(end.cos() - theta.cos(), end.sin() - theta.sin())
}

/// A robot's input limits as the world applies them to every command: `v` and `omega`
/// clamped to `max_speed` (m/s) and `max_turn_rate` (rad/s), then both scaled down
/// together until the sensor point's speed `sqrt(v^2 + (d omega)^2)` is at most `cap`
/// (m/s; the safety layer's `V`, when it is on).
///
/// where `d = offset` is the sensor offset (m).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InputLimits {
    pub max_speed: Option<f64>,
    pub max_turn_rate: Option<f64>,
    pub cap: Option<f64>,
    pub offset: f64,
}

impl InputLimits {
    /// `(v, omega)` within the limits.
    pub fn apply(&self, (mut v, mut omega): (f64, f64)) -> (f64, f64) {
        if let Some(m) = self.max_speed {
            v = v.clamp(-m, m);
        }
        if let Some(m) = self.max_turn_rate {
            omega = omega.clamp(-m, m);
        }
        let squared = v * v + (self.offset * omega).powi(2);
        if let Some(cap) = self.cap.filter(|cap| squared > cap * cap) {
            let scale = cap / squared.sqrt();
            v *= scale;
            omega *= scale;
        }
        (v, omega)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::geometry::{input_map, sensor_point};

    #[test]
    fn exact_step_matches_fine_euler_integration() {
        for &(v, w) in &[(1.0, 0.0), (0.7, 2.0), (-0.3, -5.0), (2.0, 1e-9)] {
            let start = Pose { x: 1.0, y: -2.0, theta: 0.4 };
            let dt = 0.05;
            let exact = unicycle_step(&start, v, w, dt);
            let mut p = start;
            let n = 100_000;
            for _ in 0..n {
                let h = dt / n as f64;
                p = Pose { x: p.x + v * p.theta.cos() * h, y: p.y + v * p.theta.sin() * h, theta: p.theta + w * h };
            }
            assert!((exact.x - p.x).abs() < 1e-6 && (exact.y - p.y).abs() < 1e-6, "{v} {w}");
            // The Euler loop adds 1e5 rounded increments to theta.
            assert!((exact.theta - p.theta).abs() < 1e-9);
        }
    }

    #[test]
    fn sensor_point_change_is_integral_of_2() {
        let (theta, v, w, dt, d) = (0.4, 0.9, -1.7, 0.03, 0.2);
        let start = Pose { x: 0.0, y: 0.0, theta };
        let end = unicycle_step(&start, v, w, dt);
        let want = sensor_point(&end.position(), end.theta, d) - sensor_point(&start.position(), theta, d);
        let got = sensor_point_change(theta, v, w, dt, d);
        assert!((want - got).norm() < 1e-14);
        // Derivative at dt -> 0 is H_i u_i (2).
        let h = 1e-7;
        let rate = sensor_point_change(theta, v, w, h, d) / h;
        assert!((rate - input_map(theta, d, v, w)).norm() < 1e-6);
    }
}
