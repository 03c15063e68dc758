//! `enclose-launch`: runs a swarm. The distributed run ([`supervise`]) starts the world,
//! the monitor and one agent per robot as child processes it owns, with an exact fault
//! schedule ([`chaos`]) and a restart policy; the in-process run ([`inprocess`]) runs the
//! same world loop, agent controllers and monitor in this one process. Either way the run
//! directory ends with `summary.json`, printed as one screen.

pub mod bridge_files;
pub mod chaos;
pub mod children;
pub mod cli;
pub mod credentials;
pub mod events;
pub mod hosts;
pub mod inprocess;
pub mod monitor_thread;
pub mod supervise;

use anyhow::Context;
use cli::{Args, CpuChoice};
use enclose_bus::TruthKey;
use enclose_common::clock::{Answer, Clock, REALTIME_SLACK, TIMER_PHASE};
use enclose_monitor::{Monitor, OutputRates};
use enclose_truth::link::LinkSpec;
use enclose_truth::scenario::Scenario;
use enclose_world::app::{check_fits_ipc, load_scenario, ScenarioChoice};
use enclose_world::hops::Detail;
use enclose_world::lockstep::{self, Fallback, RunOptions};
use enclose_world::World;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use supervise::{Ended, Supervisor};

/// Exit status of bad input, as every enclose binary has it.
pub const BAD_INPUT: i32 = 2;

/// Exit status after Ctrl-C or SIGTERM.
pub const INTERRUPTED: i32 = 130;

/// Exit status of a run the machine failed (an output that cannot be written: a full
/// disk), whatever its verdict.
pub const MACHINE_FAULT: i32 = 4;

/// Longest hold of a robot's last inputs under `--fallback hold` (simulated seconds), as
/// the world's default `--hold-limit`.
const HOLD_LIMIT: f64 = 5.0;

/// What a run needs, decided before anything starts.
#[derive(Debug)]
pub struct Setup {
    pub args: Args,
    pub scenario: Scenario,
    pub run: String,
    /// The run directory (absolute).
    pub out: PathBuf,
    /// Where the other binaries are (beside this one).
    pub bins: PathBuf,
    /// The secret naming the run's ground-truth topics (world and monitor only).
    pub key: TruthKey,
    /// Which agents run on other hosts (`--hosts`).
    pub hosts: Option<hosts::Hosts>,
}

/// A note when the round trip the agents will plan for leaves no room under `[safety]
/// max_age`: the way out at its longest (`delay + jitter`), the way back as they bound it
/// (the smoothed delay and four mean deviations, about `delay + 2 jitter` for a uniform
/// jitter) and in real time the agents' slack ([`REALTIME_SLACK`] of a hold) and, on
/// their timers, its phase after the readings ([`TIMER_PHASE`] of a hold). Many readings
/// will then be stale: certified at their own age, so more cautiously than planned.
fn link_advisory(spec: &LinkSpec, scenario: &Scenario, clock: Clock) -> Option<String> {
    let wait = match clock.answer() {
        None => 0.0,
        Some(Answer::Reading) => REALTIME_SLACK,
        Some(Answer::Timer) => REALTIME_SLACK + TIMER_PHASE,
    };
    let slack = wait * scenario.hold();
    let planned_ms = 2.0 * spec.delay_ms + 3.0 * spec.jitter_ms;
    let round_trip = planned_ms * 1e-3 + slack;
    let max_age = scenario.safety.max_age;
    (scenario.safety.enabled && round_trip >= max_age).then(|| {
        let real_time = if slack > 0.0 { format!(" and {:.1} ms of the agents' real-time slack and timer phase", slack * 1e3) } else { String::new() };
        format!(
            "--link {spec}: the agents plan for a round trip of up to {planned_ms:.1} ms (the delay both ways, three jitters){real_time}, not less than safety.max_age = {max_age} s, so many readings will be stale: each command is certified at its reading's own age, more cautiously than the scenario plans for; raise --max-age to plan for the link"
        )
    })
}

/// Bad input: a message for stderr, exit status 2, nothing started.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

impl Setup {
    /// Checks everything the command line asks for and prepares the run directory.
    pub fn new(args: Args) -> anyhow::Result<Setup> {
        let bad = |m: String| anyhow::Error::new(BadInput(m));
        if args.in_process && (args.chaos.is_some() || args.restart.on_failure) {
            return Err(bad("--chaos and --restart need the distributed mode (not --in-process)".into()));
        }
        let choice = ScenarioChoice {
            file: args.scenario.clone(),
            robots: if args.scenario.is_some() { None } else { args.robots },
            duration: args.duration,
            control_period: args.control_period,
            law: args.law,
            speed_bound: args.speed_bound,
            max_age: args.max_age,
            set: args.set.clone(),
        };
        let scenario = load_scenario(&choice).map_err(|e| bad(e.to_string()))?;
        for advice in scenario.advisories() {
            let _ = std::io::Write::write_all(&mut std::io::stderr(), format!("enclose-launch: note: {advice}\n").as_bytes());
        }
        if !args.in_process {
            check_fits_ipc(&scenario).map_err(|e| bad(e.to_string()))?;
        }
        if args.clock != Clock::Lockstep && args.in_process {
            return Err(bad(format!(
                "--clock {} needs the distributed mode (agents in processes of their own, on the wall clock): drop --in-process",
                args.clock
            )));
        }
        if let Some(x) = args.pace.filter(|x| scenario.step / x > 10.0) {
            return Err(bad(format!(
                "--pace {x}: one world step of {} s would take {:.0} s of wall time, longer than agents and monitor wait for the world; raise the pace",
                scenario.step,
                scenario.step / x
            )));
        }
        if args.clock != Clock::Lockstep && args.pace.is_some() {
            return Err(bad(format!("--pace holds a lockstep run to a pace; --clock {} keeps its own (its speed)", args.clock)));
        }
        if args.clock != Clock::Lockstep && args.chaos.is_some() {
            return Err(bad(format!(
                "--clock {} cannot be combined with --chaos: its kills are held at exact steps, and a real-time world is never held",
                args.clock
            )));
        }
        let n = scenario.robot_count();
        if let Some(spec) = args.link {
            spec.check(n).map_err(bad)?;
            if let Some(advice) = link_advisory(&spec, &scenario, args.clock) {
                enclose_common::errln!("enclose-launch: note: {advice}");
            }
            if let Some(c) = args.chaos.filter(|c| matches!(c.target, chaos::Target::World | chaos::Target::Any)) {
                let target = if c.target == chaos::Target::World { "world" } else { "any" };
                return Err(bad(format!(
                    "--link {spec} cannot be combined with --chaos target={target}: a restarted world resumes from a snapshot, which does not hold the messages on the link's way"
                )));
            }
        }
        if let Some(chaos::Target::Agent(i)) = args.chaos.map(|c| c.target) {
            if i.index() >= n {
                return Err(bad(format!("--chaos target=agent-{i}: the scenario has {n} robots (agent-1 to agent-{n})")));
            }
        }
        let mut hosts = match &args.hosts {
            Some(_) if args.in_process => return Err(bad("--hosts needs the distributed mode (not --in-process)".into())),
            Some(path) => Some(hosts::Hosts::load(path, n).map_err(bad)?),
            None => None,
        };
        let bins = std::env::current_exe().context("locating enclose-launch")?.parent().map(Path::to_path_buf).unwrap_or_default();
        let bridge = bins.join("enclose-bridge");
        if hosts.is_some() && !bridge.is_file() {
            // Beside this launcher, in its own profile.
            let profile = if cfg!(debug_assertions) { "" } else { " --release" };
            anyhow::bail!(
                "--hosts needs the bridge, and {} is not built: cargo build{profile} -p enclose-bridge (scripts/launch_swarm.sh builds it when given --hosts)",
                bridge.display()
            );
        }
        let stamp = chrono::Local::now().format("%Y%m%d-%H%M%S").to_string();
        let run = args.run.clone().unwrap_or_else(|| format!("enclose-{stamp}-{}", std::process::id()));
        enclose_bus::check_run_name(&run).map_err(|e| bad(e.to_string()))?;
        enclose_bus::ipc_domain().map_err(|e| bad(e.to_string()))?;
        let out = args.out.clone().unwrap_or_else(|| args.runs.join(format!("{stamp}-{run}")));
        std::fs::create_dir_all(out.join("logs")).with_context(|| format!("creating {}", out.display()))?;
        let out = out.canonicalize().with_context(|| format!("resolving {}", out.display()))?;
        // A reused run directory: what a previous run left would steer this one.
        for stale in ["status", "chaos.jsonl", "world-snapshot.bin", "monitor-state.bin", "summary.json", enclose_monitor::view::live::ADDRESS_FILE] {
            let _ = std::fs::remove_file(out.join(stale));
        }
        // ... and its timing and bridges' counts would be merged into this one's.
        let _ = std::fs::remove_dir_all(out.join("timing"));
        let _ = std::fs::remove_dir_all(out.join("dropped"));
        std::fs::write(out.join("scenario.toml"), scenario.to_toml()).with_context(|| format!("writing {}/scenario.toml", out.display()))?;
        if let Some(h) = hosts.as_mut().filter(|h| h.world_credentials.is_none()) {
            // The run's own credentials, read by every bridge at this path.
            let dir = out.join("credentials");
            // A reused run directory: its earlier run's set goes (a set is never replaced
            // in place, see credentials::make).
            let _ = std::fs::remove_dir_all(&dir);
            let names: Vec<&str> = h.hosts.iter().map(|x| x.name.as_str()).collect();
            credentials::make(&dir, &names).with_context(|| "making the run's credentials for the links between hosts".to_string())?;
            h.world_credentials = Some(dir.clone());
            for x in &mut h.hosts {
                x.credentials = Some(dir.clone());
            }
        }
        Ok(Setup { args, scenario, run, out, bins, key: TruthKey::random(), hosts })
    }

    fn fallback(&self) -> Fallback {
        self.args.fallback.fallback(HOLD_LIMIT)
    }
}

/// Pins this process (and so every child it starts) to `cpus`.
fn pin(cpus: &CpuChoice) -> anyhow::Result<()> {
    let CpuChoice::List(list) = cpus else { return Ok(()) };
    let mut set = nix::sched::CpuSet::new();
    for &c in list {
        set.set(c).map_err(|e| BadInput(format!("--cpus: CPU {c}: {e}")))?;
    }
    nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set).map_err(|e| BadInput(format!("--cpus {list:?}: {e}")))?;
    Ok(())
}

/// Runs world, agents and monitor in this process; the world's exit code (0: ran to its
/// end, 130: interrupted).
fn run_in_process(s: &Setup) -> anyhow::Result<i32> {
    enclose_bus::install_signal_handling();
    let epoch = enclose_common::logging::wall_ns();
    let rates =
        OutputRates { record: s.args.record_interval, live: s.args.live, live_wait: s.args.live_wait, timeline: s.args.timeline, ..OutputRates::default() };
    let mut monitor = Monitor::create(&s.out, &s.scenario, rates, &format!("{}#{epoch}", s.run))?;
    monitor.started_at(epoch);
    monitor.wait_for_viewer();
    let mut link = inprocess::InProcessLink::new(&s.scenario, monitor)?;
    let options = RunOptions {
        mode: "in-process".into(),
        trace_every: 0,
        progress: true,
        status_file: Some(s.out.join("status")),
        fallback: s.fallback(),
        snapshot: None,
        timing: (!s.args.no_timing).then(|| (s.out.clone(), Detail::Steps)),
        clock: Clock::Lockstep,
        link: s.args.link,
        pace: s.args.pace,
    };
    let report = lockstep::run(&mut World::new(s.scenario.clone()), &mut link, &options)?;
    tracing::info!(wall_seconds = report.wall_seconds, fingerprint = %report.fingerprint, "run finished");
    Ok(if enclose_bus::termination_requested() { INTERRUPTED } else { 0 })
}

/// Runs the launch the command line asks for; the process's exit status.
pub fn launch(args: Args) -> i32 {
    if let Some(dir) = &args.make_credentials {
        return make_credentials(dir, args.hosts.as_deref());
    }
    if let Err(e) = enclose_common::logging::wall_clock_offset() {
        enclose_common::errln!("enclose-launch: {e}");
        return BAD_INPUT;
    }
    let setup = match Setup::new(args) {
        Ok(s) => s,
        Err(e) => {
            enclose_common::errln!("enclose-launch: {e:#}");
            return if e.downcast_ref::<BadInput>().is_some() { BAD_INPUT } else { 1 };
        }
    };
    if let Err(e) = pin(&setup.args.cpus) {
        enclose_common::errln!("enclose-launch: {e:#}");
        return BAD_INPUT;
    }
    let _guard = match enclose_common::logging::init(&setup.out, if setup.args.in_process { "in-process" } else { "launch" }) {
        Ok(g) => g,
        Err(e) => {
            enclose_common::errln!("enclose-launch: creating the log file in {}: {e}", setup.out.display());
            return 1;
        }
    };
    let status = if setup.args.in_process { in_process(&setup) } else { distributed(&setup) };
    enclose_bus::remove_leftovers(&setup.run);
    let status = if setup.args.mcap { export_mcap(&setup, status) } else { status };
    finish(&setup, status)
}

/// `--make-credentials DIR --hosts FILE`: a set of credentials for the hosts of FILE.
fn make_credentials(dir: &Path, hosts: Option<&Path>) -> i32 {
    let Some(hosts) = hosts else {
        enclose_common::errln!("enclose-launch: --make-credentials needs --hosts FILE: the hosts to make credentials for");
        return BAD_INPUT;
    };
    let names = match hosts::Hosts::names(hosts) {
        Ok(n) => n,
        Err(e) => {
            enclose_common::errln!("enclose-launch: {e}");
            return BAD_INPUT;
        }
    };
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    match credentials::make(dir, &refs) {
        Ok(()) => {
            enclose_common::errln!(
                "credentials in {}: ca.pem, and world.pem and world.key for this host; for each host NAME of {} ({}), copy ca.pem, NAME.pem and NAME.key to a directory there and name it as the host's credentials",
                dir.display(),
                hosts.display(),
                names.join(", ")
            );
            0
        }
        Err(e) => {
            enclose_common::errln!("enclose-launch: --make-credentials: {e}");
            1
        }
    }
}

/// `--mcap`: writes run.mcap from what the monitor recorded (also after a failed or
/// interrupted run: what was recorded is worth a look). A failed export fails the launch.
fn export_mcap(setup: &Setup, status: i32) -> i32 {
    let exported = match enclose_monitor::view::export::export(&setup.out, setup.args.timeline) {
        // A run no monitor finished has no recorded start: its recording is still worth a
        // look, on the simulated timeline.
        Err(e @ enclose_monitor::view::export::McapError::NoStartTime { .. }) => {
            enclose_common::errln!("enclose-launch: --timeline wall: {e}; recording on the simulated timeline instead");
            enclose_monitor::view::export::export(&setup.out, enclose_monitor::view::scene::TimelineChoice::Simulated)
        }
        other => other,
    };
    match exported {
        Ok(e) => {
            let total: u64 = e.messages.values().sum();
            enclose_common::errln!("recording: {} ({total} messages on {} channels, {:.1} MB)", e.path.display(), e.messages.len(), e.bytes as f64 / 1e6);
            status
        }
        Err(e) => {
            enclose_common::errln!("enclose-launch: --mcap: {e}");
            if status == 0 {
                1
            } else {
                status
            }
        }
    }
}

fn in_process(setup: &Setup) -> i32 {
    run_in_process(setup).unwrap_or_else(|e| {
        tracing::error!("{e:#}");
        enclose_common::errln!("enclose-launch: error: {}", enclose_common::cli::describe(e.as_ref()));
        1
    })
}

fn distributed(setup: &Setup) -> i32 {
    let stop = Arc::new(AtomicBool::new(false));
    // SIGHUP too: the terminal (or the ssh session) the launcher ran in went away (unless
    // it runs under nohup).
    let hangup = (!enclose_bus::hangup_ignored()).then_some(signal_hook::consts::SIGHUP);
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM].into_iter().chain(hangup) {
        if let Err(e) = signal_hook::flag::register(sig, stop.clone()) {
            enclose_common::errln!("enclose-launch: installing the signal handler: {e}");
            return 1;
        }
    }
    let mut sup = match Supervisor::new(setup, stop.clone()) {
        Ok(s) => s,
        Err(e) => {
            enclose_common::errln!("enclose-launch: {}: {e}", setup.out.display());
            return 1;
        }
    };
    match sup.run() {
        Ok(Ended::World(code)) => {
            let monitor = sup.wind_down(code != 0);
            if stop.load(std::sync::atomic::Ordering::Relaxed) {
                INTERRUPTED
            } else if code != 0 {
                code
            } else {
                monitor.unwrap_or(1)
            }
        }
        Ok(Ended::Interrupted) => {
            enclose_common::errln!("\nenclose-launch: interrupted, stopping every process (the world first)");
            sup.interrupt();
            INTERRUPTED
        }
        Err(e) => {
            enclose_common::errln!("enclose-launch: starting a process: {e}");
            sup.interrupt();
            1
        }
    }
}

/// Prints the run directory and its summary; the exit status (a run that ran cleanly
/// exits with its verdict: 0 pass, 1 otherwise).
fn finish(setup: &Setup, status: i32) -> i32 {
    enclose_common::errln!();
    // Stdout only repeats summary.json: a stdout that cannot take it changes nothing.
    let _ = enclose_common::outln!("run directory: {}", setup.out.display());
    bridges_dropped(setup);
    match enclose_monitor::show::summary_text(&setup.out) {
        Ok((text, pass)) => {
            let _ = enclose_common::out!("{text}");
            let outputs_lost = !enclose_monitor::show::output_errors(&setup.out).is_empty();
            if status != 0 {
                status
            } else if outputs_lost {
                MACHINE_FAULT
            } else if pass {
                0
            } else {
                1
            }
        }
        Err(e) => {
            // No monitor summary (stopped before the first frame, or the monitor lost): one
            // that says no step was checked, so that every run directory has a summary.
            let why = if status == INTERRUPTED {
                "interrupted before the monitor checked a frame".to_string()
            } else {
                format!("the monitor wrote no summary (status {status})")
            };
            match enclose_monitor::write_unchecked_summary(&setup.out, &setup.scenario, &why) {
                Ok(()) => {
                    enclose_common::errln!(
                        "the monitor wrote no summary.json ({e}); written one that says no step was checked; see {}/logs/",
                        setup.out.display()
                    );
                    bridges_dropped(setup);
                    if let Ok((text, _)) = enclose_monitor::show::summary_text(&setup.out) {
                        let _ = enclose_common::out!("{text}");
                    }
                }
                Err(w) => {
                    enclose_common::errln!("no summary.json was written (status {status}): {e}; and none could be: {w}; see {}/logs/", setup.out.display())
                }
            }
            if status == 0 {
                1
            } else {
                status
            }
        }
    }
}

/// Adds what the bridges of a `--hosts` run dropped, and the hosts' clocks, to its
/// summary, if it has one yet.
fn bridges_dropped(setup: &Setup) {
    if setup.hosts.is_none() || !setup.out.join("summary.json").is_file() {
        return;
    }
    if let Err(e) = bridge_files::add_to_summary(&setup.out) {
        enclose_common::errln!("enclose-launch: the bridges' dropped messages and the hosts' clocks are not in summary.json: {e:#}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_whose_round_trip_reaches_max_age_is_noted_naming_both() {
        let s = enclose_truth::scenario::paper_section4();
        let link = |text: &str| LinkSpec::parse(text).unwrap();
        // 2 x 2 + 3 x 1 = 7 ms under the paper scenario's 15 ms: fine in lockstep; in real
        // time at a 1e-2 s control period 5 ms more of slack answering each reading, and
        // 2.5 ms more of timer phase on the agents' timers.
        assert_eq!(link_advisory(&link("delay=2,jitter=1"), &s, Clock::Lockstep), None);
        assert!(link_advisory(&link("delay=5,jitter=2"), &s, Clock::Lockstep).is_some(), "2 x 5 + 3 x 2 = 16 ms");
        let mut sampled = s.clone();
        sampled.control_period = Some(0.01);
        let real_time = Clock::Realtime { speed: 4.0, answer: Default::default() };
        let reading = Clock::Realtime { speed: 4.0, answer: Answer::Reading };
        assert_eq!(link_advisory(&link("delay=2,jitter=1"), &sampled, reading), None, "7 + 5 ms");
        assert_eq!(link_advisory(&link("delay=3,jitter=1"), &sampled, reading), None, "9 + 5 ms");
        assert!(link_advisory(&link("delay=3,jitter=1"), &sampled, real_time).is_some(), "9 + 7.5 ms");
        let note = link_advisory(&link("delay=4,jitter=1"), &sampled, real_time).expect("11 + 7.5 ms: a note");
        assert!(note.contains("--link delay=4") && note.contains("safety.max_age = 0.015") && note.contains("--max-age"), "{note}");
        assert!(link_advisory(&link("delay=10,jitter=3"), &s, Clock::Lockstep).is_some());
        let mut off = s.clone();
        off.safety.enabled = false;
        assert_eq!(link_advisory(&link("delay=10,jitter=3"), &off, Clock::Lockstep), None, "no filter, no stale readings");
    }
}
