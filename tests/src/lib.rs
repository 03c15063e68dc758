//! Helpers for the end-to-end tests in `tests/tests/`: locating the built binaries,
//! running processes with bounded waits, reading run directories.

pub mod netns;
pub mod swarm;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// Directory holding the binaries of the profile this test was built with.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test>-<hash>
    exe.parent().and_then(Path::parent).expect("target/<profile>").to_path_buf()
}

/// Path of binary `name`, which must have been built (`cargo build --release --bins`;
/// `scripts/test.sh` does it).
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    let profile = if cfg!(debug_assertions) { "" } else { " --release" };
    assert!(
        p.exists(),
        "{} is missing: the end-to-end tests run the binaries; build them first with `cargo build{profile} --workspace --bins`, or run the whole suite with scripts/test.sh",
        p.display()
    );
    p
}

/// A run name no other test or run uses.
pub fn unique_run(tag: &str) -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
    format!("t-{tag}-{}-{nanos}", std::process::id())
}

/// Removes what iceoryx2 leaves for run `run` once its processes are gone (as the
/// launcher does after a run).
pub fn remove_run_leftovers(run: &str) {
    enclose_bus::remove_leftovers(run);
}

/// Whether this test process runs as root (the tests of other hosts need it).
pub fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|s| s.lines().any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(1) == Some("0")))
}

/// Waits (bounded) until `done` holds; fails the test naming `what` if it does not
/// within `limit`.
pub fn wait_for(what: &str, limit: Duration, done: impl Fn() -> bool) {
    let deadline = Instant::now() + limit;
    while !done() {
        assert!(Instant::now() < deadline, "{what}: not within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The iceoryx2 files of run `run` on this machine (in `/dev/shm` and `/tmp/iceoryx2`,
/// of every IPC domain).
pub fn iceoryx_files_of(run: &str) -> Vec<String> {
    fn walk(dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            if e.path().is_dir() {
                walk(&e.path(), out);
            } else {
                out.push(e.file_name().to_string_lossy().into_owned());
            }
        }
    }
    let mut all = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        walk(Path::new(dir), &mut all);
    }
    all.retain(|n| n.starts_with(&format!("iox2_enclose_{run}.")));
    all
}

/// Stops `child` the way the launcher stops its processes: SIGTERM (which the launcher
/// passes on to the run's processes), then SIGKILL after 5 s; then reaps it. A SIGKILL
/// alone would leave a launcher's world, monitor and agents running until their own
/// timeouts.
fn stop(child: &mut Child) {
    if matches!(child.try_wait(), Ok(None)) {
        let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
        let deadline = Instant::now() + Duration::from_secs(5);
        while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// A child process that is stopped (SIGTERM, then SIGKILL) and reaped when dropped.
pub struct Guarded(pub Option<Child>);

impl Guarded {
    pub fn spawn(cmd: &mut Command) -> Self {
        Guarded(Some(cmd.stdin(Stdio::null()).spawn().expect("spawn")))
    }

    /// [`Guarded::spawn`] with a pipe to the child's stdin (`Guarded::stdin`).
    pub fn spawn_with_stdin(cmd: &mut Command) -> Self {
        Guarded(Some(cmd.stdin(Stdio::piped()).spawn().expect("spawn")))
    }

    /// The pipe to the child's stdin, if spawned with one.
    pub fn stdin(&mut self) -> Option<&mut std::process::ChildStdin> {
        self.0.as_mut()?.stdin.as_mut()
    }

    pub fn pid(&self) -> u32 {
        self.0.as_ref().expect("running").id()
    }

    /// Waits at most `limit` for the process to exit; stops it if it does not.
    pub fn wait_for(&mut self, limit: Duration) -> Option<ExitStatus> {
        let child = self.0.as_mut()?;
        let deadline = Instant::now() + limit;
        loop {
            if let Some(status) = child.try_wait().expect("try_wait") {
                self.0 = None;
                return Some(status);
            }
            if Instant::now() >= deadline {
                stop(child);
                self.0 = None;
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            stop(c);
        }
    }
}

/// Runs `cmd` to completion within `limit` (killing it otherwise) and returns its output.
pub fn run_bounded(cmd: &mut Command, limit: Duration) -> Output {
    let child = cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
    let pid = child.id();
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = done.clone();
    let watchdog = std::thread::spawn(move || {
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline {
            if flag.load(std::sync::atomic::Ordering::Relaxed) {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = Command::new("kill").arg("-KILL").arg(pid.to_string()).status();
        true
    });
    let out = child.wait_with_output().expect("wait");
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    assert!(!watchdog.join().unwrap(), "{cmd:?} did not finish within {limit:?}");
    out
}

/// Reads `summary.json` of a run directory as the monitor's [`Summary`](enclose_monitor::summary::Summary).
pub fn typed_summary(dir: &Path) -> enclose_monitor::summary::Summary {
    enclose_monitor::summary_file::read(dir).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs `s` (which validation must accept) in one process, lockstep, under `link` if
/// given, and returns the monitor's summary: a whole run without IPC.
pub fn in_process_summary(s: &enclose_truth::scenario::Scenario, link: Option<enclose_truth::link::LinkSpec>) -> enclose_monitor::summary::Summary {
    use enclose_world::lockstep::{self, RunOptions};
    s.validate().expect("a setting validation accepts");
    let dir = tempfile::tempdir().unwrap();
    let monitor = enclose_monitor::Monitor::create(dir.path(), s, enclose_monitor::OutputRates::default(), "in-process").unwrap();
    let mut l = enclose_launch::inprocess::InProcessLink::new(s, monitor).unwrap();
    let options = RunOptions { mode: "in-process".into(), link, ..RunOptions::default() };
    lockstep::run(&mut enclose_world::World::new(s.clone()), &mut l, &options).unwrap();
    l.summary().expect("summary").clone()
}

/// Reads `summary.json` of a run directory as untyped JSON, only for checks of the file
/// itself (a field absent, not merely null); read its fields with [`typed_summary`], where a
/// renamed or retyped field is a compile error, not a silent null.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// Writes a scenario TOML file into `dir`.
pub fn write_scenario(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
