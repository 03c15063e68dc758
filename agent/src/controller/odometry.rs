//! Dead reckoning of the agent's own sensor point from its compass and its own commands,
//! each from the (simulated) time it took effect: at once in lockstep, later by the
//! link's latency in real time or under link delays. With real motors (`[actuation]`)
//! a command is not the motion: the velocity follows it through the declared lag and
//! limits, from the velocity the wheel encoders measured at the reading, as the world's
//! step does ([`enclose_common::math::motors::respond`]), one world step at a time.

use enclose_common::actuation::Motors;
use enclose_common::kinematics::{sensor_point_change, InputLimits};
use enclose_common::math::motors::{brake, respond};
use enclose_common::Vec2;
use std::collections::VecDeque;

/// Commands kept: enough to cover a latency of many control periods.
const KEPT: usize = 32;

/// One command: the time it took effect (s), its inputs, and whether it asks the motor
/// driver to brake.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sent {
    effect: f64,
    v: f64,
    omega: f64,
    brake: bool,
}

/// Real motors, as declared, the world's step (s) over which they respond, and the input
/// limits the world holds every command to first.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Drive {
    motors: Motors,
    step: f64,
    limits: InputLimits,
}

/// The agent's estimate of its own motion.
#[derive(Debug, Clone, Default)]
pub(super) struct Odometry {
    /// Estimated sensor point (in the agent's own frame: its offset from truth is
    /// unknown), compass heading, time and measured velocity `(v, omega)` of the last
    /// reading.
    last: Option<(Vec2, f64, f64, (f64, f64))>,
    /// The agent's recent commands, oldest first.
    commands: VecDeque<Sent>,
    /// None: ideal motors (the command is the motion, at once).
    drive: Option<Drive>,
}

impl Odometry {
    /// The odometry of a robot whose motors are `motors` and whose commands the world
    /// holds to `limits`, in a world of steps of `step` s.
    pub(super) fn new(motors: Motors, step: f64, limits: InputLimits) -> Self {
        let drive = (!motors.is_ideal() && step > 0.0).then_some(Drive { motors, step, limits });
        Odometry { drive, ..Default::default() }
    }

    /// The command in effect at `t`: the newest that took effect by then (the robot
    /// stands still before its first).
    fn command_at(&self, t: f64) -> Sent {
        self.commands.iter().rev().find(|c| c.effect <= t).copied().unwrap_or(Sent { effect: f64::NEG_INFINITY, v: 0.0, omega: 0.0, brake: false })
    }

    /// The sensor point at `time` (a new reading's): the last estimate carried through
    /// each command in effect since, with the exact sensor-point motion (2).
    ///
    /// where: `offset` is the sensor offset `d` (m); before the first reading, the origin.
    pub(super) fn position_at(&self, time: f64, offset: f64) -> Vec2 {
        let Some((p, heading, t0, state)) = self.last else { return Vec2::zeros() };
        // With no command taking effect in between (lockstep), `0 + change`: the one
        // segment update, bit for bit.
        p + self.motion(t0, heading, state, time, offset).0
    }

    /// How the sensor point moves from time `from` (heading `heading`, measured velocity
    /// `state`, which only real motors use) to `to` through each command in effect over
    /// that time: its displacement (m) and the heading change (rad), with the exact
    /// sensor-point motion (2).
    ///
    /// where: `offset` is the sensor offset `d` (m).
    pub(super) fn motion(&self, from: f64, heading: f64, state: (f64, f64), to: f64, offset: f64) -> (Vec2, f64) {
        if let Some(drive) = self.drive {
            return self.motion_through_motors(&drive, from, heading, state, to, offset);
        }
        let Sent { mut v, mut omega, .. } = self.command_at(from);
        let mut t = from;
        let (mut moved, mut h) = (Vec2::zeros(), heading);
        for c in self.commands.iter().filter(|c| c.effect > from && c.effect < to) {
            moved += sensor_point_change(h, v, omega, c.effect - t, offset);
            h += omega * (c.effect - t);
            (t, v, omega) = (c.effect, c.v, c.omega);
        }
        (moved + sensor_point_change(h, v, omega, to - t, offset), h + omega * (to - t) - heading)
    }

    /// [`Odometry::motion`] with real motors: one world step at a time, the velocity
    /// following the command in effect at the step's start (or braking hard), the pose
    /// moving on the arc of that velocity over the step.
    fn motion_through_motors(&self, drive: &Drive, from: f64, heading: f64, state: (f64, f64), to: f64, offset: f64) -> (Vec2, f64) {
        let (mut t, mut x) = (from, state);
        let (mut moved, mut h) = (Vec2::zeros(), heading);
        // (The last step may be a part of one when `to` is off the world's grid; a command
        // taking effect on a step counts from it, whatever the rounding of the sum of steps.)
        while to - t > 1e-9 * drive.step {
            let dt = drive.step.min(to - t);
            let c = self.command_at(t + 1e-6 * drive.step);
            x = if c.brake { brake(&drive.motors, x, dt) } else { respond(&drive.motors, x, drive.limits.apply((c.v, c.omega)), dt) };
            moved += sensor_point_change(h, x.0, x.1, dt, offset);
            h += x.1 * dt;
            t += dt;
        }
        (moved, h - heading)
    }

    /// Records the estimate at a reading (`position`, its compass `heading`, its `time`,
    /// the velocity `state` its odometry measured) and the command `(v, omega)` answering
    /// it, in effect from `effect`, braking hard if `brake`.
    pub(super) fn record(&mut self, at: Reckoned, effect: f64, (v, omega): (f64, f64), brake: bool) {
        let Reckoned { position, heading, time, state } = at;
        self.last = Some((position, heading, time, state));
        self.commands.push_back(Sent { effect, v, omega, brake });
        // Keep the one in effect at `time` and everything after it.
        while self.commands.len() > KEPT || self.commands.get(1).is_some_and(|c| c.effect <= time) {
            self.commands.pop_front();
        }
    }
}

/// Where the agent reckons its sensor point at a reading: `position` (m, its own frame),
/// the compass `heading` (rad), the reading's `time` (s) and the velocity `state`
/// (m/s, rad/s) its wheel encoders measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Reckoned {
    pub position: Vec2,
    pub heading: f64,
    pub time: f64,
    pub state: (f64, f64),
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_common::actuation::Motors;
    use enclose_common::kinematics::{unicycle_step, Pose};
    use enclose_common::math::geometry::sensor_point;

    fn truth_sensor_point(p: &Pose, d: f64) -> Vec2 {
        sensor_point(&p.position(), p.theta, d)
    }

    #[test]
    fn commands_count_from_when_they_took_effect() {
        let d = 0.3;
        let start = Pose { x: 1.0, y: 2.0, theta: 0.5 };
        let mut odo = Odometry::new(Motors::default(), 1e-4, InputLimits::default());
        // Reading at t = 0 (robot at rest), its command (1.0, 0.4) in effect from 0.03;
        // reading at 0.1, command (0.5, -1.0) in effect from 0.17; next reading at 0.2.
        odo.record(Reckoned { position: truth_sensor_point(&start, d), heading: start.theta, time: 0.0, state: (0.0, 0.0) }, 0.03, (1.0, 0.4), false);
        let at_01 = unicycle_step(&start, 1.0, 0.4, 0.07);
        let est = odo.position_at(0.1, d);
        assert!((est - truth_sensor_point(&at_01, d)).norm() < 1e-12, "{est} vs truth");
        odo.record(Reckoned { position: est, heading: at_01.theta, time: 0.1, state: (0.0, 0.0) }, 0.17, (0.5, -1.0), false);
        let at_02 = unicycle_step(&unicycle_step(&at_01, 1.0, 0.4, 0.07), 0.5, -1.0, 0.03);
        let est = odo.position_at(0.2, d);
        assert!((est - truth_sensor_point(&at_02, d)).norm() < 1e-12, "{est} vs truth");
    }

    #[test]
    fn a_command_taking_effect_at_its_reading_is_the_one_segment_update() {
        // Lockstep: the update is exactly what it always was (bit for bit).
        let (d, p0, h0) = (0.2, Vec2::new(3.0, -1.0), 1.1);
        let mut odo = Odometry::new(Motors::default(), 1e-4, InputLimits::default());
        odo.record(Reckoned { position: p0, heading: h0, time: 0.5, state: (0.0, 0.0) }, 0.5, (0.7, 0.3), false);
        assert_eq!(odo.position_at(0.5001, d), p0 + sensor_point_change(h0, 0.7, 0.3, 0.5001 - 0.5, d));
    }

    /// Real motors (a 50 ms lag, 2 m/s^2): the robot starts at 0.4 m/s measured, is sent
    /// (1.5, 0.8) in effect at once (which the world holds to its 1.2 m/s), then a brake
    /// 0.05 s later. Dead reckoning through the
    /// motor model lands where the world's step puts the robot (the velocity follows the
    /// command one world step at a time, the pose on each step's arc); reckoning the
    /// commands as the motion misses by centimetres.
    #[test]
    fn real_motors_are_reckoned_as_the_world_moves_them() {
        let (d, dt) = (0.2, 1e-4);
        let motors = Motors { lag: 0.05, max_accel: Some(2.0), max_angular_accel: None, scale_error: 0.0 };
        let start = Pose { x: 1.0, y: -1.0, theta: 0.3 };
        let limits = InputLimits { max_speed: Some(1.2), max_turn_rate: None, cap: Some(5.0), offset: d };
        let mut odo = Odometry::new(motors, dt, limits);
        let mut ideal = Odometry::new(Motors::default(), dt, InputLimits::default());
        let at = |p: Vec2, time: f64, state| Reckoned { position: p, heading: 0.3, time, state };
        odo.record(at(truth_sensor_point(&start, d), 0.0, (0.4, 0.0)), 0.0, (1.5, 0.8), false);
        ideal.record(at(truth_sensor_point(&start, d), 0.0, (0.4, 0.0)), 0.0, (1.5, 0.8), false);
        let (mut pose, mut x) = (start, (0.4, 0.0));
        for k in 0..1000 {
            x = if k < 500 { respond(&motors, x, limits.apply((1.5, 0.8)), dt) } else { brake(&motors, x, dt) };
            pose = unicycle_step(&pose, x.0, x.1, dt);
            if k == 499 {
                let est = odo.position_at(0.05, d);
                assert!((est - truth_sensor_point(&pose, d)).norm() < 1e-9, "{est} vs truth");
                let off = (ideal.position_at(0.05, d) - truth_sensor_point(&pose, d)).norm();
                assert!(off > 0.02, "the commands as the motion: {off} m off");
                odo.record(Reckoned { position: est, heading: pose.theta, time: 0.05, state: x }, 0.05, (0.0, 0.0), true);
            }
        }
        let est = odo.position_at(0.1, d);
        assert!((est - truth_sensor_point(&pose, d)).norm() < 1e-9, "{est} vs truth after the brake");
    }

    #[test]
    fn a_latency_longer_than_the_period_keeps_the_commands_in_flight() {
        let d = 0.1;
        let start = Pose { x: 0.0, y: 0.0, theta: 0.0 };
        let mut odo = Odometry::new(Motors::default(), 1e-4, InputLimits::default());
        odo.record(Reckoned { position: truth_sensor_point(&start, d), heading: 0.0, time: 0.0, state: (0.0, 0.0) }, 0.15, (1.0, 0.0), false);
        // At 0.1 the first command is not in effect yet: nothing moved.
        let est = odo.position_at(0.1, d);
        assert!((est - truth_sensor_point(&start, d)).norm() < 1e-15);
        odo.record(Reckoned { position: est, heading: 0.0, time: 0.1, state: (0.0, 0.0) }, 0.25, (2.0, 0.0), false);
        // At 0.3: 1 m/s over 0.15-0.25, then 2 m/s over 0.25-0.3.
        let est = odo.position_at(0.3, d);
        assert!((est.x - (0.1 + 1.0 * 0.1 + 2.0 * 0.05)).abs() < 1e-12, "{est}");
    }
}
