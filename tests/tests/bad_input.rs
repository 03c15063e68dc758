//! Bad scenarios and arguments: each exits non-zero (2 for a scenario) with a message
//! naming the file, the field and the rule, and never panics.

use enclose_tests::swarm::launcher;
use enclose_tests::{bin, run_bounded, wait_for, write_scenario};
use std::process::Command;
use std::time::Duration;

fn paper_toml() -> String {
    let out = run_bounded(Command::new(bin("enclose-world")).arg("--print-default-scenario"), Duration::from_secs(20));
    assert!(out.status.success());
    String::from_utf8(out.stdout).unwrap()
}

/// Runs the world on `text` and returns (exit code, stderr).
fn refuse(text: &str) -> (i32, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = write_scenario(dir.path(), "bad.toml", text);
    let out = run_bounded(Command::new(bin("enclose-world")).arg("--scenario").arg(&path).arg("--print-scenario"), Duration::from_secs(20));
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!err.contains("panicked"), "panic: {err}");
    assert!(err.contains("bad.toml"), "message does not name the file: {err}");
    (out.status.code().unwrap_or(-1), err)
}

fn expect(text: &str, needles: &[&str]) {
    let (code, err) = refuse(text);
    assert_eq!(code, 2, "exit code for: {err}");
    for n in needles {
        assert!(err.contains(n), "expected {n:?} in: {err}");
    }
}

fn edit(from: &str, to: &str) -> String {
    let t = paper_toml();
    assert!(t.contains(from), "default scenario lacks {from:?}");
    t.replacen(from, to, 1)
}

#[test]
fn default_scenario_prints_and_is_accepted() {
    let (code, err) = {
        let dir = tempfile::tempdir().unwrap();
        let path = write_scenario(dir.path(), "ok.toml", &paper_toml());
        let out = run_bounded(Command::new(bin("enclose-world")).arg("--scenario").arg(&path).arg("--print-scenario"), Duration::from_secs(20));
        (out.status.code(), String::from_utf8_lossy(&out.stderr).to_string())
    };
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn too_few_robots() {
    let t = paper_toml();
    let first = t.find("[[robots]]").unwrap();
    let second = t[first + 1..].find("[[robots]]").unwrap() + first + 1;
    expect(&t[..second], &["robots", "n >= 2"]);
}

#[test]
fn inconsistent_distance_bounds() {
    expect(&edit("desired_radius = 5.0", "desired_radius = 40.0"), &["constraints.desired_radius", "(8)"]);
}

#[test]
fn inconsistent_angle_bounds() {
    expect(&edit("desired_angle = 1.2566370614359172", "desired_angle = 0.3"), &["constraints.desired_angle", "(13)"]);
}

#[test]
fn angle_bounds_exceed_two_pi() {
    expect(&edit("angle_max = 1.4398966328953218", "angle_max = 1.5"), &["constraints.angle_max", "(10)"]);
}

#[test]
fn initial_state_violates_assumption_2() {
    expect(&edit("pose = [9.0, 7.0, 0.0]", "pose = [40.0, 7.0, 0.0]"), &["robots[0].pose", "Assumption 2"]);
}

#[test]
fn initial_state_violates_assumption_3() {
    expect(&edit("pose = [6.0, 12.0", "pose = [9.5, 7.6"), &["Assumption 3"]);
}

#[test]
fn obstacle_range_outside_its_interval() {
    expect(&edit("obstacle_range = 15.0", "obstacle_range = 31.0"), &["constraints.obstacle_range", "(r_c, rho_hi]"]);
    expect(&edit("obstacle_range = 15.0", "obstacle_range = 3.0"), &["constraints.obstacle_range", "(r_c, rho_hi]"]);
}

#[test]
fn non_positive_gain_and_step() {
    expect(&edit("k1 = 5.0", "k1 = -5.0"), &["gains.k1", "> 0"]);
    expect(&edit("step = 0.0001", "step = 0.0"), &["step", "> 0"]);
}

#[test]
fn infeasible_scenarios_and_a_bad_safety_table() {
    // Robot 2's sensor point 0.36 m from robot 1's: their 0.5 m discs overlap.
    expect(&edit("pose = [6.0, 12.0, -1.0471975511965976]", "pose = [9.3, 7.2, 0.0]"), &["robots[1].pose", "robots 1 and 2", "overlap"]);
    expect(&edit("rate = 1.0", "rate = 0.0"), &["safety.rate", "[1e-6, 1]"]);
    expect(&edit("proximity_range = 1.0", "proximity_range = -1.0"), &["safety.proximity_range", "[0.001, 100] m"]);
    expect(&edit("radius = 0.5", "radius = 0.5\nmax_speed = -1.0"), &["robots[0].max_speed", "> 0"]);
    expect(&edit("enabled = true", "enabled = true\nmargin = 0.1"), &["unknown field", "margin"]);
    // Obstacle 1 goes 0.6 m/s: a bound of 0.5 for the obstacles is refused, naming it.
    expect(&edit("enabled = true", "enabled = true\nobstacle_speed_bound = 0.5"), &["obstacles[0].motion", "faster than safety.obstacle_speed_bound = 0.5"]);
}

#[test]
fn more_robots_than_supported_are_refused_up_front_and_256_run_in_process() {
    let out = run_bounded(Command::new(bin("enclose-world")).args(["-n", "257", "--duration", "1"]), Duration::from_secs(20));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("-n 257") && err.contains("at most 256 robots"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let out = run_bounded(Command::new(bin("enclose-launch")).args(["-n", "257", "--duration", "1", "--out"]).arg(dir.path()), Duration::from_secs(20));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("at most 256 robots") && !dir.path().join("logs/world.jsonl").exists(), "refused before anything starts: {err}");
    let out = run_bounded(
        Command::new(bin("enclose-launch")).args(["-n", "256", "--in-process", "--duration", "0.01", "--out"]).arg(dir.path()),
        Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(0), "256 robots run in-process: {}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn unknown_keys_wrong_types_and_malformed_toml() {
    expect(&edit("k1 = 5.0", "k1 = 5.0\nk9 = 1.0"), &["unknown field", "k9"]);
    expect(&edit("k1 = 5.0", "k1 = \"five\""), &["k1"]);
    expect(&edit("k1 = 5.0", "k1 = = 5"), &["not a valid scenario file"]);
    expect(&edit("k1 = 5.0", "k1 = nan"), &["gains.k1", "finite"]);
}

#[test]
fn missing_file_and_bad_arguments() {
    let out = run_bounded(Command::new(bin("enclose-world")).args(["--scenario", "/nonexistent/x.toml", "--print-scenario"]), Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/x.toml"));
    let out = run_bounded(Command::new(bin("enclose-world")).arg("--no-such-flag"), Duration::from_secs(20));
    assert_ne!(out.status.code(), Some(0));
    let out = run_bounded(Command::new(bin("enclose-agent")).args(["--robot", "0", "--run", "x"]), Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2), "bad input is exit 2 for every binary");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("'0' for '--robot") && stderr.contains("start at 1"), "{stderr}");
    let bridge = ["--run", "x", "--side", "agents", "--robots", "1", "--zenoh-config", "/nonexistent.json5"];
    let out = run_bounded(Command::new(bin("enclose-bridge")).args(bridge), Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--side agents needs --host"));
    let out = run_bounded(Command::new(bin("enclose-world")).args(["--scenario", "/dev/zero", "--print-scenario"]), Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a regular file"), "a device is not read until memory runs out");
    let out = run_bounded(Command::new(bin("enclose-world")).args(["-n", "1", "--print-scenario"]), Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("n >= 2"));
    // A time flag out of range is refused up front, not a panic inside Duration.
    for (binary, flag) in [("enclose-agent", "--connect-timeout=-1"), ("enclose-world", "--command-timeout=1e30"), ("enclose-monitor", "--world-timeout=nan")] {
        let out = run_bounded(Command::new(bin(binary)).args(["--run", "x", flag]), Duration::from_secs(20));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{binary} {flag}: {err}");
        let name = flag.split('=').next().unwrap();
        assert!(err.contains(name) && err.contains("finite, not negative") && !err.contains("panicked"), "{err}");
    }
    // A clock offset that is not one, for every binary that stamps or reads the time.
    let offset = enclose_common::logging::WALL_CLOCK_OFFSET_VAR;
    let cases: [(&str, &[&str]); 5] = [
        ("enclose-world", &["--print-scenario"]),
        ("enclose-launch", &["--duration", "1"]),
        ("enclose-agent", &["--robot", "1", "--run", "x"]),
        ("enclose-bridge", &["--run", "x", "--side", "agents", "--host", "b", "--robots", "1", "--zenoh-config", "z.json5"]),
        ("enclose-monitor", &["--row-header"]),
    ];
    for (binary, args) in cases {
        let out = run_bounded(Command::new(bin(binary)).args(args).env(offset, "5s"), Duration::from_secs(20));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{binary} with {offset}=5s: {err}");
        assert!(err.contains(&format!("{offset}=\"5s\"")) && err.contains("seconds") && !err.contains("panicked"), "{binary}: {err}");
    }
    // A sweep of a run directory without a summary, or of an argument without a label.
    let dir = tempfile::tempdir().unwrap();
    let figure = dir.path().join("sweep.svg");
    let missing = format!("exact={}", dir.path().join("no-run").display());
    for (run, said) in [(missing.as_str(), "no-run/summary.json"), ("no-label", "is not LABEL=RUN_DIR")] {
        let out = run_bounded(Command::new(bin("enclose-monitor")).arg("--sweep-plot").arg(&figure).args(["--sweep-run", run]), Duration::from_secs(20));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{run}: {err}");
        assert!(err.contains(said) && !figure.exists(), "{run}: {err}");
    }
}

#[test]
fn launcher_refuses_bad_arguments_before_starting_anything() {
    let cases: &[(&[&str], &str)] = &[
        (&["--no-such-flag"], "unexpected argument '--no-such-flag'"),
        (&["-n", "two"], "-n must be a whole number, got 'two'"),
        (&["--scenario", "/nonexistent/s.toml"], "scenario file '/nonexistent/s.toml': it does not exist"),
        (&["--chaos", "down=1s"], "--chaos needs kill-every=S"),
        (&["--chaos", "kill-every=soon"], "kill-every needs a number of seconds, got 'soon'"),
        (&["--chaos", "kill-every=1s,foo=1"], "unknown --chaos item 'foo=1'"),
        (&["--chaos", "kill-every=1s,until=x"], "until needs a number of seconds, got 'x'"),
        (&["--chaos", "kill-every=1s,target=agent-0"], "got 'agent-0'"),
        (&["--chaos", "kill-every=1s,target=agent-9"], "target=agent-9: the scenario has 5 robots"),
        (&["--restart", "always"], "--restart must be 'no' or 'on-failure[,max=N][,backoff=S]', got 'always'"),
        (&["--in-process", "--chaos", "kill-every=1s"], "--chaos and --restart need the distributed mode"),
        (&["--restart", "on-failure,backoff=1e300"], "backoff needs a number of seconds, got '1e300'"),
        (&["--cpus", "0-18446744073709551615"], "CPU 18446744073709551615 is beyond the 1024 CPUs"),
        (&["--scenario", "/"], "scenario file '/': it is a directory"),
        (&["--scenario", "/dev/zero"], "scenario file '/dev/zero': it is not a regular file"),
        (&["--speed-bound", "-5"], "'-5' is not a speed"),
        (&["--pace", "0"], "'0' is not a pace"),
        (&["--pace", "2", "--clock", "realtime"], "--pace holds a lockstep run to a pace"),
        (&["--timeline", "local"], "invalid value 'local' for '--timeline"),
    ];
    for (args, message) in cases {
        let dir = tempfile::tempdir().unwrap();
        let out = run_bounded(launcher().args(*args).args(["--duration", "1", "--out"]).arg(dir.path()), Duration::from_secs(120));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(message), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!dir.path().join("record.bin").exists(), "{args:?}: nothing was started");
    }
}

#[test]
fn launcher_set_refuses_a_bad_key_item_or_value_naming_the_flag_and_the_key() {
    let cases: &[(&[&str], &[&str])] = &[
        (&["--set", "step"], &["invalid value 'step' for '--set <KEY=VALUE>'", "no '='"]),
        (&["--set", "robots.0.radius=1"], &["'--set <KEY=VALUE>'", "numbered from 1"]),
        (&["--set", "stpe=0.5"], &["--set stpe=0.5: unknown field `stpe`"]),
        (&["--set", "gains.lw=sampled"], &["--set gains.lw=sampled: unknown field `lw`"]),
        (&["--set", "robots.6.max_speed=0.3"], &["--set robots.6.max_speed=0.3: `robots` has 5 items (robots.1 to robots.5): there is no `robots.6`"]),
        (&["-n", "3", "--set", "robots.*.radius=0.4", "--set", "robots.4.radius=1"], &["--set robots.4.radius=1: `robots` has 3 items"]),
        (&["--set", "safety.speed_bound=fast"], &["--set safety.speed_bound=fast: invalid type: string \"fast\", expected f64 in `safety.speed_bound`"]),
        (&["--set", "gains.law=fastest"], &["--set gains.law=fastest: unknown variant `fastest`"]),
        // Validation sees the scenario every --set made.
        (&["--set", "step=-1"], &["Section IV scenario with --set step=-1: invalid scenario", "field `step` = -1"]),
    ];
    for (args, messages) in cases {
        let dir = tempfile::tempdir().unwrap();
        let out = run_bounded(
            Command::new(bin("enclose-launch")).args(*args).args(["--in-process", "--duration", "1", "--out"]).arg(dir.path()),
            Duration::from_secs(20),
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        for m in *messages {
            assert!(err.contains(m), "{args:?}: expected {m:?} in: {err}");
        }
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!dir.path().join("scenario.toml").exists(), "{args:?}: nothing was started");
    }
}

#[test]
fn launcher_set_overrides_the_scenario_the_run_records() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["-n", "5", "--in-process", "--duration", "1", "--set", "gains.law=sampled", "--set", "control_period=0.01", "--set", "robots.2.max_speed=3"];
    let out =
        run_bounded(Command::new(bin("enclose-launch")).args(args).args(["--set", "name=\"set by --set\"", "--out"]).arg(dir.path()), Duration::from_secs(60));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(matches!(out.status.code(), Some(0 | 1)), "{err}");
    let s = enclose_truth::scenario::Scenario::load(&dir.path().join("scenario.toml")).unwrap();
    assert_eq!((s.gains.law, s.control_period, s.duration), (enclose_common::brief::Law::Sampled, Some(0.01), 1.0));
    assert_eq!(s.robots.iter().map(|r| r.max_speed).collect::<Vec<_>>(), [None, Some(3.0), None, None, None]);
    // Nothing else changed: the ring of -n 5 with the four overrides.
    let mut want = enclose_truth::scenario::ring_scenario(5);
    want.name = "set by --set".into();
    (want.gains.law, want.control_period, want.duration) = (enclose_common::brief::Law::Sampled, Some(0.01), 1.0);
    want.robots[1].max_speed = Some(3.0);
    assert_eq!(s, want);
    let summary = enclose_tests::typed_summary(dir.path());
    assert_eq!(summary.scenario, "set by --set", "{summary:#?}");
}

/// Runs `bin args` with its stderr (or its stdout, `on_stdout`) on /dev/full, where every
/// write fails with "no space left on device", as a `logs/*.stderr` on a full disk.
fn status_with_a_full(stream_is_stdout: bool, name: &str, args: &[&str]) -> Option<i32> {
    use std::process::Stdio;
    let full = || Stdio::from(std::fs::OpenOptions::new().write(true).open("/dev/full").expect("/dev/full"));
    let mut cmd = Command::new(bin(name));
    cmd.args(args).stdin(Stdio::null());
    if stream_is_stdout {
        cmd.stdout(full()).stderr(Stdio::null());
    } else {
        cmd.stdout(Stdio::null()).stderr(full());
    }
    let mut child = enclose_tests::Guarded::spawn(&mut cmd);
    child.wait_for(Duration::from_secs(30)).expect("it ends").code()
}

/// A stream that cannot be written loses what was said on it, not the exit status: bad
/// input exits as it does with a working stderr (2; a panic in `eprintln!` made it 101),
/// and a program whose stdout is its product (a scenario, a table) says it could not
/// write it and exits 4, the machine's fault.
#[test]
fn a_stream_that_cannot_be_written_changes_no_exit_status_but_its_own() {
    let nowhere = "/nonexistent/scenario.toml";
    let cases: [(&str, &[&str]); 5] = [
        ("enclose-world", &["--scenario", nowhere]),
        ("enclose-launch", &["--scenario", nowhere]),
        ("enclose-agent", &["--robot", "1", "--run", "not a run name"]),
        ("enclose-bridge", &["--side", "agents", "--robots", "4", "--zenoh-config", nowhere]),
        ("enclose-monitor", &["--show", "/nonexistent/run"]),
    ];
    for (name, args) in cases {
        let heard = run_bounded(Command::new(bin(name)).args(args), Duration::from_secs(30));
        assert!(!heard.status.success() && !heard.stderr.is_empty(), "{name} {args:?}: it fails and says why");
        assert_eq!(status_with_a_full(false, name, args), heard.status.code(), "{name} {args:?} with stderr on /dev/full");
    }
    for (name, args) in [("enclose-world", &["--print-default-scenario"][..]), ("enclose-monitor", &["--row-header"])] {
        let heard = run_bounded(Command::new(bin(name)).args(args), Duration::from_secs(30));
        assert_eq!(heard.status.code(), Some(0), "{name} {args:?}");
        assert_eq!(status_with_a_full(true, name, args), Some(4), "{name} {args:?} with stdout on /dev/full");
    }
}

/// `scripts/launch_swarm.sh` builds the bridge only for runs with `--hosts`: a launcher
/// whose directory has no bridge refuses such a run at once, saying what to build, and
/// starts nothing (no run directory).
#[test]
fn hosts_without_a_built_bridge_are_refused_naming_what_to_build() {
    let dir = tempfile::tempdir().unwrap();
    let launcher = dir.path().join("enclose-launch");
    std::fs::copy(bin("enclose-launch"), &launcher).unwrap();
    // A fork in another test's thread may hold the fresh copy open for writing for a
    // moment (exec then fails with ETXTBSY, rust-lang/rust#114554): wait, bounded, until
    // it runs.
    wait_for("the copied launcher runs", Duration::from_secs(10), || {
        Command::new(&launcher).arg("--version").output().map_or_else(|e| e.raw_os_error() != Some(26), |_| true)
    });
    let hosts = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/hosts-local.toml");
    let out_dir = dir.path().join("run");
    let out = run_bounded(Command::new(&launcher).arg("--hosts").arg(&hosts).arg("--out").arg(&out_dir), Duration::from_secs(20));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("enclose-bridge is not built") && stderr.contains("cargo build --release -p enclose-bridge"), "{stderr}");
    assert!(!out_dir.exists(), "nothing started");
}
