//! End-to-end: agents on another host. Two network namespaces joined by a veth pair
//! stand for two computers ([`TwoHosts`]); the launcher runs in the first with the world
//! and the monitor, robots 3 to 5's agents and their bridge run in the second (iceoryx2
//! domain "b": no file or memory shared with the world's), and Zenoh carries what
//! crosses, over the link's addresses only. The namespaces go when a test ends, however.

use enclose_common::msg::world_to_agent::SensorReading;
use enclose_monitor::faults::FaultRecord;
use enclose_monitor::summary::Summary;
use enclose_tests::netns::{TwoHosts, ADDRESS_A};
use enclose_tests::{bin, run_bounded, typed_summary, unique_run, wait_for, Guarded};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

const REMOTE: [usize; 3] = [3, 4, 5];

/// One test at a time: each runs a whole swarm on two hosts, and real time shares two
/// cores badly with a second swarm.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn two_hosts() -> TwoHosts {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    assert!(enclose_tests::is_root(), "these tests make network namespaces: run them as root (CI does)");
    TwoHosts::create(NEXT.fetch_add(1, Ordering::Relaxed)).unwrap_or_else(|e| panic!("creating two hosts: {e}"))
}

/// A hosts file putting robots 3 to 5 on host `b`.
fn hosts_file(dir: &Path, hosts: &TwoHosts) -> PathBuf {
    enclose_tests::netns::hosts_file(dir, &REMOTE, &TwoHosts::exec(&hosts.b))
}

/// The launcher, started on host `a`.
fn launcher_on(hosts: &TwoHosts, out: &Path, run: &str, args: &[&str]) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", &hosts.a]).arg(bin("enclose-launch")).args(args).args(["--run", run, "--out"]).arg(out);
    c
}

fn count(path: &Path, needle: &str) -> usize {
    std::fs::read_to_string(path).map(|t| t.matches(needle).count()).unwrap_or(0)
}

/// The bridges' and the world's warnings and joins, for a failed assertion's message.
fn story(dir: &Path) -> String {
    let mut lines = Vec::new();
    for name in ["bridge-world", "bridge-b", "world"] {
        for l in std::fs::read_to_string(dir.join(format!("logs/{name}.jsonl"))).unwrap_or_default().lines() {
            if l.contains("WARN") || l.contains("alive") || l.contains("heard") || l.contains("rejoined") {
                lines.push(format!("{name}: {}", l.chars().take(220).collect::<String>()));
            }
        }
    }
    lines.sort_by(|a, b| a.split("timestamp").nth(1).cmp(&b.split("timestamp").nth(1)));
    lines.join("\n")
}

fn no_files_left(run: &str) {
    let left = enclose_tests::iceoryx_files_of(run);
    assert!(left.is_empty(), "iceoryx2 files of run {run} left: {left:?}");
}

#[test]
fn agents_on_another_host_give_the_one_host_fingerprint() {
    let _one = one_at_a_time();
    let hosts = two_hosts();
    let dir = tempfile::tempdir().unwrap();
    let file = hosts_file(dir.path(), &hosts);
    let args = ["--duration", "1"];
    let (one, split) = (dir.path().join("one-host"), dir.path().join("split"));
    let (run_one, run_split) = (unique_run("one-host"), unique_run("split"));
    let out = run_bounded(&mut launcher_on(&hosts, &one, &run_one, &args), Duration::from_secs(120));
    assert_eq!(out.status.code(), Some(0), "one host: {}", String::from_utf8_lossy(&out.stderr));
    let sent_before = hosts.bytes_sent_a();
    let mut cmd = launcher_on(&hosts, &split, &run_split, &args);
    cmd.arg("--hosts").arg(&file);
    let out = run_bounded(&mut cmd, Duration::from_secs(300));
    assert_eq!(out.status.code(), Some(0), "split: {}", String::from_utf8_lossy(&out.stderr));
    let (a, b) = (typed_summary(&one), typed_summary(&split));
    assert_eq!(b.steps, 10_000);
    assert_eq!(a.fingerprint, b.fingerprint, "the same run, bit for bit, with robots {REMOTE:?} on the other host");
    assert_eq!(b.fallbacks.world_stop_steps, 0, "no remote robot ever waited out");
    let bridge = split.join("logs/bridge-world.jsonl");
    assert_eq!(count(&bridge, "remote agent alive: standing in for it"), REMOTE.len(), "each remote agent joined once");
    for r in REMOTE {
        let log = std::fs::read_to_string(split.join(format!("logs/agent-{r}.jsonl"))).unwrap();
        assert!(log.contains("agent joined the run") && log.contains("run ended"), "robot {r}'s agent joined and heard the end");
    }
    let host_bridge = std::fs::read_to_string(split.join("logs/bridge-b.jsonl")).unwrap();
    assert!(host_bridge.contains("standing in for the world"));
    assert!(host_bridge.contains("the run has ended and its agents here are gone"), "the host's bridge ended on its own");
    assert!(host_bridge.contains("its iceoryx2 files removed"), "and, the last of the run there, removed its domain's files");
    // A reading a remote robot a control step crossed the link (and more besides): TLS
    // and Zenoh only add to a reading's bytes, they never compress them.
    let sent = hosts.bytes_sent_a() - sent_before;
    let readings = 3 * 10_000 * std::mem::size_of::<SensorReading>() as u64;
    assert!(sent >= readings, "{sent} bytes on the link for 30 000 readings of {readings} bytes in all");
    no_files_left(&run_split);
}

#[test]
fn real_time_runs_across_hosts() {
    let _one = one_at_a_time();
    let hosts = two_hosts();
    let dir = tempfile::tempdir().unwrap();
    let file = hosts_file(dir.path(), &hosts);
    let out_dir = dir.path().join("rt");
    let mut cmd = launcher_on(
        &hosts,
        &out_dir,
        &unique_run("rt-split"),
        &["--clock", "realtime,speed=2", "--law", "sampled", "--control-period", "0.01", "--duration", "8"],
    );
    cmd.arg("--hosts").arg(&file);
    let out = run_bounded(&mut cmd, Duration::from_secs(120));
    assert!(matches!(out.status.code(), Some(0 | 1)), "the run ended with a verdict: {}", String::from_utf8_lossy(&out.stderr));
    let s = typed_summary(&out_dir);
    assert_eq!(s.frames_seen, 80_001, "every step integrated and checked");
    assert_eq!((s.violations.collision_robots, s.violations.collision_obstacles), (0, 0));
    let robots = &s.timing.as_ref().expect("timing").robots;
    assert_eq!(robots.len(), 5, "every robot's timing, the remote ones' too");
    for r in robots {
        let (robot, applied) = (r.robot, r.commands_applied);
        // How many of the 800 periods got a command, and how soon the first came, depend
        // on the machine's load (in real time a simulated second is 0.5 s of wall time
        // here, and a late command is refused): scripts/bench_hosts.sh measures them.
        // Here: each robot was driven by its agent.
        assert!(applied > 0, "robot {robot}: no command applied");
        assert!(r.first_command_s.is_some(), "robot {robot}: its first command's time is reported");
    }
}

/// Process ids of the processes whose command line matches `pattern` (pgrep -f).
fn pids(pattern: &str) -> Vec<String> {
    let out = Command::new("pgrep").args(["-f", pattern]).stdout(Stdio::piped()).output().unwrap();
    String::from_utf8_lossy(&out.stdout).split_whitespace().map(String::from).collect()
}

fn kill(pids: &[String]) {
    assert!(!pids.is_empty(), "nothing to kill");
    assert!(Command::new("kill").arg("-KILL").args(pids).status().unwrap().success());
}

/// How a fault run ends.
enum End {
    /// At its end, having checked this many frames.
    OnItsOwn { frames: u64 },
    /// By SIGTERM to the launcher, once the world has stepped this many steps more after
    /// the last rejoin (the remote robots back in the lockstep).
    Interrupted { steps_after: u64 },
}

/// The world's steps so far, from its status file.
fn status_step(dir: &Path) -> u64 {
    std::fs::read_to_string(dir.join("status")).ok().and_then(|t| t.split_whitespace().next().and_then(|s| s.parse().ok())).unwrap_or(0)
}

/// A killed bridge (restarted by the launcher), the link down for 2 s and every agent of
/// the host killed at once, one after the other in a run of `clock`; each survived and
/// reported. Returns the run's summary.
fn three_faults(clock: &[&str], duration: &str, end: End) -> Summary {
    let _one = one_at_a_time();
    let hosts = two_hosts();
    let dir = tempfile::tempdir().unwrap();
    let file = hosts_file(dir.path(), &hosts);
    let out_dir = dir.path().join("faults");
    let run = unique_run("hosts-faults");
    let mut args = clock.to_vec();
    args.extend(["--duration", duration, "--restart", "on-failure,backoff=0.5"]);
    let mut cmd = launcher_on(&hosts, &out_dir, &run, &args);
    cmd.arg("--hosts").arg(&file).stdout(Stdio::null()).stderr(Stdio::null());
    let mut launcher = Guarded::spawn(&mut cmd);
    let (bridge_log, chaos) = (out_dir.join("logs/bridge-world.jsonl"), out_dir.join("chaos.jsonl"));
    let joined = |k: usize| {
        let log = bridge_log.clone();
        move || count(&log, "remote agent alive: standing in for it") >= k * REMOTE.len()
    };
    // After each (re)join, the remote robots back under their agents' commands (the
    // world says so) and then 5 000 steps, before the next fault: each fault is an outage
    // of its own. (Joined is not enough: a link's backlog can keep the commands late for a
    // while after, and the next fault's outage would then be the same one.)
    let world_log = out_dir.join("logs/world.jsonl");
    let answering = |faults: usize| {
        wait_for("the remote robots back under their agents' commands", Duration::from_secs(60), || {
            let log = std::fs::read_to_string(&world_log).unwrap_or_default();
            REMOTE.iter().all(|r| {
                let mine = format!("\"robot\":{r},");
                let events: Vec<bool> = log
                    .lines()
                    .filter(|l| l.contains(&mine))
                    .filter_map(|l| if l.contains("robot back under its own command") { Some(true) } else { l.contains("robot stopped").then_some(false) })
                    .collect();
                events.iter().filter(|&&back| back).count() >= faults && events.last() != Some(&false)
            })
        });
        let from = status_step(&out_dir);
        wait_for("the run going on", Duration::from_secs(30), || status_step(&out_dir) >= from + 5_000);
    };
    wait_for("the remote agents joined", Duration::from_secs(30), joined(1));
    answering(0);

    // 1. The bridge on the agents' host is killed; the launcher starts it again.
    kill(&pids(&format!("enclose-bridge --run {run} --side agents")));
    wait_for("the bridge's restart", Duration::from_secs(20), || count(&chaos, "\"restart\",\"process\":\"bridge-host-1\"") >= 1);
    wait_for("the remote agents back after the bridge's restart", Duration::from_secs(20), joined(2));
    answering(1);

    // 2. The link is cut for 2 s (a pulled cable, on the world's side).
    hosts.set_link(false).unwrap();
    wait_for("the host lost behind the cut link", Duration::from_secs(10), || count(&bridge_log, "host of agents lost") >= 2);
    std::thread::sleep(Duration::from_secs(2)); // the length of the cut, not a synchronisation
    hosts.set_link(true).unwrap();
    wait_for("the remote agents back after the cut", Duration::from_secs(30), joined(3));
    answering(2);

    // 3. Every agent of the host is lost at once; the launcher starts them again.
    kill(&pids(&format!("enclose-agent --robot [345] --run {run} ")));
    wait_for("the agents' restarts", Duration::from_secs(20), || count(&chaos, "\"event\":\"restart\",\"process\":\"agent-") >= REMOTE.len());
    wait_for("the remote agents back after the host's loss", Duration::from_secs(30), joined(4));

    let s = match end {
        End::OnItsOwn { frames } => {
            let status = launcher.wait_for(Duration::from_secs(120)).expect("the run ends on its own");
            assert!(matches!(status.code(), Some(0 | 1)), "the run ended with a verdict, not a failure: {status:?}");
            let s = typed_summary(&out_dir);
            assert_eq!(s.frames_seen, frames, "every step integrated and checked: no hang");
            s
        }
        End::Interrupted { steps_after } => {
            let from = status_step(&out_dir);
            wait_for("the lockstep going on with the remote robots back", Duration::from_secs(60), || status_step(&out_dir) >= from + steps_after);
            assert!(Command::new("kill").args(["-TERM", &launcher.pid().to_string()]).status().unwrap().success());
            let status = launcher.wait_for(Duration::from_secs(30)).expect("the launcher stops on SIGTERM");
            assert_eq!(status.code(), Some(130), "interrupted");
            let s = typed_summary(&out_dir);
            // Frames 0 to steps - 1 at least (the interrupted world may not send its last).
            let (seen, steps) = (s.frames_seen, s.steps);
            assert!(seen >= steps && s.unchecked_gaps.is_empty(), "every step done was checked: {seen} frames, {steps} steps");
            s
        }
    };
    assert_eq!((s.violations.collision_robots, s.violations.collision_obstacles), (0, 0), "no true collision");
    // A command whose certificate ran out before the next came (real time's jitter) is an
    // outage too, of any robot, ended by the next command: about the world's watchdog of
    // 5 control periods, longer when a loaded machine did not run an agent for a while
    // (a local robot's 526 steps, 5.3 periods, in one suite run). The faults' outages last
    // seconds (over 7 000 steps at 0.01 s): in real time an outage is a fault's when it is
    // longer than 0.25 s of the run, 25 periods here, which no scheduling hiccup of this
    // size reaches. (In lockstep no command comes late: the watchdog is the bound.)
    let period = clock.iter().position(|a| *a == "--control-period").map(|i| clock[i + 1].parse::<f64>().unwrap()).unwrap();
    let bound = if clock.contains(&"realtime") { (5.0 * period).max(0.25) } else { 5.0 * period };
    let of_a_fault = |f: &&FaultRecord| f.outage_steps as f64 * 1e-4 > bound; // the paper step, 1e-4 s
    let faults: Vec<&FaultRecord> = s.faults.iter().filter(of_a_fault).collect();
    for r in REMOTE {
        let outages: Vec<&&FaultRecord> = faults.iter().filter(|f| f.robot.get() as usize == r).collect();
        assert!(outages.len() >= 3, "robot {r}: an outage for each of the three faults, got {outages:?}\n{}", story(&out_dir));
        assert!(outages.iter().all(|o| o.resumed_t.is_some()), "robot {r} resumed after each: {outages:?}");
    }
    assert!(faults.iter().all(|f| REMOTE.contains(&(f.robot.get() as usize))), "the local robots were never out: {faults:?}");
    no_files_left(&run);
    s
}

#[test]
fn a_killed_bridge_a_cut_link_and_a_lost_host_are_survived_and_reported() {
    // Real time: an outage lasts as long in the run as on the wall clock.
    three_faults(&["--clock", "realtime", "--law", "sampled", "--control-period", "0.01"], "40", End::OnItsOwn { frames: 400_001 });
}

#[test]
fn lockstep_across_hosts_survives_the_same_faults_without_a_hang() {
    // Lockstep: the world runs on without the absent robots as fast as it can, so an
    // outage is long in simulated time and the run's end is a SIGTERM once the lockstep
    // has gone on with the remote robots back (10 000 steps, about 1 s across).
    let s = three_faults(&["--control-period", "0.001"], "2000", End::Interrupted { steps_after: 10_000 });
    assert!(s.steps > 10_000);
}

#[test]
fn bad_hosts_input_is_refused_naming_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("z.json5"), "{ mode: \"peer\" }").unwrap();
    let hosts = dir.path().join("hosts.toml");
    std::fs::write(&hosts, "[world]\nzenoh = \"z.json5\"\n[[host]]\nname = \"b\"\nrobots = [4, 9]\nexec = [\"ssh\", \"b\"]\nzenoh = \"z.json5\"\n").unwrap();
    let launch = |extra: &[&str]| {
        let mut c = Command::new(bin("enclose-launch"));
        c.arg("--hosts").arg(&hosts).args(["--duration", "0.01", "--run", &unique_run("bad-hosts"), "--out"]).arg(dir.path().join("run")).args(extra);
        run_bounded(&mut c, Duration::from_secs(30))
    };
    let out = launch(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("hosts.toml") && err.contains("robot 9 is not in the scenario (robots 1 to 5)"), "{err}");
    let out = launch(&["--in-process"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--hosts needs the distributed mode"));
    // The bridge itself: a missing Zenoh file and a bad robot list are named.
    let bridge = |args: &[&str]| {
        run_bounded(
            Command::new(bin("enclose-bridge")).args(["--run", &unique_run("bad-bridge"), "--run-dir"]).arg(dir.path()).args(args),
            Duration::from_secs(30),
        )
    };
    let out = bridge(&["--side", "world", "--robots", "3-5", "--zenoh-config", "/nonexistent/zenoh.json5"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("/nonexistent/zenoh.json5"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = bridge(&["--side", "agents", "--host", "b", "--robots", "0", "--zenoh-config", "/nonexistent/zenoh.json5"]);
    assert!(
        !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--robots must list robot numbers from 1"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = bridge(&["--side", "agents", "--robots", "4", "--zenoh-config", "/nonexistent/zenoh.json5"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--side agents needs --host NAME"));
    // Credentials: the world's bridge must know each host's robots, the files must be
    // there, and only endpoints it can authenticate are taken.
    let zenoh = dir.path().join("z.json5");
    let out = bridge(&["--side", "world", "--robots", "3-5", "--credentials", "/nonexistent", "--zenoh-config", zenoh.to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("needs a --peer NAME=LIST"), "{}", String::from_utf8_lossy(&out.stderr));
    for (args, want) in [
        (&["--side", "world", "--robots", "3-5", "--peer", "b=3-4", "--peer", "b=5"][..], "host \"b\" is given twice"),
        (&["--side", "world", "--robots", "3-5", "--peer", "world=3-5"][..], "is the world's host's"),
        (&["--side", "agents", "--host", "world", "--robots", "3-5"][..], "is the world's host's"),
    ] {
        let out = bridge(&[args, &["--zenoh-config", zenoh.to_str().unwrap()]].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.code() == Some(2) && err.contains(want), "{args:?}: {err}");
    }
    let secured = |credentials: &Path, zenoh: &Path| {
        bridge(&[
            "--side",
            "world",
            "--robots",
            "3-5",
            "--peer",
            "b=3-5",
            "--credentials",
            credentials.to_str().unwrap(),
            "--zenoh-config",
            zenoh.to_str().unwrap(),
        ])
    };
    let out = secured(Path::new("/nonexistent"), &zenoh);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("/nonexistent/ca.pem does not exist"), "{err}");
    let credentials = dir.path().join("credentials");
    let made = run_bounded(Command::new(bin("enclose-launch")).arg("--make-credentials").arg(&credentials).arg("--hosts").arg(&hosts), Duration::from_secs(30));
    assert_eq!(made.status.code(), Some(0), "{}", String::from_utf8_lossy(&made.stderr));
    let udp = dir.path().join("udp.json5");
    std::fs::write(&udp, "{ mode: \"peer\", listen: { endpoints: [\"udp/0.0.0.0:7447\"] } }").unwrap();
    let out = secured(&credentials, &udp);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("udp.json5") && err.contains("\"udp/0.0.0.0:7447\": only tcp/"), "{err}");
}

#[test]
fn a_second_bridge_for_a_host_or_one_beside_the_world_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let zenoh = dir.path().join("alone.json5");
    // No endpoints, no scouting: a session that talks to no one.
    std::fs::write(&zenoh, "{ mode: \"peer\", listen: { endpoints: [] }, scouting: { multicast: { enabled: false } } }").unwrap();
    let run = unique_run("two-bridges");
    let bridge = || {
        let mut c = Command::new(bin("enclose-bridge"));
        c.args(["--run", &run, "--side", "agents", "--host", "b", "--robots", "4,5", "--zenoh-config"]).arg(&zenoh).arg("--run-dir").arg(dir.path());
        c.stdout(Stdio::null()).stderr(Stdio::piped());
        c
    };
    let mut first = Guarded::spawn(&mut bridge());
    let log = dir.path().join("logs/bridge-b.jsonl");
    wait_for("the first bridge up", Duration::from_secs(20), || count(&log, "standing in for the world") >= 1);
    let out = run_bounded(&mut bridge(), Duration::from_secs(30));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a second bridge for the host is refused");
    assert!(err.contains("already have a publisher in this IPC domain") && err.contains("ENCLOSE_IPC_DOMAIN"), "{err}");
    let _ = first.wait_for(Duration::ZERO);
    enclose_tests::remove_run_leftovers(&run);
}

#[test]
fn the_run_s_end_reaches_a_host_whose_agents_are_all_gone() {
    // The world-side bridge hears the world's end on every carried robot's wake-ups, not
    // only those of robots whose agents are there: a host that lost them all is told too,
    // and its bridge ends on its own.
    let _one = one_at_a_time();
    let hosts = two_hosts();
    let dir = tempfile::tempdir().unwrap();
    let file = hosts_file(dir.path(), &hosts);
    let out_dir = dir.path().join("gone");
    let run = unique_run("hosts-gone");
    let mut cmd = launcher_on(&hosts, &out_dir, &run, &["--duration", "2"]);
    cmd.arg("--hosts").arg(&file).stdout(Stdio::null()).stderr(Stdio::null());
    let mut launcher = Guarded::spawn(&mut cmd);
    let bridge_log = out_dir.join("logs/bridge-world.jsonl");
    wait_for("the remote agents joined", Duration::from_secs(30), || count(&bridge_log, "remote agent alive: standing in for it") >= REMOTE.len());
    kill(&pids(&format!("enclose-agent --robot [345] --run {run} ")));
    let status = launcher.wait_for(Duration::from_secs(120)).expect("the run ends on its own");
    assert!(matches!(status.code(), Some(0 | 1)), "{status:?}");
    let s = typed_summary(&out_dir);
    assert_eq!(s.frames_seen, 20_001, "every step checked");
    let host_bridge = std::fs::read_to_string(out_dir.join("logs/bridge-b.jsonl")).unwrap();
    assert_eq!(host_bridge.matches("the run ended: told the agent").count(), REMOTE.len(), "each robot's end reached the host");
    assert!(host_bridge.contains("the run has ended and its agents here are gone"), "the host's bridge ended on its own");
    no_files_left(&run);
}

/// An intruder on the other host: a bridge for host `host` (robots 3 to 5) in an iceoryx2
/// domain of its own (`domain`), whose Zenoh configuration is `zenoh` and whose
/// credentials are `credentials` (None: none), with its log and stderr in `log_dir`.
struct Intruder<'a> {
    what: &'a str,
    host: &'a str,
    zenoh: &'a Path,
    credentials: Option<&'a Path>,
}

impl Intruder<'_> {
    fn spawn(&self, hosts: &TwoHosts, run: &str, domain: &str, log_dir: &Path) -> Guarded {
        std::fs::create_dir_all(log_dir).unwrap();
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &hosts.b]).arg(bin("enclose-bridge"));
        c.args(["--run", run, "--side", "agents", "--host", self.host, "--robots", "3-5", "--world-timeout", "3", "--zenoh-config"]).arg(self.zenoh);
        if let Some(dir) = self.credentials {
            c.arg("--credentials").arg(dir);
        }
        let err = std::fs::File::create(log_dir.join("stderr")).unwrap();
        c.arg("--run-dir").arg(log_dir).env(enclose_bus::IPC_DOMAIN_VAR, domain).stdout(Stdio::null()).stderr(err);
        Guarded::spawn(&mut c)
    }
}

/// A credentials directory `dir` with `ca.pem` from `ca` and host `name`'s certificate
/// and key from host `from`'s in `certificate`.
fn mixed_credentials(dir: &Path, ca: &Path, certificate: &Path, from: &str, name: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::copy(ca.join("ca.pem"), dir.join("ca.pem")).unwrap();
    std::fs::copy(certificate.join(format!("{from}.pem")), dir.join(format!("{name}.pem"))).unwrap();
    std::fs::copy(certificate.join(format!("{from}.key")), dir.join(format!("{name}.key"))).unwrap();
    dir.to_path_buf()
}

/// The links between hosts run over QUIC with mutual TLS and the run's own credentials,
/// and each host may say only what is its own. Intruders on host b that would say host
/// b's agents are all gone (as a forged heartbeat did before), all while the run goes:
///
/// - over plain TCP, or over QUIC without credentials or with another run's: they hear
///   nothing and give up on a silent world;
/// - trusting the run's authority (so that only the world's check of their certificate
///   can stop them), without a certificate or with another run's: likewise;
/// - with the run's own host-b certificate but as host c: its link opens (it is host b's
///   to use), but the access control lets nothing of host c's reach the world.
///
/// The run is the one-host run, bit for bit, and no remote robot ever waited.
#[test]
fn a_peer_without_the_run_s_credentials_hears_nothing_and_changes_nothing() {
    let _one = one_at_a_time();
    let hosts = two_hosts();
    let dir = tempfile::tempdir().unwrap();
    let file = hosts_file(dir.path(), &hosts);
    // Long enough for every intruder to try while it runs.
    let args = ["--duration", "20"];
    let (one, split) = (dir.path().join("one-host"), dir.path().join("split"));
    let (run_one, run) = (unique_run("tls-one"), unique_run("tls-split"));
    let out = run_bounded(&mut launcher_on(&hosts, &one, &run_one, &args), Duration::from_secs(240));
    assert_eq!(out.status.code(), Some(0), "one host: {}", String::from_utf8_lossy(&out.stderr));
    let mut cmd = launcher_on(&hosts, &split, &run, &args);
    let err = std::fs::File::create(dir.path().join("launcher.err")).unwrap();
    cmd.arg("--hosts").arg(&file).stdout(Stdio::null()).stderr(err);
    let mut launcher = Guarded::spawn(&mut cmd);
    let bridge_log = split.join("logs/bridge-world.jsonl");
    wait_for("the remote agents joined", Duration::from_secs(60), || count(&bridge_log, "remote agent alive: standing in for it") >= REMOTE.len());
    let run_credentials = split.join("credentials");
    assert!(run_credentials.join("ca.pem").is_file() && run_credentials.join("b.key").is_file(), "the run made its credentials");
    // Another run's credentials: a certificate of host b, of an authority this run does not know.
    let other = dir.path().join("other-credentials");
    let made = run_bounded(Command::new(bin("enclose-launch")).arg("--make-credentials").arg(&other).arg("--hosts").arg(&file), Duration::from_secs(30));
    assert_eq!(made.status.code(), Some(0), "{}", String::from_utf8_lossy(&made.stderr));
    // Host b's Zenoh configuration as it is (plain TCP: the world no longer listens
    // there), as the run's hosts use it (QUIC), and QUIC trusting the run's authority
    // without a certificate of its own.
    let plain = dir.path().join("zenoh-b.json5");
    let quic = dir.path().join("zenoh-b-quic.json5");
    std::fs::write(&quic, std::fs::read_to_string(&plain).unwrap().replace("tcp/", "quic/")).unwrap();
    let trusting = dir.path().join("zenoh-b-trusting.json5");
    let ca = run_credentials.join("ca.pem");
    std::fs::write(
        &trusting,
        format!(
            r#"{{ mode: "peer", listen: {{ endpoints: [] }}, connect: {{ endpoints: ["quic/{ADDRESS_A}:7447"] }}, scouting: {{ multicast: {{ enabled: false }} }}, transport: {{ link: {{ tls: {{ root_ca_certificate: "{}" }} }} }} }}"#,
            ca.display()
        ),
    )
    .unwrap();
    let foreign_certificate = mixed_credentials(&dir.path().join("trusting-other"), &run_credentials, &other, "b", "b");
    let as_c = mixed_credentials(&dir.path().join("as-c"), &run_credentials, &run_credentials, "b", "c");
    let shut_out = [
        Intruder { what: "plain TCP, no credentials", host: "b", zenoh: &plain, credentials: None },
        Intruder { what: "QUIC, no credentials", host: "b", zenoh: &quic, credentials: None },
        Intruder { what: "QUIC, another run's credentials", host: "b", zenoh: &quic, credentials: Some(&other) },
        Intruder { what: "QUIC trusting the run's authority, no certificate", host: "b", zenoh: &trusting, credentials: None },
        Intruder { what: "QUIC trusting the run's authority, another run's certificate", host: "b", zenoh: &plain, credentials: Some(&foreign_certificate) },
    ];
    let host_c = Intruder { what: "the run's host-b certificate as host c", host: "c", zenoh: &plain, credentials: Some(&as_c) };
    let logs = |i: usize| dir.path().join(format!("intruder-{i}"));
    let mut running: Vec<Guarded> =
        shut_out.iter().chain([&host_c]).enumerate().map(|(i, x)| x.spawn(&hosts, &run, &format!("intruder{i}"), &logs(i))).collect();
    for (i, x) in shut_out.iter().enumerate() {
        let status = running[i].wait_for(Duration::from_secs(60)).unwrap_or_else(|| panic!("{}: it gives up on its own", x.what));
        let err = std::fs::read_to_string(logs(i).join("stderr")).unwrap_or_default();
        assert!(!status.success() && err.contains("nothing from the world's host"), "{}: it hears nothing and gives up: {err}", x.what);
        let log = std::fs::read_to_string(logs(i).join("logs/bridge-b.jsonl")).unwrap_or_default();
        assert!(!log.contains("brief published"), "{}: no brief reached it", x.what);
    }
    let said = || std::fs::read_to_string(dir.path().join("launcher.err")).unwrap_or_default().lines().rev().take(20).collect::<Vec<_>>().join("\n");
    let status = launcher.wait_for(Duration::from_secs(240)).unwrap_or_else(|| panic!("the run ends on its own: {}\n{}", story(&split), said()));
    assert_eq!(status.code(), Some(0), "{}\n{}", story(&split), said());
    // Host c's link opened (the world's briefs for host b's robots may reach it), but its
    // heartbeat, which the world's bridge would drop and count, never got through.
    let c = shut_out.len();
    running[c].wait_for(Duration::from_secs(60)).unwrap_or_else(|| panic!("{}: it ends with the run", host_c.what));
    let c_log = std::fs::read_to_string(logs(c).join("logs/bridge-c.jsonl")).unwrap_or_default();
    assert!(c_log.contains("brief published"), "{}: its link opened, it heard host b's briefs: {c_log}", host_c.what);
    let (a, b) = (typed_summary(&one), typed_summary(&split));
    assert_eq!(a.fingerprint, b.fingerprint, "the same run, bit for bit: {}", story(&split));
    assert_eq!(b.fallbacks.world_stop_steps, 0, "no remote robot ever waited out: {}", story(&split));
    assert_eq!(count(&bridge_log, "host of agents lost"), 0, "{}", story(&split));
    let heard_c = b.dropped_messages.keys().filter(|k| k.contains("liveness")).cloned().collect::<Vec<_>>();
    assert!(heard_c.is_empty(), "nothing of host c's reached the world: {heard_c:?}");
    no_files_left(&run);
}

/// What a bridge drops is in summary.json, under its name: a hostile program on host b
/// answers robot 3's first 20 readings with bad commands; host b's bridge carries them as
/// bytes, the world's bridge drops the 20 naming robot 999 on robot 3's key, and the world
/// drops the rest (another version, a past step, not finite).
#[test]
fn what_a_bridge_drops_is_counted_in_the_summary() {
    let _one = one_at_a_time();
    let hosts = two_hosts();
    let dir = tempfile::tempdir().unwrap();
    let file = hosts_file(dir.path(), &hosts);
    let out_dir = dir.path().join("run");
    let run = unique_run("hosts-drops");
    let mut cmd = launcher_on(&hosts, &out_dir, &run, &["--duration", "5"]);
    let err = std::fs::File::create(dir.path().join("launcher.err")).unwrap();
    cmd.arg("--hosts").arg(&file).stdout(Stdio::null()).stderr(err);
    let mut launcher = Guarded::spawn(&mut cmd);
    wait_for("the remote agents joined", Duration::from_secs(60), || {
        count(&out_dir.join("logs/bridge-world.jsonl"), "remote agent alive: standing in for it") >= REMOTE.len()
    });
    let mut inject = Command::new("ip");
    inject.args(["netns", "exec", &hosts.b]).arg(bin("enclose-inject")).args([
        "--commands-only",
        "--robot",
        "3",
        "--count",
        "20",
        "--timeout",
        "120",
        "--run",
        &run,
    ]);
    inject.arg("--run-dir").arg(&out_dir).env(enclose_bus::IPC_DOMAIN_VAR, "b");
    let out = run_bounded(&mut inject, Duration::from_secs(150));
    assert!(out.status.success(), "injector: {}", String::from_utf8_lossy(&out.stderr));
    let said = || std::fs::read_to_string(dir.path().join("launcher.err")).unwrap_or_default();
    let status = launcher.wait_for(Duration::from_secs(120)).unwrap_or_else(|| panic!("the run ends on its own: {}", said()));
    assert!(matches!(status.code(), Some(0 | 1)), "{status:?}: {}", said());
    let s = typed_summary(&out_dir);
    let dropped = &s.dropped_messages;
    assert_eq!(dropped.get("bridge-world/command_naming_another_robot"), Some(&20), "{dropped:?}");
    assert!(dropped.get("wrong_version").copied().unwrap_or(0) >= 20 && dropped.get("non_finite_command").copied().unwrap_or(0) >= 40, "{dropped:?}");
    let left: Vec<String> = std::fs::read_dir(out_dir.join("dropped")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(left.iter().any(|f| f.starts_with("bridge-b.") && f.ends_with(".json")), "host b's bridge left its counts too: {left:?}");
    no_files_left(&run);
}
