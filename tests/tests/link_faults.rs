//! End-to-end: link faults (`--link`) through the launcher. In lockstep a seeded spec is
//! the same run again, in-process and distributed alike; what was applied is in the
//! summary; a spec that cannot hold is refused with exit 2.

use enclose_monitor::summary::Summary;
use enclose_tests::{bin, run_bounded, summary, typed_summary, unique_run};
use std::process::Command;
use std::time::Duration;

const SPEC: &str = "delay=5,jitter=2,loss=0.05,seed=3";

fn run(dir: &std::path::Path, extra: &[&str]) -> Summary {
    let mut cmd = Command::new(bin("enclose-launch"));
    cmd.args(["--duration", "3", "--control-period", "0.01", "--law", "sampled", "--run", &unique_run("link"), "--out"]).arg(dir).args(extra);
    let out = run_bounded(&mut cmd, Duration::from_secs(120));
    assert!(matches!(out.status.code(), Some(0 | 1)), "the run ended with a verdict: {}", String::from_utf8_lossy(&out.stderr));
    typed_summary(dir)
}

#[test]
fn a_seeded_link_is_the_same_run_again_in_process_and_distributed() {
    let dirs: Vec<_> = (0..4).map(|_| tempfile::tempdir().unwrap()).collect();
    let a = run(dirs[0].path(), &["--in-process", "--link", SPEC]);
    let b = run(dirs[1].path(), &["--in-process", "--link", SPEC]);
    let other = run(dirs[2].path(), &["--in-process", "--link", "delay=5,jitter=2,loss=0.05,seed=4"]);
    let dist = run(dirs[3].path(), &["--link", SPEC]);
    assert_eq!(a.fingerprint, b.fingerprint, "the same spec, the same trajectory");
    assert_eq!(a.link, b.link, "the same messages delayed and lost");
    assert_ne!(a.fingerprint, other.fingerprint, "another seed, another run");
    assert_eq!(dist.mode, "distributed");
    assert_eq!(dist.fingerprint, a.fingerprint, "distributed lockstep over the faulty link is the in-process run");
    assert_eq!(dist.link, a.link);
    assert_eq!(dist.frames_seen, 30_001, "every step checked");
    let l = a.link.as_ref().expect("link");
    assert_eq!(l.spec.delay_ms, 5.0);
    assert_eq!(l.spec.seed, 3);
    let readings = &l.readings;
    assert_eq!(readings.sent, 5 * 301, "every robot's reading at every control instant");
    let (sent, lost) = (readings.sent, readings.lost);
    assert_eq!(readings.delivered + lost, sent);
    assert!(lost > 0 && lost < sent / 5, "{lost} of {sent} lost at p = 0.05");
    let (mean, max) = (readings.delay_ms_mean, readings.delay_ms_max);
    assert!((4.5..=5.5).contains(&mean) && max <= 7.0 + 1e-9, "delays of 5 +- 2 ms: mean {mean}, max {max}");
    assert!(l.commands.sent > 0);
    // Without --link no link section at all.
    let clean = tempfile::tempdir().unwrap();
    run(clean.path(), &["--in-process"]);
    // Raw JSON: the section is absent from the file, not only null (which reads as None).
    assert!(summary(clean.path()).get("link").is_none());
}

#[test]
fn a_link_spec_that_cannot_hold_is_refused() {
    for (extra, says) in [
        (&["--link", "delay=-5"][..], "--link delay=-5: expected simulated milliseconds within [0, 10000]"),
        (&["--link", "loss=1.5"][..], "loss=1.5: expected a probability within [0, 1)"),
        (&["--link", "delay=1,robot=9"][..], "--link robot=9: the run has 5 robots"),
        (&["--link", "delay=1", "--chaos", "kill-every=5,target=world"][..], "cannot be combined with --chaos target=world"),
    ] {
        let mut cmd = Command::new(bin("enclose-launch"));
        cmd.args(["--duration", "1", "--run", &unique_run("link-refused")]).args(extra);
        let out = run_bounded(&mut cmd, Duration::from_secs(20));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(says), "{extra:?}: {stderr}");
    }
}
