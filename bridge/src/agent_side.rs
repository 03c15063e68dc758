//! The bridge on a host of agents. It creates the carried robots' services as the world
//! does on its host (so an agent here joins as it would there), publishes the readings
//! and briefs that come over Zenoh and the run's end, and sends back the agents'
//! commands and, every [`HEARTBEAT`], which agents are subscribed to their readings.
//! The heartbeats' answers measure this host's clock against the world's host's
//! ([`crate::clock`]): readings' stamps cross onto this host's clock, and commands'
//! onto the world's.

use crate::clock::{self, ClockSync, Exchange};
use crate::presence::HEARTBEAT;
use crate::wire::{self, Echo, HostAlive, Keys, ToAgent, ToWorld};
use crate::{ipc_error, subscribe, Congestion, Dropped, Inbox, Options, Outbox};
use anyhow::{bail, Context};
use enclose_bus::{self as bus, event, services, Names, Reach};
use enclose_common::logging::wall_ns;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::RobotId;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How often the briefs (history) are handed to agents that subscribed since.
const HAND_OVER: Duration = Duration::from_millis(100);

/// How long after the run's end for every robot with no agent left the bridge stays.
const AFTER_THE_END: Duration = Duration::from_secs(2);

/// What the readings' thread tells the main one.
struct Shared {
    stop: AtomicBool,
    /// Carried robots whose agents were told the run has ended.
    ended: AtomicUsize,
    /// When the world's host was last heard (anything from it).
    last_heard: Mutex<Instant>,
    /// This host's clock minus the world's host's, ns ([`UNKNOWN`] before the first
    /// answer to a heartbeat).
    offset_ns: AtomicI64,
}

/// [`Shared::offset_ns`] before it is known.
const UNKNOWN: i64 = i64::MIN;

impl Shared {
    fn offset(&self) -> Option<i64> {
        Some(self.offset_ns.load(Ordering::Relaxed)).filter(|&o| o != UNKNOWN)
    }
}

/// The main thread's ports: the carried robots' command topics, the "commands ready"
/// event, and their sensor services (to count the agents subscribed).
struct Ports {
    sensors: Vec<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, SensorReading, ()>>,
    commands: Vec<iceoryx2::port::subscriber::Subscriber<ipc::Service, enclose_common::msg::agent_to_world::Command, ()>>,
    ready: iceoryx2::port::listener::Listener<ipc::Service>,
}

pub fn run(options: &Options, host: &str, session: &zenoh::Session) -> anyhow::Result<()> {
    let keys = Keys::new(&options.run);
    let names = Names::new(&options.run);
    let node_name = format!("bridge-{host}-out");
    let node = bus::node(&options.run, &node_name).with_context(|| format!("creating the iceoryx2 node {node_name} of run {}", options.run))?;
    let ports = make_ports(&node, &names, options)?;
    let (tx, inbox) = Inbox::new();
    let mut subscribers = Vec::new();
    for &robot in &options.robots {
        subscribers.push(subscribe(session, keys.to_agent(robot), tx.clone(), move |_, b| (robot, b))?);
    }
    // The answers to the heartbeats, stamped as they come (t3).
    let (echo_tx, echoes) = std::sync::mpsc::channel();
    let _echo_subscriber = subscribe(session, keys.clock(host), echo_tx, |_, b| (wall_ns(), b))?;
    let shared = Arc::new(Shared {
        stop: AtomicBool::new(false),
        ended: AtomicUsize::new(0),
        last_heard: Mutex::new(Instant::now()),
        offset_ns: AtomicI64::new(UNKNOWN),
    });
    let down = {
        let (options, shared, host) = (options.clone(), shared.clone(), host.to_string());
        std::thread::Builder::new().name("zenoh-to-iceoryx2".into()).spawn(move || readings_in(&options, &host, &inbox, &shared))?
    };
    tracing::info!(host, robots = ?options.robots, "bridge on a host of agents: standing in for the world");
    let here = Here { options, host, keys: &keys, node: &node, ports: &ports, shared: &shared, session, echoes: &echoes };
    let result = serve(&here, &down);
    shared.stop.store(true, Ordering::Relaxed);
    let joined = down.join().map_err(|_| anyhow::anyhow!("the readings thread panicked"))?;
    drop(subscribers);
    drop((ports, node));
    // No launcher cleans up on a host of agents: the last process of the run here does.
    bus::clean_up_if_last(&options.run);
    joined.and(result)
}

/// Creates the carried robots' command topics and sensor services and the "commands
/// ready" event, after checking that nothing else publishes their readings in this IPC
/// domain (a world, or a second bridge for this host).
fn make_ports(node: &Node<ipc::Service>, names: &Names, options: &Options) -> anyhow::Result<Ports> {
    let _ = node.try_cleanup_dead_nodes();
    let mut sensors = Vec::new();
    let mut commands = Vec::new();
    for &robot in &options.robots {
        let sensor = services::sensor(node, &names.sensor(robot))?;
        if sensor.dynamic_config().number_of_publishers() > 0 {
            bail!(
                "robot {robot}'s readings ({}) already have a publisher in this IPC domain: a world, or another bridge for this host. A host of agents on the world's machine needs an IPC domain of its own ({}, or ipc_domain in the hosts file)",
                names.sensor(robot),
                bus::IPC_DOMAIN_VAR
            );
        }
        sensors.push(sensor);
        commands.push(services::command_subscriber(node, &names.commands(robot))?);
    }
    let ready = bus::event_listener(node, &names.commands_ready(), Reach::OpenOrCreate)?;
    Ok(Ports { sensors, commands, ready })
}

/// What the main thread serves with.
struct Here<'a> {
    options: &'a Options,
    host: &'a str,
    keys: &'a Keys,
    node: &'a Node<ipc::Service>,
    ports: &'a Ports,
    shared: &'a Shared,
    session: &'a zenoh::Session,
    /// The answers to the heartbeats and when each came (this host's clock).
    echoes: &'a std::sync::mpsc::Receiver<(u64, Vec<u8>)>,
}

/// Forwards the agents' commands and says which are subscribed, until a signal, the end
/// of the run (every robot told, no agent left for [`AFTER_THE_END`]), a silent world's
/// host, or the readings' thread ending.
fn serve(here: &Here<'_>, down: &std::thread::JoinHandle<anyhow::Result<()>>) -> anyhow::Result<()> {
    let Here { options, host, keys, node, ports, shared, session, echoes } = *here;
    let names = Names::new(&options.run);
    let mut outbox = Outbox::new(session, "the world's host")?;
    let command_keys: Vec<String> = options.robots.iter().map(|&r| keys.to_world(r)).collect();
    let beat_key = keys.host(host);
    let mut alive = HostAlive { host: host.to_string(), serves: options.robots.iter().map(|&r| r.get()).collect(), live: Vec::new(), sent_ns: 0, clock: None };
    let mut sync = ClockSync::new();
    let mut dropped = Dropped::default();
    let mut next_beat = Instant::now();
    let mut idle_since: Option<Instant> = None;
    while !bus::termination_requested() {
        if down.is_finished() || outbox.failed() {
            bail!("a thread of the bridge ended");
        }
        let now = Instant::now();
        if now >= next_beat {
            // A killed agent's subscription goes with iceoryx2's dead-node clean-up.
            let _ = node.try_cleanup_dead_nodes();
            let live: Vec<u32> =
                options.robots.iter().zip(&ports.sensors).filter(|(_, s)| s.dynamic_config().number_of_subscribers() > 0).map(|(&r, _)| r.get()).collect();
            if live != alive.live {
                tracing::info!(?live, "agents subscribed here");
            }
            alive.live = live;
            (alive.sent_ns, alive.clock) = (wall_ns(), sync.report());
            sync.sent(alive.sent_ns);
            outbox.send(&beat_key, Congestion::Drop, wire::encode("host liveness", &ToWorld::Alive(alive.clone()))?);
            next_beat = now + HEARTBEAT;
            let silent = shared.last_heard.lock().expect("last heard").elapsed();
            if silent > options.world_silence {
                bail!("nothing from the world's host for {silent:.0?}: is its bridge running? (--world-timeout)");
            }
            let all_ended = shared.ended.load(Ordering::Relaxed) == options.robots.len();
            idle_since = if all_ended && alive.live.is_empty() { idle_since.or(Some(now)) } else { None };
            if idle_since.is_some_and(|t| t.elapsed() >= AFTER_THE_END) {
                tracing::info!("the run has ended and its agents here are gone");
                dropped.log();
                return Ok(());
            }
        }
        for (t3, bytes) in echoes.try_iter() {
            take_echo(&mut sync, t3, &bytes, shared, &mut dropped);
        }
        bus::timed_wait(&ports.ready, next_beat.saturating_duration_since(Instant::now()), |_| {})
            .map_err(ipc_error)
            .with_context(|| format!("waiting on {}", names.commands_ready()))?;
        for (i, sub) in ports.commands.iter().enumerate() {
            while let Some(s) = sub.receive().map_err(ipc_error).with_context(|| format!("receiving on {}", names.commands(options.robots[i])))? {
                let mut command = *s.payload();
                command.sent_ns = clock::to_world(command.sent_ns, shared.offset());
                outbox.send(&command_keys[i], Congestion::Block, wire::encode("to world", &ToWorld::Command(wire::bytes_of(&command)))?);
            }
        }
    }
    dropped.log();
    Ok(())
}

/// One answer to a heartbeat, come at `t3`: a sample of the clock, and the estimate in
/// use from then on.
fn take_echo(sync: &mut ClockSync, t3: u64, bytes: &[u8], shared: &Shared, dropped: &mut Dropped) {
    let echo = match wire::decode::<Echo>("clock echo", bytes) {
        Ok(e) => e,
        Err(e) => return dropped.add("undecodable_clock_echo", e),
    };
    let exchange = Exchange { t0: echo.t0, t1: echo.t1, t2: echo.t2, t3 };
    if let Err(kind) = sync.answered(&exchange) {
        return dropped.add(kind, format!("{exchange:?}"));
    }
    let Some(best) = sync.estimate() else { return };
    let before = shared.offset();
    shared.offset_ns.store(best.offset_ns, Ordering::Relaxed);
    if before.is_none() {
        tracing::info!(
            offset_ns = best.offset_ns,
            round_trip_ns = best.round_trip_ns,
            "this host's clock against the world's host's: stamps cross onto each side's clock from now on"
        );
    }
}

/// One carried robot's ports on the readings' side.
struct RobotOut {
    robot: RobotId,
    sensor: iceoryx2::port::publisher::Publisher<ipc::Service, SensorReading, ()>,
    wake: iceoryx2::port::notifier::Notifier<ipc::Service>,
    brief: services::BytesPublisher,
    last_brief: Option<Vec<u8>>,
    told_end: bool,
}

/// Readings, briefs and the run's end, Zenoh to iceoryx2 (its own thread and node).
fn readings_in(options: &Options, host: &str, inbox: &Inbox<(RobotId, Vec<u8>)>, shared: &Shared) -> anyhow::Result<()> {
    let node_name = format!("bridge-{host}-in");
    let node = bus::node(&options.run, &node_name).with_context(|| format!("creating the iceoryx2 node {node_name} of run {}", options.run))?;
    let names = Names::new(&options.run);
    let mut robots = Vec::new();
    for &robot in &options.robots {
        let sensor = services::sensor(&node, &names.sensor(robot))?
            .publisher_builder()
            .create()
            .map_err(ipc_error)
            .with_context(|| format!("publishing on {}", names.sensor(robot)))?;
        let wake = bus::event_notifier(&node, &names.robot_wake(robot), Reach::OpenOrCreate)?;
        let brief = services::bytes_publisher(&node, &names.brief(robot), 4096)?;
        robots.push(RobotOut { robot, sensor, wake, brief, last_brief: None, told_end: false });
    }
    let mut dropped = Dropped::default();
    let mut batch = Vec::new();
    let mut next_hand_over = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) && !bus::termination_requested() {
        inbox.take(Duration::from_millis(20), &mut batch);
        if !batch.is_empty() {
            *shared.last_heard.lock().expect("last heard") = Instant::now();
        }
        for (robot, bytes) in batch.drain(..) {
            let Some(r) = robots.iter_mut().find(|r| r.robot == robot) else { continue };
            match wire::decode::<ToAgent>("to agent", &bytes) {
                Ok(message) => deliver(r, message, &names, &mut dropped, shared)?,
                Err(e) => dropped.add("undecodable_message", format!("robot {robot}: {e}")),
            }
        }
        if Instant::now() >= next_hand_over {
            for r in &robots {
                r.brief.update_connections().map_err(ipc_error).with_context(|| format!("handing over {}", names.brief(r.robot)))?;
            }
            next_hand_over = Instant::now() + HAND_OVER;
        }
    }
    dropped.log();
    Ok(())
}

/// Publishes one message from the world's host to robot `r`'s agent.
fn deliver(r: &mut RobotOut, message: ToAgent, names: &Names, dropped: &mut Dropped, shared: &Shared) -> anyhow::Result<()> {
    let robot = r.robot;
    match message {
        ToAgent::Reading(b) => match wire::reading(&b) {
            Ok(mut reading) if reading.robot == robot.get() => {
                reading.published_ns = clock::to_host(reading.published_ns, shared.offset());
                r.sensor.send_copy(reading).map_err(ipc_error).with_context(|| format!("publishing on {}", names.sensor(robot)))?;
                r.wake
                    .notify_with_custom_event_id(EventId::new(event::DATA))
                    .map_err(ipc_error)
                    .with_context(|| format!("notifying {}", names.robot_wake(robot)))?;
            }
            Ok(reading) => dropped.add("reading_naming_another_robot", format!("on robot {robot}'s key, naming robot {}", reading.robot)),
            Err(e) => dropped.add("undecodable_reading", format!("robot {robot}: {e}")),
        },
        ToAgent::Brief(b) => {
            if r.last_brief.as_deref() != Some(&b[..]) {
                services::publish_bytes(&r.brief, &names.brief(robot), &b)?;
                tracing::info!(robot = robot.get(), "brief published");
                r.last_brief = Some(b);
            }
        }
        ToAgent::End => {
            r.wake
                .notify_with_custom_event_id(EventId::new(event::END))
                .map_err(ipc_error)
                .with_context(|| format!("notifying {}", names.robot_wake(robot)))?;
            if !r.told_end {
                r.told_end = true;
                shared.ended.fetch_add(1, Ordering::Relaxed);
                tracing::info!(robot = robot.get(), "the run ended: told the agent");
            }
        }
    }
    Ok(())
}
