//! Gates: the steps at which the launcher's fault schedule acts, held exactly.
//!
//! A gated world (`--gated`) reads its plan from the launcher on stdin: a list of
//! [`Gate`]s. At the start of a gated step, before anything of that step happens, it
//! makes sure the monitor has checked every earlier frame when the gate takes the monitor
//! or the world down, tells the launcher it is held there ([`ToLauncher::Held`]), and waits
//! for the launcher to say it has done what the gate says ([`ToWorld::Release`]): killed
//! an agent or the monitor, or started one again. Then the world takes the change into
//! account at that very step: a killed agent's robot is absent from it, a restarted
//! agent answers it. So the same schedule gives the same outage steps, run after run.
//! For a [`GateAction::WorldDown`] gate no release comes: the launcher kills the world
//! while it is held. Every wait is bounded; a launcher that goes away (end of stdin) or
//! does not answer ends the run with an error.

use enclose_common::RobotId;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

/// What happens at a gate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum GateAction {
    /// Robot `robot`'s agent is killed: its robot is absent from this step.
    AgentDown { robot: RobotId },
    /// Robot `robot`'s agent is started again: it answers this step.
    AgentUp { robot: RobotId },
    /// The monitor is killed: frames from this step on go unmonitored.
    MonitorDown,
    /// A monitor is started again: it receives this step's frame.
    MonitorUp,
    /// The world is killed while held here (and resumed from its snapshot later).
    WorldDown,
}

/// A process the world waits for at a gate: an agent or the monitor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(tag = "peer", rename_all = "snake_case")]
pub enum Peer {
    Agent { robot: RobotId },
    Monitor,
}

impl GateAction {
    /// Whether the monitor must have checked every earlier frame first (it is about to
    /// lose what it has not checked, or the world is).
    pub fn needs_drained_monitor(&self) -> bool {
        matches!(self, GateAction::MonitorDown | GateAction::WorldDown)
    }

    /// The process the action kills or starts again (None: the world).
    pub fn peer(&self) -> Option<Peer> {
        match *self {
            GateAction::AgentDown { robot } | GateAction::AgentUp { robot } => Some(Peer::Agent { robot }),
            GateAction::MonitorDown | GateAction::MonitorUp => Some(Peer::Monitor),
            GateAction::WorldDown => None,
        }
    }

    /// Whether the action starts a process again (the world then waits for it).
    pub fn is_return(&self) -> bool {
        matches!(self, GateAction::AgentUp { .. } | GateAction::MonitorUp)
    }
}

/// What the actions of one gate come to, in their order. A return followed at the same
/// gate by a kill of the same process is dropped, the kill kept: the process would be
/// started only to be killed before it answers a single step, and the world would wait
/// for an answer that cannot come (a schedule whose `kill-every` equals `down` gives
/// this whenever the same victim is drawn twice in a row). A repeated kill or return of
/// a process, with nothing between, is dropped too. A kill then a return is kept: the
/// process is killed and answers this step as a new one.
pub fn settle(actions: &[GateAction]) -> Vec<GateAction> {
    let mut out: Vec<GateAction> = Vec::with_capacity(actions.len());
    for &a in actions {
        let Some(peer) = a.peer() else {
            if !out.contains(&a) {
                out.push(a);
            }
            continue;
        };
        let last = |out: &[GateAction]| out.iter().rposition(|b| b.peer() == Some(peer));
        if let Some(i) = last(&out).filter(|&i| out[i].is_return() && !a.is_return()) {
            out.remove(i);
        }
        if last(&out).is_none_or(|i| out[i].is_return() != a.is_return()) {
            out.push(a);
        }
    }
    out
}

/// One gate: `action` at the start of step `step`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Gate {
    pub step: u64,
    #[serde(flatten)]
    pub action: GateAction,
}

/// Launcher to world, one JSON object per line on the world's stdin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ToWorld {
    /// The gates of the run still to come (the first line).
    Plan { gates: Vec<Gate> },
    /// Done what the gates of `step` say, or the part of it in `done` (a kill is skipped
    /// when its victim is not running, and then so is its restart): go on.
    Release { step: u64, done: Vec<GateAction> },
    /// `peer` exited on its own (the launcher did not kill it), at any time: a world
    /// waiting at a gate for it to come back stops waiting (it cannot answer).
    Gone {
        #[serde(flatten)]
        peer: Peer,
    },
}

/// World to launcher, one JSON object per line on the world's stdout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ToLauncher {
    /// Held at the start of step `step` for its gates.
    Held { step: u64 },
}

/// Why a gated world cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum GateError {
    #[error("the launcher that gates this run is gone (its pipe closed)")]
    LauncherGone,
    #[error("the launcher did not {what} within {waited:?}")]
    Timeout { what: String, waited: Duration },
    #[error("unreadable line from the launcher: {line:?}: {message}")]
    Garbled { line: String, message: String },
    #[error("writing to the launcher: {0}")]
    Write(#[from] std::io::Error),
}

/// The world's side of the gates.
pub struct Gatekeeper {
    pending: BTreeMap<u64, Vec<GateAction>>,
    lines: Receiver<String>,
    /// Peers the launcher said exited since the last release (earlier exits are of the
    /// processes before those the last gate started).
    gone: Vec<Peer>,
    /// A message [`Gatekeeper::gone`] read while looking for exit notices.
    early: Option<ToWorld>,
    out: Box<dyn Write + Send>,
    patience: Duration,
}

impl std::fmt::Debug for Gatekeeper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gatekeeper").field("pending", &self.pending).finish()
    }
}

/// Lines of `input`, read on a thread of their own, as a channel (so every wait on them
/// can be bounded).
pub fn line_channel(input: impl BufRead + Send + 'static) -> Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in input.lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

impl Gatekeeper {
    /// Reads the plan from `lines` (waiting at most `patience`) and answers on `out`.
    pub fn start(lines: Receiver<String>, out: Box<dyn Write + Send>, patience: Duration) -> Result<Self, GateError> {
        let mut g = Gatekeeper { pending: BTreeMap::new(), lines, gone: Vec::new(), early: None, out, patience };
        match g.next("send its plan")? {
            ToWorld::Plan { gates } => {
                for gate in gates {
                    g.pending.entry(gate.step).or_default().push(gate.action);
                }
                Ok(g)
            }
            other => Err(GateError::Garbled { line: format!("{other:?}"), message: "expected the plan first".into() }),
        }
    }

    /// The gated world of a process: plan on stdin, answers on stdout.
    pub fn from_stdio(patience: Duration) -> Result<Self, GateError> {
        Self::start(line_channel(std::io::BufReader::new(std::io::stdin())), Box::new(std::io::stdout()), patience)
    }

    fn next(&mut self, what: &str) -> Result<ToWorld, GateError> {
        self.receive(self.patience)?.ok_or_else(|| GateError::Timeout { what: what.to_string(), waited: self.patience })
    }

    /// The next message from the launcher other than [`ToWorld::Gone`] (those are
    /// recorded), waiting at most `wait` (zero: none); None when none came in time.
    fn receive(&mut self, wait: Duration) -> Result<Option<ToWorld>, GateError> {
        if let Some(m) = self.early.take() {
            return Ok(Some(m));
        }
        let deadline = std::time::Instant::now() + wait;
        loop {
            let line = match self.lines.recv_timeout(deadline.saturating_duration_since(std::time::Instant::now())) {
                Ok(line) => line,
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => return Err(GateError::LauncherGone),
            };
            match serde_json::from_str(&line) {
                Ok(ToWorld::Gone { peer }) => self.gone.push(peer),
                Ok(m) => return Ok(Some(m)),
                Err(e) => return Err(GateError::Garbled { line, message: e.to_string() }),
            }
        }
    }

    /// Whether the launcher said `peer` exited since the last release: a return the
    /// world waits for at that gate will not come. Does not wait. Reads no further than
    /// the next other message, which it keeps for [`Gatekeeper::hold`]: exit notices
    /// after it belong to the gate it releases.
    pub fn gone(&mut self, peer: Peer) -> Result<bool, GateError> {
        if self.early.is_none() {
            self.early = self.receive(Duration::ZERO)?;
        }
        Ok(self.gone.contains(&peer))
    }

    /// The actions gated at `step`, taken out of the plan (None: no gate there).
    pub fn take(&mut self, step: u64) -> Option<Vec<GateAction>> {
        self.pending.remove(&step)
    }

    /// Tells the launcher the world is held at `step` and waits for its release: what the
    /// launcher did there, or None when `stop()` (a termination signal) came first.
    pub fn hold(&mut self, step: u64, stop: impl Fn() -> bool) -> Result<Option<Vec<GateAction>>, GateError> {
        let line = serde_json::to_string(&ToLauncher::Held { step }).expect("serializes");
        writeln!(self.out, "{line}")?;
        self.out.flush()?;
        let deadline = std::time::Instant::now() + self.patience;
        loop {
            if stop() {
                return Ok(None);
            }
            let slice = deadline.saturating_duration_since(std::time::Instant::now()).min(Duration::from_millis(50));
            match self.receive(slice)? {
                Some(ToWorld::Release { step: s, done }) if s == step => {
                    // Exits told before the release are of processes this gate replaced.
                    self.gone.clear();
                    return Ok(Some(done));
                }
                Some(other) => return Err(GateError::Garbled { line: format!("{other:?}"), message: format!("expected the release of step {step}") }),
                None if std::time::Instant::now() < deadline => {}
                None => return Err(GateError::Timeout { what: format!("release step {step}"), waited: self.patience }),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// A writer the test can read back.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn the_plan_is_read_first_and_each_gate_held_until_released() {
        let (tx, rx) = std::sync::mpsc::channel();
        let plan = ToWorld::Plan {
            gates: vec![
                Gate { step: 10, action: GateAction::AgentDown { robot: RobotId::nth(3) } },
                Gate { step: 10, action: GateAction::MonitorUp },
                Gate { step: 30, action: GateAction::WorldDown },
            ],
        };
        tx.send(serde_json::to_string(&plan).unwrap()).unwrap();
        let out = Shared::default();
        let mut g = Gatekeeper::start(rx, Box::new(out.clone()), Duration::from_secs(5)).unwrap();
        assert_eq!(g.take(9), None);
        assert_eq!(g.take(10), Some(vec![GateAction::AgentDown { robot: RobotId::nth(3) }, GateAction::MonitorUp]));
        assert_eq!(g.take(10), None, "taken once");
        tx.send(r#"{"kind":"release","step":10,"done":[{"action":"agent_down","robot":3}]}"#.into()).unwrap();
        assert_eq!(g.hold(10, || false).unwrap(), Some(vec![GateAction::AgentDown { robot: RobotId::nth(3) }]));
        assert_eq!(String::from_utf8(out.0.lock().unwrap().clone()).unwrap(), "{\"kind\":\"held\",\"step\":10}\n");
        assert!(GateAction::WorldDown.needs_drained_monitor() && !GateAction::AgentUp { robot: RobotId::nth(1) }.needs_drained_monitor());
        // A release of another step, then a closed pipe: errors, not hangs.
        tx.send(r#"{"kind":"release","step":11,"done":[]}"#.into()).unwrap();
        assert!(matches!(g.hold(30, || false), Err(GateError::Garbled { .. })));
        assert_eq!(g.hold(30, || true).unwrap(), None, "a termination signal ends the hold");
        drop(tx);
        assert!(matches!(g.hold(30, || false), Err(GateError::LauncherGone)));
    }

    #[test]
    fn a_gate_settles_to_what_can_be_waited_for_in_every_order() {
        use GateAction::*;
        let (up, down) = (AgentUp { robot: RobotId::nth(2) }, AgentDown { robot: RobotId::nth(2) });
        // The same robot back and killed again at one gate: it stays down, never waited for.
        assert_eq!(settle(&[up, down]), vec![down]);
        assert_eq!(settle(&[MonitorUp, MonitorDown]), vec![MonitorDown]);
        // One robot back, another killed: both, in order.
        let other = AgentDown { robot: RobotId::nth(5) };
        assert_eq!(settle(&[up, other]), vec![up, other]);
        assert_eq!(settle(&[other, up]), vec![other, up]);
        // Killed, then started again: it answers this step as a new agent.
        assert_eq!(settle(&[down, up]), vec![down, up]);
        assert_eq!(settle(&[down, up, down]), vec![down]);
        assert_eq!(settle(&[up, up, down, down]), vec![down]);
        // An agent back where the world or the monitor is killed: nothing is dropped.
        assert_eq!(settle(&[up, WorldDown]), vec![up, WorldDown]);
        assert_eq!(settle(&[up, MonitorDown]), vec![up, MonitorDown]);
        assert_eq!(settle(&[MonitorUp, down]), vec![MonitorUp, down]);
        assert_eq!(settle(&[]), vec![]);
    }

    #[test]
    fn an_exit_told_after_a_release_is_heard_and_one_before_it_forgotten() {
        let (tx, rx) = std::sync::mpsc::channel();
        let send = |m: &ToWorld| tx.send(serde_json::to_string(m).unwrap()).unwrap();
        let up = GateAction::AgentUp { robot: RobotId::nth(4) };
        send(&ToWorld::Plan { gates: vec![Gate { step: 5, action: up }, Gate { step: 9, action: GateAction::MonitorUp }] });
        let mut g = Gatekeeper::start(rx, Box::new(Shared::default()), Duration::from_secs(5)).unwrap();
        let agent = Peer::Agent { robot: RobotId::nth(4) };
        // Robot 4's old agent exited before the gate that starts a new one.
        send(&ToWorld::Gone { peer: agent });
        send(&ToWorld::Release { step: 5, done: vec![up] });
        assert_eq!(g.hold(5, || false).unwrap(), Some(vec![up]), "an exit notice is no release");
        assert!(!g.gone(agent).unwrap(), "the exit of the agent before the one this gate started");
        // The agent started at the gate dies before it answers.
        send(&ToWorld::Gone { peer: agent });
        assert!(g.gone(agent).unwrap() && !g.gone(Peer::Monitor).unwrap());
        let line = serde_json::to_string(&ToWorld::Gone { peer: agent }).unwrap();
        assert_eq!(line, r#"{"kind":"gone","peer":"agent","robot":4}"#);
        // A message past the exit notices is kept for the next hold, and notices after it
        // are not read before that release.
        send(&ToWorld::Release { step: 9, done: vec![] });
        send(&ToWorld::Gone { peer: Peer::Monitor });
        assert!(!g.gone(Peer::Monitor).unwrap());
        assert_eq!(g.hold(9, || false).unwrap(), Some(vec![]));
        assert!(g.gone(Peer::Monitor).unwrap() && !g.gone(agent).unwrap(), "step 5's notices were cleared at step 9's release");
    }

    #[test]
    fn a_silent_launcher_is_a_bounded_wait() {
        let (_tx, rx) = std::sync::mpsc::channel::<String>();
        let err = Gatekeeper::start(rx, Box::new(Shared::default()), Duration::from_millis(50)).unwrap_err();
        assert!(matches!(err, GateError::Timeout { .. }), "{err}");
    }
}
