//! The delay lines of `--link` faults (see [`enclose_truth::link`]): a reading sensed at a
//! control instant reaches its agent `delay ± jitter` later, or never; a command reaches
//! its robot `delay ± jitter` after it was sent, or never. Each draw comes from a ChaCha8
//! generator seeded by the spec, one per path, in robot order: a lockstep run with the
//! same spec is the same run. A robot's messages keep their order.

use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::{ByRobot, RobotId};
use enclose_truth::link::{LinkReport, LinkSpec, PathReport};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use std::collections::VecDeque;

/// One direction of the link: per robot, the messages on their way, in delivery order.
struct Path<T> {
    rng: ChaCha8Rng,
    queues: Vec<VecDeque<(u64, T)>>,
    /// Per robot, the step its last message is delivered at (none lost after it).
    last_at: Vec<u64>,
    report: PathReport,
    delay_steps_sum: u64,
}

impl<T> Path<T> {
    fn new(seed: u64, n: usize) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            queues: (0..n).map(|_| VecDeque::new()).collect(),
            last_at: vec![0; n],
            report: PathReport::default(),
            delay_steps_sum: 0,
        }
    }

    /// Hands `message` of robot `robot` to the path at `step`, to be taken at the step
    /// returned; `None` when the link lost it.
    fn send(&mut self, spec: &LinkSpec, dt: f64, robot: RobotId, step: u64, message: T) -> Option<u64> {
        let at = self.draw(spec, dt, robot, step)?;
        self.queues.of_mut(robot).push_back((at, message));
        Some(at)
    }

    /// The step a message of robot `robot` handed over at `step` is delivered at, or
    /// `None` when lost: the draws of one message.
    fn draw(&mut self, spec: &LinkSpec, dt: f64, robot: RobotId, step: u64) -> Option<u64> {
        if !spec.applies_to(robot) {
            return Some(step);
        }
        self.report.sent += 1;
        // Both draws are made for every message, lost or not, so that one loss does not
        // shift the delays of the messages after it.
        let lost = self.rng.random::<f64>() < spec.loss;
        let jitter = spec.jitter_ms * (2.0 * self.rng.random::<f64>() - 1.0);
        if lost {
            self.report.lost += 1;
            return None;
        }
        let steps = ((spec.delay_ms + jitter).max(0.0) * 1e-3 / dt).round() as u64;
        // In order: never before the robot's message ahead of it.
        let at = (step + steps).max(*self.last_at.of(robot));
        *self.last_at.of_mut(robot) = at;
        self.report.delivered += 1;
        self.delay_steps_sum += at - step;
        self.report.delay_ms_max = self.report.delay_ms_max.max((at - step) as f64 * dt * 1e3);
        Some(at)
    }

    /// The oldest message of robot `robot` due by `step`.
    fn take_due(&mut self, robot: RobotId, step: u64) -> Option<T> {
        let queue = self.queues.of_mut(robot);
        if queue.front().is_some_and(|m| m.0 <= step) {
            return queue.pop_front().map(|m| m.1);
        }
        None
    }

    fn next_due(&self) -> Option<u64> {
        self.queues.iter().filter_map(|q| q.front().map(|m| m.0)).min()
    }

    fn report(&self, dt: f64) -> PathReport {
        let mean = if self.report.delivered > 0 { self.delay_steps_sum as f64 / self.report.delivered as f64 * dt * 1e3 } else { 0.0 };
        PathReport { delay_ms_mean: mean, ..self.report }
    }
}

/// Both directions of every robot's link.
pub struct LinkLines {
    spec: LinkSpec,
    dt: f64,
    readings: Path<SensorReading>,
    commands: Path<Command>,
}

impl LinkLines {
    /// Lines for `n` robots at world step `dt` (s).
    pub fn new(spec: LinkSpec, n: usize, dt: f64) -> Self {
        let seed = spec.seed;
        Self { spec, dt, readings: Path::new(seed, n), commands: Path::new(seed ^ 0x9e37_79b9_7f4a_7c15, n) }
    }

    /// Hands every reading sensed at `step` to the reading path.
    pub fn send_readings(&mut self, readings: &[SensorReading], step: u64) {
        // The world's own readings: each for a robot of the run.
        for (robot, r) in readings.iter().filter_map(|r| Some((r.robot_id()?, r))) {
            self.readings.send(&self.spec, self.dt, robot, step, *r);
        }
    }

    /// The readings that reach their agents at `step` (appended to `out`), each stamped
    /// with the simulated time it is handed over (`sent_time`, the agent's clock).
    pub fn due_readings(&mut self, step: u64, out: &mut Vec<SensorReading>) {
        for robot in RobotId::all(self.readings.queues.len()) {
            while let Some(mut r) = self.readings.take_due(robot, step) {
                r.sent_time = step as f64 * self.dt;
                // A robot's older reading still due at the same step is superseded.
                out.retain(|o| o.robot != r.robot);
                out.push(r);
            }
        }
    }

    /// The earliest step a reading is due at, if any is on its way.
    pub fn next_reading_due(&self) -> Option<u64> {
        self.readings.next_due()
    }

    /// Hands robot `robot`'s command, sent at `step`, to the command path; the step it
    /// reaches the robot at, or `None` when lost.
    pub fn send_command(&mut self, command: Command, step: u64) -> Option<u64> {
        // A command the loop accepted: for a robot of the run.
        self.commands.send(&self.spec, self.dt, command.robot_id()?, step, command)
    }

    /// Real time: the step a command of robot `robot` that arrived at step `step` takes
    /// effect at, later by the link's delay; `None` when the link lost it.
    pub fn delay_command(&mut self, robot: RobotId, step: u64) -> Option<u64> {
        self.commands.draw(&self.spec, self.dt, robot, step)
    }

    /// The newest command of robot `robot` that reached it by `step`.
    pub fn due_command(&mut self, robot: RobotId, step: u64) -> Option<Command> {
        let mut newest = None;
        while let Some(c) = self.commands.take_due(robot, step) {
            newest = Some(c);
        }
        newest
    }

    /// What was asked for and what each path did.
    pub fn report(&self) -> LinkReport {
        LinkReport { spec: self.spec, readings: self.readings.report(self.dt), commands: self.commands.report(self.dt) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(robot: u32, step: u64) -> SensorReading {
        SensorReading::empty(robot, step, step as f64 * 1e-4, 0.0)
    }

    fn deliveries(spec: LinkSpec) -> Vec<(u64, u32, u64)> {
        let mut lines = LinkLines::new(spec, 3, 1e-4);
        let mut out = Vec::new();
        let mut seen = Vec::new();
        for step in 0..20_000u64 {
            if step.is_multiple_of(100) {
                let rs: Vec<_> = (1..=3).map(|i| reading(i, step)).collect();
                lines.send_readings(&rs, step);
            }
            out.clear();
            lines.due_readings(step, &mut out);
            seen.extend(out.iter().map(|r| (step, r.robot, r.step)));
        }
        seen
    }

    #[test]
    fn delays_jitter_and_losses_are_as_asked_and_reproducible() {
        let spec = LinkSpec { delay_ms: 5.0, jitter_ms: 2.0, loss: 0.1, robot: None, seed: 3 };
        let a = deliveries(spec);
        assert_eq!(a, deliveries(spec), "the same seed gives the same deliveries");
        assert_ne!(a, deliveries(LinkSpec { seed: 4, ..spec }), "another seed gives others");
        for &(at, _, sampled) in &a {
            let delay = at - sampled;
            assert!((30..=70).contains(&delay), "delay {delay} steps outside 5 +- 2 ms");
        }
        let sent = 3 * 200;
        let lost = sent - a.len();
        assert!((30..=95).contains(&lost), "{lost} of {sent} lost at p = 0.1");
        for robot in 1..=3 {
            let steps: Vec<_> = a.iter().filter(|d| d.1 == robot).map(|d| d.2).collect();
            assert!(steps.windows(2).all(|w| w[0] < w[1]), "robot {robot}'s readings stay in order");
        }
        let mut lines = LinkLines::new(spec, 3, 1e-4);
        lines.send_readings(&[reading(1, 0), reading(2, 0), reading(3, 0)], 0);
        let r = lines.report();
        assert_eq!(r.readings.sent, 3);
        assert_eq!(r.readings.sent, r.readings.delivered + r.readings.lost);
    }

    #[test]
    fn only_the_named_robot_is_faulted_and_no_fault_is_no_delay() {
        let spec = LinkSpec { delay_ms: 5.0, jitter_ms: 0.0, loss: 0.0, robot: Some(2), seed: 1 };
        for (at, robot, sampled) in deliveries(spec) {
            assert_eq!(at - sampled, if robot == 2 { 50 } else { 0 });
        }
        let none = LinkSpec { delay_ms: 0.0, ..spec };
        assert!(deliveries(none).iter().all(|d| d.0 == d.2));
    }

    #[test]
    fn a_command_takes_effect_once_it_arrives_and_the_newest_wins() {
        let spec = LinkSpec { delay_ms: 1.0, jitter_ms: 0.0, loss: 0.0, robot: None, seed: 1 };
        let mut lines = LinkLines::new(spec, 1, 1e-4);
        let command = |step: u64, v: f64| Command {
            version: enclose_common::msg::PROTOCOL_VERSION,
            robot: 1,
            step,
            sent_ns: 0,
            v,
            omega: 0.0,
            start_by: u64::MAX - 1,
            valid_until: u64::MAX,
            diagnostics: Default::default(),
            brake: 0,
            reserved: 0,
        };
        assert_eq!(lines.send_command(command(0, 1.0), 0), Some(10));
        assert_eq!(lines.send_command(command(5, 2.0), 5), Some(15));
        assert!(lines.due_command(RobotId::FIRST, 9).is_none());
        assert_eq!(lines.due_command(RobotId::FIRST, 20).map(|c| c.v), Some(2.0), "both arrived: the newer applies");
        assert_eq!(lines.report().commands.delay_ms_mean, 1.0);
    }
}
