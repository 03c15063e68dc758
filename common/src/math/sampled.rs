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

/// Where the distance to the target settles (m) while the obstacles' orbit limits stay as
/// they are: the desired radius, below every `orbit_limits` entry by [`OBSTACLE_KEEP`] of
/// its band above `rho_lo`, and never below `rho_lo` (an obstacle whose limit leaves
/// nothing above it: there [`next_radius`]'s middle of what is left is `rho_lo` itself).
/// The radius [`next_radius`] converges to.
pub fn settled_radius(limits: RadialLimits, orbit_limits: impl IntoIterator<Item = f64>) -> f64 {
    let RadialLimits { rho_min, desired, .. } = limits;
    let ceiling = orbit_limits.into_iter().fold(desired, |c, limit| c.min(limit - OBSTACLE_KEEP * (limit - rho_min).max(0.0)));
    ceiling.max(rho_min)
}

/// What motors with acceleration limits let one hold's plan ask of a channel (the
/// distance to the target, or the arc to the next neighbour): a plan that closes on the
/// point it settles at no faster than the motors can stop it there, so that a robot far
/// from its place does not arrive at a speed it cannot shed (the one-hold decay of the
/// law asks for `k1 e` and, with `e` of metres, for more speed than a hold of braking
/// removes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pace {
    /// The deceleration the channel may count on (m/s^2).
    pub accel: f64,
    /// How long (s) the channel may run on at its speed before braking takes hold: the
    /// motors' lag (taken as a dead time, which overstates how far a first-order lag
    /// carries on) and the hold.
    pub delay: f64,
}

impl Pace {
    /// The fastest closing speed (m/s) on a point `room` m away from which the channel
    /// still stops on it: `delay` s at that speed, then braking at `accel`,
    /// `s delay + s^2 / (2 a) = room`, so `s = a (sqrt(delay^2 + 2 room / a) - delay)`
    /// (0 for no room).
    ///
    /// where `a = accel` (m/s^2), `room` (m), `delay` (s).
    pub fn stopping_speed(&self, room: f64) -> f64 {
        // (No room, or none known: NaN.)
        if !(room > 0.0) {
            return 0.0;
        }
        let (a, d) = (self.accel, self.delay);
        // The same root, without the cancellation of `sqrt(d^2 + x) - d` for small x.
        2.0 * room / (d + (d * d + 2.0 * room / a).sqrt())
    }

    /// The step (m) over a hold of `hold` s that a channel at `now` (m) may take towards
    /// the point `rest` (m) it settles at, which itself moves at `rest_rate` (m/s): the
    /// planned `step` (m) with its speed relative to the rest point held to
    /// [`Pace::stopping_speed`] of the room to it, and never away from the rest point
    /// faster than the point moves (on it: the point's own speed, whatever the plan).
    pub fn paced(&self, now: f64, step: f64, rest: f64, rest_rate: f64, hold: f64) -> f64 {
        let u = step / hold;
        let low = rest_rate - self.stopping_speed(now - rest);
        let high = rest_rate + self.stopping_speed(rest - now);
        u.clamp(low, high) * hold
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
/// straight line of its first instant, in closed form over the whole range of turns.
///
/// Over a hold with `h = omega T / 2` the axle moves `v T sinc(h)` along `e(theta + h)`
/// and the offset adds `2 d sin(h)` across it ([`crate::kinematics::sensor_point_change`]),
/// so in the robot's frame, with `target = |D| e(theta + b)`,
///
/// `[v T sinc(h), 2 d sin(h)] = |D| e(b - h)`,
///
/// whose second row gives `tan h = |D| sin b / (2 d + |D| cos b)` and whose first gives
/// `v = |D| cos(b - h) / (T sinc h)`.
///
/// where:
/// - `h` (rad): half the turn over the hold, taken in `[-pi/2, pi/2]`, the gentlest turn
///   that gets there (`|omega T| <= pi`; a half turn exactly when `|D| cos b = -2 d`);
/// - `b` (rad): the bearing of `target` from the heading;
/// - `T = hold` (s), `d` (m).
///
/// With `|D| sin b = 0` the gentlest move is straight (`h = 0`), also at `D = (-2 d, 0)`
/// where every turn gets there.
pub fn hold_inputs(heading: f64, d: f64, target: Vec2, hold: f64) -> (f64, f64) {
    let (s, c) = heading.sin_cos();
    // The target in the robot's frame: `along = |D| cos b`, `across = |D| sin b`.
    let along = c * target.x + s * target.y;
    let across = -s * target.x + c * target.y;
    let h = if across == 0.0 { 0.0 } else { (across / (2.0 * d + along)).atan() };
    let (sh, ch) = h.sin_cos();
    let sinc = if h.abs() < 1e-4 { 1.0 - h * h / 6.0 } else { sh / h };
    ((along * ch + across * sh) / (hold * sinc), 2.0 * h / hold)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::sensor_point_change;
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

    #[test]
    fn the_settled_radius_is_the_desired_one_below_every_obstacle() {
        let l = RadialLimits { rho_min: 1.5, rho_max: 30.0, desired: 5.0 };
        assert_eq!(settled_radius(l, []), 5.0);
        assert!((settled_radius(l, [2.5, 9.0]) - 2.4).abs() < 1e-12, "below 2.5 by a tenth of 1 m");
        assert!((settled_radius(l, [1.4]) - 1.5).abs() < 1e-12, "no room above rho_lo: rho_lo");
        // What next_radius converges to from anywhere in the band, in each of its branches.
        for limits in [vec![], vec![2.5], vec![2.5, 9.0], vec![1.4]] {
            for start in [1.6, 2.0, 2.3, 4.0, 12.0] {
                let mut r = start;
                for _ in 0..400 {
                    r = next_radius(r, 0.9, l, limits.iter().copied());
                }
                let settled = settled_radius(l, limits.iter().copied());
                assert!((r - settled).abs() < 1e-6, "{limits:?} from {start}: {r} vs {settled}");
            }
        }
    }

    /// Braking at `accel` from the stopping speed after `delay` s ends exactly on the point.
    #[test]
    fn the_stopping_speed_stops_on_the_point() {
        let pace = Pace { accel: 2.0, delay: 0.06 };
        for room in [1e-6, 0.01, 0.3, 3.0, 40.0] {
            let s = pace.stopping_speed(room);
            let travelled = s * pace.delay + s * s / (2.0 * pace.accel);
            assert!((travelled - room).abs() <= 1e-12 * (1.0 + room), "{room}: {travelled}");
        }
        assert_eq!(pace.stopping_speed(0.0), 0.0);
        assert_eq!(pace.stopping_speed(-1.0), 0.0);
        // Without a delay: sqrt(2 a room).
        assert!((Pace { accel: 2.0, delay: 0.0 }.stopping_speed(4.0) - 4.0).abs() < 1e-12);
    }

    #[test]
    fn a_paced_step_closes_no_faster_than_the_motors_stop_and_leaves_a_small_one_alone() {
        let (pace, hold) = (Pace { accel: 2.0, delay: 0.06 }, 0.01);
        // 3 m out, the decay asks for 15 m/s inwards: held to the stopping speed.
        let step = pace.paced(8.0, -0.15, 5.0, 0.0, hold);
        assert!((step + pace.stopping_speed(3.0) * hold).abs() < 1e-15, "{step}");
        // Near the point the decay is slower than the curve: unchanged.
        assert!((pace.paced(5.01, -0.0005, 5.0, 0.0, hold) + 0.0005).abs() < 1e-18);
        // Past the point it may not run away from it faster than the point moves.
        assert!((pace.paced(4.0, -0.02, 5.0, -0.5, hold) + 0.5 * hold).abs() < 1e-18);
        assert!((pace.paced(6.0, 0.02, 5.0, 0.0, hold)).abs() < 1e-18, "above it: not farther up");
        // Never across the rest point in one hold, however far it is.
        for room in [1e-4, 0.01, 1.0, 100.0] {
            assert!(pace.paced(5.0 + room, -1e9, 5.0, 0.0, hold) > -room, "{room}");
        }
        assert_eq!(pace.stopping_speed(f64::NAN), 0.0, "an unknown room is none");
        // A rest point that moves in (an obstacle squeezing the orbit) is followed at its rate plus the curve.
        let step = pace.paced(5.0, -0.2, 4.0, -0.3, hold);
        assert!((step - (-0.3 - pace.stopping_speed(1.0)) * hold).abs() < 1e-15, "{step}");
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

    /// The band near half a turn, where `|D| cos b` is near `-2 d`: `|D| = 0.5` m at 140 to
    /// 145 degrees from the heading with `d = 0.2` m, `T = 0.03` s.
    #[test]
    fn hold_inputs_are_exact_near_half_a_turn() {
        for k in 0..=50 {
            let b = (140.0 + 0.1 * k as f64).to_radians();
            let heading = 0.3;
            let target = 0.5 * Vec2::new((heading + b).cos(), (heading + b).sin());
            let (v, w) = hold_inputs(heading, 0.2, target, 0.03);
            let got = sensor_point_change(heading, v, w, 0.03, 0.2);
            assert!((got - target).norm() < 1e-12, "b = {b}: turn {} rad, miss {:e}", w * 0.03, (got - target).norm());
        }
        // Exactly at `|D| cos b = -2 d`: a half turn.
        let target = Vec2::new(-0.4, 0.3);
        let (v, w) = hold_inputs(0.0, 0.2, target, 0.03);
        assert!(((w * 0.03).abs() - std::f64::consts::PI).abs() < 1e-12, "{w}");
        assert!((sensor_point_change(0.0, v, w, 0.03, 0.2) - target).norm() < 1e-12);
        // Straight back through the point where every turn would do: no turn.
        let (v, w) = hold_inputs(0.0, 0.2, Vec2::new(-0.4, 0.0), 0.03);
        assert_eq!(w, 0.0);
        assert!((v + 0.4 / 0.03).abs() < 1e-12);
    }

    proptest! {
        /// Every command whose turn over the hold is at most half a turn is recovered from
        /// the displacement it makes; and the displacement is met exactly.
        #[test]
        // 3.14159 is a bound just inside half a turn, not an approximation of pi.
        #[allow(clippy::approx_constant)]
        fn hold_inputs_invert_the_forward_arc_over_every_turn(
            heading in -3.2f64..3.2, v in -20.0f64..20.0, turn in -3.14159f64..3.14159, hold_exp in -4.0f64..0.0, d in 0.01f64..1.0,
        ) {
            let hold = 10f64.powf(hold_exp);
            let w = turn / hold;
            let target = sensor_point_change(heading, v, w, hold, d);
            let (gv, gw) = hold_inputs(heading, d, target, hold);
            let got = sensor_point_change(heading, gv, gw, hold, d);
            let scale = 1.0 + target.norm() + d;
            prop_assert!((got - target).norm() <= 1e-11 * scale, "{got:?} vs {target:?}");
            prop_assert!((gw * hold - turn).abs() <= 1e-9, "turn {} vs {turn}", gw * hold);
        }
    }

    #[test]
    fn the_displacement_is_the_polar_step_plus_the_targets_motion() {
        let d = displacement(0.0, 5.0, 4.0, std::f64::consts::FRAC_PI_2, Vec2::new(0.1, 0.0), 0.5);
        assert!((d - Vec2::new(-5.0 + 0.05, 4.0)).norm() < 1e-12, "{d:?}");
    }
}
