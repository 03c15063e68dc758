//! The control laws (26) and (27).

use super::barrier::{BarrierBounds, BarrierValue};
use super::potential::PotentialValue;
use crate::Vec2;

/// Radial drive shared by `u_1i` (26) and the observer (25):
/// `g_i = eta_rho (d eta_rho / d e_rho) - delta_i (d delta_i / d rho*_i)`.
///
/// where:
/// - `distance`: barrier value of the distance error `e_rho` (7) against the bounds (8)
/// - `obstacle`: potential (20)-(21) of the nearest obstacle; zero outside its range
///
/// Returns `g_i` in 1/m (for the paper's units).
pub fn radial_drive(distance: &BarrierValue, obstacle: &PotentialValue) -> f64 {
    distance.eta * distance.d_error - obstacle.delta * obstacle.d_distance
}

/// Radial input `u_1i = -k_1i g_i` (26), (27).
///
/// where:
/// - `k1`: gain `k_1i > 0` (m^2/s for the paper's units, so that `u_1` is in m/s)
/// - `drive`: `g_i` from [`radial_drive`]
pub fn radial_input(k1: f64, drive: f64) -> f64 {
    -k1 * drive
}

/// Everything `u_2i` of (26) depends on.
#[derive(Debug, Clone, Copy)]
pub struct TangentialInputs {
    /// Gain `k_2i > 0`.
    pub k2: f64,
    /// `rho_i` (4), m.
    pub rho: f64,
    /// Funnel bounds `(Omega_lo, Omega_hi)` at the current time (14), rad.
    pub bounds: BarrierBounds,
    /// `(d Omega_lo/dt, d Omega_hi/dt)`, rad/s.
    pub bound_rates: (f64, f64),
    /// Barrier value of `e_alpha` against `bounds`.
    pub angle: BarrierValue,
}

/// Tangential input `u_2i` of (26), read as PAPER-NOTES section 2 explains:
///
/// `u_2 = -k_2 Ob Ou eta rho - (d eta/d Ob * Ob' + d eta/d Ou * Ou') / (d eta/d e) * rho
///        - eta (d eta/d e) / rho - eta (d eta/d e) rho`
///
/// where:
/// - `eta`, `d eta/d *`: the angle barrier (23)-(24) at `e_alpha`
/// - `Ob`, `Ou`: funnel bounds `Omega_hi`, `Omega_lo` (rad); `Ob'`, `Ou'` their rates (rad/s)
/// - `rho`: distance `rho_i` (m)
///
/// Returns `u_2i` in m/s along the tangent `phibar_i`.
pub fn tangential_input(x: &TangentialInputs) -> f64 {
    let a = &x.angle;
    let (rate_lo, rate_hi) = x.bound_rates;
    let funnel_motion = (a.d_upper * rate_hi + a.d_lower * rate_lo) / a.d_error;
    let coupling = a.eta * a.d_error;
    -x.k2 * x.bounds.upper * x.bounds.lower * a.eta * x.rho - funnel_motion * x.rho - coupling / x.rho - coupling * x.rho
}

/// Encircling speed of the leading robot in (27): `wbar * rho_n` (m/s).
///
/// where `wbar > 0` is the design angular rate (rad/s) and `rho_n` the distance (m).
pub fn encircling_speed(wbar: f64, rho: f64) -> f64 {
    wbar * rho
}

/// Desired sensor-point velocity of (26)/(27): `phi_i u_1 + phibar_i u_t + vhat_0i`,
/// with `u_t = u_2i` for a follower and `u_t = wbar rho_n` for the leader.
///
/// where:
/// - `phi`: unit vector from target to sensor point (5)
/// - `tangent`: `phibar_i` in the encircling direction
/// - `radial`: `u_1i` (m/s); `tangential`: `u_t` (m/s)
/// - `vhat`: the observer's target-velocity estimate (25), m/s
pub fn sensor_velocity(phi: &Vec2, tangent: &Vec2, radial: f64, tangential: f64, vhat: &Vec2) -> Vec2 {
    phi * radial + tangent * tangential + vhat
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Substituting (26) into (24) must give exactly the eta_alpha terms of (42):
    /// `eta * eta_dot = -k2 Ob Ou (d eta/de) eta^2 - (eta/rho d eta/de)^2 - (eta d eta/de)^2`
    /// when the tangential motion of the sensor point is `u_2` and the neighbour is still.
    #[test]
    fn u2_cancels_funnel_motion_as_in_42() {
        let f = crate::math::PrecisionFunnel {
            lower: crate::math::ExpFunnel { initial: 0.7, limit: 0.005, rate: 0.6, start: 0.0 },
            upper: crate::math::ExpFunnel { initial: 0.18, limit: 0.005, rate: 0.6, start: 0.0 },
        };
        let (t, e, rho, k2) = (1.3, -0.1, 4.0, 1.0);
        let bounds = f.bounds(t);
        let angle = bounds.evaluate(e).unwrap();
        let rates = f.rates(t);
        let u2 = tangential_input(&TangentialInputs { k2, rho, bounds, bound_rates: rates, angle });
        // e_dot = u2 / rho (neighbour still, no observer error); eta_dot from (24).
        let e_dot = u2 / rho;
        let eta_dot = angle.d_upper * rates.1 + angle.d_lower * rates.0 + angle.d_error * e_dot;
        let lhs = angle.eta * eta_dot;
        let c = angle.eta * angle.d_error;
        let rhs = -k2 * bounds.upper * bounds.lower * angle.d_error * angle.eta * angle.eta - (c / rho).powi(2) - c * c;
        assert!((lhs - rhs).abs() < 1e-9 * (1.0 + rhs.abs()), "{lhs} vs {rhs}");
        // And the same with a finite-difference time derivative of eta along the motion.
        let h = 1e-7;
        let eta_later = f.bounds(t + h).eta(e + e_dot * h).unwrap();
        let eta_before = f.bounds(t - h).eta(e - e_dot * h).unwrap();
        let fd = (eta_later - eta_before) / (2.0 * h);
        assert!((fd - eta_dot).abs() < 1e-5 * (1.0 + eta_dot.abs()));
    }

    #[test]
    fn radial_input_moves_inward_near_an_obstacle() {
        let distance = BarrierBounds { lower: 3.5, upper: 25.0 }.evaluate(0.0).unwrap();
        let pot = crate::math::ObstaclePotential { safety: 2.5, range: 15.0 }.evaluate(4.0).unwrap();
        let u1 = radial_input(5.0, radial_drive(&distance, &pot));
        assert!(u1 < 0.0);
    }
}
