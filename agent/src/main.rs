//! `enclose-agent --robot I --run NAME`: one robot's agent process.

use anyhow::Context;
use clap::Parser;
use enclose_agent::transport::{self, AgentOptions, AgentTimeouts, Ending};
use enclose_bus as ipc;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Runs one robot's observer (25) and control law (26)/(27) against a running world.
#[derive(Debug, Parser)]
#[command(name = "enclose-agent", version, allow_negative_numbers = true)]
struct Args {
    /// Robot number, 1..=n as in the paper.
    #[arg(long)]
    robot: enclose_common::RobotId,
    /// Name of the run to join (the world's --run).
    #[arg(long)]
    run: String,
    /// Run directory, for the log file logs/agent-<I>.jsonl.
    #[arg(long, default_value = ".")]
    run_dir: PathBuf,
    /// Seconds to look for the run before giving up.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    connect_timeout: f64,
    /// Seconds to wait for a lost world (killed, restarting from its snapshot) to come
    /// back before giving up on the run.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    world_timeout: f64,
    /// Log the timing events of every N-th step (0: none).
    #[arg(long, default_value_t = 10_000)]
    trace_every: u64,
    /// Do not time every answer (by default its hops go into timing/agent-<I>.hlog of
    /// the run directory).
    #[arg(long)]
    no_timing: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    // Bad input: exit 2, as every binary of the project.
    if let Err(e) = check(&args) {
        enclose_common::errln!("enclose-agent (robot {}): error: {e}", args.robot);
        return ExitCode::from(2);
    }
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            enclose_common::errln!("enclose-agent (robot {}): error: {}", args.robot, enclose_common::cli::describe(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

/// What is wrong with the flags, if anything.
fn check(args: &Args) -> Result<(), String> {
    ipc::check_run_name(&args.run).map_err(|e| e.to_string())?;
    enclose_common::logging::wall_clock_offset()?;
    Ok(())
}

fn run(args: &Args) -> anyhow::Result<()> {
    ipc::ipc_domain()?;
    let _claim = transport::claim_robot(&args.run, args.robot)?;
    let _guard = enclose_common::logging::init(&args.run_dir, &format!("agent-{}", args.robot))
        .with_context(|| format!("creating the log file in {}", args.run_dir.display()))?;
    ipc::quiet_iceoryx_logs();
    ipc::install_signal_handling();
    let node = ipc::node(&args.run, &format!("agent-{}", args.robot)).context("creating the iceoryx2 node")?;
    let timeouts = AgentTimeouts { connect: Duration::from_secs_f64(args.connect_timeout), world_silence: Duration::from_secs_f64(args.world_timeout) };
    let options = AgentOptions { timeouts, trace_every: args.trace_every, timing: (!args.no_timing).then(|| args.run_dir.clone()) };
    let ending = transport::run(&node, &args.run, args.robot, &options);
    drop(node);
    // On a host of agents no launcher cleans up: the run's last process there does (on
    // the world's host the world usually outlives its agents, and this does nothing).
    ipc::clean_up_if_last(&args.run);
    match ending? {
        Ending::RunEnded => tracing::info!("run ended"),
        Ending::Terminated => tracing::info!("terminated by signal"),
    }
    Ok(())
}
