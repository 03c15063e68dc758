//! `enclose-bridge`: carries a run's agent-facing services between this host's iceoryx2
//! bus and Zenoh (one bridge per host).

use anyhow::Context;
use clap::{Parser, ValueEnum};
use enclose_bridge::secure::{self, Acl, Credentials, Peer};
use enclose_bridge::{Options, Side};
use enclose_common::RobotId;
use std::path::PathBuf;
use std::process::ExitCode;

/// Joins this host's part of a run to the other hosts over Zenoh: on the world's host
/// (--side world) it stands in for the agents that run elsewhere; on a host of agents
/// (--side agents --host NAME) it stands in for the world. Only briefs, readings, the
/// run's end, commands and which agents are alive cross; never ground truth.
#[derive(Debug, Parser)]
#[command(name = "enclose-bridge", version, allow_negative_numbers = true)]
struct Args {
    /// Name of the run (the world's --run).
    #[arg(long)]
    run: String,
    /// Which host this is: world (the world's host) or agents (a host of agents).
    #[arg(long, value_enum)]
    side: SideFlag,
    /// On a host of agents: its name (what the world's host logs it as).
    #[arg(long)]
    host: Option<String>,
    /// The robots whose agents run on a host of agents (on the world's host: those of
    /// every other host), as 1,2,5 or 3-5.
    #[arg(long, value_name = "LIST")]
    robots: String,
    /// Zenoh's configuration (JSON5): mode, listen and connect endpoints, scouting.
    /// config/zenoh/ has one for each side.
    #[arg(long, value_name = "FILE")]
    zenoh_config: PathBuf,
    /// On a host of agents: seconds without a word from the world's host (its bridge
    /// sends each robot's brief every 0.5 s) before giving up.
    #[arg(long, default_value_t = 30.0, value_parser = enclose_common::cli::seconds)]
    world_timeout: f64,
    /// Run directory, for the log file logs/bridge-<host>.jsonl.
    #[arg(long, default_value = ".")]
    run_dir: PathBuf,
    /// This host's credentials: a directory with the run's certificate authority ca.pem
    /// and this host's NAME.pem and NAME.key (NAME: world, or the --host), as
    /// `enclose-launch --make-credentials` makes them. Every endpoint then runs over mutual
    /// TLS over QUIC (tcp/ endpoints become quic/), and each host may publish only its own
    /// robots' commands and its heartbeat.
    /// Without it the links are neither authenticated nor encrypted.
    #[arg(long, value_name = "DIR")]
    credentials: Option<PathBuf>,
    /// On the world's host, with --credentials: a host of agents and its robots, as
    /// NAME=4,5 (one --peer per host).
    #[arg(long, value_name = "NAME=LIST")]
    peer: Vec<String>,
}

/// `--side`: which host this is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SideFlag {
    /// The world's host.
    World,
    /// A host of agents (with --host NAME).
    Agents,
}

fn robot_list(s: &str) -> Result<Vec<RobotId>, String> {
    let bad = || format!("--robots must list robot numbers from 1, such as 4,5 or 3-5; got '{s}'");
    let mut out = Vec::new();
    for part in s.split(',') {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        let (a, b): (usize, usize) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
        if a == 0 || a > b {
            return Err(bad());
        }
        if b > enclose_bus::MAX_IPC_ROBOTS {
            return Err(format!("--robots: robot {b} is beyond the {} robots a run supports", enclose_bus::MAX_IPC_ROBOTS));
        }
        out.extend((a..=b).filter_map(|r| u32::try_from(r).ok().and_then(RobotId::new)));
    }
    Ok(out)
}

fn main() -> ExitCode {
    let args = Args::parse();
    // Bad input: exit 2, as every binary of the project.
    let (robots, side, peers) = match settings(&args).and_then(|(r, s)| Ok((peers(&args, &r, &s)?, r, s))) {
        Ok((p, r, s)) => (r, s, p),
        Err(e) => {
            enclose_common::errln!("enclose-bridge: error: {e}");
            return ExitCode::from(2);
        }
    };
    match run(&args, robots, side, peers) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            enclose_common::errln!("enclose-bridge: error: {}", enclose_common::cli::describe(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

/// `--peer NAME=LIST`.
fn peer(s: &str) -> Result<Peer, String> {
    let (name, list) = s.split_once('=').ok_or_else(|| format!("--peer {s:?}: give a host of agents and its robots, as b=4,5"))?;
    enclose_bus::check_host_name(name).map_err(|e| format!("--peer {s:?}: {e}"))?;
    Ok(Peer { name: name.to_string(), robots: robot_list(list).map_err(|e| format!("--peer {s:?}: {e}"))? })
}

/// The robots and the side the flags name, or what is wrong with them.
fn settings(args: &Args) -> Result<(Vec<RobotId>, Side), String> {
    enclose_bus::check_run_name(&args.run).map_err(|e| e.to_string())?;
    enclose_common::logging::wall_clock_offset()?;
    let mut robots = robot_list(&args.robots)?;
    robots.sort_unstable();
    robots.dedup();
    let side = match (args.side, &args.host) {
        (SideFlag::World, None) => Side::World,
        (SideFlag::World, Some(_)) => return Err("--host names a host of agents: drop it with --side world".into()),
        (SideFlag::Agents, Some(h)) => {
            enclose_bus::check_host_name(h).map_err(|e| format!("--host: {e}"))?;
            Side::Agents { host: h.clone() }
        }
        (SideFlag::Agents, None) => return Err("--side agents needs --host NAME".into()),
    };
    match (&side, args.peer.is_empty(), args.credentials.is_some()) {
        (Side::Agents { .. }, false, _) => return Err("--peer names the hosts of agents for the world's host: drop it with --side agents".into()),
        (Side::World, true, true) => return Err("--credentials on the world's host needs a --peer NAME=LIST for every host of agents".into()),
        _ => {}
    }
    Ok((robots, side))
}

/// The hosts of agents this bridge talks to: on the world's host its --peer entries (each
/// robot carried by one of them), on a host of agents itself.
fn peers(args: &Args, robots: &[RobotId], side: &Side) -> Result<Vec<Peer>, String> {
    let peers = match side {
        Side::World => args.peer.iter().map(|p| peer(p)).collect::<Result<Vec<_>, _>>()?,
        Side::Agents { host } => vec![Peer { name: host.clone(), robots: robots.to_vec() }],
    };
    if let Some(twice) = peers.iter().enumerate().find_map(|(i, p)| peers[..i].iter().any(|q| q.name == p.name).then_some(&p.name)) {
        return Err(format!("--peer: host {twice:?} is given twice"));
    }
    if let (Side::World, false) = (side, peers.is_empty()) {
        let named: Vec<RobotId> = peers.iter().flat_map(|p| p.robots.iter().copied()).collect();
        if let Some(r) = robots.iter().find(|r| named.iter().filter(|n| n == r).count() != 1) {
            return Err(format!("--peer: robot {r} of --robots must be on exactly one host"));
        }
        if let Some(r) = named.iter().find(|n| !robots.contains(n)) {
            return Err(format!("--peer: robot {r} is not one of --robots"));
        }
    }
    Ok(peers)
}

fn run(args: &Args, robots: Vec<RobotId>, side: Side, peers: Vec<Peer>) -> anyhow::Result<()> {
    enclose_bus::ipc_domain()?;
    let log_name = match &side {
        Side::World => "bridge-world".to_string(),
        Side::Agents { host } => format!("bridge-{host}"),
    };
    let _guard = enclose_common::logging::init(&args.run_dir, &log_name).with_context(|| format!("creating the log file in {}", args.run_dir.display()))?;
    enclose_bus::quiet_iceoryx_logs();
    enclose_bus::install_signal_handling();
    let credentials = args.credentials.as_ref().map(|dir| Credentials {
        dir: dir.clone(),
        name: match &side {
            Side::World => secure::WORLD.to_string(),
            Side::Agents { host } => host.clone(),
        },
    });
    let acl = Acl { run: &args.run, hosts: &peers, world: side == Side::World };
    if credentials.is_none() {
        tracing::warn!("no --credentials: the links to the other hosts are neither authenticated nor encrypted");
    }
    let session = enclose_bridge::open_session(&args.zenoh_config, credentials.as_ref().map(|c| (c, &acl)))?;
    let peers = if side == Side::World { peers } else { Vec::new() };
    let options = Options { run: args.run.clone(), side, robots, world_silence: std::time::Duration::from_secs_f64(args.world_timeout), peers };
    let result = enclose_bridge::run(&options, &session);
    tracing::info!("bridge stopped");
    if options.side == Side::World {
        // (On a host of agents the bridge's own run does it, before its last words.)
        enclose_bus::clean_up_if_orphaned(&args.run);
    }
    leave_dropped(&enclose_bridge::dropped_file(&args.run_dir, &log_name));
    let clocks = enclose_bridge::host_clocks();
    if !clocks.is_empty() {
        leave(&enclose_bridge::clocks_file(&args.run_dir, &log_name), "the hosts' clocks", &clocks);
    }
    result
}

/// Leaves what this bridge dropped over the run in `path`, for the launcher's summary
/// (its log has the first message of each kind).
fn leave_dropped(path: &std::path::Path) {
    leave(path, "what it dropped", &enclose_bridge::dropped_messages());
}

/// Leaves `what` in `path` as JSON, for the launcher's summary; an error is logged, not
/// fatal.
fn leave(path: &std::path::Path, name: &str, what: &impl serde::Serialize) {
    let text = serde_json::to_string_pretty(what).expect("a map of plain values serializes");
    let written = path.parent().map_or(Ok(()), std::fs::create_dir_all).and_then(|()| enclose_common::files::write_atomically(path, text + "\n"));
    if let Err(e) = written {
        tracing::error!("{}: {e}", path.display());
        enclose_common::errln!("enclose-bridge: {name} could not be written to {}: {e}", path.display());
    }
}
