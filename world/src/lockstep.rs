//! The lockstep loop, the same for every transport: sense, collect commands (bounded),
//! publish the frame, integrate.

use crate::bookkeeping::{close_out, write_status, Ledger, Progress};
use crate::faulted::{self, Actuation, Faulted};
use crate::gate::{settle, GateAction, Gatekeeper};
use crate::hops::{Detail, Hop, StepClock};
use crate::link_faults::LinkLines;
use crate::sim::{Applied, World};
use enclose_common::clock::Clock;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_truth::link::LinkSpec;
use enclose_truth::world_to_monitor::{Frame, RunReport};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Whether the loop goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    /// Termination requested (SIGINT/SIGTERM): end the run now, writing what was done.
    Stop,
}

/// A transport between the world and its agents and monitor.
pub trait Link {
    /// Delivers each reading to its robot (`reading.robot`): every robot's at a control
    /// instant, or, under link faults, those whose delay ends at this step.
    fn send_readings(&mut self, readings: &[SensorReading]) -> anyhow::Result<Flow>;
    /// Collects at world step `step` the commands answering the readings just delivered
    /// into `out` (index = robot - 1), within the link's bounded wait: robot `i + 1`'s
    /// answers the reading of step `expect[i]` (`None`: it got no reading, nothing is
    /// waited for). Expected slots left `None` get the safe fallback. A message goes into
    /// its robot's slot as it came (the loop checks it); every other message received
    /// (a second one for a robot, one for no robot of the run) goes into `extra`, which
    /// the loop refuses and counts.
    fn collect_commands(&mut self, step: u64, expect: &[Option<u64>], out: &mut [Option<Command>], extra: &mut Vec<Command>) -> anyhow::Result<Flow>;
    /// Why robot `robot` (1-based) sent no command in the last collection: "timeout", or
    /// "agent_absent" when the link knows its agent is gone.
    fn missing_reason(&self, _robot: usize) -> &'static str {
        "timeout"
    }
    /// Delivers the ground-truth frame of the current step to the monitor (waiting for the
    /// monitor if it lags, never dropping a frame).
    fn send_frame(&mut self, frame: &Frame) -> anyhow::Result<Flow>;
    /// Frames the monitor never got because it was gone.
    fn unmonitored_frames(&self) -> u64 {
        0
    }
    /// Announces the end of the run with the world's report.
    fn finish(&mut self, report: &RunReport) -> anyhow::Result<()>;
    /// Waits (bounded) until the monitor has checked every frame before `step` (a gate
    /// is about to take the monitor or the world down). Without a monitor to wait for:
    /// nothing to do.
    fn drain_monitor(&mut self, _step: u64) -> anyhow::Result<Flow> {
        Ok(Flow::Continue)
    }
    /// Real time: every command received since the last call, at once (none waiting).
    /// `Stop` on a termination signal.
    fn poll_commands(&mut self, _out: &mut Vec<Command>) -> anyhow::Result<Flow> {
        anyhow::bail!("this link carries no real-time run (--clock realtime needs the distributed mode)")
    }
    /// Takes into account, from `step` on, what the launcher did at a gate: an agent or
    /// the monitor killed (absent at once) or started again (waited for, bounded, and no
    /// longer once `gone()` says the process exited). A link that knows no processes has
    /// nothing to do.
    fn apply_gate(&mut self, _action: GateAction, _step: u64, _gone: &mut dyn FnMut() -> anyhow::Result<bool>) -> anyhow::Result<Flow> {
        Ok(Flow::Continue)
    }
}

/// The loop's bookkeeping beside the world itself: what a snapshot saves with it.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    ledger: Ledger,
    /// Last valid inputs `(v, omega)` and the step they came in, per robot (for
    /// [`Fallback::Hold`]).
    last_valid: Vec<Option<(f64, f64, u64)>>,
    /// Steps this run was resumed from after a world restart, in order.
    resumed_from: Vec<u64>,
    /// Wall time the worlds before this one took to reach the saved step (s).
    wall_seconds: f64,
    /// Frames sent while no monitor was connected, up to the saved step, by the worlds
    /// before this one.
    unmonitored_frames: u64,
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
        if let Some(i) = self.last_valid.iter().position(|l| l.as_ref().is_some_and(bad)) {
            return Err(format!("robot {}'s last valid inputs are not finite or lie after step {step}", i + 1));
        }
        if let Some(w) = self.resumed_from.iter().find(|&&k| k > step) {
            return Err(format!("it says it was resumed from step {w}, after its own step {step}"));
        }
        Ok(())
    }
}

/// Where and how often [`run`] writes its snapshot.
#[derive(Debug, Clone)]
pub struct SnapshotPlan {
    /// Run directory the snapshot goes into.
    pub dir: PathBuf,
    /// Steps between snapshots (one is also written at the first step run).
    pub every: u64,
    pub run: String,
    pub epoch: u64,
}

/// What the world applies to a robot without a valid command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fallback {
    /// Stop the robot (`v = omega = 0`): what a motor watchdog does. The default.
    Stop,
    /// Keep its last valid inputs for at most `limit` simulated seconds, then stop.
    Hold { limit: f64 },
}

/// How [`run`] reports on itself.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// "distributed" or "in-process", recorded in the report.
    pub mode: String,
    /// Log the timing events of every N-th step (0: none).
    pub trace_every: u64,
    /// Print progress (simulated time, steps/s, time left) to stderr about once a second.
    pub progress: bool,
    /// File rewritten about every 50 ms with "<step> <simulated time> running", and
    /// "... finished" at the end (for the launcher's chaos schedule, which is in
    /// simulated time).
    pub status_file: Option<std::path::PathBuf>,
    /// The safe fallback for a missing or invalid command.
    pub fallback: Fallback,
    /// Snapshots for a restart (none: no snapshot is written).
    pub snapshot: Option<SnapshotPlan>,
    /// Run directory the timing of every step goes into, as `timing/world.hlog`, and how
    /// much of a step is timed (none: no timing, no clock read).
    pub timing: Option<(PathBuf, Detail)>,
    /// Lockstep, or real time ([`crate::realtime`]).
    pub clock: Clock,
    /// Link faults on the reading and command paths (none: a perfect link).
    pub link: Option<LinkSpec>,
}

impl Default for RunOptions {
    /// A quiet run: no tracing, progress, status file, snapshot or timing; the stop
    /// fallback.
    fn default() -> Self {
        Self {
            mode: "test".into(),
            trace_every: 0,
            progress: false,
            status_file: None,
            fallback: Fallback::Stop,
            snapshot: None,
            timing: None,
            clock: Clock::Lockstep,
            link: None,
        }
    }
}

/// Runs the scenario to its end (or a stop request); returns the world's report, which
/// was also handed to [`Link::finish`].
pub fn run(world: &mut World, link: &mut dyn Link, options: &RunOptions) -> anyhow::Result<RunReport> {
    run_from(world, link, options, LoopState::default())
}

/// Writes the snapshot of the start of the current step.
fn save_snapshot(plan: &SnapshotPlan, scenario_toml: &str, world: &World, state: LoopState) -> anyhow::Result<()> {
    crate::snapshot::Snapshot::new(&plan.run, plan.epoch, scenario_toml, world.state(), state).save(&plan.dir)?;
    Ok(())
}

/// [`run`] from a saved [`LoopState`] (the world restored from the same snapshot).
pub fn run_from(world: &mut World, link: &mut dyn Link, options: &RunOptions, state: LoopState) -> anyhow::Result<RunReport> {
    run_loop(world, link, options, state, None)
}

/// [`run_from`] with the launcher's gates held at their exact steps (see [`crate::gate`]).
pub fn run_gated(world: &mut World, link: &mut dyn Link, options: &RunOptions, state: LoopState, gates: &mut Gatekeeper) -> anyhow::Result<RunReport> {
    run_loop(world, link, options, state, Some(gates))
}

/// The buffers of a control instant, and the clock that times it.
pub(crate) struct ControlIo<'a> {
    pub(crate) readings: &'a mut Vec<SensorReading>,
    /// The reading step each robot answers (all the same at a control instant).
    pub(crate) expect: &'a mut Vec<Option<u64>>,
    pub(crate) commands: &'a mut [Option<Command>],
    pub(crate) extra: &'a mut Vec<Command>,
    pub(crate) clock: &'a mut StepClock,
}

/// A control instant: every robot's reading out, the commands answering `step` in
/// (bounded by the link), every stray message counted. `Stop` on a termination signal
/// (then nothing of `step` is applied, nor anyone stopped).
fn control_step(world: &mut World, link: &mut dyn Link, io: &mut ControlIo<'_>, ledger: &mut Ledger, step: u64, trace_every: u64) -> anyhow::Result<Flow> {
    let n = world.scenario().robot_count();
    let traced = trace_every > 0 && step.is_multiple_of(trace_every);
    let _span = traced.then(|| tracing::info_span!("step", step).entered());
    world.sense_all(io.readings);
    io.clock.lap(Hop::Sense);
    if traced {
        tracing::info!(step, wall_ns = enclose_common::logging::wall_ns(), "sensor_publish");
    }
    if link.send_readings(io.readings)? == Flow::Stop {
        return Ok(Flow::Stop);
    }
    io.clock.lap(Hop::ReadingsOut);
    io.commands.iter_mut().for_each(|c| *c = None);
    io.extra.clear();
    io.expect.clear();
    io.expect.resize(n, Some(step));
    let flow = link.collect_commands(step, io.expect, io.commands, io.extra)?;
    io.clock.lap(Hop::RoundTrip);
    io.clock.command_ages(io.commands);
    for c in io.extra.iter() {
        let kind = match c.robot {
            r if r >= 1 && r as usize <= n => c.refusal(r, step).unwrap_or("duplicate_command"),
            _ => "unknown_robot",
        };
        ledger.drop_message(kind);
    }
    if traced {
        tracing::info!(step, wall_ns = enclose_common::logging::wall_ns(), "commands_received");
    }
    Ok(flow)
}

/// Holds the world at `step` for the gates `actions`: the monitor drained first when
/// needed, then the launcher acts, then the link takes the change into account.
fn pass_gate(link: &mut dyn Link, gates: &mut Gatekeeper, step: u64, actions: &[GateAction]) -> anyhow::Result<Flow> {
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

fn run_loop(world: &mut World, link: &mut dyn Link, options: &RunOptions, state: LoopState, mut gates: Option<&mut Gatekeeper>) -> anyhow::Result<RunReport> {
    if let Clock::Realtime { speed } = options.clock {
        if gates.is_some() || options.snapshot.is_some() || state != LoopState::default() {
            anyhow::bail!("--clock realtime runs without gates, snapshots or a resume (they hold or rewind the world)");
        }
        return crate::realtime::run(world, link, options, speed);
    }
    if options.link.is_some() && (options.snapshot.is_some() || state != LoopState::default()) {
        anyhow::bail!("--link runs without snapshots or a resume (the messages on their way are not saved)");
    }
    let n = world.scenario().robot_count();
    let last = world.scenario().step_count();
    let trace_every = options.trace_every;
    let started = Instant::now();
    let mut last_print = started;
    let progress = Progress::new();
    let mut last_status = started;
    let LoopState { mut ledger, mut last_valid, resumed_from, wall_seconds: wall_before, unmonitored_frames: unmonitored_before } = state;
    last_valid.resize(n, None);
    let scenario_toml = options.snapshot.as_ref().map(|_| world.scenario().to_toml()).unwrap_or_default();
    let first_step = world.step();
    let mut snapshot_failed = false;
    let mut readings = Vec::with_capacity(n);
    let mut commands: Vec<Option<Command>> = vec![None; n];
    let mut extra = Vec::new();
    let mut expect = Vec::with_capacity(n);
    let dt = world.scenario().step;
    let mut faults = options.link.map(|spec| Faulted::new(LinkLines::new(spec, n, dt), n));
    // Under link faults a robot stands still until its first command reaches it.
    let mut applied = vec![if faults.is_some() { Applied::Awaiting } else { Applied::Stop }; n];
    let mut frame = world.frame(&applied);
    let mut aborted = None;
    if let Some(path) = options.status_file.as_deref() {
        write_status(path, world, false);
    }
    let mut clock = options.timing.as_ref().map_or_else(StepClock::off, |(dir, detail)| StepClock::new(dir, *detail));
    let fallback = |last: Option<(f64, f64, u64)>, step: u64| match (options.fallback, last) {
        (Fallback::Hold { limit }, Some((v, omega, at))) if step.saturating_sub(at) <= (limit / dt).round() as u64 => Applied::Hold { v, omega },
        _ => Applied::Stop,
    };
    loop {
        let step = world.step();
        if let Some(g) = gates.as_deref_mut() {
            if let Some(actions) = g.take(step) {
                if pass_gate(link, g, step, &actions)? == Flow::Stop {
                    break;
                }
            }
        }
        if let Some(plan) = &options.snapshot {
            if step.is_multiple_of(plan.every) || step == first_step {
                let state = LoopState {
                    ledger: ledger.clone(),
                    last_valid: last_valid.clone(),
                    resumed_from: resumed_from.clone(),
                    wall_seconds: wall_before + started.elapsed().as_secs_f64(),
                    unmonitored_frames: unmonitored_before + link.unmonitored_frames(),
                };
                match save_snapshot(plan, &scenario_toml, world, state) {
                    // Without a first snapshot a lost world could not resume: the run does
                    // not start.
                    Err(e) if step == first_step => return Err(e),
                    // Later, a full disk costs the restarts from here on, not the run.
                    Err(e) => {
                        if !snapshot_failed {
                            tracing::error!("{e:#}: the run goes on; a world restarted now resumes from an older snapshot");
                            let _ = writeln!(
                                std::io::stderr(),
                                "enclose-world: {}: the run goes on; a world restarted now resumes from an older snapshot",
                                enclose_common::cli::describe(e.as_ref())
                            );
                        }
                        snapshot_failed = true;
                    }
                    Ok(()) => {}
                }
            }
        }
        if step.is_multiple_of(1024) && enclose_bus::termination_requested() {
            break;
        }
        clock.start_step();
        if let Some(f) = faults.as_mut() {
            let mut io = ControlIo { readings: &mut readings, expect: &mut expect, commands: &mut commands, extra: &mut extra, clock: &mut clock };
            let mut act = Actuation { ledger: &mut ledger, applied: &mut applied, last_valid: &mut last_valid, fallback: &fallback };
            if faulted::step(world, link, &mut io, f, &mut act, step)? == Flow::Stop {
                break;
            }
        } else if !(world.scenario().is_control_step(step) || step == first_step) {
            // Between control instants every robot keeps what it was given: its command,
            // held until it expires, or its fallback (a hold that runs out turns into a stop).
            for (i, a) in applied.iter_mut().enumerate() {
                match a {
                    Applied::Command(c) if c.expired_at(step) => {
                        ledger.stop((i + 1) as u32, step, "expired");
                        *a = fallback(last_valid[i], step);
                    }
                    Applied::Command(_) => {}
                    _ => {
                        ledger.extend((i + 1) as u32, step);
                        *a = fallback(last_valid[i], step);
                    }
                }
            }
        } else if control_step(
            world,
            link,
            &mut ControlIo { readings: &mut readings, expect: &mut expect, commands: &mut commands, extra: &mut extra, clock: &mut clock },
            &mut ledger,
            step,
            trace_every,
        )? == Flow::Stop
        {
            break;
        } else {
            for (i, slot) in commands.iter().enumerate() {
                let robot = (i + 1) as u32;
                applied[i] = match slot {
                    Some(c) => match c.refusal(robot, step) {
                        None => {
                            ledger.resume(robot, step);
                            let c = world.saturate(i + 1, *c);
                            last_valid[i] = Some((c.v, c.omega, step));
                            Applied::Command(c)
                        }
                        Some(kind) => {
                            ledger.drop_message(kind);
                            ledger.stop(robot, step, kind);
                            fallback(last_valid[i], step)
                        }
                    },
                    None => {
                        ledger.stop(robot, step, link.missing_reason(i + 1));
                        fallback(last_valid[i], step)
                    }
                };
            }
        }
        // A run gone numerically wild is stopped, not integrated on.
        if let Some(why) = world.wild_inputs(&applied) {
            tracing::error!(step, "{why}: the run is stopped");
            aborted = Some(why);
        }
        clock.lap(Hop::Checks);
        world.frame_into(&applied, &mut frame);
        frame.header.incarnation = resumed_from.len() as u32;
        if link.send_frame(&frame)? == Flow::Stop || aborted.is_some() {
            break;
        }
        clock.lap(Hop::FrameOut);
        if step >= last {
            clock.end_step();
            break;
        }
        world.advance(&applied);
        clock.lap(Hop::Integrate);
        clock.end_step();
        if let Some(why) = world.wild_state() {
            tracing::error!(step = world.step(), "{why}: the run is stopped");
            aborted = Some(why);
            break;
        }
        if let Some(path) = options.status_file.as_deref() {
            if step.is_multiple_of(64) && last_status.elapsed().as_millis() >= 50 {
                last_status = Instant::now();
                write_status(path, world, false);
            }
        }
        if options.progress && step.is_multiple_of(1024) && last_print.elapsed() >= progress.every {
            last_print = Instant::now();
            progress.print(world, first_step, last, started);
        }
    }
    close_out(options, world, &mut clock, &progress, (first_step, last, started))?;
    let outages = ledger.outages();
    let report = RunReport {
        steps: world.step(),
        fingerprint: world.fingerprint(),
        mode: options.mode.clone(),
        wall_seconds: wall_before + started.elapsed().as_secs_f64(),
        fallback_steps: ledger.fallback_steps,
        outages,
        dropped: ledger.dropped.kinds(),
        unmonitored_frames: unmonitored_before + link.unmonitored_frames(),
        resumed_from,
        aborted,
        timing: None,
        link: faults.map(|f| f.lines.report()),
    };
    link.finish(&report)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::realtime::WATCHDOG_PERIODS;
    use enclose_common::msg::PROTOCOL_VERSION;
    use enclose_truth::scenario::{paper_section4, Scenario};
    use std::collections::BTreeMap;

    /// A link whose agents answer every reading with a command that varies with the step
    /// and the robot, robot 2's with a scripted twist.
    struct Scripted {
        twist: fn(u64, &mut Command),
        frames: Vec<Frame>,
    }

    impl Link for Scripted {
        fn send_readings(&mut self, _: &[SensorReading]) -> anyhow::Result<Flow> {
            Ok(Flow::Continue)
        }
        fn collect_commands(&mut self, step: u64, _: &[Option<u64>], out: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
            for (i, slot) in out.iter_mut().enumerate() {
                let (robot, k) = (i as u32 + 1, step as f64);
                let v = 0.5 + 0.01 * k + 0.1 * robot as f64;
                *slot = Some(Command {
                    version: PROTOCOL_VERSION,
                    robot,
                    step,
                    sent_ns: 0,
                    v,
                    omega: 0.2 - 0.01 * k,
                    start_by: u64::MAX - 1,
                    valid_until: u64::MAX,
                    diagnostics: Default::default(),
                });
            }
            if let Some(c) = out[1].as_mut() {
                (self.twist)(step, c);
            }
            if step == 3 {
                out[2] = None; // robot 3 misses step 3
            }
            Ok(Flow::Continue)
        }
        fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
            self.frames.push(f.clone());
            Ok(Flow::Continue)
        }
        fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
            Ok(())
        }
    }

    fn run_with(twist: fn(u64, &mut Command)) -> (RunReport, Vec<Frame>) {
        run_with_fallback(twist, Fallback::Stop)
    }

    fn run_with_fallback(twist: fn(u64, &mut Command), fallback: Fallback) -> (RunReport, Vec<Frame>) {
        run_on(paper_section4(), twist, fallback)
    }

    fn run_on(mut s: Scenario, twist: fn(u64, &mut Command), fallback: Fallback) -> (RunReport, Vec<Frame>) {
        s.duration = 10.0 * s.step;
        let mut link = Scripted { twist, frames: vec![] };
        let mut world = World::new(s);
        let options = RunOptions { fallback, ..RunOptions::default() };
        let report = run(&mut world, &mut link, &options).unwrap();
        (report, link.frames)
    }

    #[test]
    fn hold_fallback_keeps_the_last_valid_inputs_for_a_bounded_time() {
        let (_, frames) = run_with_fallback(
            |step, c| {
                if step >= 5 {
                    c.v = f64::NAN
                }
            },
            Fallback::Hold { limit: 3e-4 },
        );
        let r = |k: usize| frames[k].robots[1];
        assert_eq!(r(4).fallback, 0);
        for k in 5..=7 {
            assert_eq!(r(k).fallback, crate::sim::FALLBACK_HOLD);
            assert_eq!((r(k).v, r(k).omega), (r(4).v, r(4).omega), "step {k} holds step 4's inputs");
        }
        assert_eq!((r(8).v, r(8).omega), (0.0, 0.0), "after the hold limit the robot stops");
    }

    /// Notes every gate action applied; a return is waited for until `gone()` says its
    /// process exited (at most 200 polls, as a bounded wait would give up).
    #[derive(Default)]
    struct GateLog {
        applied: Vec<(u64, GateAction, bool)>,
    }

    impl Link for GateLog {
        fn send_readings(&mut self, _: &[SensorReading]) -> anyhow::Result<Flow> {
            Ok(Flow::Continue)
        }
        fn collect_commands(&mut self, _: u64, _: &[Option<u64>], _: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
            Ok(Flow::Continue)
        }
        fn send_frame(&mut self, _: &Frame) -> anyhow::Result<Flow> {
            Ok(Flow::Continue)
        }
        fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
            Ok(())
        }
        fn apply_gate(&mut self, action: GateAction, step: u64, gone: &mut dyn FnMut() -> anyhow::Result<bool>) -> anyhow::Result<Flow> {
            let mut heard_gone = false;
            if action.is_return() {
                for _ in 0..200 {
                    if gone()? {
                        heard_gone = true;
                        break;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
            }
            self.applied.push((step, action, heard_gone));
            Ok(Flow::Continue)
        }
    }

    #[test]
    fn no_order_of_events_at_a_gate_leaves_the_world_waiting_for_a_killed_agent() {
        use crate::gate::{Gate, Peer, ToWorld};
        use GateAction::*;
        let mut s = paper_section4();
        s.duration = 10.0 * s.step;
        let gates = vec![
            // Robot 2 back and killed again at one gate (kill-every = down, the same victim).
            Gate { step: 3, action: AgentUp { robot: 2 } },
            Gate { step: 3, action: AgentDown { robot: 2 } },
            // Robot 2 back, robot 4 killed.
            Gate { step: 5, action: AgentUp { robot: 2 } },
            Gate { step: 5, action: AgentDown { robot: 4 } },
            // Robot 4 back, but its new agent dies before it answers.
            Gate { step: 7, action: AgentUp { robot: 4 } },
        ];
        let (tx, rx) = std::sync::mpsc::channel();
        let send = |m: &ToWorld| tx.send(serde_json::to_string(m).unwrap()).unwrap();
        send(&ToWorld::Plan { gates });
        // A launcher that reports both halves of step 3 (as one that does not settle would).
        send(&ToWorld::Release { step: 3, done: vec![AgentUp { robot: 2 }, AgentDown { robot: 2 }] });
        send(&ToWorld::Release { step: 5, done: vec![AgentUp { robot: 2 }, AgentDown { robot: 4 }] });
        send(&ToWorld::Gone { peer: Peer::Agent { robot: 4 } });
        send(&ToWorld::Release { step: 7, done: vec![AgentUp { robot: 4 }] });
        send(&ToWorld::Gone { peer: Peer::Agent { robot: 4 } });
        let mut keeper = Gatekeeper::start(rx, Box::new(std::io::sink()), std::time::Duration::from_secs(5)).unwrap();
        let mut link = GateLog::default();
        let report = run_gated(&mut World::new(s), &mut link, &RunOptions::default(), LoopState::default(), &mut keeper).unwrap();
        assert_eq!(report.steps, 10, "every step run");
        assert_eq!(
            link.applied,
            vec![(3, AgentDown { robot: 2 }, false), (5, AgentUp { robot: 2 }, false), (5, AgentDown { robot: 4 }, false), (7, AgentUp { robot: 4 }, true),],
            "never a return killed at its own gate; the exit of robot 4's old agent (before step 7's release) is not its new one's"
        );
    }

    /// Counts control instants; every robot answers (1, 0.1 i) + 0.01 step.
    struct Counting {
        instants: Vec<u64>,
        frames: Vec<Frame>,
    }

    impl Link for Counting {
        fn send_readings(&mut self, r: &[SensorReading]) -> anyhow::Result<Flow> {
            self.instants.push(r[0].step);
            Ok(Flow::Continue)
        }
        fn collect_commands(&mut self, step: u64, _: &[Option<u64>], out: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
            for (i, slot) in out.iter_mut().enumerate() {
                let robot = i as u32 + 1;
                *slot = Some(Command {
                    version: PROTOCOL_VERSION,
                    robot,
                    step,
                    sent_ns: 0,
                    v: 1.0 + 0.01 * step as f64,
                    omega: 0.1 * robot as f64,
                    start_by: u64::MAX - 1,
                    valid_until: u64::MAX,
                    diagnostics: Default::default(),
                });
            }
            Ok(Flow::Continue)
        }
        fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
            self.frames.push(f.clone());
            Ok(Flow::Continue)
        }
        fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn two_rates_sense_at_control_instants_and_integrate_the_held_command_exactly() {
        let mut s = paper_section4();
        s.control_period = Some(10.0 * s.step);
        s.duration = 30.0 * s.step;
        let mut link = Counting { instants: vec![], frames: vec![] };
        let options = RunOptions::default();
        run(&mut World::new(s.clone()), &mut link, &options).unwrap();
        assert_eq!(link.instants, vec![0, 10, 20, 30], "readings and commands only at control instants");
        assert_eq!(link.frames.len(), 31, "every world step is sent to the monitor");
        // Robot 2 holds (1.0, 0.2) over steps 0-9 and (1.1, 0.2) over 10-19: its pose at step
        // 20 is the exact unicycle update over each whole period.
        let start = s.initial_pose(2);
        let exact = enclose_common::kinematics::unicycle_step;
        let after = exact(&exact(&start, 1.0, 0.2, 10.0 * s.step), 1.1, 0.2, 10.0 * s.step);
        let p = link.frames[20].robots[1].pose;
        assert!((p[0] - after.x).abs() < 1e-12 && (p[1] - after.y).abs() < 1e-12 && (p[2] - after.theta).abs() < 1e-12, "{p:?} vs {after:?}");
        assert!(link.frames[15].robots[1].v == 1.1 && link.frames[9].robots[1].v == 1.0, "the held command is what each frame records");
    }

    /// Answers each reading it is given with v = 0.01 (sample step), and notes (robot,
    /// sample step, world step it came at).
    struct Echo {
        deliveries: Vec<(u32, u64, u64)>,
        pending: Vec<SensorReading>,
        frames: Vec<Frame>,
    }

    impl Link for Echo {
        fn send_readings(&mut self, r: &[SensorReading]) -> anyhow::Result<Flow> {
            self.pending = r.to_vec();
            Ok(Flow::Continue)
        }
        fn collect_commands(&mut self, step: u64, expect: &[Option<u64>], out: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
            for r in self.pending.drain(..) {
                assert_eq!(expect[r.robot as usize - 1], Some(r.step), "the world waits for the answer to what it delivered");
                assert_eq!(r.sent_time, step as f64 * 1e-4, "stamped with the time it was handed over");
                self.deliveries.push((r.robot, r.step, step));
                let v = 0.01 * r.step as f64;
                out[r.robot as usize - 1] = Some(Command {
                    version: PROTOCOL_VERSION,
                    robot: r.robot,
                    step: r.step,
                    sent_ns: 0,
                    v,
                    omega: 0.0,
                    start_by: u64::MAX - 1,
                    valid_until: u64::MAX,
                    diagnostics: Default::default(),
                });
            }
            Ok(Flow::Continue)
        }
        fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
            self.frames.push(f.clone());
            Ok(Flow::Continue)
        }
        fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
            Ok(())
        }
    }

    fn echo_run(spec: LinkSpec) -> (RunReport, Echo) {
        let mut s = paper_section4();
        s.control_period = Some(10.0 * s.step);
        s.duration = 100.0 * s.step;
        let mut link = Echo { deliveries: vec![], pending: vec![], frames: vec![] };
        let options = RunOptions { link: Some(spec), ..RunOptions::default() };
        let report = run(&mut World::new(s), &mut link, &options).unwrap();
        (report, link)
    }

    #[test]
    fn link_delays_shift_readings_and_commands_by_whole_steps() {
        // 0.3 ms = 3 steps each way, robot 2's link only.
        let spec = LinkSpec { delay_ms: 0.3, jitter_ms: 0.0, loss: 0.0, robot: Some(2), seed: 1 };
        let (report, link) = echo_run(spec);
        for &(robot, sampled, at) in &link.deliveries {
            assert_eq!(at - sampled, if robot == 2 { 3 } else { 0 }, "robot {robot}'s reading of step {sampled}");
        }
        let v = |k: usize, robot: usize| link.frames[k].robots[robot - 1].v;
        assert_eq!((v(0, 1), v(5, 2)), (0.0, 0.0), "robot 2 stands still until its first command arrives");
        assert_eq!(link.frames[5].robots[1].fallback, 0, "waiting for the first command is no fallback");
        assert_eq!(v(6, 2), 0.0, "the answer to step 0 arrives 3 + 3 steps on");
        assert_eq!((v(15, 2), v(16, 2), v(25, 2)), (0.0, 0.1, 0.1), "then each answer 6 steps after its reading");
        assert_eq!((v(10, 1), v(19, 1)), (0.1, 0.1), "robot 1's link is perfect");
        let l = report.link.unwrap();
        assert_eq!((l.readings.sent, l.readings.lost), (11, 0));
        assert!((l.readings.delay_ms_max - 0.3).abs() < 1e-12 && (l.commands.delay_ms_mean - 0.3).abs() < 1e-12, "{l:?}");
        assert_eq!(report.fallback_steps, 0);
    }

    #[test]
    fn a_robot_whose_first_command_never_comes_misses_its_deadline_and_the_run_cannot_pass() {
        // Robot 4's link delays by 100 ms, the whole run of 10 ms: it never gets a command.
        let spec = LinkSpec { delay_ms: 100.0, jitter_ms: 0.0, loss: 0.0, robot: Some(4), seed: 1 };
        let (report, link) = echo_run(spec);
        let watchdog = WATCHDOG_PERIODS * 10;
        let o: Vec<_> = report.outages.iter().filter(|o| o.robot == 4).collect();
        assert_eq!(o.len(), 1, "{:?}", report.outages);
        assert_eq!((o[0].first_step, o[0].reason.as_str()), (watchdog + 1, "deadline"));
        assert_eq!(link.frames[watchdog as usize].robots[3].fallback, 0, "waiting within the watchdog is no fallback");
        assert_eq!(link.frames[watchdog as usize + 1].robots[3].fallback, 1);
        assert_eq!(report.fallback_steps, 100 - watchdog, "every step after the watchdog counts");
        assert!(report.outages.iter().all(|o| o.robot == 4));
    }

    #[test]
    fn lost_messages_hold_the_last_command_and_the_watchdog_stops_the_robot() {
        let spec = LinkSpec { delay_ms: 0.0, jitter_ms: 0.0, loss: 0.5, robot: Some(3), seed: 11 };
        let (report, link) = echo_run(spec);
        let got: Vec<u64> = link.deliveries.iter().filter(|d| d.0 == 3).map(|d| d.1).collect();
        assert!(got.len() < 11 && !got.is_empty(), "robot 3 got {got:?} of 11 readings");
        assert_eq!(echo_run(spec).1.deliveries, link.deliveries, "the same seed loses the same messages");
        let l = report.link.unwrap();
        assert_eq!(l.readings.sent, 11);
        assert_eq!(l.readings.lost + l.readings.delivered, 11);
        // Between arrivals robot 3 holds the last command that reached it.
        let v3: Vec<f64> = link.frames.iter().map(|f| f.robots[2].v).collect();
        for w in v3.windows(2).filter(|w| w[0] != w[1]) {
            assert!(w[1] > w[0] || w[1] == 0.0, "a change is a newer command (or the watchdog's stop): {w:?}");
        }
        let deadline: Vec<_> = report.outages.iter().filter(|o| o.reason == "deadline").collect();
        assert!(deadline.iter().all(|o| o.robot == 3), "only robot 3 can miss its deadline");
    }

    #[test]
    fn a_run_gone_wild_is_stopped_with_the_robot_step_and_quantity() {
        // With the safety layer on, the world holds every sensor point to the speed bound.
        let (report, frames) = run_with(|step, c| {
            if step == 5 {
                c.v = 3e12
            }
        });
        assert!(report.aborted.is_none(), "{:?}", report.aborted);
        let r = frames[5].robots[1];
        let bound = paper_section4().safety.speed_bound;
        assert!((r.v.hypot(paper_section4().sensor_offset * r.omega) - bound).abs() < 1e-9 * bound, "{r:?}");
        // Without it, a wild command is stopped before it is integrated.
        let mut unsafe_run = paper_section4();
        unsafe_run.safety.enabled = false;
        let (report, frames) = run_on(
            unsafe_run.clone(),
            |step, c| {
                if step == 5 {
                    c.v = 3e12
                }
            },
            Fallback::Stop,
        );
        let why = report.aborted.expect("aborted");
        assert!(why.contains("robot 2 at step 5") && why.contains("speed 3e12 m/s"), "{why}");
        assert_eq!(frames.len(), 6, "steps 0-5 recorded, nothing integrated after");
        assert_eq!(report.steps, 5);
        let (report, _) = run_on(unsafe_run, |_, c| c.v = 1e8, Fallback::Stop);
        assert!(report.aborted.is_none(), "fast but not wild");
    }

    #[test]
    fn invalid_commands_never_reach_the_integrator() {
        let (report, frames) = run_with(|step, c| match step {
            2 => c.v = f64::NAN,
            4 => c.omega = f64::INFINITY,
            6 => c.step -= 1,
            8 => c.version += 1,
            _ => {}
        });
        assert_eq!(frames.len(), 11);
        for f in &frames {
            for r in &f.robots {
                assert!(r.v.is_finite() && r.omega.is_finite() && r.pose.iter().all(|x| x.is_finite()));
            }
        }
        for step in [2usize, 4, 6, 8] {
            assert_eq!(frames[step].robots[1].fallback, 1, "step {step}");
            assert_eq!((frames[step].robots[1].v, frames[step].robots[1].omega), (0.0, 0.0));
        }
        assert_eq!(frames[3].robots[2].fallback, 1);
        assert_eq!(frames[5].robots[1].fallback, 0);
        let dropped: BTreeMap<String, u64> = report.dropped.into_iter().collect();
        assert_eq!(dropped["non_finite_command"], 2);
        assert_eq!(dropped["stale_step"], 1);
        assert_eq!(dropped["wrong_version"], 1);
        assert_eq!(report.fallback_steps, 5);
        assert_eq!(report.outages.len(), 5);
        assert!(report.outages.iter().any(|o| o.robot == 3 && o.first_step == 3 && o.reason == "timeout"));
    }

    /// Agents without memory: robot i answers (1, 0.1 i), robot 2 sends NaN in steps 7-9
    /// and a stale duplicate in step 5; the outage of robot 2 spans the snapshot at 8.
    struct Stateless {
        frames: Vec<Frame>,
    }

    impl Link for Stateless {
        fn send_readings(&mut self, _: &[SensorReading]) -> anyhow::Result<Flow> {
            Ok(Flow::Continue)
        }
        fn collect_commands(&mut self, step: u64, _: &[Option<u64>], out: &mut [Option<Command>], extra: &mut Vec<Command>) -> anyhow::Result<Flow> {
            for (i, slot) in out.iter_mut().enumerate() {
                let robot = i as u32 + 1;
                let bad = robot == 2 && (7..=9).contains(&step);
                let v = if bad { f64::NAN } else { 1.0 };
                let c = Command {
                    version: PROTOCOL_VERSION,
                    robot,
                    step,
                    sent_ns: 0,
                    v,
                    omega: 0.1 * robot as f64,
                    start_by: u64::MAX - 1,
                    valid_until: u64::MAX,
                    diagnostics: Default::default(),
                };
                *slot = Some(c);
                if robot == 2 && step == 5 {
                    extra.push(Command { step: 4, ..c });
                }
            }
            Ok(Flow::Continue)
        }
        fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
            self.frames.push(f.clone());
            Ok(Flow::Continue)
        }
        /// As if no monitor were ever connected.
        fn unmonitored_frames(&self) -> u64 {
            self.frames.len() as u64
        }
        fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_run_resumed_from_its_snapshot_ends_as_the_uninterrupted_one() {
        let mut s = paper_section4();
        s.duration = 12.0 * s.step;
        let dir = tempfile::tempdir().unwrap();
        let plan = SnapshotPlan { dir: dir.path().to_path_buf(), every: 4, run: "r".into(), epoch: 7 };
        let hold = Fallback::Hold { limit: 1.0 };
        let options = |snapshot| RunOptions { fallback: hold, snapshot, ..RunOptions::default() };
        let mut whole = Stateless { frames: vec![] };
        let want = run(&mut World::new(s.clone()), &mut whole, &options(Some(plan.clone()))).unwrap();

        // The latest snapshot is of step 12; take the one of step 8 by running to 11.
        let mut cut = s.clone();
        cut.duration = 11.0 * s.step;
        run(&mut World::new(cut), &mut Stateless { frames: vec![] }, &options(Some(plan))).unwrap();
        let snap = crate::snapshot::Snapshot::load(dir.path(), "r").unwrap();
        assert_eq!((snap.world.step, snap.epoch), (8, 7));
        let mut world = World::restore(s.clone(), snap.world).unwrap();
        let mut resumed = Stateless { frames: vec![] };
        let got = run_from(&mut world, &mut resumed, &options(None), snap.progress.resuming(8)).unwrap();

        assert_eq!(got.fingerprint, want.fingerprint);
        assert_eq!((got.steps, got.fallback_steps), (want.steps, want.fallback_steps));
        assert_eq!(got.outages, want.outages, "the outage open at the snapshot goes on");
        assert_eq!(got.dropped, want.dropped);
        assert_eq!(got.unmonitored_frames, want.unmonitored_frames, "frames nobody received before the restart count too");
        assert_eq!(got.resumed_from, vec![8]);
        assert!(resumed.frames.iter().all(|f| f.header.incarnation == 1), "frames of a resumed world say so");
        let mut again = resumed.frames.clone();
        again.iter_mut().for_each(|f| f.header.incarnation = 0);
        assert_eq!(again[..], whole.frames[8..], "the same frames from step 8 on (hold inputs included)");
    }

    #[test]
    fn a_saved_loop_state_must_fit_its_run() {
        let state = |last_valid, resumed_from| LoopState { last_valid, resumed_from, ..LoopState::default() };
        assert_eq!(state(vec![Some((0.5, 0.1, 90)), None], vec![40]).check(2, 100), Ok(()));
        let err = |s: LoopState| s.check(2, 100).unwrap_err();
        assert!(err(state(vec![None; 3], vec![])).contains("3 robots"));
        assert!(err(state(vec![None, Some((f64::NAN, 0.0, 5))], vec![])).contains("robot 2's last valid inputs"));
        assert!(err(state(vec![Some((0.1, 0.0, 101))], vec![])).contains("after step 100"));
        assert!(err(state(vec![], vec![150])).contains("resumed from step 150"));
    }
}
