//! The filter's search of the whole admissible command set, for when its first solve
//! (the half-planes in `u` with a curvature allowance) finds nothing: both inputs free,
//! every constraint checked exactly as (A) bounds the arc.
//!
//! For a fixed turn rate `omega` every constraint is convex in `v`: the speed `|u| =
//! sqrt(v^2 + d^2 omega^2)`, and each corner of (B), `tau n . u + tau |u| (|omega| tau / 2
//! + beta)`, a linear term plus a non-negative multiple of `|u|`. So the commands that
//! keep every constraint at that `omega` form one interval of `v`, found exactly (to
//! bisection's rounding) from each constraint's minimiser. The search takes `omega` on a
//! grid across the admissible range (the turn-rate limit, and `|omega| <= U / d` that the
//! speed bound leaves), finer near going straight, plus the nominal turn, and refines
//! around the best; at each, the `v` of the interval nearest the nominal one.
//!
//! What it guarantees: for a fixed `v`, each constraint is convex in `omega` on either
//! side of 0 (products of non-negative, non-decreasing convex functions), so the turn
//! rates that keep every constraint at that `v` form at most one interval on each side.
//! When some `v` keeps every constraint over a band of turn rates at least one grid cell
//! wide, a grid turn rate lies in the band and the search finds a command: it brakes only
//! when every escape is narrower than a cell (`2 Omega / TURNS`).

use super::filter::{Corner, FilterParams, Sight, Stray};
use super::qp::{nearest_feasible_in_disc, HalfPlane};
use crate::Vec2;

/// Turn rates tried evenly across `[-Omega, Omega]`.
pub const TURNS: usize = 128;

/// Turn rates `+-Omega 2^-k`, `k = 1..=NEAR_STRAIGHT`, tried as well: a straight retreat
/// or advance is the usual escape.
const NEAR_STRAIGHT: i32 = 16;

/// Steps of the refinement on either side of the best turn rate, over one cell.
const REFINE: usize = 16;

/// Halvings that locate an interval's end (a speed within `2 top 2^-32` of it, kept on
/// the side where the constraint holds).
const HALVINGS: usize = 32;

/// One constraint `f(v) <= bound` at a fixed turn rate, with `f` convex in `v`:
/// `f(v) = tau n . u(v) + kappa |u(v)|`, or `tau |u(v)|` when `normal` is None; plus, with
/// real motors and `strays`, how far the path may stray from the arc (convex in `v` too:
/// [`crate::math::motors::excursion`] is a sum of convex non-decreasing functions of
/// `|v - v_0|` and `|v|`).
struct Convex {
    normal: Option<Vec2>,
    tau: f64,
    kappa: f64,
    bound: f64,
    strays: bool,
    /// The bound (m/s) of the disc it keeps clear of: it comes on while the brake takes.
    stop_speed: f64,
}

/// The sensor point's velocity `u = H(theta) [v, omega]` (2), from the heading's sine
/// and cosine (the same rounding as [`crate::math::geometry::input_map`]).
fn velocity(sc: (f64, f64), d: f64, v: f64, omega: f64) -> Vec2 {
    let (s, c) = sc;
    Vec2::new(c * v - d * s * omega, s * v + d * c * omega)
}

/// The search at one turn rate.
struct AtTurn<'a> {
    sc: (f64, f64),
    d: f64,
    omega: f64,
    constraints: &'a [Convex],
    /// How far the path under `(v, omega)` may stray, None with ideal motors.
    stray: Option<&'a dyn Fn(f64) -> Stray>,
}

impl AtTurn<'_> {
    fn value(&self, k: &Convex, v: f64) -> f64 {
        let u = velocity(self.sc, self.d, v, self.omega);
        let arc = match k.normal {
            None => k.tau * u.norm(),
            Some(n) => k.tau * n.dot(&u) + k.kappa * u.norm(),
        };
        match self.stray {
            Some(stray) if k.strays => arc + stray(v).against(k.stop_speed),
            _ => arc,
        }
    }

    fn holds(&self, k: &Convex, v: f64) -> bool {
        self.value(k, v) <= k.bound
    }

    /// Where `k` is least, within `[lo, hi]`.
    fn minimiser(&self, k: &Convex, lo: f64, hi: f64) -> f64 {
        if k.strays && self.stray.is_some() {
            return self.golden_minimiser(k, lo, hi);
        }
        let q = (self.d * self.omega).abs();
        let best = match k.normal {
            None => 0.0,
            Some(n) => {
                // f'(v) = a + kappa v / |u|, with a = tau n . e(theta).
                let a = k.tau * (self.sc.1 * n.x + self.sc.0 * n.y);
                if k.kappa > a.abs() {
                    -a * q / (k.kappa * k.kappa - a * a).sqrt()
                } else if a > 0.0 {
                    f64::NEG_INFINITY
                } else {
                    f64::INFINITY
                }
            }
        };
        best.clamp(lo, hi)
    }

    /// Where the convex `k` is least within `[lo, hi]`, by golden-section search (to
    /// `(hi - lo) 0.618^HALVINGS`).
    fn golden_minimiser(&self, k: &Convex, mut lo: f64, mut hi: f64) -> f64 {
        let r = 0.5 * (5f64.sqrt() - 1.0);
        let (mut a, mut b) = (hi - r * (hi - lo), lo + r * (hi - lo));
        let (mut fa, mut fb) = (self.value(k, a), self.value(k, b));
        for _ in 0..HALVINGS {
            if fa <= fb {
                hi = b;
                (b, fb) = (a, fa);
                a = hi - r * (hi - lo);
                fa = self.value(k, a);
            } else {
                lo = a;
                (a, fa) = (b, fb);
                b = lo + r * (hi - lo);
                fb = self.value(k, b);
            }
        }
        if fa <= fb {
            a
        } else {
            b
        }
    }

    /// The end of `k`'s interval between a point `inside` where it holds and one
    /// `outside` where it does not: the last point found to hold.
    fn edge(&self, k: &Convex, mut inside: f64, mut outside: f64) -> f64 {
        for _ in 0..HALVINGS {
            let mid = 0.5 * (inside + outside);
            if self.holds(k, mid) {
                inside = mid;
            } else {
                outside = mid;
            }
        }
        inside
    }

    /// The interval of `v` within `[-top, top]` where every constraint holds, or None.
    fn interval(&self, top: f64) -> Option<(f64, f64)> {
        let (mut lo, mut hi) = (-top, top);
        for k in self.constraints {
            let m = self.minimiser(k, lo, hi);
            if !self.holds(k, m) {
                return None;
            }
            if !self.holds(k, lo) {
                lo = self.edge(k, m, lo);
            }
            if !self.holds(k, hi) {
                hi = self.edge(k, m, hi);
            }
        }
        Some((lo, hi))
    }
}

/// A command the search found and its change `|u - u_nom|` (m/s).
#[derive(Debug, Clone, Copy)]
pub struct Found {
    pub v: f64,
    pub omega: f64,
    pub change: f64,
}

/// The admissible command nearest `nominal` that keeps every constraint of `sight`, as
/// far as the grid sees (see the module's guarantee), checked by `accept` (the filter's
/// exact check) before it is returned; None when there is none.
pub fn search(p: &FilterParams, sight: &Sight<'_>, nominal: (f64, f64), accept: impl Fn(f64, f64) -> bool) -> Option<Found> {
    let top = p.top_speed(sight);
    if !(top > 0.0) {
        return None;
    }
    let beta = sight.window.inflight_turn;
    let sc = sight.heading.sin_cos();
    let d = p.offset;
    let v_top = p.max_speed.map_or(top, |m| m.min(top));
    let turn_top = match (p.max_turn_rate, d > 0.0) {
        (Some(m), true) => m.min(top / d),
        (Some(m), false) => m,
        (None, true) => top / d,
        // No offset and no limit: a full turn over the hold is plenty.
        (None, false) => std::f64::consts::TAU / p.hold,
    };
    let corners: Vec<(Vec2, Corner, f64)> = sight
        .discs
        .iter()
        .flat_map(|disc| {
            let n = disc.offset / disc.offset.norm();
            p.corners(&sight.window, p.gap(disc), disc.speed_bound).into_iter().flatten().map(move |c| (n, c, disc.speed_bound))
        })
        .collect();
    // Every command advances along `n` by at least `tau n . u` (the curvature term is not
    // negative): when no `u` within the speed bound meets those half-planes alone, no
    // command meets the constraints, and the search is spared.
    let relaxed: Vec<HalfPlane> = corners.iter().filter_map(|(n, c, _)| HalfPlane::new(*n, c.budget / c.tau)).collect();
    nearest_feasible_in_disc(Vec2::zeros(), &relaxed, top)?;
    let mut constraints: Vec<Convex> = Vec::with_capacity(corners.len() + 3);
    let straying = !p.motors.is_ideal();
    let (vn, wn) = nominal;
    let mut best: Option<Found> = None;
    let mut try_turn = |omega: f64, best: &mut Option<Found>| {
        let omega = omega.clamp(-turn_top, turn_top);
        // The least change any `v` can give at this turn rate.
        if best.is_some_and(|b| d * (omega - wn).abs() >= b.change) {
            return;
        }
        constraints.clear();
        constraints.push(Convex { normal: None, tau: 1.0, kappa: 0.0, bound: top, strays: false, stop_speed: 0.0 });
        if straying {
            // The horizon: what lies beyond the range, coming at V.
            let gap = sight.horizon - p.distance;
            for c in p.corners(&sight.window, gap, p.speed_bound).into_iter().flatten() {
                constraints.push(Convex { normal: None, tau: c.tau, kappa: 0.0, bound: c.budget, strays: true, stop_speed: p.speed_bound });
            }
        }
        for &(n, c, stop_speed) in &corners {
            let kappa = c.tau * (0.5 * omega.abs() * c.tau + beta);
            constraints.push(Convex { normal: Some(n), tau: c.tau, kappa, bound: c.budget, strays: true, stop_speed });
        }
        let stray = |v: f64| p.stray(&sight.window, v, omega);
        let at = AtTurn { sc, d, omega, constraints: &constraints, stray: straying.then_some(&stray as &dyn Fn(f64) -> Stray) };
        let Some((lo, hi)) = at.interval(v_top) else { return };
        for v in [vn.clamp(lo, hi), 0.5 * (lo + hi)] {
            let change = ((v - vn).powi(2) + (d * (omega - wn)).powi(2)).sqrt();
            if best.is_none_or(|b| change < b.change) && accept(v, omega) {
                *best = Some(Found { v, omega, change });
                return;
            }
        }
    };
    let cell = 2.0 * turn_top / TURNS as f64;
    try_turn(wn, &mut best);
    try_turn(0.0, &mut best);
    for k in 1..=NEAR_STRAIGHT {
        let w = turn_top * 0.5f64.powi(k);
        try_turn(w, &mut best);
        try_turn(-w, &mut best);
    }
    for k in 0..=TURNS {
        try_turn(-turn_top + cell * k as f64, &mut best);
    }
    let coarse = best?;
    for j in 1..=REFINE {
        let step = cell * j as f64 / REFINE as f64;
        try_turn(coarse.omega + step, &mut best);
        try_turn(coarse.omega - step, &mut best);
    }
    best
}
