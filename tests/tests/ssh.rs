//! End-to-end: a host of agents reached through a real sshd (Debian's openssh-server,
//! in the second network namespace, with a key the test makes), as a fleet's hosts are.
//! Its programs keep a wall clock 5 s behind the world's host's
//! (`ENCLOSE_WALL_CLOCK_OFFSET`), so that the clocks the bridges measure over the
//! heartbeat differ as two computers' do. And the launcher killed outright: the programs
//! it started over ssh hang up and end, and clean up after themselves.

use enclose_common::logging::WALL_CLOCK_OFFSET_VAR;
use enclose_tests::netns::{hosts_file, TwoHosts, ADDRESS_B};
use enclose_tests::swarm::processes_of;
use enclose_tests::{bin, run_bounded, typed_summary, unique_run, Guarded};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

const REMOTE: [usize; 3] = [3, 4, 5];

/// How far host b's wall clock is behind the world's host's.
const BEHIND_NS: i64 = 5_000_000_000;

/// One test at a time: each runs a whole swarm on two hosts.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Two hosts, an sshd on the second (stopped when dropped), and the hosts file that
/// reaches it.
struct Fleet {
    hosts: TwoHosts,
    _sshd: Guarded,
    file: PathBuf,
}

fn run_quietly(cmd: &mut Command) {
    let out = run_bounded(cmd, Duration::from_secs(30));
    assert!(out.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// Waits (bounded) until `done` holds.
fn wait_for(what: &str, limit: Duration, done: impl Fn() -> bool) {
    let deadline = Instant::now() + limit;
    while !done() {
        assert!(Instant::now() < deadline, "{what}: not within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The fleet, its keys and sshd's configuration in `dir`.
fn fleet(dir: &Path) -> Fleet {
    static NEXT: AtomicU32 = AtomicU32::new(0);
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
    let mut exec: Vec<String> =
        ["ssh", "-tt", "-i", &key, "-o", "BatchMode=yes", "-o", "StrictHostKeyChecking=no", "-o", "UserKnownHostsFile=/dev/null"].map(String::from).to_vec();
    exec.extend(["-o", "LogLevel=ERROR", &format!("root@{ADDRESS_B}")].map(String::from));
    // The host's clock, 5 s behind. (Not libfaketime: iceoryx2's sleeps on the monotonic
    // clock fail under it with EINVAL, and the programs end.)
    exec.extend(["env".to_string(), format!("{WALL_CLOCK_OFFSET_VAR}=-{}", BEHIND_NS / 1_000_000_000)]);
    let file = hosts_file(dir, &REMOTE, &exec);
    Fleet { hosts, _sshd: sshd, file }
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
fn a_host_over_ssh_with_its_clock_5_s_behind_is_measured_and_its_stamps_cross_onto_each_clock() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let f = fleet(dir.path());
    let out = dir.path().join("run");
    // Lockstep: the world times every command's age there (in real time it places each
    // command by its stamp).
    let args = ["--duration", "1"];
    let ran = run_bounded(&mut launcher(&f, &out, &unique_run("ssh-clock"), &args), Duration::from_secs(180));
    let said = |name: &str| std::fs::read_to_string(out.join(format!("logs/{name}.stderr"))).unwrap_or_default();
    assert_eq!(ran.status.code(), Some(0), "{}\nbridge-b: {}", String::from_utf8_lossy(&ran.stderr), said("bridge-b"));
    let s = typed_summary(&out);
    assert_eq!(s.frames_seen, 10_001, "every step integrated and checked");
    for r in REMOTE {
        let log = std::fs::read_to_string(out.join(format!("logs/agent-{r}.jsonl"))).unwrap();
        assert!(log.contains("agent joined the run"), "robot {r}'s agent, started over ssh, joined");
    }
    // The clock: within half the round trip of its exchange, which is what NTP's
    // arithmetic promises whatever the two ways took (and faketime's offset is exact).
    let c = s.host_clocks.get("b").unwrap_or_else(|| panic!("no clock of host b in the summary: {:?}", s.host_clocks));
    assert!(c.samples >= 1 && c.round_trip_ns > 0 && c.round_trip_ns <= c.round_trip_max_ns, "{c:?}");
    let error = (c.offset_ns + BEHIND_NS).unsigned_abs();
    assert!(
        2 * error <= c.round_trip_ns + 1,
        "host b measured {} ns from the world's host, truth -{BEHIND_NS}: off by {error} ns, more than half its round trip ({c:?})",
        c.offset_ns
    );
    // The stamps crossed onto the reader's clock. On b's own clock a reading's publish
    // stamp would be 5 s in the future (its age 0: clamped to 1 ns), and on the world's a
    // command's send stamp 5 s in the past.
    for r in REMOTE {
        let age = hop(&out, &format!("agent-{r}"), "reading_age");
        assert!(!age.is_empty(), "robot {r}: no reading timed");
        assert!(age.min() >= 1_000, "robot {r}: a reading {} ns old: its stamp was not put on b's clock", age.min());
        assert!(age.max() < (BEHIND_NS / 2) as u64, "robot {r}: a reading {} ns old", age.max());
    }
    let command_age = hop(&out, "world", "command_age");
    assert!(command_age.max() < (BEHIND_NS / 2) as u64, "a command {} ns old at the world: its stamp was not put on the world's clock", command_age.max());
}

#[test]
fn the_launcher_killed_outright_takes_what_it_started_over_ssh_with_it() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let f = fleet(dir.path());
    let out = dir.path().join("run");
    let run = unique_run("ssh-kill");
    let mut l = Guarded::spawn(launcher(&f, &out, &run, &["--duration", "600"]).stdout(Stdio::null()).stderr(Stdio::null()));
    let bridge = out.join("logs/bridge-world.jsonl");
    wait_for("every remote agent joined", Duration::from_secs(120), || {
        std::fs::read_to_string(&bridge).unwrap_or_default().matches("remote agent alive: standing in for it").count() == REMOTE.len()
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
    let host_bridge = std::fs::read_to_string(out.join("logs/bridge-b.jsonl")).unwrap();
    assert!(host_bridge.contains("bridge stopped"), "host b's bridge ended on its own terms, not by the signal's default action");
    enclose_tests::remove_run_leftovers(&run);
}
