//! The precision funnel (14): decreasing C1 bounds on the included-angle error.

use super::BarrierBounds;
use serde::{Deserialize, Serialize};

/// One exponentially shrinking bound, as in Section IV:
/// `Omega(t) = (initial - limit) exp(-rate (t - start)) + limit`.
///
/// where:
/// - `initial`: `Omega(start)` (rad)
/// - `limit`: `Omega(infinity) > 0` (rad)
/// - `rate`: decay rate (1/s)
/// - `start`: time at which the funnel is `initial` (s); 0 for the paper
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExpFunnel {
    pub initial: f64,
    pub limit: f64,
    pub rate: f64,
    #[serde(default)]
    pub start: f64,
}

impl ExpFunnel {
    /// `Omega(t)` (rad).
    pub fn value(&self, t: f64) -> f64 {
        (self.initial - self.limit) * (-self.rate * (t - self.start)).exp() + self.limit
    }

    /// `d Omega / d t` (rad/s).
    pub fn rate_of_change(&self, t: f64) -> f64 {
        -self.rate * (self.initial - self.limit) * (-self.rate * (t - self.start)).exp()
    }
}

/// The two bounds of (14): `-lower(t) < e_alpha(t) < upper(t)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PrecisionFunnel {
    pub lower: ExpFunnel,
    pub upper: ExpFunnel,
}

impl PrecisionFunnel {
    /// The barrier bounds `(Omega_lo(t), Omega_hi(t))`.
    pub fn bounds(&self, t: f64) -> BarrierBounds {
        BarrierBounds { lower: self.lower.value(t), upper: self.upper.value(t) }
    }

    /// `(d Omega_lo/dt, d Omega_hi/dt)` at `t`.
    pub fn rates(&self, t: f64) -> (f64, f64) {
        (self.lower.rate_of_change(t), self.upper.rate_of_change(t))
    }

    /// A funnel that starts again at time `t` wide enough to hold `error` strictly inside,
    /// never wider than the hard bounds `hard` (13), then shrinks to the same limits at the
    /// same rates. Used when an agent (re)joins with an error the original funnel excludes.
    /// Returns `None` when `error` violates the hard bounds themselves.
    pub fn reseeded(&self, t: f64, error: f64, hard: BarrierBounds) -> Option<PrecisionFunnel> {
        if !hard.contains(error) {
            return None;
        }
        let widen = |current: f64, needed: f64, cap: f64| {
            // Wide enough that the error sits at most two thirds of the way out (a tight
            // funnel keeps the barrier's gain high), never past halfway to the hard bound.
            let want = if needed >= current { (1.5 * needed).max(needed + self.lower.limit).min(needed + 0.5 * (cap - needed)) } else { current };
            want.min(cap)
        };
        let now = self.bounds(t);
        let lower0 = widen(now.lower, -error, hard.lower);
        let upper0 = widen(now.upper, error, hard.upper);
        let restart = |f: ExpFunnel, initial: f64| ExpFunnel { initial: initial.max(f.limit), limit: f.limit, rate: f.rate, start: t };
        Some(PrecisionFunnel { lower: restart(self.lower, lower0), upper: restart(self.upper, upper0) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> PrecisionFunnel {
        use std::f64::consts::PI;
        PrecisionFunnel {
            lower: ExpFunnel { initial: 7.0 * PI / 30.0, limit: 0.005, rate: 0.6, start: 0.0 },
            upper: ExpFunnel { initial: 7.0 * PI / 120.0, limit: 0.005, rate: 0.6, start: 0.0 },
        }
    }

    #[test]
    fn funnel_starts_at_hard_bounds_and_decreases_to_limit() {
        let f = paper();
        let b0 = f.bounds(0.0);
        assert!((b0.lower - 7.0 * std::f64::consts::PI / 30.0).abs() < 1e-15);
        let mut last = b0;
        for k in 1..400 {
            let b = f.bounds(k as f64 * 0.1);
            assert!(b.lower < last.lower && b.upper < last.upper);
            assert!(b.lower > 0.005 && b.upper > 0.005);
            last = b;
        }
        assert!((f.bounds(100.0).lower - 0.005).abs() < 1e-12);
    }

    #[test]
    fn rate_matches_finite_difference() {
        let f = paper();
        for t in [0.0, 0.5, 3.0, 10.0] {
            let h = 1e-6;
            let fd = (f.upper.value(t + h) - f.upper.value(t - h)) / (2.0 * h);
            assert!((fd - f.upper.rate_of_change(t)).abs() < 1e-8);
            let fd = (f.lower.value(t + h) - f.lower.value(t - h)) / (2.0 * h);
            assert!((fd - f.lower.rate_of_change(t)).abs() < 1e-8);
        }
    }

    #[test]
    fn reseed_puts_error_strictly_inside() {
        let f = paper();
        let hard = f.bounds(0.0);
        let g = f.reseeded(50.0, -0.3, hard).unwrap();
        let b = g.bounds(50.0);
        assert!(b.contains(-0.3) && b.lower <= hard.lower);
        assert!(g.bounds(80.0).upper < 0.0051);
        assert!(f.reseeded(50.0, -1.0, hard).is_none());
        // An error already inside keeps the current width.
        let g = f.reseeded(50.0, 0.001, hard).unwrap();
        assert!((g.bounds(50.0).upper - f.bounds(50.0).upper).abs() < 1e-15);
    }
}
