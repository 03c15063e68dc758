//! Estimates fit for noisy sensors (a run with `[sensing]`): constant-velocity Kalman
//! filters of the target and of the next neighbour, from local sensing only. Each point
//! is tracked in the agent's own frame (its dead-reckoned sensor point plus the sensed
//! vector), so the filter sees the point's own motion, not the robot's.
//!
//! The measurement's spread comes from the declared bounds (a 3-sigma truncation: a third
//! of each component's bound, and the compass's, which turns a vector of length `r` by up
//! to `r` times its bound); the motion model is a white acceleration of standard
//! deviation [`TARGET_ACCEL`] or [`NEIGHBOUR_ACCEL`]. A point the sensor misses (dropout,
//! field of view) is predicted on for up to [`COAST`] s, its uncertainty growing, and is
//! then given up. With exact sensing none of this runs.

use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::sensing::SensingBounds;
use enclose_common::Vec2;
use nalgebra::{Matrix2, Vector2};

/// Standard deviation of the target's acceleration the filter plans for (m/s^2).
pub(super) const TARGET_ACCEL: f64 = 1.0;
/// ... and of the next neighbour's, a robot that steers (m/s^2).
pub(super) const NEIGHBOUR_ACCEL: f64 = 5.0;
/// Longest a missed point is predicted on (s).
pub(super) const COAST: f64 = 0.5;
/// Velocity spread (m/s) a track starts with.
const INITIAL_SPEED_SPREAD: f64 = 5.0;

/// One point's position and velocity in the agent's frame, with one covariance shared by
/// both axes (the errors are isotropic): `cov` over (position, velocity) of an axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Track {
    pub p: Vec2,
    pub v: Vec2,
    cov: Matrix2<f64>,
    /// Time of the estimate (s) and of the last measurement.
    time: f64,
    measured: f64,
}

impl Track {
    fn start(time: f64, z: Vec2, var_m: f64) -> Self {
        Track { p: z, v: Vec2::zeros(), cov: Matrix2::new(var_m, 0.0, 0.0, INITIAL_SPEED_SPREAD.powi(2)), time, measured: time }
    }

    /// Carried forward to `time` under a white acceleration of spread `accel` (m/s^2).
    fn predict(&mut self, time: f64, accel: f64) {
        let dt = time - self.time;
        if dt <= 0.0 {
            return;
        }
        let f = Matrix2::new(1.0, dt, 0.0, 1.0);
        let q = accel * accel * Matrix2::new(dt.powi(4) / 4.0, dt.powi(3) / 2.0, dt.powi(3) / 2.0, dt * dt);
        self.cov = f * self.cov * f.transpose() + q;
        self.p += self.v * dt;
        self.time = time;
    }

    /// The measurement `z` of the position with per-component variance `var_m`; returns
    /// the normalised innovation squared (about 2 on average for a filter whose model
    /// fits).
    fn update(&mut self, z: Vec2, var_m: f64) -> f64 {
        let s = self.cov[(0, 0)] + var_m;
        let gain = Vector2::new(self.cov[(0, 0)], self.cov[(1, 0)]) / s;
        let innovation = z - self.p;
        self.p += gain[0] * innovation;
        self.v += gain[1] * innovation;
        let ikh = Matrix2::new(1.0 - gain[0], 0.0, -gain[1], 1.0);
        self.cov = ikh * self.cov;
        self.cov = 0.5 * (self.cov + self.cov.transpose());
        self.measured = self.time;
        innovation.norm_squared() / s
    }

    /// The position's standard deviation per component (m).
    #[cfg(test)]
    pub fn spread(&self) -> f64 {
        self.cov[(0, 0)].sqrt()
    }
}

/// An obstacle as last sensed, in the agent's frame: where (m), how fast it went between
/// its last two sightings (m/s), its radius (m) and when (s).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sighting {
    p: Vec2,
    v: Vec2,
    radius: f64,
    time: f64,
}

/// Farthest (m) an obstacle may seem to move between two readings and still be the same.
const SAME_OBSTACLE: f64 = 1.0;

/// The target's and the next neighbour's tracks, the obstacles last sensed, and how well
/// the target's track fits.
#[derive(Debug, Clone)]
pub(super) struct Tracks {
    bounds: SensingBounds,
    pub target: Option<Track>,
    pub neighbour: Option<Track>,
    obstacles: Vec<Sighting>,
    /// Sum and count of the target's normalised innovations squared.
    nis: (f64, u64),
}

impl Tracks {
    /// The tracks of a robot whose sensors err within `bounds`; None with exact sensing.
    pub fn new(bounds: SensingBounds) -> Option<Self> {
        let noisy = bounds.position > 0.0 || bounds.position_per_range > 0.0 || bounds.heading > 0.0 || bounds.may_miss;
        noisy.then_some(Tracks { bounds, target: None, neighbour: None, obstacles: Vec::new(), nis: (0.0, 0) })
    }

    /// Per-component variance of a sensed vector of length `r` (m^2).
    fn variance(&self, r: f64) -> f64 {
        let position = self.bounds.position_error(r) / (3.0 * std::f64::consts::SQRT_2);
        let turned = r * self.bounds.heading / 3.0;
        (position * position + turned * turned).max(1e-18)
    }

    /// One point's track after a reading at `time`: updated with `sensed` (the vector to
    /// it, from the sensor point at `position`), predicted on when it was missed, given up
    /// when missed for longer than [`COAST`].
    fn follow(&self, track: Option<Track>, time: f64, position: Vec2, sensed: Option<Vec2>, accel: f64) -> (Option<Track>, Option<f64>) {
        match (track, sensed) {
            (None, None) => (None, None),
            (None, Some(c)) => (Some(Track::start(time, position + c, self.variance(c.norm()))), None),
            (Some(mut t), Some(c)) => {
                t.predict(time, accel);
                let nis = t.update(position + c, self.variance(c.norm()));
                (Some(t), Some(nis))
            }
            (Some(mut t), None) => {
                t.predict(time, accel);
                ((time - t.measured <= COAST).then_some(t), None)
            }
        }
    }

    /// `reading` with the vectors to the target and the next neighbour replaced by the
    /// tracks' estimates (and filled in from them when the sensor missed one), the sensor
    /// point dead-reckoned at `position`.
    pub fn clean(&mut self, reading: &SensorReading, position: Vec2) -> (SensorReading, Option<f64>) {
        let t = reading.time;
        let (target, nis) = self.follow(self.target, t, position, reading.target_vector(), TARGET_ACCEL);
        let (neighbour, _) = self.follow(self.neighbour, t, position, reading.neighbour_vector(), NEIGHBOUR_ACCEL);
        if let Some(x) = nis {
            self.nis = (self.nis.0 + x, self.nis.1 + 1);
        }
        (self.target, self.neighbour) = (target, neighbour);
        let mut out = *reading;
        let fill = |track: Option<Track>, visible: &mut u8, v: &mut [f64; 2]| {
            if let Some(track) = track {
                *v = (track.p - position).into();
                *visible = 1;
            }
        };
        fill(self.target, &mut out.target_visible, &mut out.target);
        fill(self.neighbour, &mut out.neighbour_visible, &mut out.neighbour);
        self.keep_obstacles(&mut out, position);
        (out, nis)
    }

    /// The obstacles of `out` as sensed, plus each one sensed within the last [`COAST`] s
    /// that the sensor missed now (same radius, none sensed within [`SAME_OBSTACLE`] of
    /// where it would be), carried on at its last velocity.
    fn keep_obstacles(&mut self, out: &mut SensorReading, position: Vec2) {
        let t = out.time;
        let now: Vec<Sighting> = out
            .sensed_obstacles()
            .iter()
            .map(|o| {
                let p = position + Vec2::from(o.offset);
                let before = self.nearest(o.radius, p, t);
                let v = before.filter(|b| t > b.time).map_or(Vec2::zeros(), |b| (p - b.p) / (t - b.time));
                Sighting { p, v, radius: o.radius, time: t }
            })
            .collect();
        let missed: Vec<Sighting> = self
            .obstacles
            .iter()
            .filter(|b| t - b.time <= COAST && !now.iter().any(|n| n.radius == b.radius && (n.p - (b.p + b.v * (t - b.time))).norm() < SAME_OBSTACLE))
            .copied()
            .collect();
        let mut count = out.obstacle_count as usize;
        for m in &missed {
            if count < out.obstacles.len() {
                out.obstacles[count] =
                    enclose_common::msg::world_to_agent::SensedDisc { offset: (m.p + m.v * (t - m.time) - position).into(), radius: m.radius };
                count += 1;
            }
        }
        out.obstacle_count = count as u8;
        self.obstacles = now;
        self.obstacles.extend(missed);
    }

    /// The remembered obstacle of radius `radius` nearest `p` where it would be at `t`.
    fn nearest(&self, radius: f64, p: Vec2, t: f64) -> Option<Sighting> {
        self.obstacles
            .iter()
            .filter(|b| b.radius == radius)
            .map(|b| (b, (b.p + b.v * (t - b.time) - p).norm()))
            .filter(|(_, d)| *d < SAME_OBSTACLE)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(b, _)| *b)
    }

    /// The target's velocity (m/s), once tracked.
    pub fn target_velocity(&self) -> Option<Vec2> {
        self.target.map(|t| t.v)
    }

    /// The next neighbour's angular rate about the target (rad/s, in the sense `sign`):
    /// `r x r' / |r|^2` of the tracks' relative position and velocity.
    pub fn neighbour_rate(&self, sign: f64) -> Option<f64> {
        let (t, n) = (self.target?, self.neighbour?);
        let (r, dr) = (n.p - t.p, n.v - t.v);
        let r2 = r.norm_squared();
        (r2 > 1e-12).then(|| sign * (r.x * dr.y - r.y * dr.x) / r2)
    }

    /// The mean normalised innovation squared of the target's updates (2 when the model
    /// fits: two components), and how many there were.
    #[cfg(test)]
    pub fn target_consistency(&self) -> (f64, u64) {
        (if self.nis.1 > 0 { self.nis.0 / self.nis.1 as f64 } else { f64::NAN }, self.nis.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::ChaCha8Rng;
    use rand::{RngExt, SeedableRng};

    /// A target at constant velocity seen through truncated noise of 2 cm per component
    /// at a 0.01 s period: the track's velocity is unbiased and far better than the
    /// difference of two readings (whose spread is 2.8 m/s), and its innovations are
    /// consistent with the model.
    #[test]
    fn a_constant_velocity_target_is_tracked_within_its_noise() {
        let bounds = SensingBounds { position: std::f64::consts::SQRT_2 * 0.06, ..Default::default() };
        let mut tracks = Tracks::new(bounds).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut noise = || {
            // Uniform within +-3 sigma of a 2 cm sigma: no worse than the truncated Gaussian.
            0.06 * (2.0 * rng.random::<f64>() - 1.0)
        };
        let velocity = Vec2::new(0.2, -0.1);
        let (mut errors, mut worst) = (Vec::new(), 0.0f64);
        for k in 0..3000 {
            let t = k as f64 * 0.01;
            let truth = Vec2::new(3.0, 4.0) + velocity * t;
            let mut r = SensorReading::empty(1, k, t, 0.0);
            r.target = (truth + Vec2::new(noise(), noise())).into();
            r.target_visible = 1;
            tracks.clean(&r, Vec2::zeros());
            if k > 500 {
                let e = tracks.target_velocity().unwrap() - velocity;
                errors.push(e);
                worst = worst.max(e.norm());
            }
        }
        let mean = errors.iter().sum::<Vec2>() / errors.len() as f64;
        assert!(mean.norm() < 0.02, "biased: {mean}");
        assert!(worst < 0.3, "worst velocity error {worst} m/s");
        let (nis, count) = tracks.target_consistency();
        assert_eq!(count, 2999);
        // Uniform noise of half-width 3 sigma has variance 3 sigma^2: the NIS runs above 2.
        assert!(nis > 1.0 && nis < 8.0, "{nis}");
    }

    #[test]
    fn a_missed_target_is_predicted_on_then_given_up() {
        let mut tracks = Tracks::new(SensingBounds { position: 0.01, may_miss: true, ..Default::default() }).unwrap();
        for k in 0..100u64 {
            let t = k as f64 * 0.01;
            let mut r = SensorReading::empty(1, k, t, 0.0);
            r.target = [5.0 + t, 0.0];
            r.target_visible = 1;
            tracks.clean(&r, Vec2::zeros());
        }
        // Missed for 0.3 s: predicted at about 1 m/s, filled into the reading.
        let missed = SensorReading::empty(1, 130, 1.29, 0.0);
        let (out, nis) = tracks.clean(&missed, Vec2::zeros());
        assert_eq!(nis, None, "a missed target is no measurement");
        assert_eq!(out.target_visible, 1);
        assert!((out.target[0] - 6.29).abs() < 0.01, "{:?}", out.target);
        assert!(tracks.target.unwrap().spread() > 0.001);
        // Missed for longer than the coast: given up, and the reading says so.
        let gone = SensorReading::empty(1, 200, 2.0, 0.0);
        assert_eq!(tracks.clean(&gone, Vec2::zeros()).0.target_visible, 0);
        assert!(tracks.target.is_none());
        assert!(Tracks::new(SensingBounds::default()).is_none(), "exact sensing tracks nothing");
    }
}
