//! The world killed (SIGKILL) and restarted: it resumes from its snapshot, agents and
//! monitor carry on with it, and the record counts the run as resumed.

use enclose_monitor::record::read_record;
use enclose_tests::swarm::{finish, launcher, processes_of, start_with, truth_key, wait_until_step, world};
use enclose_tests::{typed_summary, unique_run, Guarded};
use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn log(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join("logs").join(name)).unwrap_or_default()
}

#[test]
fn killed_world_resumes_from_its_snapshot_and_agents_and_monitor_carry_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let flags = ["--snapshot-every", "0.5"];
    let mut s = start_with(d, "6", &flags);
    wait_until_step(d, 22_000);
    let _ = Command::new("kill").args(["-KILL", &s.world.pid().to_string()]).status();
    s.world.wait_for(Duration::from_secs(5)).expect("killed world reaped");
    // Agents and monitor notice the loss and wait: none of them exits.
    let deadline = Instant::now() + Duration::from_secs(10);
    let noticed = |name: &str| log(d, name).contains("world lost");
    while !(1..=5).all(|i| noticed(&format!("agent-{i}.jsonl"))) || !noticed("monitor.jsonl") {
        assert!(Instant::now() < deadline, "agents and monitor did not log the lost world within 10 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    for (i, a) in s.agents.iter_mut().enumerate() {
        assert!(a.0.as_mut().unwrap().try_wait().unwrap().is_none(), "agent {} exited while the world was down", i + 1);
    }
    assert!(s.monitor.0.as_mut().unwrap().try_wait().unwrap().is_none(), "the monitor exited while the world was down");
    s.world = world(&s.run, &s.key, d, "6", &[&flags[..], &["--resume"]].concat());
    finish(s);

    let v = typed_summary(d);
    let restarts = &v.world_restarts;
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    let from = restarts[0].resumed_from_step;
    assert!(from >= 20_000 && from.is_multiple_of(5_000), "resumed from a snapshot step: {from}");
    assert!(restarts[0].discarded_steps > 0);
    assert!(restarts[0].exact, "the summary was rolled back to the snapshot");
    // Rolled back: every step of the run as it stands was checked exactly once.
    assert_eq!((v.frames_seen, v.steps), (60_001, 60_000));
    assert!(v.unchecked_gaps.is_empty());
    assert_eq!(v.fallbacks.world_stop_steps, 0, "every agent answered the resumed world");
    let viol = &v.violations;
    assert_eq!((viol.collision_robots, viol.collision_obstacles, viol.distance_6, viol.angle_11), (0, 0, 0, 0));
    for i in 1..=5 {
        assert!(log(d, &format!("agent-{i}.jsonl")).contains("fresh observer"), "agent {i} restarted its observer");
    }

    // The record keeps the lost world's frames, superseded by a Resumed entry.
    let record = read_record(&d.join("record.bin")).unwrap();
    let steps: Vec<u64> = record.effective_frames().iter().map(|f| f.header.step).collect();
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "effective frames in step order");
    assert_eq!((steps.first(), steps.last(), steps.len()), (Some(&0), Some(&60_000), 121));
    match record.entries.last() {
        Some(enclose_monitor::record::Entry::End(r)) => assert_eq!(r.resumed_from, vec![from]),
        other => panic!("the record ends with the report: {other:?}"),
    }
    // margins.csv was cut back to the snapshot: one row per robot and sampled step.
    let csv = std::fs::read_to_string(d.join("margins.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    let keys: BTreeSet<(String, String)> = rows
        .iter()
        .map(|r| {
            let c: Vec<&str> = r.split(',').collect();
            (c[1].to_string(), c[c.len() - 1].to_string())
        })
        .collect();
    assert_eq!(keys.len(), rows.len(), "no (robot, step) row twice");
    assert_eq!(rows.len(), 61 * 5);
}

#[test]
fn chaos_kills_the_world_and_the_run_completes_from_its_snapshots() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("chaos-world");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "7", "--chaos", "kill-every=2s,down=0.5s,target=world", "--out"]).arg(dir.path()));
    l.wait_for(Duration::from_secs(180)).expect("launcher finishes");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    let v = typed_summary(dir.path());
    let events = &v.chaos_events;
    let world_kills = events.iter().filter(|e| e["event"] == "kill" && e["process"] == "world").count();
    assert_eq!(world_kills, 3, "{events:?}");
    assert_eq!(v.world_restarts.len(), 3, "{:?}", v.world_restarts);
    assert!(v.world_restarts.iter().all(|r| r.exact));
    assert_eq!((v.frames_seen, v.steps), (70_001, 70_000));
}

/// Runs `enclose-world --resume` with `args` in `dir`; returns (exit code, stderr).
fn resume(dir: &Path, run: &str, args: &[&str]) -> (i32, String) {
    let out = enclose_tests::run_bounded(
        Command::new(enclose_tests::bin("enclose-world"))
            .args(["--resume", "--run", run, "--run-dir"])
            .arg(dir)
            .args(args)
            .env(enclose_bus::names::TRUTH_KEY_VAR, truth_key()),
        Duration::from_secs(20),
    );
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!err.contains("panicked"), "panic: {err}");
    (out.status.code().unwrap_or(-1), err)
}

#[test]
fn resume_refuses_a_missing_corrupt_or_foreign_snapshot() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (code, err) = resume(d, "nothing-here", &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("world-snapshot.bin") && err.contains("no snapshot to resume from"), "{err}");

    // A real snapshot from a short run.
    let s = start_with(d, "0.2", &[]);
    let run = s.run.clone();
    finish(s);
    let (code, err) = resume(d, "another-run", &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&format!("{run:?}")) && err.contains("\"another-run\""), "{err}");
    let (code, err) = resume(d, &run, &["-n", "6"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("the snapshot's scenario differs"), "{err}");

    let snap = d.join("world-snapshot.bin");
    let bytes = std::fs::read(&snap).unwrap();
    std::fs::write(&snap, &bytes[..bytes.len() / 3]).unwrap();
    let (code, err) = resume(d, &run, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("world-snapshot.bin") && err.contains("cannot decode world snapshot"), "{err}");
    enclose_tests::remove_run_leftovers(&run);
}
