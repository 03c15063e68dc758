//! `chaos.jsonl`: every kill, restart and supervision decision of the launcher, one JSON
//! object per line; the monitor copies them into `summary.json` (`chaos_events`).

use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One line of `chaos.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    /// `kill`, `restart`, `skip`, `died`, `exited`, `gave-up`.
    pub event: &'static str,
    /// `world`, `monitor` or `agent-I`.
    pub process: String,
    /// The world step it happened at, when the schedule gated it there (exact).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step: Option<u64>,
    /// Simulated time of `step` (s), or of the world's last status when not gated.
    pub t: f64,
    /// Wall-clock time (s since the Unix epoch).
    pub wall: f64,
    pub detail: String,
}

/// The run's `chaos.jsonl`.
#[derive(Debug)]
pub struct EventLog {
    path: PathBuf,
}

impl EventLog {
    /// The log in run directory `dir` (a file left by an earlier run there is replaced).
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        let path = dir.join("chaos.jsonl");
        std::fs::write(&path, "")?;
        Ok(Self { path })
    }

    /// Appends `e` (and mirrors it in the launcher's log).
    pub fn write(&self, e: &Event) {
        tracing::info!(event = e.event, process = %e.process, step = e.step, t = e.t, "{}", e.detail);
        let line = serde_json::to_string(e).expect("an event serializes");
        let appended = std::fs::OpenOptions::new().append(true).open(&self.path).and_then(|mut f| writeln!(f, "{line}"));
        if let Err(err) = appended {
            tracing::warn!("{}: {err}", self.path.display());
        }
    }
}

/// Wall-clock seconds since the Unix epoch.
pub fn wall_now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}
