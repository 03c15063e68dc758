//! One world step of the lockstep loop under link faults (`--link`): readings sensed at
//! a control instant go onto the reading path; those that reach their agents at this
//! step are delivered and answered at once (lockstep); each answer goes onto the command
//! path; each robot takes the newest command that reached it and holds it (zero-order
//! hold) until it expires (reason "expired"), refusing one that arrives later than it was
//! certified to start ("late_command"); the watchdog of [`WATCHDOG_PERIODS`] control
//! periods (reason "deadline") bounds a command whatever it states. A robot whose agent
//! did not answer gets the fallback at once, as without faults.

use crate::bookkeeping::Ledger;
use crate::hops::Hop;
use crate::link_faults::LinkLines;
use crate::loop_types::{ControlIo, Flow, Link, WATCHDOG_PERIODS};
use crate::sim::{Applied, World};
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::{ByRobot, RobotId};

/// The faulted loop's own state.
pub(crate) struct Faulted {
    pub(crate) lines: LinkLines,
    /// Step each robot's last command reached it.
    last_fresh: Vec<Option<u64>>,
    /// Readings delivered at the current step.
    due: Vec<SensorReading>,
    /// Why a robot's agent did not answer at the current step.
    missing: Vec<Option<&'static str>>,
}

impl Faulted {
    pub(crate) fn new(lines: LinkLines, n: usize) -> Self {
        Self { lines, last_fresh: vec![None; n], due: Vec::with_capacity(n), missing: vec![None; n] }
    }
}

/// What a step decides for each robot, and the books it keeps.
pub(crate) struct Actuation<'a> {
    pub(crate) ledger: &'a mut Ledger,
    pub(crate) applied: &'a mut [Applied],
    pub(crate) last_valid: &'a mut [Option<(f64, f64, u64)>],
    /// The world's fallback for a robot (its last valid inputs, the step).
    pub(crate) fallback: &'a dyn Fn(Option<(f64, f64, u64)>, u64) -> Applied,
}

impl Faulted {
    /// Runs the exchange of world step `step` under link faults and decides what each
    /// robot gets over it. `Stop` on a termination signal.
    pub(crate) fn step(&mut self, world: &mut World, link: &mut dyn Link, io: &mut ControlIo<'_>, act: &mut Actuation<'_>, step: u64) -> anyhow::Result<Flow> {
        if world.scenario().is_control_step(step) {
            world.sense_all(io.readings);
            io.clock.lap(Hop::Sense);
            self.lines.send_readings(io.readings, step);
        }
        self.due.clear();
        self.lines.due_readings(step, &mut self.due);
        self.missing.iter_mut().for_each(|m| *m = None);
        if !self.due.is_empty() && self.exchange(link, io, act.ledger, step)? == Flow::Stop {
            return Ok(Flow::Stop);
        }
        let watchdog = WATCHDOG_PERIODS * world.scenario().steps_per_control();
        for i in 0..self.missing.len() {
            self.decide(world, act, i, Moment { step, watchdog });
        }
        Ok(Flow::Continue)
    }

    /// What robot `i` (0-based) gets over the step: the fallback if its agent did not
    /// answer, the newest command that reached it unless that came late, or what it holds
    /// until that expires or the watchdog runs out.
    fn decide(&mut self, world: &World, act: &mut Actuation<'_>, i: usize, at: Moment) {
        let Moment { step, watchdog } = at;
        let robot = RobotId::from_index(i);
        let arrived = self.lines.due_command(robot, step);
        if let Some(reason) = self.missing[i] {
            act.ledger.stop(robot, step, reason);
            act.applied[i] = (act.fallback)(act.last_valid[i], step);
        } else if let Some(c) = arrived.filter(|c| {
            // Later than certified: refused, the robot keeps what it has until that expires.
            let late = c.late_at(step);
            if late {
                act.ledger.drop_message("late_command");
            }
            !late
        }) {
            act.ledger.resume(robot, step);
            let c = world.saturate(robot, c);
            act.last_valid[i] = Some((c.v, c.omega, step));
            act.applied[i] = Applied::Command(c);
            self.last_fresh[i] = Some(step);
        } else {
            match act.applied[i] {
                // Before its first command a robot stands still: no fallback, as long as
                // the first comes within the watchdog (one that never comes is a missed
                // deadline, not a robot at rest).
                Applied::Awaiting if step > watchdog => {
                    act.ledger.stop(robot, step, "deadline");
                    act.applied[i] = (act.fallback)(act.last_valid[i], step);
                }
                Applied::Awaiting => {}
                Applied::Command(c) if c.expired_at(step) => {
                    act.ledger.stop(robot, step, "expired");
                    act.applied[i] = (act.fallback)(act.last_valid[i], step);
                }
                Applied::Command(_) if self.last_fresh[i].is_some_and(|s| step - s > watchdog) => {
                    act.ledger.stop(robot, step, "deadline");
                    act.applied[i] = (act.fallback)(act.last_valid[i], step);
                }
                Applied::Command(_) => {}
                Applied::Stop | Applied::Hold { .. } => {
                    act.ledger.extend(robot, step);
                    act.applied[i] = (act.fallback)(act.last_valid[i], step);
                }
            }
        }
    }

    /// Delivers the readings due at `step`, collects their answers and puts the valid
    /// ones on the command path; notes in `missing` each robot whose agent did not answer
    /// (or answered with an invalid command).
    fn exchange(&mut self, link: &mut dyn Link, io: &mut ControlIo<'_>, ledger: &mut Ledger, step: u64) -> anyhow::Result<Flow> {
        let n = self.missing.len();
        if link.send_readings(&self.due)? == Flow::Stop {
            return Ok(Flow::Stop);
        }
        io.clock.lap(Hop::ReadingsOut);
        io.expect.clear();
        io.expect.resize(n, None);
        for r in &self.due {
            // The world's own readings: always for a robot of the run.
            if let Some(slot) = r.robot_id().and_then(|id| io.expect.get_mut(id.index())) {
                *slot = Some(r.step);
            }
        }
        io.commands.iter_mut().for_each(|c| *c = None);
        io.extra.clear();
        if link.collect_commands(step, io.expect, io.commands, io.extra)? == Flow::Stop {
            return Ok(Flow::Stop);
        }
        io.clock.lap(Hop::RoundTrip);
        for c in io.extra.iter() {
            let kind = match c.robot_id().and_then(|id| Some((id, io.expect.get(id.index())?))) {
                Some((id, Some(k))) => c.refusal(id, *k).unwrap_or("duplicate_command"),
                Some((_, None)) => "unexpected_command",
                None => "unknown_robot",
            };
            ledger.drop_message(kind);
        }
        for id in RobotId::all(n) {
            let Some(k) = *io.expect.of(id) else { continue };
            match *io.commands.of(id) {
                Some(c) => match c.refusal(id, k) {
                    None => {
                        self.lines.send_command(c, step);
                    }
                    Some(kind) => {
                        ledger.drop_message(kind);
                        *self.missing.of_mut(id) = Some(kind);
                    }
                },
                None => *self.missing.of_mut(id) = Some(link.missing_reason(id)),
            }
        }
        Ok(Flow::Continue)
    }
}

/// The step being decided and the watchdog's bound (steps since a robot's last fresh
/// command).
#[derive(Debug, Clone, Copy)]
struct Moment {
    step: u64,
    watchdog: u64,
}
