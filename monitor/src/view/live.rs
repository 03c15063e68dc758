//! `--live[=PORT]`: the run's channels served while it goes, on a Foxglove WebSocket server
//! bound to 127.0.0.1 (Foxglove: "Open connection", `ws://127.0.0.1:PORT`). Frames go out
//! at `record.bin`'s rate. A viewer never slows the run: each client has a bounded queue
//! in the server (oldest messages dropped when it fills) and logging to no client costs
//! next to nothing. Beside the recording's channels it serves the run's scenario and, at
//! the end, its summary ([`super::run_info`]), and writes a layout for the run
//! ([`super::layout`]) beside `live.addr`.

use super::channels::RunChannels;
use super::run_info::{ScenarioMessage, SummaryMessage, SCENARIO_TOPIC, SUMMARY_TOPIC};
use super::scene::Timeline;
use crate::checks::RobotMargins;
use enclose_common::ByRobot;
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::Frame;
use foxglove::messages::log;
use foxglove::{Context, WebSocketServerHandle};
use std::path::Path;

/// The address file a live run writes into its run directory: `ws://127.0.0.1:PORT`.
pub const ADDRESS_FILE: &str = "live.addr";

/// The host the server binds to.
const HOST: &str = "127.0.0.1";

/// Messages a client's queue holds before the oldest are dropped: 170 frames of a
/// 5-robot run (six messages a frame), 8.5 s of a real-time run at the record rate.
const BACKLOG: usize = 1024;

/// Notes that a viewer subscribed to some channel, and that one subscribed to the
/// scenario (served again then: a message goes only to those subscribed when it is sent).
#[derive(Default)]
struct Viewers {
    subscribed: std::sync::atomic::AtomicBool,
    scenario_wanted: std::sync::atomic::AtomicBool,
}

impl foxglove::websocket::ServerListener for Viewers {
    fn on_subscribe(&self, _client: foxglove::websocket::Client, channel: foxglove::websocket::ChannelView) {
        self.subscribed.store(true, std::sync::atomic::Ordering::Relaxed);
        if channel.topic() == SCENARIO_TOPIC {
            self.scenario_wanted.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    }
}

/// A running live view.
pub struct LiveView {
    /// The channels' context: they live as long as it does.
    _ctx: std::sync::Arc<Context>,
    server: Option<WebSocketServerHandle>,
    channels: RunChannels,
    port: u16,
    /// Whether each robot was on the world's fallback in the last frame served.
    fallback: Vec<bool>,
    /// Simulated time of the last frame served: the stream never goes back before it
    /// (a restarted world replays the steps since its snapshot; they were served).
    served_until: Option<f64>,
    /// The launcher's events (kills, restarts, deaths) as they are appended.
    chaos: ChaosTail,
    viewers: std::sync::Arc<Viewers>,
    scenario_channel: foxglove::Channel<ScenarioMessage>,
    scenario: ScenarioMessage,
    summary_channel: foxglove::Channel<SummaryMessage>,
    /// The latest simulated time stamped on any channel: nothing is stamped earlier.
    stamped: std::cell::Cell<f64>,
}

/// Follows the run directory's `chaos.jsonl`: the complete lines appended since the last
/// look (a line still being written waits for the next).
struct ChaosTail {
    path: std::path::PathBuf,
    read: u64,
}

impl ChaosTail {
    fn new_lines(&mut self) -> Vec<serde_json::Value> {
        use std::io::{Read, Seek};
        let Ok(mut f) = std::fs::File::open(&self.path) else { return Vec::new() };
        let mut text = String::new();
        if f.seek(std::io::SeekFrom::Start(self.read)).is_err() || f.read_to_string(&mut text).is_err() {
            return Vec::new();
        }
        let complete = text.rfind('\n').map_or(0, |i| i + 1);
        self.read += complete as u64;
        text[..complete].lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
    }
}

/// The live server could not start.
#[derive(Debug, thiserror::Error)]
#[error("--live: serving on {HOST}:{port}: {detail}")]
pub struct LiveError {
    pub port: u16,
    pub detail: String,
}

impl LiveView {
    /// Serves the channels of a run of `scenario` on 127.0.0.1:`port` (0: a free port) and
    /// writes the address into `run_dir`'s [`ADDRESS_FILE`].
    ///
    /// With port 0, a monitor restarted in a run whose live view had a port takes that
    /// port again (while it is free), so that a viewer reconnects where it was.
    pub fn start(scenario: &Scenario, port: u16, run_dir: &Path) -> Result<Self, LiveError> {
        let err = |detail: String| LiveError { port, detail };
        let ctx = Context::new();
        let channels = RunChannels::new(&ctx, scenario, Timeline::SIMULATED);
        let scenario_channel = ctx.channel_builder(SCENARIO_TOPIC).build();
        let summary_channel = ctx.channel_builder(SUMMARY_TOPIC).build();
        let viewers = std::sync::Arc::new(Viewers::default());
        let serve = |port: u16| {
            foxglove::WebSocketServer::new()
                .name(format!("enclose {}", scenario.name))
                .bind(HOST, port)
                .message_backlog_size(BACKLOG)
                .listener(viewers.clone())
                .context(&ctx)
                .start_blocking()
        };
        let before = (port == 0).then(|| previous_port(run_dir)).flatten();
        let server = match before.map(serve) {
            Some(Ok(server)) => server,
            Some(Err(e)) => {
                tracing::warn!(port = before, error = %e, "live view: the run's earlier port is taken; serving on a new one (see live.addr)");
                serve(0).map_err(|e| err(e.to_string()))?
            }
            None => serve(port).map_err(|e| err(e.to_string()))?,
        };
        let port = server.port();
        let address = format!("ws://{HOST}:{port}");
        std::fs::write(run_dir.join(ADDRESS_FILE), format!("{address}\n")).map_err(|e| err(format!("{}: {e}", run_dir.join(ADDRESS_FILE).display())))?;
        let layout = super::layout::write(run_dir, scenario).map_err(|e| err(format!("{}: {e}", run_dir.join(super::layout::LAYOUT_FILE).display())))?;
        tracing::info!(%address, layout = %layout.display(), "live view: open this connection in Foxglove (and import the layout)");
        let view = Self {
            _ctx: ctx,
            server: Some(server),
            channels,
            port,
            fallback: vec![false; scenario.robot_count()],
            served_until: None,
            chaos: ChaosTail { path: run_dir.join("chaos.jsonl"), read: 0 },
            viewers,
            scenario_channel,
            scenario: ScenarioMessage { name: scenario.name.clone(), toml: scenario.to_toml() },
            summary_channel,
            stamped: std::cell::Cell::new(0.0),
        };
        Ok(view)
    }

    /// Stamps from here on with `timeline` (before the first frame).
    pub fn set_timeline(&mut self, timeline: Timeline) {
        self.channels.set_timeline(timeline);
    }

    /// The simulated time to stamp a message meant for `t`: `t`, or the latest already
    /// stamped when that is later (the stream's time never goes back).
    fn stamp(&self, t: f64) -> f64 {
        let s = self.stamped.get().max(t);
        self.stamped.set(s);
        s
    }

    /// Serves the scenario (to whoever subscribed since it was last served: a message
    /// reaches only those subscribed when it is sent) if a viewer asked for it.
    fn serve_scenario_if_wanted(&self) {
        if self.viewers.scenario_wanted.swap(false, std::sync::atomic::Ordering::Relaxed) {
            let t = self.channels.timeline().ns(self.stamp(0.0));
            self.scenario_channel.log_with_time(&self.scenario, t);
        }
    }

    /// Serves the run's summary (at the end of the run, simulated time `t`).
    pub fn summary(&self, t: f64, summary: &crate::summary::Summary) {
        self.serve_scenario_if_wanted();
        match serde_json::to_value(summary) {
            Ok(v) => self.summary_channel.log_with_time(&SummaryMessage(v), self.channels.timeline().ns(self.stamp(t))),
            Err(e) => tracing::warn!(error = %e, "live view: the summary could not be served"),
        }
    }

    /// Waits until a viewer subscribed to a channel, at most `limit` and no longer than
    /// until `stop()` holds; whether one did.
    pub fn wait_for_viewer(&self, limit: std::time::Duration, stop: fn() -> bool) -> bool {
        let deadline = std::time::Instant::now() + limit;
        tracing::info!(limit_s = limit.as_secs_f64(), "live view: waiting for a viewer to subscribe");
        loop {
            self.serve_scenario_if_wanted();
            if self.viewers.subscribed.load(std::sync::atomic::Ordering::Relaxed) {
                tracing::info!("live view: a viewer subscribed; the run starts");
                return true;
            }
            if stop() || std::time::Instant::now() >= deadline {
                tracing::warn!("live view: no viewer subscribed; the run starts without one");
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Serves `frame` (a frame at the record rate) with its margins, unless a frame as
    /// late was served already (a restarted world replaying the steps since its snapshot).
    pub fn serve(&mut self, frame: &Frame, margins: &[RobotMargins]) {
        if self.replayed(frame) {
            return;
        }
        for e in self.chaos.new_lines() {
            let field = |k: &str| e[k].as_str().unwrap_or("?").to_string();
            let level = if crate::summary::is_death(&e) { log::Level::Error } else { log::Level::Info };
            let t = e["t"].as_f64().unwrap_or(frame.header.time);
            self.event(t, level, format!("{} {}: {}", field("event"), field("process"), field("detail")));
        }
        self.served_until = Some(frame.header.time);
        // (Each channel's time never goes back; an event of the launcher's may be stamped
        // a little later than this frame, on its own channel.)
        self.stamp(frame.header.time);
        self.channels.log_frame(frame, margins);
        self.serve_scenario_if_wanted();
    }

    /// Whether `frame` is no later than the last frame served.
    fn replayed(&self, frame: &Frame) -> bool {
        self.served_until.is_some_and(|t| frame.header.time <= t)
    }

    /// Serves as events, at the step they happen, the robots that went on or came off
    /// the world's fallback since the last frame (call it with every frame; a replayed
    /// frame's were served already).
    pub fn watch_fallbacks(&mut self, frame: &Frame) {
        if self.replayed(frame) {
            return;
        }
        for (id, r) in frame.robots.by_robot() {
            let now = r.fallback != 0;
            let i = id.index();
            if self.fallback.get(i).is_some_and(|&was| was != now) {
                let (level, what) = if now { (log::Level::Warning, "on the world's fallback") } else { (log::Level::Info, "commanded by its agent again") };
                self.channels.log_event(self.stamp(frame.header.time), level, format!("robot {id}: {what} (step {})", frame.header.step));
                self.fallback[i] = now;
            }
        }
    }

    /// Serves an event at simulated time `t`, or at the last frame served when that is
    /// later (the stream's time never goes back).
    pub fn event(&self, t: f64, level: log::Level, message: String) {
        self.channels.log_event(self.stamp(self.served_until.map_or(t, |s| s.max(t))), level, message);
    }
}

/// The port of the run directory's [`ADDRESS_FILE`], if a live view wrote one.
fn previous_port(run_dir: &Path) -> Option<u16> {
    let text = std::fs::read_to_string(run_dir.join(ADDRESS_FILE)).ok()?;
    text.trim().rsplit(':').next()?.parse().ok().filter(|&p| p != 0)
}

impl Drop for LiveView {
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            server.stop().detach_all();
        }
    }
}
