//! The sampled-data law (`[gains] law = "sampled"`): the paper's constraints (6), (10),
//! (11), (14), (18), kept by a law that plans each command over the hold `T` it is
//! actually held for, instead of evaluating the continuous law (26) at the hold's first
//! instant (which near a barrier's edge asks for more than one hold can carry: the paper's
//! law is only safe at about 1e-4 s, PAPER-NOTES section 4).
//!
//! At each control instant `k` the robot picks where its sensor point should be, relative
//! to the target, at the next instant `k + 1`, in polar coordinates about the target:
//!
//! - **distance**: `e_rho` decays by `a_rho = exp(-k1 T)` (the paper's `u_1 = -k1 g`
//!   linearised about `e = 0` is `e_rho' = -k1 e_rho`), kept within half of the room left
//!   to each bound of (6) and, for every sensed obstacle, below the orbit limit of (18)
//!   `rho_0c - r_c` at the next instant (its `rho_0c` extrapolated from the last two
//!   readings) by a tenth of the band between `rho_lo` and that limit ([`next_radius`]);
//! - **angle** (followers): `e_alpha` decays by `a_alpha = exp(-(k2 + 1) T)` (the paper's
//!   `u_2` linearised about `e = 0` at the funnel's limit), kept within half of the
//!   funnel (14) at the next instant ([`next_angle_error`]). The tangential speed that
//!   gets there is `u_t = rho_mid (Omega_next + (e_next - e) / T)` ([`tangential_speed`]),
//!   with `Omega_next` the next neighbour's angular rate about the target in the
//!   encircling sense, estimated from its bearing in the last two readings: the
//!   feed-forward the paper's followers lack (they sit pressed against the funnel's edge
//!   because nothing tells them how fast the neighbour moves);
//! - **the leader** keeps the paper's encircling speed `wbar rho`.
//!
//! The sensor point's displacement over the hold is then exact polar geometry plus the
//! observer's target velocity: `D = rho_next e(phi + dphi) - rho e(phi) + vhat_0 T`
//! ([`displacement`]), and the held `(v, omega)` that moves the sensor point by exactly
//! `D` over `T` along its arc is found by [`hold_inputs`].

use super::barrier::BarrierBounds;
use super::geometry::inverse_input_map;
use crate::kinematics::sensor_point_change;
use crate::Vec2;

/// Share of the room to a bound that one hold may use (the rest is kept).
pub const KEEP: f64 = 0.5;

/// Share of the band between `rho_lo` and an obstacle's orbit limit kept clear of the
/// limit.
pub const OBSTACLE_KEEP: f64 = 0.1;

/// The decay of an error over one hold of `hold` s at `rate` (1/s): `exp(-rate T)`.
pub fn decay(rate: f64, hold: f64) -> f64 {
    (-rate * hold).exp()
}

/// The included-angle error to reach at the next instant: `a e`, kept within
/// [`KEEP`] of the funnel `next` (its bounds at the next instant).
///
/// where `e` is `e_alpha` now (rad) and `a` the decay over the hold.
pub fn next_angle_error(e: f64, a: f64, next: BarrierBounds) -> f64 {
    (a * e).clamp(-(1.0 - KEEP) * next.lower, (1.0 - KEEP) * next.upper)
}

/// What bounds the distance `rho` at the next instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadialLimits {
    /// `rho_lo`, `rho_hi` of (6) (m).
    pub rho_min: f64,
    pub rho_max: f64,
    /// The desired radius `r_des` (m).
    pub desired: f64,
}

/// The distance to the target to reach at the next instant (m): `r_des + a e_rho`, within
/// [`KEEP`] of the room to each bound of (6) and below every `orbit_limits` entry
/// (`rho_0c - r_c` of a sensed obstacle at the next instant, m) by [`OBSTACLE_KEEP`] of the
/// band between `rho_lo` and that limit. When an obstacle leaves no such room, the middle
/// of what is left.
///
/// where `rho` is the distance now (m) and `a` the decay over the hold.
pub fn next_radius(rho: f64, a: f64, limits: RadialLimits, orbit_limits: impl IntoIterator<Item = f64>) -> f64 {
    let RadialLimits { rho_min, rho_max, desired } = limits;
    let want = desired + a * (rho - desired);
    // (6): at most half of the room to each bound (from outside: halfway back in).
    let low = if rho > rho_min { rho_min + (1.0 - KEEP) * (rho - rho_min) } else { rho_min + KEEP * (desired - rho_min) };
    let high = if rho < rho_max { rho_max - (1.0 - KEEP) * (rho_max - rho) } else { rho_max - KEEP * (rho_max - desired) };
    let (mut ceiling, mut tightest) = (high, f64::INFINITY);
    for limit in orbit_limits {
        ceiling = ceiling.min(limit - OBSTACLE_KEEP * (limit - rho_min).max(0.0));
        tightest = tightest.min(limit);
    }
    if ceiling >= low {
        want.clamp(low, ceiling)
    } else if ceiling > rho_min {
        // An obstacle squeezes the formation faster than half the room per hold: (18)
        // first, still inside (6).
        ceiling
    } else {
        // No room for both: halfway between rho_lo and the obstacle's limit.
        0.5 * (rho_min + tightest.max(rho_min))
    }
}

/// The tangential speed (m/s, along `phibar`) that brings the included-angle error from
/// `e` to `e_next` over `hold` s while the next neighbour turns about the target at
/// `omega_next` (rad/s, in the encircling sense): `u_t = rho_mid (Omega_next + (e_next -
/// e) / T)`, from `alpha' = u_t / rho - Omega_next` (29).
///
/// where `rho_mid` is the distance to the target halfway through the hold (m).
pub fn tangential_speed(rho_mid: f64, omega_next: f64, e: f64, e_next: f64, hold: f64) -> f64 {
    rho_mid * (omega_next + (e_next - e) / hold)
}

/// The sensor point's displacement over the hold (m) that takes it from bearing `phi`
/// (rad) at distance `rho` to distance `rho_next` and bearing `phi + dphi` about a target
/// moving at `vhat` (m/s): `rho_next e(phi + dphi) - rho e(phi) + vhat T`.
pub fn displacement(phi: f64, rho: f64, rho_next: f64, dphi: f64, vhat: Vec2, hold: f64) -> Vec2 {
    let e = |a: f64| Vec2::new(a.cos(), a.sin());
    rho_next * e(phi + dphi) - rho * e(phi) + vhat * hold
}

/// The held `(v, omega)` that move the sensor point by `target` (m) over `hold` s from
/// heading `heading` (rad), with sensor offset `d` (m): the arc of the hold, not the
/// straight line of its first instant. The exact displacement is
/// `Delta = T sinc(phi / 2) R(phi / 2) u` with `u = H(theta) [v, omega]` and `phi =
/// omega T` (the sensor point's velocity turns with the robot,
/// [`crate::kinematics::sensor_point_change`]), so for a guess of `phi` the velocity is
/// `u = R(-phi / 2) Delta / (T sinc(phi / 2))`, and `phi = T omega(u(phi))` is
/// found by Newton's method on `phi`, from the straight line; the best of its rounds is
/// returned (exact to rounding for the turns of a hold, `|phi| < pi`).
pub fn hold_inputs(heading: f64, d: f64, target: Vec2, hold: f64) -> (f64, f64) {
    let velocity_for = |phi: f64| {
        let half = 0.5 * phi;
        let sinc = if half.abs() < 1e-4 { 1.0 - half * half / 6.0 } else { half.sin() / half };
        let (s, c) = (-half).sin_cos();
        let rotated = Vec2::new(c * target.x - s * target.y, s * target.x + c * target.y);
        rotated / (hold * sinc.max(0.05))
    };
    // The turn over the hold is a fixed point: phi = T omega(u(phi)). Newton's method on
    // h(phi) = T omega(phi) - phi, from the straight line (phi = T omega(0)).
    let omega_for = |phi: f64| inverse_input_map(heading, d, &velocity_for(phi)).1;
    let h = |phi: f64| hold * omega_for(phi) - phi;
    let mut phi = hold * inverse_input_map(heading, d, &(target / hold)).1;
    let mut best = ((0.0, 0.0), f64::INFINITY);
    for _ in 0..20 {
        let inputs = inverse_input_map(heading, d, &velocity_for(phi));
        let miss = (sensor_point_change(heading, inputs.0, inputs.1, hold, d) - target).norm();
        if miss < best.1 {
            best = (inputs, miss);
        }
        if miss <= 1e-12 * (1.0 + target.norm()) {
            break;
        }
        let step = 1e-7 * (1.0 + phi.abs());
        let slope = (h(phi + step) - h(phi - step)) / (2.0 * step);
        let next = phi - h(phi) / if slope.abs() > 1e-9 { slope } else { -1.0 };
        phi = next.clamp(phi - 0.5, phi + 0.5).clamp(-3.0, 3.0);
    }
    if best.1 > 1e-12 * (1.0 + target.norm()) {
        // Newton lost its way (a turn near the clamp, found by the property test below):
        // the gentlest turn that bisection finds in [-3, 3] rad, when it misses less.
        if let Some(phi) = gentlest_root(h, 3.0) {
            let inputs = inverse_input_map(heading, d, &velocity_for(phi));
            let miss = (sensor_point_change(heading, inputs.0, inputs.1, hold, d) - target).norm();
            if miss < best.1 {
                best = (inputs, miss);
            }
        }
    }
    best.0
}

/// The root of `h` in `[-limit, limit]` nearest 0, by bisection of the first sign change
/// of a scan outward from 0 (None without one).
fn gentlest_root(h: impl Fn(f64) -> f64, limit: f64) -> Option<f64> {
    const CELLS: usize = 64;
    let width = limit / CELLS as f64;
    for k in 0..CELLS {
        for side in [1.0, -1.0] {
            let (mut a, mut b) = (side * width * k as f64, side * width * (k + 1) as f64);
            let (mut ha, hb) = (h(a), h(b));
            if ha == 0.0 {
                return Some(a);
            }
            if !(ha.is_finite() && hb.is_finite()) || (ha > 0.0) == (hb > 0.0) {
                continue;
            }
            for _ in 0..100 {
                let m = 0.5 * (a + b);
                let hm = h(m);
                if (hm > 0.0) == (ha > 0.0) {
                    (a, ha) = (m, hm);
                } else {
                    b = m;
                }
            }
            return Some(0.5 * (a + b));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_angle_target_decays_and_stays_well_inside_the_next_funnel() {
        let next = BarrierBounds { lower: 0.005, upper: 0.005 };
        assert!((next_angle_error(0.002, 0.9, next) - 0.0018).abs() < 1e-15);
        assert_eq!(next_angle_error(-0.004, 0.99, next), -0.0025, "half of the lower room");
        assert_eq!(next_angle_error(0.3, 0.99, next), 0.0025, "from outside: into the funnel");
    }

    #[test]
    fn the_radius_target_keeps_room_to_the_bounds_and_the_obstacles() {
        let l = RadialLimits { rho_min: 1.5, rho_max: 30.0, desired: 5.0 };
        assert!((next_radius(6.0, 0.5, l, []) - 5.5).abs() < 1e-12, "plain decay");
        assert!((next_radius(1.6, 0.0, l, []) - 5.0).abs() < 1e-12, "decay to r_des in one hold is allowed");
        // Near rho_lo and heading below it: at most half the room.
        assert!((next_radius(1.6, 20.0, l, []) - 1.55).abs() < 1e-12);
        // An obstacle whose orbit limit is 2.5 m: below it by a tenth of (2.5 - 1.5).
        assert!((next_radius(5.0, 0.99, l, [2.5]) - 2.4).abs() < 1e-12);
        // One that leaves no room: the middle of what is left, above rho_lo.
        let r = next_radius(2.0, 0.99, l, [1.6]);
        assert!(r > 1.5 && r < 1.6, "{r}");
    }

    #[test]
    fn tangential_speed_closes_the_angle_error_against_a_turning_neighbour() {
        // Neighbour at 0.5 rad/s, error 0.01 rad to 0.002 rad over 0.01 s at 5 m.
        let (rho, omega, e, e_next, t) = (5.0, 0.5, 0.01, 0.002, 0.01);
        let u = tangential_speed(rho, omega, e, e_next, t);
        // alpha' = u / rho - Omega (29) over the hold.
        assert!(((u / rho - omega) * t - (e_next - e)).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn hold_inputs_move_the_sensor_point_exactly_along_the_arc(
            heading in -3.2f64..3.2, dx in -0.2f64..0.2, dy in -0.2f64..0.2, hold_exp in -4.0f64..-1.5,
        ) {
            let hold = 10f64.powf(hold_exp);
            let target = Vec2::new(dx, dy) * hold * 50.0;
            let (v, w) = hold_inputs(heading, 0.2, target, hold);
            let got = sensor_point_change(heading, v, w, hold, 0.2);
            prop_assert!((got - target).norm() <= 1e-9 * (1.0 + target.norm()), "{got:?} vs {target:?}");
        }
    }

    #[test]
    fn the_displacement_is_the_polar_step_plus_the_targets_motion() {
        let d = displacement(0.0, 5.0, 4.0, std::f64::consts::FRAC_PI_2, Vec2::new(0.1, 0.0), 0.5);
        assert!((d - Vec2::new(-5.0 + 0.05, 4.0)).norm() < 1e-12, "{d:?}");
    }
}
