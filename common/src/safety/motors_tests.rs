//! The safety layer with real motors: a lag, acceleration limits and a scale error of the
//! wheels and the odometry, simulated as the world does.

use super::*;
use crate::actuation::Motors;
use crate::kinematics::{unicycle_step, Pose};
use crate::math::geometry::sensor_point;
use crate::math::motors::{brake, respond};
use crate::msg::world_to_agent::SensedDisc;
use proptest::prelude::*;

fn params(hold: f64, speed_bound: f64, motors: Motors) -> FilterParams {
    FilterParams { motors, ..FilterParams::for_tests(hold, speed_bound) }
}

/// The command as the world's motors turn it: scaled by the wheels' factor, then within
/// the speed bound (both inputs scaled, as the world does).
fn wheels(k: f64, (v, omega): (f64, f64), d: f64, bound: f64) -> (f64, f64) {
    let (v, omega) = (k * v, k * omega);
    let speed = (v * v + (d * omega).powi(2)).sqrt();
    if speed > bound {
        (v * bound / speed, omega * bound / speed)
    } else {
        (v, omega)
    }
}

/// A robot heading straight at a disc at 1 m/s, asked for 1.5 m/s, its motors limited to
/// 2 m/s^2: with ideal motors the filter lets it speed up; with the limit it allows less,
/// for the coast after a hard brake at the expiry and the disc's approach meanwhile.
#[test]
fn an_acceleration_limited_robot_is_allowed_less() {
    let limited = Motors { max_accel: Some(2.0), ..Default::default() };
    let mut reading = SensorReading::empty(1, 100, 1.0, 0.0);
    reading.proximity[0] = SensedDisc { offset: [2.55, 0.0], radius: 0.5 };
    reading.proximity_count = 1;
    reading.odometry = [1.0, 0.0];
    let far = |m| FilterParams { range: 3.0, ..params(0.01, 2.0, m) };
    let ideal = SafetyLayer::new(far(Motors::default()), 100).apply(&reading, Horizon::default(), (1.5, 0.0));
    let real = SafetyLayer::new(far(limited), 100).apply(&reading, Horizon::default(), (1.5, 0.0));
    assert_eq!(ideal.action, Action::Kept, "{ideal:?}");
    // Room 1.5 m less V H = 0.02 m; the arc 0.01 v; the ramp from 1 m/s strays from it by
    // (v - 1) H - (v - 1)^2... bounded by (v - 1) 0.01 - 1e-4; the hard brake from v: v^2 / 4
    // of coast and v / 2 s in which the disc comes V v / 2 = v closer. v^2 / 4 + 1.02 v <=
    // 1.4901: v <= 1.14150 m/s.
    assert!(matches!(real.action, Action::Avoided | Action::Searched), "{real:?}");
    assert!((real.v - 1.14150).abs() < 1e-4, "{real:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Motors within their declared model (any lag, acceleration limits and scale error up
    /// to the bound; the true velocity anywhere the odometry allows), discs coming straight
    /// at the robot until it has stopped, at V or, for the obstacles (which the obstacle
    /// sensor reports too), at their bound W, on a fresh reading (lockstep) or a stale
    /// one (the new command starts anywhere up to `A` s after the reading, the motors
    /// heading for the command in flight until then, and runs to its expiry at `A + H`):
    /// unless the filter brakes, every true clearance stays above the safety distance over
    /// the window and the hard brake after it expires.
    #[test]
    fn the_filter_keeps_true_gaps_with_real_motors(
        heading in -3.2f64..3.2,
        lag in 0.0f64..0.1, a in proptest::option::of(1.0f64..20.0), alpha in proptest::option::of(5.0f64..100.0),
        eps in 0.0f64..0.2, scale in -1.0f64..1.0,
        odometry in (-1.0f64..1.0, -3.0f64..3.0),
        inflight in (-1.5f64..1.5, -5.0f64..5.0),
        v in -2.0f64..2.0, omega in -10.0f64..10.0,
        hold_exp in -2.5f64..-1.3,
        age_share in prop_oneof![Just(0.0), 0.0f64..2.0], start_share in 0.0f64..1.0,
        bound in 1.0f64..3.0, obstacle_share in 0.05f64..1.0,
        raw in proptest::collection::vec((-3.2f64..3.2, 0.0f64..1.0, 0.1f64..1.0, any::<bool>()), 1..4),
    ) {
        let hold = 10f64.powf(hold_exp);
        let motors = Motors { lag, max_accel: a, max_angular_accel: alpha, scale_error: eps };
        let slow = obstacle_share * bound;
        let p = FilterParams { range: 2.0, obstacle_speed_bound: slow, ..params(hold, bound, motors) };
        let mut layer = SafetyLayer::new(p, 100);
        layer.sent(0, Certificate { start_by: 1, valid_until: 1_000_000 }, inflight.0, inflight.1);
        let age = age_share * hold;
        let mut reading = SensorReading::empty(1, 500, 50.0, heading);
        reading.odometry = [odometry.0, odometry.1];
        let mut discs = Vec::new();
        for (j, &(b, gap, r, obstacle)) in raw.iter().enumerate() {
            let n = Vec2::new(b.cos(), b.sin());
            let c = n * (p.radius + r + p.distance + gap);
            reading.proximity[j] = SensedDisc { offset: c.into(), radius: r };
            if obstacle {
                reading.obstacles[reading.obstacle_count as usize] = SensedDisc { offset: c.into(), radius: r };
                reading.obstacle_count += 1;
            }
            discs.push((c, r, -n * if obstacle { slow } else { bound }));
        }
        reading.proximity_count = raw.len() as u8;
        let out = layer.apply(&reading, Horizon { age, extra: 0.0 }, (v, omega));
        if out.action == Action::Braked {
            return Ok(());
        }
        let k = 1.0 + eps * scale;
        let dt = hold / 400.0;
        let start = (start_share * age / dt).round() as usize;
        let expiry = ((age + hold) / dt).round() as usize;
        let (before, after) = (wheels(k, inflight, p.offset, bound), wheels(k, (out.v, out.omega), p.offset, bound));
        let mut x = (k * odometry.0, k * odometry.1);
        let mut pose = Pose { x: 0.0, y: 0.0, theta: heading };
        let me0 = sensor_point(&pose.position(), pose.theta, p.offset);
        pose.x -= me0.x;
        pose.y -= me0.y;
        for i in 1..=200_000 {
            x = if i <= start {
                respond(&motors, x, before, dt)
            } else if i <= expiry {
                respond(&motors, x, after, dt)
            } else {
                brake(&motors, x, dt)
            };
            pose = unicycle_step(&pose, x.0, x.1, dt);
            let t = i as f64 * dt;
            let me = sensor_point(&pose.position(), pose.theta, p.offset);
            for &(c, r, w) in &discs {
                let clearance = (c + w * t - me).norm() - p.radius - r;
                if c.norm() - p.radius - r - p.distance >= 0.0 {
                    prop_assert!(clearance >= p.distance - 1e-9, "{out:?}: clearance {clearance} at step {i} (start {start}, expiry {expiry})");
                }
            }
            if i > expiry && x == (0.0, 0.0) {
                break;
            }
        }
    }
}
