//! What the safety layer remembers when its proximity sensor may miss discs
//! (`[sensing] proximity_dropout`): every disc seen by one of the last `K` readings
//! ([`SensingBounds::missed_readings`]) that no disc of this reading explains, grown by
//! how far it and the robot may have moved since; and how much nearer than the range a
//! disc no reading has seen may be.
//!
//! **Remembered discs.** A disc sensed at `c` (m, relative to the sensor point, world
//! axes by the compass) at time `t_M` lies now, relative to the sensor point now, within
//! `(W_M + V) (t - t_M) + 2 b_h |c|` of `c`, beyond its (blurred) radius: it moved at most
//! `W_M (t - t_M)` (its class's bound), the robot at most `V (t - t_M)`, and the two readings' compass
//! errors turn `c` by at most `2 b_h`. The filter plans against that disc, at `W_M`, on
//! top of its own growth over the command's window.
//!
//! **Explained.** A disc of this reading with the same radius whose centre lies within
//! `rho_M + e_S` of `c` (`rho_M` the growth above plus `c`'s own error, `e_S` the new
//! one's) can be the remembered one; it must be, while `rho_M + e_S < r` (two discs of
//! radius `r` that do not overlap have centres `2 r` apart, and both would lie within
//! `2 (rho_M + e_S)` of each other; scripted obstacles of one radius that pass through
//! each other break this). Then the memory is dropped for the new sighting.
//! A memory that no disc explains is kept while it was seen by one of the last `K`
//! readings.
//!
//! **Unseen discs.** A disc no reading of the last `K` saw was, at one of them `j`, beyond
//! that reading's horizon `H_j` (the range, or less when the reading overflowed and gave
//! only the nearest discs), unless it was missed `K` times in a row: its clearance now is
//! at least `min_j (H_j - 2 V (t - t_j))` (both moving at `V`), the layer's horizon; before
//! `K` readings, none at all.
//!
//! where: `V` the speed bound (m/s), `b_h` the compass's error bound (rad), `R_p` the
//! proximity range (m).

use super::filter::Neighbour;
use crate::sensing::SensingBounds;
use std::collections::VecDeque;

/// One disc as sensed, remembered.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Remembered {
    /// The disc as the filter took it then (offset, radius with the sensor's error, its
    /// class's speed bound).
    seen: Neighbour,
    /// Its radius as sensed (m): only a disc of the same radius can be the same.
    radius: f64,
    /// When it was sensed (s).
    time: f64,
}

/// The safety layer's memory of discs its proximity sensor may have missed.
#[derive(Debug, Clone)]
pub struct ProximityMemory {
    /// `K` of the module doc.
    k: usize,
    /// The times (s) and horizons `H_j` (m) of the last `K` readings, newest last.
    readings: VecDeque<(f64, f64)>,
    discs: Vec<Remembered>,
    /// This reading's discs (scratch).
    now: Vec<Remembered>,
    /// The compass's error bound `b_h` (rad) and the speed bound `V` (m/s).
    heading: f64,
    speed_bound: f64,
}

impl ProximityMemory {
    /// The memory of a robot whose proximity sensor misses as `blur` says (None when it
    /// misses nothing), among discs no faster than `speed_bound` (m/s).
    pub fn new(blur: &SensingBounds, speed_bound: f64) -> Option<Self> {
        (blur.proximity_miss > 0.0).then(|| ProximityMemory {
            k: blur.missed_readings(),
            readings: VecDeque::new(),
            discs: Vec::new(),
            now: Vec::new(),
            heading: blur.heading,
            speed_bound,
        })
    }

    /// The reading at `time`, whose horizon is `horizon` (m), saw `seen` (the discs as the
    /// filter takes them, with the raw radii `radii` in the same order): `seen` gains every
    /// remembered disc none of them explains, grown to now. Returns the horizon for discs
    /// no reading saw (m; `-inf` before `K` readings, and for a reading not newer than the
    /// last, which learns nothing and may not be planned from).
    pub fn update(&mut self, time: f64, horizon: f64, seen: &mut Vec<Neighbour>, radii: &[f64]) -> f64 {
        if self.readings.back().is_none_or(|&(t, _)| time > t) {
            self.readings.push_back((time, horizon));
        } else {
            return f64::NEG_INFINITY;
        }
        while self.readings.len() > self.k {
            self.readings.pop_front();
        }
        let oldest = self.readings[0].0;
        self.now.clear();
        self.now.extend(seen.iter().zip(radii).map(|(&n, &radius)| Remembered { seen: n, radius, time }));
        let (heading, v, now) = (self.heading, self.speed_bound, &self.now);
        self.discs.retain(|m| m.time >= oldest);
        self.discs.retain(|m| {
            let growth = (m.seen.speed_bound + v) * (time - m.time) + 2.0 * heading * m.seen.offset.norm();
            let reach = growth + (m.seen.radius - m.radius);
            let explained = now.iter().any(|s| {
                let e_s = s.seen.radius - s.radius;
                s.radius == m.radius && reach + e_s < m.radius && (s.seen.offset - m.seen.offset).norm() <= reach + e_s
            });
            if !explained {
                seen.push(Neighbour { radius: m.seen.radius + growth, ..m.seen });
            }
            !explained
        });
        self.discs.append(&mut self.now);
        self.horizon(time)
    }

    /// The horizon at `time` (m): `min_j (H_j - 2 V (t - t_j))`, `-inf` before `K` readings.
    fn horizon(&self, time: f64) -> f64 {
        if self.readings.len() < self.k {
            return f64::NEG_INFINITY;
        }
        self.readings.iter().map(|&(t, h)| h - 2.0 * self.speed_bound * (time - t).max(0.0)).fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec2;

    fn disc(x: f64, y: f64, radius: f64) -> Neighbour {
        Neighbour { offset: Vec2::new(x, y), radius, speed_bound: 2.0 }
    }

    fn memory(p: f64) -> ProximityMemory {
        ProximityMemory::new(&SensingBounds { proximity_miss: p, ..Default::default() }, 2.0).unwrap()
    }

    #[test]
    fn a_sensor_that_misses_nothing_needs_no_memory() {
        assert!(ProximityMemory::new(&SensingBounds::default(), 2.0).is_none());
    }

    /// p = 0.2: K = 13. A disc seen once and then missed is planned against, grown by
    /// both speeds over the time since, until 13 readings have passed without it.
    #[test]
    fn a_missed_disc_is_remembered_grown_and_forgotten_after_k_readings() {
        let mut m = memory(0.2);
        assert_eq!(m.k, 13);
        let mut seen = vec![disc(1.0, 0.0, 0.5)];
        assert_eq!(m.update(0.0, 1.0, &mut seen, &[0.5]), f64::NEG_INFINITY, "before K readings nothing is known to be clear");
        for k in 1..13 {
            let t = 0.01 * k as f64;
            let mut seen = Vec::new();
            let horizon = m.update(t, 1.0, &mut seen, &[]);
            assert_eq!(seen.len(), 1, "reading {k}: the missed disc is remembered");
            assert!((seen[0].radius - (0.5 + 4.0 * t)).abs() < 1e-12, "grown at W + V: {:?}", seen[0]);
            assert_eq!(seen[0].offset, Vec2::new(1.0, 0.0));
            // Thirteen readings from the 13th on: the horizon is cut by both speeds over them.
            let want = if k < 12 { f64::NEG_INFINITY } else { 1.0 - 2.0 * 2.0 * t };
            assert_eq!(horizon, want, "reading {k}");
        }
        // The 14th reading: 13 readings without it, the oldest of them after it was seen.
        let mut seen = Vec::new();
        let horizon = m.update(0.13, 1.0, &mut seen, &[]);
        assert!(seen.is_empty(), "{seen:?}");
        assert!((horizon - (1.0 - 2.0 * 2.0 * 0.12)).abs() < 1e-12, "{horizon}");
    }

    /// A reading that overflowed (the nearest discs only, the farthest 0.3 m off) bounds
    /// what is unseen for the next K readings: a disc beyond 0.3 m then, missed since, may
    /// be nearer than the range less the cut. And a reading not newer than the last is
    /// not planned from.
    #[test]
    fn an_overflowed_reading_bounds_the_horizon_while_it_is_among_the_last_k() {
        let mut m = memory(0.05);
        for k in 0..7 {
            let h = if k == 2 { 0.3 } else { 1.0 };
            m.update(0.01 * k as f64, h, &mut Vec::new(), &[]);
        }
        let horizon = m.update(0.07, 1.0, &mut Vec::new(), &[]);
        assert!((horizon - (0.3 - 2.0 * 2.0 * 0.05)).abs() < 1e-12, "{horizon}");
        for k in 8..10 {
            m.update(0.01 * k as f64, 1.0, &mut Vec::new(), &[]);
        }
        let horizon = m.update(0.10, 1.0, &mut Vec::new(), &[]);
        assert!((horizon - (1.0 - 2.0 * 2.0 * 0.06)).abs() < 1e-12, "the overflowed one is no longer among the last 7: {horizon}");
        assert_eq!(m.update(0.10, 1.0, &mut Vec::new(), &[]), f64::NEG_INFINITY, "the same reading again");
        assert_eq!(m.update(0.05, 1.0, &mut Vec::new(), &[]), f64::NEG_INFINITY, "an older one");
    }

    /// Two discs of radius 0.5 m a metre apart; the second is missed. The first, seen
    /// again where it went, explains only its own memory.
    #[test]
    fn a_disc_seen_again_explains_its_own_memory_and_not_a_neighbours() {
        let mut m = memory(0.05);
        m.update(0.0, 1.0, &mut vec![disc(1.0, 0.0, 0.5), disc(2.0, 0.0, 0.5)], &[0.5, 0.5]);
        let mut seen = vec![disc(1.03, 0.0, 0.5)];
        m.update(0.01, 1.0, &mut seen, &[0.5]);
        assert_eq!(seen.len(), 2, "{seen:?}");
        assert_eq!(seen[1].offset, Vec2::new(2.0, 0.0));
        // Seen again: both memories are explained, nothing but the two sightings.
        let mut seen = vec![disc(1.05, 0.0, 0.5), disc(2.01, 0.0, 0.5)];
        m.update(0.02, 1.0, &mut seen, &[0.5, 0.5]);
        assert_eq!(seen.len(), 2, "{seen:?}");
    }

    /// A disc of another radius, or one farther than the growth allows, explains nothing;
    /// nor does anything once the growth reaches the disc's radius (another disc of that
    /// size could be there).
    #[test]
    fn what_cannot_be_the_same_disc_explains_nothing() {
        let mut m = memory(0.05);
        m.update(0.0, 1.0, &mut vec![disc(1.0, 0.0, 0.5)], &[0.5]);
        let mut seen = vec![disc(1.0, 0.0, 0.3)];
        m.update(0.01, 1.0, &mut seen, &[0.3]);
        assert_eq!(seen.len(), 2, "another radius");
        let mut seen = vec![disc(1.2, 0.0, 0.5)];
        m.update(0.02, 1.0, &mut seen, &[0.5]);
        assert_eq!(seen.len(), 3, "0.2 m off, the growth is 0.08 m (and the 0.3 m disc, missed)");
        let mut m = memory(0.5);
        m.update(0.0, 1.0, &mut vec![disc(1.0, 0.0, 0.1)], &[0.1]);
        let mut seen = vec![disc(1.0, 0.0, 0.1)];
        m.update(0.03, 1.0, &mut seen, &[0.1]);
        assert_eq!(seen.len(), 2, "grown by 0.12 m, more than its 0.1 m radius: ambiguous, kept");
    }
}
