//! The sampled-data law of `enclose_common::math::sampled`, run from what the robot senses.

use super::{status, Controller, Diagnostics};
use enclose_common::math::geometry::{bearing, included_angle, wrap_to_pi};
use enclose_common::math::sampled::{decay, displacement, hold_inputs, next_angle_error, next_radius, tangential_speed, RadialLimits};
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::Vec2;

/// Largest rate (rad/s) at which the law asks the included-angle error to change: a robot
/// that (re)joins far outside the funnel is brought back at this pace, not in one hold.
const ANGLE_RATE_CAP: f64 = 2.0;

/// What the law keeps from the previous reading, for the rates it estimates.
#[derive(Debug, Clone, Default)]
pub(super) struct Memory {
    /// Time (s) and the next neighbour's bearing about the target (rad).
    neighbour: Option<(f64, f64)>,
    /// Time (s) and each sensed obstacle's radius and position relative to the target (m).
    obstacles: Option<(f64, Vec<(f64, Vec2)>)>,
}

impl Memory {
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

impl Controller {
    /// The sampled-data law's command for `reading`, with the robot's dead-reckoned sensor
    /// point at `position`.
    pub(super) fn sampled(&mut self, reading: &SensorReading, position: Vec2) -> ((f64, f64), Diagnostics) {
        let (t, hold, p) = (reading.time, self.step, self.params);
        let mut d = Diagnostics {
            e_rho: f64::NAN,
            e_alpha: f64::NAN,
            eta_rho: f64::NAN,
            eta_alpha: f64::NAN,
            obstacle_margin: f64::INFINITY,
            ..Diagnostics::default()
        };
        let Some(to_target) = reading.target_vector() else {
            return self.stop(d, status::TARGET_LOST);
        };
        let rel = -to_target;
        let rho = rel.norm();
        if rho.is_nan() || rho <= 1e-9 {
            return self.stop(d, status::DISTANCE_OUTSIDE);
        }
        let phi = bearing(&rel);
        let target_estimate = position + to_target;
        // The observer (25) without its barrier drive: a plain estimate of the target's
        // velocity from its successive positions (PAPER-NOTES section 3).
        let vhat = self.observer.advance(t, target_estimate);
        d.e_rho = rho - p.desired_radius;
        if !(rho > p.rho_min && rho < p.rho_max) {
            d.status |= status::DISTANCE_OUTSIDE;
        }
        let sensed: Vec<(f64, Vec2)> = reading.sensed_obstacles().iter().map(|o| (o.radius, Vec2::from(o.offset) - to_target)).collect();
        let mut limits = Vec::with_capacity(sensed.len());
        for (r_ob, rho_0c, rate) in self.memory.obstacle_rates(t, sensed) {
            let r_c = p.radius + r_ob;
            let margin = rho_0c - rho - r_c;
            d.obstacle_margin = d.obstacle_margin.min(margin);
            limits.push(rho_0c + rate * hold - r_c);
        }
        if d.obstacle_margin <= 0.0 {
            d.status |= status::OBSTACLE_INSIDE;
        }
        let radial = RadialLimits { rho_min: p.rho_min, rho_max: p.rho_max, desired: p.desired_radius };
        let rho_next = next_radius(rho, decay(self.gains.k1, hold), radial, limits);
        let s = self.direction.sign();
        let turn = if p.leader {
            self.gains.encircling_rate * hold
        } else {
            self.sampled_turn(reading, &to_target, rho, rho_next, t, &mut d)
        };
        let step = displacement(phi, rho, rho_next, s * turn, vhat, hold);
        let command = hold_inputs(reading.heading, self.offset, step, hold);
        self.observer.hold(t, target_estimate, rel / rho, 0.0);
        d.vhat = vhat.into();
        (command, d)
    }

    /// The turn about the target (rad, in the encircling sense) a follower makes over the
    /// hold: its neighbour's, plus what brings `e_alpha` to its next target.
    fn sampled_turn(&mut self, reading: &SensorReading, to_target: &Vec2, rho: f64, rho_next: f64, t: f64, d: &mut Diagnostics) -> f64 {
        let hold = self.step;
        let Some(to_next) = reading.neighbour_vector() else {
            d.status |= status::NEIGHBOUR_LOST;
            self.memory.neighbour = None;
            return 0.0;
        };
        let s = self.direction.sign();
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
        let omega_next = self.memory.neighbour_rate(t, neighbour_bearing, s);
        let target = next_angle_error(e, decay(self.gains.k2 + 1.0, hold), self.funnel.bounds(t + hold));
        let e_next = e + (target - e).clamp(-ANGLE_RATE_CAP * hold, ANGLE_RATE_CAP * hold);
        let rho_mid = 0.5 * (rho + rho_next);
        tangential_speed(rho_mid, omega_next, e, e_next, hold) * hold / rho_mid
    }
}
