//! The world's timing of every step (see [`enclose_common::timing`]): its hops, each
//! measured as a lap of one clock from the start of the step.

use enclose_common::msg::agent_to_world::Command;
use enclose_common::timing::Hops;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The world's hops, in the order of a step.
pub const NAMES: [&str; 8] = [
    // Control instants only:
    "sense",        // every robot's reading computed
    "readings_out", // readings published (in-process: the agents' answers computed)
    "round_trip",   // readings out -> every command in (or the bounded wait over)
    "command_age",  // per command: agent's publish (its wall stamp) -> world has all
    // Every step:
    "checks",    // safety saturation, fallbacks, wild-input check
    "frame_out", // ground-truth frame handed to the monitor
    "integrate", // kinematics (1) over one step
    "step",      // the whole step
];
const SENSE: usize = 0;
const READINGS_OUT: usize = 1;
const ROUND_TRIP: usize = 2;
const COMMAND_AGE: usize = 3;
const CHECKS: usize = 4;
const FRAME_OUT: usize = 5;
const INTEGRATE: usize = 6;
const STEP: usize = 7;

/// Where the world's hops are between the clock reads of a step.
#[derive(Debug, Clone, Copy)]
pub enum Hop {
    Sense,
    ReadingsOut,
    RoundTrip,
    Checks,
    FrameOut,
    Integrate,
}

impl Hop {
    fn index(self) -> usize {
        match self {
            Hop::Sense => SENSE,
            Hop::ReadingsOut => READINGS_OUT,
            Hop::RoundTrip => ROUND_TRIP,
            Hop::Checks => CHECKS,
            Hop::FrameOut => FRAME_OUT,
            Hop::Integrate => INTEGRATE,
        }
    }
}

/// How much of each step the world times.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detail {
    /// Every hop of [`NAMES`]: nine clock reads a step, for steps of tens of
    /// microseconds (the distributed run).
    Hops,
    /// The whole step only, one clock read a step: for the in-process run, whose steps
    /// take about 2 us (a clock read costs about 22 ns here).
    Steps,
}

/// The clock of the world loop: with timing off ([`StepClock::off`]) every call is a
/// no-op and reads no clock.
pub struct StepClock {
    hops: Option<Hops>,
    detail: Detail,
    step_start: Instant,
    mark: Instant,
    dir: Option<PathBuf>,
}

impl StepClock {
    /// Timing of every step at `detail`, written into `run_dir` at the end.
    pub fn new(run_dir: &Path, detail: Detail) -> Self {
        let now = Instant::now();
        let names: &[&'static str] = if detail == Detail::Hops { &NAMES } else { &NAMES[STEP..] };
        Self { hops: Some(Hops::new(names)), detail, step_start: now, mark: now, dir: Some(run_dir.to_path_buf()) }
    }

    /// No timing.
    pub fn off() -> Self {
        let now = Instant::now();
        Self { hops: None, detail: Detail::Steps, step_start: now, mark: now, dir: None }
    }

    fn detailed(&mut self) -> Option<&mut Hops> {
        self.hops.as_mut().filter(|_| self.detail == Detail::Hops)
    }

    /// Starts a step (with [`Detail::Steps`] a step starts where the last one ended).
    #[inline]
    pub fn start_step(&mut self) {
        if self.detail == Detail::Hops && self.hops.is_some() {
            self.step_start = Instant::now();
            self.mark = self.step_start;
        }
    }

    /// Ends hop `hop` now (the next hop starts now).
    #[inline]
    pub fn lap(&mut self, hop: Hop) {
        let mark = self.mark;
        if let Some(h) = self.detailed() {
            self.mark = h.lap(hop.index(), mark);
        }
    }

    /// Records, for each command stamped by its agent, the time from its publish to now.
    pub fn command_ages(&mut self, commands: &[Option<Command>]) {
        let Some(h) = self.detailed() else { return };
        let now = enclose_common::logging::wall_ns();
        for c in commands.iter().flatten().filter(|c| c.sent_ns > 0) {
            h.record(COMMAND_AGE, now.saturating_sub(c.sent_ns));
        }
    }

    /// Ends the step.
    #[inline]
    pub fn end_step(&mut self) {
        let (detail, start) = (self.detail, self.step_start);
        if let Some(h) = self.hops.as_mut() {
            match detail {
                Detail::Hops => {
                    h.lap(STEP, start);
                }
                Detail::Steps => self.step_start = h.lap(0, start),
            }
        }
    }

    /// The histograms so far (None with timing off).
    pub fn hops(&self) -> Option<&Hops> {
        self.hops.as_ref()
    }

    /// Writes the histograms as `timing/world*.hlog` of the run directory.
    pub fn write(&mut self) -> anyhow::Result<Option<PathBuf>> {
        match (&mut self.hops, &self.dir) {
            (Some(h), Some(dir)) => Ok(Some(h.write(dir, "world")?)),
            _ => Ok(None),
        }
    }
}
