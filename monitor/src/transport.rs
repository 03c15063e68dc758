//! The monitor's side of the iceoryx2 transport: drain every frame the world sends,
//! tell the world when the buffer was drained, and finish on the world's report.

use crate::summary::Summary;
use crate::{Monitor, OutputRates};
use anyhow::Context;
use enclose_bus::watch::WorldWatch;
use enclose_bus::{self as bus, event, Announced, Reach, TruthKey, TruthNames};
use enclose_common::drops::DropCounts;
use enclose_common::msg::codec;
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::{Frame, FrameHeader, RobotTruth, RunAnnouncement, RunReport};
use iceoryx2::prelude::*;
use std::path::Path;
use std::time::Duration;

/// Bounded waits of the monitor.
#[derive(Debug, Clone, Copy)]
pub struct MonitorTimeouts {
    pub connect: Duration,
    /// How long to wait for a lost world (killed, restarting from its snapshot) to come
    /// back before ending the record as incomplete.
    pub world_silence: Duration,
    /// How long to wait for the world's report after its end-of-run event.
    pub report: Duration,
}

/// How the monitor's run ended.
#[derive(Debug)]
pub enum MonitorEnding {
    /// The world ended the run and sent its report.
    Complete(Box<Summary>),
    /// Signal or lost world: the outputs hold everything received, marked incomplete.
    Incomplete(Box<Summary>, String),
}

/// The run announcement, as the monitor reads it.
const RUN_ANNOUNCEMENT: Announced<RunAnnouncement> = Announced { what: "run announcement", version: |a| a.version };

/// Monitors run `run` into `run_dir`; `key` names its ground-truth topics.
pub fn run(
    node: &Node<ipc::Service>,
    run: &str,
    key: &TruthKey,
    run_dir: &Path,
    rates: OutputRates,
    timeouts: MonitorTimeouts,
) -> anyhow::Result<Option<MonitorEnding>> {
    let names = TruthNames::new(run, key);
    let Some(joined) = bus::receive_announcement(node, run, &names.announcement(), RUN_ANNOUNCEMENT, timeouts.connect)? else {
        return Ok(None);
    };
    let announcement = joined.announced;
    let scenario =
        Scenario::from_toml_str(&announcement.scenario_toml, "run announcement").with_context(|| format!("run {run:?}: announced scenario refused"))?;
    let mut dropped = DropCounts::default();
    dropped.add("monitor", "monitor_undecodable_announcement", joined.undecodable);
    let frames_service = node
        .service_builder(&names.frames())
        .publish_subscribe::<[RobotTruth]>()
        .user_header::<FrameHeader>()
        .open()
        .with_context(|| format!("opening service {}", names.frames()))?;
    // A viewer waited for before the monitor subscribes: the world starts only then.
    let mut monitor = Monitor::create(run_dir, &scenario, rates, &format!("{run}#{}", announcement.epoch))?;
    monitor.started_at(announcement.epoch);
    monitor.wait_for_viewer();
    let frames = frames_service.subscriber_builder().create()?;
    let ready = bus::event_listener(node, &names.frames_ready(), Reach::Open)?;
    let progress = bus::event_notifier(node, &names.monitor_progress(), Reach::Open)?;
    let checked = bus::services::checked_publisher(node, &names.monitor_checked())?;
    let reports = bus::services::bytes_subscriber(node, &names.report())?;
    monitor.keep_restore_points(announcement.snapshot_every);
    tracing::info!(run, dir = %run_dir.display(), "monitor joined the run");
    let mut frame = Frame { header: FrameHeader::default(), robots: Vec::new() };
    let mut watch = WorldWatch::new("frames are recorded again when it is back");
    let mut ended = false;
    loop {
        bus::timed_wait(&ready, Duration::from_millis(200), |e| ended |= e.id.as_value() == event::END)?;
        let mut got = 0u64;
        while let Some(sample) = frames.receive()? {
            if sample.user_header().version != PROTOCOL_VERSION {
                dropped.add("monitor", "monitor_wrong_version", 1);
                continue;
            }
            frame.header = *sample.user_header();
            frame.robots.clear();
            frame.robots.extend_from_slice(sample.payload());
            if let Some(kind) = monitor.observe(&frame)? {
                dropped.add("monitor", kind, 1);
            }
            got += 1;
        }
        if got > 0 {
            watch.heard(frame.header.step);
            checked.send_copy(frame.header.step)?;
            progress.notify_with_custom_event_id(EventId::new(event::DATA))?;
        }
        if ended {
            let report = bus::retry(node, run, "the world's run report", timeouts.report, || loop {
                match reports.receive() {
                    Ok(Some(s)) => match codec::decode::<RunReport>("run report", s.payload()) {
                        Ok(r) => return Ok(r),
                        Err(e) => {
                            tracing::debug!("{e}");
                            dropped.add("monitor", "monitor_undecodable_report", 1);
                        }
                    },
                    Ok(None) => return Err("nothing received yet".to_string()),
                    Err(e) => return Err(format!("{e:?}")),
                }
            })?;
            return match report {
                Some(mut r) => {
                    progress.notify_with_custom_event_id(EventId::new(event::END))?;
                    r.dropped.extend(dropped.kinds());
                    Ok(Some(MonitorEnding::Complete(Box::new(monitor.finish(&r)?))))
                }
                None => incomplete(monitor, "terminated by signal while waiting for the report", dropped),
            };
        }
        if bus::termination_requested() {
            return incomplete(monitor, "terminated by signal", dropped);
        }
        watch.check(node, || frames_service.dynamic_config().number_of_publishers());
        if watch.silence() > timeouts.world_silence {
            return incomplete(monitor, &format!("no frame for {:?}: the world is gone and did not come back", timeouts.world_silence), dropped);
        }
    }
}

/// Writes what was received, with a report saying why it is incomplete.
fn incomplete(monitor: Monitor, why: &str, dropped: DropCounts) -> anyhow::Result<Option<MonitorEnding>> {
    tracing::warn!(why, "monitor ends the run record early");
    let report = RunReport {
        steps: monitor.frames_seen(),
        mode: format!("distributed (incomplete: {why})"),
        wall_seconds: f64::NAN,
        dropped: dropped.kinds(),
        ..RunReport::default()
    };
    Ok(Some(MonitorEnding::Incomplete(Box::new(monitor.finish(&report)?), why.to_string())))
}
