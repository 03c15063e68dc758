//! The target-velocity observer (25), run from relative positions only
//! (PAPER-NOTES section 3).

use crate::Vec2;

/// Observer (25) in its local, sampled form.
///
/// (25) reads `vhat' = Gamma (-K (vhat - v0) - phi g)` with `g` the radial drive of
/// [`crate::math::control::radial_drive`]. With `a_j = sigma_j k_j` it is
/// `vhat_j' = -a_j (vhat_j - v0_j + phi_j g / k_j)`, linear in `vhat`. The agent never
/// knows `v0`; it knows the target position up to a constant,
/// `p0_est = q_i + (p0 - p_si)`, from its dead-reckoned sensor point `q_i` and the sensed
/// vector to the target, so over one sample `v0 dt = d p0_est` (a constant odometry
/// offset cancels). Holding `phi` and `g` over the sample, as the command is held, the
/// update is exact for a target moving at the sample's mean velocity:
///
/// `vhat_j(t + h) = exp(-a_j h) vhat_j(t) + (1 - exp(-a_j h)) (dp0_j / h - phi_j g / k_j)`
///
/// where:
/// - `sigma_j`, `k_j`: diagonals of `Gamma_0i` and `K_0i` (positive)
/// - `h`: time between samples (s)
/// - `dp0`: change of the target estimate over the sample (m)
#[derive(Debug, Clone)]
pub struct VelocityObserver {
    sigma: [f64; 2],
    k: [f64; 2],
    estimate: Vec2,
    held: Option<Held>,
}

#[derive(Debug, Clone, Copy)]
struct Held {
    t: f64,
    target: Vec2,
    phi: Vec2,
    drive: f64,
}

impl VelocityObserver {
    /// A fresh observer with `vhat = initial`.
    pub fn new(sigma: [f64; 2], k: [f64; 2], initial: Vec2) -> Self {
        Self { sigma, k, estimate: initial, held: None }
    }

    /// Current estimate `vhat_0i` (m/s).
    pub fn estimate(&self) -> Vec2 {
        self.estimate
    }

    /// Advances the estimate to time `t`, given the target estimate `p0_est` at `t`
    /// (dead-reckoned sensor point plus sensed vector to the target, m). The first call
    /// only records the sample.
    pub fn advance(&mut self, t: f64, target_estimate: Vec2) -> Vec2 {
        if let Some(h) = self.held {
            let dt = t - h.t;
            if dt > 0.0 {
                let mean_velocity = (target_estimate - h.target) / dt;
                for j in 0..2 {
                    let a = self.sigma[j] * self.k[j];
                    let decay = (-a * dt).exp();
                    let forcing = mean_velocity[j] - h.phi[j] * h.drive / self.k[j];
                    self.estimate[j] = decay * self.estimate[j] + (1.0 - decay) * forcing;
                }
            }
        }
        self.estimate
    }

    /// Holds the observer input over the coming sample: the time and target estimate of
    /// this sample, `phi_i` and the radial drive `g_i` used for the command.
    pub fn hold(&mut self, t: f64, target_estimate: Vec2, phi: Vec2, drive: f64) {
        self.held = Some(Held { t, target: target_estimate, phi, drive });
    }

    /// Forgets the held sample (e.g. after the robot lost the target): the next
    /// [`advance`](Self::advance) only records.
    pub fn forget_sample(&mut self) {
        self.held = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against a fine explicit integration of (25) with the true v0: the sampled form,
    /// fed only positions, tracks it.
    #[test]
    fn matches_fine_integration_of_25_without_knowing_v0() {
        let (sigma, k) = ([60.0, 60.0], [80.0, 80.0]);
        let v0 = |t: f64| Vec2::new(0.2, 0.2 * (0.05 * t).sin());
        let p0 = |t: f64| Vec2::new(5.0 + 0.2 * t, 5.0 + 4.0 * (1.0 - (0.05 * t).cos()));
        let offset = Vec2::new(-3.0, 7.0); // unknown constant odometry offset
        let phi = Vec2::new(0.6, 0.8);
        let drive = |t: f64| 0.3 * (2.0 * t).cos();
        let h = 1e-4;
        let mut obs = VelocityObserver::new(sigma, k, Vec2::zeros());
        let mut fine = Vec2::zeros();
        let sub = 100;
        for step in 0..20_000 {
            let t = step as f64 * h;
            obs.advance(t, p0(t) + offset);
            obs.hold(t, p0(t) + offset, phi, drive(t));
            for m in 0..sub {
                let tt = t + m as f64 * h / sub as f64;
                for j in 0..2 {
                    let d = sigma[j] * (-k[j] * (fine[j] - v0(tt)[j]) - phi[j] * drive(t));
                    fine[j] += d * h / sub as f64;
                }
            }
        }
        let est = obs.advance(2.0, p0(2.0) + offset);
        assert!((est - fine).norm() < 2e-4, "{est:?} vs {fine:?}");
        // And it converges to v0 - phi g / k.
        let want = v0(2.0) - phi * drive(2.0 - h) / 80.0;
        assert!((est - want).norm() < 1e-3);
    }
}
