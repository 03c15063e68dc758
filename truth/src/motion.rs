//! Parametric motions of the target and the obstacles: closed-form positions of time, so
//! the world samples them exactly at every step.

use crate::Vec2;
use serde::{Deserialize, Serialize};

/// How a body moves; `t` is simulated time in s, positions in m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Motion {
    /// `p(t) = position`.
    Static { position: [f64; 2] },
    /// `p(t) = position + velocity t`.
    ConstantVelocity { position: [f64; 2], velocity: [f64; 2] },
    /// Velocity `v(t) = mean_velocity + amplitude sin(angular_frequency t + phase)`
    /// per axis (the paper's target: `v0 = [a, b sin(c t)]`), so
    /// `p(t) = position + mean_velocity t + amplitude (cos(phase) - cos(angular_frequency t + phase)) / angular_frequency`.
    SinusoidalVelocity {
        position: [f64; 2],
        mean_velocity: [f64; 2],
        amplitude: [f64; 2],
        angular_frequency: f64,
        #[serde(default)]
        phase: f64,
    },
    /// `p(t) = center + radius [cos(phase + angular_velocity t), sin(phase + angular_velocity t)]`;
    /// a negative `angular_velocity` (rad/s) turns clockwise.
    Circular { center: [f64; 2], radius: f64, angular_velocity: f64, phase: f64 },
}

impl Motion {
    /// Position at time `t`.
    pub fn position(&self, t: f64) -> Vec2 {
        match *self {
            Motion::Static { position } => Vec2::from(position),
            Motion::ConstantVelocity { position, velocity } => Vec2::from(position) + Vec2::from(velocity) * t,
            Motion::SinusoidalVelocity { position, mean_velocity, amplitude, angular_frequency, phase } => {
                let swing = (phase.cos() - (angular_frequency * t + phase).cos()) / angular_frequency;
                Vec2::from(position) + Vec2::from(mean_velocity) * t + Vec2::from(amplitude) * swing
            }
            Motion::Circular { center, radius, angular_velocity, phase } => {
                let a = phase + angular_velocity * t;
                Vec2::from(center) + radius * Vec2::new(a.cos(), a.sin())
            }
        }
    }

    /// Velocity at time `t` (m/s): used by the monitor and the tests, never by an agent.
    pub fn velocity(&self, t: f64) -> Vec2 {
        match *self {
            Motion::Static { .. } => Vec2::zeros(),
            Motion::ConstantVelocity { velocity, .. } => Vec2::from(velocity),
            Motion::SinusoidalVelocity { mean_velocity, amplitude, angular_frequency, phase, .. } => {
                Vec2::from(mean_velocity) + Vec2::from(amplitude) * (angular_frequency * t + phase).sin()
            }
            Motion::Circular { radius, angular_velocity, phase, .. } => {
                let a = phase + angular_velocity * t;
                radius * angular_velocity * Vec2::new(-a.sin(), a.cos())
            }
        }
    }

    /// Every number of the motion with its field name, for validation.
    pub fn numbers(&self) -> Vec<(&'static str, f64)> {
        let mut out = Vec::new();
        let mut pair = |n: &'static str, v: [f64; 2]| {
            out.push((n, v[0]));
            out.push((n, v[1]));
        };
        match *self {
            Motion::Static { position } => pair("position", position),
            Motion::ConstantVelocity { position, velocity } => {
                pair("position", position);
                pair("velocity", velocity);
            }
            Motion::SinusoidalVelocity { position, mean_velocity, amplitude, angular_frequency, phase } => {
                pair("position", position);
                pair("mean_velocity", mean_velocity);
                pair("amplitude", amplitude);
                out.push(("angular_frequency", angular_frequency));
                out.push(("phase", phase));
            }
            Motion::Circular { center, radius, angular_velocity, phase } => {
                pair("center", center);
                out.push(("radius", radius));
                out.push(("angular_velocity", angular_velocity));
                out.push(("phase", phase));
            }
        }
        out
    }

    /// The largest speed the motion ever reaches (m/s): an upper bound for
    /// `|velocity(t)|` over all `t`.
    pub fn top_speed(&self) -> f64 {
        match *self {
            Motion::Static { .. } => 0.0,
            Motion::ConstantVelocity { velocity, .. } => Vec2::from(velocity).norm(),
            Motion::SinusoidalVelocity { mean_velocity, amplitude, .. } => {
                Vec2::new(mean_velocity[0].abs() + amplitude[0].abs(), mean_velocity[1].abs() + amplitude[1].abs()).norm()
            }
            Motion::Circular { radius, angular_velocity, .. } => (radius * angular_velocity).abs(),
        }
    }

    /// An upper bound for `|velocity(t)|` over `t0 <= t <= t1` (s): at most
    /// [`Motion::top_speed`], and tighter over a short interval for a sinusoidal
    /// velocity, whose phase moves by only `|angular_frequency| (t1 - t0)` there.
    ///
    /// For each axis `|m + a sin(theta)| <= |m + a sin(theta_c)| + |a| |w| (t1 - t0) / 2`,
    /// with `theta_c` the phase at the interval's middle (sin is 1-Lipschitz), where `m`,
    /// `a` are the axis's mean velocity and amplitude (m/s) and `w` the angular frequency
    /// (rad/s).
    pub fn speed_bound(&self, t0: f64, t1: f64) -> f64 {
        match *self {
            Motion::SinusoidalVelocity { mean_velocity, amplitude, angular_frequency, phase, .. } => {
                let centre = angular_frequency * 0.5 * (t0 + t1) + phase;
                let swing = (angular_frequency * (t1 - t0)).abs() * 0.5;
                let axis = |k: usize| {
                    let near = (mean_velocity[k] + amplitude[k] * centre.sin()).abs() + amplitude[k].abs() * swing;
                    near.min(mean_velocity[k].abs() + amplitude[k].abs())
                };
                Vec2::new(axis(0), axis(1)).norm()
            }
            _ => self.top_speed(),
        }
    }

    /// The same motion with its geometry stretched by `factor` about `origin` and its
    /// speeds kept: positions `origin + factor (p - origin)`, a circle's radius times
    /// `factor` and its angular velocity over `factor`. (Sinusoidal velocities are kept
    /// as they are: their swing is not a length of the scene.)
    pub fn stretched_about(&self, origin: Vec2, factor: f64) -> Motion {
        let at = |p: [f64; 2]| -> [f64; 2] { (origin + factor * (Vec2::from(p) - origin)).into() };
        match *self {
            Motion::Static { position } => Motion::Static { position: at(position) },
            Motion::ConstantVelocity { position, velocity } => Motion::ConstantVelocity { position: at(position), velocity },
            Motion::SinusoidalVelocity { position, mean_velocity, amplitude, angular_frequency, phase } => {
                Motion::SinusoidalVelocity { position: at(position), mean_velocity, amplitude, angular_frequency, phase }
            }
            Motion::Circular { center, radius, angular_velocity, phase } => {
                Motion::Circular { center: at(center), radius: radius * factor, angular_velocity: angular_velocity / factor, phase }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_velocity(m: Motion) {
        for t in [0.0, 1.0, 37.5, 125.0] {
            let h = 1e-5;
            let fd = (m.position(t + h) - m.position(t - h)) / (2.0 * h);
            assert!((fd - m.velocity(t)).norm() < 1e-7, "{m:?} at {t}");
        }
    }

    #[test]
    fn positions_integrate_velocities() {
        check_velocity(Motion::ConstantVelocity { position: [53.0, 19.0], velocity: [0.0, -0.6] });
        check_velocity(Motion::SinusoidalVelocity {
            position: [5.0, 5.0],
            mean_velocity: [0.2, 0.0],
            amplitude: [0.0, 0.2],
            angular_frequency: 0.05,
            phase: 0.3,
        });
        check_velocity(Motion::Circular { center: [30.0, -49.5], radius: 49.5, angular_velocity: -0.00628, phase: 2.35 });
    }

    /// The paper's obstacle 2: from (-5, 35(1 - sqrt 2)) with velocity
    /// `7 sqrt2 pi/100 [cos(2 pi t/1000 - pi/4), -sin(2 pi t/1000 - pi/4)]`.
    #[test]
    fn circular_motion_reproduces_paper_obstacle_2() {
        use std::f64::consts::{PI, SQRT_2};
        let r = 35.0 * SQRT_2;
        let m = Motion::Circular { center: [30.0, -r], radius: r, angular_velocity: -2.0 * PI / 1000.0, phase: 0.75 * PI };
        let p = m.position(0.0);
        assert!((p - Vec2::new(-5.0, 35.0 * (1.0 - SQRT_2))).norm() < 1e-12);
        for t in [0.0, 50.0, 125.0, 400.0] {
            let a = 2.0 * PI / 1000.0 * t - PI / 4.0;
            let want = 7.0 * SQRT_2 * PI / 100.0 * Vec2::new(a.cos(), -a.sin());
            assert!((m.velocity(t) - want).norm() < 1e-12);
        }
    }

    #[test]
    fn speed_bound_holds_over_every_interval_against_dense_sampling() {
        let motions = [
            Motion::Static { position: [1.0, 2.0] },
            Motion::ConstantVelocity { position: [53.0, 19.0], velocity: [0.3, -0.6] },
            Motion::SinusoidalVelocity { position: [5.0, 5.0], mean_velocity: [0.2, 0.0], amplitude: [0.0, 0.2], angular_frequency: 0.05, phase: 0.0 },
            Motion::SinusoidalVelocity { position: [0.0, 0.0], mean_velocity: [-0.4, 0.1], amplitude: [1.5, -0.7], angular_frequency: 40.0, phase: 1.1 },
            Motion::Circular { center: [30.0, -49.5], radius: 49.5, angular_velocity: -0.00628, phase: 2.35 },
        ];
        for m in motions {
            for (t0, len) in [(0.0, 1e-4), (3.7, 0.01), (10.0, 0.3), (125.0, 5.0), (-2.0, 40.0)] {
                let bound = m.speed_bound(t0, t0 + len);
                assert!(bound <= m.top_speed() + 1e-15, "{m:?}: never looser than the top speed");
                let mut sampled: f64 = 0.0;
                for k in 0..=2000 {
                    let t = t0 + len * k as f64 / 2000.0;
                    sampled = sampled.max(m.velocity(t).norm());
                }
                assert!(sampled <= bound + 1e-12, "{m:?} over [{t0}, {}]: {sampled} > {bound}", t0 + len);
            }
        }
        // Over a short interval the sinusoid's bound is near its speed there, not its top.
        let m = motions[3];
        assert!(m.speed_bound(0.0, 1e-4) < 0.9 * m.top_speed());
    }

    #[test]
    fn top_speed_bounds_every_velocity_and_stretching_keeps_speeds() {
        let motions = [
            Motion::Static { position: [1.0, 2.0] },
            Motion::ConstantVelocity { position: [53.0, 19.0], velocity: [0.3, -0.6] },
            Motion::SinusoidalVelocity { position: [5.0, 5.0], mean_velocity: [0.2, -0.1], amplitude: [0.1, 0.2], angular_frequency: 0.05, phase: 0.3 },
            Motion::Circular { center: [30.0, -49.5], radius: 49.5, angular_velocity: -0.00628, phase: 2.35 },
        ];
        let origin = Vec2::new(5.0, 5.0);
        for m in motions {
            let stretched = m.stretched_about(origin, 3.0);
            for k in 0..400 {
                let t = k as f64 * 0.5;
                assert!(m.velocity(t).norm() <= m.top_speed() + 1e-12, "{m:?} at {t}");
                if !matches!(m, Motion::Circular { .. }) {
                    assert!((stretched.velocity(t) - m.velocity(t)).norm() < 1e-12, "{m:?}");
                }
            }
            assert!((stretched.top_speed() - m.top_speed()).abs() < 1e-12, "{m:?}");
            let from = |x: &Motion| x.position(0.0) - origin;
            assert!((from(&stretched) - 3.0 * from(&m)).norm() < 1e-9, "{m:?}");
        }
    }
}
