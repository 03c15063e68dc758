//! End-to-end: a short real-time run (`--clock realtime,speed=4`) through the launcher.
//! What it asserts is the shape of the timing report and the relations that must hold
//! between its figures, never an absolute time: the machine (and the tests beside this
//! one) decide how fast a wall second goes.

use enclose_common::clock::Answer;
use enclose_tests::{bin, run_bounded, typed_summary, unique_run};
use enclose_truth::world_to_monitor::Quantiles;
use std::process::Command;
use std::time::Duration;

const DURATION: f64 = 4.0;
const CONTROL_PERIOD: f64 = 0.01;

fn quantiles(q: &Quantiles, what: &str) -> (u64, f64, f64, f64) {
    let Quantiles { count, p50, p99, max } = *q;
    assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{what}: p50 {p50} <= p99 {p99} <= max {max}");
    (count, p50, p99, max)
}

#[test]
fn a_real_time_run_reports_latency_deadline_misses_and_tick_lateness() {
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(bin("enclose-launch"));
    cmd.args(["--clock", "realtime,speed=4", "--law", "sampled", "--run", &unique_run("rt")])
        .args(["--duration", &DURATION.to_string(), "--control-period", &CONTROL_PERIOD.to_string(), "--out"])
        .arg(dir.path());
    let out = run_bounded(&mut cmd, Duration::from_secs(120));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(matches!(out.status.code(), Some(0 | 1)), "the run ended with a verdict: {}", String::from_utf8_lossy(&out.stderr));
    let s = typed_summary(dir.path());
    assert_eq!(s.mode, "distributed");
    assert_eq!(s.steps, 40_000);
    assert_eq!(s.frames_seen, 40_001, "every step integrated and checked");
    let t = s.timing.as_ref().expect("timing");
    assert_eq!(t.speed, 4.0);
    assert_eq!(t.control_period, CONTROL_PERIOD);
    let periods = (DURATION / CONTROL_PERIOD) as u64;
    let (ticks, _, _, late_max) = quantiles(&t.tick_lateness_ms, "tick_lateness_ms");
    assert_eq!(ticks, periods + 1, "the world's lateness at every control instant");
    let (mut applied_all, mut wall_all) = (0, 0);
    for r in &t.robots {
        let what = format!("robot {}", r.robot);
        let applied = r.commands_applied;
        let (count, p50, _, _) = quantiles(&r.latency_ms, &format!("{what} latency_ms"));
        let (wall_count, wall_p50, _, _) = quantiles(&r.latency_wall_ms, &format!("{what} latency_wall_ms"));
        assert_eq!(count, applied, "{what}: one latency per command applied");
        assert!(wall_count <= applied, "{what}: a wall latency per applied command whose reading is still known");
        // The simulated latency is the wall latency at speed 4 rounded up to a step (0.1
        // ms), later by at most the world's lateness (it takes a command in at its wake).
        assert!(p50 >= 4.0 * wall_p50 - 0.01, "{what}: simulated p50 {p50} ms against wall p50 {wall_p50} ms");
        assert!(p50 <= 4.0 * (wall_p50 + late_max) + 0.11, "{what}: simulated p50 {p50} ms, wall p50 {wall_p50} ms, lateness {late_max} ms");
        let robot_periods = r.periods;
        // Periods count from the robot's first command, however late a busy machine made
        // it (a relation, not a rate).
        let first = r.first_command_s.unwrap_or_else(|| panic!("{what} answered"));
        assert!(first < DURATION, "{what} answered within the run: {first} s");
        let before = (first / CONTROL_PERIOD).floor() as u64;
        assert!(
            robot_periods <= periods && (robot_periods + before).abs_diff(periods) <= 1,
            "{what}: {robot_periods} periods of {periods}, first command at {first} s"
        );
        let misses = r.deadline_misses;
        assert!(misses <= robot_periods, "{what}: {misses} misses in {robot_periods} periods");
        // A command per period at most, bar the odd one whose arrival shares a period.
        assert!(applied <= robot_periods + misses + 1, "{what}: {applied} commands in {robot_periods} periods");
        applied_all += applied;
        wall_all += wall_count;
    }
    assert_eq!(t.robots.len(), 5);
    let (count, ..) = quantiles(&t.latency_ms, "latency_ms");
    assert_eq!(count, applied_all, "the run's latency counts every robot's");
    let (wall_count, ..) = quantiles(&t.latency_wall_ms, "latency_wall_ms");
    assert_eq!(wall_count, wall_all, "the run's wall latency counts every robot's");
    let binned: u64 = t.latency_histogram.iter().map(|b| b.1).sum();
    assert_eq!(binned, applied_all, "the histogram holds every command");
    assert!(dir.path().join("plots/latency.svg").exists(), "the latency histogram is drawn");
    assert!(stdout.contains("real time at speed 4.0 (control period 0.01 s, agents answering on their timers): sensor-to-actuation latency p50"), "{stdout}");
    assert!(stdout.contains("deadline misses"), "{stdout}");
    assert_eq!(t.answer, Answer::Timer, "agents answer on their timers by default");
    for i in 1..=5 {
        let log = std::fs::read_to_string(dir.path().join(format!("logs/agent-{i}.jsonl"))).unwrap();
        assert!(log.contains("agent timer over the run"), "agent {i} ran on its timer:\n{log}");
    }
}

#[test]
fn agents_answering_each_reading_run_without_a_timer() {
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(bin("enclose-launch"));
    cmd.args(["--clock", "realtime,speed=4,answer=reading", "--law", "sampled", "--run", &unique_run("rt-reading")])
        .args(["--duration", "2", "--control-period", &CONTROL_PERIOD.to_string(), "--out"])
        .arg(dir.path());
    let out = run_bounded(&mut cmd, Duration::from_secs(120));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(matches!(out.status.code(), Some(0 | 1)), "the run ended with a verdict: {}", String::from_utf8_lossy(&out.stderr));
    let s = typed_summary(dir.path());
    let t = s.timing.as_ref().expect("timing");
    assert_eq!(t.answer, Answer::Reading);
    assert_eq!(t.robots.len(), 5);
    for r in &t.robots {
        let (count, ..) = quantiles(&r.latency_ms, &format!("robot {} latency_ms", r.robot));
        assert!(r.commands_applied > 0 && count == r.commands_applied, "robot {}: {} commands, {count} latencies", r.robot, r.commands_applied);
    }
    for i in 1..=5 {
        let log = std::fs::read_to_string(dir.path().join(format!("logs/agent-{i}.jsonl"))).unwrap();
        assert!(log.contains("agent joined the run"), "agent {i}:\n{log}");
        assert!(!log.contains("agent timer over the run"), "agent {i} had no timer:\n{log}");
    }
    assert!(stdout.contains("(control period 0.01 s, agents answering each reading as it arrives)"), "{stdout}");
}

/// Section IV with the sampled law in real time at `speed` over `--link delay=5,jitter=2`
/// for `duration` simulated s (run name prefix `name`), ended with a verdict: its summary.
fn sampled_over_a_5_ms_link(name: &str, speed: f64, duration: f64) -> enclose_monitor::summary::Summary {
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(bin("enclose-launch"));
    let clock = format!("realtime,speed={speed}");
    cmd.args(["--clock", &clock, "--law", "sampled", "--run", &unique_run(name), "--link", "delay=5,jitter=2"])
        .args(["--duration", &duration.to_string(), "--control-period", &CONTROL_PERIOD.to_string(), "--out"])
        .arg(dir.path());
    // The run takes duration / speed of wall time, and start-up.
    let out = run_bounded(&mut cmd, Duration::from_secs(120) + Duration::from_secs_f64(duration));
    assert!(matches!(out.status.code(), Some(0 | 1)), "the run ended with a verdict: {}", String::from_utf8_lossy(&out.stderr));
    typed_summary(dir.path())
}

#[test]
fn a_real_time_run_over_a_faulty_link_pays_both_delays() {
    let s = sampled_over_a_5_ms_link("rt-link", 4.0, 2.0);
    let l = s.link.as_ref().expect("link");
    assert_eq!(l.readings.sent, 5 * 201, "every reading of every control instant went onto the link");
    assert_eq!(l.readings.lost, 0);
    let max = l.readings.delay_ms_max;
    assert!((3.0..=7.0 + 1e-9).contains(&max), "delays of 5 +- 2 ms, the largest {max}");
    // Reading path and command path at least 3 ms each: no command acts sooner than 6 ms
    // after its reading was sampled.
    let t = s.timing.as_ref().expect("timing");
    let (count, p50, _, _) = quantiles(&t.latency_ms, "latency_ms");
    assert!(count > 0 && p50 >= 6.0, "latency p50 {p50} ms over a link of 5 +- 2 ms each way");
    for r in &t.robots {
        let (_, p50, _, _) = quantiles(&r.latency_ms, "robot latency");
        assert!(p50 >= 6.0, "robot {}: latency p50 {p50} ms", r.robot);
    }
}

/// Real time over a 5 ms link, for 20 s, at the scenario's own `max_age`: until
/// 2026-12-25 nearly every reading was planned older than it, the agents braked on each,
/// and from about t = 16 s the target ran into robot 1. Now they are certified at their
/// age and no disc touches. (What the layer cannot promise: a robot the world brakes
/// because the machine stalled past its certificate may still be run into by the target.
/// The filter keeps the target's disc about 0.5 m off, 20 m/s over a reading's age and its
/// hold, which the target, at 0.28 m/s, closes only in about 2 s of brake: at speed 1, a
/// stall of the machine for 2 s.)
#[test]
fn a_real_time_run_over_a_delayed_link_keeps_the_target_clear_of_the_robots() {
    let s = sampled_over_a_5_ms_link("rt-stale", 1.0, 20.0);
    assert_eq!(s.steps, 200_000, "the whole run");
    assert_eq!(s.violations.collisions(), 0, "{:?} {:?}", s.violations, s.contacts);
    assert_eq!(s.violations.collision_between_steps, 0, "{:?}", s.contacts);
    assert!(s.between_steps.intervals > 0, "the monitor checked between the steps");
}

#[test]
fn real_time_refuses_what_it_cannot_keep() {
    for (extra, says) in [(&["--in-process"][..], "needs the distributed mode"), (&["--chaos", "kill-every=1"][..], "cannot be combined with --chaos")] {
        let mut cmd = Command::new(bin("enclose-launch"));
        cmd.args(["--clock", "realtime", "--duration", "1", "--run", &unique_run("rt-refused")]).args(extra);
        let out = run_bounded(&mut cmd, Duration::from_secs(20));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(says), "{extra:?}: {stderr}");
    }
    let out = run_bounded(Command::new(bin("enclose-launch")).args(["--clock", "realtime,speed=1000"]), Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("speed=1000 must be within [0.01, 100]"));
}
