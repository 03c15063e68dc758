//! The obstacle potential (20)-(22).

/// Potential `delta` of (20) for one robot-obstacle pair.
///
/// where:
/// - `safety = r_ci = r_i + r_ob`: the distance below which robot and obstacle touch (m)
/// - `range = R_ci`: the obstacle avoidance range, `r_ci < R_ci <= rho_hi_i` (m)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstaclePotential {
    /// `r_ci` (m).
    pub safety: f64,
    /// `R_ci` (m).
    pub range: f64,
}

/// `delta` and `d delta / d rho*` at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PotentialValue {
    /// `delta_i` (20), 1/m.
    pub delta: f64,
    /// `d delta_i / d rho*_i` (21), 1/m^2.
    pub d_distance: f64,
}

impl ObstaclePotential {
    /// Joint of the two branches: `M_ci = (2 r_ci + R_ci) / 3` (20).
    pub fn joint(&self) -> f64 {
        (2.0 * self.safety + self.range) / 3.0
    }

    /// `delta` (20) and its derivative (21) at the orbit-to-obstacle distance
    /// `rho*_i` (19):
    /// - `1/(rho* - r_c)` and `-1/(rho* - r_c)^2` for `r_c < rho* <= M_c`
    /// - `A rho*^2 - B rho* + C = 27 (R_c - rho*)^2 / (4 (R_c - r_c)^3)` and `2 A rho* - B`
    ///   for `M_c < rho* < R_c`, with `A = 27/(4(R_c-r_c)^3)`, `B = 27 R_c/(2(R_c-r_c)^3)`,
    ///   `C = 27 R_c^2/(4(R_c-r_c)^3)`
    /// - `0` and `0` for `rho* >= R_c`
    ///
    /// where `rho*` is in m.
    ///
    /// Returns `None` for `rho* <= r_c`, outside the potential's domain.
    pub fn evaluate(&self, distance: f64) -> Option<PotentialValue> {
        let (rc, big_r) = (self.safety, self.range);
        if distance.is_nan() || distance <= rc {
            return None;
        }
        if distance >= big_r {
            return Some(PotentialValue { delta: 0.0, d_distance: 0.0 });
        }
        if distance <= self.joint() {
            let g = distance - rc;
            return Some(PotentialValue { delta: 1.0 / g, d_distance: -1.0 / (g * g) });
        }
        let w = big_r - rc;
        let a = 27.0 / (4.0 * w * w * w);
        let b = 27.0 * big_r / (2.0 * w * w * w);
        let c = 27.0 * big_r * big_r / (4.0 * w * w * w);
        Some(PotentialValue { delta: a * distance * distance - b * distance + c, d_distance: 2.0 * a * distance - b })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn c1_joint_of_20() {
        let p = ObstaclePotential { safety: 2.5, range: 15.0 };
        let m = p.joint();
        let w = 15.0 - 2.5;
        let below = p.evaluate(m * (1.0 - 1e-15)).unwrap();
        let above = p.evaluate(m * (1.0 + 1e-15)).unwrap();
        assert!((below.delta - 3.0 / w).abs() < 1e-12);
        assert!((above.delta - 3.0 / w).abs() < 1e-12);
        assert!((below.d_distance + 9.0 / (w * w)).abs() < 1e-12);
        assert!((above.d_distance + 9.0 / (w * w)).abs() < 1e-12);
    }

    #[test]
    fn limits_and_domain() {
        let p = ObstaclePotential { safety: 2.5, range: 15.0 };
        assert_eq!(p.evaluate(2.5), None);
        assert_eq!(p.evaluate(1.0), None);
        assert_eq!(p.evaluate(f64::NAN), None);
        assert!(p.evaluate(2.5 + 1e-9).unwrap().delta > 1e8);
        assert_eq!(p.evaluate(15.0).unwrap().delta, 0.0);
        assert_eq!(p.evaluate(40.0).unwrap().d_distance, 0.0);
        // C1 at R_c too: the quadratic and its slope vanish there.
        let v = p.evaluate(15.0 - 1e-9).unwrap();
        assert!(v.delta.abs() < 1e-12 && v.d_distance.abs() < 1e-9);
    }

    #[test]
    fn quadratic_branch_equals_factored_form() {
        let p = ObstaclePotential { safety: 2.5, range: 15.0 };
        for x in [8.0, 10.0, 14.0] {
            let w: f64 = 12.5;
            let want = 27.0 * (15.0 - x) * (15.0 - x) / (4.0 * w.powi(3));
            assert!((p.evaluate(x).unwrap().delta - want).abs() < 1e-12);
        }
    }

    proptest! {
        #[test]
        fn derivative_matches_finite_difference(rc in 0.5f64..5.0, extra in 0.5f64..30.0, frac in 0.01f64..1.2) {
            let p = ObstaclePotential { safety: rc, range: rc + extra };
            let x = rc + frac * extra;
            prop_assume!((x - p.joint()).abs() > 1e-4 && (x - p.range).abs() > 1e-4);
            let h = 1e-7 * (1.0 + x);
            let fd = (p.evaluate(x + h).unwrap().delta - p.evaluate(x - h).unwrap().delta) / (2.0 * h);
            let v = p.evaluate(x).unwrap();
            prop_assert!((fd - v.d_distance).abs() < 1e-5 * (1.0 + v.d_distance.abs()));
            prop_assert!(v.delta >= 0.0 && v.d_distance <= 0.0);
        }
    }
}
