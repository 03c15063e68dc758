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
pub mod presence;
pub mod wire;
pub mod world_side;

use anyhow::Context;
use std::path::Path;
use std::sync::mpsc;
use std::time::Duration;

/// Which host this bridge runs on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Side {
    /// The world's host: `robots` are those whose agents run elsewhere.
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
    pub robots: Vec<usize>,
}

/// Opens a Zenoh session from the configuration file `path` (JSON5, Zenoh's own format:
/// mode, listen and connect endpoints, scouting).
pub fn open_session(path: &Path) -> anyhow::Result<zenoh::Session> {
    use zenoh::Wait;
    let config = zenoh::Config::from_file(path).map_err(|e| anyhow::anyhow!("{e}")).with_context(|| format!("Zenoh configuration {}", path.display()))?;
    zenoh::open(config).wait().map_err(|e| anyhow::anyhow!("{e}")).with_context(|| format!("opening a Zenoh session with {}", path.display()))
}

/// Runs the bridge until a termination signal (or, on a host of agents, until the run
/// has ended for every robot it carries and their agents are gone).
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

impl Dropped {
    pub(crate) fn add(&mut self, kind: &'static str, detail: impl std::fmt::Display) {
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

/// A Zenoh publisher of the bridge, without batching (a lockstep step waits on every
/// message).
pub(crate) fn publisher(session: &zenoh::Session, key: String, congestion: Congestion) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    use zenoh::qos::CongestionControl;
    use zenoh::Wait;
    session
        .declare_publisher(key.clone())
        .congestion_control(if congestion == Congestion::Block { CongestionControl::Block } else { CongestionControl::Drop })
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("declaring the Zenoh publisher {key}"))
}

/// Puts `bytes` on `p`; a failure is logged, not fatal (the link may be down).
fn put(p: &zenoh::pubsub::Publisher<'static>, bytes: Vec<u8>) {
    use zenoh::Wait;
    if let Err(e) = p.put(bytes).wait() {
        tracing::warn!(key = %p.key_expr(), "Zenoh put failed: {e}");
    }
}

/// Zenoh publishers written from a thread of their own, so that a put waiting for room
/// (a cut link fills the socket's buffer in milliseconds, and Zenoh then waits up to 5 s
/// before it closes the session) never holds up the iceoryx2 side: its taps, its
/// liveness, its other robots.
pub(crate) struct Outbox {
    tx: mpsc::Sender<(usize, Vec<u8>)>,
}

impl Outbox {
    /// Starts the thread that owns `publishers`; [`Outbox::send`] names one by its index.
    pub(crate) fn new(publishers: Vec<zenoh::pubsub::Publisher<'static>>) -> anyhow::Result<Self> {
        let (tx, rx) = mpsc::channel::<(usize, Vec<u8>)>();
        std::thread::Builder::new().name("zenoh-out".into()).spawn(move || {
            // Ends when the Outbox is dropped (the channel closes).
            for (i, bytes) in rx {
                put(&publishers[i], bytes);
            }
        })?;
        Ok(Self { tx })
    }

    /// Queues `bytes` for publisher `index`.
    pub(crate) fn send(&self, index: usize, bytes: Vec<u8>) {
        let _ = self.tx.send((index, bytes));
    }
}
