//! The sampled-data law of `enclose_common::math::sampled`, run from what the robot senses.

use super::{status, Controller, Diagnostics};
use enclose_common::actuation::Motors;
use enclose_common::math::geometry::{bearing, included_angle, wrap_to_pi};
use enclose_common::math::sampled::{decay, displacement, hold_inputs, next_angle_error, next_radius, settled_radius, tangential_speed, Pace, RadialLimits};
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::Vec2;

/// Largest rate (rad/s) at which the law asks the included-angle error to change: a robot
/// that (re)joins far outside the funnel is brought back at this pace, not in one hold.
const ANGLE_RATE_CAP: f64 = 2.0;

/// Share of the sensor point's acceleration each of the law's two channels (the distance
/// to the target, the arc to the next neighbour) may plan to brake with; the rest is left
/// for the target's and the neighbour's own changes of speed, which the law follows.
const CHANNEL_SHARE: f64 = 0.5;

/// How the sampled-data law paces its channels for motors with acceleration limits
/// (None: the motors can take any speed within a hold, and the law plans as printed).
/// The sensor point's acceleration is, up to the terms of the turn itself (`v omega`,
/// `d omega^2`), `dv/dt` along the heading and `|d| d omega/dt` across it: the smaller of
/// the declared `max_accel` and `|d| max_angular_accel` is what each channel gets a share
/// of ([`CHANNEL_SHARE`]); a command is planned as felt after the lag and the hold.
pub(super) fn pace(motors: &Motors, offset: f64, hold: f64) -> Option<Pace> {
    let across = motors.max_angular_accel.map(|alpha| offset.abs() * alpha);
    let accel = match (motors.max_accel, across) {
        (Some(a), Some(b)) => a.min(b),
        (a, b) => a.or(b)?,
    };
    Some(Pace { accel: CHANNEL_SHARE * accel, delay: motors.lag + hold })
}

/// What the law keeps from the previous reading, for the rates it estimates.
#[derive(Debug, Clone, Default)]
pub(super) struct Memory {
    /// Time (s) and the next neighbour's bearing about the target (rad).
    neighbour: Option<(f64, f64)>,

    /// Time (s) and each sensed obstacle's radius and position relative to the target (m).
    obstacles: Option<(f64, Vec<(f64, Vec2)>)>,
    /// Time (s) and the smoothed target velocity (m/s).
    target_velocity: Option<(f64, Vec2)>,
}

/// Time constant of the smoothed target velocity, in holds (see [`Memory::smoothed`]).
const SMOOTHING_HOLDS: f64 = 5.0;

impl Memory {
    /// The target velocity `vhat` smoothed over [`SMOOTHING_HOLDS`] holds of `hold` s:
    /// `v_f <- v_f + (1 - e^(-dt/tau)) (vhat - v_f)`. The observer at the paper's gains
    /// is the raw difference of successive target estimates (its decay over a hold of
    /// 1e-2 s is e^-48); when commands take effect at times the robot only predicts, its
    /// dead reckoning is off by mm, which that difference turns into tenths of m/s.
    fn smoothed(&mut self, t: f64, vhat: Vec2, hold: f64) -> Vec2 {
        let v = match self.target_velocity {
            Some((t0, v0)) if t > t0 => v0 + (vhat - v0) * (1.0 - (-(t - t0) / (SMOOTHING_HOLDS * hold)).exp()),
            Some((_, v0)) => v0,
            None => vhat,
        };
        self.target_velocity = Some((t, v));
        v
    }

    /// The next neighbour's angular rate about the target (rad/s, encircling sense `s`),
    /// from its bearing now and at the last reading; 0 without one.
    fn neighbour_rate(&mut self, t: f64, bearing_now: f64, s: f64) -> f64 {
        let rate = match self.neighbour {
            Some((t0, b0)) if t > t0 => s * wrap_to_pi(bearing_now - b0) / (t - t0),
            _ => 0.0,
        };
        self.neighbour = Some((t, bearing_now));
        rate
    }

    /// Each sensed obstacle's target distance `rho_0c` now and its rate (m/s) from the last
    /// reading (0 for one not seen then: matched by radius, within 1 m).
    fn obstacle_rates(&mut self, t: f64, now: Vec<(f64, Vec2)>) -> Vec<(f64, f64, f64)> {
        let out = now
            .iter()
            .map(|&(r, at)| {
                let rate = self.obstacles.as_ref().filter(|(t0, _)| t > *t0).and_then(|(t0, before)| {
                    before
                        .iter()
                        .filter(|(r0, _)| (r0 - r).abs() <= 1e-9 * (1.0 + r))
                        .map(|(_, p)| (p, (p - at).norm()))
                        .filter(|(_, moved)| *moved < 1.0)
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .map(|(p, _)| (at.norm() - p.norm()) / (t - t0))
                });
                (r, at.norm(), rate.unwrap_or(0.0))
            })
            .collect();
        self.obstacles = Some((t, now));
        out
    }
}

/// What the estimators make of a reading, at the time it was sampled: the law's rates.
#[derive(Debug, Clone, Default)]
pub(super) struct Estimates {
    /// The target's velocity (m/s), from the observer (25) without its barrier drive.
    pub(super) vhat: Vec2,
    /// The next neighbour's angular rate about the target (rad/s, encircling sense); 0
    /// without one.
    pub(super) neighbour_rate: f64,
    /// Each sensed obstacle's rate of `rho_0c` (m/s), in the reading's order.
    pub(super) obstacle_rates: Vec<f64>,
}

impl Controller {
    /// Runs the estimators on `reading` as sensed (never on a prediction: a rate estimated
    /// from predicted values would feed on itself), the sensor point dead-reckoned at
    /// `position`; `lagging`: the command takes effect after the reading's time (the
    /// target velocity is then smoothed). `None` when the target is not sensed or no
    /// bearing to it exists.
    pub(super) fn estimate(&mut self, reading: &SensorReading, position: Vec2, lagging: bool) -> Option<Estimates> {
        let t = reading.time;
        let Some(to_target) = reading.target_vector().filter(|v| v.norm() > 1e-9) else {
            self.observer.forget_sample();
            return None;
        };
        let rel = -to_target;
        let rho = rel.norm();
        let target_estimate = position + to_target;
        // The observer (25) without its barrier drive: a plain estimate of the target's
        // velocity from its successive positions (PAPER-NOTES section 3).
        let raw = self.observer.advance(t, target_estimate);
        self.observer.hold(t, target_estimate, rel / rho, 0.0);
        let vhat = if lagging { self.memory.smoothed(t, raw, self.step) } else { raw };
        let mut neighbour_rate = match reading.neighbour_vector() {
            Some(to_next) => self.memory.neighbour_rate(t, bearing(&(to_next - to_target)), self.direction.sign()),
            None => {
                self.memory.neighbour = None;
                0.0
            }
        };
        // Noisy sensors: the tracks' velocities, not differences of noisy readings.
        let vhat = match &self.tracks {
            Some(tracks) => {
                neighbour_rate = tracks.neighbour_rate(self.direction.sign()).unwrap_or(0.0);
                tracks.target_velocity().unwrap_or(vhat)
            }
            None => vhat,
        };
        let obstacle_rates = match &self.tracks {
            // The tracks' rates, in the order of the obstacles of the reading they cleaned.
            Some(tracks) => tracks.obstacle_rates(),
            None => {
                let sensed = reading.sensed_obstacles().iter().map(|o| (o.radius, Vec2::from(o.offset) - to_target)).collect();
                self.memory.obstacle_rates(t, sensed).into_iter().map(|(_, _, rate)| rate).collect()
            }
        };
        Some(Estimates { vhat, neighbour_rate, obstacle_rates })
    }

    /// The sampled-data law's command for `reading` (as sensed, or carried forward to when
    /// the command takes effect), with the rates `est` estimated from the reading as
    /// sensed (none: the target is not sensed).
    pub(super) fn sampled(&mut self, reading: &SensorReading, est: Option<&Estimates>) -> ((f64, f64), Diagnostics) {
        let (t, hold, p) = (reading.time, self.step, self.params);
        let mut d = super::unmeasured();
        let Some(to_target) = reading.target_vector() else {
            return self.stop(d, status::TARGET_LOST);
        };
        let rel = -to_target;
        let rho = rel.norm();
        let Some(est) = est.filter(|_| !(rho.is_nan() || rho <= 1e-9)) else {
            return self.stop(d, status::DISTANCE_OUTSIDE);
        };
        let phi = bearing(&rel);
        let vhat = est.vhat;
        d.e_rho = rho - p.desired_radius;
        if !(rho > p.rho_min && rho < p.rho_max) {
            d.status |= status::DISTANCE_OUTSIDE;
        }
        // Each obstacle's orbit limit `rho_0c - r_c` now and at the next instant.
        let mut limits = Vec::with_capacity(reading.sensed_obstacles().len());
        for (o, rate) in reading.sensed_obstacles().iter().zip(est.obstacle_rates.iter().chain(std::iter::repeat(&0.0))) {
            let (r_ob, rho_0c) = (o.radius, (Vec2::from(o.offset) - to_target).norm());
            let r_c = p.radius + r_ob;
            let margin = rho_0c - rho - r_c;
            d.obstacle_margin = d.obstacle_margin.min(margin);
            limits.push((rho_0c - r_c, rho_0c + rate * hold - r_c));
        }
        if d.obstacle_margin <= 0.0 {
            d.status |= status::OBSTACLE_INSIDE;
        }
        let radial = RadialLimits { rho_min: p.rho_min, rho_max: p.rho_max, desired: p.desired_radius };
        let mut rho_next = next_radius(rho, decay(self.gains.k1, hold), radial, limits.iter().map(|l| l.1));
        if let Some(pace) = self.pace {
            // Close on where the distance settles no faster than the motors stop there.
            let rest = settled_radius(radial, limits.iter().map(|l| l.0));
            let rest_rate = (settled_radius(radial, limits.iter().map(|l| l.1)) - rest) / hold;
            rho_next = rho + pace.paced(rho, rho_next - rho, rest, rest_rate, hold);
        }
        let s = self.direction.sign();
        let turn =
            if p.leader { self.gains.encircling_rate * hold } else { self.sampled_turn(reading, &to_target, (rho, rho_next), est.neighbour_rate, t, &mut d) };
        let step = displacement(phi, rho, rho_next, s * turn, vhat, hold);
        let command = hold_inputs(reading.heading, self.offset, step, hold);
        d.vhat = vhat.into();
        (command, d)
    }

    /// The turn about the target (rad, in the encircling sense) a follower makes over the
    /// hold: its neighbour's, plus what brings `e_alpha` to its next target.
    fn sampled_turn(&self, reading: &SensorReading, to_target: &Vec2, (rho, rho_next): (f64, f64), omega_next: f64, t: f64, d: &mut Diagnostics) -> f64 {
        let hold = self.step;
        let Some(to_next) = reading.neighbour_vector() else {
            d.status |= status::NEIGHBOUR_LOST;
            return 0.0;
        };
        let neighbour_bearing = bearing(&(to_next - to_target));
        let alpha = included_angle(bearing(&-to_target), neighbour_bearing, self.direction);
        let e = alpha - self.params.desired_angle;
        d.e_alpha = e;
        if !self.funnel.bounds(t).contains(e) {
            d.status |= status::ANGLE_OUTSIDE_FUNNEL;
        }
        if !self.params.angle_bounds().contains(e) {
            d.status |= status::ANGLE_OUTSIDE_HARD;
        }
        let target = next_angle_error(e, decay(self.gains.k2 + 1.0, hold), self.funnel.bounds(t + hold));
        let mut e_next = e + (target - e).clamp(-ANGLE_RATE_CAP * hold, ANGLE_RATE_CAP * hold);
        let rho_mid = 0.5 * (rho + rho_next);
        if let Some(pace) = self.pace {
            // The arc to the desired angle closed no faster than the motors stop on it.
            e_next = e + pace.paced(rho_mid * e, rho_mid * (e_next - e), 0.0, 0.0, hold) / rho_mid;
        }
        tangential_speed(rho_mid, omega_next, e, e_next, hold) * hold / rho_mid
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_law_paces_itself_by_the_tighter_of_the_declared_acceleration_limits() {
        let m = |a, alpha| Motors { lag: 0.05, max_accel: a, max_angular_accel: alpha, scale_error: 0.0 };
        assert_eq!(pace(&m(None, None), 0.2, 0.01), None, "a lag alone: the law plans as printed");
        let p = pace(&m(Some(2.0), None), 0.2, 0.01).expect("paced");
        assert!(p.accel == CHANNEL_SHARE * 2.0 && (p.delay - 0.06).abs() < 1e-15, "the lag and the hold: {p:?}");
        // 10 rad/s^2 at 0.2 m is 2 m/s^2 across the heading; 5 is 1.
        assert_eq!(pace(&m(Some(2.0), Some(5.0)), 0.2, 0.01).map(|p| p.accel), Some(CHANNEL_SHARE * 1.0));
        assert_eq!(pace(&m(None, Some(10.0)), 0.2, 0.01).map(|p| p.accel), Some(CHANNEL_SHARE * 2.0));
        assert_eq!(pace(&m(None, Some(10.0)), -0.2, 0.01).map(|p| p.accel), Some(CHANNEL_SHARE * 2.0), "a sensor behind the axle");
    }

    #[test]
    fn the_smoothed_target_velocity_follows_a_step_with_its_time_constant_and_ignores_a_spike() {
        let (hold, mut m) = (0.01, Memory::default());
        assert_eq!(m.smoothed(0.0, Vec2::new(1.0, 0.0), hold), Vec2::new(1.0, 0.0), "the first estimate as it is");
        // A step to 0: after one time constant (5 holds) 1/e of it is left.
        let mut v = Vec2::zeros();
        for k in 1..=5 {
            v = m.smoothed(k as f64 * hold, Vec2::zeros(), hold);
        }
        assert!((v.x - (-1.0f64).exp()).abs() < 1e-12, "{v}");
        // One raw estimate off by 0.3 m/s (dead reckoning off by 3 mm over a hold) moves it
        // by a fifth of that at most.
        let before = m.smoothed(0.06, Vec2::zeros(), hold);
        let after = m.smoothed(0.07, Vec2::new(0.3, 0.0), hold);
        assert!((after - before).norm() < 0.3 * (1.0 - (-0.2f64).exp()) + 1e-12);
        assert_eq!(m.smoothed(0.07, Vec2::new(9.0, 9.0), hold), after, "no time passed: unchanged");
    }
}
