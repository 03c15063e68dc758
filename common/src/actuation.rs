//! Real motors (`[actuation]` of a scenario): what the world does between a command and
//! the robot's motion, and the bounds an agent is told, as a motor driver's data sheet
//! tells them ([`Motors`]); never the per-robot draws.
//!
//! Each robot's velocity state `(v, omega)` follows its command through a first-order
//! lag (`lag`, s) whose rate of change is saturated at `max_accel` (m/s^2) and
//! `max_angular_accel` (rad/s^2), both inputs slowed together so that the state moves on
//! the straight line towards the command (a coordinated limit, as trajectory-following
//! drivers do). The wheels turn a command into `(1 + e)` times it, with `e` drawn once
//! per robot uniformly in `[-odometry_scale_error, odometry_scale_error]` (wrong wheel
//! radii, slip), and the wheel encoders, which count turns of the wheels, report the
//! velocity off by the same factor. The mathematics is in [`crate::math::motors`].

use serde::{Deserialize, Serialize};

/// The `[actuation]` table. Every field is optional; the defaults are ideal motors (the
/// command is the motion, at once).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ActuationSpec {
    /// Time constant of the response of `v` and `omega` to the command (s); 0: none.
    pub lag: f64,
    /// Largest `|dv/dt|` (m/s^2); absent: unlimited.
    pub max_accel: Option<f64>,
    /// Largest `|d omega/dt|` (rad/s^2); absent: unlimited.
    pub max_angular_accel: Option<f64>,
    /// Largest relative error of the wheels' response and of the odometry, in [0, 0.5).
    pub odometry_scale_error: f64,
    /// Seed of the per-robot scale errors.
    pub seed: u64,
}

/// What a robot's motors do to its commands, as declared: what the world applies and what
/// an agent's safety filter plans for.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Motors {
    /// Lag `tau` (s).
    pub lag: f64,
    /// Acceleration limits `a` (m/s^2) and `alpha` (rad/s^2); None: unlimited.
    pub max_accel: Option<f64>,
    pub max_angular_accel: Option<f64>,
    /// Largest relative scale error `epsilon` of the response and the odometry.
    pub scale_error: f64,
}

impl Motors {
    /// Whether these are ideal motors: the command is the motion, at once.
    pub fn is_ideal(&self) -> bool {
        *self == Motors::default()
    }
}

impl ActuationSpec {
    /// The declared motor model (what every robot's data sheet says).
    pub fn motors(&self) -> Motors {
        Motors { lag: self.lag, max_accel: self.max_accel, max_angular_accel: self.max_angular_accel, scale_error: self.odometry_scale_error }
    }

    /// Whether this table leaves the motors ideal (nothing is drawn; the fingerprint is
    /// that of a run without it).
    pub fn is_ideal(&self) -> bool {
        self.motors().is_ideal()
    }

    /// What is wrong with this table, naming the field and the rule (validation's
    /// `actuation.` prefix is added by the caller).
    pub fn problems(&self) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        if !(self.lag.is_finite() && (0.0..=10.0).contains(&self.lag)) {
            out.push(("lag", format!("{} s must lie in [0, 10]: the time constant of the motors' response", self.lag)));
        }
        for (name, limit) in [("max_accel", self.max_accel), ("max_angular_accel", self.max_angular_accel)] {
            if let Some(a) = limit {
                if !(a.is_finite() && a > 0.0) {
                    out.push((name, format!("{a} must be a finite number > 0 (leave it out for no limit)")));
                }
            }
        }
        if !(0.0..0.5).contains(&self.odometry_scale_error) {
            out.push((
                "odometry_scale_error",
                format!("{} must lie in [0, 0.5): the largest relative error of the wheels' response", self.odometry_scale_error),
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_ideal_and_bad_values_are_named() {
        assert!(ActuationSpec::default().is_ideal() && ActuationSpec::default().problems().is_empty());
        assert!(ActuationSpec { seed: 3, ..Default::default() }.is_ideal(), "a seed alone changes nothing");
        let bad = ActuationSpec { lag: -0.1, max_accel: Some(0.0), max_angular_accel: Some(f64::NAN), odometry_scale_error: 0.5, seed: 0 };
        let named: Vec<&str> = bad.problems().iter().map(|p| p.0).collect();
        assert_eq!(named, ["lag", "max_accel", "max_angular_accel", "odometry_scale_error"]);
    }
}
