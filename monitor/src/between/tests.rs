use super::*;
use proptest::prelude::*;

fn path(pose: (f64, f64, f64), v: f64, omega: f64) -> RobotPath {
    RobotPath { start: Pose { x: pose.0, y: pose.1, theta: pose.2 }, v, omega, offset: 0.2, radius: 0.5 }
}

/// The smallest of `samples + 1` evenly spaced clearances over `[0, h]`.
fn dense_min(pair: &Pair<'_>, h: f64, samples: usize) -> f64 {
    (0..=samples).map(|k| pair.clearance(h * k as f64 / samples as f64)).fold(f64::INFINITY, f64::min)
}

#[test]
fn the_lipschitz_bound_is_where_the_two_cones_meet() {
    let b = Ends { h: 1.0, c0: 1.0, c1: 1.0 }.bound(4.0);
    assert_eq!(b, Bound { lower: -1.0, tau: 0.5 });
    let b = Ends { h: 1.0, c0: 3.0, c1: 1.0 }.bound(2.0);
    assert_eq!(b, Bound { lower: 1.0, tau: 1.0 }, "a clearance falling at full speed ends lowest");
    assert_eq!(Ends { h: 0.1, c0: 0.3, c1: 0.2 }.bound(0.0).lower, 0.25);
}

#[test]
fn a_fast_obstacle_through_a_slow_robot_between_two_steps_is_a_contact() {
    // The robot stands at the origin (sensor point at (0.2, 0)); the obstacle of radius
    // 0.3 crosses it at 20 m/s, 2 m to the left at t_k and 2 m to the right at t_k + h.
    let motion = Motion::ConstantVelocity { position: [-1.8 - 20.0 * 10.0, 0.0], velocity: [20.0, 0.0] };
    let pair = Pair { me: path((0.0, 0.0, 0.0), 0.1, 0.0), other: Body::Moving { motion: &motion, radius: 0.3 }, t_k: 10.0 };
    let h = 0.2;
    assert!(pair.clearance(0.0) > 1.0 && pair.clearance(h) > 1.0, "both step instants are clear");
    let c = certify(&pair, h);
    match c.finding {
        Finding::Contact { tau, clearance } => {
            assert!(clearance < 0.0 && (pair.clearance(tau) - clearance).abs() < 1e-12);
            assert!(c.bound.lower <= clearance);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_clear_pass_is_proven_clear_with_a_bound_below_its_true_minimum() {
    let motion = Motion::ConstantVelocity { position: [-1.8 - 20.0 * 10.0, 2.0], velocity: [20.0, 0.0] };
    let pair = Pair { me: path((0.0, 0.0, 0.0), 0.1, 0.0), other: Body::Moving { motion: &motion, radius: 0.3 }, t_k: 10.0 };
    let c = certify(&pair, 0.2);
    assert_eq!(c.finding, Finding::Clear);
    let truth = dense_min(&pair, 0.2, 20_000);
    assert!(c.bound.lower <= truth && c.bound.lower >= 0.0, "{c:?} {truth}");
    // The first-order bound proves it at once, if loosely: 2 evaluations, the ends.
    assert_eq!(c.evaluations, 2);
}

#[test]
fn a_pass_that_grazes_within_rounding_is_unresolved_not_clear() {
    // Two robots whose discs touch exactly at the middle of the step, in the limit.
    // Sensor points at (-0.8, 0) and (1.2, 1), head on at 1 m/s each: at tau = 1 s they
    // are 1 m apart sideways, r_a + r_b exactly.
    let a = path((-1.0, 0.0, 0.0), 1.0, 0.0);
    let b = path((1.4, 1.0, std::f64::consts::PI), 1.0, 0.0);
    let pair = Pair { me: a, other: Body::Robot(b), t_k: 0.0 };
    let c = certify(&pair, 2.0);
    assert_ne!(c.finding, Finding::Clear, "{c:?}");
    assert!(c.bound.lower <= dense_min(&pair, 2.0, 20_000));
}

/// A random other body within a few metres of the robot: another robot, or an obstacle
/// moving in a straight line or with a sinusoidal velocity.
#[derive(Debug, Clone, Copy)]
enum OtherSpec {
    Robot { dx: f64, dy: f64, theta: f64, v: f64, omega: f64 },
    Straight { dx: f64, dy: f64, vx: f64, vy: f64 },
    Sinus { dx: f64, dy: f64, amplitude: f64, frequency: f64 },
}

fn other_spec() -> impl Strategy<Value = OtherSpec> {
    let near = || (-3.0f64..3.0, -3.0f64..3.0);
    prop_oneof![
        (near(), -3.2f64..3.2, -3.0f64..3.0, -8.0f64..8.0).prop_map(|((dx, dy), theta, v, omega)| OtherSpec::Robot { dx, dy, theta, v, omega }),
        (near(), -20.0f64..20.0, -20.0f64..20.0).prop_map(|((dx, dy), vx, vy)| OtherSpec::Straight { dx, dy, vx, vy }),
        (near(), 0.0f64..5.0, 0.1f64..50.0).prop_map(|((dx, dy), amplitude, frequency)| OtherSpec::Sinus { dx, dy, amplitude, frequency }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// The certified bound is never above the densely sampled minimum, a contact the
    /// sampling sees is never called clear, and every contact reported is real.
    #[test]
    fn certified_bounds_agree_with_dense_sampling(
        theta in -3.2f64..3.2, v in -3.0f64..3.0, omega in -8.0f64..8.0,
        radius in 0.05f64..1.0, other_radius in 0.05f64..1.0,
        t_k in 0.0f64..200.0, h in 1e-4f64..0.5, spec in other_spec(),
    ) {
        let me = RobotPath { radius, ..path((1.0, -2.0, theta), v, omega) };
        let at = me.centre(0.0);
        let motion = match spec {
            OtherSpec::Straight { dx, dy, vx, vy } => Motion::ConstantVelocity { position: [at.x + dx - vx * t_k, at.y + dy - vy * t_k], velocity: [vx, vy] },
            OtherSpec::Sinus { dx, dy, amplitude, frequency } => Motion::SinusoidalVelocity {
                position: [at.x + dx, at.y + dy], mean_velocity: [0.5, -0.5], amplitude: [amplitude, -amplitude], angular_frequency: frequency, phase: 0.0,
            },
            OtherSpec::Robot { .. } => Motion::Static { position: [0.0, 0.0] },
        };
        let other = match spec {
            OtherSpec::Robot { dx, dy, theta, v, omega } => {
                Body::Robot(RobotPath { radius: other_radius, ..path((at.x + dx, at.y + dy, theta), v, omega) })
            }
            _ => Body::Moving { motion: &motion, radius: other_radius },
        };
        let pair = Pair { me, other, t_k };
        let c = certify(&pair, h);
        let sampled = dense_min(&pair, h, 2000);
        prop_assert!(c.bound.lower <= sampled + 1e-9, "{c:?} above the sampled minimum {sampled}");
        if sampled < 0.0 {
            prop_assert!(c.finding != Finding::Clear, "called clear, sampled {sampled}");
        }
        if let Finding::Contact { tau, clearance } = c.finding {
            prop_assert!(clearance < 0.0 && pair.clearance(tau) == clearance && (0.0..=h).contains(&tau));
        }
    }
}
