//! The sensors of `[sensing]` ([`enclose_common::sensing`]) applied to each true reading:
//! field of view, dropout, the compass's error turning every vector with it, and each
//! vector's noise, biases and quantisation, in the robot's own frame.
//!
//! Every draw of one robot at one step comes from a ChaCha8 generator keyed by the seed,
//! the robot and the step, in a fixed order (heading, then target, neighbour, each
//! obstacle, each proximity disc; a dropout draw for every item whether or not it is
//! seen), so a reading does not depend on the process that makes it nor on the readings
//! before it. The constant biases are drawn once from the seed and the robot; the slowly
//! varying ones are the only state, saved with the world's.

use enclose_common::msg::world_to_agent::{SensedDisc, SensorReading};
use enclose_common::sensing::{SensingSpec, TRUNCATION};
use enclose_common::{ByRobot, RobotId, Vec2};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Stream tags of the generators: per robot and step, or per robot for the constant biases.
const PER_STEP: u64 = 1;
const CONSTANT: u64 = 2;
const DRIFT: u64 = 3;

/// One robot's slowly varying biases: `(x, y, heading)` in its own frame (m, m, rad).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DriftState {
    pub bias: [f64; 3],
}

/// The slowly varying biases of every robot and when they were last advanced: what a
/// snapshot saves of the sensors.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NoiseState {
    /// Simulated time of the last update (s); None before the first reading.
    pub time: Option<f64>,
    pub robots: Vec<DriftState>,
}

/// The sensors of a run.
#[derive(Debug, Clone)]
pub struct Noise {
    spec: SensingSpec,
    /// Per robot, the constant biases `(x, y, heading)`.
    constant: Vec<[f64; 3]>,
    state: NoiseState,
}

/// A standard normal draw truncated at [`TRUNCATION`] sigmas (redrawn beyond).
fn truncated(rng: &mut ChaCha8Rng) -> f64 {
    loop {
        let x: f64 = StandardNormal.sample(rng);
        if x.abs() <= TRUNCATION {
            return x;
        }
    }
}

pub(crate) fn generator(seed: u64, robot: RobotId, step: u64, tag: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    for (chunk, word) in key.chunks_exact_mut(8).zip([seed, u64::from(robot.get()), step, tag]) {
        chunk.copy_from_slice(&word.to_le_bytes());
    }
    ChaCha8Rng::from_seed(key)
}

/// `x` to the nearest multiple of `step` (unchanged when `step` is 0).
fn quantise(x: f64, step: f64) -> f64 {
    if step > 0.0 {
        (x / step).round() * step
    } else {
        x
    }
}

fn rotate(v: Vec2, angle: f64) -> Vec2 {
    let (s, c) = angle.sin_cos();
    Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

impl Noise {
    /// The sensors of `robots` robots as `spec` describes them (None: exact sensing).
    pub fn new(spec: &SensingSpec, robots: usize) -> Option<Self> {
        if spec.is_exact() {
            return None;
        }
        let constant = RobotId::all(robots)
            .map(|id| {
                let mut rng = generator(spec.seed, id, 0, CONSTANT);
                let mut component = || {
                    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    sign * spec.position_bias_mean + spec.position_bias_stddev * truncated(&mut rng)
                };
                let (x, y) = (component(), component());
                [x, y, spec.heading_bias + spec.heading_bias_stddev * truncated(&mut rng)]
            })
            .collect();
        Some(Self { spec: spec.clone(), constant, state: NoiseState { time: None, robots: vec![DriftState::default(); robots] } })
    }

    pub fn state(&self) -> &NoiseState {
        &self.state
    }

    /// Restores the slowly varying biases a snapshot saved.
    pub fn restore(&mut self, state: NoiseState) -> Result<(), String> {
        if state.robots.len() != self.state.robots.len() {
            return Err(format!("its sensor state holds {} robots, the scenario has {}", state.robots.len(), self.state.robots.len()));
        }
        self.state = state;
        Ok(())
    }

    /// Advances every robot's slowly varying biases to `time` (a first-order Gauss-Markov
    /// process, exact over any interval, held within 3 sigma), from the draws of `step`.
    pub fn advance(&mut self, time: f64, step: u64) {
        let s = &self.spec;
        let sigma = [s.position_dynamic_bias_stddev, s.position_dynamic_bias_stddev, s.heading_dynamic_bias_stddev];
        let tau = [s.position_dynamic_bias_correlation_time, s.position_dynamic_bias_correlation_time, s.heading_dynamic_bias_correlation_time];
        if sigma.iter().all(|&x| x == 0.0) || self.state.time == Some(time) {
            self.state.time = Some(time);
            return;
        }
        let elapsed = self.state.time.map(|t| (time - t).max(0.0));
        for (id, robot) in self.state.robots.by_robot_mut() {
            let mut rng = generator(s.seed, id, step, DRIFT);
            for k in 0..3 {
                let w = truncated(&mut rng);
                robot.bias[k] = match elapsed {
                    // From the stationary distribution at the first reading.
                    None => sigma[k] * w,
                    Some(dt) => {
                        let a = (-dt / tau[k]).exp();
                        a * robot.bias[k] + sigma[k] * (1.0 - a * a).sqrt() * w
                    }
                }
                .clamp(-TRUNCATION * sigma[k], TRUNCATION * sigma[k]);
            }
        }
        self.state.time = Some(time);
    }

    /// Robot `id`'s reading `r` (the truth, its heading `theta`) as its sensors give it.
    pub fn apply(&self, id: RobotId, theta: f64, r: &mut SensorReading) {
        let s = &self.spec;
        let mut rng = generator(s.seed, id, r.step, PER_STEP);
        let (constant, drift) = (*self.constant.of(id), self.state.robots.of(id).bias);
        // The compass, and the error it turns every vector by.
        let compass = quantise(theta + s.heading_noise * truncated(&mut rng) + constant[2] + drift[2], s.heading_precision);
        r.heading = compass;
        let in_view = |v: Vec2| {
            let off = (v.y.atan2(v.x) - theta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            off.abs() <= 0.5 * s.field_of_view
        };
        // A vector as sensed: in the robot's frame, with noise and biases, quantised, then
        // turned to world axes by the compass.
        let sensed = |truth: Vec2, rng: &mut ChaCha8Rng| {
            let body = rotate(truth, -theta);
            let sigma = s.position_noise + s.position_noise_per_range * truth.norm();
            let noisy = Vec2::new(
                quantise(body.x + sigma * truncated(rng) + constant[0] + drift[0], s.position_precision),
                quantise(body.y + sigma * truncated(rng) + constant[1] + drift[1], s.position_precision),
            );
            rotate(noisy, compass)
        };
        let seen = |visible: &mut u8, v: &mut [f64; 2], rng: &mut ChaCha8Rng| {
            let dropped = rng.random::<f64>() < s.dropout;
            let truth = Vec2::from(*v);
            let value = sensed(truth, rng);
            if *visible != 0 && (dropped || !in_view(truth)) {
                *visible = 0;
                *v = [0.0; 2];
            } else if *visible != 0 {
                *v = value.into();
            }
        };
        seen(&mut r.target_visible, &mut r.target, &mut rng);
        seen(&mut r.neighbour_visible, &mut r.neighbour, &mut rng);
        let mut kept = 0;
        for k in 0..r.obstacle_count as usize {
            let (mut visible, mut v) = (1u8, r.obstacles[k].offset);
            seen(&mut visible, &mut v, &mut rng);
            if visible != 0 {
                r.obstacles[kept] = SensedDisc { offset: v, radius: r.obstacles[k].radius };
                kept += 1;
            }
        }
        r.obstacle_count = kept as u8;
        // (No draw for the proximity dropout unless there is one: runs without it read what
        // they read before it existed.)
        let mut kept = 0;
        for k in 0..r.proximity_count as usize {
            let dropped = s.proximity_dropout > 0.0 && rng.random::<f64>() < s.proximity_dropout;
            let value = sensed(Vec2::from(r.proximity[k].offset), &mut rng);
            if !dropped {
                r.proximity[kept] = SensedDisc { offset: value.into(), radius: r.proximity[k].radius };
                kept += 1;
            }
        }
        r.proximity_count = kept as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading() -> SensorReading {
        let mut r = SensorReading::empty(1, 40, 0.4, 0.3);
        r.target = [5.0, 1.0];
        r.target_visible = 1;
        r.neighbour = [-0.5, 2.0];
        r.neighbour_visible = 1;
        r.obstacles[0] = SensedDisc { offset: [3.0, -4.0], radius: 0.6 };
        r.obstacle_count = 1;
        r.proximity[0] = SensedDisc { offset: [0.9, 0.4], radius: 0.5 };
        r.proximity_count = 1;
        r
    }

    fn spec() -> SensingSpec {
        SensingSpec {
            position_noise: 0.02,
            position_noise_per_range: 0.005,
            position_bias_mean: 0.01,
            position_bias_stddev: 0.003,
            position_dynamic_bias_stddev: 0.004,
            position_dynamic_bias_correlation_time: 0.5,
            position_precision: 0.001,
            heading_noise: 0.01,
            heading_bias: 0.002,
            heading_dynamic_bias_stddev: 0.003,
            seed: 11,
            ..Default::default()
        }
    }

    #[test]
    fn exact_sensing_draws_nothing() {
        assert!(Noise::new(&SensingSpec::default(), 3).is_none());
    }

    #[test]
    fn the_same_seed_robot_and_step_give_the_same_reading_and_another_step_another() {
        let mut a = Noise::new(&spec(), 2).unwrap();
        let mut b = Noise::new(&spec(), 2).unwrap();
        a.advance(0.4, 40);
        b.advance(0.4, 40);
        let (mut ra, mut rb) = (reading(), reading());
        a.apply(RobotId::nth(1), 0.3, &mut ra);
        b.apply(RobotId::nth(1), 0.3, &mut rb);
        assert_eq!(ra, rb);
        assert_ne!(ra, reading(), "noise was applied");
        let mut rc = reading();
        rc.step = 41;
        a.apply(RobotId::nth(1), 0.3, &mut rc);
        assert_ne!(rc.target, ra.target);
    }

    /// Every error lies within the declared bound, in the robot's frame turned by the
    /// compass error; over many steps the white noise has about its standard deviation.
    #[test]
    fn every_error_is_within_the_declared_bound() {
        let s = spec();
        let bounds = s.bounds();
        let mut noise = Noise::new(&s, 1).unwrap();
        let truth = reading();
        let mut heading_errors = Vec::new();
        for step in 0..4000u64 {
            noise.advance(step as f64 * 0.01, step);
            let mut r = truth;
            r.step = step;
            noise.apply(RobotId::nth(1), 0.3, &mut r);
            let turn = r.heading - 0.3;
            assert!(turn.abs() <= bounds.heading + 1e-12, "compass error {turn}");
            heading_errors.push(turn);
            let pairs = [
                (truth.target, r.target),
                (truth.neighbour, r.neighbour),
                (truth.obstacles[0].offset, r.obstacles[0].offset),
                (truth.proximity[0].offset, r.proximity[0].offset),
            ];
            for (t, got) in pairs {
                let t = Vec2::from(t);
                let err = (Vec2::from(got) - rotate(t, turn)).norm();
                assert!(err <= bounds.position + bounds.position_per_range * t.norm() + 1e-12, "step {step}: error {err} at range {}", t.norm());
            }
        }
        let mean = heading_errors.iter().sum::<f64>() / heading_errors.len() as f64;
        let sd = (heading_errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / heading_errors.len() as f64).sqrt();
        // White 0.01 and a drift of 0.003 (correlation 0.5 s over 40 s: about independent).
        let want = (0.01f64.powi(2) + 0.003f64.powi(2)).sqrt();
        assert!((sd - want).abs() < 0.15 * want, "compass sd {sd} vs {want}");
    }

    #[test]
    fn dropout_and_the_field_of_view_hide_items_but_never_a_proximity_disc() {
        let s = SensingSpec { dropout: 0.3, field_of_view: 1.0, seed: 3, ..Default::default() };
        let noise = Noise::new(&s, 1).unwrap();
        let (mut seen_target, mut seen_neighbour) = (0, 0);
        for step in 0..2000u64 {
            let mut r = reading();
            r.step = step;
            noise.apply(RobotId::nth(1), 0.3, &mut r);
            seen_target += r.target_visible as u32;
            seen_neighbour += r.neighbour_visible as u32;
            assert_eq!(r.proximity_count, 1);
            assert_eq!(r.proximity[0], reading().proximity[0], "no noise: exact offsets");
            // The obstacle at bearing -53 degrees lies outside +-0.5 rad of 0.3 rad.
            assert_eq!(r.obstacle_count, 0);
        }
        // The target at bearing 0.197 rad is in view (0.103 rad off the heading): seen
        // about 70% of the time; the neighbour at 104 degrees never.
        assert!((seen_target as f64 / 2000.0 - 0.7).abs() < 0.05, "{seen_target}");
        assert_eq!(seen_neighbour, 0);
    }

    #[test]
    fn the_proximity_dropout_hides_proximity_discs_and_nothing_else() {
        let s = SensingSpec { proximity_dropout: 0.25, seed: 5, ..Default::default() };
        let noise = Noise::new(&s, 1).unwrap();
        let mut seen = 0;
        for step in 0..4000u64 {
            let mut r = reading();
            r.step = step;
            r.proximity[1] = SensedDisc { offset: [-1.0, 0.2], radius: 0.3 };
            r.proximity_count = 2;
            let full = r;
            noise.apply(RobotId::nth(1), 0.3, &mut r);
            assert!(r.target_visible == 1 && r.neighbour_visible == 1 && r.obstacle_count == 1, "step {step}: {r:?}");
            // The kept ones in order, where they are (but for rounding: turned to the
            // robot's frame and back).
            let kept: Vec<_> = r.proximity_discs().to_vec();
            let mut rest = full.proximity_discs().iter();
            let same = |a: &SensedDisc, b: &SensedDisc| a.radius == b.radius && (Vec2::from(a.offset) - Vec2::from(b.offset)).norm() < 1e-12;
            assert!(kept.iter().all(|k| rest.any(|d| same(d, k))), "step {step}: {kept:?}");
            seen += kept.len();
        }
        assert!((seen as f64 / 8000.0 - 0.75).abs() < 0.02, "{seen} of 8000 discs seen");
    }
}
