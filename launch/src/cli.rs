//! The launcher's command line: the flags `scripts/launch_swarm.sh` has always taken.

use crate::chaos::{ChaosSpec, RestartPolicy};
use clap::Parser;
use enclose_world::app::FallbackChoice;
use std::path::PathBuf;

/// Runs an enclose swarm: one world, one monitor and n agent processes over iceoryx2 (or
/// everything in one process with --in-process), then prints the run's summary.
/// Without arguments: the paper's Section IV (5 robots, 200 s, dt = 1e-4 s), distributed.
///
/// Exit status: 0 when the run kept every constraint and no two discs touched, 1 when it
/// did not, 2 on bad input, 4 when an output could not be written (a full disk), 130
/// when interrupted, other non-zero on a failed process.
#[derive(Debug, Clone, Parser)]
#[command(name = "enclose-launch", version, allow_negative_numbers = true)]
pub struct Args {
    /// Without --scenario: a generated ring scenario for N robots (2..=256).
    #[arg(short = 'n', value_name = "N", value_parser = whole_number)]
    pub robots: Option<usize>,
    /// A scenario TOML file.
    #[arg(long, value_name = "FILE", value_parser = existing_file)]
    pub scenario: Option<PathBuf>,
    /// Overrides the scenario's duration (simulated seconds).
    #[arg(long, value_name = "SECONDS", value_parser = enclose_common::cli::seconds)]
    pub duration: Option<f64>,
    /// Override the scenario's control period: the agents' period (seconds, a whole
    /// multiple of the step; default the step).
    #[arg(long, value_name = "SECONDS", value_parser = enclose_common::cli::seconds)]
    pub control_period: Option<f64>,
    /// Override the scenario's control law: paper ((26)/(27) as printed) or sampled.
    #[arg(long, value_name = "LAW", value_parser = enclose_world::app::parse_law)]
    pub law: Option<enclose_common::brief::Law>,
    /// Override `[safety] speed_bound`: the fastest any disc moves (m/s), which the safety
    /// filter plans against and the world holds every robot's sensor point to.
    #[arg(long, value_name = "M/S", value_parser = enclose_common::cli::speed)]
    pub speed_bound: Option<f64>,
    /// Override `[safety] max_age`: the oldest a reading may be when its command starts
    /// (seconds) that the safety filter is built for; an older one is stale, certified at
    /// its own age.
    #[arg(long, value_name = "SECONDS", value_parser = enclose_common::cli::seconds)]
    pub max_age: Option<f64>,
    /// Override any scenario field by its TOML path (repeatable; after --duration and the
    /// flags above, before validation): step=0.5, gains.law=sampled, target.radius=1.2,
    /// robots.3.max_speed=0.3 (robots numbered from 1), robots.*.max_speed=0.3 (every
    /// robot). VALUE is TOML (0.5, true, [1.0, 2.0], "x"), else taken as text.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = enclose_truth::scenario::Override::parse_arg)]
    pub set: Vec<enclose_truth::scenario::Override>,
    /// The run directory (default: runs/<time>-<run> under --runs).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Where run directories go by default.
    #[arg(long, value_name = "DIR", default_value = "runs")]
    pub runs: PathBuf,
    /// World, agents and monitor in this one process, no IPC.
    #[arg(long)]
    pub in_process: bool,
    /// How the run keeps time: lockstep (the world waits for every command; the
    /// default), or realtime[,speed=X][,answer=timer|reading]: the world against the wall
    /// clock at X times real time, each agent on its own timer at its control period
    /// (answer=timer, the default) or answering each reading as it arrives
    /// (answer=reading) (distributed only; no --chaos).
    #[arg(long, value_name = "CLOCK", default_value = "lockstep", value_parser = enclose_common::clock::Clock::parse)]
    pub clock: enclose_common::clock::Clock,

    /// Link faults on every robot's reading and command paths (or robot I's only):
    /// delay=MS[,jitter=MS][,loss=P][,robot=I][,seed=N], in simulated milliseconds, each
    /// message drawn on its own (uniform jitter), seeded: the same lockstep run again. Both
    /// clocks; with --chaos only on agents or the monitor (a world restart would lose the
    /// messages on their way)
    #[arg(long, value_name = "SPEC", value_parser = enclose_truth::link::LinkSpec::parse)]
    pub link: Option<enclose_truth::link::LinkSpec>,
    /// Do not time every step (by default world and agents write the hops of every step
    /// into timing/*.hlog of the run directory; enclose-monitor --latency DIR merges them).
    #[arg(long)]
    pub no_timing: bool,
    /// After the run, write run.mcap into the run directory: MCAP with the official
    /// Foxglove schemas (the scene, every robot's signals at record.bin's rate, the run's
    /// events; scenario and summary as metadata). `enclose-monitor --export-mcap DIR`
    /// writes it for a run already recorded.
    #[arg(long)]
    pub mcap: bool,
    /// Serve the run live to Foxglove while it goes: a WebSocket server on
    /// 127.0.0.1:PORT (default 8765, Foxglove's; 0: a free port), the address in the run
    /// directory's live.addr. The same channels as --mcap, at record.bin's rate; a slow or
    /// absent viewer never slows the run.
    #[arg(long, value_name = "PORT", num_args = 0..=1, require_equals = true, default_missing_value = "8765")]
    pub live: Option<u16>,
    /// With --live: wait up to SECONDS for a viewer to subscribe before the run starts, so
    /// that it gets the run from its first frame (in-process too).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0, value_parser = enclose_common::cli::seconds, requires = "live")]
    pub live_wait: f64,
    /// Simulated seconds between the frames record.bin keeps, which are what --mcap
    /// records and --live serves (default 0.05; the step or less: every step). The
    /// monitor checks every step whatever this is.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.05, value_parser = enclose_common::cli::seconds)]
    pub record_interval: f64,
    /// Lockstep (in-process too): run at most X simulated seconds per wall second (1:
    /// real time), so that a viewer of --live can watch; the run is the same, only
    /// slower. (--clock realtime,speed=X is the wall-clock run itself.)
    #[arg(long, value_name = "X", value_parser = enclose_common::cli::pace)]
    pub pace: Option<f64>,
    /// With --mcap or --live: what the clock of the recording and of the live view reads: simulated (simulated
    /// time from 1970-01-01 00:00:00, the default) or wall (simulated time from the
    /// instant the run's world started, as summary.json's started_unix_ns records it).
    #[arg(long, value_enum, default_value_t = enclose_monitor::view::scene::TimelineChoice::Simulated)]
    pub timeline: enclose_monitor::view::scene::TimelineChoice,
    /// Agents on other computers: a TOML file naming, for each other host, its robots,
    /// the command prefix that starts a program there (ssh HOST, ip netns exec NS) and
    /// its Zenoh configuration. The launcher starts an enclose-bridge on each host and
    /// one here, and those agents through the prefix (distributed only; see
    /// docs/guide/hosts.md, "Agents on other computers").
    #[arg(long, value_name = "FILE", value_parser = existing_hosts_file)]
    pub hosts: Option<PathBuf>,
    /// With --hosts FILE: make the TLS credentials of FILE's hosts in DIR (an authority
    /// and a certificate and key per host) and exit; copy each host's to it and name them
    /// in FILE (docs/guide/hosts.md). Without credentials in FILE every run makes its own.
    #[arg(long, value_name = "DIR")]
    pub make_credentials: Option<PathBuf>,
    /// The run name that isolates its iceoryx2 services (default: unique per launch).
    #[arg(long, value_name = "NAME")]
    pub run: Option<String>,
    /// CPUs the processes share: a list such as 0 or 0,1 or 0-1, or "all" (no pinning).
    /// In lockstep world and agents poll shared memory for a bounded 100 us before they
    /// block, so on several cores they hand a step on without wake-ups: on this 2-core VM
    /// the paper run takes about 36 s on both cores and 60 s on one (scripts/bench.sh).
    /// A process that had to block costs a cross-core wake-up (about 40 us here).
    #[arg(long, value_name = "LIST|all", default_value = "all", value_parser = cpu_list)]
    pub cpus: CpuChoice,
    /// What the world applies to a robot without a valid command: stop, or hold (its last
    /// valid inputs for at most 5 simulated seconds, then stop).
    #[arg(long, value_enum, default_value_t = FallbackChoice::Stop)]
    pub fallback: FallbackChoice,
    /// Lockstep: seconds the world waits for one step's commands before it stops the
    /// missing robots (outage "timeout"), as a robot's control deadline would. By
    /// default there is none: the world waits for every agent whose process lives, so
    /// that a busy machine gives the same run as a quiet one (see --hung-timeout).
    #[arg(long, value_name = "SECONDS", value_parser = enclose_common::cli::seconds)]
    pub command_timeout: Option<f64>,
    /// Lockstep without --command-timeout: seconds a live agent may take over one step
    /// before the world takes it for hung (outage "agent_hung"), stops its robot and stops
    /// waiting for it until it answers again. A dead agent is noticed at once.
    #[arg(long, value_name = "SECONDS", default_value_t = 10.0, value_parser = enclose_common::cli::seconds)]
    pub hung_timeout: f64,
    /// Fault injection: kill-every=S[,down=S][,seed=N][,target=agents|monitor|world|any|agent-I][,until=S],
    /// in simulated seconds, at exact world steps (a killed world resumes from its
    /// snapshot after `down` wall seconds).
    #[arg(long, value_name = "SPEC", value_parser = ChaosSpec::parse)]
    pub chaos: Option<ChaosSpec>,
    /// Supervision: no, or on-failure[,max=N][,backoff=S]: restarts a process that dies
    /// unexpectedly (not by the chaos schedule), at most N times each, after S wall seconds.
    #[arg(long, value_name = "POLICY", default_value = "no", value_parser = RestartPolicy::parse)]
    pub restart: RestartPolicy,
}

/// `--cpus`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CpuChoice {
    All,
    List(Vec<usize>),
}

/// How long agents, monitor and bridges wait for a silent world by default (their
/// `--world-timeout`).
const PEERS_WORLD_TIMEOUT: f64 = 30.0;

impl Args {
    /// The `--world-timeout` the world's peers need so that they outlast the world's
    /// longest silence, its wait for a hung agent or for a viewer (`--live-wait`), with
    /// room to spare: None when their default already does.
    pub fn peers_world_timeout(&self) -> Option<f64> {
        let wait = self.command_timeout.unwrap_or(self.hung_timeout).max(self.live_wait);
        (wait + 20.0 > PEERS_WORLD_TIMEOUT).then_some(wait + 20.0)
    }
}

fn whole_number(s: &str) -> Result<usize, String> {
    s.parse().map_err(|_| format!("-n must be a whole number, got '{s}'"))
}

fn existing(kind: &str, s: &str) -> Result<PathBuf, String> {
    let p = PathBuf::from(s);
    enclose_truth::scenario::regular_file(&p).map_err(|why| format!("{kind} file '{s}': {why}"))?;
    Ok(p)
}

fn existing_file(s: &str) -> Result<PathBuf, String> {
    existing("scenario", s)
}

fn existing_hosts_file(s: &str) -> Result<PathBuf, String> {
    existing("hosts", s)
}

/// CPUs an affinity mask can name (Linux's `CPU_SETSIZE`).
const MAX_CPUS: usize = 1024;

fn cpu_list(s: &str) -> Result<CpuChoice, String> {
    if s == "all" {
        return Ok(CpuChoice::All);
    }
    let bad = || format!("--cpus must be a list of CPU numbers such as 0 or 0,1 or 0-1, or 'all'; got '{s}'");
    let number = |x: &str| -> Result<usize, String> {
        let n: usize = x.parse().map_err(|_| bad())?;
        if n >= MAX_CPUS {
            return Err(format!("--cpus {s}: CPU {n} is beyond the {MAX_CPUS} CPUs an affinity mask can name"));
        }
        Ok(n)
    };
    let mut cpus = Vec::new();
    for part in s.split(',') {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if a > b {
                    return Err(bad());
                }
                cpus.extend(a..=b);
            }
            None => cpus.push(number(part)?),
        }
    }
    cpus.sort_unstable();
    cpus.dedup();
    Ok(CpuChoice::List(cpus))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_parse_as_the_script_took_them() {
        let a = Args::try_parse_from(["enclose-launch", "-n", "8", "--duration", "2", "--cpus", "0-1", "--chaos", "kill-every=4s"]).unwrap();
        assert_eq!((a.robots, a.duration, a.cpus), (Some(8), Some(2.0), CpuChoice::List(vec![0, 1])));
        assert_eq!(a.chaos.unwrap().every, 4.0);
        let e = Args::try_parse_from(["enclose-launch", "-n", "two"]).unwrap_err().to_string();
        assert!(e.contains("-n must be a whole number, got 'two'"), "{e}");
        let e = Args::try_parse_from(["enclose-launch", "--cpus", "x"]).unwrap_err().to_string();
        assert!(e.contains("--cpus must be a list"), "{e}");
        assert_eq!(Args::try_parse_from(["enclose-launch", "--no-such-flag"]).unwrap_err().exit_code(), 2);
        let e = Args::try_parse_from(["enclose-launch", "--cpus", "0-18446744073709551615"]).unwrap_err().to_string();
        assert!(e.contains("beyond the 1024 CPUs"), "{e}");
        // A negative number is a value of its flag, refused by its rule, not an unknown flag.
        let e = Args::try_parse_from(["enclose-launch", "--duration", "-1"]).unwrap_err().to_string();
        assert!(e.contains("--duration") && e.contains("not negative"), "{e}");
        let e = Args::try_parse_from(["enclose-launch", "--scenario", "/"]).unwrap_err().to_string();
        assert!(e.contains("'/': it is a directory"), "{e}");
        let e = Args::try_parse_from(["enclose-launch", "--restart", "on-failure,backoff=1e300"]).unwrap_err().to_string();
        assert!(e.contains("backoff"), "{e}");
        // --fallback is passed on to the world in the spelling it was given.
        let a = Args::try_parse_from(["enclose-launch", "--fallback", "hold", "--set", "step=0.5", "--set", "robots.*.max_speed=1"]).unwrap();
        assert_eq!((a.fallback, a.fallback.to_string(), a.set.len()), (FallbackChoice::Hold, "hold".to_string(), 2));
        assert_eq!(Args::try_parse_from(["enclose-launch"]).unwrap().fallback.to_string(), "stop");
        let e = Args::try_parse_from(["enclose-launch", "--fallback", "drift"]).unwrap_err().to_string();
        assert!(e.contains("'drift'") && e.contains("[possible values: stop, hold]"), "{e}");
        let e = Args::try_parse_from(["enclose-launch", "--set", "step"]).unwrap_err().to_string();
        assert!(e.contains("'--set <KEY=VALUE>'") && e.contains("no '='"), "{e}");
    }
}
