//! Multi-process fault tests: agent killed and restarted, duplicate agent, parallel runs,
//! launcher SIGTERM, and a run right after a SIGKILL of everything. Each test uses its
//! own run name, bounds every wait and kills what it started.

use enclose_monitor::summary::Summary;
use enclose_tests::swarm::{agent, finish, launcher, monitor, processes_of, start, truth_key, wait_for_log, wait_until_running, wait_until_step, world, Swarm};
use enclose_tests::{bin, run_bounded, typed_summary, unique_run, Guarded};
use std::collections::BTreeMap;
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn killed_agent_is_stopped_without_stalling_the_others_and_rejoins() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = start(dir.path(), "20");
    wait_until_step(dir.path(), 3_000);
    let pid = s.agents[2].pid();
    assert!(Command::new("kill").args(["-KILL", &pid.to_string()]).status().unwrap().success());
    s.agents[2].wait_for(Duration::from_secs(5)).expect("killed agent reaped");
    // The world notices the dead agent (its dead-node check) before the new one starts.
    wait_for_log(dir.path(), "world.jsonl", "agent gone");
    s.agents[2] = agent(&s.run, dir.path(), 3);
    finish(s);
    let v = typed_summary(dir.path());
    let outages = &v.fallbacks.outages;
    assert_eq!(outages.len(), 1, "{outages:?}");
    let o = &outages[0];
    assert_eq!(o.robot.get(), 3);
    assert_eq!(o.reason, "agent_absent", "detected as dead, not as a timeout every step");
    let steps = o.last_step - o.first_step + 1;
    assert_eq!(v.fallbacks.world_stop_steps, steps);
    // Had the world waited out its hung bound on the dead agent, the outage would be an
    // "agent_hung" one: the "agent_absent" outage above says the death was noticed at
    // once (and no wall-clock bound that a busy machine could miss).
    assert!(o.last_step < 200_000, "the restarted agent rejoined before the end");
    assert_eq!(v.frames_seen, 200_001);
    // Back in formation by the end: the restarted agent re-seeded its funnel and recovered.
    let e_alpha = &v.final_errors.e_alpha;
    for e in &e_alpha[..4] {
        assert!(e.abs() < 0.01, "{e_alpha:?}");
    }
    let log = std::fs::read_to_string(dir.path().join("logs/world.jsonl")).unwrap();
    assert!(log.contains("agent gone") && log.contains("agent rejoined"));
    assert_recovered_without_collision(&v);
}

/// Waits (bounded) until the launcher's `chaos.jsonl` in `dir` has an event `event`.
fn wait_for_event(dir: &std::path::Path, event: &str) {
    let deadline = Instant::now() + Duration::from_secs(20);
    let needle = format!("\"event\":\"{event}\"");
    while !std::fs::read_to_string(dir.join("chaos.jsonl")).is_ok_and(|t| t.contains(&needle)) {
        assert!(Instant::now() < deadline, "no {event:?} event in chaos.jsonl within 20 s");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Every outage in the summary's `faults` ended with the robot back inside (6), (11) and
/// (14) (`recovery_seconds` set, from ground truth), and no true collision happened.
fn assert_recovered_without_collision(v: &Summary) {
    let faults = &v.faults;
    assert!(!faults.is_empty(), "the outage is timed from ground truth: {v:#?}");
    for f in faults {
        assert!(f.recovery_seconds.is_some(), "recovered inside (6), (11), (14): {f:?}");
        assert_eq!(f.collision_steps, 0, "{f:?}");
    }
    // No contact of any disc with any other, at a step or between two.
    assert_eq!(v.violations.collisions(), 0, "{:?}", v.violations);
}

/// A second agent for a robot is refused, whatever its `TMPDIR` (the claim lives among the
/// run's own files), and the claims go with the run's files when it ends.
#[test]
fn a_second_agent_for_a_robot_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let elsewhere = tempfile::tempdir().unwrap();
    let s = start(dir.path(), "3");
    wait_until_running(dir.path());
    for tmp in [None, Some(elsewhere.path())] {
        let mut agent = Command::new(bin("enclose-agent"));
        agent.args(["--robot", "2", "--run", &s.run, "--run-dir"]).arg(dir.path());
        if let Some(t) = tmp {
            agent.env("TMPDIR", t);
        }
        let out = run_bounded(&mut agent, Duration::from_secs(20));
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("robot 2") && err.contains("already has a live agent"), "TMPDIR {tmp:?}: {err}");
    }
    let prefix = format!("iox2_enclose_{}.", s.run);
    let files = || -> Vec<String> {
        std::fs::read_dir("/dev/shm").unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.starts_with(&prefix)).collect()
    };
    assert!(files().iter().any(|n| n.ends_with("claim-robot-2.lock")), "the claim is among the run's files: {:?}", files());
    finish(s);
    assert_eq!(typed_summary(dir.path()).fallbacks.world_stop_steps, 0, "the running agent was not disturbed");
    assert!(files().is_empty(), "the run's clean-up removes the claims with its files: {:?}", files());
}

#[test]
fn two_runs_at_once_do_not_see_each_other() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let x = start(a.path(), "1");
    let y = start(b.path(), "1");
    finish(x);
    finish(y);
    let (sx, sy) = (typed_summary(a.path()), typed_summary(b.path()));
    assert_eq!(sx.fingerprint, sy.fingerprint, "same scenario, same trajectory");
    for s in [&sx, &sy] {
        assert_eq!(s.frames_seen, 10_001);
        assert_eq!(s.fallbacks.world_stop_steps, 0);
        assert_eq!(s.dropped_messages, BTreeMap::new());
    }
}

#[test]
fn launcher_sigterm_stops_everything() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("term");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "200", "--out"]).arg(dir.path()));
    wait_until_running(dir.path());
    wait_until_step(dir.path(), 2_000);
    assert!(processes_of(&run).len() >= 7, "world, monitor and 5 agents run: {:?}", processes_of(&run));
    // (How fast it stops is a figure for a bench, not a test: the bound is only a bound.)
    assert!(Command::new("kill").args(["-TERM", &l.pid().to_string()]).status().unwrap().success());
    let status = l.wait_for(Duration::from_secs(60)).expect("launcher exits");
    assert!(!status.success());
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    // What was done is on disk: the monitor wrote a (partial) summary and a readable record.
    if !dir.path().join("summary.json").exists() {
        let log = |f: &str| std::fs::read_to_string(dir.path().join("logs").join(f)).unwrap_or_default();
        panic!(
            "no summary.json; monitor.stderr:\n{}\nmonitor.jsonl:\n{}\nworld.jsonl tail:\n{}",
            log("monitor.stderr"),
            log("monitor.jsonl"),
            log("world.jsonl").lines().rev().take(5).collect::<Vec<_>>().join("\n")
        );
    }
    let s = typed_summary(dir.path());
    assert!(s.frames_seen > 0);
    assert_eq!(s.verdict, "incomplete", "a run stopped early never passes");
    enclose_monitor::record::read_record(&dir.path().join("record.bin")).unwrap();
}

/// A world that dies (SIGKILL: nothing of it runs after) ends the run at once: the
/// launcher names it and its signal on stderr, exits 128 + 9, leaves no process behind, and
/// the summary says "crashed", with what was checked and the death among its events.
#[test]
fn a_world_that_dies_is_named_and_the_summary_says_crashed() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("crash");
    let stderr = std::fs::File::create(dir.path().join("launch.stderr")).unwrap();
    let out = dir.path().join("run");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "200", "--out"]).arg(&out).stderr(stderr));
    wait_until_running(&out);
    wait_until_step(&out, 2_000);
    let world = processes_of(&run).into_iter().find(|p| p.contains("enclose-world")).expect("the world runs");
    let pid = world.split_whitespace().next().unwrap();
    assert!(Command::new("kill").args(["-KILL", pid]).status().unwrap().success());
    let status = l.wait_for(Duration::from_secs(60)).expect("launcher exits");
    assert_eq!(status.code(), Some(128 + 9), "the world's signal in the exit code");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    let said = std::fs::read_to_string(dir.path().join("launch.stderr")).unwrap();
    assert!(said.contains("enclose-launch: world died: signal: 9 (SIGKILL)"), "{said}");
    let s = typed_summary(&out);
    assert_eq!(s.verdict, "crashed", "{:?}", s.chaos_events);
    assert!(s.frames_seen >= 2_000, "what was checked is kept");
    let deaths: Vec<_> = s.chaos_events.iter().filter(|e| e["event"] == "exited").collect();
    assert_eq!(deaths.len(), 1, "{deaths:?}");
    assert_eq!(deaths[0]["process"], "world");
    let (text, pass) = enclose_monitor::show::summary_text(&out).unwrap();
    assert!(!pass && text.contains("DIED: world at t = ") && text.contains("verdict: CRASHED"), "{text}");
}

/// Ctrl-C as soon as the monitor is up, before (or as) the world starts stepping: the run
/// directory still gets a summary, incomplete, saying how much was checked.
#[test]
fn an_interrupt_at_the_start_still_leaves_a_summary() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("early");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "200", "--out"]).arg(dir.path()));
    let log = dir.path().join("logs/monitor.jsonl");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !log.exists() {
        assert!(Instant::now() < deadline, "the monitor did not start within 120 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(Command::new("kill").args(["-INT", &l.pid().to_string()]).status().unwrap().success());
    let status = l.wait_for(Duration::from_secs(30)).expect("launcher exits");
    assert_eq!(status.code(), Some(130));
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    let s = typed_summary(dir.path());
    assert_eq!(s.verdict, "incomplete", "{s:#?}");
}

#[test]
fn a_run_right_after_sigkill_of_everything_needs_no_cleanup() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = start(dir.path(), "200");
    wait_until_running(dir.path());
    for g in s.agents.iter_mut().chain([&mut s.world, &mut s.monitor]) {
        let _ = Command::new("kill").args(["-KILL", &g.pid().to_string()]).status();
        g.wait_for(Duration::from_secs(5)).expect("reaped");
    }
    // Same run name, stale shared memory and lock files left behind: a new run works.
    let again = tempfile::tempdir().unwrap();
    let (run, key) = (s.run.clone(), truth_key());
    let monitor = monitor(&run, &key, again.path());
    let agents = (1..=5).map(|i| agent(&run, again.path(), i)).collect();
    let world = world(&run, &key, again.path(), "1", &[]);
    finish(Swarm { run, key, monitor, agents, world });
    let v = typed_summary(again.path());
    assert_eq!(v.verdict, "pass");
    assert_eq!(v.frames_seen, 10_001);
}

#[test]
fn killed_monitor_is_replaced_and_the_record_stays_readable() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = start(dir.path(), "20");
    wait_until_running(dir.path());
    // Let the monitor write a checkpoint (every 10 000 steps) before killing it.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !dir.path().join("monitor-state.bin").exists() {
        assert!(Instant::now() < deadline, "no checkpoint written");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Frames checked after the checkpoint are lost with the monitor.
    wait_until_step(dir.path(), 14_000);
    let _ = Command::new("kill").args(["-KILL", &s.monitor.pid().to_string()]).status();
    s.monitor.wait_for(Duration::from_secs(5)).expect("reaped");
    let before = enclose_monitor::record::read_record(&dir.path().join("record.bin")).unwrap();
    let frames_before = before.entries.len();
    assert!(frames_before > 2, "the killed monitor's record is readable");
    // The world notices the lost monitor before a new one starts.
    wait_for_log(dir.path(), "world.jsonl", "monitor lost");
    s.monitor = monitor(&s.run, &s.key, dir.path());
    finish(s);
    let v = typed_summary(dir.path());
    let gaps = &v.unchecked_gaps;
    assert!(!gaps.is_empty(), "the steps nobody checked are reported: {v:#?}");
    let unchecked: u64 = gaps.iter().map(|g| g.last_step - g.first_step + 1).sum();
    assert_eq!(v.frames_seen + unchecked, 200_001, "every step is either checked or reported");
    assert_eq!(v.verdict, "fail", "a run with unchecked steps cannot pass");
    let after = enclose_monitor::record::read_record(&dir.path().join("record.bin")).unwrap();
    assert!(after.entries.len() > frames_before);
    let starts = after.entries.iter().filter(|e| matches!(e, enclose_monitor::record::Entry::Start { .. })).count();
    assert_eq!(starts, 2, "the new monitor appended to the same record");
    assert!(matches!(after.entries.last(), Some(enclose_monitor::record::Entry::End(_))));
}

#[test]
fn chaos_schedule_kills_and_restarts_agents_and_every_outage_is_timed() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("chaos");
    let mut l = Guarded::spawn(
        launcher()
            .args([
                "--run",
                &run,
                "--duration",
                "22",
                "--chaos",
                // Kills at 4, 8 and 12 s; the last restarted agent has 9 s to recover.
                "kill-every=4s,down=1s,seed=3,until=13s",
                "--fallback",
                "hold",
                "--out",
            ])
            .arg(dir.path()),
    );
    l.wait_for(Duration::from_secs(240)).expect("launcher finishes");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    let v = typed_summary(dir.path());
    let events = &v.chaos_events;
    let kills = events.iter().filter(|e| e["event"] == "kill").count();
    let restarts = events.iter().filter(|e| e["event"] == "restart").count();
    assert!(kills == 3 && restarts == 3, "{events:?}");
    let faults = &v.faults;
    assert_eq!(faults.len(), 3, "{faults:?}");
    for f in faults {
        assert!(f.outage_steps >= 10_000, "down for at least 1 simulated second: {f:?}");
    }
    assert_eq!(v.frames_seen, 220_001);
    // A held robot moves on inputs no certificate covers: reported as such.
    let held = v.fallbacks.uncertified_hold_steps;
    assert!(held > 0, "{:?}", v.fallbacks);
    assert_recovered_without_collision(&v);
}

#[test]
fn with_the_stop_fallback_no_robot_is_driven_into_a_stopped_one() {
    // The default fallback: a killed agent's robot stands still for 3 s while the
    // formation moves on; the robot behind cannot see it with the paper's sensing, only
    // with its proximity sensor.
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("chaos-stop");
    let mut l =
        Guarded::spawn(launcher().args(["--run", &run, "--duration", "20", "--chaos", "kill-every=6s,down=3s,seed=7,until=13s", "--out"]).arg(dir.path()));
    l.wait_for(Duration::from_secs(240)).expect("launcher finishes");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    let v = typed_summary(dir.path());
    let kills = v.chaos_events.iter().filter(|e| e["event"] == "kill").count();
    assert_eq!(kills, 2, "{:?}", v.chaos_events);
    assert!(v.fallbacks.world_stop_steps >= 2 * 30_000, "two outages of 3 s at least");
    assert_eq!(v.violations.collision_robots, 0, "{:?}", v.extremes.min_clearance_robots);
    assert_eq!(v.violations.collision_obstacles, 0);
}

/// PID of the process of run `run` whose command line contains `needle`.
fn pid_of(run: &str, needle: &str) -> Option<u32> {
    processes_of(run).iter().find(|l| l.contains(needle)).and_then(|l| l.split_whitespace().next()?.parse().ok())
}

#[test]
fn supervisor_restarts_an_agent_that_dies_unexpectedly() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("restart");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "15", "--restart", "on-failure,max=2,backoff=0.2s", "--out"]).arg(dir.path()));
    wait_until_step(dir.path(), 20_000);
    let victim = pid_of(&run, "--robot 2 ").expect("agent 2 runs");
    assert!(Command::new("kill").args(["-KILL", &victim.to_string()]).status().unwrap().success());
    l.wait_for(Duration::from_secs(180)).expect("launcher finishes");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    let v = typed_summary(dir.path());
    let events = &v.chaos_events;
    assert!(events.iter().any(|e| e["event"] == "restart" && e["process"] == "agent-2"), "the supervisor restarted agent 2: {events:?}");
    let faults = &v.faults;
    assert_eq!(faults.len(), 1, "{faults:?}");
    assert_eq!(faults[0].robot.get(), 2);
    assert!(faults[0].resumed_t.is_some(), "agent 2 came back: {faults:?}");
    assert_recovered_without_collision(&v);
}

#[test]
fn launcher_sigterm_during_a_restart_backoff_is_not_held_up_by_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("backoff");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "200", "--restart", "on-failure,backoff=600s", "--out"]).arg(dir.path()));
    wait_until_step(dir.path(), 2_000);
    let victim = pid_of(&run, "--robot 3 ").expect("agent 3 runs");
    assert!(Command::new("kill").args(["-KILL", &victim.to_string()]).status().unwrap().success());
    // The supervisor notices and enters its 600 s backoff; the world notices the agent gone.
    wait_for_event(dir.path(), "died");
    wait_for_log(dir.path(), "world.jsonl", "agent gone");
    assert!(Command::new("kill").args(["-TERM", &l.pid().to_string()]).status().unwrap().success());
    // A relation, not a deadline: the signal ends the launcher long before the backoff would.
    l.wait_for(Duration::from_secs(300)).expect("launcher exits: the backoff did not hold up the signal");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    assert_eq!(typed_summary(dir.path()).verdict, "fail", "agent 3's outage is in the partial summary");
}
