//! What every world loop shares, so that the loops need not import each other: the
//! [`Link`] they run over and whether they go on ([`Flow`]), the options a run is given
//! ([`RunOptions`], [`Fallback`], [`SnapshotPlan`]), the motor watchdog, and the buffers
//! of a control instant ([`ControlIo`]). The lockstep loop (`lockstep`), its faulted
//! step (`faulted`), the real-time loop (`realtime`), their bookkeeping and the
//! transports use these; this module uses none of them. The public ones are reached as
//! `enclose_world::lockstep::…` and `enclose_world::realtime::WATCHDOG_PERIODS` (their
//! public paths, re-exported there).

use crate::gate::GateAction;
use crate::hops::{Detail, StepClock};
use crate::sim::Applied;
use enclose_common::clock::Clock;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_truth::link::LinkSpec;
use enclose_truth::world_to_monitor::{Frame, RunReport};
use std::path::PathBuf;

/// Control periods without a fresh command after which a robot gets the fallback (its
/// motor watchdog).
pub const WATCHDOG_PERIODS: u64 = 5;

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
    /// into `out` (in robot order), within the link's bounded wait: each robot's answers
    /// the reading of the step `expect` holds for it (`None`: it got no reading, nothing is
    /// waited for). Expected slots left `None` get the safe fallback. A message goes into
    /// its robot's slot as it came (the loop checks it); every other message received
    /// (a second one for a robot, one for no robot of the run) goes into `extra`, which
    /// the loop refuses and counts.
    fn collect_commands(&mut self, step: u64, expect: &[Option<u64>], out: &mut [Option<Command>], extra: &mut Vec<Command>) -> anyhow::Result<Flow>;
    /// Why robot `robot` sent no command in the last collection: "timeout", or
    /// "agent_absent" when the link knows its agent is gone.
    fn missing_reason(&self, _robot: enclose_common::RobotId) -> &'static str {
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

/// Where and how often the lockstep loop (`lockstep::run`) writes its snapshot.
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

impl Fallback {
    /// What a robot without a valid command gets at `step`, given its last valid inputs
    /// `(v, omega, step they came in)`, in a run of time step `dt`: those inputs while
    /// the hold lasts, else a stop.
    pub(crate) fn applied(self, last_valid: Option<(f64, f64, u64)>, step: u64, dt: f64) -> Applied {
        match (self, last_valid) {
            (Fallback::Hold { limit }, Some((v, omega, at))) if step.saturating_sub(at) <= (limit / dt).round() as u64 => Applied::Hold { v, omega },
            _ => Applied::Stop,
        }
    }
}

/// How a run (`lockstep::run`) reports on itself.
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
    /// Lockstep, or real time (the `realtime` loop).
    pub clock: Clock,
    /// Link faults on the reading and command paths (none: a perfect link).
    pub link: Option<LinkSpec>,
    /// Lockstep held to at most this many simulated seconds per wall second (none: as
    /// fast as the processes go), so that a viewer can watch; the run is the same.
    pub pace: Option<f64>,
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
            pace: None,
        }
    }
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
