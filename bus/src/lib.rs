//! The iceoryx2 glue of enclose: everything that opens a service lives in this crate,
//! except the ground-truth frame topic, whose payload (`enclose-truth`'s frames) this
//! crate cannot name: the world creates it and the monitor opens it (their `transport`).
//!
//! Every process of a run uses the same [`run_config`]: its file prefix isolates the run
//! (two runs with different names never see each other's services, files or shared
//! memory) and its limits are sized for [`MAX_IPC_ROBOTS`] robots plus restarts. Service
//! names all start with `enclose/<run>/` ([`names`]); the ground-truth ones (frames for
//! the monitor) also carry the run's secret [`names::TruthKey`].

pub mod announce;
pub mod names;
pub mod services;
pub mod watch;

pub use announce::{receive_announcement, retry, Announced, JoinError, Joined, ROBOT_BRIEF};
pub use names::{Names, TruthKey, TruthNames};

use iceoryx2::prelude::*;

/// Event ids on a robot's wake-up service and on the monitor's.
pub mod event {
    /// A new sensor reading (or frame batch) is waiting.
    pub const DATA: usize = 0;
    /// The run has ended: exit cleanly.
    pub const END: usize = 1;
}

/// Most robots a distributed run supports: the iceoryx2 limits below are sized for it, as
/// many as a scenario may have (`enclose_truth::scenario::MAX_ROBOTS`).
pub const MAX_IPC_ROBOTS: usize = 256;

/// Open files a world holds per robot (iceoryx2 keeps the descriptors of each robot's
/// brief, sensor, wake-up and command services open: 5 163 measured at n = 256), and besides.
pub const WORLD_FILES_PER_ROBOT: u64 = 20;
pub const WORLD_FILES_BASE: u64 = 256;

/// Raises this process's soft limit of open files to its hard limit (children inherit
/// it) and says whether a world of `robots` robots fits under it: `Err` names both
/// figures. The common soft limit of 1 024 holds about 40 robots.
pub fn make_room_for_files(robots: usize) -> Result<(), String> {
    use nix::sys::resource::{getrlimit, setrlimit, Resource};
    let need = WORLD_FILES_PER_ROBOT * robots as u64 + WORLD_FILES_BASE;
    let Ok((soft, hard)) = getrlimit(Resource::RLIMIT_NOFILE) else { return Ok(()) };
    let soft = if soft < hard && setrlimit(Resource::RLIMIT_NOFILE, hard, hard).is_ok() { hard } else { soft };
    if need > soft {
        return Err(format!(
            "{robots} robots: a distributed world holds about {need} open files, and this process may open {soft} (hard limit {hard}); raise it (ulimit -n {need}) or run in-process"
        ));
    }
    Ok(())
}

static TERMINATION: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Set by SIGHUP (see [`install_signal_handling`]).
static HANGUP: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> = std::sync::OnceLock::new();

/// This process's parent when it set up its signals (see [`clean_up_if_orphaned`]).
static PARENT: std::sync::OnceLock<i32> = std::sync::OnceLock::new();

/// Installs iceoryx2's SIGINT/SIGTERM handler (it restarts interrupted system calls, so
/// every wait in this project is a timed one and checks [`termination_requested`]), and
/// makes SIGHUP a request to end as well: a program started over `ssh -tt` gets it when
/// the connection goes (the launcher gone), and should then end as on SIGTERM, removing
/// its iceoryx2 files, rather than by the signal's default action. iceoryx2 counts SIGHUP
/// among the fatal signals and leaves it alone. A SIGHUP ignored already (`nohup`) stays
/// ignored.
pub fn install_signal_handling() {
    PARENT.get_or_init(|| nix::unistd::getppid().as_raw());
    let flag = HANGUP.get_or_init(Default::default);
    if !hangup_ignored() {
        if let Err(e) = signal_hook::flag::register(signal_hook::consts::SIGHUP, flag.clone()) {
            tracing::warn!("SIGHUP not handled (it will end this process without clean-up): {e}");
        }
    }
    termination_requested();
}

/// Whether SIGHUP is ignored in this process (started under `nohup`, or by a parent that
/// ignores it), as it then should stay.
pub fn hangup_ignored() -> bool {
    let mut old = std::mem::MaybeUninit::<nix::libc::sigaction>::zeroed();
    // SAFETY: with no new action, sigaction(2) only writes the current one into `old`,
    // which is large enough and zeroed.
    let read = unsafe { nix::libc::sigaction(nix::libc::SIGHUP, std::ptr::null(), old.as_mut_ptr()) };
    // SAFETY: zeroed is a valid sigaction, and the call filled it in when it succeeded.
    read == 0 && unsafe { old.assume_init() }.sa_sigaction == nix::libc::SIG_IGN
}

/// Whether SIGINT, SIGTERM or SIGHUP arrived; stays true once it did. Cheap enough to
/// call every step.
pub fn termination_requested() -> bool {
    use std::sync::atomic::Ordering;
    if TERMINATION.load(Ordering::Relaxed) {
        return true;
    }
    if HANGUP.get().is_some_and(|h| h.load(Ordering::Relaxed)) {
        TERMINATION.store(true, Ordering::Relaxed);
        return true;
    }
    let now = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    if now {
        TERMINATION.store(true, Ordering::Relaxed);
    }
    now
}

/// Sleeps on the node for `d`; returns false (and latches [`termination_requested`])
/// when a termination signal ends the wait.
pub fn node_wait(node: &Node<ipc::Service>, d: std::time::Duration) -> bool {
    if termination_requested() || node.wait(d).is_err() {
        TERMINATION.store(true, std::sync::atomic::Ordering::Relaxed);
        return false;
    }
    true
}

/// Waits up to `timeout` for events on `listener`, calling `on_event` for each. A signal
/// interrupting the wait is not an error: the caller's loop checks
/// [`termination_requested`] next.
///
/// It blocks in one `ppoll(2)` on the listener's socket and then drains the listener
/// without blocking, as iceoryx2's WaitSet does (epoll, then `try_wait`). The listener's
/// own `timed_wait` costs seven system calls a wake-up (it makes the socket blocking, sets
/// a receive timeout, receives, makes it non-blocking again, receives once more); this
/// costs two, and the lockstep makes n + 1 wake-ups a step.
pub fn timed_wait(
    listener: &iceoryx2::port::listener::Listener<ipc::Service>,
    timeout: std::time::Duration,
    mut on_event: impl FnMut(iceoryx2::port::EventActivation),
) -> Result<(), iceoryx2::port::listener::ListenerWaitError> {
    wait_any(&[listener], timeout, |_, e| on_event(e))
}

/// [`timed_wait`] on several listeners at once: one `ppoll(2)` on all their sockets, then
/// each listener drained without blocking; `on_event` gets the listener's index.
pub fn wait_any(
    listeners: &[&iceoryx2::port::listener::Listener<ipc::Service>],
    timeout: std::time::Duration,
    mut on_event: impl FnMut(usize, iceoryx2::port::EventActivation),
) -> Result<(), iceoryx2::port::listener::ListenerWaitError> {
    use iceoryx2::port::listener::ListenerWaitError;
    use iceoryx2_bb_posix::file_descriptor::FileDescriptorBased;
    use nix::poll::{ppoll, PollFd, PollFlags};
    let mut fds: Vec<PollFd<'_>> = listeners
        .iter()
        .map(|l| {
            // SAFETY: the descriptor belongs to the listener, which outlives this borrow.
            let fd = unsafe { std::os::fd::BorrowedFd::borrow_raw(l.file_descriptor().native_handle()) };
            PollFd::new(fd, PollFlags::POLLIN)
        })
        .collect();
    match ppoll(&mut fds, Some(nix::sys::time::TimeSpec::from_duration(timeout)), None) {
        Ok(_) | Err(nix::errno::Errno::EINTR) => {}
        Err(errno) => {
            tracing::error!(%errno, "ppoll on iceoryx2 listeners' sockets failed");
            return Err(ListenerWaitError::InternalFailure);
        }
    }
    let readable: Vec<bool> = fds.iter().map(|f| f.revents().is_some_and(|r| !r.is_empty())).collect();
    for (i, l) in listeners.iter().enumerate().filter(|(i, _)| readable[*i] || listeners.len() == 1) {
        match l.try_wait(|e| on_event(i, e)) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// How long a lockstep process yields the core, polling for its next message in shared
/// memory, before it blocks on its listener.
pub const SPIN: std::time::Duration = std::time::Duration::from_micros(100);

/// Polls `ready` between `sched_yield`s for at most `budget`; true as soon as it holds.
///
/// On one core a lockstep step hands the core from process to process: the world to each
/// agent and back. A process that blocks is woken through its listener's socket and the
/// scheduler (a few microseconds each here); one that yields lets the next runnable process
/// run and finds its message by looking at shared memory. Its notifier skips the socket
/// while a notification is pending, so a peer that spins costs its notifiers nothing. After
/// `budget` without the message (a slow or dead peer, the end of a run) the caller blocks:
/// no process spins while idle.
pub fn spin_until(budget: std::time::Duration, mut ready: impl FnMut() -> bool) -> bool {
    let until = std::time::Instant::now() + budget;
    loop {
        if ready() {
            return true;
        }
        if std::time::Instant::now() >= until {
            return false;
        }
        std::thread::yield_now();
    }
}

/// An event service could not be opened (or created), or a port on it not made.
#[derive(Debug, thiserror::Error)]
#[error("event service {service}: {detail}")]
pub struct EventPortError {
    pub service: String,
    pub detail: String,
}

/// How to reach an event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reach {
    /// Open it: it must exist (a peer joining a run).
    Open,
    /// Open it, or create it if it does not exist (the world).
    OpenOrCreate,
}

fn event_service(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    reach: Reach,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, EventPortError> {
    let builder = node.service_builder(name).event();
    let service = match reach {
        Reach::Open => builder.open().map_err(|e| format!("{e:?}")),
        Reach::OpenOrCreate => builder.open_or_create().map_err(|e| format!("{e:?}")),
    };
    service.map_err(|detail| EventPortError { service: name.to_string(), detail })
}

/// A listener on event service `name`.
pub fn event_listener(node: &Node<ipc::Service>, name: &ServiceName, reach: Reach) -> Result<iceoryx2::port::listener::Listener<ipc::Service>, EventPortError> {
    event_service(node, name, reach)?
        .listener_builder()
        .create()
        .map_err(|e| EventPortError { service: name.to_string(), detail: format!("creating a listener: {e:?}") })
}

/// A notifier on event service `name`.
pub fn event_notifier(node: &Node<ipc::Service>, name: &ServiceName, reach: Reach) -> Result<iceoryx2::port::notifier::Notifier<ipc::Service>, EventPortError> {
    event_service(node, name, reach)?
        .notifier_builder()
        .create()
        .map_err(|e| EventPortError { service: name.to_string(), detail: format!("creating a notifier: {e:?}") })
}

/// Why a run name is refused.
#[derive(Debug, thiserror::Error)]
#[error("run name {0:?} is not usable: use 1-64 characters of [A-Za-z0-9_-]")]
pub struct BadRunName(pub String);

/// Checks a run name: it becomes part of file names and service names.
pub fn check_run_name(run: &str) -> Result<(), BadRunName> {
    let ok = !run.is_empty() && run.len() <= 64 && run.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(BadRunName(run.to_string()))
    }
}

/// The environment variable naming this process's IPC domain: processes of one run on
/// one machine that stand for different hosts (robots' computers simulated in network
/// namespaces) set different domains, and then share no iceoryx2 file or memory; only
/// `enclose-bridge` joins them, over Zenoh. Unset on a machine of its own.
pub const IPC_DOMAIN_VAR: &str = "ENCLOSE_IPC_DOMAIN";

/// Why an IPC domain is refused.
#[derive(Debug, thiserror::Error)]
#[error("{IPC_DOMAIN_VAR}={0:?} is not usable: use 1-32 characters of [A-Za-z0-9_-]")]
pub struct BadDomain(pub String);

/// Checks an IPC domain name (it becomes part of file names).
pub fn check_domain(domain: &str) -> Result<(), BadDomain> {
    let ok = !domain.is_empty() && domain.len() <= 32 && domain.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(BadDomain(domain.to_string()))
    }
}

/// The name of the world's host among a run's hosts: the common name of its certificate,
/// so that no host of agents may take it.
pub const WORLD_HOST: &str = "world";

/// Checks the name of a host of agents (it names its IPC domain's files, its log and its
/// certificate): 1-32 characters of `[A-Za-z0-9_-]`, not [`WORLD_HOST`].
pub fn check_host_name(name: &str) -> Result<(), String> {
    check_domain(name).map_err(|_| format!("host name {name:?}: use 1-32 characters of [A-Za-z0-9_-]"))?;
    if name == WORLD_HOST {
        return Err(format!("host name {name:?} is the world's host's (its certificate's name): name the host otherwise"));
    }
    Ok(())
}

/// This process's IPC domain ([`IPC_DOMAIN_VAR`]); `Ok(None)` when unset.
pub fn ipc_domain() -> Result<Option<String>, BadDomain> {
    match std::env::var(IPC_DOMAIN_VAR) {
        Ok(d) => check_domain(&d).map(|()| Some(d)),
        Err(_) => Ok(None),
    }
}

/// File prefix of every iceoryx2 file of run `run` in IPC domain `domain` (its
/// [`run_config`]). Run name and domain each end with a '.', which neither has, so the
/// files of run `a` (of any domain) never start like those of run `a_b`, nor those of
/// domain `b` like those of domain `b_c`.
fn file_prefix(run: &str, domain: Option<&str>) -> String {
    format!("{}{}.", run_files(run), domain.unwrap_or(""))
}

/// What the names of every iceoryx2 file of run `run`, of every domain, start with.
fn run_files(run: &str) -> String {
    format!("iox2_enclose_{run}.")
}

/// Where robot `robot`'s one-agent claim of run `run` lives: among the run's own files
/// in `/dev/shm` of this IPC domain (whatever `TMPDIR` a process has), so that every
/// agent of this machine sees it and the run's clean-up ([`remove_leftovers`],
/// [`remove_leftovers_if_last`]) removes it with the rest.
pub fn claim_path(run: &str, robot: enclose_common::RobotId) -> std::path::PathBuf {
    let domain = ipc_domain().ok().flatten();
    std::path::Path::new("/dev/shm").join(format!("{}claim-robot-{robot}.lock", file_prefix(run, domain.as_deref())))
}

/// Removes what iceoryx2 leaves in `/dev/shm` and `/tmp/iceoryx2` for run `run` once all
/// its processes are gone (a small management segment even after a clean exit), so that
/// nothing is ever left to clean up by hand: the files of every IPC domain of the run on
/// this machine.
pub fn remove_leftovers(run: &str) {
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        remove_matching(std::path::Path::new(dir), &[run_files(run)]);
    }
}

/// Removes the files under `dir` whose names start with one of `prefixes`, and each
/// directory below `dir`'s own subdirectories that this leaves empty: a node's directory
/// (`/tmp/iceoryx2/nodes/<id>`, which holds only that node's files, of one run). `dir`
/// and its direct subdirectories (`nodes`, `services`) stay: another run's process may be
/// about to create its node in them. Returns how many files it removed.
fn remove_matching(dir: &std::path::Path, prefixes: &[String]) -> usize {
    remove_below(dir, prefixes, 0)
}

fn remove_below(dir: &std::path::Path, prefixes: &[String], depth: usize) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            let inside = remove_below(&p, prefixes, depth + 1);
            removed += inside;
            // Only a directory some of the run's files were in, and only if now empty
            // (remove_dir refuses one that is not).
            if inside > 0 && depth >= 1 {
                let _ = std::fs::remove_dir(&p);
            }
        } else if prefixes.iter().any(|x| name.starts_with(x.as_str())) && std::fs::remove_file(p).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// When the run's last process here ends (its nodes dropped), removes the run's iceoryx2
/// files of this IPC domain ([`remove_leftovers_if_last`]) and logs it: on a host of
/// agents, where no launcher cleans up.
pub fn clean_up_if_last(run: &str) {
    if remove_leftovers_if_last(run) {
        tracing::info!("no process of the run left here: its iceoryx2 files removed");
    }
}

/// [`clean_up_if_last`] once this process's parent is gone (it was reparented since
/// [`install_signal_handling`]): a launcher killed outright, whose children end on the
/// parent-death signal, one of them last. While the launcher lives it removes the files
/// itself, at the run's end, and the world, the monitor and the world's bridge do not: it
/// may be about to start one again. Agents call [`clean_up_if_last`] whatever their
/// parent (on a host of agents no launcher cleans up), so on the world's host an agent
/// that is the run's last process while the launcher is about to restart the world and
/// the monitor both can remove the files first; the restarted ones then create them
/// afresh.
pub fn clean_up_if_orphaned(run: &str) {
    if PARENT.get().is_some_and(|&p| p != nix::unistd::getppid().as_raw()) {
        clean_up_if_last(run);
    }
}

/// On a host with no launcher (a host of agents): once no live process of run `run` is
/// left in this IPC domain (this one's nodes dropped already), removes the domain's
/// iceoryx2 files as [`remove_leftovers`] does. True when it did.
pub fn remove_leftovers_if_last(run: &str) -> bool {
    let config = run_config(run);
    let mut alive = 0usize;
    let listed = Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Dead(dead) => {
                let _ = dead.try_remove_stale_resources();
            }
            NodeState::Alive(_) | NodeState::Inaccessible(_) | NodeState::Undefined(_) => alive += 1,
        }
        CallbackProgression::Continue
    });
    if listed.is_err() || alive > 0 {
        return false;
    }
    let domain = ipc_domain().ok().flatten();
    let prefix = file_prefix(run, domain.as_deref());
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        remove_matching(std::path::Path::new(dir), std::slice::from_ref(&prefix));
    }
    true
}

/// The iceoryx2 configuration of run `run` (a checked run name) in this process's IPC
/// domain (a checked one: see [`ipc_domain`]; an unusable one is ignored here).
pub fn run_config(run: &str) -> Config {
    let domain = ipc_domain().ok().flatten();
    let mut c = Config::default();
    c.global.prefix = FileName::new(file_prefix(run, domain.as_deref()).as_bytes()).expect("checked run name and domain");
    let slots = MAX_IPC_ROBOTS + 8;
    let ps = &mut c.defaults.publish_subscribe;
    ps.max_subscribers = 8;
    ps.max_publishers = slots;
    ps.max_nodes = slots + 8;
    let ev = &mut c.defaults.event;
    ev.max_listeners = 8;
    ev.max_notifiers = slots + 8;
    ev.max_nodes = slots + 8;
    // Every event service carries only DATA and END: a listener's drain scans every id up
    // to the maximum at each wake-up (with ids to 511, a fifth of an agent's CPU).
    ev.event_id_max_value = event::END;
    c
}

/// Subscriber buffer of the frame service: how far the monitor may lag before the world
/// waits for it.
pub const FRAME_BUFFER: usize = 4096;

/// Creates the node of one process of run `run`.
pub fn node(run: &str, name: &str) -> Result<Node<ipc::Service>, iceoryx2::node::NodeCreationFailure> {
    let config = run_config(run);
    let node_name = NodeName::new(name).unwrap_or_else(|_| NodeName::new("enclose").expect("valid"));
    NodeBuilder::new().name(&node_name).config(&config).create::<ipc::Service>()
}

/// Quiets iceoryx2's own logging unless `IOX2_LOG_LEVEL` asks for more.
pub fn quiet_iceoryx_logs() {
    set_log_level_from_env_or(LogLevel::Error);
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_common::RobotId;

    #[test]
    fn a_hang_up_ignored_already_is_seen_so() {
        use nix::sys::signal::{signal, SigHandler, Signal};
        // SAFETY: only the disposition of SIGHUP changes, and no other test of this
        // binary sends or reads it.
        let before = unsafe { signal(Signal::SIGHUP, SigHandler::SigIgn) }.unwrap();
        assert!(hangup_ignored(), "as under nohup");
        unsafe { signal(Signal::SIGHUP, SigHandler::SigDfl) }.unwrap();
        assert!(!hangup_ignored());
        unsafe { signal(Signal::SIGHUP, before) }.unwrap();
    }

    /// A node's directory goes with its files; another run's node, an empty directory
    /// none of the run's files were in, and the top two levels stay.
    #[test]
    fn removing_a_run_s_files_removes_its_emptied_node_directories_only() {
        let root = tempfile::tempdir().unwrap();
        let node = |id: &str, file: &str| {
            let d = root.path().join("nodes").join(id);
            std::fs::create_dir_all(&d).unwrap();
            if !file.is_empty() {
                std::fs::write(d.join(file), b"").unwrap();
            }
            d
        };
        let ours = node("1", "iox2_enclose_r.node");
        let theirs = node("2", "iox2_enclose_other.node");
        let just_made = node("3", "");
        std::fs::create_dir_all(root.path().join("services")).unwrap();
        std::fs::write(root.path().join("services").join("iox2_enclose_r.service"), b"").unwrap();
        assert_eq!(remove_matching(root.path(), &["iox2_enclose_r.".to_string()]), 2);
        assert!(!ours.exists(), "the run's node directory, emptied, is gone");
        assert!(theirs.join("iox2_enclose_other.node").exists() && just_made.exists());
        assert!(root.path().join("nodes").is_dir() && root.path().join("services").is_dir());
    }

    #[test]
    fn run_names() {
        assert!(check_run_name("paper-1_a").is_ok());
        assert!(check_run_name("").is_err());
        assert!(check_run_name("a/b").is_err());
        assert!(check_run_name(&"x".repeat(65)).is_err());
        let n = Names::new(&"x".repeat(64));
        let _ = (n.sensor(RobotId::nth(64)), n.commands(RobotId::nth(64)), n.commands_ready(), n.brief(RobotId::nth(64)));
    }

    #[test]
    fn domains_part_the_files_of_one_run_and_never_match_another_run() {
        assert!(check_domain("host-b_2").is_ok());
        assert!(check_domain("").is_err() && check_domain("a.b").is_err() && check_domain(&"d".repeat(33)).is_err());
        let (plain, b) = (file_prefix("a", None), file_prefix("a", Some("b")));
        assert_ne!(plain, b);
        assert!(!b.starts_with(&plain) && !plain.starts_with(&b), "domain b of run a is apart from run a's own files");
        assert!(plain.starts_with(&run_files("a")) && b.starts_with(&run_files("a")), "the run's clean-up takes both");
        for other in [file_prefix("a_b", None), file_prefix("a_b", Some("b")), file_prefix("ab", None)] {
            assert!(!other.starts_with(&run_files("a")), "run a's clean-up leaves {other} alone");
        }
        assert!(!file_prefix("a", Some("b_c")).starts_with(&b), "domain b's clean-up leaves domain b_c alone");
        for p in [&plain, &b] {
            FileName::new(p.as_bytes()).expect("a valid iceoryx2 prefix");
        }
    }
}
