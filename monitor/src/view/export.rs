//! `run.mcap`: a recorded run as an MCAP file with the official Foxglove schemas (the
//! channels of [`super::channels`]), from the run directory's `record.bin` and
//! `summary.json`, plus metadata records `scenario` (the TOML) and `summary` (each field
//! of `summary.json`). The rate is `record.bin`'s (every 0.05 s simulated by default):
//! fine enough to scrub and plot, 500 times less than the steps the monitor checks (the
//! summary keeps the counts of every step). A layout for the run ([`super::layout`]) is
//! written beside it.

use super::channels::{robot_topic, RunChannels};
use super::scene::{Timeline, TimelineChoice};
use crate::checks::{Checker, RobotMargins};
use crate::record::{read_record, Entry, RecordError};
use crate::summary::Summary;
use crate::summary_file::SummaryFileError;
use enclose_truth::scenario::Scenario;
use foxglove::messages::log;
use foxglove::{Context, FoxgloveError};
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
    #[error(
        "{path}: no started_unix_ns (a run cut short before its summary, or older than this field): --timeline wall needs the wall-clock start of the run"
    )]
    NoStartTime { path: PathBuf },
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Exported {
    pub path: PathBuf,
    pub bytes: u64,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
}

/// Writes `<run_dir>/run.mcap` from the run's record (and its summary, when there is one),
/// its clock reading `timeline`, and the run's layout beside it. It is written aside and
/// renamed over an earlier export, so a reader never sees half a file; a failed export
/// leaves nothing behind.
pub fn export(run_dir: &Path, timeline: TimelineChoice) -> Result<Exported, McapError> {
    let partial = run_dir.join(".run.mcap.partial");
    let written = write(run_dir, &partial, timeline);
    if written.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    written
}

fn write(run_dir: &Path, partial: &Path, choice: TimelineChoice) -> Result<Exported, McapError> {
    let record_path = run_dir.join("record.bin");
    let record = read_record(&record_path)?;
    let Some(Entry::Start { scenario_toml, step: dt, .. }) = record.entries.iter().find(|e| matches!(e, Entry::Start { .. })) else {
        return Err(McapError::NoStart { path: record_path });
    };
    let scenario = Scenario::from_toml_str(scenario_toml, &record_path.display().to_string())
        .map_err(|e| McapError::Scenario { path: record_path.clone(), detail: e.to_string() })?;
    let summary = read_summary(run_dir)?;
    let timeline = match choice {
        TimelineChoice::Simulated => Timeline::SIMULATED,
        TimelineChoice::Wall => match summary.as_ref().and_then(|s| s.started_unix_ns) {
            Some(ns) => Timeline::starting_at(ns),
            None => return Err(McapError::NoStartTime { path: run_dir.join("summary.json") }),
        },
    };
    let path = run_dir.join("run.mcap");
    let write_err = |source| McapError::Write { path: partial.to_path_buf(), source };
    let file = std::fs::File::create(partial).map_err(|e| write_err(FoxgloveError::IoError(e)))?;

    let ctx = Context::new();
    let writer = ctx.mcap_writer().create(std::io::BufWriter::new(file)).map_err(write_err)?;
    let channels = RunChannels::new(&ctx, &scenario, timeline);
    let n = scenario.robot_count();
    let mut messages = BTreeMap::new();
    let mut checker = Checker::new(&scenario);
    let mut margins: Vec<RobotMargins> = Vec::with_capacity(n);
    let frames = record.effective_frames();
    let events = run_events(&record.entries, *dt, summary.as_ref().map_or(&[][..], |s| s.chaos_events.as_slice()));
    if !events.is_empty() {
        messages.insert("/events".to_string(), events.len() as u64);
    }
    // In time order with the frames, so that a reader streaming the file meets each event
    // where it happened (an event at a frame's time goes before that frame).
    let mut events = events.into_iter().peekable();
    for frame in &frames {
        while let Some((t, level, message)) = events.next_if(|e| e.0 <= frame.header.time) {
            channels.log_event(t, level, message);
        }
        checker.check(frame, &mut margins);
        channels.log_frame(frame, &margins);
    }
    for (t, level, message) in events {
        channels.log_event(t, level, message);
    }
    let count = frames.len() as u64;
    messages.insert("/scene".to_string(), count);
    messages.insert("/tf".to_string(), count);
    messages.extend(enclose_common::RobotId::all(n).map(|id| (robot_topic(id), count)));
    writer.write_metadata("scenario", BTreeMap::from([("toml".to_string(), scenario_toml.clone())])).map_err(write_err)?;
    if let Some(serde_json::Value::Object(fields)) = summary.as_ref().and_then(|s| serde_json::to_value(s).ok()) {
        let flat = fields.iter().map(|(k, v)| (k.clone(), v.to_string())).collect();
        writer.write_metadata("summary", flat).map_err(write_err)?;
    }
    let file = writer.close().map_err(write_err)?;
    file.into_inner().map_err(|e| write_err(FoxgloveError::IoError(e.into_error())))?;
    std::fs::rename(partial, &path).map_err(|e| McapError::Write { path: path.clone(), source: FoxgloveError::IoError(e) })?;
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    // The layout is a convenience beside the recording: not writing it is said, not fatal.
    if let Err(e) = super::layout::write(run_dir, &scenario) {
        tracing::warn!(error = %e, "the Foxglove layout was not written beside run.mcap");
        let _ = std::io::Write::write_all(
            &mut std::io::stderr(),
            format!("enclose-monitor: {}: {e}\n", run_dir.join(super::layout::LAYOUT_FILE).display()).as_bytes(),
        );
    }
    Ok(Exported { path, bytes, messages })
}

/// `summary.json`, when the run has one (a run cut short may not).
fn read_summary(run_dir: &Path) -> Result<Option<Summary>, McapError> {
    let path = run_dir.join("summary.json");
    match crate::summary_file::read(run_dir) {
        Ok(summary) => Ok(Some(summary)),
        Err(SummaryFileError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(McapError::Summary { path, detail: e.to_string() }),
    }
}

/// The run's events in time order: world restarts and the end report's outages and drops
/// (from the record), the launcher's faults (from the summary's `chaos_events`). Causal
/// order holds where times tie (the sort is stable, the launcher's events go first) and
/// across a world restart: its resumption is stamped when the lost world went down (the
/// launcher's kill or its death), not at the earlier snapshot it resumed from.
fn run_events(entries: &[Entry], dt: f64, chaos: &[serde_json::Value]) -> Vec<(f64, log::Level, String)> {
    let mut out = Vec::new();
    let mut world_down = Vec::new();
    for c in chaos {
        let field = |k: &str| c.get(k).and_then(|v| v.as_str()).unwrap_or("");
        let t = c.get("t").and_then(|v| v.as_f64()).unwrap_or(0.0);
        if field("process") == "world" && matches!(field("event"), "kill" | "died") {
            world_down.push(t);
        }
        out.push((t, log::Level::Info, format!("{} {}: {}", field("event"), field("process"), field("detail"))));
    }
    let mut world_down = world_down.into_iter();
    let mut end = 0.0_f64;
    for e in entries {
        match e {
            Entry::Frame(f) => end = end.max(f.header.time),
            Entry::Resumed { step } => {
                let at = world_down.next().map_or(end, |down| down.max(end));
                let from = *step as f64 * dt;
                out.push((at, log::Level::Warning, format!("the world resumed the run from its snapshot at step {step} (t = {from:.3} s)")))
            }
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
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_truth::world_to_monitor::{Frame, FrameHeader};

    fn frame(t: f64) -> Entry {
        Entry::Frame(Box::new(Frame { header: FrameHeader { time: t, ..FrameHeader::default() }, robots: Vec::new() }))
    }

    /// A world killed at 5.0 s resumes from its snapshot at 4.0 s: the kill, the restart
    /// and the resumption come in that order and time never goes back (the restart used to
    /// be stamped with an older status time, the resumption at the snapshot's 4.0 s).
    #[test]
    fn events_around_a_world_restart_are_in_causal_order() {
        let dt = 1e-4;
        let entries = vec![frame(4.9), frame(4.95), Entry::Resumed { step: 40_000 }, frame(4.0), frame(5.5)];
        let chaos = [
            serde_json::json!({ "event": "kill", "process": "world", "t": 5.0, "detail": "SIGKILL by the chaos schedule" }),
            serde_json::json!({ "event": "restart", "process": "world", "t": 5.0, "detail": "chaos schedule (resumes from its snapshot)" }),
        ];
        let events = run_events(&entries, dt, &chaos);
        let texts: Vec<&str> = events.iter().map(|e| e.2.as_str()).collect();
        assert_eq!(events.len(), 3, "{texts:?}");
        assert!(
            texts[0].starts_with("kill world") && texts[1].starts_with("restart world") && texts[2].contains("resumed the run from its snapshot at step 40000"),
            "{texts:?}"
        );
        assert!(events.windows(2).all(|w| w[0].0 <= w[1].0), "{events:?}");
        assert_eq!(events[2].0, 5.0, "stamped when the lost world went down");
    }
}
