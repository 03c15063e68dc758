//! The motor model of [`crate::actuation`] and what it means for a command's path: the
//! world's step ([`respond`]) and a certified bound on how far the sensor point's true
//! path strays from the commanded arc ([`excursion`]), which the safety filter adds to
//! every gap it keeps.
//!
//! **The gap.** Under a constant target `x* = (v*, omega*)` the state `x` moves towards it
//! on a straight line, so the gap `x* - x` keeps its direction and shrinks by one factor
//! for both inputs. In the time units `Gamma = max(|v* - v| / a, |omega* - omega| / alpha)`
//! (the time the rate limits alone would need) one world step of length `dt` turns
//! `Gamma` into `max(Gamma e^(-dt/tau), Gamma - dt)`, never more than the continuous
//! `dGamma/ds = -min(1, Gamma / tau)` gives. So the gap after `s` seconds is at most
//! `g_0 h(s)`, with the relative gap
//!
//! `h(s) = 1 - s / Gamma_0` while `Gamma > tau`, then `(tau / Gamma_0) e^(-(s - s_1) / tau)`
//! from `s_1 = Gamma_0 - tau` on (`h(s) = e^(-s/tau)` when `Gamma_0 <= tau`),
//!
//! increasing in `Gamma_0`: the worst start is the one with the largest normalised gap.
//!
//! where: `a`, `alpha` the acceleration limits (m/s^2, rad/s^2; unlimited: no term),
//! `tau` the lag (s), `g_0` the gap at the start.

use crate::actuation::Motors;

/// The state after one world step of `dt` (s) from `state = (v, omega)` towards `target`
/// (the lag, then the rate limits, both inputs slowed together).
pub fn respond(m: &Motors, state: (f64, f64), target: (f64, f64), dt: f64) -> (f64, f64) {
    let gap = (target.0 - state.0, target.1 - state.1);
    // 1 - e^(-dt/tau), exactly 1 without a lag.
    let mut share = if m.lag > 0.0 { -(-dt / m.lag).exp_m1() } else { 1.0 };
    if let Some(a) = m.max_accel {
        if gap.0 != 0.0 {
            share = share.min(a * dt / gap.0.abs());
        }
    }
    if let Some(a) = m.max_angular_accel {
        if gap.1 != 0.0 {
            share = share.min(a * dt / gap.1.abs());
        }
    }
    if share >= 1.0 {
        return target;
    }
    (state.0 + share * gap.0, state.1 + share * gap.1)
}

/// The state after one world step of `dt` (s) of a hard brake from `state`: the motor
/// driver's stop at its acceleration limits, without the lag (what the world does when a
/// command expires; instant without limits).
pub fn brake(m: &Motors, state: (f64, f64), dt: f64) -> (f64, f64) {
    respond(&Motors { lag: 0.0, ..*m }, state, (0.0, 0.0), dt)
}

/// `Gamma` of a gap `(gv, gw)` (m/s, rad/s): the seconds the rate limits alone need (s).
pub fn normalised_gap(m: &Motors, gv: f64, gw: f64) -> f64 {
    let by = |g: f64, limit: Option<f64>| limit.map_or(0.0, |a| g.abs() / a);
    by(gv, m.max_accel).max(by(gw, m.max_angular_accel))
}

/// `H(T) = integral_0^T h(s) ds` (s): the relative gap integrated over `T` seconds.
pub fn gap_integral(m: &Motors, gamma0: f64, t: f64) -> f64 {
    let tau = m.lag;
    if gamma0 <= tau {
        // (tau > 0 here unless both are 0: then the response is immediate.)
        return if tau > 0.0 { -tau * (-t / tau).exp_m1() } else { 0.0 };
    }
    let s1 = gamma0 - tau;
    let linear = |s: f64| s - s * s / (2.0 * gamma0);
    if t <= s1 {
        return linear(t);
    }
    let tail = if tau > 0.0 { -(tau * tau / gamma0) * (-(t - s1) / tau).exp_m1() } else { 0.0 };
    linear(s1) + tail
}

/// Where the velocity state may be: a box of `v` (m/s) and `omega` (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VelocityBox {
    pub v: (f64, f64),
    pub omega: (f64, f64),
}

impl VelocityBox {
    /// Standing still, exactly.
    pub const STILL: VelocityBox = VelocityBox { v: (0.0, 0.0), omega: (0.0, 0.0) };

    /// The state `(v, omega)` as odometry off by up to the relative `error` reports it.
    pub fn measured(v: f64, omega: f64, error: f64) -> Self {
        let span = |x: f64| {
            let (a, b) = (x * (1.0 - error), x * (1.0 + error));
            (a.min(b), a.max(b))
        };
        Self { v: span(v), omega: span(omega) }
    }

    /// The smallest box holding this one and `(v, omega)` off by up to `error`.
    pub fn with(self, v: f64, omega: f64, error: f64) -> Self {
        let o = Self::measured(v, omega, error);
        Self { v: (self.v.0.min(o.v.0), self.v.1.max(o.v.1)), omega: (self.omega.0.min(o.omega.0), self.omega.1.max(o.omega.1)) }
    }

    /// The farthest `v`, `omega` of the box from `(v, omega)`.
    fn farthest(&self, v: f64, omega: f64) -> (f64, f64) {
        ((v - self.v.0).abs().max((v - self.v.1).abs()), (omega - self.omega.0).abs().max((omega - self.omega.1).abs()))
    }

    /// The largest `|v|` and `|omega|` in the box.
    pub fn largest(&self) -> (f64, f64) {
        (self.v.0.abs().max(self.v.1.abs()), self.omega.0.abs().max(self.omega.1.abs()))
    }
}

/// What real motors add to a command's window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excursion {
    /// How far (m) the sensor point's true path may stray from the commanded arc until the
    /// command expires, plus how far it coasts after the world brakes it then.
    pub stray: f64,
    /// How long (s) the brake may take: other discs keep moving meanwhile.
    pub stop: f64,
}

/// The [`Excursion`] of the command `(v, omega)` started from the same pose as its arc,
/// over the `t` seconds until it expires: for a velocity state anywhere in `start` when
/// the command starts, and a sensor-point speed never above `cap` (m/s).
///
/// With `|Dv(s)| <= g_v h(s) + eps |v|` and `|Domega(s)| <= g_w h(s) + eps |omega|` (`g_v`,
/// `g_w` the gaps from the farthest corner of `start` to the command, widened by the
/// scale error),
///
/// `e(T) <= (g_v + d g_w) H(T) + eps (|v| + d |omega|) T + |u| (g_w T H(T) + eps |omega| T^2 / 2)`
///
/// (the speed difference in the robot's frame, and the heading error `phi(s) <= integral
/// |Domega|` times the command's speed `|u|`, with `|R(phi) - I| <= |phi|`). The hard brake
/// ([`brake`]) takes at most `t_s = Gamma_T` (both inputs fall linearly together), so the
/// robot coasts at most `S_T t_s / 2` while the others keep moving for up to `t_s`, for the
/// largest speed `S_T` and normalised gap `Gamma_T` the state can have at the expiry.
///
/// where: `d` the sensor offset (m), `eps` the scale error, `V = cap`, `h`, `H` of the
/// module doc.
pub fn excursion(m: &Motors, offset: f64, start: &VelocityBox, (v, omega): (f64, f64), t: f64, cap: f64) -> Excursion {
    let eps = m.scale_error;
    let (fv, fw) = start.farthest(v, omega);
    let (gv, gw) = (fv + eps * v.abs(), fw + eps * omega.abs());
    let h = gap_integral(m, normalised_gap(m, gv, gw), t);
    let speed = (v * v + (offset * omega).powi(2)).sqrt();
    let drift = (gv + offset * gw) * h + eps * (v.abs() + offset * omega.abs()) * t;
    let heading = gw * t * h + 0.5 * eps * omega.abs() * t * t;
    // At the expiry the state lies between `start` and the target, which is the command
    // off by up to `eps`.
    let (lv, lw) = start.with(v, omega, eps).largest();
    let stop = normalised_gap(m, lv, lw);
    let coast = 0.5 * (lv * lv + (offset * lw).powi(2)).sqrt().min(cap) * stop;
    Excursion { stray: drift + speed * heading + coast, stop }
}

#[cfg(test)]
#[path = "motors_tests.rs"]
mod tests;
