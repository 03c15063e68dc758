//! The barrier function (23) and its partial derivatives (24).

/// Bounds of a two-sided barrier: the error must stay in `(-lower, upper)`.
///
/// For the distance error (8) these are the constants `lower = e_rho_lo = r_des - rho_lo`
/// and `upper = e_rho_hi = rho_hi - r_des`; for the angle error they are the values of
/// the precision funnel (14) at the current time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrierBounds {
    /// `Omega_lo > 0`: the error may go down to `-lower` (exclusive).
    pub lower: f64,
    /// `Omega_hi > 0`: the error may go up to `upper` (exclusive).
    pub upper: f64,
}

/// Transformed error and partials of the barrier (23)-(24) at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrierValue {
    /// `eta` (23).
    pub eta: f64,
    /// `d eta / d e` (24), with the erratum of PAPER-NOTES section 2.
    pub d_error: f64,
    /// `d eta / d Omega_hi` (24).
    pub d_upper: f64,
    /// `d eta / d Omega_lo` (24).
    pub d_lower: f64,
}

impl BarrierBounds {
    /// Whether `e` lies strictly inside the barrier's domain `(-lower, upper)`.
    pub fn contains(&self, error: f64) -> bool {
        error > -self.lower && error < self.upper
    }

    /// Signed distance of `e` to the nearer bound: positive inside the domain.
    pub fn margin(&self, error: f64) -> f64 {
        (self.upper - error).min(error + self.lower)
    }

    /// Transformed error (23):
    /// `eta = Ob Ou e / ((Ob - e)(e + Ou))`.
    ///
    /// where:
    /// - `e`: the constrained error (m for distance, rad for angle)
    /// - `Ob = self.upper`, `Ou = self.lower`: the bounds (same unit as `e`)
    ///
    /// Returns `None` outside the domain, where `eta` changes sign and must never be used.
    pub fn eta(&self, error: f64) -> Option<f64> {
        self.contains(error).then(|| {
            let (ob, ou, e) = (self.upper, self.lower, error);
            ob * ou * e / ((ob - e) * (e + ou))
        })
    }

    /// `eta` (23) with its partials (24):
    /// - `d eta/d e = Ob Ou (Ob Ou + e^2) / ((Ob - e)^2 (e + Ou)^2)` (erratum: the paper prints `Ou Ou`)
    /// - `d eta/d Ob = -Ou e^2 / ((Ob - e)^2 (e + Ou))`
    /// - `d eta/d Ou = Ob e^2 / ((Ob - e) (e + Ou)^2)`
    ///
    /// where `e`, `Ob`, `Ou` are as in [`BarrierBounds::eta`]; `d eta/d e` is dimensionless
    /// per unit of `e` squared over itself, i.e. `1/[e]` times `[eta]`.
    ///
    /// Returns `None` outside the domain.
    pub fn evaluate(&self, error: f64) -> Option<BarrierValue> {
        if !self.contains(error) {
            return None;
        }
        let (ob, ou, e) = (self.upper, self.lower, error);
        let a = ob - e;
        let b = e + ou;
        Some(BarrierValue {
            eta: ob * ou * e / (a * b),
            d_error: ob * ou * (ob * ou + e * e) / (a * a * b * b),
            d_upper: -ou * e * e / (a * a * b),
            d_lower: ob * e * e / (a * b * b),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn fd<F: Fn(f64) -> f64>(f: F, x: f64) -> f64 {
        let h = 1e-6 * (1.0 + x.abs());
        (f(x + h) - f(x - h)) / (2.0 * h)
    }

    #[test]
    fn eta_properties_of_23() {
        let b = BarrierBounds { lower: 3.5, upper: 25.0 };
        assert_eq!(b.eta(0.0), Some(0.0));
        assert!(b.eta(-3.5 + 1e-9).unwrap() < -1e6);
        assert!(b.eta(25.0 - 1e-9).unwrap() > 1e6);
        assert_eq!(b.eta(-3.5), None);
        assert_eq!(b.eta(25.0), None);
        assert_eq!(b.eta(f64::NAN), None);
        // Monotone increasing inside the domain.
        let mut last = f64::NEG_INFINITY;
        for k in 1..1000 {
            let e = -3.5 + 28.5 * k as f64 / 1000.0;
            let v = b.eta(e).unwrap();
            assert!(v > last);
            last = v;
        }
    }

    #[test]
    fn erratum_d_eta_d_e_uses_upper_times_lower() {
        // Hand value: Ob = 2, Ou = 1, e = 0.5: 2*1*(2*1+0.25)/((1.5^2)(1.5^2)) = 4.5/5.0625.
        let v = BarrierBounds { lower: 1.0, upper: 2.0 }.evaluate(0.5).unwrap();
        assert!((v.d_error - 4.5 / 5.0625).abs() < 1e-14);
    }

    proptest! {
        #[test]
        fn partials_match_finite_differences(lo in 0.01f64..10.0, hi in 0.01f64..10.0, frac in 0.02f64..0.98) {
            let e = -lo + frac * (lo + hi);
            let b = BarrierBounds { lower: lo, upper: hi };
            let v = b.evaluate(e).unwrap();
            let scale = 1.0 + v.d_error.abs();
            let de = fd(|x| b.eta(x).unwrap(), e);
            prop_assert!((de - v.d_error).abs() < 1e-5 * scale, "de {} vs {}", de, v.d_error);
            let du = fd(|x| BarrierBounds { lower: lo, upper: x }.eta(e).unwrap(), hi);
            prop_assert!((du - v.d_upper).abs() < 1e-5 * (1.0 + v.d_upper.abs()) * scale);
            let dl = fd(|x| BarrierBounds { lower: x, upper: hi }.eta(e).unwrap(), lo);
            prop_assert!((dl - v.d_lower).abs() < 1e-5 * (1.0 + v.d_lower.abs()) * scale);
        }

        #[test]
        fn eta_has_the_sign_of_the_error(lo in 0.01f64..10.0, hi in 0.01f64..10.0, frac in 0.001f64..0.999) {
            let e = -lo + frac * (lo + hi);
            let b = BarrierBounds { lower: lo, upper: hi };
            let v = b.evaluate(e).unwrap();
            prop_assert!(v.eta * e >= 0.0);
            prop_assert!(v.d_error > 0.0);
        }
    }
}
