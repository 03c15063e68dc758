//! End-to-end: a host of agents reached through a real sshd (Debian's openssh-server,
//! in the second network namespace, with a key the test makes), as a fleet's hosts are.
//! Its programs keep a wall clock an hour behind the world's host's
//! (`ENCLOSE_WALL_CLOCK_OFFSET`), so that the clocks the bridges measure over the
//! heartbeat differ as two computers' do. And the launcher killed outright: the programs
//! it started over ssh hang up and end, and clean up after themselves.

use enclose_common::logging::WALL_CLOCK_OFFSET_VAR;
use enclose_tests::netns::{hosts_file, TwoHosts, ADDRESS_B};
use enclose_tests::swarm::processes_of;
use enclose_tests::{bin, run_bounded, typed_summary, unique_run, wait_for, Guarded};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

const REMOTE: [usize; 3] = [3, 4, 5];

/// How far host b's wall clock is behind the world's host's: far more than any run here
/// takes, so that a stamp read on the wrong clock is told from any real delay.
const BEHIND_NS: i64 = 3_600_000_000_000;

/// One test at a time: each runs a whole swarm on two hosts.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Two hosts, an sshd on the second, and the hosts file that reaches it. Dropped (a test
/// passed or failed), sshd goes first, then the namespaces.
struct Fleet {
    _sshd: Guarded,
    hosts: TwoHosts,
    file: PathBuf,
}

/// Run `run`'s processes and files: whatever is left of them when dropped (a failed
/// assertion) is killed and removed, here and over ssh.
struct RunGuard<'a>(&'a str);

impl Drop for RunGuard<'_> {
    fn drop(&mut self) {
        for line in processes_of(self.0) {
            if let Some(pid) = line.split_whitespace().next() {
                let _ = Command::new("kill").args(["-KILL", pid]).status();
            }
        }
        enclose_tests::remove_run_leftovers(self.0);
    }
}

fn run_quietly(cmd: &mut Command) {
    let out = run_bounded(cmd, Duration::from_secs(30));
    assert!(out.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// The fleet, its keys and sshd's configuration in `dir`.
fn fleet(dir: &Path) -> Fleet {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    assert!(enclose_tests::is_root(), "these tests make network namespaces and run sshd: run them as root (CI does)");
    let hosts = TwoHosts::create(NEXT.fetch_add(1, Ordering::Relaxed)).unwrap_or_else(|e| panic!("creating two hosts (as root, with iproute2): {e}"));
    let keygen = |file: &str| run_quietly(Command::new("ssh-keygen").args(["-q", "-t", "ed25519", "-N", "", "-f"]).arg(dir.join(file)));
    keygen("client");
    keygen("host_key");
    std::fs::copy(dir.join("client.pub"), dir.join("authorized_keys")).unwrap();
    let config = format!(
        "ListenAddress {ADDRESS_B}\nPort 22\nHostKey {dir}/host_key\nAuthorizedKeysFile {dir}/authorized_keys\nPermitRootLogin prohibit-password\nPasswordAuthentication no\nKbdInteractiveAuthentication no\nUsePAM no\nStrictModes no\nPidFile {dir}/sshd.pid\n",
        dir = dir.display()
    );
    std::fs::write(dir.join("sshd_config"), config).unwrap();
    // sshd's privilege separation directory, which the package's service would make.
    std::fs::create_dir_all("/run/sshd").unwrap();
    let log = dir.join("sshd.log");
    let sshd = Guarded::spawn(
        Command::new("ip")
            .args(["netns", "exec", &hosts.b, "/usr/sbin/sshd", "-D", "-e", "-f"])
            .arg(dir.join("sshd_config"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap()),
    );
    wait_for("sshd listening", Duration::from_secs(20), || std::fs::read_to_string(&log).unwrap_or_default().contains("Server listening on"));
    let key = dir.join("client").display().to_string();
    // No user or system ssh configuration, no agent's keys: this key, this host.
    let mut exec: Vec<String> = ["ssh", "-tt", "-F", "/dev/null", "-i", &key, "-o", "IdentitiesOnly=yes", "-o", "BatchMode=yes"].map(String::from).to_vec();
    exec.extend(
        ["-o", "StrictHostKeyChecking=no", "-o", "UserKnownHostsFile=/dev/null", "-o", "LogLevel=ERROR", &format!("root@{ADDRESS_B}")].map(String::from),
    );
    // The host's clock, an hour behind. (Not libfaketime: iceoryx2's sleeps on the monotonic
    // clock fail under it with EINVAL, and the programs end.)
    exec.extend(["env".to_string(), format!("{WALL_CLOCK_OFFSET_VAR}=-{}", BEHIND_NS / 1_000_000_000)]);
    let file = hosts_file(dir, &REMOTE, &exec);
    Fleet { _sshd: sshd, hosts, file }
}

/// The launcher, started on host `a`, over the fleet's hosts file.
fn launcher(f: &Fleet, out: &Path, run: &str, args: &[&str]) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", &f.hosts.a]).arg(bin("enclose-launch")).args(args).args(["--run", run, "--out"]).arg(out).arg("--hosts").arg(&f.file);
    c.stdin(Stdio::null());
    c
}

/// Hop `hop` of a process's timing log `timing/NAME.hlog`.
fn hop(dir: &Path, name: &str, hop: &str) -> hdrhistogram::Histogram<u64> {
    let path = dir.join(format!("timing/{name}.hlog"));
    let hops = enclose_common::timing::read_log(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
    hops.into_iter().find(|(n, _)| n == hop).unwrap_or_else(|| panic!("{}: no hop {hop}", path.display())).1
}

#[test]
fn a_host_over_ssh_with_its_clock_an_hour_behind_is_measured_and_its_stamps_cross_onto_each_clock() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let f = fleet(dir.path());
    let out = dir.path().join("run");
    // Lockstep: the world times every command's age there (in real time it places each
    // command by its stamp).
    let args = ["--duration", "1"];
    let run = unique_run("ssh-clock");
    let _left = RunGuard(&run);
    let started = Instant::now();
    let ran = run_bounded(&mut launcher(&f, &out, &run, &args), Duration::from_secs(180));
    let took = started.elapsed().as_nanos() as u64;
    let said = |name: &str| std::fs::read_to_string(out.join(format!("logs/{name}.stderr"))).unwrap_or_default();
    assert_eq!(ran.status.code(), Some(0), "{}\nbridge-b: {}", String::from_utf8_lossy(&ran.stderr), said("bridge-b"));
    let s = typed_summary(&out);
    assert_eq!(s.frames_seen, 10_001, "every step integrated and checked");
    for r in REMOTE {
        let log = std::fs::read_to_string(out.join(format!("logs/agent-{r}.jsonl"))).unwrap();
        assert!(log.contains("agent joined the run"), "robot {r}'s agent, started over ssh, joined");
    }
    // The clock: within half the round trip of its exchange, which is what NTP's
    // arithmetic promises whatever the two ways took (and the offset set is exact).
    let c = s.host_clocks.get("b").unwrap_or_else(|| panic!("no clock of host b in the summary: {:?}", s.host_clocks));
    assert!(c.samples >= 1 && c.round_trip_ns > 0 && c.round_trip_ns <= c.round_trip_max_ns, "{c:?}");
    let error = (c.offset_ns + BEHIND_NS).unsigned_abs();
    assert!(
        2 * error <= c.round_trip_ns + 1,
        "host b measured {} ns from the world's host, truth -{BEHIND_NS}: off by {error} ns, more than half its round trip ({c:?})",
        c.offset_ns
    );
    // The stamps crossed onto the reader's clock. On b's own clock a reading's publish
    // stamp would be an hour in the future (every age 0: clamped to 1 ns), and on the
    // world's a command's send stamp an hour in the past. No age can exceed the whole run.
    for r in REMOTE {
        let age = hop(&out, &format!("agent-{r}"), "reading_age");
        assert!(!age.is_empty(), "robot {r}: no reading timed");
        let median = age.value_at_quantile(0.5);
        assert!(median > 1, "robot {r}: readings {median} ns old (clamped): their stamps were not put on b's clock");
        assert!(age.max() < took, "robot {r}: a reading {} ns old, in a run of {took} ns", age.max());
    }
    let command_age = hop(&out, "world", "command_age");
    assert!(
        !command_age.is_empty() && command_age.max() < took,
        "a command {} ns old at the world, in a run of {took} ns: its stamp was not put on the world's clock",
        command_age.max()
    );
}

#[test]
fn the_launcher_killed_outright_takes_what_it_started_over_ssh_with_it() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let f = fleet(dir.path());
    let out = dir.path().join("run");
    let run = unique_run("ssh-kill");
    let _left = RunGuard(&run);
    let mut l = Guarded::spawn(launcher(&f, &out, &run, &["--duration", "600"]).stdout(Stdio::null()).stderr(Stdio::null()));
    let bridge = out.join("logs/bridge-world.jsonl");
    wait_for("every remote agent joined", Duration::from_secs(120), || {
        std::fs::read_to_string(&bridge).unwrap_or_default().matches("remote agent alive: standing in for it").count() >= REMOTE.len()
    });
    let remote = |p: &Vec<String>| p.iter().filter(|l| l.contains("--host b") || l.contains("ENCLOSE_IPC_DOMAIN=b")).count();
    let before = processes_of(&run);
    assert!(remote(&before) > 0, "no program of host b found: {before:#?}");
    assert!(Command::new("kill").args(["-KILL", &l.pid().to_string()]).status().unwrap().success());
    l.wait_for(Duration::from_secs(10)).expect("the launcher reaped");
    // Its local children get SIGTERM (the parent-death signal); ssh's going hangs up the
    // remote terminal, and the remote programs end on SIGHUP as on SIGTERM.
    wait_for("every process of the run ended", Duration::from_secs(60), || processes_of(&run).is_empty());
    // And whichever of them ended last on each host removed the run's files there.
    let left = enclose_tests::iceoryx_files_of(&run);
    assert!(left.is_empty(), "iceoryx2 files of the run left behind: {left:?}");
    // On the hang-up, not on the world's silence (after 30 s), nor by the signal's default
    // action (which leaves every file behind).
    for r in REMOTE {
        let log = std::fs::read_to_string(out.join(format!("logs/agent-{r}.jsonl"))).unwrap();
        assert!(log.contains("terminated by signal"), "robot {r}'s agent did not end on the hang-up");
    }
    let host_bridge = std::fs::read_to_string(out.join("logs/bridge-b.jsonl")).unwrap();
    assert!(host_bridge.contains("bridge stopped") && !host_bridge.contains("nothing from the world's host"), "host b's bridge ended on the hang-up");
}
