//! Imperfect sensors (`[sensing]` of a scenario): what the world does to every reading,
//! after Gazebo's `GaussianNoiseModel` (gz-sensors; SDF `<noise>`), and the bounds that
//! follow from it, which an agent is told as a robot's data sheet would tell its
//! designer ([`SensingBounds`]); never the draws.
//!
//! A sensed vector (to the target, the next neighbour, an obstacle, a proximity disc) is
//! the true one seen through the robot's own compass, plus per component: white noise
//! (Gaussian, `position_noise` plus `position_noise_per_range` times the range, truncated
//! at 3 sigma), a constant bias drawn once per robot and run (`position_bias_mean` with a
//! random sign, spread `position_bias_stddev`, truncated at 3 sigma), a slowly varying
//! bias (first-order Gauss-Markov, `position_dynamic_bias_stddev` with correlation time
//! `position_dynamic_bias_correlation_time`, held within 3 sigma), and quantisation to
//! `position_precision`. The compass has the same terms (`heading_*`). A robot senses in
//! its own frame and turns its readings to world axes with its compass, so a compass
//! error turns every vector of the reading with it: the reading stays consistent in the
//! robot's frame, and distances are kept.
//!
//! The target, neighbour and obstacle sensors see only within `field_of_view` about the
//! heading, and each item they report is missing with probability `dropout`. The
//! proximity sensor (the safety layer's) is omnidirectional; each disc it reports is
//! missing with its own probability `proximity_dropout` (a range sensor and a camera miss
//! differently), which the safety layer plans for ([`SensingBounds::missed_readings`]).
//!
//! Every draw comes from a ChaCha8 generator keyed by `seed`, the robot and the step, so
//! a run is reproducible and a distributed run draws what an in-process one does.

use serde::{Deserialize, Serialize};

/// Sigmas at which every Gaussian draw is truncated: what makes a declared bound exist.
pub const TRUNCATION: f64 = 3.0;

/// The `[sensing]` table. Every field is optional; the defaults are exact sensing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensingSpec {
    /// Standard deviation of each component of every sensed vector (m).
    pub position_noise: f64,
    /// Part of that standard deviation proportional to the vector's length (m per m).
    pub position_noise_per_range: f64,
    /// Mean magnitude of the constant bias of each component (m; its sign is drawn).
    pub position_bias_mean: f64,
    /// Spread of that bias about its mean (m).
    pub position_bias_stddev: f64,
    /// Standard deviation of the slowly varying bias of each component (m).
    pub position_dynamic_bias_stddev: f64,
    /// Its correlation time (s).
    pub position_dynamic_bias_correlation_time: f64,
    /// Quantisation of each component (m); 0: none.
    pub position_precision: f64,
    /// Standard deviation of the compass's white noise (rad).
    pub heading_noise: f64,
    /// Constant compass bias (rad), the same for every robot.
    pub heading_bias: f64,
    /// Spread of a per-robot constant compass bias about `heading_bias` (rad).
    pub heading_bias_stddev: f64,
    /// Standard deviation of the compass's slowly varying bias (rad).
    pub heading_dynamic_bias_stddev: f64,
    /// Its correlation time (s).
    pub heading_dynamic_bias_correlation_time: f64,
    /// Quantisation of the compass (rad); 0: none.
    pub heading_precision: f64,
    /// Probability that one item of the target, neighbour or obstacle sensor is missing
    /// from a reading, in [0, 1).
    pub dropout: f64,
    /// Field of view of the target, neighbour and obstacle sensor (rad), centred on the
    /// heading, in (0, 2 pi].
    pub field_of_view: f64,
    /// Probability that one disc of the proximity sensor is missing from a reading, in
    /// [0, 1).
    pub proximity_dropout: f64,
    /// Seed of every draw.
    pub seed: u64,
}

impl Default for SensingSpec {
    fn default() -> Self {
        Self {
            position_noise: 0.0,
            position_noise_per_range: 0.0,
            position_bias_mean: 0.0,
            position_bias_stddev: 0.0,
            position_dynamic_bias_stddev: 0.0,
            position_dynamic_bias_correlation_time: 1.0,
            position_precision: 0.0,
            heading_noise: 0.0,
            heading_bias: 0.0,
            heading_bias_stddev: 0.0,
            heading_dynamic_bias_stddev: 0.0,
            heading_dynamic_bias_correlation_time: 1.0,
            heading_precision: 0.0,
            dropout: 0.0,
            field_of_view: std::f64::consts::TAU,
            proximity_dropout: 0.0,
            seed: 0,
        }
    }
}

/// What a robot's designer is told about its sensors: the largest errors they make.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SensingBounds {
    /// Largest error of a sensed vector (m) is `position + position_per_range * r` for a
    /// vector of true length `r`.
    pub position: f64,
    pub position_per_range: f64,
    /// Largest compass error (rad).
    pub heading: f64,
    /// Whether the target, neighbour or obstacle sensor may miss an item within its range
    /// (dropout, or a field of view narrower than a full turn).
    pub may_miss: bool,
    /// Probability that the proximity sensor misses one disc in a reading.
    pub proximity_miss: f64,
}

/// The chance (per disc and reading) the safety layer accepts that a disc in proximity
/// range was missed by every one of the last [`SensingBounds::missed_readings`] readings.
pub const MISS_CONFIDENCE: f64 = 1e-9;

impl SensingBounds {
    /// The largest error (m) of a vector sensed with length `sensed` (m): from `|e| <= a
    /// + b r` and `r <= sensed + |e|`, `|e| <= (a + b sensed) / (1 - b)` (validation keeps
    /// `b < 1`).
    pub fn position_error(&self, sensed: f64) -> f64 {
        if self.position == 0.0 && self.position_per_range == 0.0 {
            return 0.0;
        }
        (self.position + self.position_per_range * sensed) / (1.0 - self.position_per_range)
    }

    /// `K`: how many readings in a row may miss a disc in proximity range, the smallest
    /// with `p^K <= MISS_CONFIDENCE` (1 when the sensor misses nothing). A disc seen by
    /// one of the last `K` readings is remembered; one seen by none of them was outside
    /// the range at one of them (or missed `K` times in a row, which the layer does not
    /// plan for).
    ///
    /// where `p` is `proximity_miss`.
    pub fn missed_readings(&self) -> usize {
        let p = self.proximity_miss;
        if !(p > 0.0) {
            return 1;
        }
        if !(p < 1.0) {
            return usize::MAX;
        }
        (MISS_CONFIDENCE.ln() / p.ln()).ceil().max(1.0) as usize
    }
}

impl SensingSpec {
    /// Whether this is exact sensing (nothing is drawn, readings are ground truth).
    pub fn is_exact(&self) -> bool {
        *self == SensingSpec { seed: self.seed, ..SensingSpec::default() }
    }

    /// The bounds the truncations give: per component the white noise, the constant and
    /// the slowly varying bias, and half the quantisation; a vector's two components
    /// together `sqrt(2)` times that.
    pub fn bounds(&self) -> SensingBounds {
        let t = TRUNCATION;
        let component = t * self.position_noise
            + self.position_bias_mean.abs()
            + t * self.position_bias_stddev
            + t * self.position_dynamic_bias_stddev
            + 0.5 * self.position_precision;
        let heading = t * self.heading_noise
            + self.heading_bias.abs()
            + t * self.heading_bias_stddev
            + t * self.heading_dynamic_bias_stddev
            + 0.5 * self.heading_precision;
        SensingBounds {
            position: std::f64::consts::SQRT_2 * component,
            position_per_range: std::f64::consts::SQRT_2 * t * self.position_noise_per_range,
            heading,
            may_miss: self.dropout > 0.0 || self.field_of_view < std::f64::consts::TAU,
            proximity_miss: self.proximity_dropout,
        }
    }

    /// What is wrong with this table, naming the field and the rule (validation's
    /// `sensing.` prefix is added by the caller).
    pub fn problems(&self) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        let non_negative = [
            ("position_noise", self.position_noise),
            ("position_noise_per_range", self.position_noise_per_range),
            ("position_bias_stddev", self.position_bias_stddev),
            ("position_dynamic_bias_stddev", self.position_dynamic_bias_stddev),
            ("position_precision", self.position_precision),
            ("heading_noise", self.heading_noise),
            ("heading_bias_stddev", self.heading_bias_stddev),
            ("heading_dynamic_bias_stddev", self.heading_dynamic_bias_stddev),
            ("heading_precision", self.heading_precision),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                out.push((name, format!("{v} must be a finite number >= 0 (a standard deviation or a step)")));
            }
        }
        for (name, v) in [("position_bias_mean", self.position_bias_mean), ("heading_bias", self.heading_bias)] {
            if !v.is_finite() {
                out.push((name, format!("{v} must be finite")));
            }
        }
        for (name, v) in [
            ("position_dynamic_bias_correlation_time", self.position_dynamic_bias_correlation_time),
            ("heading_dynamic_bias_correlation_time", self.heading_dynamic_bias_correlation_time),
        ] {
            if !(v.is_finite() && v > 0.0) {
                out.push((name, format!("{v} must be a finite number of seconds > 0")));
            }
        }
        if !(0.0..1.0).contains(&self.dropout) {
            out.push(("dropout", format!("{} must lie in [0, 1): the probability that an item is missing", self.dropout)));
        }
        if !(0.0..1.0).contains(&self.proximity_dropout) {
            out.push((
                "proximity_dropout",
                format!("{} must lie in [0, 1): the probability that a disc of the proximity sensor is missing", self.proximity_dropout),
            ));
        }
        if !(self.field_of_view > 0.0 && self.field_of_view <= std::f64::consts::TAU) {
            out.push(("field_of_view", format!("{} rad must lie in (0, 2 pi]", self.field_of_view)));
        }
        let b = self.bounds();
        if self.position_noise_per_range.is_finite() && b.position_per_range >= 1.0 {
            out.push((
                "position_noise_per_range",
                format!(
                    "{}: an error of 3 sigma per component ({:.3} of the range) would let a sensed vector point anywhere; keep it below {:.4}",
                    self.position_noise_per_range,
                    b.position_per_range,
                    1.0 / (std::f64::consts::SQRT_2 * TRUNCATION)
                ),
            ));
        }
        if b.heading.is_finite() && b.heading >= std::f64::consts::FRAC_PI_2 {
            out.push(("heading_noise", format!("the compass errors add up to {:.3} rad, a quarter turn or more: the heading says nothing", b.heading)));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_exact_and_bounds_nothing() {
        let s = SensingSpec::default();
        assert!(s.is_exact() && s.problems().is_empty());
        assert_eq!(s.bounds().position_error(5.0), 0.0);
        assert!(SensingSpec { seed: 7, ..s.clone() }.is_exact(), "a seed alone draws nothing");
        assert!(!SensingSpec { dropout: 0.1, ..s }.is_exact());
    }

    #[test]
    fn the_bound_adds_every_term_at_its_truncation() {
        let s = SensingSpec { position_noise: 0.01, position_bias_mean: 0.002, position_bias_stddev: 0.001, position_precision: 0.004, ..Default::default() };
        let per_component = 0.03 + 0.002 + 0.003 + 0.002;
        assert!((s.bounds().position_error(3.0) - std::f64::consts::SQRT_2 * per_component).abs() < 1e-15);
        // A part proportional to the range: at most (a + b r_s) / (1 - b).
        let s = SensingSpec { position_noise_per_range: 0.01, ..Default::default() };
        let b = std::f64::consts::SQRT_2 * 0.03;
        assert!((s.bounds().position_error(2.0) - b * 2.0 / (1.0 - b)).abs() < 1e-15);
    }

    #[test]
    fn bad_values_are_named() {
        let s = SensingSpec {
            position_noise: -0.1,
            dropout: 1.0,
            proximity_dropout: -0.1,
            field_of_view: 0.0,
            heading_dynamic_bias_correlation_time: 0.0,
            ..Default::default()
        };
        let named: Vec<&str> = s.problems().iter().map(|p| p.0).collect();
        assert_eq!(named, ["position_noise", "heading_dynamic_bias_correlation_time", "dropout", "proximity_dropout", "field_of_view"]);
    }

    #[test]
    fn the_readings_a_disc_may_be_missed_by_make_the_miss_unlikely_enough() {
        let k = |p: f64| SensingBounds { proximity_miss: p, ..Default::default() }.missed_readings();
        assert_eq!(k(0.0), 1, "a sensor that misses nothing: the reading itself");
        for p in [1e-12, 0.01, 0.05, 0.2, 0.5, 0.9] {
            let n = k(p);
            assert!(p.powi(n as i32) <= MISS_CONFIDENCE * (1.0 + 1e-12), "p = {p}: {n}");
            assert!(n == 1 || p.powi(n as i32 - 1) > MISS_CONFIDENCE, "p = {p}: {n} is not the smallest");
        }
        assert_eq!((k(0.05), k(0.2)), (7, 13));
    }
}
