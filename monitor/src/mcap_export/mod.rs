//! `run.mcap`: a recorded run in the format robotics tools read (MCAP, with the official
//! Foxglove schemas), from the run directory's `record.bin` and `summary.json`.
//!
//! Channels, each message stamped with its simulated time:
//! - `/scene` (`foxglove.SceneUpdate`, protobuf): robots, target, obstacles, ranges, links;
//! - `/robot/<I>/state` (`enclose.RobotState`, JSON with a JSON schema): every signal of
//!   robot I (errors, funnel bounds, margins of (6), (11), (14), (18), inputs, status);
//! - `/events` (`foxglove.Log`): world restarts, outages, faults of the chaos schedule,
//!   dropped messages;
//!
//! and metadata records `scenario` (the TOML) and `summary` (each field of
//! `summary.json`). The rate is `record.bin`'s (every 0.05 s simulated by default):
//! fine enough to scrub and plot, 500 times less than the steps the monitor checks (the
//! summary keeps the counts of every step).

pub mod scene;
pub mod signals;

use crate::checks::{Checker, RobotMargins};
use crate::record::{read_record, Entry, RecordError};
use enclose_truth::scenario::Scenario;
use foxglove::messages::{log, Log, SceneUpdate};
use foxglove::{Context, FoxgloveError};
use scene::{timestamp, SceneGeometry};
use signals::RobotState;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What went wrong writing `run.mcap`.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("{path}: no start entry (the scenario), so there is nothing to export")]
    NoStart { path: PathBuf },
    #[error("{path}: its scenario does not load: {detail}")]
    Scenario { path: PathBuf, detail: String },
    #[error("{path}: {detail}")]
    Summary { path: PathBuf, detail: String },
    #[error("{path}: {source}")]
    Write { path: PathBuf, source: FoxgloveError },
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Exported {
    pub path: PathBuf,
    pub bytes: u64,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
}

/// Writes `<run_dir>/run.mcap` from the run's record (and its summary, when there is one).
pub fn export(run_dir: &Path) -> Result<Exported, McapError> {
    let record_path = run_dir.join("record.bin");
    let record = read_record(&record_path)?;
    let Some(Entry::Start { scenario_toml, step: dt, .. }) = record.entries.iter().find(|e| matches!(e, Entry::Start { .. })) else {
        return Err(McapError::NoStart { path: record_path });
    };
    let scenario = Scenario::from_toml_str(scenario_toml, &record_path.display().to_string())
        .map_err(|e| McapError::Scenario { path: record_path.clone(), detail: e.to_string() })?;
    let summary = read_summary(run_dir)?;
    let path = run_dir.join("run.mcap");
    // Written aside and renamed over an earlier export: a reader never sees half a file.
    let partial = run_dir.join(".run.mcap.partial");
    let write_err = |source| McapError::Write { path: partial.clone(), source };
    let file = std::fs::File::create(&partial).map_err(|e| write_err(FoxgloveError::IoError(e)))?;

    let ctx = Context::new();
    let writer = ctx.mcap_writer().create(std::io::BufWriter::new(file)).map_err(write_err)?;
    let scene_channel = ctx.channel_builder("/scene").build::<SceneUpdate>();
    let n = scenario.robot_count();
    let robot_topics: Vec<String> = (1..=n).map(|i| format!("/robot/{i}/state")).collect();
    let robot_channels: Vec<_> = robot_topics.iter().map(|t| ctx.channel_builder(t.as_str()).build::<RobotState>()).collect();
    let events = ctx.channel_builder("/events").build::<Log>();
    let mut messages = BTreeMap::new();
    let mut count = |topic: &str| *messages.entry(topic.to_string()).or_insert(0u64) += 1;

    let geometry = SceneGeometry::new(&scenario);
    let mut checker = Checker::new(&scenario);
    let bounds: Vec<(f64, f64)> = (1..=n)
        .map(|id| {
            let p = scenario.robot_params(id);
            (p.rho_min - p.desired_radius, p.rho_max - p.desired_radius)
        })
        .collect();
    let mut margins: Vec<RobotMargins> = Vec::with_capacity(n);
    for frame in record.effective_frames() {
        let (t, stamp) = (frame.header.time, ns(frame.header.time));
        checker.check(frame, &mut margins);
        scene_channel.log_with_time(&geometry.update(frame, &margins), stamp);
        count("/scene");
        for ((m, truth), i) in margins.iter().zip(&frame.robots).zip(0..) {
            robot_channels[i].log_with_time(&RobotState::new(t, frame.header.step, m, truth, bounds[i]), stamp);
            count(&robot_topics[i]);
        }
    }
    for (t, level, message) in run_events(&record.entries, *dt, summary.as_ref()) {
        let entry = Log { timestamp: Some(timestamp(t)), level: level as i32, message, name: "enclose".into(), ..Default::default() };
        events.log_with_time(&entry, ns(t));
        count("/events");
    }
    writer.write_metadata("scenario", BTreeMap::from([("toml".to_string(), scenario_toml.clone())])).map_err(write_err)?;
    if let Some(serde_json::Value::Object(fields)) = &summary {
        let flat = fields.iter().map(|(k, v)| (k.clone(), v.to_string())).collect();
        writer.write_metadata("summary", flat).map_err(write_err)?;
    }
    let file = writer.close().map_err(write_err)?;
    file.into_inner().map_err(|e| write_err(FoxgloveError::IoError(e.into_error())))?;
    std::fs::rename(&partial, &path).map_err(|e| McapError::Write { path: path.clone(), source: FoxgloveError::IoError(e) })?;
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    Ok(Exported { path, bytes, messages })
}

/// Simulated seconds as nanoseconds since the epoch.
fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// `summary.json`, when the run has one (a run cut short may not).
fn read_summary(run_dir: &Path) -> Result<Option<serde_json::Value>, McapError> {
    let path = run_dir.join("summary.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text).map(Some).map_err(|e| McapError::Summary { path, detail: e.to_string() }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(McapError::Summary { path, detail: e.to_string() }),
    }
}

/// The run's events in time order: world restarts and the end report's outages and drops
/// (from the record), the launcher's faults (from the summary's `chaos_events`).
fn run_events(entries: &[Entry], dt: f64, summary: Option<&serde_json::Value>) -> Vec<(f64, log::Level, String)> {
    let mut out = Vec::new();
    let mut end = 0.0_f64;
    for e in entries {
        match e {
            Entry::Frame(f) => end = end.max(f.header.time),
            Entry::Resumed { step } => out.push((*step as f64 * dt, log::Level::Warning, format!("the world resumed the run from its snapshot at step {step}"))),
            Entry::End(report) => {
                for o in &report.outages {
                    let what = format!("robot {}: outage, steps {}..={} ({})", o.robot, o.first_step, o.last_step, o.reason);
                    out.push((o.first_step as f64 * dt, log::Level::Warning, what));
                }
                for (kind, n) in &report.dropped {
                    out.push((end, log::Level::Warning, format!("the world dropped {n} messages: {kind}")));
                }
            }
            Entry::Start { .. } => {}
        }
    }
    let chaos = summary.and_then(|s| s.get("chaos_events")).and_then(|c| c.as_array());
    for c in chaos.into_iter().flatten() {
        let field = |k: &str| c.get(k).and_then(|v| v.as_str()).unwrap_or("");
        let t = c.get("t").and_then(|v| v.as_f64()).unwrap_or(0.0);
        out.push((t, log::Level::Info, format!("{} {}: {}", field("event"), field("process"), field("detail"))));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}
