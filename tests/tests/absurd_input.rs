//! Absurd but finite input: validation refuses it with a message, or a short run of what
//! it accepts ends, with a summary, in bounded time; and the end of a run honours SIGTERM.

use enclose_launch::inprocess::InProcessLink;
use enclose_monitor::{Monitor, OutputRates};
use enclose_truth::scenario::{paper_section4, Scenario};
use enclose_world::lockstep::{self, RunOptions};
use enclose_world::World;
use proptest::prelude::*;
use std::time::Duration;

/// Paths (as `toml` keys and array indices) to every float of the paper's scenario.
fn float_paths(v: &toml::Value, at: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        toml::Value::Float(_) => out.push(at.clone()),
        toml::Value::Table(t) => {
            for (k, x) in t {
                at.push(k.clone());
                float_paths(x, at, out);
                at.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                at.push(i.to_string());
                float_paths(x, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}

fn set(v: &mut toml::Value, path: &[String], x: f64) {
    let slot = path.iter().fold(v, |v, k| match v {
        toml::Value::Table(t) => t.get_mut(k).unwrap(),
        toml::Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
        _ => unreachable!(),
    });
    *slot = toml::Value::Float(x);
}

const EXTREMES: [f64; 16] = [1e308, -1e308, 1e-320, -1e-320, 0.0, -0.0, 1e30, -1e30, 1e-30, 1e6, -1e6, 1e-6, 3.0, -3.0, 2e4, 7.5e-4];

/// A short in-process run of `s` in a thread: its summary's verdict, or None if it did
/// not end within a minute.
fn short_run(mut s: Scenario) -> Option<String> {
    s.duration = s.duration.min(400.0 * s.step);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let dir = tempfile::tempdir().unwrap();
        let monitor = Monitor::create(dir.path(), &s, OutputRates::default(), "absurd").unwrap();
        let mut link = InProcessLink::new(&s, monitor).unwrap();
        let options = RunOptions { mode: "in-process".into(), ..RunOptions::default() };
        lockstep::run(&mut World::new(s.clone()), &mut link, &options).unwrap();
        let _ = tx.send(link.summary().map(|x| x.verdict.clone()).unwrap_or_default());
    });
    rx.recv_timeout(Duration::from_secs(60)).ok()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// One or two numbers of Section IV set to an extreme finite (or zero, or subnormal)
    /// value: validation refuses with a message naming a field, or the run it accepts
    /// ends with a summary.
    #[test]
    fn extreme_numbers_are_refused_or_run_to_an_end(
        picks in proptest::collection::vec((any::<prop::sample::Index>(), 0..EXTREMES.len()), 1..3),
    ) {
        let mut doc: toml::Value = toml::from_str(&paper_section4().to_toml()).unwrap();
        let mut paths = Vec::new();
        float_paths(&doc, &mut Vec::new(), &mut paths);
        let mut edits = Vec::new();
        for (i, x) in &picks {
            let path = &paths[i.index(paths.len())];
            set(&mut doc, path, EXTREMES[*x]);
            edits.push(format!("{} = {}", path.join("."), EXTREMES[*x]));
        }
        match Scenario::from_toml_str(&toml::to_string(&doc).unwrap(), "edited.toml") {
            Err(e) => {
                let text = e.to_string();
                prop_assert!(text.contains("edited.toml") && text.contains("field `"), "{edits:?}: {text}");
            }
            Ok(s) => {
                let verdict = short_run(s);
                prop_assert!(verdict.is_some(), "{edits:?}: the run did not end within a minute");
                prop_assert!(!verdict.unwrap().is_empty(), "{edits:?}: no summary");
            }
        }
    }
}

#[test]
fn sigterm_while_the_plots_render_ends_the_run_with_its_summary() {
    // The test hook delays the rendering by 10 minutes; the summary is written before it.
    let dir = tempfile::tempdir().unwrap();
    let mut run = enclose_tests::Guarded::spawn(
        std::process::Command::new(enclose_tests::bin("enclose-launch"))
            .args(["--in-process", "--duration", "0.5", "--run", &enclose_tests::unique_run("render"), "--out"])
            .arg(dir.path())
            .env("ENCLOSE_TEST_RENDER_DELAY", "600")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null()),
    );
    let log = dir.path().join("logs/in-process.jsonl");
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(&log).is_ok_and(|t| t.contains("rendering plots")) {
        assert!(std::time::Instant::now() < deadline, "the run did not reach its plots");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(std::process::Command::new("kill").args(["-TERM", &run.pid().to_string()]).status().unwrap().success());
    let status = run.wait_for(Duration::from_secs(60)).expect("it ends");
    assert_eq!(status.code(), Some(130), "{status:?}");
    assert_eq!(enclose_tests::typed_summary(dir.path()).verdict, "pass", "the summary was written before the plots");
    assert!(!dir.path().join("plots/fig2-trajectories.svg").exists());
}
