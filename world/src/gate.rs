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
    AgentDown { robot: usize },
    /// Robot `robot`'s agent is started again: it answers this step.
    AgentUp { robot: usize },
    /// The monitor is killed: frames from this step on go unmonitored.
    MonitorDown,
    /// A monitor is started again: it receives this step's frame.
    MonitorUp,
    /// The world is killed while held here (and resumed from its snapshot later).
    WorldDown,
}

impl GateAction {
    /// Whether the monitor must have checked every earlier frame first (it is about to
    /// lose what it has not checked, or the world is).
    pub fn needs_drained_monitor(&self) -> bool {
        matches!(self, GateAction::MonitorDown | GateAction::WorldDown)
    }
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
        let mut g = Gatekeeper { pending: BTreeMap::new(), lines, out, patience };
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
        match self.lines.recv_timeout(self.patience) {
            Ok(line) => serde_json::from_str(&line).map_err(|e| GateError::Garbled { line, message: e.to_string() }),
            Err(RecvTimeoutError::Timeout) => Err(GateError::Timeout { what: what.to_string(), waited: self.patience }),
            Err(RecvTimeoutError::Disconnected) => Err(GateError::LauncherGone),
        }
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
            match self.lines.recv_timeout(slice) {
                Ok(line) => {
                    return match serde_json::from_str::<ToWorld>(&line) {
                        Ok(ToWorld::Release { step: s, done }) if s == step => Ok(Some(done)),
                        Ok(other) => Err(GateError::Garbled { line: format!("{other:?}"), message: format!("expected the release of step {step}") }),
                        Err(e) => Err(GateError::Garbled { line, message: e.to_string() }),
                    }
                }
                Err(RecvTimeoutError::Timeout) if std::time::Instant::now() < deadline => {}
                Err(RecvTimeoutError::Timeout) => {
                    return Err(GateError::Timeout { what: format!("release step {step}"), waited: self.patience })
                }
                Err(RecvTimeoutError::Disconnected) => return Err(GateError::LauncherGone),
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
                Gate { step: 10, action: GateAction::AgentDown { robot: 3 } },
                Gate { step: 10, action: GateAction::MonitorUp },
                Gate { step: 30, action: GateAction::WorldDown },
            ],
        };
        tx.send(serde_json::to_string(&plan).unwrap()).unwrap();
        let out = Shared::default();
        let mut g = Gatekeeper::start(rx, Box::new(out.clone()), Duration::from_secs(5)).unwrap();
        assert_eq!(g.take(9), None);
        assert_eq!(g.take(10), Some(vec![GateAction::AgentDown { robot: 3 }, GateAction::MonitorUp]));
        assert_eq!(g.take(10), None, "taken once");
        tx.send(r#"{"kind":"release","step":10,"done":[{"action":"agent_down","robot":3}]}"#.into()).unwrap();
        assert_eq!(g.hold(10, || false).unwrap(), Some(vec![GateAction::AgentDown { robot: 3 }]));
        assert_eq!(String::from_utf8(out.0.lock().unwrap().clone()).unwrap(), "{\"kind\":\"held\",\"step\":10}\n");
        assert!(GateAction::WorldDown.needs_drained_monitor() && !GateAction::AgentUp { robot: 1 }.needs_drained_monitor());
        // A release of another step, then a closed pipe: errors, not hangs.
        tx.send(r#"{"kind":"release","step":11,"done":[]}"#.into()).unwrap();
        assert!(matches!(g.hold(30, || false), Err(GateError::Garbled { .. })));
        assert_eq!(g.hold(30, || true).unwrap(), None, "a termination signal ends the hold");
        drop(tx);
        assert!(matches!(g.hold(30, || false), Err(GateError::LauncherGone)));
    }

    #[test]
    fn a_silent_launcher_is_a_bounded_wait() {
        let (_tx, rx) = std::sync::mpsc::channel::<String>();
        let err = Gatekeeper::start(rx, Box::new(Shared::default()), Duration::from_millis(50)).unwrap_err();
        assert!(matches!(err, GateError::Timeout { .. }), "{err}");
    }
}
