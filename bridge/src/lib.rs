//! `enclose-bridge`: one per host, it carries a run's agent-facing services between the
//! local iceoryx2 bus and Zenoh, both ways, so that an agent on another computer joins
//! the run exactly as it does beside the world.
//!
//! - On the **world's host** ([`world_side`]) it stands in for the agents that run
//!   elsewhere: it subscribes to their readings while their host says they are alive
//!   (the world counts a robot's subscribers to know its agent is there), forwards
//!   readings, briefs and the run's end, and publishes their commands.
//! - On a **host of agents** ([`agent_side`]) it stands in for the world: it creates the
//!   robots' services as the world does, publishes the readings and briefs that come,
//!   forwards the agents' commands, and says every [`presence::HEARTBEAT`] which agents
//!   are subscribed.
//!
//! Ground truth never crosses: the bridge has no truth key, and only the topics of
//! [`wire`] exist on Zenoh.

pub mod agent_side;
pub mod clock;
pub mod presence;
pub mod secure;
pub mod wire;
pub mod world_side;

use anyhow::Context;
use enclose_common::RobotId;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

/// Which host this bridge runs on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Side {
    /// The world's host ([`Options::robots`]: those whose agents run elsewhere).
    World,
    /// A host of agents named `host`, running the agents of `robots`.
    Agents { host: String },
}

/// What a bridge carries.
#[derive(Debug, Clone)]
pub struct Options {
    pub run: String,
    pub side: Side,
    /// The robots whose agents run on a host of agents (on the world's host: all those
    /// of every other host).
    pub robots: Vec<RobotId>,
    /// On a host of agents: how long to go on without a word from the world's host
    /// before giving up (exit non-zero).
    pub world_silence: Duration,
    /// On the world's host: each host of agents and its robots, when known (a heartbeat
    /// naming another host's robots is then dropped).
    pub peers: Vec<secure::Peer>,
}

/// Opens a Zenoh session from the configuration file `path` (JSON5, Zenoh's own format:
/// mode, listen and connect endpoints, scouting), over QUIC with mutual TLS and the run's
/// credentials and access control when `secure` gives them ([`secure`]).
pub fn open_session(path: &Path, secure: Option<(&secure::Credentials, &secure::Acl<'_>)>) -> anyhow::Result<zenoh::Session> {
    use zenoh::Wait;
    let mut config = zenoh::Config::from_file(path).map_err(zenoh_error).with_context(|| format!("Zenoh configuration {}", path.display()))?;
    if let Some((credentials, acl)) = secure {
        secure::secure(&mut config, path, credentials, acl)?;
    }
    zenoh::open(config).wait().map_err(zenoh_error).with_context(|| format!("opening a Zenoh session with {}", path.display()))
}

/// Runs the bridge until a termination signal, or a failure of one of its threads (an
/// error: the launcher restarts it under `--restart on-failure`). On a host of agents
/// also until the run has ended for every robot it carries and their agents are gone,
/// or the world's host is silent for [`Options::world_silence`].
pub fn run(options: &Options, session: &zenoh::Session) -> anyhow::Result<()> {
    match &options.side {
        Side::World => world_side::run(options, session),
        Side::Agents { host } => agent_side::run(options, host, session),
    }
}

/// What one side hands from Zenoh's threads to the thread that publishes on iceoryx2
/// (iceoryx2's ports stay on the thread that made them).
pub(crate) struct Inbox<T> {
    rx: mpsc::Receiver<T>,
}

impl<T> Inbox<T> {
    pub(crate) fn new() -> (mpsc::Sender<T>, Self) {
        let (tx, rx) = mpsc::channel();
        (tx, Self { rx })
    }

    /// Everything that came within `timeout` of the first message (none: nothing came).
    pub(crate) fn take(&self, timeout: Duration, out: &mut Vec<T>) {
        if let Ok(m) = self.rx.recv_timeout(timeout) {
            out.push(m);
            out.extend(self.rx.try_iter());
        }
    }
}

/// Logs a message from the other side that was dropped: the first of each kind as a
/// warning, the count at the end.
#[derive(Default)]
pub(crate) struct Dropped {
    counts: std::collections::BTreeMap<&'static str, u64>,
}

/// Every message this bridge process dropped, by kind, whichever thread dropped it.
static TALLY: std::sync::Mutex<std::collections::BTreeMap<String, u64>> = std::sync::Mutex::new(std::collections::BTreeMap::new());

fn tally(kind: &str) {
    let mut t = TALLY.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    *t.entry(kind.to_string()).or_insert(0) += 1;
}

/// The messages this bridge process has dropped so far, by kind: the messages from the
/// other side it refused (undecodable, of another version or robot, a heartbeat naming
/// another host's robots...) and
/// `queue_full`, what did not fit a stuck link's queue. (What Zenoh's access control
/// refuses never reaches the bridge.)
pub fn dropped_messages() -> std::collections::BTreeMap<String, u64> {
    TALLY.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
}

/// The file in the run directory `run_dir` where this process, the bridge whose log is
/// `name` (`bridge-world`, `bridge-HOST`), leaves what it dropped, as JSON (kind: count):
/// `dropped/NAME.PID.json`, so that a restarted bridge adds its own file.
pub fn dropped_file(run_dir: &Path, name: &str) -> PathBuf {
    run_dir.join("dropped").join(format!("{name}.{}.json", std::process::id()))
}

/// The clock each host of agents last reported in its heartbeat (the world's bridge).
static HOST_CLOCKS: std::sync::Mutex<std::collections::BTreeMap<String, clock::ClockReport>> = std::sync::Mutex::new(std::collections::BTreeMap::new());

pub(crate) fn heard_clock(host: &str, report: clock::ClockReport) {
    HOST_CLOCKS.lock().unwrap_or_else(std::sync::PoisonError::into_inner).insert(host.to_string(), report);
}

/// What each host of agents last said of its clock against this one's (on the world's
/// host; empty elsewhere, and before a host's first answered heartbeat).
pub fn host_clocks() -> std::collections::BTreeMap<String, clock::ClockReport> {
    HOST_CLOCKS.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
}

/// The file in the run directory `run_dir` where the world's bridge leaves
/// [`host_clocks`] when it ends, as JSON (host: report): `clocks/NAME.PID.json`.
pub fn clocks_file(run_dir: &Path, name: &str) -> PathBuf {
    run_dir.join("clocks").join(format!("{name}.{}.json", std::process::id()))
}

impl Dropped {
    pub(crate) fn add(&mut self, kind: &'static str, detail: impl std::fmt::Display) {
        tally(kind);
        let n = self.counts.entry(kind).or_insert(0);
        if *n == 0 {
            tracing::warn!(kind, "dropping a message from the other side (logged once a kind): {detail}");
        }
        *n += 1;
    }

    pub(crate) fn log(&self) {
        if !self.counts.is_empty() {
            tracing::warn!(dropped = ?self.counts, "messages dropped over the run");
        }
    }
}

/// How a publisher of the bridge meets a full queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Congestion {
    /// Wait for room (Zenoh closes the session after 5 s of it, its default): readings,
    /// briefs, the run's end and commands, through an [`Outbox`]. A lockstep step waits on
    /// every one of them, and Zenoh's default, dropping after 1 ms without room in its two
    /// batches, lost one reading in a few thousand on this 2-core machine under load.
    Block,
    /// Drop the message: heartbeats (the next comes 50 ms later).
    Drop,
}

/// Messages an [`Outbox`] holds for a stuck link before it drops new ones (about 4 s of
/// readings for 3 robots at 10 ms, a lockstep step's worth for 4 096 robots).
const OUTBOX_BOUND: usize = 4096;

/// The Zenoh side of one link (to one host): its publishers, written from a thread of
/// their own, so that a put waiting for room (a cut link fills the socket's buffer in
/// milliseconds, and Zenoh then waits up to 5 s before it closes the session) never holds
/// up the iceoryx2 side (its taps, its liveness) nor another host's link. Bounded: while
/// the link is stuck, what does not fit is dropped, counted and logged once.
pub(crate) struct Outbox {
    to: String,
    tx: mpsc::SyncSender<(String, Congestion, Vec<u8>)>,
    thread: std::thread::JoinHandle<()>,
    dropped: u64,
}

impl Outbox {
    /// The outbox of the link to `to` (a host's name, for the log).
    pub(crate) fn new(session: &zenoh::Session, to: &str) -> anyhow::Result<Self> {
        let (tx, rx) = mpsc::sync_channel::<(String, Congestion, Vec<u8>)>(OUTBOX_BOUND);
        let session = session.clone();
        let thread = std::thread::Builder::new().name(format!("zenoh-out-{to}")).spawn(move || {
            let mut publishers = std::collections::HashMap::new();
            // Ends when the Outbox is dropped (the channel closes).
            for (key, congestion, bytes) in rx {
                if !publishers.contains_key(&key) {
                    match publisher(&session, key.clone(), congestion) {
                        Ok(p) => {
                            publishers.insert(key.clone(), p);
                        }
                        Err(e) => {
                            tracing::warn!("{e:#}");
                            continue;
                        }
                    }
                }
                put(&publishers[&key], bytes);
            }
        })?;
        Ok(Self { to: to.to_string(), tx, thread, dropped: 0 })
    }

    /// Queues `bytes` for Zenoh key `key`; false when the link's queue is full (dropped).
    pub(crate) fn send(&mut self, key: &str, congestion: Congestion, bytes: Vec<u8>) -> bool {
        match self.tx.try_send((key.to_string(), congestion, bytes)) {
            Ok(()) => true,
            Err(_) => {
                if self.dropped == 0 {
                    tracing::warn!(to = %self.to, bound = OUTBOX_BOUND, "the link is stuck: dropping what does not fit its queue (logged once)");
                }
                self.dropped += 1;
                tally("queue_full");
                false
            }
        }
    }

    /// Whether its thread is gone (it ends only with the Outbox, or by a panic).
    pub(crate) fn failed(&self) -> bool {
        self.thread.is_finished()
    }
}

impl Drop for Outbox {
    fn drop(&mut self) {
        if self.dropped > 0 {
            tracing::warn!(to = %self.to, dropped = self.dropped, "messages dropped while the link was stuck");
        }
    }
}

/// A Zenoh publisher of the bridge, without batching (a lockstep step waits on every
/// message).
fn publisher(session: &zenoh::Session, key: String, congestion: Congestion) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    use zenoh::qos::CongestionControl;
    use zenoh::Wait;
    session
        .declare_publisher(key.clone())
        .congestion_control(if congestion == Congestion::Block { CongestionControl::Block } else { CongestionControl::Drop })
        .express(true)
        .wait()
        .map_err(zenoh_error)
        .with_context(|| format!("declaring the Zenoh publisher {key}"))
}

/// Puts `bytes` on `p`; a failure is logged, not fatal (the link may be down).
fn put(p: &zenoh::pubsub::Publisher<'static>, bytes: Vec<u8>) {
    use zenoh::Wait;
    if let Err(e) = p.put(bytes).wait() {
        tracing::warn!(key = %p.key_expr(), "Zenoh put failed: {e}");
    }
}

/// Zenoh's boxed error as an anyhow error.
pub(crate) fn zenoh_error(e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

/// An iceoryx2 error (their Display is terse) as an anyhow error.
pub(crate) fn ipc_error(e: impl std::fmt::Debug) -> anyhow::Error {
    anyhow::anyhow!("{e:?}")
}

/// A Zenoh subscriber on `key` that hands every sample's key and payload to `to`.
pub(crate) fn subscribe<T: Send + 'static>(
    session: &zenoh::Session,
    key: String,
    to: mpsc::Sender<T>,
    wrap: impl Fn(&str, Vec<u8>) -> T + Send + Sync + 'static,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    use zenoh::Wait;
    session
        .declare_subscriber(key.clone())
        .callback(move |s| {
            let _ = to.send(wrap(s.key_expr().as_str(), s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(zenoh_error)
        .with_context(|| format!("subscribing to the Zenoh key {key}"))
}

/// The last segment of a Zenoh key (`enclose/<run>/a2w/4` -> `4`).
pub(crate) fn last_segment(key: &str) -> &str {
    key.rsplit('/').next().unwrap_or("")
}
