//! The world process as a library: which scenario it runs, how it starts (afresh or from
//! its snapshot), and the distributed run over iceoryx2. `main.rs` only parses flags.

use crate::gate::Gatekeeper;
use crate::hops::Detail;
use crate::lockstep::{self, Fallback, Flow, LoopState, RunOptions, SnapshotPlan};
use crate::snapshot::{self, Snapshot, SnapshotError};
use crate::transport::{IpcLink, Timeouts};
use crate::World;
use anyhow::Context;
use enclose_bus::{self as ipc, TruthKey};
use enclose_common::brief::{Law, RobotBrief};
use enclose_common::clock::Clock;
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_truth::link::LinkSpec;
use enclose_truth::scenario::{paper_section4, ring_scenario, set, Override, Scenario, ScenarioError};
use enclose_truth::world_to_monitor::RunAnnouncement;
use std::path::PathBuf;

/// Where the scenario comes from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScenarioChoice {
    /// A scenario TOML file.
    pub file: Option<PathBuf>,
    /// Without a file: a generated ring of this many robots.
    pub robots: Option<usize>,
    /// Overrides the scenario's duration (simulated seconds).
    pub duration: Option<f64>,
    /// Overrides the scenario's control period (seconds, a whole multiple of its step).
    pub control_period: Option<f64>,
    /// Overrides the scenario's control law (`[gains] law`).
    pub law: Option<Law>,
    /// Overrides `[safety] speed_bound` (m/s) and `[safety] max_age` (s).
    pub speed_bound: Option<f64>,
    pub max_age: Option<f64>,
    /// `--set KEY=VALUE` overrides of any field, applied in order after the others.
    pub set: Vec<Override>,
}

/// `--fallback` of the world and the launcher: what the world applies to a robot without
/// a valid command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FallbackChoice {
    /// Stop the robot.
    Stop,
    /// Hold its last valid inputs for at most the hold limit, then stop.
    Hold,
}

impl FallbackChoice {
    /// The fallback of the lockstep loop; `hold_limit`: the longest hold (simulated seconds).
    pub fn fallback(self, hold_limit: f64) -> Fallback {
        match self {
            FallbackChoice::Stop => Fallback::Stop,
            FallbackChoice::Hold => Fallback::Hold { limit: hold_limit },
        }
    }
}

impl std::fmt::Display for FallbackChoice {
    /// The flag's spelling: `stop` or `hold`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use clap::ValueEnum;
        self.to_possible_value().map_or(Ok(()), |v| f.write_str(v.get_name()))
    }
}

/// The law a command line names: "paper" or "sampled".
pub fn parse_law(s: &str) -> Result<Law, String> {
    match s {
        "paper" => Ok(Law::Paper),
        "sampled" => Ok(Law::Sampled),
        _ => Err(format!("{s:?} is no control law: \"paper\" (26)/(27) as printed, or \"sampled\" (the sampled-data law)")),
    }
}

impl ScenarioChoice {
    /// Whether anything was chosen (otherwise a resume takes the snapshot's scenario).
    pub fn given(&self) -> bool {
        self.file.is_some()
            || self.robots.is_some()
            || self.duration.is_some()
            || self.control_period.is_some()
            || self.law.is_some()
            || self.speed_bound.is_some()
            || self.max_age.is_some()
            || !self.set.is_empty()
    }
}

/// The scenario to run: from the file, or generated for `robots`, or Section IV; with the
/// duration and the other overrides applied, then every `--set`, and validated again.
pub fn load_scenario(choice: &ScenarioChoice) -> Result<Scenario, ScenarioError> {
    let (mut s, origin) = match (&choice.file, choice.robots) {
        // (Validated below, as overridden: a file may need its overrides to be valid.)
        (Some(path), _) => (Scenario::read(path)?, path.display().to_string()),
        (None, Some(n)) => (ring_scenario(n), format!("generated ring scenario for -n {n}")),
        (None, None) => (paper_section4(), "built-in Section IV scenario".to_string()),
    };
    if let Some(d) = choice.duration {
        s.duration = d;
    }
    if let Some(cp) = choice.control_period {
        s.control_period = Some(cp);
    }
    if let Some(law) = choice.law {
        s.gains.law = law;
    }
    if let Some(v) = choice.speed_bound {
        s.safety.speed_bound = v;
    }
    if let Some(a) = choice.max_age {
        s.safety.max_age = a;
    }
    let s = set::apply_all(s, &choice.set)?;
    let origin = match choice.set.iter().map(Override::to_string).collect::<Vec<_>>() {
        sets if sets.is_empty() => origin,
        sets => format!("{origin} with {}", sets.join(" ")),
    };
    s.validate().map_err(|violations| ScenarioError::Invalid { path: origin, violations })?;
    Ok(s)
}

/// A scenario the distributed mode cannot carry here: bad input (status 2).
#[derive(Debug, thiserror::Error)]
pub enum TooManyForIpc {
    #[error("{0} robots: a distributed run supports at most {max} (the iceoryx2 limits of enclose-bus are sized for it); run it in-process (enclose-launch --in-process)", max = ipc::MAX_IPC_ROBOTS)]
    Robots(usize),
    #[error("{0}")]
    OpenFiles(String),
}

/// Refuses a scenario the distributed mode cannot carry: more robots than its iceoryx2
/// limits, or more open files than this process may have (after raising its soft limit
/// to the hard one, which the processes it starts inherit).
pub fn check_fits_ipc(s: &Scenario) -> Result<(), TooManyForIpc> {
    if s.robot_count() > ipc::MAX_IPC_ROBOTS {
        return Err(TooManyForIpc::Robots(s.robot_count()));
    }
    ipc::make_room_for_files(s.robot_count()).map_err(TooManyForIpc::OpenFiles)
}

/// Everything a world process is told on its command line.
#[derive(Debug, Clone)]
pub struct Config {
    pub run: String,
    pub run_dir: PathBuf,
    pub scenario: ScenarioChoice,
    pub timeouts: Timeouts,
    /// Log the timing events of every N-th step (0: none).
    pub trace_every: u64,
    pub progress: bool,
    /// Time every step into `timing/world.hlog` of the run directory.
    pub timing: bool,
    pub fallback: Fallback,
    /// Simulated seconds between snapshots (0: none).
    pub snapshot_every: f64,
    /// Go on from the run directory's snapshot.
    pub resume: bool,
    /// Hold the launcher's gates (its fault schedule) at their exact steps, reading the
    /// plan on stdin and answering on stdout ([`crate::gate`]).
    pub gated: bool,
    /// Lockstep or real time.
    pub clock: Clock,
    /// Link faults on the reading and command paths.
    pub link: Option<LinkSpec>,
    /// Lockstep at most this many simulated seconds per wall second.
    pub pace: Option<f64>,
}

/// How long a gated world waits for its launcher's plan or release.
const GATE_PATIENCE: std::time::Duration = std::time::Duration::from_secs(60);

/// The options of the lockstep loop for this process.
fn options(c: &Config) -> RunOptions {
    RunOptions {
        mode: "distributed".to_string(),
        trace_every: c.trace_every,
        progress: c.progress,
        status_file: Some(c.run_dir.join("status")),
        fallback: c.fallback,
        snapshot: None,
        timing: c.timing.then(|| (c.run_dir.clone(), Detail::Hops)),
        clock: c.clock,
        link: c.link,
        pace: c.pace,
    }
}

/// Snapshots every `snapshot_every` simulated seconds (none for 0), at control instants
/// (a resumed world starts with every robot's command to collect).
fn snapshot_plan(c: &Config, s: &Scenario, epoch: u64) -> Option<SnapshotPlan> {
    let k = s.steps_per_control();
    (c.snapshot_every > 0.0).then(|| SnapshotPlan {
        dir: c.run_dir.clone(),
        every: ((c.snapshot_every / s.step).round() as u64).max(1).div_ceil(k) * k,
        run: c.run.clone(),
        epoch,
    })
}

/// The world, epoch and loop state to resume run `c.run` from its snapshot; `given` is
/// the scenario of the command line, which must be the snapshot's if one was chosen.
pub fn resume(c: &Config, given: &Scenario) -> anyhow::Result<(World, u64, LoopState)> {
    let snap = Snapshot::load(&c.run_dir, &c.run)?;
    let path = snapshot::path(&c.run_dir);
    let scenario = Scenario::from_toml_str(&snap.scenario_toml, &path.display().to_string())?;
    if c.scenario.given() && given.to_toml() != snap.scenario_toml {
        return Err(SnapshotError::OtherScenario { path }.into());
    }
    let step = snap.world.step;
    let n = scenario.robot_count();
    snap.progress.check(n, step).map_err(|reason| SnapshotError::Inconsistent { path: path.clone(), reason })?;
    let world = World::restore(scenario, snap.world).map_err(|reason| SnapshotError::Inconsistent { path, reason })?;
    tracing::warn!(step, time = world.time(), "world resumed from its snapshot");
    Ok((world, snap.epoch, snap.progress.resuming(step)))
}

/// A fresh world for `scenario` in `c.run_dir`, with its epoch.
fn fresh(c: &Config, scenario: Scenario) -> anyhow::Result<(World, u64, LoopState)> {
    // A snapshot left by an earlier run in this directory must not be resumed as ours.
    let stale = snapshot::path(&c.run_dir);
    match std::fs::remove_file(&stale) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e).with_context(|| format!("removing {}", stale.display())),
        _ => {}
    }
    let epoch = enclose_common::logging::wall_ns();
    Ok((World::new(scenario), epoch, LoopState::default()))
}

/// Runs the world of run `c.run` over iceoryx2 (logging already set up); `scenario` is
/// the command line's ([`load_scenario`]; a resume takes the snapshot's); `key` names the
/// ground-truth topics.
pub fn run(c: &Config, scenario: Scenario, key: &TruthKey) -> anyhow::Result<()> {
    if !(c.snapshot_every.is_finite() && c.snapshot_every >= 0.0) {
        anyhow::bail!("--snapshot-every must be a finite number of simulated seconds >= 0 (0: none), got {}", c.snapshot_every);
    }
    ipc::check_run_name(&c.run)?;
    ipc::ipc_domain()?;
    if c.clock != Clock::Lockstep && (c.resume || c.gated) {
        anyhow::bail!(
            "--clock {} cannot be combined with {}: a real-time world is never held or rewound",
            c.clock,
            if c.resume { "--resume" } else { "--gated" }
        );
    }
    if let Some(spec) = c.link.filter(|_| c.resume) {
        anyhow::bail!("--link {spec} cannot be combined with --resume: the messages on the link's way are not in a snapshot");
    }
    tracing::info!(run = %c.run, resume = c.resume, clock = %c.clock, "world starting");
    let (mut world, epoch, state) = if c.resume { resume(c, &scenario)? } else { fresh(c, scenario)? };
    let scenario = world.scenario().clone();
    check_fits_ipc(&scenario)?;
    if let Some(spec) = c.link {
        spec.check(scenario.robot_count()).map_err(anyhow::Error::msg)?;
    }
    tracing::info!(n = scenario.robot_count(), steps = scenario.step_count(), from_step = world.step(), "scenario");
    let toml_path = c.run_dir.join("scenario.toml");
    std::fs::write(&toml_path, scenario.to_toml()).with_context(|| format!("writing {}", toml_path.display()))?;
    ipc::quiet_iceoryx_logs();
    ipc::install_signal_handling();
    let node = ipc::node(&c.run, "world").context("creating the iceoryx2 node")?;
    // A real-time world is never rewound; the messages on a faulted link are not saved.
    let plan = if c.clock == Clock::Lockstep && c.link.is_none() { snapshot_plan(c, &scenario, epoch) } else { None };
    let announcement = RunAnnouncement {
        version: PROTOCOL_VERSION,
        run: c.run.clone(),
        epoch,
        snapshot_every: plan.as_ref().map_or(0, |p| p.every),
        scenario_toml: scenario.to_toml(),
    };
    let briefs: Vec<_> = enclose_common::RobotId::all(scenario.robot_count()).map(|id| RobotBrief { clock: c.clock, ..scenario.brief(&c.run, id) }).collect();
    let mut link = IpcLink::create(node, &c.run, key, &announcement, &briefs, c.timeouts)?;
    if c.resume {
        link.adopt_peers(world.step());
    } else if link.wait_for_peers()? == Flow::Stop {
        return Ok(());
    }
    let options = RunOptions { snapshot: plan, ..options(c) };
    let report = if c.gated {
        let mut gates = Gatekeeper::from_stdio(GATE_PATIENCE)?;
        lockstep::run_gated(&mut world, &mut link, &options, state, &mut gates)?
    } else {
        lockstep::run_from(&mut world, &mut link, &options, state)?
    };
    tracing::info!(wall_seconds = report.wall_seconds, fingerprint = %report.fingerprint, "run finished");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scenario_comes_from_the_file_the_ring_or_the_paper_and_must_fit_the_mode() {
        let paper = load_scenario(&ScenarioChoice::default()).unwrap();
        assert_eq!(paper, paper_section4());
        let ring = load_scenario(&ScenarioChoice { robots: Some(100), duration: Some(2.0), ..ScenarioChoice::default() }).unwrap();
        assert_eq!((ring.robot_count(), ring.duration), (100, 2.0));
        assert!(check_fits_ipc(&paper).is_ok());
        assert!(check_fits_ipc(&ring).is_ok(), "100 robots run distributed");
        let most = load_scenario(&ScenarioChoice { robots: Some(256), duration: Some(0.1), ..ScenarioChoice::default() }).unwrap();
        assert!(check_fits_ipc(&most).is_ok(), "as many as a scenario may have");
        let e = load_scenario(&ScenarioChoice { robots: Some(1), ..ScenarioChoice::default() }).unwrap_err().to_string();
        assert!(e.contains("-n 1") && e.contains("n >= 2"), "{e}");
        let dir = std::env::temp_dir().join(format!("enclose-app-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("s.toml");
        std::fs::write(&file, paper.to_toml()).unwrap();
        let from_file = load_scenario(&ScenarioChoice { file: Some(file.clone()), duration: Some(3.0), ..ScenarioChoice::default() }).unwrap();
        assert_eq!(from_file.duration, 3.0);
        assert!(ScenarioChoice { file: Some(file), ..ScenarioChoice::default() }.given() && !ScenarioChoice::default().given());
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn every_set_applies_after_the_other_overrides_and_before_validation() {
        let set = |args: &[&str]| args.iter().map(|a| Override::parse(a).unwrap()).collect::<Vec<_>>();
        let choice = ScenarioChoice { robots: Some(5), duration: Some(2.0), set: set(&["duration=1", "gains.law=sampled"]), ..ScenarioChoice::default() };
        assert!(choice.given());
        let s = load_scenario(&choice).unwrap();
        assert_eq!((s.duration, s.gains.law), (1.0, Law::Sampled), "--set wins over --duration");
        // Validation sees the scenario every --set made, and says where it came from.
        let e = load_scenario(&ScenarioChoice { set: set(&["step=-1"]), ..ScenarioChoice::default() }).unwrap_err().to_string();
        assert!(e.contains("Section IV scenario with --set step=-1") && e.contains("field `step`"), "{e}");
        let e = load_scenario(&ScenarioChoice { set: set(&["robots.6.radius=1"]), ..ScenarioChoice::default() }).unwrap_err().to_string();
        assert!(e.starts_with("--set robots.6.radius=1: `robots` has 5 items"), "{e}");
    }

    /// A file that only its overrides make valid (a speed bound too high for its
    /// proximity sensor, lowered by --speed-bound) is taken; the same file alone is refused,
    /// naming the file and the field.
    #[test]
    fn a_file_is_validated_as_overridden() {
        let mut s = paper_section4();
        s.safety.speed_bound = 50.0;
        s.step = 0.01;
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("fast.toml");
        std::fs::write(&file, s.to_toml()).unwrap();
        let alone = ScenarioChoice { file: Some(file.clone()), ..ScenarioChoice::default() };
        let e = load_scenario(&alone).unwrap_err().to_string();
        assert!(e.contains("fast.toml") && e.contains("safety.speed_bound"), "{e}");
        let lowered = load_scenario(&ScenarioChoice { speed_bound: Some(5.0), ..alone }).unwrap();
        assert_eq!(lowered.safety.speed_bound, 5.0);
    }
}
