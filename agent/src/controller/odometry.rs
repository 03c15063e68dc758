//! Dead reckoning of the agent's own sensor point from its compass and its own commands,
//! each from the (simulated) time it took effect: at once in lockstep, later by the
//! link's latency in real time or under link delays.

use enclose_common::kinematics::sensor_point_change;
use enclose_common::Vec2;
use std::collections::VecDeque;

/// Commands kept: enough to cover a latency of many control periods.
const KEPT: usize = 32;

/// The agent's estimate of its own motion.
#[derive(Debug, Clone, Default)]
pub(super) struct Odometry {
    /// Estimated sensor point (in the agent's own frame: its offset from truth is
    /// unknown), compass heading and time of the last reading.
    last: Option<(Vec2, f64, f64)>,
    /// The agent's recent commands: (time it took effect, v, omega), oldest first.
    commands: VecDeque<(f64, f64, f64)>,
}

impl Odometry {
    /// The inputs in effect at `t`: the newest command that took effect by then (the
    /// robot stands still before its first).
    fn inputs_at(&self, t: f64) -> (f64, f64) {
        self.commands.iter().rev().find(|c| c.0 <= t).map_or((0.0, 0.0), |c| (c.1, c.2))
    }

    /// The sensor point at `time` (a new reading's): the last estimate carried through
    /// each command in effect since, with the exact sensor-point motion (2).
    ///
    /// where: `offset` is the sensor offset `d` (m); before the first reading, the origin.
    pub(super) fn position_at(&self, time: f64, offset: f64) -> Vec2 {
        let Some((p, heading, t0)) = self.last else { return Vec2::zeros() };
        // With no command taking effect in between (lockstep), `0 + change`: the one
        // segment update, bit for bit.
        p + self.motion(t0, heading, time, offset).0
    }

    /// How the sensor point moves from time `from` (heading `heading`) to `to` through
    /// each command in effect over that time: its displacement (m) and the heading change
    /// (rad), with the exact sensor-point motion (2).
    ///
    /// where: `offset` is the sensor offset `d` (m).
    pub(super) fn motion(&self, from: f64, heading: f64, to: f64, offset: f64) -> (Vec2, f64) {
        let (mut t, (mut v, mut omega)) = (from, self.inputs_at(from));
        let (mut moved, mut h) = (Vec2::zeros(), heading);
        for &(effect, v_next, omega_next) in self.commands.iter().filter(|c| c.0 > from && c.0 < to) {
            moved += sensor_point_change(h, v, omega, effect - t, offset);
            h += omega * (effect - t);
            (t, v, omega) = (effect, v_next, omega_next);
        }
        (moved + sensor_point_change(h, v, omega, to - t, offset), h + omega * (to - t) - heading)
    }

    /// Records the estimate at a reading (`position`, its compass `heading`, its `time`)
    /// and the command `(v, omega)` answering it, in effect from `effect`.
    pub(super) fn record(&mut self, position: Vec2, heading: f64, time: f64, effect: f64, v: f64, omega: f64) {
        self.last = Some((position, heading, time));
        self.commands.push_back((effect, v, omega));
        // Keep the one in effect at `time` and everything after it.
        while self.commands.len() > KEPT || self.commands.get(1).is_some_and(|c| c.0 <= time) {
            self.commands.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_common::kinematics::{unicycle_step, Pose};
    use enclose_common::math::geometry::sensor_point;

    fn truth_sensor_point(p: &Pose, d: f64) -> Vec2 {
        sensor_point(&p.position(), p.theta, d)
    }

    #[test]
    fn commands_count_from_when_they_took_effect() {
        let d = 0.3;
        let start = Pose { x: 1.0, y: 2.0, theta: 0.5 };
        let mut odo = Odometry::default();
        // Reading at t = 0 (robot at rest), its command (1.0, 0.4) in effect from 0.03;
        // reading at 0.1, command (0.5, -1.0) in effect from 0.17; next reading at 0.2.
        odo.record(truth_sensor_point(&start, d), start.theta, 0.0, 0.03, 1.0, 0.4);
        let at_01 = unicycle_step(&start, 1.0, 0.4, 0.07);
        let est = odo.position_at(0.1, d);
        assert!((est - truth_sensor_point(&at_01, d)).norm() < 1e-12, "{est} vs truth");
        odo.record(est, at_01.theta, 0.1, 0.17, 0.5, -1.0);
        let at_02 = unicycle_step(&unicycle_step(&at_01, 1.0, 0.4, 0.07), 0.5, -1.0, 0.03);
        let est = odo.position_at(0.2, d);
        assert!((est - truth_sensor_point(&at_02, d)).norm() < 1e-12, "{est} vs truth");
    }

    #[test]
    fn a_command_taking_effect_at_its_reading_is_the_one_segment_update() {
        // Lockstep: the update is exactly what it always was (bit for bit).
        let (d, p0, h0) = (0.2, Vec2::new(3.0, -1.0), 1.1);
        let mut odo = Odometry::default();
        odo.record(p0, h0, 0.5, 0.5, 0.7, 0.3);
        assert_eq!(odo.position_at(0.5001, d), p0 + sensor_point_change(h0, 0.7, 0.3, 0.5001 - 0.5, d));
    }

    #[test]
    fn a_latency_longer_than_the_period_keeps_the_commands_in_flight() {
        let d = 0.1;
        let start = Pose { x: 0.0, y: 0.0, theta: 0.0 };
        let mut odo = Odometry::default();
        odo.record(truth_sensor_point(&start, d), 0.0, 0.0, 0.15, 1.0, 0.0);
        // At 0.1 the first command is not in effect yet: nothing moved.
        let est = odo.position_at(0.1, d);
        assert!((est - truth_sensor_point(&start, d)).norm() < 1e-15);
        odo.record(est, 0.0, 0.1, 0.25, 2.0, 0.0);
        // At 0.3: 1 m/s over 0.15-0.25, then 2 m/s over 0.25-0.3.
        let est = odo.position_at(0.3, d);
        assert!((est.x - (0.1 + 1.0 * 0.1 + 2.0 * 0.05)).abs() < 1e-12, "{est}");
    }
}
