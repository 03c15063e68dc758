//! The bridge on a host of agents. It creates the carried robots' services as the world
//! does on its host (so an agent here joins as it would there), publishes the readings
//! and briefs that come over Zenoh and the run's end, and sends back the agents'
//! commands and, every [`HEARTBEAT`], which agents are subscribed to their readings.

use crate::presence::HEARTBEAT;
use crate::wire::{self, HostAlive, Keys, ToAgent, ToWorld};
use crate::{Congestion, Dropped, Inbox, Options, Outbox};
use anyhow::Context;
use enclose_bus::{self as bus, event, services, Names, Reach};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often the briefs (history) are handed to agents that subscribed since.
const HAND_OVER: Duration = Duration::from_millis(100);

pub fn run(options: &Options, host: &str, session: &zenoh::Session) -> anyhow::Result<()> {
    use zenoh::Wait;
    let keys = Keys::new(&options.run);
    let names = Names::new(&options.run);
    let node = bus::node(&options.run, &format!("bridge-{host}-out")).context("creating the iceoryx2 node")?;
    // Every service an agent opens exists before the first brief is published here, as
    // on the world's host: readings and wake-ups (the other thread publishes on them).
    let mut sensors = Vec::new();
    let mut commands = Vec::new();
    for &robot in &options.robots {
        sensors.push(services::sensor(&node, &names.sensor(robot))?);
        commands.push(services::command_subscriber(&node, &names.commands(robot))?);
        let _ = bus::event_notifier(&node, &names.robot_wake(robot), Reach::OpenOrCreate)?;
    }
    let ready = bus::event_listener(&node, &names.commands_ready(), Reach::OpenOrCreate)?;
    let (tx, inbox) = Inbox::new();
    let mut subscribers = Vec::new();
    for &robot in &options.robots {
        let tx = tx.clone();
        let s = session
            .declare_subscriber(keys.to_agent(robot))
            .callback(move |s| {
                let _ = tx.send((robot, s.payload().to_bytes().into_owned()));
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        subscribers.push(s);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let down = {
        let (options, stop, host) = (options.clone(), stop.clone(), host.to_string());
        std::thread::Builder::new().name("zenoh-to-iceoryx2".into()).spawn(move || readings_in(&options, &host, &inbox, &stop))?
    };
    // Publisher i of the outbox is robot i's; the heartbeat is last.
    let mut publishers: Vec<_> = options.robots.iter().map(|&r| crate::publisher(session, keys.to_world(r), Congestion::Block)).collect::<anyhow::Result<_>>()?;
    publishers.push(crate::publisher(session, keys.host(host), Congestion::Drop)?);
    let beat = options.robots.len();
    let outbox = Outbox::new(publishers)?;
    tracing::info!(host, robots = ?options.robots, "bridge on a host of agents: standing in for the world");
    let mut alive = HostAlive { host: host.to_string(), serves: options.robots.iter().map(|&r| r as u32).collect(), live: Vec::new(), seq: 0 };
    let mut next_beat = Instant::now();
    let mut result = Ok(());
    while !bus::termination_requested() {
        let now = Instant::now();
        if now >= next_beat {
            // A killed agent's subscription goes with iceoryx2's dead-node clean-up.
            let _ = node.try_cleanup_dead_nodes();
            let live: Vec<u32> = options.robots.iter().zip(&sensors).filter(|(_, s)| s.dynamic_config().number_of_subscribers() > 0).map(|(&r, _)| r as u32).collect();
            if live != alive.live {
                tracing::info!(?live, "agents subscribed here");
            }
            alive.live = live;
            outbox.send(beat, wire::encode("host liveness", &ToWorld::Alive(alive.clone()))?);
            alive.seq += 1;
            next_beat = now + HEARTBEAT;
        }
        if let Err(e) = bus::timed_wait(&ready, next_beat.saturating_duration_since(Instant::now()), |_| {}) {
            result = Err(anyhow::anyhow!("waiting on {}: {e:?}", names.commands_ready()));
            break;
        }
        for (i, sub) in commands.iter().enumerate() {
            while let Some(s) = sub.receive().context("receiving a command")? {
                outbox.send(i, wire::encode("to world", &ToWorld::Command(wire::bytes_of(s.payload())))?);
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    let joined = down.join().map_err(|_| anyhow::anyhow!("the readings thread panicked"))?;
    drop(subscribers);
    drop((sensors, commands, ready, node));
    // No launcher cleans up on a host of agents: the last process of the run here does.
    if bus::remove_leftovers_if_last(&options.run) {
        tracing::info!("no process of the run left on this host: its iceoryx2 files removed");
    }
    result.and(joined)
}

/// One carried robot's ports on the readings' side.
struct RobotOut {
    robot: usize,
    sensor: iceoryx2::port::publisher::Publisher<ipc::Service, enclose_common::msg::world_to_agent::SensorReading, ()>,
    wake: iceoryx2::port::notifier::Notifier<ipc::Service>,
    brief: services::BytesPublisher,
    last_brief: Option<Vec<u8>>,
}

/// Readings, briefs and the run's end, Zenoh to iceoryx2 (its own thread and node).
fn readings_in(options: &Options, host: &str, inbox: &Inbox<(usize, Vec<u8>)>, stop: &AtomicBool) -> anyhow::Result<()> {
    let node = bus::node(&options.run, &format!("bridge-{host}-in")).context("creating the iceoryx2 node")?;
    let names = Names::new(&options.run);
    let mut robots = Vec::new();
    for &robot in &options.robots {
        let sensor = services::sensor(&node, &names.sensor(robot))?.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let wake = bus::event_notifier(&node, &names.robot_wake(robot), Reach::OpenOrCreate)?;
        let brief = services::bytes_publisher(&node, &names.brief(robot), 4096)?;
        robots.push(RobotOut { robot, sensor, wake, brief, last_brief: None });
    }
    let mut dropped = Dropped::default();
    let mut ended = BTreeSet::new();
    let mut batch = Vec::new();
    let mut next_hand_over = Instant::now();
    while !stop.load(Ordering::Relaxed) && !bus::termination_requested() {
        inbox.take(Duration::from_millis(20), &mut batch);
        for (robot, bytes) in batch.drain(..) {
            let Some(r) = robots.iter_mut().find(|r| r.robot == robot) else { continue };
            match wire::decode::<ToAgent>("to agent", &bytes) {
                Ok(ToAgent::Reading(b)) => match wire::reading(&b) {
                    Ok(reading) => {
                        r.sensor.send_copy(reading).with_context(|| format!("publishing robot {robot}'s reading"))?;
                        r.wake.notify_with_custom_event_id(EventId::new(event::DATA)).context("waking an agent")?;
                    }
                    Err(e) => dropped.add("undecodable_reading", e),
                },
                Ok(ToAgent::Brief(b)) => {
                    if r.last_brief.as_deref() != Some(&b[..]) {
                        services::publish_bytes(&r.brief, &b)?;
                        tracing::info!(robot, "brief published");
                        r.last_brief = Some(b);
                    }
                }
                Ok(ToAgent::End) => {
                    r.wake.notify_with_custom_event_id(EventId::new(event::END)).context("ending an agent")?;
                    if ended.insert(robot) {
                        tracing::info!(robot, "the run ended: told the agent");
                    }
                }
                Err(e) => dropped.add("undecodable_message", e),
            }
        }
        if Instant::now() >= next_hand_over {
            for r in &robots {
                r.brief.update_connections().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            }
            next_hand_over = Instant::now() + HAND_OVER;
        }
    }
    dropped.log();
    Ok(())
}
