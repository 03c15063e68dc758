//! Bookkeeping both world loops share: the ledger of fallbacks and dropped messages, the
//! lockstep loop's state a snapshot saves ([`LoopState`]), the status file, the progress
//! line.

use crate::hops::StepClock;
use crate::loop_types::RunOptions;
use crate::sim::World;
use enclose_common::drops::DropCounts;
use enclose_common::{ByRobot, RobotId};
use enclose_truth::world_to_monitor::Outage;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// Bookkeeping of fallbacks and dropped messages.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Ledger {
    pub(crate) open: BTreeMap<RobotId, Outage>,
    pub(crate) closed: Vec<Outage>,
    pub(crate) fallback_steps: u64,
    pub(crate) dropped: DropCounts,
}

impl Ledger {
    pub(crate) fn stop(&mut self, robot: RobotId, step: u64, reason: &str) {
        self.fallback_steps += 1;
        let o = self.open.entry(robot).or_insert_with(|| {
            tracing::warn!(robot = robot.get(), step, reason, "robot stopped: no valid command");
            Outage { robot, first_step: step, last_step: step, reason: reason.to_string() }
        });
        o.last_step = step;
    }

    /// Robot `robot`'s outage, if one is open, goes on through `step` (a step between
    /// control instants, under the same fallback).
    pub(crate) fn extend(&mut self, robot: RobotId, step: u64) {
        if let Some(o) = self.open.get_mut(&robot) {
            self.fallback_steps += 1;
            o.last_step = step;
        }
    }

    pub(crate) fn resume(&mut self, robot: RobotId, step: u64) {
        if let Some(o) = self.open.remove(&robot) {
            tracing::info!(robot = robot.get(), step, first = o.first_step, "robot back under its own command");
            self.closed.push(o);
        }
    }

    pub(crate) fn drop_message(&mut self, kind: &str) {
        self.dropped.add("world", kind, 1);
    }

    /// Every outage of the run, closed ones first, then those still open at its end.
    pub(crate) fn outages(&mut self) -> Vec<Outage> {
        let mut all = std::mem::take(&mut self.closed);
        all.extend(std::mem::take(&mut self.open).into_values());
        all
    }
}

/// The loop's bookkeeping beside the world itself: what a snapshot saves with it.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    pub(crate) ledger: Ledger,
    /// Last valid inputs `(v, omega)` and the step they came in, per robot (for
    /// [`crate::loop_types::Fallback::Hold`]).
    pub(crate) last_valid: Vec<Option<(f64, f64, u64)>>,
    /// Steps this run was resumed from after a world restart, in order.
    pub(crate) resumed_from: Vec<u64>,
    /// Wall time the worlds before this one took to reach the saved step (s).
    pub(crate) wall_seconds: f64,
    /// Frames sent while no monitor was connected, up to the saved step, by the worlds
    /// before this one.
    pub(crate) unmonitored_frames: u64,
}

impl LoopState {
    /// The state saved at step `step`, about to be resumed from there.
    pub fn resuming(mut self, step: u64) -> Self {
        self.resumed_from.push(step);
        self
    }

    /// Whether the state fits a run of `n` robots at step `step` (a snapshot is checked
    /// before it is used): nothing non-finite may reach the integrator through `hold`.
    pub fn check(&self, n: usize, step: u64) -> Result<(), String> {
        if self.last_valid.len() > n {
            return Err(format!("it holds last inputs of {} robots, the scenario has {n}", self.last_valid.len()));
        }
        let bad = |(v, omega, at): &(f64, f64, u64)| !v.is_finite() || !omega.is_finite() || *at > step;
        if let Some((id, _)) = self.last_valid.by_robot().find(|(_, l)| l.as_ref().is_some_and(bad)) {
            return Err(format!("robot {id}'s last valid inputs are not finite or lie after step {step}"));
        }
        if let Some(w) = self.resumed_from.iter().find(|&&k| k > step) {
            return Err(format!("it says it was resumed from step {w}, after its own step {step}"));
        }
        Ok(())
    }
}

/// The end of a run, in either loop: the last progress line, the status file marked
/// finished, the timing of every step written.
pub(crate) fn close_out(
    options: &RunOptions,
    world: &World,
    clock: &mut StepClock,
    progress: &Progress,
    (first, last, started): (u64, u64, Instant),
) -> anyhow::Result<()> {
    if options.progress {
        progress.print(world, first, last, started);
        if progress.terminal {
            enclose_common::errln!();
        }
    }
    if let Some(path) = options.status_file.as_deref() {
        write_status(path, world, true);
    }
    // The timing is a report of the run, not the run: a full disk loses it, and says so.
    match clock.write() {
        Ok(Some(path)) => tracing::info!(path = %path.display(), "timing of every step written"),
        Ok(None) => {}
        Err(e) => {
            tracing::error!("the timing of every step is lost: {e:#}");
            enclose_common::errln!("enclose-world: the timing of every step is lost: {}", enclose_common::cli::describe(e.as_ref()));
        }
    }
    Ok(())
}

/// Writes "<step> <time> running|finished" to `path` atomically (temporary file, then
/// rename).
pub(crate) fn write_status(path: &std::path::Path, world: &World, finished: bool) {
    let state = if finished { "finished" } else { "running" };
    let _ = enclose_common::files::write_atomically(path, format!("{} {} {state}\n", world.step(), world.time()));
}

/// How progress is shown: in place on a terminal, else a whole line now and then (a log
/// file or a pipe gets no carriage returns).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Progress {
    pub(crate) terminal: bool,
    pub(crate) every: std::time::Duration,
}

impl Progress {
    pub(crate) fn new() -> Self {
        use std::io::IsTerminal;
        let terminal = std::io::stderr().is_terminal();
        Progress { terminal, every: std::time::Duration::from_secs(if terminal { 1 } else { 5 }) }
    }

    /// Prints one progress report.
    pub(crate) fn print(&self, world: &World, first: u64, last: u64, started: Instant) {
        let elapsed = started.elapsed().as_secs_f64();
        let rate = (world.step() - first) as f64 / elapsed.max(1e-9);
        let left = (last - world.step().min(last)) as f64 / rate.max(1e-9);
        let text = format!("  t = {:8.2} / {:.2} s   {:7.0} steps/s   ~{:4.0} s left ", world.time(), last as f64 * world.scenario().step, rate, left);
        if self.terminal {
            enclose_common::err!("\r{text}");
        } else {
            enclose_common::errln!("{}", text.trim_end());
        }
    }
}
