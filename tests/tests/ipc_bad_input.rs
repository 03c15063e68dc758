//! Bad messages over iceoryx2 from a faulty peer (`enclose-inject`, spawned beside the
//! real world, monitor and agents): each receiver drops them, counts them in the
//! summary, logs them once per kind and keeps running; a NaN command never reaches the
//! integrator.

use enclose_bus::names::TRUTH_KEY_VAR;
use enclose_monitor::record::read_record;
use enclose_tests::swarm::{agent, finish, monitor, truth_key, world, Swarm};
use enclose_tests::{bin, typed_summary, unique_run, Guarded};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn log(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join("logs").join(name)).unwrap_or_default()
}

#[test]
fn bad_commands_frames_and_payloads_are_dropped_counted_and_logged_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = unique_run("inject");
    let key = truth_key();
    // The agents and monitor join a topic that also holds an announcement of another
    // protocol version: they take the world's.
    let world = world(&run, &key, d, "2", &[]);
    let mut injector = Guarded::spawn(
        Command::new(bin("enclose-inject"))
            .args(["--run", &run, "--robot", "2", "--count", "50", "--after-step", "6000", "--run-dir"])
            .arg(d)
            .env(TRUTH_KEY_VAR, &key),
    );
    // Monitor and agents join only after the undecodable announcement is on the topic.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !d.join("inject.ready").exists() {
        assert!(Instant::now() < deadline, "the injector did not publish within 20 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    let monitor = monitor(&run, &key, d);
    let agents = (1..=5).map(|i| agent(&run, d, i)).collect();
    finish(Swarm { run, key, monitor, agents, world });
    let done = injector.wait_for(Duration::from_secs(10)).expect("injector finishes");
    assert!(done.success(), "injector: {done:?}");

    let v = typed_summary(d);
    let dropped = &v.dropped_messages;
    for (kind, at_least) in [("wrong_version", 50), ("stale_step", 50), ("non_finite_command", 100), ("unknown_robot", 50)] {
        assert!(dropped.get(kind).copied().unwrap_or(0) >= at_least, "{kind}: {dropped:?}");
    }
    // The monitor refused the four bad frames (one would have crashed its checker, one
    // would have passed every margin test as NaN).
    for kind in ["monitor_wrong_version", "monitor_wrong_robot_count", "monitor_non_finite_frame", "monitor_out_of_order"] {
        assert_eq!(dropped.get(kind), Some(&1), "{kind}: {dropped:?}");
    }
    // The undecodable announcement reaches a joiner only if it comes before the world's
    // (see the next test for a run where it is all there is): logged once at most.
    assert!(dropped.get("monitor_undecodable_announcement").copied().unwrap_or(0) <= 1, "{dropped:?}");
    // Logged once per kind, not once per message.
    let world_log = log(d, "world.jsonl");
    let kinds = dropped.keys().filter(|k| !k.starts_with("monitor_")).count();
    assert_eq!(world_log.matches("dropping a message (logged once per kind)").count(), kinds, "{dropped:?}");
    let monitor_kinds = dropped.keys().filter(|k| k.starts_with("monitor_")).count();
    let monitor_log = log(d, "monitor.jsonl");
    assert_eq!(monitor_log.matches("dropping a message (logged once per kind)").count(), monitor_kinds, "{dropped:?}");
    // Robot 2's agent dropped the fake readings, each kind logged once and counted in
    // its log at the end, and none of them reset or poisoned its controller.
    let agent2 = log(d, "agent-2.jsonl");
    for kind in ["agent_wrong_version", "agent_non_finite_reading", "agent_wrong_robot"] {
        assert_eq!(agent2.matches(&format!("\"kind\":\"{kind}\"")).count(), 1, "{kind}: {agent2}");
    }
    assert!(agent2.contains("sensor readings dropped over the run"), "{agent2}");
    assert!(!agent2.contains("readings jumped"), "a fake reading restarted the observer: {agent2}");
    assert!(v.fallbacks.world_stop_steps <= 50, "at most one fallback per injected step: {:?}", v.fallbacks);
    for i in 1..=5 {
        let a = log(d, &format!("agent-{i}.jsonl"));
        assert!(a.matches("dropping an announcement that fails to decode").count() <= 1, "agent {i}");
    }
    // Everyone kept running: the run is complete, every step checked. (Robot 2 may get
    // the fallback on a step where a bad command for that step came before its agent's.)
    assert_eq!(v.frames_seen, 20_001);
    assert_eq!(v.steps, 20_000);
    // Nothing non-finite was ever applied.
    let record = read_record(&d.join("record.bin")).unwrap();
    for f in record.effective_frames() {
        for r in &f.robots {
            assert!(r.v.is_finite() && r.omega.is_finite() && r.pose.iter().all(|x| x.is_finite()), "step {}", f.header.step);
        }
    }
}

#[test]
fn undecodable_announcements_are_dropped_logged_once_and_the_wait_stays_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = unique_run("garbage");
    let key = truth_key();
    let _injector = Guarded::spawn(
        Command::new(bin("enclose-inject"))
            .args(["--garbage-only", "--timeout", "20", "--run", &run, "--robot", "1", "--run-dir"])
            .arg(d)
            .env(TRUTH_KEY_VAR, &key),
    );
    for (name, what, cmd) in [
        (
            "agent",
            "a decodable robot brief not available after 2s",
            Command::new(bin("enclose-agent")).args(["--robot", "1"]).args(["--run", &run, "--connect-timeout", "2", "--run-dir"]).arg(d),
        ),
        (
            "monitor",
            "a decodable run announcement not available after 2s",
            Command::new(bin("enclose-monitor")).args(["--run", &run, "--connect-timeout", "2", "--run-dir"]).arg(d).env(TRUTH_KEY_VAR, &key),
        ),
    ] {
        let out = enclose_tests::run_bounded(cmd, Duration::from_secs(15));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains(what), "{name}: {err}");
        assert_eq!(err.matches("dropping an announcement that fails to decode").count(), 1, "{name} logs it once: {err}");
    }
    enclose_tests::remove_run_leftovers(&run);
}
