//! The world's side of the iceoryx2 transport: per-robot briefs, sensor topics, wake-ups
//! and command topics, one "commands ready" event all agents notify, and, under the run's secret
//! key, the monitor's announcement and frame topic with back-pressure (the world waits
//! for a lagging monitor; it never drops a frame). The ports and their set-up are here;
//! the [`Link`] they give the loops is in `link.rs`, the waits at the launcher's gates in
//! `gates.rs`.

use crate::gate::GateAction;
use crate::loop_types::{Flow, Link};
use anyhow::{bail, Context};
use enclose_bus::{self as bus, event, services, Names, Reach, TruthKey, TruthNames, FRAME_BUFFER};
use enclose_common::brief::RobotBrief;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::codec;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::{ByRobot, RobotId};
use enclose_truth::world_to_monitor::{Frame, FrameHeader, RobotTruth, RunAnnouncement, RunReport};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

type Pub<T> = iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>;

/// Timeouts of the world's bounded waits.
#[derive(Debug, Clone, Copy)]
pub struct Timeouts {
    /// How long to wait for every agent and the monitor to connect.
    pub connect: Duration,
    /// How long to wait for the commands of one step before stopping the missing robots
    /// (`--command-timeout`). None: a lockstep run is a simulation, and the world waits
    /// for every agent whose process lives, however slow the machine, up to `hung`.
    pub command: Option<Duration>,
    /// With no command timeout: how long a live agent may take over one step before the
    /// world takes it for hung, stops its robot (outage `agent_hung`) and no longer
    /// waits for it until it answers again.
    pub hung: Duration,
    /// How long to wait for a lagging monitor before giving up on the run.
    pub monitor: Duration,
}

/// How often (in frames) the monitor is woken.
const FRAME_NOTIFY_EVERY: u64 = 256;

/// How often (in steps) the world hands its briefs and announcement to late joiners.
const ANNOUNCE_EVERY: u64 = 256;

/// How long a step may wait for a late command before the world checks (with iceoryx2's
/// dead-node clean-up) whether the late agents are still alive.
const LIVENESS_CHECK: Duration = Duration::from_millis(20);

struct RobotPorts {
    brief: Pub<[u8]>,
    sensor: Pub<SensorReading>,
    wake: iceoryx2::port::notifier::Notifier<ipc::Service>,
    sensor_service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, SensorReading, ()>,
    commands: iceoryx2::port::subscriber::Subscriber<ipc::Service, Command, ()>,
}

/// The world's iceoryx2 ports.
pub struct IpcLink {
    node: Node<ipc::Service>,
    robots: Vec<RobotPorts>,
    commands_ready: iceoryx2::port::listener::Listener<ipc::Service>,
    frames: iceoryx2::port::publisher::Publisher<ipc::Service, [RobotTruth], FrameHeader>,
    frames_service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [RobotTruth], FrameHeader>,
    frames_ready: iceoryx2::port::notifier::Notifier<ipc::Service>,
    monitor_progress: iceoryx2::port::listener::Listener<ipc::Service>,
    /// The monitor's last checked step (history 1), for [`IpcLink::drain_monitor`].
    checked: iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>,
    report: Pub<[u8]>,
    report_name: ServiceName,
    announcement: Pub<[u8]>,
    timeouts: Timeouts,
    frames_sent: u64,
    /// Robots whose agent is known to be gone: the world does not wait for them.
    absent: Vec<bool>,
    /// Robots whose agent lives but did not answer within the hung bound: not waited
    /// for until a message of theirs comes.
    hung: Vec<bool>,
    /// Whether the monitor is known to be gone (frames are then not sent).
    monitor_absent: bool,
    frames_unmonitored: u64,
    /// Real time: calls of [`Link::poll_commands`] so far.
    polls: u64,
}

fn publish_bytes(p: &Pub<[u8]>, name: &ServiceName, bytes: &[u8]) -> anyhow::Result<()> {
    Ok(services::publish_bytes(p, name, bytes)?)
}

/// A bincode topic with history 1, readable by every agent and the monitor.
fn bytes_service(node: &Node<ipc::Service>, name: &ServiceName, max_len: usize) -> anyhow::Result<Pub<[u8]>> {
    Ok(services::bytes_publisher(node, name, max_len)?)
}

impl IpcLink {
    /// Creates every service of run `run`, publishes each robot's brief (`briefs`, in
    /// robot order) and, under `key`, the monitor's announcement. Services left by a
    /// killed world of the same run (kept alive by peers that opened them) are opened
    /// instead of created.
    pub fn create(
        node: Node<ipc::Service>,
        run: &str,
        key: &TruthKey,
        announcement: &RunAnnouncement,
        briefs: &[RobotBrief],
        timeouts: Timeouts,
    ) -> anyhow::Result<Self> {
        let names = Names::new(run);
        let truth = TruthNames::new(run, key);
        let n = briefs.len();
        let mut robots = Vec::with_capacity(n);
        for id in RobotId::all(n) {
            let brief = bytes_service(&node, &names.brief(id), 4096)?;
            let sensor_service = services::sensor(&node, &names.sensor(id))?;
            let sensor = sensor_service.publisher_builder().create()?;
            let wake = bus::event_notifier(&node, &names.robot_wake(id), Reach::OpenOrCreate)?;
            let commands = services::command_subscriber(&node, &names.commands(id))?;
            robots.push(RobotPorts { brief, sensor, wake, sensor_service, commands });
        }
        let commands_ready = bus::event_listener(&node, &names.commands_ready(), Reach::OpenOrCreate)?;
        let frames_service = node
            .service_builder(&truth.frames())
            .publish_subscribe::<[RobotTruth]>()
            .user_header::<FrameHeader>()
            .subscriber_max_buffer_size(FRAME_BUFFER)
            .enable_safe_overflow(false)
            .history_size(0)
            .open_or_create()
            .with_context(|| format!("creating service {}", truth.frames()))?;
        let frames = frames_service.publisher_builder().initial_max_slice_len(n).backpressure_strategy(BackpressureStrategy::DiscardData).create()?;
        let frames_ready = bus::event_notifier(&node, &truth.frames_ready(), Reach::OpenOrCreate)?;
        let monitor_progress = bus::event_listener(&node, &truth.monitor_progress(), Reach::OpenOrCreate)?;
        let checked = services::checked_subscriber(&node, &truth.monitor_checked())?;
        // Only now the briefs: an agent that has its brief opens its sensor, wake, commands
        // and commands-ready services at once, so every one of them must exist (robot 21
        // of 64 once found no commands service and gave up).
        for ((id, ports), b) in robots.by_robot().zip(briefs) {
            publish_bytes(&ports.brief, &names.brief(id), &codec::encode("robot brief", b)?)?;
        }
        let report = bytes_service(&node, &truth.report(), 4096)?;
        let announce = bytes_service(&node, &truth.announcement(), 16 * 1024)?;
        publish_bytes(&announce, &truth.announcement(), &codec::encode("run announcement", announcement)?)?;
        Ok(Self {
            node,
            robots,
            commands_ready,
            frames,
            frames_service,
            frames_ready,
            monitor_progress,
            checked,
            report,
            report_name: truth.report(),
            announcement: announce,
            timeouts,
            frames_sent: 0,
            absent: vec![false; n],
            hung: vec![false; n],
            monitor_absent: false,
            frames_unmonitored: 0,
            polls: 0,
        })
    }

    /// Hands the briefs and the announcement (kept as history) to peers that subscribed
    /// since the last call.
    fn hand_over_history(&self) -> anyhow::Result<()> {
        for r in &self.robots {
            r.brief.update_connections()?;
        }
        self.announcement.update_connections()?;
        Ok(())
    }

    /// Waits (bounded) until every robot's agent and the monitor are subscribed.
    pub fn wait_for_peers(&self) -> anyhow::Result<Flow> {
        let deadline = Instant::now() + self.timeouts.connect;
        loop {
            // A publisher hands its history (briefs, announcement) to late subscribers
            // when it updates its connections.
            self.hand_over_history()?;
            let missing: Vec<u32> =
                self.robots.by_robot().filter(|(_, r)| r.sensor_service.dynamic_config().number_of_subscribers() == 0).map(|(id, _)| id.get()).collect();
            let monitor = self.frames_service.dynamic_config().number_of_subscribers() > 0;
            if missing.is_empty() && monitor {
                return Ok(Flow::Continue);
            }
            if Instant::now() >= deadline {
                bail!(
                    "gave up after {:?} waiting for peers: agents missing for robots {missing:?}{}",
                    self.timeouts.connect,
                    if monitor { "" } else { ", monitor missing" }
                );
            }
            if !bus::node_wait(&self.node, Duration::from_millis(20)) {
                return Ok(Flow::Stop);
            }
        }
    }

    /// For a world resuming a run: takes the agents and monitor still subscribed, without
    /// waiting. Robots without an agent start absent (fallback until one joins) and frames
    /// go unrecorded until a monitor joins.
    pub fn adopt_peers(&mut self, step: u64) {
        let _ = self.node.try_cleanup_dead_nodes();
        let _ = self.hand_over_history();
        for (id, r) in self.robots.by_robot() {
            if r.sensor_service.dynamic_config().number_of_subscribers() == 0 {
                *self.absent.of_mut(id) = true;
                tracing::warn!(robot = id.get(), step, "no agent after the world restart: the robot gets the fallback until one joins");
            }
        }
        if self.frames_service.dynamic_config().number_of_subscribers() == 0 {
            self.monitor_absent = true;
            tracing::warn!(step, "no monitor after the world restart: frames go unrecorded until one joins");
        }
    }

    /// Marks robots whose agents died as absent (after iceoryx2's dead-node clean-up
    /// their sensor topic has no subscriber), so later steps do not wait for them.
    fn notice_gone(&mut self, step: u64, expect: &[Option<u64>], out: &[Option<Command>]) {
        let _ = self.node.try_cleanup_dead_nodes();
        for (id, r) in self.robots.by_robot() {
            let answered = matches!((out.of(id), expect.of(id)), (Some(c), Some(k)) if c.step == *k);
            if !self.absent.of(id) && !answered && r.sensor_service.dynamic_config().number_of_subscribers() == 0 {
                *self.absent.of_mut(id) = true;
                *self.hung.of_mut(id) = false;
                tracing::warn!(robot = id.get(), step, "agent gone: the robot is stopped until an agent rejoins");
            }
        }
    }

    /// Takes the robots that still owe this step's command after the hung bound, their
    /// agents alive, for hung: their robots stop and later steps do not wait for them
    /// until they answer again.
    fn notice_hung(&mut self, step: u64, expect: &[Option<u64>], out: &[Option<Command>]) {
        for id in RobotId::all(self.robots.len()) {
            if !self.satisfied(id.index(), false, expect, out) {
                *self.hung.of_mut(id) = true;
                tracing::warn!(
                    robot = id.get(),
                    step,
                    bound_s = self.timeouts.hung.as_secs_f64(),
                    "agent hung: alive but no answer within the bound; its robot is stopped and not waited for until it answers"
                );
            }
        }
    }

    /// Clears the absence of robots whose (restarted) agent subscribed again.
    fn notice_rejoined(&mut self, step: u64) {
        for (id, r) in self.robots.by_robot() {
            if *self.absent.of(id) && r.sensor_service.dynamic_config().number_of_subscribers() > 0 {
                *self.absent.of_mut(id) = false;
                tracing::info!(robot = id.get(), step, "agent rejoined");
            }
        }
    }

    /// Waits up to `timeout` (in slices of at most 50 ms) for a notification on
    /// `listener`, draining it. `Stop` on a termination signal.
    fn wait_on(listener: &iceoryx2::port::listener::Listener<ipc::Service>, timeout: Duration) -> anyhow::Result<Flow> {
        if bus::termination_requested() {
            return Ok(Flow::Stop);
        }
        bus::timed_wait(listener, timeout.min(Duration::from_millis(50)), |_| {})?;
        Ok(Flow::Continue)
    }
}

mod gates;
mod link;
