//! `enclose-world`: owns ground truth and runs the lockstep loop, distributed over
//! iceoryx2 or with agents and monitor in-process.

use anyhow::Context;
use clap::Parser;
use enclose_common::ipc;
use enclose_common::msg::world_to_agent::RunAnnouncement;
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_common::scenario::{paper_section4, ring_scenario, Scenario, ScenarioError};
use enclose_monitor::{Monitor, OutputRates};
use enclose_world::inprocess::InProcessLink;
use enclose_world::lockstep;
use enclose_world::transport::{IpcLink, Timeouts};
use enclose_world::lockstep::LoopState;
use enclose_world::snapshot::{self, Snapshot, SnapshotError};
use enclose_world::World;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// The world of an enclose run: integrates (1), moves target and obstacles, senses for
/// every robot and waits in lockstep for their commands.
#[derive(Debug, Parser)]
#[command(name = "enclose-world", version)]
struct Args {
    /// Scenario TOML file (default: the paper's Section IV).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Without --scenario: generate a ring scenario for N robots from the paper's parameters.
    #[arg(long, short = 'n')]
    robots: Option<usize>,
    /// Override the scenario's duration (simulated seconds).
    #[arg(long)]
    duration: Option<f64>,
    /// Print the default scenario (Section IV) as TOML and exit.
    #[arg(long)]
    print_default_scenario: bool,
    /// Print the scenario that would run (after -n and --duration) as TOML and exit.
    #[arg(long)]
    print_scenario: bool,
    /// Run name: isolates this run's services from any other run on the machine.
    #[arg(long, default_value = "enclose")]
    run: String,
    /// Run directory (logs; in-process mode also writes the monitor's outputs there).
    #[arg(long, default_value = "runs/latest")]
    run_dir: PathBuf,
    /// Run world, agents and monitor in this one process (no IPC).
    #[arg(long)]
    in_process: bool,
    /// Seconds to wait for every agent and the monitor to connect.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    connect_timeout: f64,
    /// Seconds to wait for the commands of one step before stopping missing robots.
    #[arg(long, default_value_t = 1.0, value_parser = enclose_common::cli::seconds)]
    command_timeout: f64,
    /// Seconds to wait for a lagging monitor before giving up.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    monitor_timeout: f64,
    /// Log the timing events of every N-th step (0: none).
    #[arg(long, default_value_t = 10_000)]
    trace_every: u64,
    /// Print progress to stderr while running.
    #[arg(long)]
    progress: bool,
    /// Safe fallback for a robot without a valid command: "stop", or "hold" (keep its
    /// last valid inputs for at most --hold-limit simulated seconds, then stop).
    #[arg(long, default_value = "stop", value_parser = ["stop", "hold"])]
    fallback: String,
    /// Longest hold of the last inputs under --fallback hold (simulated seconds).
    #[arg(long, default_value_t = 5.0, value_parser = enclose_common::cli::seconds)]
    hold_limit: f64,
    /// Simulated seconds between snapshots in the run directory (world-snapshot.bin),
    /// from which a restarted world resumes with --resume.
    #[arg(long, default_value_t = 1.0, value_parser = enclose_common::cli::seconds)]
    snapshot_every: f64,
    /// Resume the run from the latest snapshot in --run-dir (after the world of the run
    /// was killed): agents and monitor still running carry on with it.
    #[arg(long, conflicts_with = "in_process")]
    resume: bool,
}

/// A scenario larger than the distributed mode's iceoryx2 limits: bad input (status 2).
#[derive(Debug, thiserror::Error)]
#[error("{0} robots: a distributed run supports at most {max} (the iceoryx2 limits of common::ipc are sized for it); run it with --in-process", max = ipc::MAX_IPC_ROBOTS)]
struct TooManyForIpc(usize);

fn main() -> ExitCode {
    let args = Args::parse();
    let scenario = match load_scenario(&args) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("enclose-world: {e}");
            return ExitCode::from(2);
        }
    };
    // The scenario that would run must fit the mode it would run in.
    if !args.in_process && !args.print_default_scenario && scenario.robot_count() > ipc::MAX_IPC_ROBOTS {
        eprintln!("enclose-world: {}", TooManyForIpc(scenario.robot_count()));
        return ExitCode::from(2);
    }
    if args.print_default_scenario || args.print_scenario {
        let s = if args.print_default_scenario { paper_section4() } else { scenario };
        print!("{}", s.to_toml());
        return ExitCode::SUCCESS;
    }
    match run(&args, scenario) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            eprintln!("enclose-world: error: {e:#}");
            // A snapshot that cannot be resumed is bad input, like a bad scenario.
            if e.downcast_ref::<SnapshotError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Whether the command line chose a scenario (otherwise a resume takes the snapshot's).
fn scenario_given(args: &Args) -> bool {
    args.scenario.is_some() || args.robots.is_some() || args.duration.is_some()
}

/// The world, epoch and loop state to resume run `args.run` from its snapshot.
fn resume(args: &Args, given: Scenario) -> anyhow::Result<(World, u64, LoopState)> {
    let snap = Snapshot::load(&args.run_dir, &args.run)?;
    let path = snapshot::path(&args.run_dir);
    let scenario = Scenario::from_toml_str(&snap.scenario_toml, &path.display().to_string())?;
    if scenario_given(args) && given.to_toml() != snap.scenario_toml {
        return Err(SnapshotError::OtherScenario { path }.into());
    }
    let step = snap.world.step;
    let n = scenario.robot_count();
    snap.progress.check(n, step).map_err(|reason| SnapshotError::Inconsistent { path: path.clone(), reason })?;
    let world = World::restore(scenario, snap.world).map_err(|reason| SnapshotError::Inconsistent { path, reason })?;
    tracing::warn!(step, time = world.time(), "world resumed from its snapshot");
    Ok((world, snap.epoch, snap.progress.resuming(step)))
}

/// The scenario to run: from --scenario, or generated for -n, or Section IV; with
/// --duration applied and validated again.
fn load_scenario(args: &Args) -> Result<Scenario, ScenarioError> {
    let (mut s, origin) = match (&args.scenario, args.robots) {
        (Some(path), _) => (Scenario::load(path)?, path.display().to_string()),
        (None, Some(n)) => (ring_scenario(n), format!("generated ring scenario for -n {n}")),
        (None, None) => (paper_section4(), "built-in Section IV scenario".to_string()),
    };
    if let Some(d) = args.duration {
        s.duration = d;
    }
    s.validate().map_err(|violations| ScenarioError::Invalid { path: origin, violations })?;
    Ok(s)
}

fn options(mode: &str, args: &Args) -> lockstep::RunOptions {
    lockstep::RunOptions {
        mode: mode.to_string(),
        trace_every: args.trace_every,
        progress: args.progress,
        status_file: Some(args.run_dir.join("status")),
        fallback: if args.fallback == "hold" {
            lockstep::Fallback::Hold { limit: args.hold_limit }
        } else {
            lockstep::Fallback::Stop
        },
        snapshot: None,
    }
}

/// Snapshots every --snapshot-every simulated seconds (none for 0).
fn snapshot_plan(args: &Args, dt: f64, epoch: u64) -> Option<lockstep::SnapshotPlan> {
    (args.snapshot_every > 0.0).then(|| lockstep::SnapshotPlan {
        dir: args.run_dir.clone(),
        every: ((args.snapshot_every / dt).round() as u64).max(1),
        run: args.run.clone(),
        epoch,
    })
}

fn run(args: &Args, scenario: Scenario) -> anyhow::Result<()> {
    if !(args.snapshot_every.is_finite() && args.snapshot_every >= 0.0) {
        anyhow::bail!("--snapshot-every must be a finite number of simulated seconds >= 0 (0: none), got {}", args.snapshot_every);
    }
    ipc::check_run_name(&args.run)?;
    std::fs::create_dir_all(&args.run_dir).with_context(|| format!("creating {}", args.run_dir.display()))?;
    let _guard = enclose_common::logging::init(&args.run_dir, "world")
        .with_context(|| format!("creating the log file in {}", args.run_dir.display()))?;
    tracing::info!(run = %args.run, in_process = args.in_process, resume = args.resume, "world starting");
    let (mut world, epoch, state) = if args.resume {
        resume(args, scenario)?
    } else {
        // A snapshot left by an earlier run in this directory must not be resumed as ours.
        let stale = snapshot::path(&args.run_dir);
        match std::fs::remove_file(&stale) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e).with_context(|| format!("removing {}", stale.display())),
            _ => {}
        }
        let epoch = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        (World::new(scenario), epoch, LoopState::default())
    };
    let scenario = world.scenario().clone();
    let n = scenario.robot_count();
    tracing::info!(n, steps = scenario.step_count(), from_step = world.step(), "scenario");
    let toml_path = args.run_dir.join("scenario.toml");
    std::fs::write(&toml_path, scenario.to_toml()).with_context(|| format!("writing {}", toml_path.display()))?;
    if args.in_process {
        ipc::install_signal_handling();
        let run_id = format!("{}#{epoch}", args.run);
        let monitor = Monitor::create(&args.run_dir, &scenario, OutputRates::default(), &run_id)?;
        let mut link = InProcessLink::new(&scenario, monitor);
        let report = lockstep::run(&mut world, &mut link, &options("in-process", args))?;
        tracing::info!(wall_seconds = report.wall_seconds, fingerprint = %report.fingerprint, "run finished");
        return Ok(());
    }
    ipc::quiet_iceoryx_logs();
    ipc::install_signal_handling();
    let node = ipc::node(&args.run, "world").context("creating the iceoryx2 node")?;
    let timeouts = Timeouts {
        connect: Duration::from_secs_f64(args.connect_timeout),
        command: Duration::from_secs_f64(args.command_timeout),
        monitor: Duration::from_secs_f64(args.monitor_timeout),
    };
    let plan = snapshot_plan(args, scenario.step, epoch);
    let announcement = RunAnnouncement {
        version: PROTOCOL_VERSION,
        run: args.run.clone(),
        epoch,
        snapshot_every: plan.as_ref().map_or(0, |p| p.every),
        scenario_toml: scenario.to_toml(),
    };
    let mut link = IpcLink::create(node, &args.run, &announcement, n, timeouts)?;
    if args.resume {
        link.adopt_peers(world.step());
    } else if link.wait_for_peers()? == lockstep::Flow::Stop {
        return Ok(());
    }
    let options = lockstep::RunOptions { snapshot: plan, ..options("distributed", args) };
    let report = lockstep::run_from(&mut world, &mut link, &options, state)?;
    tracing::info!(wall_seconds = report.wall_seconds, fingerprint = %report.fingerprint, "run finished");
    Ok(())
}
