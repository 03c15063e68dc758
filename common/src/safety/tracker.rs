//! How far each disc the proximity sensor reports may come towards the robot over the
//! next hold, estimated from two successive readings: the sensor gives no identities and
//! no velocities, only relative positions and radii.
//!
//! The robot knows its own sensor point up to a constant offset by dead reckoning (its
//! compass and its own commands, as the observer does: PAPER-NOTES section 3), so a disc
//! sensed at offset `c` lies at `q + c` in the robot's odometry frame, and its
//! displacement between readings is `(q + c) - (q' + c')`: the constant offset cancels.
//! A disc is taken for the one of the same radius nearest to where it was, if it moved
//! less than its own radius (two discs of one radius that do not overlap are at least a
//! diameter apart). Its velocity `w` is its displacement over the time between readings,
//! and its expected advance towards the robot over a hold of `T` is
//! `a = max(0, -n . w) T`, `n` the unit vector from the robot to the disc. A disc seen for
//! the first time gets `a = 0`: robots that run the filter need no prediction, and
//! validation keeps obstacles slow against the proximity range.

use super::filter::Neighbour;
use crate::msg::world_to_agent::SensedDisc;
use crate::Vec2;

/// A disc of the last reading, in the odometry frame.
#[derive(Debug, Clone, Copy)]
struct Seen {
    at: Vec2,
    radius: f64,
}

/// The discs of the previous reading.
#[derive(Debug, Clone, Default)]
pub struct DiscTracker {
    seen: Vec<Seen>,
    time: Option<f64>,
    current: Vec<Seen>,
}

impl DiscTracker {
    /// Forgets every disc (a fresh start: after a restart or a gap in the readings).
    pub fn reset(&mut self) {
        self.seen.clear();
        self.time = None;
    }

    /// Turns the proximity discs of a reading taken at `time` (s), with the robot's
    /// dead-reckoned sensor point at `own` (m, odometry frame), into [`Neighbour`]s with
    /// their expected advance over a hold of `hold` s, written into `out` (cleared first).
    pub fn update(&mut self, time: f64, own: Vec2, discs: &[SensedDisc], hold: f64, out: &mut Vec<Neighbour>) {
        out.clear();
        self.current.clear();
        let elapsed = self.time.map(|t| time - t).filter(|&dt| dt > 0.0);
        for d in discs {
            let offset = Vec2::from(d.offset);
            let at = own + offset;
            let approach = elapsed
                .and_then(|dt| self.previous(at, d.radius).map(|before| (at - before) / dt))
                .map_or(0.0, |w| {
                    let n = offset / offset.norm();
                    (-n.dot(&w)).max(0.0) * hold
                });
            // A disc on the robot's own centre has no direction: the filter brakes for it.
            out.push(Neighbour { offset, radius: d.radius, approach: if approach.is_finite() { approach } else { 0.0 } });
            self.current.push(Seen { at, radius: d.radius });
        }
        std::mem::swap(&mut self.seen, &mut self.current);
        self.time = Some(time);
    }

    /// Where the disc now at `at` of radius `radius` was at the last reading, if it can
    /// be told apart.
    fn previous(&self, at: Vec2, radius: f64) -> Option<Vec2> {
        self.seen
            .iter()
            .filter(|s| (s.radius - radius).abs() <= 1e-9 * (1.0 + radius))
            .map(|s| (s.at, (s.at - at).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|&(_, moved)| moved < radius)
            .map(|(before, _)| before)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(x: f64, y: f64, radius: f64) -> SensedDisc {
        SensedDisc { offset: [x, y], radius }
    }

    #[test]
    fn a_disc_coming_closer_is_expected_to_go_on_and_a_receding_one_counts_zero() {
        let mut t = DiscTracker::default();
        let mut out = Vec::new();
        // The robot moves +x at 1 m/s; disc A (r 0.5) ahead comes at it at 2 m/s; disc B
        // (r 3) behind stands still (so it recedes relative to the robot, but not itself).
        t.update(0.0, Vec2::new(0.0, 0.0), &[disc(2.0, 0.0, 0.5), disc(-5.0, 0.0, 3.0)], 0.1, &mut out);
        assert!(out.iter().all(|n| n.approach == 0.0), "first sight: nothing known");
        t.update(0.1, Vec2::new(0.1, 0.0), &[disc(1.7, 0.0, 0.5), disc(-5.1, 0.0, 3.0)], 0.1, &mut out);
        assert!((out[0].approach - 0.2).abs() < 1e-12, "{out:?}");
        assert_eq!(out[1].approach, 0.0);
        // A disc moving sideways does not come closer.
        t.update(0.2, Vec2::new(0.2, 0.0), &[disc(0.0, 1.5, 0.5)], 0.1, &mut out);
        assert_eq!(out[0].approach, 0.0, "not the same disc: it jumped more than its radius");
        t.update(0.3, Vec2::new(0.3, 0.0), &[disc(0.1, 1.5, 0.5)], 0.1, &mut out);
        assert!(out[0].approach.abs() < 1e-12, "{out:?}");
    }

    #[test]
    fn discs_are_told_apart_by_radius_and_reset_forgets_them() {
        let mut t = DiscTracker::default();
        let mut out = Vec::new();
        t.update(0.0, Vec2::zeros(), &[disc(1.0, 0.0, 0.5)], 0.1, &mut out);
        // Same place, other radius: a different disc.
        t.update(0.1, Vec2::zeros(), &[disc(0.9, 0.0, 2.0)], 0.1, &mut out);
        assert_eq!(out[0].approach, 0.0);
        t.reset();
        t.update(0.2, Vec2::zeros(), &[disc(0.5, 0.0, 2.0)], 0.1, &mut out);
        assert_eq!(out[0].approach, 0.0);
    }
}
