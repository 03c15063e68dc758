//! The Rust launcher end to end: exact, reproducible fault injection; Ctrl-C at a
//! terminal; and what an agent is (not) given.

use enclose_common::RobotId;
use enclose_monitor::summary::Summary;
use enclose_tests::swarm::{launcher, processes_of, wait_until_step};
use enclose_tests::{typed_summary, unique_run, Guarded};
use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Duration;

/// The fields of an event that a rerun of the same schedule must reproduce (not its wall
/// time, nor the status-file time of a restart the world's wall-clock down time sets).
fn exact_events(v: &Summary) -> Vec<(String, String, Option<u64>)> {
    v.chaos_events.iter().map(|e| (e["event"].as_str().unwrap().to_string(), e["process"].as_str().unwrap().to_string(), e["step"].as_u64())).collect()
}

#[test]
fn the_same_chaos_schedule_gives_the_same_faults_steps_and_trajectory() {
    // Seed 10 kills agent 1, agent 2, the monitor and the world, at 2, 4, 6 and 8 s.
    let runs: Vec<Summary> = (0..2)
        .map(|_| {
            let dir = tempfile::tempdir().unwrap();
            let run = unique_run("repro");
            let mut l = Guarded::spawn(
                launcher().args(["--run", &run, "--duration", "10", "--chaos", "kill-every=2s,down=0.5s,target=any,seed=10", "--out"]).arg(dir.path()),
            );
            l.wait_for(Duration::from_secs(240)).expect("launcher finishes");
            assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
            typed_summary(dir.path())
        })
        .collect();
    let (a, b) = (&runs[0], &runs[1]);
    let events = exact_events(a);
    let kills: Vec<(&str, Option<u64>)> = events.iter().filter(|e| e.0 == "kill").map(|e| (e.1.as_str(), e.2)).collect();
    assert_eq!(
        kills,
        vec![("agent-1", Some(20_000)), ("agent-2", Some(40_000)), ("monitor", Some(60_000)), ("world", Some(80_000))],
        "every kill at its exact step: {events:?}"
    );
    assert_eq!(events, exact_events(b), "the same events at the same steps");
    assert_eq!(a.faults, b.faults, "faults differs between two runs of the same schedule");
    assert_eq!(a.fingerprint, b.fingerprint, "fingerprint differs between two runs of the same schedule");
    assert_eq!(a.unchecked_gaps, b.unchecked_gaps, "unchecked_gaps differs between two runs of the same schedule");
    assert_eq!(a.world_restarts, b.world_restarts, "world_restarts differs between two runs of the same schedule");
    assert_eq!(a.violations, b.violations, "violations differs between two runs of the same schedule");
    assert_eq!(a.steps, b.steps, "steps differs between two runs of the same schedule");
    assert_eq!(a.frames_seen, b.frames_seen, "frames_seen differs between two runs of the same schedule");
    // The agents' outages are exactly the down time: 0.5 s = 5 000 steps each.
    let outages = outages(a);
    assert_eq!(outages, vec![(1, 20_000, 24_999), (2, 40_000, 44_999)]);
}

#[test]
fn ctrl_c_at_a_terminal_stops_everything_world_first_with_a_summary() {
    // `script` gives the launcher a pseudo-terminal whose foreground process group it is
    // in; a ^C typed there is the terminal's SIGINT to that group. The launcher's children
    // sit in groups of their own, so only the launcher gets it, and stops the world first:
    // the world ends the run and the monitor writes the summary of what was done.
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("pty");
    let launch = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/launch_swarm.sh");
    let line = format!("{} --run {run} --duration 200 --out {}", launch.display(), dir.path().display());
    let mut term = Guarded::spawn_with_stdin(Command::new("script").args(["-qfec", &line, "/dev/null"]).stdout(Stdio::null()));
    wait_until_step(dir.path(), 5_000);
    assert!(processes_of(&run).len() >= 7, "{:?}", processes_of(&run));
    let stdin = term.stdin().expect("a pipe to the terminal");
    stdin.write_all(b"\x03").unwrap();
    stdin.flush().unwrap();
    let status = term.wait_for(Duration::from_secs(20)).expect("the launcher stops on ^C");
    assert!(!status.success(), "{status:?}");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    let v = typed_summary(dir.path());
    assert_eq!(v.mode, "distributed", "the monitor had the world's own report: the world ended first ({})", v.mode);
    assert_eq!(v.verdict, "incomplete");
    assert!(v.steps >= 5_000 && v.steps < 2_000_000);
}

#[test]
fn an_agent_cannot_open_the_ground_truth_under_a_name_it_can_guess() {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("ntk");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "20", "--out"]).arg(dir.path()));
    wait_until_step(dir.path(), 2_000);
    enclose_bus::quiet_iceoryx_logs();
    let node = enclose_bus::node(&run, "probe").unwrap();
    use enclose_truth::world_to_monitor::{FrameHeader, RobotTruth};
    use iceoryx2::prelude::ServiceName;
    let open_frames =
        |name: &str| node.service_builder(&ServiceName::new(name).unwrap()).publish_subscribe::<[RobotTruth]>().user_header::<FrameHeader>().open().is_ok();
    // The public services are there (the probe works) ...
    let sensor = enclose_bus::Names::new(&run).sensor(RobotId::nth(1));
    let reading = node.service_builder(&sensor).publish_subscribe::<enclose_common::msg::world_to_agent::SensorReading>().open();
    assert!(reading.is_ok(), "robot 1's sensor topic opens: {:?}", reading.err());
    // ... the ground truth is not, under the name it had, nor under another key.
    assert!(!open_frames(&format!("enclose/{run}/monitor/frames")), "the old public frame topic");
    let guess = enclose_bus::TruthNames::new(&run, &enclose_bus::TruthKey::random());
    assert!(!open_frames(&guess.frames().to_string()), "a frame topic under a guessed key");
    drop(reading);
    drop(node);
    let _ = Command::new("kill").args(["-TERM", &l.pid().to_string()]).status();
    l.wait_for(Duration::from_secs(10)).expect("launcher stops");
}

#[test]
fn nothing_in_the_agent_names_the_ground_truth() {
    // The agent crate does not depend on enclose-truth (so this cannot compile there);
    // this keeps it from creeping back through a comment or a test.
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../agent");
    let mut stack = vec![src];
    let mut read = 0;
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).unwrap().flatten() {
            let path = e.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|x| x == "rs" || x == "toml") {
                let text = std::fs::read_to_string(&path).unwrap();
                for word in ["Scenario", "enclose_truth", "enclose-truth", "world_to_monitor"] {
                    assert!(!text.contains(word), "{} names {word}", path.display());
                }
                read += 1;
            }
        }
    }
    assert!(read >= 5, "read the agent's sources ({read} files)");
}

#[test]
fn a_scheduled_kill_of_a_process_that_already_exited_signals_nothing() {
    // Agent 2 is killed by hand and, with --restart no, not restarted: the launcher has
    // reaped it, so the kill the schedule planned for it at 3 s is skipped, not sent to
    // whatever process may have its PID by then.
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run("skip");
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", "6", "--chaos", "kill-every=3s,down=1s,target=agent-2", "--out"]).arg(dir.path()));
    wait_until_step(dir.path(), 2_000);
    let victim = processes_of(&run).iter().find(|p| p.contains("--robot 2 ")).and_then(|p| p.split_whitespace().next()?.parse::<u32>().ok());
    assert!(Command::new("kill").args(["-KILL", &victim.expect("agent 2 runs").to_string()]).status().unwrap().success());
    l.wait_for(Duration::from_secs(120)).expect("launcher finishes");
    let v = typed_summary(dir.path());
    let events = exact_events(&v);
    assert_eq!(events[0].0, "exited", "{events:?}");
    assert_eq!(events[1], ("skip".to_string(), "agent-2".to_string(), Some(30_000)), "{events:?}");
    assert!(!events.iter().any(|e| e.0 == "kill"), "{events:?}");
}

/// Runs the launcher on `chaos` for `duration` simulated seconds (the paper's 5 robots)
/// and returns its exit code and summary, with no process left behind.
fn chaos_run(tag: &str, duration: &str, chaos: &str) -> (Option<i32>, Summary) {
    let dir = tempfile::tempdir().unwrap();
    let run = unique_run(tag);
    let mut l = Guarded::spawn(launcher().args(["--run", &run, "--duration", duration, "--chaos", chaos, "--out"]).arg(dir.path()));
    // A stalled gate costs 30 s (the world's wait for a restarted agent) and then the run.
    let status = l.wait_for(Duration::from_secs(120)).expect("launcher finishes");
    assert!(processes_of(&run).is_empty(), "orphans: {:?}", processes_of(&run));
    (status.code(), typed_summary(dir.path()))
}

#[test]
fn a_return_and_the_next_kill_at_one_step_do_not_stall_the_run() {
    // kill-every = down and always agent 2: it is back at 2 s and 3 s just as it is
    // killed again, so it stays down from 1 s to its last return at 4 s.
    let (code, v) = chaos_run("samegate", "5", "kill-every=1s,down=1s,target=agent-2");
    assert!(matches!(code, Some(0 | 1)), "the verdict's exit code, not a failed run: {code:?} {:?}", v.chaos_events);
    assert_eq!(v.frames_seen, 50_001, "every step checked: {:?}", v.chaos_events);
    assert_eq!(v.steps, 50_000);
    assert_ne!(v.verdict, "incomplete");
    // The stall showed as agent 2 restarted at 2 s and 3 s and waited for: the schedule
    // must skip those returns instead.
    let events = exact_events(&v);
    let agent2: Vec<(&str, Option<u64>)> = events.iter().filter(|e| e.1 == "agent-2").map(|e| (e.0.as_str(), e.2)).collect();
    assert_eq!(agent2, vec![("kill", Some(10_000)), ("skip", Some(20_000)), ("skip", Some(30_000)), ("restart", Some(40_000))], "{events:?}");
    let outages = outages(&v);
    assert_eq!(outages, vec![(2, 10_000, 39_999)], "one outage, exactly from the first kill to the last return");
}

/// The summary's outages as (robot, first step, last step).
fn outages(v: &Summary) -> Vec<(u32, u64, u64)> {
    v.faults.iter().map(|f| (f.robot.get(), f.first_step, f.last_step)).collect()
}

#[test]
fn a_table_row_may_be_named_like_a_flag() {
    // The figure scripts name rows after the command lines they ran ("-n 20, 60 s").
    let dir = tempfile::tempdir().unwrap();
    let run = enclose_tests::run_bounded(
        Command::new(enclose_tests::bin("enclose-launch")).args(["--in-process", "--duration", "0.2", "--out"]).arg(dir.path()),
        Duration::from_secs(60),
    );
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let row = enclose_tests::run_bounded(
        Command::new(enclose_tests::bin("enclose-monitor")).arg("--row").arg(dir.path()).args(["--row-name", "-n 20, 60 s"]),
        Duration::from_secs(20),
    );
    let stdout = String::from_utf8_lossy(&row.stdout);
    assert!(row.status.success() && stdout.starts_with("-n 20, 60 s\t"), "{stdout}{}", String::from_utf8_lossy(&row.stderr));
}
