//! Lockstep on a slow machine: the world waits for every agent whose process lives, so
//! that a stalled agent (here stopped with SIGSTOP, the extreme of a busy machine) changes
//! nothing in the run; an agent stalled past the hung bound is reported as hung, and its
//! robot waits for it again once it answers. Each test bounds its waits and kills what it
//! started.

use enclose_tests::swarm::{finish, start_with, wait_for_log, wait_until_step};
use enclose_tests::typed_summary;
use std::process::Command;
use std::time::Duration;

fn signal(pid: u32, sig: &str) {
    assert!(Command::new("kill").args([sig, &pid.to_string()]).status().unwrap().success(), "kill {sig} {pid}");
}

/// Longer than the 1 s command timeout the world had by default: a robot used to be
/// stopped (a "timeout" outage) after it.
const STALL: Duration = Duration::from_millis(2_500);

#[test]
fn an_agent_stalled_for_seconds_changes_nothing_in_a_lockstep_run() {
    let dir = tempfile::tempdir().unwrap();
    let s = start_with(dir.path(), "20", &[]);
    wait_until_step(dir.path(), 3_000);
    let pid = s.agents[2].pid();
    signal(pid, "-STOP");
    // The stall is the fault injected, not a wait for an event: for this long the agent
    // gets no CPU at all.
    std::thread::sleep(STALL);
    signal(pid, "-CONT");
    finish(s);
    let v = typed_summary(dir.path());
    assert_eq!(v.fallbacks.outages.len(), 0, "{:?}", v.fallbacks);
    assert_eq!(v.fallbacks.world_stop_steps, 0, "{:?}", v.fallbacks);
    assert_eq!(v.frames_seen, 200_001);
    let log = std::fs::read_to_string(dir.path().join("logs/world.jsonl")).unwrap();
    assert!(!log.contains("agent hung"), "the 10 s hung bound was not reached");
}

#[test]
fn an_agent_stalled_past_the_hung_bound_is_reported_hung_and_waited_for_once_it_answers() {
    let dir = tempfile::tempdir().unwrap();
    let s = start_with(dir.path(), "20", &["--hung-timeout", "0.3"]);
    wait_until_step(dir.path(), 3_000);
    let pid = s.agents[2].pid();
    signal(pid, "-STOP");
    wait_for_log(dir.path(), "world.jsonl", "agent hung");
    // The world goes on without it (the other robots are not held up at every step).
    let log = dir.path().join("logs/world.jsonl");
    let hung_at = std::fs::read_to_string(&log).unwrap().lines().find(|l| l.contains("agent hung")).map(step_of).unwrap();
    wait_until_step(dir.path(), hung_at + 2_000);
    signal(pid, "-CONT");
    wait_for_log(dir.path(), "world.jsonl", "the hung agent answers again");
    finish(s);
    let v = typed_summary(dir.path());
    let outages = &v.fallbacks.outages;
    assert_eq!(outages.len(), 1, "{outages:?}");
    let o = &outages[0];
    assert_eq!(o.robot.get(), 3);
    assert_eq!(o.reason, "agent_hung");
    assert_eq!(o.first_step, hung_at);
    assert!(o.last_step >= hung_at + 2_000, "{o:?}");
    assert!(o.last_step < 200_000, "waited for again and back under its own command before the end: {o:?}");
    assert_eq!(v.frames_seen, 200_001);
    assert_eq!(v.violations.collision_robots, 0, "{:?}", v.violations);
}

/// The `step` field of a JSON log line.
fn step_of(line: &str) -> u64 {
    let v: serde_json::Value = serde_json::from_str(line).expect("a JSON log line");
    v["fields"]["step"].as_u64().or_else(|| v["step"].as_u64()).unwrap_or_else(|| panic!("no step in {line}"))
}
