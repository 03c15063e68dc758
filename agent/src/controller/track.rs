//! Estimates fit for noisy sensors (a run with `[sensing]`): constant-velocity Kalman
//! filters of the target, of the next neighbour and of each obstacle (told apart by their
//! radii and by where their tracks predict them), from local sensing only. Each point
//! is tracked in the agent's own frame (its dead-reckoned sensor point plus the sensed
//! vector), so the filter sees the point's own motion, not the robot's.
//!
//! The measurement's spread comes from the declared bounds (a 3-sigma truncation: a third
//! of each component's bound, and the compass's, which turns a vector of length `r` by up
//! to `r` times its bound); the motion model is a white acceleration of standard
//! deviation [`TARGET_ACCEL`], [`NEIGHBOUR_ACCEL`] or [`OBSTACLE_ACCEL`]. A point the sensor misses (dropout,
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
/// ... and of an obstacle's (m/s^2).
pub(super) const OBSTACLE_ACCEL: f64 = 1.0;
/// Longest a missed point is predicted on (s).
pub(super) const COAST: f64 = 0.5;
/// Velocity spread (m/s) a track starts with.
const INITIAL_SPEED_SPREAD: f64 = 5.0;
/// Largest tracking index `lambda = sigma_a dt^2 / sigma_m` a track runs at: a
/// measurement's spread is taken as at least `sigma_a dt^2 / lambda`. As `lambda` grows
/// (near-exact sensors: a dropout alone, or noise of microns) the steady-state gains of
/// the constant-velocity filter tend to those of an alpha-beta filter with `alpha = 1`,
/// `beta = 2`, on the edge of stability (`4 - 2 alpha - beta = 0`; Kalata, "The tracking
/// index", IEEE Trans. AES 20(2), 1984): its velocity then rings at every departure from
/// the model instead of settling. At `lambda = 1`, `alpha = 0.75` and `beta = 0.5`.
///
/// where: `sigma_a` the planned acceleration's spread (m/s^2), `dt` the time between
/// readings (s), `sigma_m` the measurement's spread per component (m).
const MAX_TRACKING_INDEX: f64 = 1.0;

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
    /// The least measurement variance (m^2) after the last prediction
    /// ([`MAX_TRACKING_INDEX`]).
    floor: f64,
}

impl Track {
    fn start(time: f64, z: Vec2, var_m: f64) -> Self {
        Track { p: z, v: Vec2::zeros(), cov: Matrix2::new(var_m, 0.0, 0.0, INITIAL_SPEED_SPREAD.powi(2)), time, measured: time, floor: 0.0 }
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
        self.floor = (accel * dt * dt / MAX_TRACKING_INDEX).powi(2);
    }

    /// The measurement `z` of the position with per-component variance `var_m` (at least
    /// the floor of [`MAX_TRACKING_INDEX`]); returns
    /// the normalised innovation squared (about 2 on average for a filter whose model
    /// fits).
    fn update(&mut self, z: Vec2, var_m: f64) -> f64 {
        let s = self.cov[(0, 0)] + var_m.max(self.floor);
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

/// An obstacle's track, and its radius (m): the sensor gives radii exactly, and only an
/// obstacle of the same radius can be the same one.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ObstacleTrack {
    track: Track,
    radius: f64,
    /// Where it was last sensed, in the agent's frame (m), the vector's length then (m),
    /// and the sensor point then (m): what the association's gate measures from.
    last: Vec2,
    last_range: f64,
    last_position: Vec2,
}

/// What bounds how far a body can have gone between two readings: the association's gate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Gate {
    /// The declared bound on an obstacle's speed (m/s): `obstacle_speed_bound`, or the
    /// swarm-wide `speed_bound` without it.
    pub obstacle_speed: f64,
    /// The odometry's largest relative error: the dead-reckoned sensor point, in whose
    /// frame the tracks live, is off by up to this share of how far it moved (the wheels'
    /// scale error, and the compass's error turning each stretch).
    pub odometry_error: f64,
}

impl Gate {
    /// The gate of the robot `brief` describes.
    pub fn of(brief: &enclose_common::brief::RobotBrief) -> Self {
        let s = &brief.safety;
        Gate {
            obstacle_speed: s.obstacle_speed_bound.unwrap_or(s.speed_bound).min(s.speed_bound),
            odometry_error: brief.motors.scale_error + brief.sensing.heading,
        }
    }
}

/// The target's, the next neighbour's and the obstacles' tracks, and how well the
/// target's track fits.
#[derive(Debug, Clone)]
pub(super) struct Tracks {
    bounds: SensingBounds,
    gate: Gate,
    pub target: Option<Track>,
    pub neighbour: Option<Track>,
    obstacles: Vec<ObstacleTrack>,
    /// Sum and count of the target's normalised innovations squared.
    nis: (f64, u64),
}

impl Tracks {
    /// The tracks of a robot whose sensors err within `bounds`, among obstacles bounded
    /// as `gate` says; None with exact sensing.
    pub fn new(bounds: SensingBounds, gate: Gate) -> Option<Self> {
        let noisy = bounds.position > 0.0 || bounds.position_per_range > 0.0 || bounds.heading > 0.0 || bounds.may_miss;
        noisy.then_some(Tracks { bounds, gate, target: None, neighbour: None, obstacles: Vec::new(), nis: (0.0, 0) })
    }

    /// The largest error (m) of a vector of length `r` sensed now relative to one sensed
    /// earlier: the position error and the compass's turn of it.
    fn sensed_error(&self, r: f64) -> f64 {
        self.bounds.position_error(r) + r * self.bounds.heading
    }

    /// Whether an obstacle sensed at `z` (m, agent's frame; the vector `range` m long,
    /// the sensor point at `position`) at `time` can be the one of track `b`: no farther
    /// from where `b` was last sensed than its speed bound allows since, plus both
    /// readings' errors and the dead reckoning's drift in between.
    fn within_gate(&self, b: &ObstacleTrack, time: f64, z: Vec2, range: f64, position: Vec2) -> bool {
        let elapsed = (time - b.track.measured).max(0.0);
        let drift = self.gate.odometry_error * (position - b.last_position).norm();
        let reach = self.gate.obstacle_speed * elapsed + self.sensed_error(b.last_range) + self.sensed_error(range) + drift;
        (z - b.last).norm() <= reach * (1.0 + 1e-9) + 1e-9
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

    /// The obstacles of `out` replaced by their tracks' estimates: each sensed obstacle
    /// updates the track of the same radius predicted nearest to it among those it can be
    /// ([`Tracks::within_gate`]: the gate grows with the speed bound, not with the disc's
    /// size, so a small fast obstacle keeps its track), or starts one; a track the sensor
    /// missed is predicted on for up to [`COAST`] s and stays in the reading. Sensed ones
    /// come first, in the reading's order.
    fn keep_obstacles(&mut self, out: &mut SensorReading, position: Vec2) {
        let t = out.time;
        let mut before = std::mem::take(&mut self.obstacles);
        for b in &mut before {
            b.track.predict(t, OBSTACLE_ACCEL);
        }
        let mut taken = vec![false; before.len()];
        let mut now = Vec::with_capacity(before.len().max(out.sensed_obstacles().len()));
        for o in out.sensed_obstacles() {
            let c = Vec2::from(o.offset);
            let (z, var, range) = (position + c, self.variance(c.norm()), c.norm());
            let nearest = before
                .iter()
                .enumerate()
                .filter(|(k, b)| !taken[*k] && b.radius == o.radius && self.within_gate(b, t, z, range, position))
                .map(|(k, b)| (k, (b.track.p - z).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let last = |track: Track| ObstacleTrack { track, radius: o.radius, last: z, last_range: range, last_position: position };
            now.push(match nearest {
                Some((k, _)) => {
                    taken[k] = true;
                    let mut track = before[k].track;
                    track.update(z, var);
                    last(track)
                }
                None => last(Track::start(t, z, var)),
            });
        }
        now.extend(before.into_iter().zip(taken).filter(|(b, taken)| !taken && t - b.track.measured <= COAST).map(|(b, _)| b));
        let mut count = 0;
        for (slot, b) in out.obstacles.iter_mut().zip(&now) {
            *slot = enclose_common::msg::world_to_agent::SensedDisc { offset: (b.track.p - position).into(), radius: b.radius };
            count += 1;
        }
        out.obstacle_count = count as u8;
        self.obstacles = now;
    }

    /// The rate (m/s) of each tracked obstacle's distance to the target, `rho_0c`, in the
    /// order of the obstacles of the reading [`Tracks::clean`] gave: `(p_ob - p_0) . (v_ob
    /// - v_0) / |p_ob - p_0|` from the tracks (0 before the target is tracked).
    pub fn obstacle_rates(&self) -> Vec<f64> {
        let rate = |b: &ObstacleTrack| {
            let t = self.target?;
            let r = b.track.p - t.p;
            let norm = r.norm();
            (norm > 1e-9).then(|| r.dot(&(b.track.v - t.v)) / norm)
        };
        self.obstacles.iter().map(|b| rate(b).unwrap_or(0.0)).collect()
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

    /// Obstacles no faster than 5 m/s, exact odometry.
    const GATE: Gate = Gate { obstacle_speed: 5.0, odometry_error: 0.0 };

    /// A target at constant velocity seen through truncated noise of 2 cm per component
    /// at a 0.01 s period: the track's velocity is unbiased and far better than the
    /// difference of two readings (whose spread is 2.8 m/s), and its innovations are
    /// consistent with the model.
    #[test]
    fn a_constant_velocity_target_is_tracked_within_its_noise() {
        let bounds = SensingBounds { position: std::f64::consts::SQRT_2 * 0.06, ..Default::default() };
        let mut tracks = Tracks::new(bounds, GATE).unwrap();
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

    /// Two obstacles (told apart by radius) and the target at constant velocities,
    /// through 2 cm of noise with misses: the obstacles' distance rates to the target come
    /// out of the tracks within a few cm/s (a difference of two readings 0.01 s apart
    /// errs by up to 17 m/s), and a missed obstacle stays in the reading where it went.
    #[test]
    fn obstacles_are_tracked_through_noise_and_misses() {
        let bounds = SensingBounds { position: std::f64::consts::SQRT_2 * 0.06, may_miss: true, ..Default::default() };
        let mut tracks = Tracks::new(bounds, GATE).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let target = |t: f64| Vec2::new(5.0, 5.0) + Vec2::new(0.2, 0.0) * t;
        let obstacles = [(3.0, Vec2::new(20.0, 12.0), Vec2::new(0.0, -0.6)), (2.0, Vec2::new(-8.0, 0.0), Vec2::new(0.3, 0.1))];
        let (mut worst, mut squares, mut count_rates) = (0.0f64, 0.0, 0);
        for k in 0..3000u64 {
            let t = k as f64 * 0.01;
            let mut noise = || Vec2::new(0.06 * (2.0 * rng.random::<f64>() - 1.0), 0.06 * (2.0 * rng.random::<f64>() - 1.0));
            let mut r = SensorReading::empty(1, k, t, 0.0);
            r.target = (target(t) + noise()).into();
            r.target_visible = 1;
            // The first obstacle is missed at one reading in ten, and for 0.2 s at t = 20 s.
            let missed = k % 10 == 3 || (2000..2020).contains(&k);
            let mut count = 0;
            for (i, &(radius, p0, v)) in obstacles.iter().enumerate() {
                if i == 0 && missed {
                    continue;
                }
                r.obstacles[count] = enclose_common::msg::world_to_agent::SensedDisc { offset: (p0 + v * t + noise()).into(), radius };
                count += 1;
            }
            r.obstacle_count = count as u8;
            let (out, _) = tracks.clean(&r, Vec2::zeros());
            assert_eq!(out.obstacle_count, 2, "a missed obstacle stays in the reading (step {k})");
            if k > 500 {
                let rates = tracks.obstacle_rates();
                for (o, rate) in out.sensed_obstacles().iter().zip(rates) {
                    let &(_, p0, v) = obstacles.iter().find(|(radius, _, _)| *radius == o.radius).unwrap();
                    let (rel, dv) = (p0 + v * t - target(t), v - Vec2::new(0.2, 0.0));
                    let truth = rel.dot(&dv) / rel.norm();
                    worst = worst.max((rate - truth).abs());
                    squares += (rate - truth).powi(2);
                    count_rates += 1;
                    // Where it is: within the noise of where it went, missed or not.
                    assert!((Vec2::from(o.offset) - (p0 + v * t)).norm() < 0.06, "step {k}: {o:?}");
                }
            }
        }
        let rms = (squares / count_rates as f64).sqrt();
        assert!(worst < 0.3 && rms < 0.1, "rate errors: worst {worst} m/s, rms {rms} m/s");
    }

    /// A small obstacle (0.1 m) at 4 m/s read every 0.5 s moves 2 m, twenty radii, between
    /// readings: the gate of the 5 m/s speed bound keeps it one track, whose velocity
    /// comes out of the readings. Another of the same radius that appears 3 m off, beyond
    /// what the bound allows in one reading, is not taken for it.
    #[test]
    fn a_small_fast_obstacle_keeps_its_track_and_a_far_one_of_its_size_is_another() {
        let mut tracks = Tracks::new(SensingBounds { position: 0.01, may_miss: true, ..Default::default() }, GATE).unwrap();
        let (p0, v) = (Vec2::new(-10.0, 2.0), Vec2::new(4.0, 0.0));
        let disc = |at: Vec2| enclose_common::msg::world_to_agent::SensedDisc { offset: at.into(), radius: 0.1 };
        let mut out = SensorReading::empty(1, 0, 0.0, 0.0);
        for k in 0..8u64 {
            let t = 0.5 * k as f64;
            let mut r = SensorReading::empty(1, k, t, 0.0);
            r.obstacles[0] = disc(p0 + v * t);
            r.obstacle_count = 1;
            out = tracks.clean(&r, Vec2::zeros()).0;
            assert_eq!(tracks.obstacles.len(), 1, "step {k}: one track, not one per reading");
        }
        assert!((tracks.obstacles[0].track.v - v).norm() < 0.05, "{:?}", tracks.obstacles[0].track.v);
        assert_eq!(out.obstacle_count, 1);
        // The next reading 0.5 s on: the obstacle where it went, and one 3 m from there.
        let mut r = SensorReading::empty(1, 8, 4.0, 0.0);
        r.obstacles[0] = disc(p0 + v * 4.0 + Vec2::new(0.0, 3.0));
        r.obstacles[1] = disc(p0 + v * 4.0);
        r.obstacle_count = 2;
        tracks.clean(&r, Vec2::zeros());
        assert_eq!(tracks.obstacles.len(), 2);
        let far = &tracks.obstacles[0];
        assert_eq!(far.track.v, Vec2::zeros(), "the far one starts its own track: {far:?}");
        assert!((tracks.obstacles[1].track.v - v).norm() < 0.05, "the track went on with the near one");
    }

    /// Near-exact sensors (a dropout alone declares no noise): a target whose velocity
    /// steps from 0.2 to 1 m/s is followed and the track's velocity settles within 0.5 s
    /// (without the tracking index's floor the filter's gains tend to alpha = 1, beta = 2
    /// and its velocity error rings on undamped).
    #[test]
    fn a_track_of_near_exact_readings_settles_after_a_change_of_motion() {
        let mut tracks = Tracks::new(SensingBounds { may_miss: true, ..Default::default() }, GATE).unwrap();
        let position = |t: f64| if t < 1.0 { Vec2::new(0.2 * t, 3.0) } else { Vec2::new(0.2 + (t - 1.0), 3.0) };
        let mut worst_late = 0.0f64;
        for k in 0..300u64 {
            let t = k as f64 * 0.01;
            let mut r = SensorReading::empty(1, k, t, 0.0);
            r.target = position(t).into();
            r.target_visible = 1;
            tracks.clean(&r, Vec2::zeros());
            if t > 1.5 {
                worst_late = worst_late.max((tracks.target_velocity().unwrap() - Vec2::new(1.0, 0.0)).norm());
            }
        }
        assert!(worst_late < 0.01, "velocity still off by {worst_late} m/s 0.5 s after the change");
    }

    #[test]
    fn a_missed_target_is_predicted_on_then_given_up() {
        let mut tracks = Tracks::new(SensingBounds { position: 0.01, may_miss: true, ..Default::default() }, GATE).unwrap();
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
        assert!(Tracks::new(SensingBounds::default(), GATE).is_none(), "exact sensing tracks nothing");
    }
}
