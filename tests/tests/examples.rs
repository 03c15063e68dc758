//! Every file of `examples/` runs with the command `examples/README.md` gives for it and
//! does what it says there (shortened where the whole run takes minutes).

use enclose_monitor::summary::Summary;
use enclose_tests::swarm::{launcher, processes_of};
use enclose_tests::{typed_summary, unique_run, Guarded};
use enclose_truth::scenario::{paper_section4, Scenario};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::Duration;

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples").join(name)
}

/// `scripts/launch_swarm.sh ARGS --out DIR --run <unique>`, waited for (bounded); its
/// exit status. Nothing of the run may be left running.
fn launch(args: &[&str], dir: &Path, limit: Duration) -> ExitStatus {
    let run = unique_run("example");
    let mut l = Guarded::spawn(launcher().args(args).args(["--run", &run, "--out"]).arg(dir));
    let status = l.wait_for(limit).unwrap_or_else(|| panic!("{args:?} did not finish within {limit:?}"));
    assert!(processes_of(&run).is_empty(), "left running: {:?}", processes_of(&run));
    status
}

/// The rows of margins.csv keyed by (step, robot), each as column -> value.
fn margins(dir: &Path) -> HashMap<(u64, u64), HashMap<String, f64>> {
    let mut r = csv::Reader::from_path(dir.join("margins.csv")).unwrap();
    let headers = r.headers().unwrap().clone();
    let mut out = HashMap::new();
    for rec in r.records() {
        let rec = rec.unwrap();
        let row: HashMap<String, f64> = headers.iter().zip(rec.iter()).filter_map(|(k, v)| Some((k.to_string(), v.parse().ok()?))).collect();
        out.insert((row["step"] as u64, row["robot"] as u64), row);
    }
    out
}

#[test]
fn the_section4_example_is_the_default_scenario() {
    let file = Scenario::load(&example("section4.toml")).unwrap();
    assert_eq!(file, paper_section4(), "examples/section4.toml is no longer the built-in Section IV");
}

#[test]
fn the_mirror_example_runs_as_section4s_mirror_image() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let limit = Duration::from_secs(120);
    assert!(launch(&["--in-process", "--duration", "30"], a.path(), limit).success());
    assert!(launch(&["--in-process", "--duration", "30", "--scenario", example("section4-mirror.toml").to_str().unwrap()], b.path(), limit).success());
    let (original, mirror) = (margins(a.path()), margins(b.path()));
    assert_eq!(original.len(), mirror.len());
    assert!(original.len() > 1_000, "{} rows", original.len());
    let negated = ["y", "theta", "omega", "vhat_y"];
    for (key, row) in &original {
        let m = &mirror[key];
        for (column, &x) in row {
            let want = if negated.contains(&column.as_str()) { -x } else { x };
            let got = m[column];
            // Headings are wrapped: -pi and pi are the same heading.
            let diff = if column == "theta" { (got - want).sin().abs() } else { (got - want).abs() };
            assert!(diff <= 1e-9, "step {} robot {}: {column} {got} in the mirror, {x} in Section IV", key.0, key.1);
        }
    }
    assert_eq!(typed_summary(b.path()).verdict, "pass");
}

#[test]
fn the_ring_example_passes_its_obstacle_encounter() {
    // Through the obstacles' closest approach at t = 125.5 s.
    let dir = tempfile::tempdir().unwrap();
    let status = launch(&["--in-process", "--duration", "130", "--scenario", example("ring-12.toml").to_str().unwrap()], dir.path(), Duration::from_secs(300));
    let v = typed_summary(dir.path());
    assert!(status.success(), "{status:?}: {}", v.verdict);
    assert_eq!(v.verdict, "pass");
    assert_eq!(v.n, 12);
    let margin = v.extremes.min_obstacle_margin_18.value;
    assert!(margin > 0.0 && margin < 0.5, "the ring met the obstacles: smallest obstacle margin {margin} m");
}

#[test]
fn the_link_fault_example_keeps_discs_apart_and_fails_on_the_funnel() {
    // The README's command, distributed, for the whole 60 s (about 10 s here).
    let dir = tempfile::tempdir().unwrap();
    let file = example("ring-20-sampled.toml");
    let status = launch(&["--scenario", file.to_str().unwrap(), "--link", "delay=10,jitter=3"], dir.path(), Duration::from_secs(300));
    let v: Summary = typed_summary(dir.path());
    assert_eq!(status.code(), Some(1), "the verdict is FAIL: {}", v.verdict);
    assert_eq!(v.verdict, "fail");
    assert_eq!(v.steps, 600_000, "the whole run");
    assert!(v.unchecked_gaps.is_empty());
    assert_eq!(v.violations.collisions(), 0, "no two discs touched: {:?}", v.violations);
    assert!(v.violations.funnel_14 > 0, "{:?}", v.violations);
    assert!(v.fallbacks.world_stop_steps > 0, "the world braked robots whose command ran out");
    let mean = v.link.as_ref().expect("the link's report").readings.delay_ms_mean;
    assert!((9.0..=11.0).contains(&mean), "readings {mean} ms late on average");
}

#[test]
fn the_hosts_example_gives_the_one_host_trajectory() {
    let (remote, local) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let hosts = example("hosts-local.toml");
    assert!(launch(&["--hosts", hosts.to_str().unwrap(), "--duration", "2"], remote.path(), Duration::from_secs(180)).success());
    assert!(launch(&["--in-process", "--duration", "2"], local.path(), Duration::from_secs(60)).success());
    let (r, l) = (typed_summary(remote.path()), typed_summary(local.path()));
    assert_eq!(r.verdict, "pass");
    assert_eq!(r.fingerprint, l.fingerprint, "robots 4 and 5 on host b changed the trajectory");
    assert!(remote.path().join("logs/bridge-b.jsonl").exists(), "host b's bridge ran");
}
