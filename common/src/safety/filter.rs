//! The safety filter: the smallest change of the law's command `(v, omega)` that keeps
//! the robot's disc clear of every disc its proximity sensor reports, over the whole time
//! the command is held (a zero-order hold), within the robot's input limits.
//!
//! It works, as Robotarium's barrier certificates do, on the velocity `u = H(theta)
//! [v, omega]` (2) of the sensor point, the centre of the robot's disc; the map is
//! invertible (`det H = d`) and `|u - u_nom|` is the change minimised. Over a hold of
//! length `T` the sensor point moves on an arc:
//!
//! `Delta(tau) = tau sinc(omega tau / 2) R(omega tau / 2) u`, for `0 <= tau <= T`,
//!
//! because `H(theta + omega tau) [v, omega] = R(omega tau) u`. Since `|sinc(x) R(x) - I|
//! <= |x|`, its advance along any unit vector `n` satisfies
//!
//! `n . Delta(tau) <= tau n . u + tau^2 |u| |omega| / 2`   (A)
//!
//! a convex function of `tau`, largest at `tau = 0` or `tau = T`. Against a disc `j` at
//! centre offset `c_j` (from the sensor point), radius `r_j`, gap
//! `g_j = |c_j| - r_i - r_j - delta` beyond the safety distance `delta`, the distance of
//! the discs stays at least `|c_j| - n_j . Delta_i(tau) - a_j(tau)` with `n_j = c_j / |c_j|`
//! and `a_j` the other disc's own advance towards the robot. The filter asks, for the
//! whole hold,
//!
//! `T n_j . u + T^2 |u| |omega| / 2 <= b_j = (gamma / 2) max(g_j, 0) - a_j`   (B)
//!
//! (a discrete-time barrier, Agrawal and Sreenath 2017: `g(k+1) >= (1 - gamma) g(k)`),
//! where `a_j >= 0` is the disc's predicted advance over the hold
//! ([`crate::safety::tracker`]). Two robots that both run the filter close their gap by
//! at most `gamma g_j` whatever their predictions; a disc that does not (an obstacle, a
//! stopped or dead robot) is met with its predicted motion. Beyond the proximity range
//! nothing is seen, so the robot also keeps `T |u| <= (gamma / 2) R_p` (R_p: the range):
//! two robots out of each other's range cannot meet within a hold, and validation keeps
//! obstacles slow enough for it. (B) is linear in `u` once the curvature term is fixed:
//! the filter solves with an allowance for it, checks (A) exactly on the result, and
//! raises the allowance if needed. With no command satisfying every constraint it brakes
//! (`v = omega = 0`: the sensor point stands still, safe against anything static).

use super::qp::{nearest_feasible, HalfPlane};
use crate::math::geometry::{input_map, inverse_input_map};
use crate::Vec2;

/// Attempts at the curvature allowance before the filter slows its last candidate down
/// instead.
const ATTEMPTS: usize = 6;

/// Sides of the polygon inscribed in the horizon's disc `|u| <= U`.
const HORIZON_SIDES: usize = 8;

/// Everything the filter knows about its robot and the hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterParams {
    /// How long the command is held, `T` (s).
    pub hold: f64,
    /// Barrier rate `gamma` in (0, 1].
    pub rate: f64,
    /// Safety distance `delta` (m).
    pub distance: f64,
    /// Proximity range `R_p` (m).
    pub range: f64,
    /// The robot's radius `r_i` (m) and sensor offset `d` (m).
    pub radius: f64,
    pub offset: f64,
    /// Input limits (m/s, rad/s); None: unlimited.
    pub max_speed: Option<f64>,
    pub max_turn_rate: Option<f64>,
}

/// One disc near the robot, as the filter sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Vector from the robot's sensor point to the disc's centre (m).
    pub offset: Vec2,
    /// The disc's radius (m).
    pub radius: f64,
    /// How far the disc itself is expected to come towards the robot over the hold
    /// (m, >= 0): `a_j` of (B).
    pub approach: f64,
}

/// What the filter did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// The command was safe and within limits: passed on unchanged, bit for bit.
    Kept,
    /// Only the input limits changed it.
    Limited,
    /// It was changed to keep clear of a disc (or of what lies beyond the range).
    Avoided,
    /// No command kept clear of everything: the robot brakes.
    Braked,
}

/// The filtered command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    pub v: f64,
    pub omega: f64,
    pub action: Action,
    /// `|u - u_nom|` (m/s).
    pub change: f64,
}

/// The most the sensor point can advance along the unit vector `normal` during a hold of
/// `hold` s under `u` (m/s) and `omega` (rad/s): the right side of (A) at `tau = T`.
pub fn advance_bound(hold: f64, u: &Vec2, omega: f64, normal: &Vec2) -> f64 {
    hold * normal.dot(u) + curvature(hold, u, omega)
}

/// The curvature term `T^2 |u| |omega| / 2` of (A) (m).
fn curvature(hold: f64, u: &Vec2, omega: f64) -> f64 {
    0.5 * hold * hold * u.norm() * omega.abs()
}

/// The budget `b_j` of (B) (m): the robot's share of the gap `gap` (m, beyond the safety
/// distance) under rate `rate`, less the disc's own expected advance `approach` (m).
pub fn budget(gap: f64, rate: f64, approach: f64) -> f64 {
    0.5 * rate * gap.max(0.0) - approach
}

impl FilterParams {
    /// Gap `g_j` to `disc` beyond the safety distance (m).
    fn gap(&self, disc: &Neighbour) -> f64 {
        disc.offset.norm() - self.radius - disc.radius - self.distance
    }

    /// Largest `|u|` the horizon allows (m/s): `T |u| <= (gamma / 2) horizon`.
    fn horizon_speed(&self, horizon: f64) -> f64 {
        0.5 * self.rate * horizon / self.hold
    }

    fn within_limits(&self, v: f64, omega: f64) -> bool {
        self.max_speed.is_none_or(|m| v.abs() <= m) && self.max_turn_rate.is_none_or(|m| omega.abs() <= m)
    }

    /// Whether `u` (with the `omega` it means) keeps (B) against every disc and the
    /// horizon, exactly as (A) bounds the arc.
    fn keeps_clear(&self, u: &Vec2, omega: f64, discs: &[Neighbour], horizon: f64) -> bool {
        u.norm() <= self.horizon_speed(horizon)
            && discs.iter().all(|d| {
                let n = d.offset / d.offset.norm();
                advance_bound(self.hold, u, omega, &n) <= budget(self.gap(d), self.rate, d.approach)
            })
    }

    /// The constraints on `u` with the curvature allowance `kappa` (m) in every (B).
    fn planes(&self, heading: f64, discs: &[Neighbour], horizon: f64, kappa: f64, out: &mut Vec<HalfPlane>) {
        out.clear();
        let along = Vec2::new(heading.cos(), heading.sin());
        let across = Vec2::new(-along.y, along.x);
        if let Some(m) = self.max_speed {
            out.extend([HalfPlane::new(along, m), HalfPlane::new(-along, m)].into_iter().flatten());
        }
        if let Some(m) = self.max_turn_rate {
            let w = m * self.offset.abs();
            out.extend([HalfPlane::new(across, w), HalfPlane::new(-across, w)].into_iter().flatten());
        }
        for d in discs {
            let bound = (budget(self.gap(d), self.rate, d.approach) - kappa) / self.hold;
            out.extend(HalfPlane::new(d.offset / d.offset.norm(), bound));
        }
        let apothem = self.horizon_speed(horizon) * (std::f64::consts::PI / HORIZON_SIDES as f64).cos();
        for k in 0..HORIZON_SIDES {
            let a = std::f64::consts::TAU * k as f64 / HORIZON_SIDES as f64;
            out.extend(HalfPlane::new(Vec2::new(a.cos(), a.sin()), apothem));
        }
    }
}

/// The filtered command for a robot heading `heading` (rad) whose law asks for
/// `nominal = (v, omega)`, with `discs` in proximity range and nothing unseen nearer than
/// `horizon` (m: the range, or less when the reading overflowed). `scratch` is reused.
pub fn filter(p: &FilterParams, heading: f64, nominal: (f64, f64), discs: &[Neighbour], horizon: f64, scratch: &mut Vec<HalfPlane>) -> Filtered {
    let (v, omega) = nominal;
    // The range check: with no disc in range only the horizon binds, and `|u|^2 = v^2 +
    // d^2 omega^2` needs no trigonometry (H is a rotation times diag(1, d)).
    let horizon_speed = p.horizon_speed(horizon);
    if discs.is_empty() && v * v + (p.offset * omega).powi(2) <= horizon_speed * horizon_speed && p.within_limits(v, omega) {
        return Filtered { v, omega, action: Action::Kept, change: 0.0 };
    }
    let u_nom = input_map(heading, p.offset, v, omega);
    let clear = p.keeps_clear(&u_nom, omega, discs, horizon);
    if clear && p.within_limits(v, omega) {
        return Filtered { v, omega, action: Action::Kept, change: 0.0 };
    }
    let brake = Filtered { v: 0.0, omega: 0.0, action: Action::Braked, change: u_nom.norm() };
    if discs.iter().any(|d| !(d.offset.norm() > 1e-9)) {
        return brake; // on top of another disc's centre: no direction to leave by
    }
    let action = if clear { Action::Limited } else { Action::Avoided };
    let accept = |v: f64, w: f64| {
        let u = input_map(heading, p.offset, v, w);
        p.keeps_clear(&u, w, discs, horizon).then(|| Filtered { v, omega: w, action, change: (u - u_nom).norm() })
    };
    // The curvature allowance starts at nothing and grows to what the candidate needs.
    let mut kappa = 0.0;
    let mut last = None;
    for _ in 0..ATTEMPTS {
        p.planes(heading, discs, horizon, kappa, scratch);
        let Some(u) = nearest_feasible(u_nom, scratch) else { break };
        let (v, w) = p.clamp(inverse_input_map(heading, p.offset, &u));
        if let Some(done) = accept(v, w) {
            return done;
        }
        let u = input_map(heading, p.offset, v, w);
        kappa = kappa.max(1.25 * curvature(p.hold, &u, w)) + 1e-15;
        last = Some((v, w));
    }
    // Still turning too sharply for its allowance: the same command, slower.
    if let Some((v, w)) = last {
        let s = p.safe_scale(&input_map(heading, p.offset, v, w), w, discs, horizon);
        if let Some(done) = s.and_then(|s| accept(s * v, s * w)) {
            return done;
        }
    }
    brake
}

impl FilterParams {
    /// `(v, omega)` within the input limits (rounding must not leave a command a hair
    /// outside what the world enforces).
    fn clamp(&self, (v, w): (f64, f64)) -> (f64, f64) {
        (self.max_speed.map_or(v, |m| v.clamp(-m, m)), self.max_turn_rate.map_or(w, |m| w.clamp(-m, m)))
    }

    /// The largest `s` in (0, 1] such that `s u` (turning at `s omega`) keeps (B) and the
    /// horizon, when every budget is non-negative (then small enough speeds are safe: the
    /// advance `s T n . u + s^2 T^2 |u| |omega| / 2` of (A) vanishes with `s`).
    fn safe_scale(&self, u: &Vec2, omega: f64, discs: &[Neighbour], horizon: f64) -> Option<f64> {
        let k = curvature(self.hold, u, omega);
        let mut s: f64 = 1.0;
        let speed = u.norm();
        if speed * s > self.horizon_speed(horizon) {
            s = self.horizon_speed(horizon) / speed;
        }
        for d in discs {
            let b = budget(self.gap(d), self.rate, d.approach);
            if b < 0.0 {
                return None;
            }
            let a = self.hold * (d.offset / d.offset.norm()).dot(u);
            // Largest root of k s^2 + a s - b = 0 (the advance is at most b below it).
            let root = if k > 0.0 { (-a + (a * a + 4.0 * k * b).sqrt()) / (2.0 * k) } else if a > 0.0 { b / a } else { f64::INFINITY };
            s = s.min(root);
        }
        let s = s * (1.0 - 1e-9);
        (s > 0.0).then_some(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{unicycle_step, Pose};
    use crate::math::geometry::sensor_point;
    use proptest::prelude::*;

    fn params(hold: f64) -> FilterParams {
        FilterParams { hold, rate: 1.0, distance: 0.05, range: 1.0, radius: 0.5, offset: 0.2, max_speed: None, max_turn_rate: None }
    }

    fn still(x: f64, y: f64, radius: f64) -> Neighbour {
        Neighbour { offset: Vec2::new(x, y), radius, approach: 0.0 }
    }

    fn run(p: &FilterParams, heading: f64, nominal: (f64, f64), discs: &[Neighbour]) -> Filtered {
        filter(p, heading, nominal, discs, p.range, &mut Vec::new())
    }

    /// The sensor point's path over the hold, sampled, relative to its start.
    fn path(p: &FilterParams, heading: f64, v: f64, omega: f64) -> Vec<(f64, Vec2)> {
        let start = Pose { x: 0.0, y: 0.0, theta: heading };
        let s0 = sensor_point(&start.position(), heading, p.offset);
        (0..=200)
            .map(|k| {
                let tau = p.hold * k as f64 / 200.0;
                let q = unicycle_step(&start, v, omega, tau);
                (tau, sensor_point(&q.position(), q.theta, p.offset) - s0)
            })
            .collect()
    }

    #[test]
    fn nothing_near_keeps_the_command_bit_for_bit() {
        let p = params(1e-4);
        let out = run(&p, 0.3, (1.2345678901, -7.654321), &[still(3.0, 0.0, 2.0)]);
        assert_eq!(out, Filtered { v: 1.2345678901, omega: -7.654321, action: Action::Kept, change: 0.0 });
    }

    #[test]
    fn head_on_it_slows_to_half_the_gap_per_hold() {
        // Heading +x at 2 m/s towards a still disc 1.2 m ahead: gap beyond contact and the
        // 0.05 m safety distance is 0.15 m, the robot may take half of it in 0.1 s.
        let p = params(0.1);
        let out = run(&p, 0.0, (2.0, 0.0), &[still(1.2, 0.0, 0.5)]);
        assert_eq!(out.action, Action::Avoided);
        assert!((out.v - 0.75).abs() < 1e-12 && out.omega.abs() < 1e-12, "{out:?}");
        assert!((out.change - 1.25).abs() < 1e-12);
        // Two robots head-on, each running the filter, close exactly the gap: they touch
        // the safety distance, not each other.
        let gap_after = 1.2 - 2.0 * 0.75 * p.hold - 1.0 - 0.05;
        assert!(gap_after.abs() < 1e-12);
    }

    #[test]
    fn a_stopped_robot_ahead_is_passed_beside_not_hit() {
        // The law wants to go ahead and left (u = (2, 1) m/s); the way ahead is blocked.
        let p = params(0.1);
        let heading = 0.0;
        let omega = 1.0 / p.offset;
        let out = run(&p, heading, (2.0, omega), &[still(1.2, 0.0, 0.5)]);
        assert_eq!(out.action, Action::Avoided);
        let u = input_map(heading, p.offset, out.v, out.omega);
        assert!(u.x <= 0.75 + 1e-12 && (u.y - 1.0).abs() < 0.05, "keeps its sideways motion: {u:?}");
        for (_, s) in path(&p, heading, out.v, out.omega) {
            assert!((Vec2::new(1.2, 0.0) - s).norm() - 1.05 >= 0.5 * 0.15 - 1e-12, "{s:?}");
        }
    }

    #[test]
    fn two_discs_at_once_meet_at_their_corner() {
        // Discs ahead-left and ahead-right, symmetric: the optimum stays on the x axis at
        // the corner of both constraints.
        let p = params(0.1);
        let (c, r) = (Vec2::new(1.2, 0.5), 0.5);
        let out = run(&p, 0.0, (2.0, 0.0), &[still(c.x, c.y, r), still(c.x, -c.y, r)]);
        let gap = c.norm() - 1.0 - 0.05;
        let want = 0.5 * gap / p.hold / (c.x / c.norm());
        assert!((out.v - want).abs() < 1e-9 && out.omega.abs() < 1e-9, "{out:?} vs v = {want}");
    }

    #[test]
    fn boxed_in_by_discs_that_close_in_it_brakes() {
        // One disc closes in from ahead and one from behind faster than the robot may
        // allow: no command keeps clear of both.
        let p = params(0.1);
        let ahead = Neighbour { offset: Vec2::new(1.2, 0.0), radius: 0.5, approach: 0.2 };
        let behind = Neighbour { offset: Vec2::new(-1.2, 0.0), radius: 0.5, approach: 0.2 };
        let out = run(&p, 0.0, (1.0, 0.0), &[ahead, behind]);
        assert_eq!((out.v, out.omega, out.action), (0.0, 0.0, Action::Braked));
        assert!((out.change - 1.0).abs() < 1e-12);
    }

    #[test]
    fn input_limits_are_met_by_clamping_each_input() {
        let p = FilterParams { max_speed: Some(1.0), max_turn_rate: Some(2.0), ..params(1e-4) };
        let out = run(&p, 0.7, (3.0, -10.0), &[]);
        assert_eq!(out.action, Action::Limited);
        assert!((out.v - 1.0).abs() < 1e-12 && (out.omega + 2.0).abs() < 1e-12, "{out:?}");
        assert!(out.v.abs() <= 1.0 && out.omega.abs() <= 2.0, "never a hair over what the world enforces");
        // Limits and a disc together: the disc wins within the limits.
        let out = run(&FilterParams { hold: 0.1, ..p }, 0.0, (3.0, 0.0), &[still(1.2, 0.0, 0.5)]);
        assert_eq!(out.action, Action::Avoided);
        assert!((out.v - 0.75).abs() < 1e-12, "{out:?}");
    }

    #[test]
    fn the_horizon_bounds_the_speed_where_nothing_is_seen() {
        // Nothing in range, 30 m/s for 0.1 s: it could meet a disc just beyond the range.
        let p = params(0.1);
        let out = run(&p, 0.0, (30.0, 0.0), &[]);
        assert_eq!(out.action, Action::Avoided);
        assert!(out.v * p.hold <= 0.5 * p.range + 1e-12 && out.v > 0.9 * 0.5 * p.range / p.hold, "{out:?}");
    }

    #[test]
    fn the_advance_bound_holds_along_the_whole_arc() {
        // (A): n . Delta(tau) <= tau n . u + tau^2 |u| |omega| / 2 for a sharply turning robot.
        let p = params(0.05);
        for &(heading, v, omega) in &[(0.3, 2.0, 40.0), (-1.0, -1.5, -25.0), (2.0, 0.0, 30.0)] {
            let u = input_map(heading, p.offset, v, omega);
            for k in 0..16 {
                let a = k as f64 * 0.4;
                let n = Vec2::new(a.cos(), a.sin());
                for (tau, s) in path(&p, heading, v, omega) {
                    let bound = tau * n.dot(&u) + 0.5 * tau * tau * u.norm() * omega.abs();
                    assert!(n.dot(&s) <= bound + 1e-12, "tau {tau}: {} > {bound}", n.dot(&s));
                }
            }
        }
    }

    #[test]
    fn a_sharp_turn_that_swings_the_sensor_point_towards_a_disc_is_caught() {
        // Heading away from a disc 1.3 m behind (gap 0.25 m beyond contact and the safety
        // distance), turning on the spot at 40 rad/s for 0.05 s: the sensor point's
        // velocity is sideways at the start, yet it swings 0.28 m towards the disc.
        let p = params(0.05);
        let disc = still(1.3, 0.0, 0.5);
        let swing = path(&p, std::f64::consts::PI, 0.0, 40.0);
        let nearest = swing.iter().map(|(_, s)| (disc.offset - s).norm() - 1.05).fold(f64::INFINITY, f64::min);
        assert!(nearest < 0.0, "unfiltered, the turn would cross the safety distance: {nearest}");
        let out = run(&p, std::f64::consts::PI, (0.0, 40.0), &[disc]);
        assert_eq!(out.action, Action::Avoided);
        let worst = worst_gap(&p, std::f64::consts::PI, &out, disc.offset, disc.radius, Vec2::zeros());
        assert!(worst >= 0.5 * 0.25 - 1e-9, "{out:?}: {worst}");
    }

    /// The smallest gap beyond the safety distance to a disc at `c` of radius `r` moving
    /// at `w`, over the sampled path of the filtered command.
    fn worst_gap(p: &FilterParams, heading: f64, out: &Filtered, c: Vec2, r: f64, w: Vec2) -> f64 {
        path(p, heading, out.v, out.omega)
            .into_iter()
            .map(|(tau, s)| (c + w * tau - s).norm() - p.radius - r - p.distance)
            .fold(f64::INFINITY, f64::min)
    }

    fn disc_strategy() -> impl Strategy<Value = (f64, f64, f64, f64, f64)> {
        // bearing, gap beyond the safety distance (m), radius (m), velocity (m/s)
        (-3.2f64..3.2, 0.0f64..1.0, 0.2f64..3.0, -3.0f64..3.0, -3.0f64..3.0)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// Random discs moving at constant velocity (predicted exactly, as the tracker
        /// does for steady motion), random commands, random holds and limits: unless the
        /// filter brakes, every gap keeps `(1 - gamma/2)` of itself over the whole hold;
        /// against still discs it never needs to brake.
        #[test]
        fn every_clearance_holds_over_the_hold(
            heading in -3.2f64..3.2,
            v in -20.0f64..20.0,
            omega in -60.0f64..60.0,
            hold_exp in -4.0f64..-1.0,
            rate in 0.1f64..1.0,
            limits in proptest::option::of((0.5f64..5.0, 1.0f64..20.0)),
            moving in any::<bool>(),
            raw in proptest::collection::vec(disc_strategy(), 1..6),
        ) {
            let hold = 10f64.powf(hold_exp);
            let p = FilterParams { hold, rate, max_speed: limits.map(|l| l.0), max_turn_rate: limits.map(|l| l.1), ..params(hold) };
            let discs: Vec<(Neighbour, Vec2)> = raw
                .iter()
                .map(|&(b, gap, r, wx, wy)| {
                    let n = Vec2::new(b.cos(), b.sin());
                    let c = n * (p.radius + r + p.distance + gap);
                    let w = if moving { Vec2::new(wx, wy) } else { Vec2::zeros() };
                    (Neighbour { offset: c, radius: r, approach: (-n.dot(&w)).max(0.0) * hold }, w)
                })
                .collect();
            let seen: Vec<Neighbour> = discs.iter().map(|d| d.0).collect();
            let out = run(&p, heading, (v, omega), &seen);
            prop_assert!(out.v.is_finite() && out.omega.is_finite());
            if let Some((vm, wm)) = limits {
                prop_assert!(out.v.abs() <= vm && out.omega.abs() <= wm, "{out:?}");
            }
            if out.action == Action::Braked {
                prop_assert!(moving, "braked against still discs: {out:?}");
            } else {
                for (d, w) in &discs {
                    let before = d.offset.norm() - p.radius - d.radius - p.distance;
                    let worst = worst_gap(&p, heading, &out, d.offset, d.radius, *w);
                    prop_assert!(worst >= (1.0 - 0.5 * rate) * before - 1e-9, "{out:?}: gap {before} -> {worst}");
                }
            }
        }

        /// Two robots that both run the filter, each seeing the other as a still disc
        /// (no prediction): together they keep `(1 - gamma)` of their gap.
        #[test]
        fn two_filtered_robots_never_meet(
            h1 in -3.2f64..3.2, h2 in -3.2f64..3.2,
            v1 in -10.0f64..10.0, v2 in -10.0f64..10.0,
            w1 in -40.0f64..40.0, w2 in -40.0f64..40.0,
            bearing in -3.2f64..3.2, gap in 0.0f64..1.0,
            hold_exp in -4.0f64..-1.0, rate in 0.1f64..1.0,
        ) {
            let hold = 10f64.powf(hold_exp);
            let p = FilterParams { hold, rate, ..params(hold) };
            let c = Vec2::new(bearing.cos(), bearing.sin()) * (1.0 + p.distance + gap);
            let a = run(&p, h1, (v1, w1), &[still(c.x, c.y, 0.5)]);
            let b = run(&p, h2, (v2, w2), &[still(-c.x, -c.y, 0.5)]);
            let (pa, pb) = (path(&p, h1, a.v, a.omega), path(&p, h2, b.v, b.omega));
            for ((_, sa), (_, sb)) in pa.iter().zip(&pb) {
                let now = (c + sb - sa).norm() - 1.0 - p.distance;
                prop_assert!(now >= (1.0 - rate) * gap - 1e-9, "{a:?} {b:?}: {gap} -> {now}");
            }
        }
    }
}
