//! `enclose-world`: owns ground truth and runs the lockstep loop over iceoryx2.

use anyhow::Context;
use clap::Parser;
use enclose_bus::TruthKey;
use enclose_truth::scenario::paper_section4;
use enclose_world::app::{self, Config, FallbackChoice, ScenarioChoice};
use enclose_world::snapshot::SnapshotError;
use enclose_world::transport::Timeouts;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// The world of an enclose run: integrates (1), moves target and obstacles, senses for
/// every robot and waits in lockstep for their commands. The ground-truth topics are
/// named by the secret in ENCLOSE_TRUTH_KEY, which the monitor must be given too.
#[derive(Debug, Parser)]
#[command(name = "enclose-world", version, allow_negative_numbers = true)]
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
    /// Override the scenario's control period (seconds, a whole multiple of its step).
    #[arg(long, value_name = "SECONDS", value_parser = enclose_common::cli::seconds)]
    control_period: Option<f64>,
    /// Override the scenario's control law: paper or sampled.
    #[arg(long, value_parser = enclose_world::app::parse_law)]
    law: Option<enclose_common::brief::Law>,
    /// Print the default scenario (Section IV) as TOML and exit.
    #[arg(long)]
    print_default_scenario: bool,
    /// Print the scenario that would run (after -n and --duration) as TOML and exit.
    #[arg(long)]
    print_scenario: bool,
    /// Run name: isolates this run's services from any other run on the machine.
    #[arg(long, default_value = "enclose")]
    run: String,
    /// Run directory (logs, status, snapshot, scenario.toml).
    #[arg(long, default_value = "runs/latest")]
    run_dir: PathBuf,
    /// Seconds to wait for every agent and the monitor to connect.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    connect_timeout: f64,
    /// Seconds to wait for the commands of one step before stopping missing robots, as a
    /// robot's control deadline would. By default there is none: a lockstep run is a
    /// simulation, and the world waits for every agent whose process lives (a dead one is
    /// noticed within milliseconds), so that a slow or busy machine gives the same run.
    #[arg(long, value_parser = enclose_common::cli::seconds)]
    command_timeout: Option<f64>,
    /// Without --command-timeout: seconds a live agent may take over one step before the
    /// world takes it for hung (outage "agent_hung"), stops its robot and no longer waits
    /// for it until it answers again. Keep it below the agents' and the monitor's
    /// --world-timeout, which give up on a silent world.
    #[arg(long, default_value_t = 10.0, value_parser = enclose_common::cli::seconds)]
    hung_timeout: f64,
    /// Seconds to wait for a lagging monitor before giving up.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    monitor_timeout: f64,
    /// Log the timing events of every N-th step (0: none).
    #[arg(long, default_value_t = 10_000)]
    trace_every: u64,
    /// Print progress to stderr while running.
    #[arg(long)]
    progress: bool,
    /// Do not time every step (by default the hops of every step go into
    /// timing/world.hlog of the run directory; see enclose-monitor --latency).
    #[arg(long)]
    no_timing: bool,
    /// Safe fallback for a robot without a valid command: "stop", or "hold" (keep its
    /// last valid inputs for at most --hold-limit simulated seconds, then stop).
    #[arg(long, value_enum, default_value_t = FallbackChoice::Stop)]
    fallback: FallbackChoice,
    /// Longest hold of the last inputs under --fallback hold (simulated seconds).
    #[arg(long, default_value_t = 5.0, value_parser = enclose_common::cli::seconds)]
    hold_limit: f64,
    /// Simulated seconds between snapshots in the run directory (world-snapshot.bin),
    /// from which a restarted world resumes with --resume.
    #[arg(long, default_value_t = 1.0, value_parser = enclose_common::cli::seconds)]
    snapshot_every: f64,
    /// Resume the run from the latest snapshot in --run-dir (after the world of the run
    /// was killed): agents and monitor still running carry on with it.
    #[arg(long)]
    resume: bool,
    /// How the run keeps time: lockstep (the world waits for every command), or
    /// realtime[,speed=X][,answer=timer|reading] (against the wall clock at X times real
    /// time; agents on their own timers, or answering each reading as it arrives).
    #[arg(long, default_value = "lockstep", value_parser = enclose_common::clock::Clock::parse)]
    clock: enclose_common::clock::Clock,
    /// Link faults on the reading and command paths: delay=MS[,jitter=MS][,loss=P][,robot=I][,seed=N]
    /// (simulated ms; seeded, the same run again in lockstep).
    #[arg(long, value_name = "SPEC", value_parser = enclose_truth::link::LinkSpec::parse)]
    link: Option<enclose_truth::link::LinkSpec>,
    /// Lockstep: run at most X simulated seconds per wall second (1: real time), so that a
    /// live viewer can watch; the run is the same, only slower.
    #[arg(long, value_name = "X", value_parser = enclose_common::cli::pace)]
    pace: Option<f64>,
    /// Hold the launcher's fault schedule at exact steps: read its plan of gates on stdin,
    /// answer on stdout (enclose-launch passes this; see enclose_world::gate).
    #[arg(long)]
    gated: bool,
}

impl Args {
    fn config(&self) -> Config {
        Config {
            run: self.run.clone(),
            run_dir: self.run_dir.clone(),
            scenario: ScenarioChoice {
                file: self.scenario.clone(),
                robots: self.robots,
                duration: self.duration,
                control_period: self.control_period,
                law: self.law,
                ..ScenarioChoice::default()
            },
            timeouts: Timeouts {
                connect: Duration::from_secs_f64(self.connect_timeout),
                command: self.command_timeout.map(Duration::from_secs_f64),
                hung: Duration::from_secs_f64(self.hung_timeout),
                monitor: Duration::from_secs_f64(self.monitor_timeout),
            },
            trace_every: self.trace_every,
            progress: self.progress,
            timing: !self.no_timing,
            fallback: self.fallback.fallback(self.hold_limit),
            snapshot_every: self.snapshot_every,
            resume: self.resume,
            gated: self.gated,
            clock: self.clock,
            link: self.link,
            pace: self.pace,
        }
    }
}

/// The status of a run that printed a scenario: a stdout that could not take it is the
/// machine's fault (4), as a full disk.
fn printed(written: std::io::Result<()>) -> ExitCode {
    match written {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            enclose_common::errln!("enclose-world: writing the scenario to stdout: {e}");
            ExitCode::from(4)
        }
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    if args.print_default_scenario {
        return printed(enclose_common::out!("{}", paper_section4().to_toml()));
    }
    if let Err(e) = enclose_common::logging::wall_clock_offset() {
        enclose_common::errln!("enclose-world: {e}");
        return ExitCode::from(2);
    }
    let config = args.config();
    let scenario = match app::load_scenario(&config.scenario) {
        Ok(s) => s,
        Err(e) => {
            enclose_common::errln!("enclose-world: {e}");
            return ExitCode::from(2);
        }
    };
    if args.print_scenario {
        return printed(enclose_common::out!("{}", scenario.to_toml()));
    }
    // The scenario must fit the distributed mode this process runs.
    if let Err(e) = app::check_fits_ipc(&scenario) {
        enclose_common::errln!("enclose-world: {e}");
        return ExitCode::from(2);
    }
    let key = match TruthKey::from_env() {
        Ok(k) => k,
        Err(e) => {
            enclose_common::errln!("enclose-world: {e}");
            return ExitCode::from(2);
        }
    };
    match run(&config, scenario, &key) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            enclose_common::errln!("enclose-world: error: {}", enclose_common::cli::describe(e.as_ref()));
            ExitCode::from(exit_status(&e))
        }
    }
}

/// The exit status of a failed run: 4 for the machine's faults (a snapshot or an output
/// that cannot be written: a full disk), 2 for bad input (a snapshot that cannot be
/// resumed, a scenario too large for IPC), 1 otherwise.
fn exit_status(e: &anyhow::Error) -> u8 {
    match e.downcast_ref::<SnapshotError>() {
        Some(SnapshotError::Io { .. }) => return 4,
        Some(_) => return 2,
        None => {}
    }
    if e.downcast_ref::<app::TooManyForIpc>().is_some() {
        2
    } else if e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some()) {
        4
    } else {
        1
    }
}

fn run(config: &Config, scenario: enclose_truth::scenario::Scenario, key: &TruthKey) -> anyhow::Result<()> {
    std::fs::create_dir_all(&config.run_dir).with_context(|| format!("creating {}", config.run_dir.display()))?;
    let _guard = enclose_common::logging::init(&config.run_dir, "world").with_context(|| format!("creating the log file in {}", config.run_dir.display()))?;
    let result = app::run(config, scenario, key);
    enclose_bus::clean_up_if_orphaned(&config.run);
    result
}
