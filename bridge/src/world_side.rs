//! The bridge on the world's host. For each carried robot (its agent runs elsewhere) it
//! holds a subscriber to the robot's readings exactly while the robot's host says the
//! agent is subscribed there: the world sees the agent come, go and rejoin as it sees a
//! local one. Readings, briefs and the run's end go out on Zenoh; commands come back and
//! are published on the robot's command topic, with the world's "commands ready" event.

use crate::presence::{Change, Presence};
use crate::wire::{self, HostAlive, Keys, ToAgent, ToWorld};
use crate::{Congestion, Dropped, Inbox, Options, Outbox};
use anyhow::Context;
use enclose_bus::{self as bus, event, Names, Reach};
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use iceoryx2::prelude::*;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How often the taps are matched to the hosts' heartbeats.
const RECONCILE: Duration = Duration::from_millis(20);
/// How often every hosted robot's brief is sent again (to a restarted bridge over there).
const BRIEF_AGAIN: Duration = Duration::from_millis(500);

/// What comes from the hosts of agents.
enum Incoming {
    Command(usize, Vec<u8>),
    Alive(HostAlive),
}

/// Standing in for one remote agent: its subscription to the robot's readings.
struct Tap {
    sensor: iceoryx2::port::subscriber::Subscriber<ipc::Service, SensorReading, ()>,
    wake: iceoryx2::port::listener::Listener<ipc::Service>,
}

/// A carried robot on this side.
struct Carried {
    robot: usize,
    tap: Option<Tap>,
    brief: Option<iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], ()>>,
    latest_brief: Option<Vec<u8>>,
    /// Why the last attempt to stand in for the agent failed (logged when it changes).
    tap_error: Option<String>,
}

pub fn run(options: &Options, session: &zenoh::Session) -> anyhow::Result<()> {
    use zenoh::Wait;
    let keys = Keys::new(&options.run);
    let presence = Arc::new(Mutex::new(Presence::new(options.robots.iter().copied())));
    let (tx, inbox) = Inbox::new();
    let commands_tx = tx.clone();
    let _commands = session
        .declare_subscriber(keys.to_world_all())
        .callback(move |s| {
            let robot = s.key_expr().as_str().rsplit('/').next().and_then(|r| r.parse().ok()).unwrap_or(0);
            let _ = commands_tx.send(Incoming::Command(robot, s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let alive_tx = tx;
    let _hosts = session
        .declare_subscriber(keys.hosts_all())
        .callback(move |s| {
            match wire::decode::<ToWorld>("host liveness", &s.payload().to_bytes()) {
                Ok(ToWorld::Alive(a)) => {
                    let _ = alive_tx.send(Incoming::Alive(a));
                }
                Ok(_) | Err(_) => tracing::debug!(key = %s.key_expr(), "not a liveness message"),
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let down = {
        let (options, presence, stop) = (options.clone(), presence.clone(), stop.clone());
        std::thread::Builder::new().name("zenoh-to-iceoryx2".into()).spawn(move || commands_in(&options, &inbox, &presence, &stop))?
    };
    let result = readings_out(options, session, &keys, &presence);
    stop.store(true, Ordering::Relaxed);
    let joined = down.join().map_err(|_| anyhow::anyhow!("the command thread panicked"))?;
    result.and(joined)
}

/// Readings, briefs and the run's end, iceoryx2 to Zenoh (this thread), and the taps.
fn readings_out(options: &Options, session: &zenoh::Session, keys: &Keys, presence: &Mutex<Presence>) -> anyhow::Result<()> {
    let node = bus::node(&options.run, "bridge-world-out").context("creating the iceoryx2 node")?;
    let names = Names::new(&options.run);
    // Publisher i of the outbox is carried robot i's.
    let outbox = Outbox::new(options.robots.iter().map(|&r| crate::publisher(session, keys.to_agent(r), Congestion::Block)).collect::<anyhow::Result<_>>()?)?;
    let mut carried: Vec<Carried> = options.robots.iter().map(|&robot| Carried { robot, tap: None, brief: None, latest_brief: None, tap_error: None }).collect();
    tracing::info!(robots = ?options.robots, "bridge on the world's host: carrying these robots' agents");
    let mut next_reconcile = Instant::now();
    let mut next_brief = Instant::now();
    let mut ended: Vec<usize> = Vec::new();
    while !bus::termination_requested() {
        let now = Instant::now();
        if now >= next_reconcile {
            reconcile(&node, &names, presence, &mut carried);
            next_reconcile = now + RECONCILE;
            let again = now >= next_brief;
            if again {
                next_brief = now + BRIEF_AGAIN;
            }
            send_briefs(&mut carried, presence, again, &outbox)?;
        }
        for (i, c) in carried.iter().enumerate() {
            let Some(tap) = &c.tap else { continue };
            while let Some(s) = tap.sensor.receive().with_context(|| format!("receiving robot {}'s readings", c.robot))? {
                outbox.send(i, wire::encode("to agent", &ToAgent::Reading(wire::bytes_of(s.payload())))?);
            }
        }
        for i in ended.drain(..) {
            outbox.send(i, wire::encode("to agent", &ToAgent::End)?);
            tracing::info!(robot = carried[i].robot, "the run ended: told the robot's agent");
        }
        let taps: Vec<(usize, &iceoryx2::port::listener::Listener<ipc::Service>)> =
            carried.iter().enumerate().filter_map(|(i, c)| c.tap.as_ref().map(|t| (i, &t.wake))).collect();
        let wait = next_reconcile.saturating_duration_since(Instant::now());
        if taps.is_empty() {
            bus::node_wait(&node, wait);
            continue;
        }
        let listeners: Vec<_> = taps.iter().map(|(_, l)| *l).collect();
        let mut end_of = Vec::new();
        bus::wait_any(&listeners, wait, |k, e| {
            if e.id.as_value() == event::END {
                end_of.push(taps[k].0);
            }
        })?;
        ended.extend(end_of);
    }
    Ok(())
}

/// Matches the taps to the hosts' heartbeats: a tap for each live remote agent, none
/// for the others; subscribes to the briefs of the robots a live host runs.
fn reconcile(node: &Node<ipc::Service>, names: &Names, presence: &Mutex<Presence>, carried: &mut [Carried]) {
    let (live, hosted) = {
        let p = presence.lock().expect("presence lock");
        (p.live(), p.hosted())
    };
    for c in carried.iter_mut() {
        let want = live.contains(&c.robot);
        if want && c.tap.is_none() {
            match open_tap(node, names, c.robot) {
                Ok(tap) => {
                    c.tap = Some(tap);
                    c.tap_error = None;
                    tracing::info!(robot = c.robot, "remote agent alive: standing in for it");
                }
                Err(e) => {
                    let e = format!("{e:#}");
                    if c.tap_error.as_ref() != Some(&e) {
                        tracing::warn!(robot = c.robot, "remote agent alive, but its readings cannot be subscribed to (yet: is the world up?): {e}");
                    }
                    c.tap_error = Some(e);
                }
            }
        } else if !want && c.tap.take().is_some() {
            tracing::warn!(robot = c.robot, "remote agent gone (or its host lost): its subscription is dropped");
        }
        if hosted.contains(&c.robot) && c.brief.is_none() {
            c.brief = node
                .service_builder(&names.brief(c.robot))
                .publish_subscribe::<[u8]>()
                .open()
                .ok()
                .and_then(|s| s.subscriber_builder().create().ok());
        }
    }
}

fn open_tap(node: &Node<ipc::Service>, names: &Names, robot: usize) -> anyhow::Result<Tap> {
    let service = node.service_builder(&names.sensor(robot)).publish_subscribe::<SensorReading>().open().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let sensor = service.subscriber_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let wake = bus::event_listener(node, &names.robot_wake(robot), Reach::Open)?;
    Ok(Tap { sensor, wake })
}

/// Sends each hosted robot's brief when it is new, and every one again when `again`.
fn send_briefs(carried: &mut [Carried], presence: &Mutex<Presence>, again: bool, outbox: &Outbox) -> anyhow::Result<()> {
    let hosted = presence.lock().expect("presence lock").hosted();
    for (i, c) in carried.iter_mut().enumerate() {
        let mut new = false;
        if let Some(sub) = &c.brief {
            while let Some(s) = sub.receive().with_context(|| format!("receiving robot {}'s brief", c.robot))? {
                new |= c.latest_brief.as_deref() != Some(s.payload());
                c.latest_brief = Some(s.payload().to_vec());
            }
        }
        if let Some(b) = &c.latest_brief {
            if hosted.contains(&c.robot) && (new || again) {
                outbox.send(i, wire::encode("to agent", &ToAgent::Brief(b.clone()))?);
            }
        }
    }
    Ok(())
}

fn log_changes(changes: &[Change]) {
    for c in changes {
        match c {
            Change::HostUp { host } => tracing::info!(host, "host of agents heard"),
            Change::HostLost { host, robots } => tracing::warn!(host, ?robots, "host of agents lost (silent): its agents count as gone"),
            Change::Foreign { host, robots } => tracing::warn!(host, ?robots, "a host runs agents of robots this bridge does not carry: ignored"),
        }
    }
}

/// Commands and heartbeats, Zenoh to iceoryx2 (its own thread and node).
fn commands_in(options: &Options, inbox: &Inbox<Incoming>, presence: &Mutex<Presence>, stop: &AtomicBool) -> anyhow::Result<()> {
    let node = bus::node(&options.run, "bridge-world-in").context("creating the iceoryx2 node")?;
    let names = Names::new(&options.run);
    let mut publishers: BTreeMap<usize, iceoryx2::port::publisher::Publisher<ipc::Service, Command, ()>> = BTreeMap::new();
    let mut ready: Option<iceoryx2::port::notifier::Notifier<ipc::Service>> = None;
    let mut dropped = Dropped::default();
    let mut batch = Vec::new();
    while !stop.load(Ordering::Relaxed) && !bus::termination_requested() {
        inbox.take(RECONCILE, &mut batch);
        // Here, not on the readings' thread: a host goes silent exactly when the link does.
        log_changes(&presence.lock().expect("presence lock").expire(Instant::now()));
        let mut published = false;
        for m in batch.drain(..) {
            match m {
                Incoming::Alive(a) => {
                    let changes = presence.lock().expect("presence lock").heard(&a, Instant::now());
                    log_changes(&changes);
                }
                Incoming::Command(robot, bytes) => {
                    if !options.robots.contains(&robot) {
                        dropped.add("command_of_robot_not_carried", format!("robot {robot}"));
                        continue;
                    }
                    let command = match wire::decode::<ToWorld>("to world", &bytes) {
                        Ok(ToWorld::Command(b)) => wire::command(&b),
                        Ok(ToWorld::Alive(_)) => {
                            dropped.add("liveness_on_a_command_key", format!("robot {robot}"));
                            continue;
                        }
                        Err(e) => Err(e),
                    };
                    let c = match command {
                        Ok(c) if c.robot as usize == robot => c,
                        Ok(c) => {
                            dropped.add("command_naming_another_robot", format!("on robot {robot}'s key, naming robot {}", c.robot));
                            continue;
                        }
                        Err(e) => {
                            dropped.add("undecodable_command", e);
                            continue;
                        }
                    };
                    if !publishers.contains_key(&robot) {
                        match open_commands(&node, &names, robot) {
                            Ok(p) => {
                                publishers.insert(robot, p);
                            }
                            Err(e) => {
                                dropped.add("command_before_the_world", format!("robot {robot}: {e:#}"));
                                continue;
                            }
                        }
                    }
                    publishers[&robot].send_copy(c).with_context(|| format!("publishing robot {robot}'s command"))?;
                    published = true;
                }
            }
        }
        if published {
            if ready.is_none() {
                ready = bus::event_notifier(&node, &names.commands_ready(), Reach::Open).ok();
            }
            if let Some(r) = &ready {
                r.notify_with_custom_event_id(EventId::new(event::DATA)).context("notifying the world")?;
            }
        }
    }
    dropped.log();
    Ok(())
}

fn open_commands(node: &Node<ipc::Service>, names: &Names, robot: usize) -> anyhow::Result<iceoryx2::port::publisher::Publisher<ipc::Service, Command, ()>> {
    let service = node.service_builder(&names.commands(robot)).publish_subscribe::<Command>().open().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    service.publisher_builder().create().map_err(|e| anyhow::anyhow!("{e:?}"))
}
