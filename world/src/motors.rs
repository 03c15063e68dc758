//! The robots' motors (`[actuation]`): each robot's velocity state follows its command
//! through the model of [`enclose_common::math::motors`], with the scale error of its
//! wheels drawn once per robot from the seed.

use crate::noise::generator;
use enclose_common::actuation::{ActuationSpec, Motors};
use enclose_common::math::motors::{brake, respond};
use enclose_common::{ByRobot, RobotId};
use rand::RngExt;

/// Tag of the scale-error draws among the run's generators.
const SCALE_TAG: u64 = 0x6d6f_746f_7273;

/// The motors of a run.
#[derive(Debug, Clone)]
pub struct Drives {
    model: Motors,
    /// Per robot, the factor `1 + e` its wheels turn a command into.
    scale: Vec<f64>,
}

impl Drives {
    /// The motors of `robots` robots as `spec` describes them (None: ideal motors).
    pub fn new(spec: &ActuationSpec, robots: usize) -> Option<Self> {
        if spec.is_ideal() {
            return None;
        }
        let e = spec.odometry_scale_error;
        let scale = RobotId::all(robots).map(|id| 1.0 + e * generator(spec.seed, id, 0, SCALE_TAG).random_range(-1.0..=1.0)).collect();
        Some(Self { model: spec.motors(), scale })
    }

    /// Robot `id`'s wheels' factor `1 + e`.
    pub fn scale(&self, id: RobotId) -> f64 {
        *self.scale.of(id)
    }

    /// Robot `id`'s velocity over the next step of `dt` s from `state`, towards `target`
    /// (the command as its wheels turn it, within the motor limits).
    pub fn respond(&self, state: (f64, f64), target: (f64, f64), dt: f64) -> (f64, f64) {
        respond(&self.model, state, target, dt)
    }

    /// The velocity over the next step of `dt` s of a hard brake from `state`.
    pub fn brake(&self, state: (f64, f64), dt: f64) -> (f64, f64) {
        brake(&self.model, state, dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_errors_are_drawn_per_robot_within_the_bound_and_reproducibly() {
        let spec = ActuationSpec { odometry_scale_error: 0.1, seed: 5, ..Default::default() };
        let (a, b) = (Drives::new(&spec, 20).unwrap(), Drives::new(&spec, 20).unwrap());
        assert_eq!(a.scale, b.scale);
        assert!(a.scale.iter().all(|k| (0.9..=1.1).contains(k)));
        assert!(a.scale.windows(2).any(|w| w[0] != w[1]), "{:?}", a.scale);
        assert!(Drives::new(&ActuationSpec::default(), 3).is_none());
    }
}
