use super::*;
use crate::kinematics::{unicycle_step, Pose};
use crate::math::geometry::sensor_point;
use proptest::prelude::*;

fn motors(lag: f64, a: Option<f64>, alpha: Option<f64>) -> Motors {
    Motors { lag, max_accel: a, max_angular_accel: alpha, scale_error: 0.0 }
}

#[test]
fn a_lag_alone_is_the_exact_first_order_response() {
    let m = motors(0.05, None, None);
    let mut x = (0.0, 0.0);
    for _ in 0..1000 {
        x = respond(&m, x, (2.0, -1.0), 1e-4);
    }
    // After 0.1 s = 2 tau: 1 - e^-2 of the way.
    let share = 1.0 - (-2.0f64).exp();
    assert!((x.0 - 2.0 * share).abs() < 1e-12 && (x.1 + share).abs() < 1e-12, "{x:?}");
}

#[test]
fn rate_limits_alone_ramp_both_inputs_together() {
    let m = motors(0.0, Some(2.0), Some(10.0));
    let mut x = (0.0, 0.0);
    // v needs 0.5 s at 2 m/s^2, omega 0.1 s at 10 rad/s^2: both take 0.5 s, on a line.
    for k in 1..=5000 {
        x = respond(&m, x, (1.0, 1.0), 1e-4);
        if k == 2500 {
            assert!((x.0 - 0.5).abs() < 1e-9 && (x.1 - 0.5).abs() < 1e-9, "{x:?}");
        }
    }
    assert!((x.0 - 1.0).abs() < 1e-12 && (x.1 - 1.0).abs() < 1e-12, "{x:?}");
    assert_eq!(respond(&Motors::default(), (0.3, 0.1), (1.0, 2.0), 1e-4), (1.0, 2.0), "ideal motors: at once");
}

#[test]
fn the_gap_integral_agrees_with_quadrature_and_its_limit() {
    for (lag, a) in [(0.05, Some(1.0)), (0.0, Some(2.0)), (0.1, None), (0.02, Some(50.0))] {
        let m = motors(lag, a, None);
        for gap in [0.01, 0.5, 3.0] {
            let gamma = normalised_gap(&m, gap, 0.0);
            // The world's own steps, relative gap.
            let (dt, mut x, mut sum) = (1e-5, (0.0, 0.0), 0.0);
            for _ in 0..200_000 {
                x = respond(&m, x, (gap, 0.0), dt);
                sum += (gap - x.0) / gap * dt;
            }
            let bound = gap_integral(&m, gamma, 2.0);
            assert!(sum <= bound + 1e-12 && bound - sum < 1e-3 * bound + 2.0 * dt, "lag {lag} a {a:?} gap {gap}: {sum} vs {bound}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The world's motors (a lag, rate limits, a scale error), from any state in the box,
    /// under a command held for `t` s and then braked hard to a stop: the sensor point
    /// never strays from the commanded arc by more than the excursion over the hold, ends
    /// no farther from where the arc ends than that, and stops within its stop time.
    #[test]
    fn the_true_path_stays_within_the_excursion_of_the_commanded_arc(
        lag in 0.0f64..0.1, a in proptest::option::of(0.5f64..20.0), alpha in proptest::option::of(1.0f64..60.0),
        eps in 0.0f64..0.2, scale in -1.0f64..1.0,
        v0 in -2.0f64..2.0, w0 in -5.0f64..5.0, spread in 0.0f64..0.5,
        v in -2.0f64..2.0, omega in -5.0f64..5.0,
        theta in -3.2f64..3.2, t in 0.005f64..0.3,
    ) {
        let m = Motors { lag, max_accel: a, max_angular_accel: alpha, scale_error: eps };
        let d = 0.2;
        let start = VelocityBox { v: (v0 - spread, v0 + spread), omega: (w0 - spread, w0 + spread) };
        let cap = f64::INFINITY;
        let k = 1.0 + eps * scale;
        let dt = 1e-4;
        let steps = (t / dt).round() as usize;
        let t = steps as f64 * dt;
        let Excursion { stray: e, stop } = excursion(&m, d, &start, (v, omega), t, cap);
        // A corner of the box, the farthest from the command.
        let mut x = (if (v - start.v.0).abs() > (v - start.v.1).abs() { start.v.0 } else { start.v.1 }, start.omega.0);
        let (mut truth, mut arc) = (Pose { x: 0.0, y: 0.0, theta }, Pose { x: 0.0, y: 0.0, theta });
        let at = |p: &Pose| sensor_point(&p.position(), p.theta, d);
        for _ in 0..steps {
            x = respond(&m, x, (k * v, k * omega), dt);
            truth = unicycle_step(&truth, x.0, x.1, dt);
            arc = unicycle_step(&arc, v, omega, dt);
            prop_assert!((at(&truth) - at(&arc)).norm() <= e + 1e-9, "{} > {e}", (at(&truth) - at(&arc)).norm());
        }
        let end = at(&arc);
        let mut braking = 0.0;
        while x != (0.0, 0.0) {
            x = brake(&m, x, dt);
            truth = unicycle_step(&truth, x.0, x.1, dt);
            braking += dt;
            prop_assert!(braking <= stop + dt * 1.5, "still moving {braking} s after the expiry, stop time {stop}");
        }
        prop_assert!((at(&truth) - end).norm() <= e + 1e-9, "after the brake {} > {e}", (at(&truth) - end).norm());
    }
}
