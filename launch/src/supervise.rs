//! The distributed run: the launcher starts the monitor, the agents and the world as its
//! children, carries out the fault schedule at the world's gates (exact steps), restarts
//! what dies unexpectedly under the restart policy, and stops everything, world first,
//! on Ctrl-C or SIGTERM. Every wait is bounded.

use crate::chaos::{gates, plan, Kill, Proc, RestartPolicy};
use crate::children::Child;
use crate::events::{wall_now, Event, EventLog};
use crate::Setup;
use enclose_bus::names::TRUTH_KEY_VAR;
use enclose_bus::IPC_DOMAIN_VAR;
use enclose_common::clock::Clock;
use enclose_common::{ByRobot, RobotId};
use enclose_monitor::view::scene::TimelineChoice;
use enclose_world::gate::{line_channel, settle, Gate, GateAction, Peer, ToLauncher, ToWorld};
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What the launcher does about one (settled) action of a gate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Decision {
    Kill,
    Start,
    /// A kill that is not carried out, and why (the world is told nothing of it).
    Skip(&'static str),
    /// A return of a process that is not down by the schedule (its kill was skipped).
    Nothing,
}

/// What to do about `action`, given the processes the schedule has down and whether its
/// process runs.
fn decide(action: GateAction, down: &BTreeSet<Proc>, running: bool) -> Decision {
    let p = proc_of(action);
    if action.is_return() {
        return if down.contains(&p) { Decision::Start } else { Decision::Nothing };
    }
    if down.contains(&p) {
        // Its return fell on this step too and was settled away: it is not started only
        // to be killed before it answers, and stays down until its next return.
        Decision::Skip("still down: back and killed again at this step, so not started")
    } else if !running {
        Decision::Skip("not running (exited, or restarting); no kill")
    } else {
        Decision::Kill
    }
}

/// The process a gate action is about.
fn proc_of(action: GateAction) -> Proc {
    match action.peer() {
        Some(Peer::Agent { robot }) => Proc::Agent(robot),
        Some(Peer::Monitor) => Proc::Monitor,
        None => Proc::World,
    }
}

/// The world's name for `p`, if the world waits for it at gates.
fn peer_of(p: Proc) -> Option<Peer> {
    match p {
        Proc::Agent(robot) => Some(Peer::Agent { robot }),
        Proc::Monitor => Some(Peer::Monitor),
        Proc::World | Proc::Bridge(_) => None,
    }
}

/// How the run ended, for the exit status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// The world ended the run with this exit code (0: it ran to its end).
    World(i32),
    /// Ctrl-C or SIGTERM.
    Interrupted,
}

/// How often the supervisor looks at its children when nothing else wakes it.
const TICK: Duration = Duration::from_millis(10);

/// How long the monitor may take to write its outputs after the world ended the run (its
/// plots have a 60 s limit of their own).
const MONITOR_FINISH: Duration = Duration::from_secs(90);

/// How long a host of agents' bridge may take to end on its own after the run (it waits
/// 2 s for its agents to be gone).
const HOST_BRIDGE_FINISH: Duration = Duration::from_secs(5);

/// The world process with its gate pipe.
struct WorldProc {
    child: Child,
    to_world: Option<std::process::ChildStdin>,
    from_world: Option<Receiver<String>>,
}

/// A command being put together: after an ssh prefix its arguments are shell-quoted.
struct Launch {
    cmd: Command,
    quote: bool,
}

impl Launch {
    fn arg(&mut self, a: impl AsRef<std::ffi::OsStr>) -> &mut Self {
        let a = a.as_ref();
        if self.quote {
            self.cmd.arg(crate::hosts::shell_quote(&a.to_string_lossy()));
        } else {
            self.cmd.arg(a);
        }
        self
    }

    fn args<I: IntoIterator<Item = S>, S: AsRef<std::ffi::OsStr>>(&mut self, args: I) -> &mut Self {
        for a in args {
            self.arg(a);
        }
        self
    }
}

/// The run in progress.
pub struct Supervisor<'a> {
    setup: &'a Setup,
    log: EventLog,
    world: WorldProc,
    monitor: Child,
    agents: Vec<Child>,
    /// With `--hosts`: the bridge here (0), then one on each host of agents.
    bridges: Vec<Child>,
    /// Gates not yet passed, by step.
    pending: BTreeMap<u64, Vec<Gate>>,
    /// Processes the schedule has killed and will start again at their gate.
    down: BTreeSet<Proc>,
    /// When a killed world is to be started again (wall time).
    world_back: Option<Instant>,
    /// The step the chaos schedule killed the world at, until its restart.
    world_down_at: Option<u64>,
    /// Processes that ended for good (exited with --restart no, or gave up).
    given_up: BTreeSet<Proc>,
    restarts: BTreeMap<Proc, u32>,
    /// Restarts after an unexpected death, due at a wall time.
    due: Vec<(Instant, Proc)>,
    stop: Arc<AtomicBool>,
}

fn exit_code(s: ExitStatus) -> i32 {
    use std::os::unix::process::ExitStatusExt;
    s.code().unwrap_or_else(|| 128 + s.signal().unwrap_or(0))
}

impl<'a> Supervisor<'a> {
    pub fn new(setup: &'a Setup, stop: Arc<AtomicBool>) -> std::io::Result<Self> {
        let n = setup.scenario.robot_count();
        let kills: Vec<Kill> =
            setup.args.chaos.map(|c| plan(&c, n, setup.scenario.duration, setup.scenario.step, setup.scenario.steps_per_control())).unwrap_or_default();
        let mut pending: BTreeMap<u64, Vec<Gate>> = BTreeMap::new();
        for g in gates(&kills) {
            pending.entry(g.step).or_default().push(g);
        }
        Ok(Supervisor {
            setup,
            log: EventLog::create(&setup.out)?,
            world: WorldProc { child: Child::none(), to_world: None, from_world: None },
            monitor: Child::none(),
            agents: (0..n).map(|_| Child::none()).collect(),
            bridges: (0..setup.hosts.as_ref().map_or(0, |h| h.hosts.len() + 1)).map(|_| Child::none()).collect(),
            pending,
            down: BTreeSet::new(),
            world_back: None,
            world_down_at: None,
            given_up: BTreeSet::new(),
            restarts: BTreeMap::new(),
            due: Vec::new(),
            stop,
        })
    }

    /// The world's simulated time from its status file (for events not at a gate).
    fn status_time(&self) -> f64 {
        std::fs::read_to_string(self.setup.out.join("status")).ok().and_then(|t| t.split_whitespace().nth(1).and_then(|x| x.parse().ok())).unwrap_or(0.0)
    }

    fn event(&self, event: &'static str, p: Proc, step: Option<u64>, detail: String) {
        let t = step.map_or_else(|| self.status_time(), |k| k as f64 * self.setup.scenario.step);
        self.log.write(&Event { event, process: p.to_string(), step, t, wall: wall_now(), detail });
    }

    /// A process that died on its own: the event, and a line on stderr naming it and how
    /// it ended (exit code or signal), at once, with the last line it wrote to its stderr
    /// file (its own account of why, as "Address already in use" of a bridge).
    fn death(&self, event: &'static str, p: Proc, detail: String) {
        let said = self.stderr_name(p).and_then(|name| last_line(&self.setup.out.join("logs").join(format!("{name}.stderr"))));
        let detail = match said {
            Some(line) => format!("{detail}; it said: {line}"),
            None => detail,
        };
        enclose_common::errln!("\nenclose-launch: {p} died: {detail}");
        self.event(event, p, None, detail);
    }

    /// The name of `p`'s stderr file in the run's logs/ (None: the world's stderr is the
    /// launcher's own).
    fn stderr_name(&self, p: Proc) -> Option<String> {
        match p {
            Proc::World => None,
            Proc::Monitor => Some("monitor".into()),
            Proc::Agent(i) => Some(format!("agent-{i}")),
            Proc::Bridge(0) => Some("bridge-world".into()),
            Proc::Bridge(k) => self.setup.hosts.as_ref().and_then(|h| h.hosts.get(k - 1)).map(|h| format!("bridge-{}", h.name)),
        }
    }

    fn child(&mut self, p: Proc) -> &mut Child {
        match p {
            Proc::World => &mut self.world.child,
            Proc::Monitor => &mut self.monitor,
            Proc::Agent(i) => self.agents.of_mut(i),
            Proc::Bridge(k) => &mut self.bridges[k],
        }
    }

    /// A command that runs binary `program` on host `host` of `--hosts` (through its
    /// exec prefix, in its IPC domain), or here; never with the truth key. The caller adds
    /// the program's arguments with [`Launch::arg`].
    fn command_on(&self, host: Option<usize>, program: &str) -> Launch {
        let s = self.setup;
        let Some(h) = host.and_then(|k| s.hosts.as_ref().map(|hs| &hs.hosts[k])) else {
            let mut cmd = Command::new(s.bins.join(program));
            cmd.env_remove(TRUTH_KEY_VAR);
            return Launch { cmd, quote: false };
        };
        let path = h.bins.as_deref().unwrap_or(&s.bins).join(program);
        let (mut cmd, quote) = match h.exec.split_first() {
            Some((first, rest)) => {
                let mut c = Command::new(first);
                c.args(rest);
                (c, crate::hosts::through_a_shell(&h.exec))
            }
            None => (Command::new(&path), false),
        };
        cmd.env_remove(TRUTH_KEY_VAR);
        let mut launch = Launch { cmd, quote };
        if !h.exec.is_empty() {
            // Through env, so that the domain also crosses a prefix that does not pass the
            // environment on (ssh).
            if let Some(d) = &h.ipc_domain {
                launch.arg("env").arg(format!("{IPC_DOMAIN_VAR}={d}"));
            }
            launch.arg(path);
        } else if let Some(d) = &h.ipc_domain {
            launch.cmd.env(IPC_DOMAIN_VAR, d);
        }
        launch
    }

    /// The run directory of host `host` (its logs), or this run's.
    fn run_dir_on(&self, host: Option<usize>) -> std::path::PathBuf {
        let s = self.setup;
        host.and_then(|k| s.hosts.as_ref().and_then(|hs| hs.hosts[k].run_dir.clone())).unwrap_or_else(|| s.out.clone())
    }

    /// The host (of `--hosts`) robot `robot`'s agent runs on; None: here.
    fn host_of(&self, robot: RobotId) -> Option<usize> {
        self.setup.hosts.as_ref().and_then(|h| h.of_robot(robot.get() as usize))
    }

    fn stderr_file(&self, name: &str) -> Stdio {
        debug_assert!(!name.is_empty());
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.setup.out.join("logs").join(format!("{name}.stderr")))
            .map_or_else(|_| Stdio::null(), Stdio::from)
    }

    /// Starts process `p` (the world resuming from its snapshot when it has one).
    fn start(&mut self, p: Proc) -> std::io::Result<()> {
        let s = self.setup;
        let bin = |name: &str| s.bins.join(name);
        match p {
            Proc::Monitor => {
                let mut cmd = Command::new(bin("enclose-monitor"));
                cmd.args(["--run", &s.run, "--run-dir"]).arg(&s.out).env(TRUTH_KEY_VAR, s.key.expose());
                cmd.args(["--record-interval", &s.args.record_interval.to_string()]);
                if let Some(port) = s.args.live {
                    cmd.args(["--live", &port.to_string()]);
                    if s.args.live_wait > 0.0 {
                        cmd.args(["--live-wait", &s.args.live_wait.to_string()]);
                    }
                    if s.args.timeline == TimelineChoice::Wall {
                        cmd.args(["--timeline", "wall"]);
                    }
                }
                if let Some(t) = s.args.peers_world_timeout() {
                    cmd.args(["--world-timeout", &t.to_string()]);
                }
                cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(self.stderr_file(&self.stderr_name(p).unwrap_or_default()));
                self.monitor = Child::spawn(&mut cmd)?;
            }
            Proc::Agent(i) => {
                let host = self.host_of(i);
                let mut launch = self.command_on(host, "enclose-agent");
                launch.args(["--robot", &i.to_string(), "--run", &s.run, "--run-dir"]).arg(self.run_dir_on(host));
                if s.args.no_timing {
                    launch.arg("--no-timing");
                }
                if let Some(t) = s.args.peers_world_timeout() {
                    launch.args(["--world-timeout", &t.to_string()]);
                }
                let log = self.stderr_name(p).unwrap_or_default();
                let cmd = &mut launch.cmd;
                // Stdout too: through `ssh -tt` a remote program's stderr comes on ssh's stdout.
                cmd.stdin(Stdio::null()).stdout(self.stderr_file(&log)).stderr(self.stderr_file(&log));
                *self.agents.of_mut(i) = Child::spawn(cmd)?;
            }
            Proc::Bridge(k) => {
                let Some(hosts) = s.hosts.as_ref() else { return Ok(()) };
                let host = k.checked_sub(1);
                let mut launch = self.command_on(host, "enclose-bridge");
                launch.args(["--run", &s.run]);
                match host.map(|h| &hosts.hosts[h]) {
                    None => {
                        launch.args(["--side", "world", "--robots", &crate::hosts::robot_list(&hosts.remote_robots())]);
                        launch.arg("--zenoh-config").arg(&hosts.world_zenoh);
                        if let Some(c) = &hosts.world_credentials {
                            launch.arg("--credentials").arg(c);
                            for h in &hosts.hosts {
                                launch.arg("--peer").arg(format!("{}={}", h.name, crate::hosts::robot_list(&h.robots)));
                            }
                        }
                    }
                    Some(h) => {
                        launch.args(["--side", "agents", "--host", &h.name, "--robots", &crate::hosts::robot_list(&h.robots)]);
                        launch.arg("--zenoh-config").arg(&h.zenoh);
                        if let Some(c) = &h.credentials {
                            launch.arg("--credentials").arg(c);
                        }
                    }
                }
                let log = self.stderr_name(p).unwrap_or_default();
                launch.arg("--run-dir").arg(self.run_dir_on(host));
                if let Some(t) = s.args.peers_world_timeout() {
                    launch.args(["--world-timeout", &t.to_string()]);
                }
                let cmd = &mut launch.cmd;
                cmd.stdin(Stdio::null()).stdout(self.stderr_file(&log)).stderr(self.stderr_file(&log));
                self.bridges[k] = Child::spawn(cmd)?;
            }
            Proc::World => {
                let resume = s.out.join("world-snapshot.bin").exists() && self.world.child.status().is_some();
                let mut cmd = Command::new(bin("enclose-world"));
                cmd.args(["--run", &s.run, "--run-dir"]).arg(&s.out);
                cmd.arg("--scenario").arg(s.out.join("scenario.toml"));
                cmd.args(["--progress", "--fallback", &s.args.fallback.to_string(), "--clock", &s.args.clock.to_string()]);
                // A real-time world is never held: it has no gates (chaos is refused).
                let gated = s.args.clock == Clock::Lockstep;
                if gated {
                    cmd.arg("--gated");
                }
                if resume {
                    cmd.arg("--resume");
                }
                if s.args.no_timing {
                    cmd.arg("--no-timing");
                }
                if let Some(spec) = s.args.link {
                    cmd.args(["--link", &spec.to_string()]);
                }
                if let Some(x) = s.args.pace {
                    cmd.args(["--pace", &x.to_string()]);
                }
                if let Some(t) = s.args.command_timeout {
                    cmd.args(["--command-timeout", &t.to_string()]);
                }
                cmd.args(["--hung-timeout", &s.args.hung_timeout.to_string()]);
                if s.args.live_wait > 0.0 {
                    // The monitor joins once a viewer came: the world waits that much more.
                    cmd.args(["--connect-timeout", &(30.0 + s.args.live_wait).to_string()]);
                }
                let pipe = || if gated { Stdio::piped() } else { Stdio::null() };
                cmd.env(TRUTH_KEY_VAR, s.key.expose()).stdin(pipe()).stdout(pipe()).stderr(Stdio::inherit());
                let mut child = Child::spawn(&mut cmd)?;
                let (stdin, stdout) = child.pipes();
                self.world = WorldProc { child, to_world: stdin, from_world: stdout.map(|o| line_channel(std::io::BufReader::new(o))) };
                let gates: Vec<Gate> = self.pending.values().flatten().copied().collect();
                self.tell_world(&ToWorld::Plan { gates });
            }
        }
        Ok(())
    }

    fn tell_world(&mut self, m: &ToWorld) {
        let line = serde_json::to_string(m).expect("serializes");
        if let Some(w) = self.world.to_world.as_mut() {
            if writeln!(w, "{line}").and_then(|_| w.flush()).is_err() {
                tracing::warn!("the world's gate pipe is closed");
            }
        }
    }

    /// Carries out the gates of `step`, where the world holds, and releases it (unless
    /// the world itself is killed there).
    fn pass_gate(&mut self, step: u64) -> std::io::Result<()> {
        let actions: Vec<GateAction> = self.pending.remove(&step).unwrap_or_default().iter().map(|g| g.action).collect();
        let mut release = true;
        let mut done = Vec::new();
        for action in settle(&actions) {
            let p = proc_of(action);
            let running = self.child(p).running();
            match decide(action, &self.down, running) {
                Decision::Skip(why) => self.event("skip", p, Some(step), why.into()),
                Decision::Kill => {
                    self.child(p).kill_and_reap();
                    self.event("kill", p, Some(step), "SIGKILL by the chaos schedule".into());
                    done.push(action);
                    if p == Proc::World {
                        release = false;
                        self.world_down_at = Some(step);
                        let down = self.setup.args.chaos.map_or(0.0, |c| c.down);
                        self.world_back = Some(Instant::now() + Duration::from_secs_f64(down));
                    } else {
                        self.down.insert(p);
                    }
                }
                Decision::Start => {
                    self.down.remove(&p);
                    self.start(p)?;
                    self.event("restart", p, Some(step), "chaos schedule".into());
                    done.push(action);
                }
                Decision::Nothing => {}
            }
        }
        if release {
            self.tell_world(&ToWorld::Release { step, done });
        }
        Ok(())
    }

    /// Tells the world that `p` exited on its own, so that a world waiting at a gate for
    /// it to come back stops waiting. Best effort: a world that is gone needs no telling.
    fn tell_world_gone(&mut self, p: Proc) {
        let Some(peer) = peer_of(p) else { return };
        let line = serde_json::to_string(&ToWorld::Gone { peer }).expect("serializes");
        if let Some(w) = self.world.to_world.as_mut() {
            if writeln!(w, "{line}").and_then(|_| w.flush()).is_err() {
                tracing::debug!("{p} exited while the world's gate pipe is closed");
            }
        }
    }

    /// What to do about `p`, which exited with `status` on its own.
    fn exited(&mut self, p: Proc, status: ExitStatus) -> Option<Ended> {
        let policy: RestartPolicy = self.setup.args.restart;
        if status.success() {
            // The world's 0 ends the run; an agent's or the monitor's is the end of the run
            // for it.
            self.given_up.insert(p);
            return (p == Proc::World).then_some(Ended::World(0));
        }
        if !policy.on_failure {
            let what = if p == Proc::World { "the run ends (--restart no)" } else { "not restarted (--restart no)" };
            self.death("exited", p, format!("{status}; {what}"));
            self.given_up.insert(p);
            return (p == Proc::World).then_some(Ended::World(exit_code(status)));
        }
        let n = self.restarts.entry(p).or_insert(0);
        *n += 1;
        if *n > policy.max {
            self.death("gave-up", p, format!("{status}; restart limit {} reached", policy.max));
            self.given_up.insert(p);
            return (p == Proc::World).then_some(Ended::World(exit_code(status)));
        }
        let n = *n;
        self.death("died", p, format!("{status}; restart {n} of {} after {} s", policy.max, policy.backoff));
        self.due.push((Instant::now() + Duration::from_secs_f64(policy.backoff), p));
        None
    }

    /// Runs the swarm until the world ends the run or a termination signal.
    pub fn run(&mut self) -> std::io::Result<Ended> {
        let n = self.agents.len();
        self.start(Proc::Monitor)?;
        for k in 0..self.bridges.len() {
            self.start(Proc::Bridge(k))?;
        }
        for id in RobotId::all(n) {
            self.start(Proc::Agent(id))?;
        }
        self.start(Proc::World)?;
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(Ended::Interrupted);
            }
            let message = match self.world.from_world.as_ref() {
                Some(rx) => match rx.recv_timeout(TICK) {
                    Ok(line) => Some(line),
                    Err(RecvTimeoutError::Timeout) => None,
                    Err(RecvTimeoutError::Disconnected) => {
                        self.world.from_world = None;
                        None
                    }
                },
                None => {
                    std::thread::sleep(TICK);
                    None
                }
            };
            if let Some(line) = message {
                match serde_json::from_str::<ToLauncher>(&line) {
                    Ok(ToLauncher::Held { step }) => self.pass_gate(step)?,
                    Err(e) => tracing::warn!("unreadable line from the world: {line:?}: {e}"),
                }
            }
            if self.world_back.is_some_and(|at| Instant::now() >= at) {
                self.world_back = None;
                self.start(Proc::World)?;
                // At the kill's step: the world's status may be older than the kill.
                let down = self.world_down_at.take();
                self.event("restart", Proc::World, down, "chaos schedule (resumes from its snapshot)".into());
            }
            let now = Instant::now();
            let ready: Vec<Proc> = self.due.iter().filter(|(at, _)| *at <= now).map(|&(_, p)| p).collect();
            self.due.retain(|(at, _)| *at > now);
            for p in ready {
                self.start(p)?;
                let count = self.restarts.get(&p).copied().unwrap_or(0);
                self.event("restart", p, None, format!("after an unexpected exit (restart {count} of {})", self.setup.args.restart.max));
            }
            let procs: Vec<Proc> =
                [Proc::World, Proc::Monitor].into_iter().chain(RobotId::all(n).map(Proc::Agent)).chain((0..self.bridges.len()).map(Proc::Bridge)).collect();
            for p in procs {
                if let Some(status) = self.child(p).try_reap() {
                    self.tell_world_gone(p);
                    if let Some(end) = self.exited(p, status) {
                        return Ok(end);
                    }
                }
            }
        }
    }

    /// After the world ended the run: the monitor writes its outputs (bounded), the
    /// agents leave on the world's end event; then whatever is left is stopped. The
    /// monitor's exit code (None if it did not finish in time).
    pub fn wind_down(&mut self, world_failed: bool) -> Option<i32> {
        let monitor = if self.monitor.running() {
            // A Ctrl-C meanwhile reaches only the launcher: pass it on, so that the monitor
            // stops rendering at once (its summary is already written). A world that failed
            // sends no end of the run: the monitor writes what it checked now, instead of
            // waiting out its world timeout.
            let deadline = Instant::now() + MONITOR_FINISH;
            if world_failed {
                self.monitor.signal(nix::sys::signal::Signal::SIGTERM);
            }
            let mut passed_on = world_failed;
            let s = loop {
                if let Some(s) = self.monitor.wait_for(Duration::from_millis(50)) {
                    break Some(s);
                }
                if !passed_on && self.stop.load(Ordering::Relaxed) {
                    self.monitor.signal(nix::sys::signal::Signal::SIGTERM);
                    passed_on = true;
                }
                if Instant::now() >= deadline {
                    enclose_common::errln!("enclose-launch: the monitor did not finish within {} s", MONITOR_FINISH.as_secs());
                    break None;
                }
            };
            s.map(exit_code)
        } else {
            self.monitor.status().map(exit_code).or(Some(0))
        };
        // After the run's end the agents end on their own; after a failed world they would
        // wait for it to come back: no wait then, they are stopped at once.
        if !world_failed {
            for a in &mut self.agents {
                a.wait_for(Duration::from_secs(5));
            }
            // A host of agents' bridge ends on its own 2 s after its agents (and removes its
            // domain's iceoryx2 files there, as no launcher does): let it.
            for b in self.bridges.iter_mut().skip(1) {
                b.wait_for(HOST_BRIDGE_FINISH);
            }
        }
        self.stop_all(Duration::from_secs(2));
        monitor
    }

    /// Ctrl-C or SIGTERM: the world first (it ends the run, so the monitor writes a
    /// summary of what was done), then everyone: SIGTERM, SIGKILL after `grace`; all reaped.
    pub fn interrupt(&mut self) {
        use nix::sys::signal::Signal;
        self.world.child.signal(Signal::SIGTERM);
        self.world.child.wait_for(Duration::from_secs(3));
        // The world's report reaches a monitor that is following the run within moments;
        // one still waiting for the run to start (or for a report that will not come) is
        // told to write what it has.
        if self.monitor.wait_for(Duration::from_millis(500)).is_none() {
            self.monitor.signal(Signal::SIGTERM);
            self.monitor.wait_for(Duration::from_secs(3));
        }
        self.stop_all(Duration::from_secs(1));
    }

    fn stop_all(&mut self, grace: Duration) {
        use nix::sys::signal::Signal;
        let deadline = Instant::now() + grace;
        for c in self.everyone() {
            c.signal(Signal::SIGTERM);
        }
        for c in self.everyone() {
            c.wait_for(deadline.saturating_duration_since(Instant::now()));
            c.kill_and_reap();
        }
    }

    fn everyone(&mut self) -> impl Iterator<Item = &mut Child> {
        std::iter::once(&mut self.world.child).chain(std::iter::once(&mut self.monitor)).chain(self.agents.iter_mut()).chain(self.bridges.iter_mut())
    }
}

/// The last non-empty line of the file at `path`, without terminal colours, at most 300
/// characters (None: no such file, or nothing in it). Only its last 4 kB are read.
fn last_line(path: &std::path::Path) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(4096))).ok()?;
    let mut bytes = Vec::new();
    f.read_to_end(&mut bytes).ok()?;
    let text = String::from_utf8_lossy(&bytes);
    let line = text.lines().rev().map(str::trim).find(|l| !l.is_empty())?;
    let mut plain = String::with_capacity(line.len());
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // An escape sequence: ESC [ ... letter.
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            plain.push(c);
        }
    }
    Some(plain.chars().take(300).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_line_of_a_stderr_file_comes_without_colours() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.stderr");
        assert_eq!(last_line(&path), None);
        std::fs::write(&path, "first\n\u{1b}[31mERROR\u{1b}[0m listener: Address already in use\n\n").unwrap();
        assert_eq!(last_line(&path).as_deref(), Some("ERROR listener: Address already in use"));
    }
    use GateAction::*;

    /// What the launcher does at one gate, by [`settle`] and [`decide`], the schedule's
    /// down set and the running processes updated as it goes.
    fn at_gate(actions: &[GateAction], down: &mut BTreeSet<Proc>, running: &mut BTreeSet<Proc>) -> Vec<(Proc, Decision)> {
        settle(actions)
            .into_iter()
            .map(|a| {
                let p = proc_of(a);
                let d = decide(a, down, running.contains(&p));
                match d {
                    Decision::Kill => {
                        running.remove(&p);
                        // A killed world comes back on a timer, not at a gate.
                        if p != Proc::World {
                            down.insert(p);
                        }
                    }
                    Decision::Start => {
                        down.remove(&p);
                        running.insert(p);
                    }
                    Decision::Skip(_) | Decision::Nothing => {}
                }
                (p, d)
            })
            .collect()
    }

    #[test]
    fn every_order_of_events_at_a_gate_kills_and_starts_what_it_should() {
        let everyone = || [Proc::World, Proc::Monitor, Proc::Agent(RobotId::nth(1)), Proc::Agent(RobotId::nth(2))].into_iter().collect::<BTreeSet<_>>();
        let (mut down, mut running) = (BTreeSet::new(), everyone());
        assert_eq!(at_gate(&[AgentDown { robot: RobotId::nth(1) }], &mut down, &mut running), vec![(Proc::Agent(RobotId::nth(1)), Decision::Kill)]);
        // Agent 1 back and killed again at once: not started, not killed, still down.
        let same = at_gate(&[AgentUp { robot: RobotId::nth(1) }, AgentDown { robot: RobotId::nth(1) }], &mut down, &mut running);
        assert!(matches!(same[..], [(Proc::Agent(r), Decision::Skip(_))] if r == RobotId::nth(1)), "{same:?}");
        assert!(down.contains(&Proc::Agent(RobotId::nth(1))) && !running.contains(&Proc::Agent(RobotId::nth(1))));
        // Agent 1 back, agent 2 killed.
        let other = at_gate(&[AgentUp { robot: RobotId::nth(1) }, AgentDown { robot: RobotId::nth(2) }], &mut down, &mut running);
        assert_eq!(other, vec![(Proc::Agent(RobotId::nth(1)), Decision::Start), (Proc::Agent(RobotId::nth(2)), Decision::Kill)]);
        // Agent 2 back where the monitor is killed, then the monitor back where the world is.
        let m = at_gate(&[AgentUp { robot: RobotId::nth(2) }, MonitorDown], &mut down, &mut running);
        assert_eq!(m, vec![(Proc::Agent(RobotId::nth(2)), Decision::Start), (Proc::Monitor, Decision::Kill)]);
        let w = at_gate(&[MonitorUp, WorldDown], &mut down, &mut running);
        assert_eq!(w, vec![(Proc::Monitor, Decision::Start), (Proc::World, Decision::Kill)]);
        // A victim that died on its own (restart pending): no kill, and so no return.
        running.remove(&Proc::Agent(RobotId::nth(2)));
        assert!(matches!(at_gate(&[AgentDown { robot: RobotId::nth(2) }], &mut down, &mut running)[..], [(_, Decision::Skip(_))]));
        assert_eq!(at_gate(&[AgentUp { robot: RobotId::nth(2) }], &mut down, &mut running), vec![(Proc::Agent(RobotId::nth(2)), Decision::Nothing)]);
        assert!(down.is_empty(), "{down:?}");
        assert_eq!(
            (peer_of(Proc::Agent(RobotId::nth(3))), peer_of(Proc::World), proc_of(MonitorUp)),
            (Some(Peer::Agent { robot: RobotId::nth(3) }), None, Proc::Monitor)
        );
    }
}
