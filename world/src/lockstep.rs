//! The lockstep loop, the same for every transport: sense, collect commands (bounded),
//! publish the frame, integrate.
//!
//! The loop (`run_loop`) reads top-down, one world step per turn: pass the launcher's
//! gates, save the snapshot when due, decide each robot's inputs (a control instant's
//! exchange, the held inputs between instants, or the faulted step under link faults),
//! check them, send the frame, integrate, report progress. Each step is a method of
//! `Lockstep`, the loop's state beside the world.

use crate::bookkeeping::{close_out, write_status, Ledger, Progress};
use crate::faulted::{Actuation, Faulted};
use crate::gate::{settle, GateAction, Gatekeeper};
use crate::hops::{Hop, StepClock};
use crate::link_faults::LinkLines;
use crate::loop_types::ControlIo;
use crate::sim::{Applied, World};
use enclose_common::clock::Clock;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::ByRobot;
use enclose_truth::world_to_monitor::{Frame, RunReport};
use std::io::Write;
use std::time::Instant;

// The public paths of the loops' shared types (`enclose_world::lockstep::…`, as the
// launcher, the tests and the world process name them). They live in
// [`crate::loop_types`] and [`crate::bookkeeping`] so that the loops need not import
// each other.
pub use crate::bookkeeping::LoopState;
pub use crate::loop_types::{Fallback, Flow, Link, RunOptions, SnapshotPlan};

/// Runs the scenario to its end (or a stop request); returns the world's report, which
/// was also handed to [`Link::finish`].
pub fn run(world: &mut World, link: &mut dyn Link, options: &RunOptions) -> anyhow::Result<RunReport> {
    run_from(world, link, options, LoopState::default())
}

/// [`run`] from a saved [`LoopState`] (the world restored from the same snapshot).
pub fn run_from(world: &mut World, link: &mut dyn Link, options: &RunOptions, state: LoopState) -> anyhow::Result<RunReport> {
    run_loop(world, link, options, state, None)
}

/// [`run_from`] with the launcher's gates held at their exact steps (see [`crate::gate`]).
pub fn run_gated(world: &mut World, link: &mut dyn Link, options: &RunOptions, state: LoopState, gates: &mut Gatekeeper) -> anyhow::Result<RunReport> {
    run_loop(world, link, options, state, Some(gates))
}

/// The loop itself: a real-time run handed to [`crate::realtime`], options that cannot
/// go together refused, then one world step per turn until the last step, a stop
/// request or a run gone wild.
fn run_loop(world: &mut World, link: &mut dyn Link, options: &RunOptions, state: LoopState, mut gates: Option<&mut Gatekeeper>) -> anyhow::Result<RunReport> {
    if let Clock::Realtime { speed, .. } = options.clock {
        if gates.is_some() || options.snapshot.is_some() || state != LoopState::default() {
            anyhow::bail!("--clock realtime runs without gates, snapshots or a resume (they hold or rewind the world)");
        }
        if options.pace.is_some() {
            anyhow::bail!("--pace holds a lockstep run to a pace; --clock realtime keeps its own (its speed)");
        }
        return crate::realtime::run(world, link, options, speed);
    }
    if options.link.is_some() && (options.snapshot.is_some() || state != LoopState::default()) {
        anyhow::bail!("--link runs without snapshots or a resume (the messages on their way are not saved)");
    }
    let mut lp = Lockstep::start(world, options, state);
    loop {
        let step = world.step();
        if pass_gates(link, gates.as_deref_mut(), step)? == Flow::Stop {
            break;
        }
        lp.snapshot_if_due(world, link, step)?;
        if step.is_multiple_of(1024) && enclose_bus::termination_requested() {
            break;
        }
        lp.clock.start_step();
        if lp.decide_inputs(world, link, step)? == Flow::Stop {
            break;
        }
        lp.check_inputs(world, step);
        if lp.send_frame(world, link)? == Flow::Stop || lp.aborted.is_some() {
            break;
        }
        lp.clock.lap(Hop::FrameOut);
        if step >= lp.last {
            lp.clock.end_step();
            break;
        }
        lp.integrate(world);
        if lp.aborted.is_some() {
            break;
        }
        lp.report_progress(world, step);
    }
    lp.finish(world, link)
}

/// `--pace`: waits until simulated time `t` is due at `pace` simulated seconds per wall
/// second from `anchor` (a wall instant and the simulated time then), in slices short
/// enough to notice a termination signal; the anchor to go on from. A run more than a
/// second behind (held at a gate, or a slow machine) is anchored afresh where it is, so
/// that it goes on at the pace instead of racing to catch up.
fn hold_pace(pace: f64, t: f64, anchor: Option<(Instant, f64)>) -> Option<(Instant, f64)> {
    const SLICE: std::time::Duration = std::time::Duration::from_millis(20);
    let Some((since, from)) = anchor else { return Some((Instant::now(), t)) };
    loop {
        let ahead = (t - from) / pace - since.elapsed().as_secs_f64();
        if ahead < -1.0 {
            return Some((Instant::now(), t));
        }
        if !(ahead > 0.0) || enclose_bus::termination_requested() {
            return anchor;
        }
        std::thread::sleep(SLICE.min(std::time::Duration::from_secs_f64(ahead)));
    }
}

/// Holds the world at `step` for the launcher's gates there, if it is gated and there
/// are any: the monitor drained first when needed, then the launcher acts, then the link
/// takes the change into account. `Stop` on a termination signal.
fn pass_gates(link: &mut dyn Link, gates: Option<&mut Gatekeeper>, step: u64) -> anyhow::Result<Flow> {
    let Some(gates) = gates else { return Ok(Flow::Continue) };
    let Some(actions) = gates.take(step) else { return Ok(Flow::Continue) };
    if actions.iter().any(GateAction::needs_drained_monitor) && link.drain_monitor(step)? == Flow::Stop {
        return Ok(Flow::Stop);
    }
    tracing::info!(step, ?actions, "held at a gate");
    let Some(done) = gates.hold(step, enclose_bus::termination_requested)? else { return Ok(Flow::Stop) };
    // Settled again here, so that no launcher can make the world wait for a return it
    // also killed.
    for a in settle(&done).iter().filter(|a| actions.contains(a)) {
        let peer = a.peer();
        let mut gone = || {
            Ok(match peer {
                Some(p) => gates.gone(p)?,
                None => false,
            })
        };
        if link.apply_gate(*a, step, &mut gone)? == Flow::Stop {
            return Ok(Flow::Stop);
        }
    }
    Ok(Flow::Continue)
}

/// Writes the snapshot of the start of the current step.
fn save_snapshot(plan: &SnapshotPlan, scenario_toml: &str, world: &World, state: LoopState) -> anyhow::Result<()> {
    crate::snapshot::Snapshot::new(&plan.run, plan.epoch, scenario_toml, world.state(), state).save(&plan.dir)?;
    Ok(())
}

/// The buffers of a control instant, kept from one to the next.
struct Buffers {
    readings: Vec<SensorReading>,
    /// The reading step each robot answers.
    expect: Vec<Option<u64>>,
    /// Each robot's command, in robot order.
    commands: Vec<Option<Command>>,
    /// Every other message received.
    extra: Vec<Command>,
}

/// When the run started and last said how far it is.
struct Pacing {
    started: Instant,
    last_print: Instant,
    last_status: Instant,
    progress: Progress,
    /// `--pace`: the wall instant and simulated time the pace is counted from.
    anchor: Option<(Instant, f64)>,
}

/// What the lockstep loop keeps beside the world: set up by [`Lockstep::start`],
/// carried through each step by its methods, turned into the report by
/// [`Lockstep::finish`].
struct Lockstep<'a> {
    options: &'a RunOptions,
    /// The first step this world runs.
    first_step: u64,
    /// The scenario's last step.
    last: u64,
    /// The time step (s).
    dt: f64,
    /// Fallbacks, outages and dropped messages, from the worlds before this one on.
    ledger: Ledger,
    /// Last valid inputs `(v, omega)` and the step they came in, per robot.
    last_valid: Vec<Option<(f64, f64, u64)>>,
    /// Steps this run was resumed from after a world restart, in order.
    resumed_from: Vec<u64>,
    /// Wall time the worlds before this one took (s).
    wall_before: f64,
    /// Frames the worlds before this one sent while no monitor was connected.
    unmonitored_before: u64,
    /// The scenario as TOML, for the snapshots (empty without).
    scenario_toml: String,
    /// Whether a snapshot after the first failed (said once).
    snapshot_failed: bool,
    io: Buffers,
    /// Link faults: the faulted step's state (none: a perfect link).
    faults: Option<Faulted>,
    /// What each robot gets over the current step.
    applied: Vec<Applied>,
    frame: Frame,
    /// Why the run was stopped as gone wild.
    aborted: Option<String>,
    clock: StepClock,
    pacing: Pacing,
}

impl<'a> Lockstep<'a> {
    /// The loop's state at the world's current step, from the saved `state` (a default
    /// one for a fresh run): buffers allocated, every robot at rest, the status file
    /// written, the step clock started.
    fn start(world: &World, options: &'a RunOptions, state: LoopState) -> Self {
        let n = world.scenario().robot_count();
        let last = world.scenario().step_count();
        let started = Instant::now();
        let last_print = started;
        let progress = Progress::new();
        let last_status = started;
        let LoopState { ledger, mut last_valid, resumed_from, wall_seconds: wall_before, unmonitored_frames: unmonitored_before } = state;
        last_valid.resize(n, None);
        let scenario_toml = options.snapshot.as_ref().map(|_| world.scenario().to_toml()).unwrap_or_default();
        let first_step = world.step();
        let snapshot_failed = false;
        let io = Buffers { readings: Vec::with_capacity(n), commands: vec![None; n], extra: Vec::new(), expect: Vec::with_capacity(n) };
        let dt = world.scenario().step;
        let faults = options.link.map(|spec| Faulted::new(LinkLines::new(spec, n, dt), n));
        // Under link faults a robot stands still until its first command reaches it.
        let applied = vec![if faults.is_some() { Applied::Awaiting } else { Applied::Stop }; n];
        let frame = world.frame(&applied);
        let aborted = None;
        if let Some(path) = options.status_file.as_deref() {
            write_status(path, world, false);
        }
        let clock = options.timing.as_ref().map_or_else(StepClock::off, |(dir, detail)| StepClock::new(dir, *detail));
        let pacing = Pacing { started, last_print, last_status, progress, anchor: Some((started, world.time())) };
        Self {
            options,
            first_step,
            last,
            dt,
            ledger,
            last_valid,
            resumed_from,
            wall_before,
            unmonitored_before,
            scenario_toml,
            snapshot_failed,
            io,
            faults,
            applied,
            frame,
            aborted,
            clock,
            pacing,
        }
    }

    /// Saves the snapshot of the start of `step` when one is due (every `plan.every`
    /// steps, and at the first step run). Without a first snapshot a lost world could not
    /// resume: the run does not start. Later, a full disk costs the restarts from here
    /// on, not the run (said once).
    fn snapshot_if_due(&mut self, world: &World, link: &dyn Link, step: u64) -> anyhow::Result<()> {
        let Some(plan) = &self.options.snapshot else { return Ok(()) };
        if !(step.is_multiple_of(plan.every) || step == self.first_step) {
            return Ok(());
        }
        let state = LoopState {
            ledger: self.ledger.clone(),
            last_valid: self.last_valid.clone(),
            resumed_from: self.resumed_from.clone(),
            wall_seconds: self.wall_before + self.pacing.started.elapsed().as_secs_f64(),
            unmonitored_frames: self.unmonitored_before + link.unmonitored_frames(),
        };
        match save_snapshot(plan, &self.scenario_toml, world, state) {
            Err(e) if step == self.first_step => return Err(e),
            Err(e) => {
                if !self.snapshot_failed {
                    tracing::error!("{e:#}: the run goes on; a world restarted now resumes from an older snapshot");
                    let _ = writeln!(
                        std::io::stderr(),
                        "enclose-world: {}: the run goes on; a world restarted now resumes from an older snapshot",
                        enclose_common::cli::describe(e.as_ref())
                    );
                }
                self.snapshot_failed = true;
            }
            Ok(()) => {}
        }
        Ok(())
    }

    /// Decides what each robot gets over `step`: under link faults, what reached it
    /// ([`Faulted::step`]); between control instants, what it holds
    /// ([`Lockstep::hold_between_instants`]); at a control instant, the answer to its
    /// reading ([`Lockstep::control_step`], then [`Lockstep::take_commands`]). `Stop` on a
    /// termination signal.
    fn decide_inputs(&mut self, world: &mut World, link: &mut dyn Link, step: u64) -> anyhow::Result<Flow> {
        if let Some(f) = self.faults.as_mut() {
            let (policy, dt) = (self.options.fallback, self.dt);
            let fallback = move |last: Option<(f64, f64, u64)>, step: u64| policy.applied(last, step, dt);
            let b = &mut self.io;
            let mut io = ControlIo { readings: &mut b.readings, expect: &mut b.expect, commands: &mut b.commands, extra: &mut b.extra, clock: &mut self.clock };
            let mut act = Actuation { ledger: &mut self.ledger, applied: &mut self.applied, last_valid: &mut self.last_valid, fallback: &fallback };
            return f.step(world, link, &mut io, &mut act, step);
        }
        if !(world.scenario().is_control_step(step) || step == self.first_step) {
            self.hold_between_instants(step);
            return Ok(Flow::Continue);
        }
        if self.control_step(world, link, step)? == Flow::Stop {
            return Ok(Flow::Stop);
        }
        self.take_commands(world, link, step);
        Ok(Flow::Continue)
    }

    /// Between control instants every robot keeps what it was given: its command, held
    /// until it expires, or its fallback (a hold that runs out turns into a stop).
    fn hold_between_instants(&mut self, step: u64) {
        for (id, a) in self.applied.by_robot_mut() {
            match a {
                Applied::Command(c) if c.expired_at(step) => {
                    self.ledger.stop(id, step, "expired");
                    *a = self.options.fallback.applied(*self.last_valid.of(id), step, self.dt);
                }
                Applied::Command(_) => {}
                _ => {
                    self.ledger.extend(id, step);
                    *a = self.options.fallback.applied(*self.last_valid.of(id), step, self.dt);
                }
            }
        }
    }

    /// A control instant: every robot's reading out, the commands answering `step` in
    /// (bounded by the link), every stray message counted. `Stop` on a termination signal
    /// (then nothing of `step` is applied, nor anyone stopped).
    fn control_step(&mut self, world: &mut World, link: &mut dyn Link, step: u64) -> anyhow::Result<Flow> {
        let n = world.scenario().robot_count();
        let trace_every = self.options.trace_every;
        let traced = trace_every > 0 && step.is_multiple_of(trace_every);
        let _span = traced.then(|| tracing::info_span!("step", step).entered());
        let io = &mut self.io;
        world.sense_all(&mut io.readings);
        self.clock.lap(Hop::Sense);
        if traced {
            tracing::info!(step, wall_ns = enclose_common::logging::wall_ns(), "sensor_publish");
        }
        if link.send_readings(&io.readings)? == Flow::Stop {
            return Ok(Flow::Stop);
        }
        self.clock.lap(Hop::ReadingsOut);
        io.commands.iter_mut().for_each(|c| *c = None);
        io.extra.clear();
        io.expect.clear();
        io.expect.resize(n, Some(step));
        let flow = link.collect_commands(step, &io.expect, &mut io.commands, &mut io.extra)?;
        self.clock.lap(Hop::RoundTrip);
        self.clock.command_ages(&io.commands);
        for c in io.extra.iter() {
            let kind = match c.robot_id() {
                Some(id) if id.index() < n => c.refusal(id, step).unwrap_or("duplicate_command"),
                _ => "unknown_robot",
            };
            self.ledger.drop_message(kind);
        }
        if traced {
            tracing::info!(step, wall_ns = enclose_common::logging::wall_ns(), "commands_received");
        }
        Ok(flow)
    }

    /// After a control instant, what each robot gets: its command if valid (saturated),
    /// else its fallback, the refusal or the missing command noted.
    fn take_commands(&mut self, world: &World, link: &dyn Link, step: u64) {
        for (id, slot) in self.io.commands.by_robot() {
            *self.applied.of_mut(id) = match slot {
                Some(c) => match c.refusal(id, step) {
                    None => {
                        self.ledger.resume(id, step);
                        let c = world.saturate(id, *c);
                        *self.last_valid.of_mut(id) = Some((c.v, c.omega, step));
                        Applied::Command(c)
                    }
                    Some(kind) => {
                        self.ledger.drop_message(kind);
                        self.ledger.stop(id, step, kind);
                        self.options.fallback.applied(*self.last_valid.of(id), step, self.dt)
                    }
                },
                None => {
                    self.ledger.stop(id, step, link.missing_reason(id));
                    self.options.fallback.applied(*self.last_valid.of(id), step, self.dt)
                }
            };
        }
    }

    /// A run gone numerically wild is stopped, not integrated on: notes why (the frame of
    /// `step` still goes out).
    fn check_inputs(&mut self, world: &World, step: u64) {
        if let Some(why) = world.wild_inputs(&self.applied) {
            tracing::error!(step, "{why}: the run is stopped");
            self.aborted = Some(why);
        }
        self.clock.lap(Hop::Checks);
    }

    /// Sends the ground-truth frame of the current step to the monitor. `Stop` on a
    /// termination signal.
    fn send_frame(&mut self, world: &World, link: &mut dyn Link) -> anyhow::Result<Flow> {
        world.frame_into(&self.applied, &mut self.frame);
        self.frame.header.incarnation = self.resumed_from.len() as u32;
        link.send_frame(&self.frame)
    }

    /// Integrates the current step (the world moves on to the next); a state gone wild
    /// stops the run (noted in `aborted`).
    fn integrate(&mut self, world: &mut World) {
        world.advance(&self.applied);
        self.clock.lap(Hop::Integrate);
        self.clock.end_step();
        if let Some(why) = world.wild_state() {
            tracing::error!(step = world.step(), "{why}: the run is stopped");
            self.aborted = Some(why);
        }
    }

    /// Now and then (after step `step`), the status file rewritten and the progress line
    /// printed.
    fn report_progress(&mut self, world: &World, step: u64) {
        if let Some(pace) = self.options.pace {
            self.pacing.anchor = hold_pace(pace, world.time(), self.pacing.anchor);
        }
        let p = &mut self.pacing;
        if let Some(path) = self.options.status_file.as_deref() {
            if step.is_multiple_of(64) && p.last_status.elapsed().as_millis() >= 50 {
                p.last_status = Instant::now();
                write_status(path, world, false);
            }
        }
        if self.options.progress && step.is_multiple_of(1024) && p.last_print.elapsed() >= p.progress.every {
            p.last_print = Instant::now();
            p.progress.print(world, self.first_step, self.last, p.started);
        }
    }

    /// The end of the run: closed out ([`close_out`]), its report made and handed to
    /// [`Link::finish`].
    fn finish(mut self, world: &World, link: &mut dyn Link) -> anyhow::Result<RunReport> {
        let p = &self.pacing;
        close_out(self.options, world, &mut self.clock, &p.progress, (self.first_step, self.last, p.started))?;
        let outages = self.ledger.outages();
        let report = RunReport {
            steps: world.step(),
            fingerprint: world.fingerprint(),
            mode: self.options.mode.clone(),
            wall_seconds: self.wall_before + p.started.elapsed().as_secs_f64(),
            fallback_steps: self.ledger.fallback_steps,
            outages,
            dropped: self.ledger.dropped.kinds(),
            unmonitored_frames: self.unmonitored_before + link.unmonitored_frames(),
            resumed_from: self.resumed_from,
            aborted: self.aborted,
            timing: None,
            link: self.faults.map(|f| f.lines.report()),
        };
        link.finish(&report)?;
        Ok(report)
    }
}

#[cfg(test)]
mod tests;
