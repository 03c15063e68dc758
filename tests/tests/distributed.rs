//! End-to-end: the real binaries (world, monitor, n agents) on a short scenario, with a
//! unique run name and bounded waits; and the determinism yardstick: the distributed
//! run's fingerprint equals the in-process run's, bit for bit.

use enclose_bus::names::TRUTH_KEY_VAR;
use enclose_monitor::summary::Summary;
use enclose_tests::swarm::truth_key;
use enclose_tests::{bin, run_bounded, typed_summary, unique_run, Guarded};
use std::process::Command;
use std::time::Duration;

fn world_args(cmd: &mut Command, run: &str, dir: &std::path::Path, duration: &str) {
    cmd.args(["--run", run, "--run-dir"]).arg(dir).args(["--duration", duration, "--connect-timeout", "20"]);
}

fn distributed_run(dir: &std::path::Path, duration: &str, robots: Option<usize>) -> Summary {
    let n = robots.map(|n| n.to_string());
    let extra: Vec<&str> = n.iter().flat_map(|n| ["-n", n.as_str()]).collect();
    distributed_run_with(dir, duration, &extra)
}

/// The real binaries for `duration` simulated seconds with `extra` world flags (`-n N` or
/// `--scenario FILE`).
fn distributed_run_with(dir: &std::path::Path, duration: &str, extra: &[&str]) -> Summary {
    let robots = match extra {
        ["-n", n] => Some(n.parse::<usize>().unwrap()),
        _ => None,
    };
    let run = unique_run("e2e");
    let key = truth_key();
    let n = robots.unwrap_or(5);
    let mut monitor = Guarded::spawn(Command::new(bin("enclose-monitor")).args(["--run", &run, "--run-dir"]).arg(dir).env(TRUTH_KEY_VAR, &key));
    let mut agents: Vec<Guarded> =
        (1..=n).map(|i| Guarded::spawn(Command::new(bin("enclose-agent")).args(["--robot", &i.to_string(), "--run", &run, "--run-dir"]).arg(dir))).collect();
    let mut cmd = Command::new(bin("enclose-world"));
    world_args(&mut cmd, &run, dir, duration);
    cmd.env(TRUTH_KEY_VAR, &key).args(extra);
    let out = run_bounded(&mut cmd, Duration::from_secs(120));
    assert!(out.status.success(), "world failed: {}", String::from_utf8_lossy(&out.stderr));
    let status = monitor.wait_for(Duration::from_secs(30)).expect("monitor exits after the run");
    assert!(status.success(), "monitor exit {status:?}");
    for (i, a) in agents.iter_mut().enumerate() {
        let status = a.wait_for(Duration::from_secs(10)).unwrap_or_else(|| panic!("agent {} did not exit", i + 1));
        assert!(status.success(), "agent {} exit {status:?}", i + 1);
    }
    enclose_tests::remove_run_leftovers(&run);
    typed_summary(dir)
}

fn in_process_run(dir: &std::path::Path, duration: &str, robots: Option<usize>) -> Summary {
    let n = robots.map(|n| n.to_string());
    let extra: Vec<&str> = n.iter().flat_map(|n| ["-n", n.as_str()]).collect();
    in_process_run_with(dir, duration, &extra)
}

fn in_process_run_with(dir: &std::path::Path, duration: &str, extra: &[&str]) -> Summary {
    let mut cmd = Command::new(bin("enclose-launch"));
    cmd.args(["--in-process", "--run", &unique_run("inproc"), "--duration", duration, "--out"]).arg(dir).args(extra);
    let out = run_bounded(&mut cmd, Duration::from_secs(60));
    let v = typed_summary(dir);
    let verdict_status = if v.verdict == "pass" { Some(0) } else { Some(1) };
    assert_eq!(out.status.code(), verdict_status, "in-process run: {}", String::from_utf8_lossy(&out.stderr));
    v
}

#[test]
fn distributed_paper_scenario_short_run_matches_in_process_fingerprint() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let dist = distributed_run(a.path(), "1.5", None);
    let local = in_process_run(b.path(), "1.5", None);
    assert_eq!(dist.mode, "distributed");
    assert_eq!(dist.steps, 15_000);
    assert_eq!(dist.frames_seen, 15_001, "the monitor saw every step");
    assert_eq!(dist.verdict, "pass", "{dist:#?}");
    assert_eq!(dist.fallbacks.world_stop_steps, 0);
    assert!(!dist.fingerprint.is_empty());
    assert_eq!(dist.fingerprint, local.fingerprint, "distributed and in-process trajectories differ");
    for f in ["margins.csv", "record.bin", "scenario.toml", "logs/world.jsonl", "logs/agent-3.jsonl", "logs/monitor.jsonl"] {
        assert!(a.path().join(f).exists(), "{f} missing");
    }
    for f in ["fig2-trajectories", "fig3-errors", "fig4-inputs"] {
        assert!(a.path().join("plots").join(format!("{f}.svg")).exists(), "{f}.svg missing");
    }
    let record = enclose_monitor::record::read_record(&a.path().join("record.bin")).unwrap();
    assert_eq!(record.truncated_tail, 0);
    assert!(matches!(record.entries.last(), Some(enclose_monitor::record::Entry::End(_))));
    // Every step timed, by every process: the world's hops, each agent's answers.
    let t = enclose_monitor::hops::merge(a.path()).unwrap();
    assert_eq!(t.kinds["agents"].0, 5, "one timing log per agent");
    assert_eq!(t.get("world", "step").unwrap().len(), 15_001);
    assert_eq!(t.get("world", "round_trip").unwrap().len(), 15_001);
    assert_eq!(t.get("world", "command_age").unwrap().len(), 5 * 15_001);
    assert_eq!(t.get("agents", "compute").unwrap().len(), 5 * 15_001);
    assert_eq!(t.get("agents", "reading_age").unwrap().len(), 5 * 15_001);
    let round_trip = t.get("world", "round_trip").unwrap().value_at_quantile(0.5);
    let step = t.get("world", "step").unwrap().value_at_quantile(0.5);
    assert!(round_trip > 0 && round_trip <= step, "a round trip (p50 {round_trip} ns) is part of the step (p50 {step} ns)");
    let report = run_bounded(Command::new(bin("enclose-monitor")).arg("--latency").arg(a.path()), Duration::from_secs(20));
    let text = String::from_utf8_lossy(&report.stdout);
    assert!(report.status.success() && text.contains("the world timed 15001 steps of the run's 15001"), "{text}");
    // In-process: the whole step, every step.
    let t = enclose_monitor::hops::merge(b.path()).unwrap();
    assert_eq!(t.get("world", "step").unwrap().len(), 15_001);
    assert!(t.get("world", "round_trip").is_none() && !t.kinds.contains_key("agents"));
}

#[test]
fn at_a_control_period_of_ten_steps_distributed_and_in_process_runs_are_identical() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let text = run_bounded(Command::new(bin("enclose-world")).arg("--print-default-scenario"), Duration::from_secs(20)).stdout;
    let text = String::from_utf8(text).unwrap().replace("step = 0.0001\n", "step = 0.0001\ncontrol_period = 0.001\n");
    let file = enclose_tests::write_scenario(a.path(), "cp.toml", &text);
    let dist = distributed_run_with(a.path(), "3", &["--scenario", file.to_str().unwrap()]);
    let local = in_process_run_with(b.path(), "3", &["--scenario", file.to_str().unwrap()]);
    assert_eq!(dist.steps, 30_000);
    assert_eq!(dist.frames_seen, 30_001, "every world step checked, not only the control instants");
    assert_eq!(dist.fallbacks.world_stop_steps, 0);
    assert_eq!(dist.fingerprint, local.fingerprint);
    let t = enclose_monitor::hops::merge(a.path()).unwrap();
    assert_eq!(t.get("world", "step").unwrap().len(), 30_001, "every world step timed");
    assert_eq!(t.get("world", "sense").unwrap().len(), 3_001, "the hops of the control instants");
    assert_eq!(t.get("agents", "compute").unwrap().len(), 5 * 3_001);
}

/// Noisy sensors (every term of `[sensing]`) draw the same in every process: the
/// distributed run equals the in-process one, another seed gives another run, and the
/// summary states the model and the bounds the agents were told.
#[test]
fn noisy_sensors_draw_the_same_distributed_as_in_process() {
    let (a, b, c) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let text = run_bounded(Command::new(bin("enclose-world")).arg("--print-default-scenario"), Duration::from_secs(20)).stdout;
    let base =
        String::from_utf8(text).unwrap().replace("step = 0.0001\n", "step = 0.0001\ncontrol_period = 0.01\n").replace("law = \"paper\"", "law = \"sampled\"");
    assert!(base.contains("law = \"sampled\""), "the default scenario names its law");
    let sensing = |seed: u64| {
        format!(
            "{base}\n[sensing]\nposition_noise = 0.01\nposition_noise_per_range = 0.001\nposition_bias_mean = 0.002\nposition_dynamic_bias_stddev = 0.002\nposition_precision = 0.001\nheading_noise = 0.002\nheading_bias = 0.001\ndropout = 0.05\nfield_of_view = 5.0\nseed = {seed}\n"
        )
    };
    let file = enclose_tests::write_scenario(a.path(), "noisy.toml", &sensing(1));
    let other = enclose_tests::write_scenario(c.path(), "noisy2.toml", &sensing(2));
    let dist = distributed_run_with(a.path(), "2", &["--scenario", file.to_str().unwrap()]);
    let local = in_process_run_with(b.path(), "2", &["--scenario", file.to_str().unwrap()]);
    assert_eq!(dist.fallbacks.world_stop_steps, 0);
    assert_eq!(dist.fingerprint, local.fingerprint, "the draws differ between processes");
    let reseeded = in_process_run_with(c.path(), "2", &["--scenario", other.to_str().unwrap()]);
    assert_ne!(reseeded.fingerprint, local.fingerprint, "the seed must change the draws");
    let sensing = dist.sensing.as_ref().expect("the sensing model reported");
    assert_eq!(sensing.model.dropout, 0.05);
    let bound = sensing.bounds.position;
    let want = std::f64::consts::SQRT_2 * (3.0 * 0.01 + 0.002 + 3.0 * 0.002 + 0.0005);
    assert!((bound - want).abs() < 1e-12, "{bound} vs {want}");
    // The sampled law's target tracks ran, and their innovations are of the size their
    // model expects (2 on average; the declared bounds are worst cases, so less).
    let estimation = dist.estimation.as_ref().expect("estimation reported");
    let nis = estimation.target_nis_mean;
    assert!(estimation.robot_steps > 0 && nis > 0.05 && nis < 10.0, "{estimation:?}");
    assert_eq!(dist.estimation, local.estimation);
}

#[test]
fn a_ring_of_more_robots_than_the_old_cap_of_64_runs_distributed_as_in_process() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let dist = distributed_run(a.path(), "0.05", Some(80));
    let local = in_process_run(b.path(), "0.05", Some(80));
    assert_eq!((dist.n, dist.steps, dist.frames_seen), (80, 500, 501));
    assert_eq!(dist.fallbacks.world_stop_steps, 0, "every one of the 80 agents answered every step");
    assert_eq!(dist.fingerprint, local.fingerprint);
}

#[test]
fn generated_ring_of_eight_runs_distributed() {
    let a = tempfile::tempdir().unwrap();
    let s = distributed_run(a.path(), "0.5", Some(8));
    assert_eq!((s.n, s.steps), (8, 5_000));
    assert_eq!(s.violations.distance_6, 0);
    assert_eq!(s.fallbacks.world_stop_steps, 0);
}

#[test]
fn in_process_runs_are_deterministic() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let x = in_process_run(a.path(), "3", None);
    let y = in_process_run(b.path(), "3", None);
    assert_eq!(x.fingerprint, y.fingerprint);
    assert_eq!(x.final_errors, y.final_errors);
    let c = tempfile::tempdir().unwrap();
    let z = in_process_run(c.path(), "2.9", None);
    assert_ne!(x.fingerprint, z.fingerprint, "the fingerprint must depend on the trajectory");
}
