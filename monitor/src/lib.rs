//! The monitor: checks every constraint margin of every step from ground truth (not from
//! what agents claim) and writes the run directory: `record.bin`, `margins.csv`,
//! `summary.json` and `plots/`. [`Monitor`] is free of IPC; [`transport`] feeds it frames
//! over iceoryx2, and the world's in-process mode calls it directly.

// `!(x > 0.0)` is how this numerical code rejects NaN along with the failing values, on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod between;
pub mod between_steps;
pub mod checkpoint;
pub mod checks;
pub mod faults;
pub mod hops;
pub mod latency;
pub mod margins_csv;
pub mod outputs;
pub mod plots;
pub mod record;
pub mod row;
pub mod show;
pub mod summary;
pub mod summary_file;
pub mod transport;
pub mod view;

use between_steps::{BetweenSteps, IntervalReport};
use checks::{Checker, RobotMargins};
use enclose_common::RobotId;
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::{Frame, RunReport};
use margins_csv::MarginsCsv;
use plots::PlotData;
use record::{Entry, RecordWriter};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use summary::{Summary, SummaryBuilder, WorldRestart};

/// Sampling intervals of the outputs, in simulated seconds, and the live view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputRates {
    /// `margins.csv` row interval (0.1 s by default).
    pub csv: f64,
    /// `record.bin` frame interval (also the live view's).
    pub record: f64,
    /// Plot sample interval.
    pub plot: f64,
    /// Serve the run live to Foxglove on 127.0.0.1:PORT (0: a free port, written to
    /// `live.addr`); `None`: no live view.
    pub live: Option<u16>,
    /// With a live view: how long (s) the monitor waits for a viewer to subscribe before
    /// it joins the run, so that the viewer gets the run from its first frame (0: no
    /// wait).
    pub live_wait: f64,
    /// What the live view's clock reads (`--timeline`).
    pub timeline: view::scene::TimelineChoice,
}

impl Default for OutputRates {
    fn default() -> Self {
        Self { csv: 0.1, record: 0.05, plot: 0.05, live: None, live_wait: 0.0, timeline: view::scene::TimelineChoice::Simulated }
    }
}

/// Monitor errors name the file they concern.
#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("plots: {0}")]
    Plot(String),
    #[error(transparent)]
    Live(#[from] view::live::LiveError),
}

/// Every step is checked; outputs are written at the [`OutputRates`].
pub struct Monitor {
    dir: PathBuf,
    scenario: Scenario,
    leader: RobotId,
    checker: Checker,
    margins: Vec<RobotMargins>,
    /// The clearances between two frames, and what the last interval's check found.
    between: BetweenSteps,
    interval: IntervalReport,
    summary: SummaryBuilder,
    csv: MarginsCsv,
    record: RecordWriter,
    plot: PlotData,
    every: (u64, u64, u64),
    run: String,
    scenario_toml: String,
    /// Steps between the world's snapshots (0: none), at which restore points are kept.
    restore_every: u64,
    restore_points: VecDeque<RestorePoint>,
    live: Option<view::live::LiveView>,
    /// How long to wait for a viewer before joining the run (s; 0: none).
    live_wait: f64,
    /// The outputs that could not be written, which the monitor goes on without.
    faults: outputs::OutputFaults,
    /// When the run's world started (ns since the Unix epoch), once told.
    started_unix_ns: Option<u64>,
    /// What the live view's clock reads.
    timeline: view::scene::TimelineChoice,
}

/// The monitor as it was before the frame of a step at which the world wrote a
/// snapshot: what it rolls back to when a restarted world resumes from there.
#[derive(Clone)]
struct RestorePoint {
    step: u64,
    summary: SummaryBuilder,
    csv_len: u64,
    plot_len: usize,
}

/// Restore points kept: the world resumes from its latest snapshot, which the monitor
/// passed at most a couple of snapshots ago.
const RESTORE_POINTS: usize = 4;

/// The outputs the monitor writes as it goes.
const CSV: &str = "margins.csv";
const RECORD: &str = "record.bin";

/// Steps between two checkpoints of the summary state.
const CHECKPOINT_EVERY: u64 = 10_000;

fn every(interval: f64, dt: f64) -> u64 {
    ((interval / dt).round() as u64).max(1)
}

/// The launcher's kill and restart events, one JSON object per line (none if no file).
fn read_chaos_events(path: &Path) -> Vec<serde_json::Value> {
    let Ok(text) = std::fs::read_to_string(path) else { return Vec::new() };
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| serde_json::json!({ "unreadable": l, "error": e.to_string() })))
        .collect()
}

/// Plot samples rebuilt from the frames of an existing record (after a monitor restart).
fn replot(record: &Path, checker: &mut Checker, mut plot: PlotData, every: u64) -> PlotData {
    let mut margins = Vec::new();
    match record::read_record(record) {
        Ok(r) => {
            let n = checker.robot_count();
            let fits = |f: &Frame| f.robots.len() == n && f.is_finite();
            for f in r.effective_frames().into_iter().filter(|f| f.header.step.is_multiple_of(every) && fits(f)) {
                checker.check(f, &mut margins);
                plot.push(f, &margins);
            }
        }
        Err(e) => tracing::warn!(error = %e, "the plots start afresh: the record's earlier frames cannot be read"),
    }
    plot
}

impl Monitor {
    /// Starts monitoring run `run` into the run directory `dir` (created if missing).
    /// When `dir` holds this run's checkpoint (a monitor of the run was killed) the new
    /// monitor resumes it: it appends to the record and CSV, keeps the summary so far and
    /// reports the steps nobody checked as gaps. Otherwise earlier outputs are replaced.
    pub fn create(dir: &Path, scenario: &Scenario, rates: OutputRates, run: &str) -> Result<Self, MonitorError> {
        let io = |path: PathBuf| move |source| MonitorError::Io { path: path.clone(), source };
        std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
        let dt = scenario.step;
        let every = (every(rates.csv, dt), every(rates.record, dt), every(rates.plot, dt));
        let csv_path = dir.join("margins.csv");
        let record_path = dir.join("record.bin");
        let scenario_toml = scenario.to_toml();
        let resumed = checkpoint::load(dir, run, &scenario_toml, scenario.robot_count());
        if resumed.is_none() {
            for p in [&csv_path, &record_path] {
                match std::fs::remove_file(p) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(p.clone())(e)),
                    _ => {}
                }
            }
        } else {
            tracing::warn!(dir = %dir.display(), "resuming the run's record after a monitor restart");
        }
        let csv = MarginsCsv::create(&csv_path).map_err(io(csv_path))?;
        let mut record = RecordWriter::open(&record_path).map_err(io(record_path.clone()))?;
        if record.cut_tail() > 0 {
            tracing::warn!(bytes = record.cut_tail(), "record.bin: cut off the entry a killed monitor left half-written");
        }
        record.append(&Entry::Start { scenario_toml: scenario_toml.clone(), step: dt, every: every.1 }).map_err(io(record_path.clone()))?;
        let p1 = scenario.robot_params(RobotId::FIRST);
        let (db, ab) = (p1.distance_bounds(), p1.angle_bounds());
        let leader = scenario.leader_id();
        let plot = PlotData {
            title: scenario.name.clone(),
            leader,
            distance_bounds: (-db.lower, db.upper),
            angle_bounds: (-ab.lower, ab.upper),
            samples: Vec::new(),
            latency: None,
        };
        let mut checker = Checker::new(scenario);
        let plot = if resumed.is_some() { replot(&record_path, &mut checker, plot, every.2) } else { plot };
        let live = rates.live.map(|port| view::live::LiveView::start(scenario, port, dir)).transpose()?;
        // A monitor taking over a run (restarted) does not hold it up for a viewer again.
        let live_wait = if resumed.is_some() { 0.0 } else { rates.live_wait };
        outputs::reserve(dir);
        Ok(Self {
            dir: dir.to_path_buf(),
            checker,
            between: BetweenSteps::new(scenario),
            interval: IntervalReport::default(),
            scenario: scenario.clone(),
            leader,
            margins: Vec::new(),
            summary: resumed.unwrap_or_default(),
            run: run.to_string(),
            scenario_toml,
            csv,
            record,
            plot,
            every,
            restore_every: 0,
            restore_points: VecDeque::new(),
            live,
            live_wait,
            faults: Default::default(),
            started_unix_ns: None,
            timeline: rates.timeline,
        })
    }

    /// Tells the monitor when the run's world started (ns since the Unix epoch: the
    /// world's epoch, which a restarted world keeps): `summary.json` records it, and a
    /// live view on `--timeline wall` stamps its messages from it. Call it before the
    /// first frame.
    pub fn started_at(&mut self, unix_ns: u64) {
        self.started_unix_ns = Some(unix_ns);
        if let (Some(live), view::scene::TimelineChoice::Wall) = (self.live.as_mut(), self.timeline) {
            live.set_timeline(view::scene::Timeline::starting_at(unix_ns));
        }
    }

    /// With a live view and a `live_wait` of its rates > 0 s (a fresh run, not one it
    /// takes over): waits (bounded by it, and by a termination signal) for a viewer to
    /// subscribe. Call it before joining the run.
    pub fn wait_for_viewer(&self) {
        if let (Some(live), true) = (&self.live, self.live_wait > 0.0) {
            live.wait_for_viewer(std::time::Duration::from_secs_f64(self.live_wait), enclose_bus::termination_requested);
        }
    }

    /// Keeps restore points every `steps` steps (the world's snapshot interval), so that
    /// when a restarted world resumes from its snapshot the summary, `margins.csv` and
    /// the plots roll back to that step and count the run as it stands.
    pub fn keep_restore_points(&mut self, steps: u64) {
        self.restore_every = steps;
    }

    /// The first frame of a restarted world (a higher incarnation): it resumed from its
    /// snapshot, which may be at a step already seen (`last`), or right after it.
    fn world_restarted(&mut self, frame: &Frame, last: u64) -> Result<(), MonitorError> {
        let step = frame.header.step;
        // No interval spans two worlds: the lost one's last frame is not this one's past.
        self.between.forget();
        if let Some(live) = &self.live {
            // Served before the new world's frames, at the last frame served (the replayed
            // steps up to it are not served again).
            let message = format!("the world resumed the run from its snapshot at step {step} (t = {:.3} s)", frame.header.time);
            live.event(frame.header.time, foxglove::messages::log::Level::Warning, message);
        }
        if step > last {
            let restart = WorldRestart { resumed_from_step: step, resumed_from_time: frame.header.time, discarded_steps: 0, exact: true };
            tracing::warn!(step, "the world was restarted and resumed after the last step seen");
            self.summary.roll_back(None, restart, frame.header.incarnation);
            return Ok(());
        }
        let point = self.restore_points.iter().position(|p| p.step == step).map(|i| {
            let p = self.restore_points[i].clone();
            self.restore_points.truncate(i);
            p
        });
        let restart = WorldRestart { resumed_from_step: step, resumed_from_time: frame.header.time, discarded_steps: last + 1 - step, exact: point.is_some() };
        tracing::warn!(step, discarded = restart.discarded_steps, exact = restart.exact, "the world resumed from an earlier step");
        if let Some(p) = &point {
            if self.faults.writes(CSV) {
                if let Err(e) = self.csv.truncate(p.csv_len) {
                    self.faults.failed(&self.dir, CSV, &e);
                }
            }
            self.plot.samples.truncate(p.plot_len);
        }
        self.summary.roll_back(point.map(|p| p.summary), restart, frame.header.incarnation);
        // The checkpoint on disk may be of a later step of the lost world.
        if self.faults.writes(checkpoint::FILE) {
            if let Err(e) = checkpoint::save(&self.dir, &self.run, &self.scenario_toml, &self.summary) {
                self.faults.failed(&self.dir, checkpoint::FILE, &e);
            }
        }
        if self.faults.writes(RECORD) {
            if let Err(e) = self.record.append(&Entry::Resumed { step }) {
                self.faults.failed(&self.dir, RECORD, &e);
            }
        }
        Ok(())
    }

    /// Why a frame cannot be checked as the next one of this run, if it cannot.
    fn refusal(&self, frame: &Frame) -> Option<&'static str> {
        let h = &frame.header;
        let n = self.scenario.robot_count();
        if h.robot_count as usize != n || frame.robots.len() != n {
            return Some("monitor_wrong_robot_count");
        }
        if !frame.is_finite() {
            return Some("monitor_non_finite_frame");
        }
        let last = self.summary.last_step()?;
        if h.incarnation < self.summary.incarnation() {
            Some("monitor_replaced_world")
        } else if h.incarnation == self.summary.incarnation() && h.step <= last {
            Some("monitor_out_of_order")
        } else {
            None
        }
    }

    /// Checks one frame, or refuses it (the kind is returned, to be counted): frames come
    /// in step order, except that a restarted world (a higher incarnation) goes on from
    /// its snapshot: see [`Monitor::keep_restore_points`].
    pub fn observe(&mut self, frame: &Frame) -> Result<Option<&'static str>, MonitorError> {
        if let Some(kind) = self.refusal(frame) {
            return Ok(Some(kind));
        }
        let k = frame.header.step;
        match self.summary.last_step() {
            None => self.summary.adopt_incarnation(frame.header.incarnation),
            Some(last) if frame.header.incarnation > self.summary.incarnation() => self.world_restarted(frame, last)?,
            Some(_) => {}
        }
        if self.restore_every > 0 && k.is_multiple_of(self.restore_every) {
            // (Where the CSV stands, to roll back to; a CSV that cannot be written has none.)
            let csv_len = match self.faults.writes(CSV).then(|| self.csv.len()) {
                Some(Ok(n)) => n,
                Some(Err(e)) => {
                    self.faults.failed(&self.dir, CSV, &e);
                    0
                }
                None => 0,
            };
            let point = RestorePoint { step: k, summary: self.summary.clone(), csv_len, plot_len: self.plot.samples.len() };
            if self.restore_points.len() == RESTORE_POINTS {
                self.restore_points.pop_front();
            }
            self.restore_points.push_back(point);
        }
        self.checker.check(frame, &mut self.margins);
        let gaps = self.summary.gaps().len();
        self.summary.add(frame, &self.margins, self.leader);
        if let Some(gap) = self.summary.gaps().get(gaps) {
            // No monitor ran over these steps (this one took over from one that went down):
            // a live viewer sees a hole in its plots and is told why.
            let dt = self.scenario.step;
            let message = format!(
                "no monitor checked or served steps {} to {} (t = {:.3} to {:.3} s): the monitor was down",
                gap.first_step,
                gap.last_step,
                gap.first_step as f64 * dt,
                gap.last_step as f64 * dt
            );
            tracing::warn!("{message}");
            if let Some(live) = &self.live {
                live.event(frame.header.time, foxglove::messages::log::Level::Warning, message);
            }
        }
        self.between.check(frame, &self.margins, &mut self.interval);
        self.summary.add_between(&self.interval);
        self.keep_step_contacts(frame);
        if let Some(live) = self.live.as_mut() {
            live.watch_fallbacks(frame);
        }
        if k.is_multiple_of(self.every.0) && self.faults.writes(CSV) {
            if let Err(e) = self.csv.write(frame, &self.margins, self.leader) {
                self.faults.failed(&self.dir, CSV, &e);
            }
        }
        if k.is_multiple_of(self.every.1) {
            if self.faults.writes(RECORD) {
                if let Err(e) = self.record.append(&Entry::Frame(Box::new(frame.clone()))) {
                    self.faults.failed(&self.dir, RECORD, &e);
                }
            }
            if let Some(live) = self.live.as_mut() {
                live.serve(frame, &self.margins);
            }
        }
        if k.is_multiple_of(self.every.2) {
            self.plot.push(frame, &self.margins);
        }
        if k.is_multiple_of(CHECKPOINT_EVERY) && self.faults.writes(checkpoint::FILE) {
            if let Err(e) = checkpoint::save(&self.dir, &self.run, &self.scenario_toml, &self.summary) {
                self.faults.failed(&self.dir, checkpoint::FILE, &e);
            }
        }
        Ok(None)
    }

    /// Says what each robot touched at this step, while the summary keeps contacts.
    fn keep_step_contacts(&mut self, frame: &Frame) {
        if !self.summary.wants_contacts() {
            return;
        }
        let t = frame.header.time;
        for (i, m) in self.margins.iter().enumerate().filter(|(_, m)| m.clearance() < 0.0) {
            let summary = &mut self.summary;
            self.checker.contacts_of(frame, i, |other, clearance| summary.step_contact(t, m.robot, other, clearance));
        }
    }

    /// Number of frames observed so far.
    pub fn frames_seen(&self) -> u64 {
        self.summary.frames()
    }

    /// Margins of the last observed frame.
    pub fn last_margins(&self) -> &[RobotMargins] {
        &self.margins
    }

    /// Ends the run: writes the report into the record, `summary.json` and the plots. An
    /// output that cannot be written does not keep the summary from being written (with
    /// the reserve given back first); the first such error is returned after it.
    pub fn finish(mut self, report: &RunReport) -> Result<Summary, MonitorError> {
        if self.faults.writes(CSV) {
            if let Err(e) = self.csv.flush() {
                self.faults.failed(&self.dir, CSV, &e);
            }
        }
        if self.faults.writes(RECORD) {
            if let Err(e) = self.record.append(&Entry::End(Box::new(report.clone()))) {
                self.faults.failed(&self.dir, RECORD, &e);
            }
        }
        let s = &self.scenario;
        let mut summary = self.summary.build(s, report).with_chaos_events(read_chaos_events(&self.dir.join("chaos.jsonl")));
        summary.output_errors = self.faults.errors.clone();
        summary.started_unix_ns = self.started_unix_ns;
        if let Some(live) = &self.live {
            // What the recording's events have at the end, for the viewers still connected.
            use foxglove::messages::log::Level;
            let end = summary.simulated_seconds;
            for (kind, n) in &report.dropped {
                live.event(end, Level::Warning, format!("the world dropped {n} messages: {kind}"));
            }
            let level = if summary.verdict == "pass" { Level::Info } else { Level::Error };
            live.event(
                end,
                level,
                format!(
                    "run ended: verdict {} ({} of {} steps checked); summary.json in {}",
                    summary.verdict,
                    summary.frames_seen,
                    report.steps + 1,
                    self.dir.display()
                ),
            );
            live.summary(end, &summary);
        }
        outputs::release(&self.dir);
        let path = self.dir.join("summary.json");
        let text = serde_json::to_string_pretty(&summary).expect("summary serializes");
        enclose_common::files::write_atomically(&path, text + "\n").map_err(|source| MonitorError::Io { path, source })?;
        if !summary.output_errors.is_empty() {
            // The plots would fill what the summary needed: they are left out.
            return Ok(summary);
        }
        let plots = self.dir.join("plots");
        self.plot.latency = report.timing.as_ref().and_then(plots::LatencyPlot::of);
        match render_bounded(plots.clone(), self.plot.take(), RENDER_LIMIT, enclose_bus::termination_requested) {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => return Err(MonitorError::Plot(format!("{e:#}"))),
            Err(why) => {
                tracing::warn!(why, "plots not rendered");
                enclose_common::errln!("enclose: {}: not rendered ({why}); summary.json, margins.csv and record.bin are complete", plots.display());
            }
        }
        Ok(summary)
    }
}

/// Writes `summary.json` into `dir` for a run of `scenario` whose monitor checked no
/// frame (stopped before the world's first step, or lost before it could write one),
/// unless one is there: verdict "incomplete", no step checked, `why` in its mode. A run
/// directory always has a summary that says what was checked.
pub fn write_unchecked_summary(dir: &Path, scenario: &Scenario, why: &str) -> Result<(), MonitorError> {
    let path = dir.join("summary.json");
    if path.exists() {
        return Ok(());
    }
    let report = RunReport { mode: format!("distributed (incomplete: {why})"), wall_seconds: f64::NAN, ..RunReport::default() };
    let summary = summary::SummaryBuilder::default().build(scenario, &report).with_chaos_events(read_chaos_events(&dir.join("chaos.jsonl")));
    outputs::release(dir);
    let text = serde_json::to_string_pretty(&summary).expect("summary serializes");
    enclose_common::files::write_atomically(&path, text + "\n").map_err(|source| MonitorError::Io { path, source })
}

/// How long the end-of-run plots may take before the run ends without them.
pub const RENDER_LIMIT: std::time::Duration = std::time::Duration::from_secs(60);

/// Renders the plots on a thread of their own, waiting at most `limit` and no longer
/// than until `stop()` (a termination signal): the run's end never hangs on its
/// figures. `Err(why)` when it gave up waiting (the thread is left to the process's end).
///
/// `ENCLOSE_TEST_RENDER_DELAY` (seconds) delays the rendering: a test hook, to stop a run
/// while it renders.
pub fn render_bounded(dir: PathBuf, data: PlotData, limit: std::time::Duration, stop: fn() -> bool) -> Result<anyhow::Result<Vec<PathBuf>>, String> {
    let delay = std::env::var("ENCLOSE_TEST_RENDER_DELAY").ok().and_then(|d| d.parse::<f64>().ok()).filter(|d| d.is_finite() && *d >= 0.0);
    tracing::info!(dir = %dir.display(), "rendering plots");
    bounded(
        move || {
            if let Some(d) = delay {
                std::thread::sleep(std::time::Duration::from_secs_f64(d.min(3600.0)));
            }
            plots::render_all(&dir, &data)
        },
        limit,
        stop,
    )
}

/// Runs `job` on a thread of its own; its result, or `Err(why)` once `limit` has passed
/// or `stop()` holds.
fn bounded<T: Send + 'static>(job: impl FnOnce() -> T + Send + 'static, limit: std::time::Duration, stop: fn() -> bool) -> Result<T, String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(job());
    });
    let deadline = std::time::Instant::now() + limit;
    loop {
        match rx.recv_timeout(std::time::Duration::from_millis(50)) {
            Ok(result) => return Ok(result),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return Err("it failed (see the log)".into()),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        if stop() {
            return Err("stopped by a termination signal".into());
        }
        if std::time::Instant::now() >= deadline {
            return Err(format!("it did not finish within {} s", limit.as_secs_f64()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_common::msg::PROTOCOL_VERSION;
    use enclose_truth::scenario::paper_section4;
    use enclose_truth::world_to_monitor::{FrameHeader, RobotTruth};

    fn frame(step: u64, incarnation: u32) -> Frame {
        let s = paper_section4();
        let header = FrameHeader {
            version: PROTOCOL_VERSION,
            robot_count: 5,
            step,
            time: step as f64 * s.step,
            target: [0.0, 0.0],
            incarnation,
            ..FrameHeader::default()
        };
        let robots = (1..=5).map(|i| RobotTruth { pose: [5.0 * (i as f64).cos(), 5.0 * (i as f64).sin(), 0.0], ..RobotTruth::default() });
        Frame { header, robots: robots.collect() }
    }

    #[test]
    fn end_of_run_work_is_bounded_in_time_and_by_a_termination_signal() {
        let slow = || {
            std::thread::sleep(std::time::Duration::from_secs(30));
            1
        };
        let t = std::time::Instant::now();
        assert_eq!(bounded(|| 7, std::time::Duration::from_secs(5), || false), Ok(7));
        let e = bounded(slow, std::time::Duration::from_millis(200), || false).unwrap_err();
        assert!(e.contains("did not finish within 0.2 s"), "{e}");
        let e = bounded(slow, std::time::Duration::from_secs(30), || true).unwrap_err();
        assert!(e.contains("termination signal"), "{e}");
        assert!(t.elapsed() < std::time::Duration::from_secs(5), "neither wait ran its job's 30 s");
    }

    #[test]
    fn a_restarted_world_rolls_the_monitor_back_and_stale_or_foreign_frames_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = Monitor::create(dir.path(), &paper_section4(), OutputRates::default(), "r#1").unwrap();
        m.keep_restore_points(10);
        for k in 0..=25 {
            assert_eq!(m.observe(&frame(k, 0)).unwrap(), None);
        }
        assert_eq!(m.observe(&frame(20, 0)).unwrap(), Some("monitor_out_of_order"));
        let mut short = frame(26, 0);
        short.robots.pop();
        assert_eq!(m.observe(&short).unwrap(), Some("monitor_wrong_robot_count"));
        for poison in [|f: &mut Frame| f.robots[2].pose[1] = f64::NAN, |f: &mut Frame| f.header.target[0] = f64::INFINITY] {
            let mut bad = frame(26, 0);
            poison(&mut bad);
            assert_eq!(m.observe(&bad).unwrap(), Some("monitor_non_finite_frame"), "it would pass every margin test unseen");
        }
        // The world restarted from its snapshot of step 20: steps 20..=25 are done again.
        for k in 20..=30 {
            assert_eq!(m.observe(&frame(k, 1)).unwrap(), None, "step {k}");
        }
        assert_eq!(m.observe(&frame(31, 0)).unwrap(), Some("monitor_replaced_world"));
        // A restart resumed right after the last step seen (its snapshot came later).
        for k in 31..=40 {
            assert_eq!(m.observe(&frame(k, 2)).unwrap(), None);
        }
        let s = m.finish(&RunReport { steps: 40, mode: "test".into(), resumed_from: vec![20, 31, 35], ..RunReport::default() }).unwrap();
        assert_eq!(s.frames_seen, 41, "every step of the run as it stands, once");
        assert!(s.unchecked_gaps.is_empty());
        let r: Vec<(u64, u64, bool)> = s.world_restarts.iter().map(|r| (r.resumed_from_step, r.discarded_steps, r.exact)).collect();
        assert_eq!(r, vec![(20, 6, true), (31, 0, true), (35, 0, true)], "the one only the report knows is added");
    }
}
