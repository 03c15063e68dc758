//! The bridge on the world's host. For each carried robot (its agent runs elsewhere) it
//! holds a subscriber to the robot's readings exactly while the robot's host says the
//! agent is subscribed there: the world sees the agent come, go and rejoin as it sees a
//! local one. Readings, briefs and the run's end go out on Zenoh (one [`Outbox`] a host);
//! commands come back and are published on the robot's command topic, with the world's
//! "commands ready" event. Each heartbeat is answered with this host's clock
//! ([`crate::clock`]), and what each host says of its clock is kept for the summary.

use crate::presence::{Change, Presence, Snapshot};
use crate::wire::{self, Echo, HostAlive, Keys, ToAgent, ToWorld};
use crate::{ipc_error, last_segment, subscribe, Congestion, Dropped, Inbox, Options, Outbox};
use anyhow::Context;
use enclose_bus::{self as bus, event, Names, Reach};
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::RobotId;
use iceoryx2::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How often the taps are matched to the hosts' heartbeats.
const RECONCILE: Duration = Duration::from_millis(20);
/// How often every hosted robot's brief is sent again (to a restarted bridge over there;
/// it also tells that bridge the world's host is there).
const BRIEF_AGAIN: Duration = Duration::from_millis(500);

/// What comes from the hosts of agents: a message and the last segment of its key (and
/// for a heartbeat, this host's wall clock when it came: `t1` of [`crate::clock`]).
enum Incoming {
    Command(String, Vec<u8>),
    Alive(String, Vec<u8>, u64),
}

/// Standing in for one remote agent: its subscription to the robot's readings.
struct Tap {
    sensor: iceoryx2::port::subscriber::Subscriber<ipc::Service, SensorReading, ()>,
}

/// A carried robot on this side.
struct Carried {
    robot: RobotId,
    key: String,
    tap: Option<Tap>,
    /// The robot's wake-ups, held whether or not its agent is there (a listener does not
    /// count as an agent): the run's end is heard even with every remote agent away.
    wake: Option<iceoryx2::port::listener::Listener<ipc::Service>>,
    brief: Option<iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], ()>>,
    latest_brief: Option<Vec<u8>>,
    /// Why the last attempt to stand in for the agent failed (logged when it changes).
    tap_error: Option<String>,
    /// Whether its agent was told the run has ended.
    told_end: bool,
}

pub fn run(options: &Options, session: &zenoh::Session) -> anyhow::Result<()> {
    let keys = Keys::new(&options.run);
    let presence = Arc::new(Mutex::new(Presence::new(options.robots.iter().copied())));
    let (tx, inbox) = Inbox::new();
    let _commands = subscribe(session, keys.to_world_all(), tx.clone(), |k, b| Incoming::Command(last_segment(k).to_string(), b))?;
    let _hosts = subscribe(session, keys.hosts_all(), tx, |k, b| Incoming::Alive(last_segment(k).to_string(), b, enclose_common::logging::wall_ns()))?;
    let stop = Arc::new(AtomicBool::new(false));
    let echoes = Outbox::new(session, "the hosts of agents (clock echoes)")?;
    let down = {
        let (options, presence, stop) = (options.clone(), presence.clone(), stop.clone());
        std::thread::Builder::new().name("zenoh-to-iceoryx2".into()).spawn(move || commands_in(&options, &inbox, &presence, &stop, echoes))?
    };
    let result = readings_out(options, session, &keys, &presence, &down);
    stop.store(true, Ordering::Relaxed);
    let joined = down.join().map_err(|_| anyhow::anyhow!("the command thread panicked"))?;
    // The command thread's own error, if it is why this ended.
    joined.and(result)
}

/// Readings, briefs and the run's end, iceoryx2 to Zenoh (this thread), and the taps;
/// ends with an error when the command thread ended (its error is the one reported).
fn readings_out(
    options: &Options,
    session: &zenoh::Session,
    keys: &Keys,
    presence: &Mutex<Presence>,
    down: &std::thread::JoinHandle<anyhow::Result<()>>,
) -> anyhow::Result<()> {
    let node = bus::node(&options.run, "bridge-world-out").with_context(|| format!("creating the iceoryx2 node bridge-world-out of run {}", options.run))?;
    let names = Names::new(&options.run);
    let mut links = Links { session, outboxes: HashMap::new() };
    let mut carried: Vec<Carried> = options
        .robots
        .iter()
        .map(|&robot| Carried { robot, key: keys.to_agent(robot), tap: None, wake: None, brief: None, latest_brief: None, tap_error: None, told_end: false })
        .collect();
    tracing::info!(robots = ?options.robots, "bridge on the world's host: carrying these robots' agents");
    let (mut next_reconcile, mut next_brief) = (Instant::now(), Instant::now());
    let mut run_ended = false;
    let mut p = presence.lock().expect("presence lock").snapshot();
    while !bus::termination_requested() {
        if down.is_finished() {
            anyhow::bail!("the command thread ended");
        }
        let now = Instant::now();
        if now >= next_reconcile {
            p = presence.lock().expect("presence lock").snapshot();
            reconcile(&node, &names, &p, &mut carried);
            next_reconcile = now + RECONCILE;
            let again = now >= next_brief;
            if again {
                next_brief = now + BRIEF_AGAIN;
            }
            send_briefs(&mut carried, &p, again, &mut links)?;
            if run_ended {
                tell_end(&mut carried, &p, &mut links)?;
            }
        }
        for c in &carried {
            let Some(tap) = &c.tap else { continue };
            while let Some(s) = tap.sensor.receive().with_context(|| format!("receiving on {}", names.sensor(c.robot)))? {
                links.send(&p, c, Congestion::Block, wire::encode("to agent", &ToAgent::Reading(wire::bytes_of(s.payload())))?)?;
            }
        }
        let wait = next_reconcile.saturating_duration_since(Instant::now());
        let listeners: Vec<&iceoryx2::port::listener::Listener<ipc::Service>> = carried.iter().filter_map(|c| c.wake.as_ref()).collect();
        if listeners.is_empty() {
            bus::node_wait(&node, wait);
            continue;
        }
        let mut end = false;
        bus::wait_any(&listeners, wait, |_, e| end |= e.id.as_value() == event::END)?;
        if end && !run_ended {
            // The run is over for every robot: each remote agent is told, those whose host
            // is away now too, when it is back.
            run_ended = true;
            next_reconcile = Instant::now();
        }
    }
    Ok(())
}

/// The outboxes, one a host of agents, made when first needed.
struct Links<'a> {
    session: &'a zenoh::Session,
    outboxes: HashMap<String, Outbox>,
}

impl Links<'_> {
    /// Sends `bytes` to `c`'s agent, through its host's outbox (nothing when no host heard
    /// from runs it).
    fn send(&mut self, p: &Snapshot, c: &Carried, congestion: Congestion, bytes: Vec<u8>) -> anyhow::Result<()> {
        let Some(host) = p.host_of.get(&c.robot) else { return Ok(()) };
        if !self.outboxes.contains_key(host) {
            self.outboxes.insert(host.clone(), Outbox::new(self.session, host)?);
        }
        let outbox = self.outboxes.get_mut(host).expect("just made");
        if outbox.failed() {
            anyhow::bail!("the Zenoh thread of the link to host {host} ended");
        }
        outbox.send(&c.key, congestion, bytes);
        Ok(())
    }
}

/// Matches the taps to the hosts' heartbeats: a tap for each live remote agent, none
/// for the others; subscribes to the briefs of the robots a live host runs.
fn reconcile(node: &Node<ipc::Service>, names: &Names, p: &Snapshot, carried: &mut [Carried]) {
    for c in carried.iter_mut() {
        let want = p.live.contains(&c.robot);
        if want && c.tap.is_none() {
            match open_tap(node, names, c.robot) {
                Ok(tap) => {
                    c.tap = Some(tap);
                    c.tap_error = None;
                    tracing::info!(robot = c.robot.get(), "remote agent alive: standing in for it");
                }
                Err(e) => {
                    let e = format!("{e:#}");
                    if c.tap_error.as_ref() != Some(&e) {
                        tracing::warn!(robot = c.robot.get(), "remote agent alive, but its readings cannot be subscribed to (yet: is the world up?): {e}");
                    }
                    c.tap_error = Some(e);
                }
            }
        } else if !want && c.tap.take().is_some() {
            tracing::warn!(robot = c.robot.get(), "remote agent gone (or its host lost): its subscription is dropped");
        }
        if c.wake.is_none() {
            // Until the world is up there is no wake-up service: tried again later.
            c.wake = bus::event_listener(node, &names.robot_wake(c.robot), Reach::Open).ok();
        }
        if p.host_of.contains_key(&c.robot) && c.brief.is_none() {
            // Until the world is up there is no brief to subscribe to: tried again later.
            c.brief = bus::services::bytes_subscriber(node, &names.brief(c.robot)).ok();
        }
    }
}

fn open_tap(node: &Node<ipc::Service>, names: &Names, robot: RobotId) -> anyhow::Result<Tap> {
    Ok(Tap { sensor: bus::services::reading_subscriber(node, &names.sensor(robot))? })
}

/// Sends each hosted robot's brief when it is new, and every one again when `again`.
fn send_briefs(carried: &mut [Carried], p: &Snapshot, again: bool, links: &mut Links<'_>) -> anyhow::Result<()> {
    for c in carried.iter_mut() {
        let mut new = false;
        if let Some(sub) = &c.brief {
            while let Some(s) = sub.receive().with_context(|| format!("receiving robot {}'s brief", c.robot))? {
                new |= c.latest_brief.as_deref() != Some(s.payload());
                c.latest_brief = Some(s.payload().to_vec());
            }
        }
        if let Some(b) = c.latest_brief.clone().filter(|_| new || again) {
            links.send(p, c, Congestion::Block, wire::encode("to agent", &ToAgent::Brief(b))?)?;
        }
    }
    Ok(())
}

/// Tells every hosted robot's agent not told yet that the run has ended.
fn tell_end(carried: &mut [Carried], p: &Snapshot, links: &mut Links<'_>) -> anyhow::Result<()> {
    for c in carried.iter_mut().filter(|c| !c.told_end && p.host_of.contains_key(&c.robot)) {
        links.send(p, c, Congestion::Block, wire::encode("to agent", &ToAgent::End)?)?;
        c.told_end = true;
        tracing::info!(robot = c.robot.get(), "the run ended: told the robot's agent");
    }
    Ok(())
}

/// Whether `alive` comes from a known host and names only robots it serves (any host and
/// robots, when the hosts are not known).
fn serves_its_own(options: &Options, alive: &HostAlive) -> bool {
    if options.peers.is_empty() {
        return true;
    }
    let Some(own) = options.peers.iter().find(|p| p.name == alive.host) else {
        return false;
    };
    alive.serves.iter().chain(&alive.live).all(|r| RobotId::new(*r).is_some_and(|r| own.robots.contains(&r)))
}

/// Answers heartbeat `a`, come at `t1`, with this host's clock; keeps what it says of
/// the host's clock.
fn answer(echoes: &mut Outbox, keys: &Keys, a: &HostAlive, t1: u64) -> anyhow::Result<()> {
    if echoes.failed() {
        anyhow::bail!("the Zenoh thread of the clock echoes ended");
    }
    if let Some(c) = a.clock {
        crate::heard_clock(&a.host, c);
    }
    let echo = Echo { t0: a.sent_ns, t1, t2: enclose_common::logging::wall_ns() };
    echoes.send(&keys.clock(&a.host), Congestion::Drop, wire::encode("clock echo", &echo)?);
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

/// The commands' side: its node, the command publishers (opened when first needed) and
/// what it dropped.
struct CommandsIn {
    node: Node<ipc::Service>,
    names: Names,
    carried: Vec<RobotId>,
    publishers: BTreeMap<RobotId, iceoryx2::port::publisher::Publisher<ipc::Service, Command, ()>>,
    ready: Option<iceoryx2::port::notifier::Notifier<ipc::Service>>,
    dropped: Dropped,
}

/// Commands and heartbeats, Zenoh to iceoryx2 (its own thread and node).
fn commands_in(options: &Options, inbox: &Inbox<Incoming>, presence: &Mutex<Presence>, stop: &AtomicBool, mut echoes: Outbox) -> anyhow::Result<()> {
    let node = bus::node(&options.run, "bridge-world-in").with_context(|| format!("creating the iceoryx2 node bridge-world-in of run {}", options.run))?;
    let mut me = CommandsIn {
        node,
        names: Names::new(&options.run),
        carried: options.robots.clone(),
        publishers: BTreeMap::new(),
        ready: None,
        dropped: Dropped::default(),
    };
    let keys = Keys::new(&options.run);
    let mut batch = Vec::new();
    while !stop.load(Ordering::Relaxed) && !bus::termination_requested() {
        inbox.take(RECONCILE, &mut batch);
        let mut published = false;
        let mut heard = Vec::new();
        for m in batch.drain(..) {
            match m {
                Incoming::Alive(key_host, bytes, t1) => match wire::decode::<ToWorld>("host liveness", &bytes) {
                    Ok(ToWorld::Alive(a)) if a.host == key_host && serves_its_own(options, &a) => {
                        answer(&mut echoes, &keys, &a, t1)?;
                        heard.push(a);
                    }
                    Ok(ToWorld::Alive(a)) if a.host == key_host => me
                        .dropped
                        .add("liveness_not_of_its_own_robots", format!("host {key_host:?} said it serves robots {:?}, of which {:?} live", a.serves, a.live)),
                    Ok(ToWorld::Alive(a)) => me.dropped.add("liveness_under_another_host", format!("host {:?} on the key of host {key_host:?}", a.host)),
                    Ok(_) => me.dropped.add("not_liveness_on_a_host_key", format!("host {key_host:?}")),
                    Err(e) => me.dropped.add("undecodable_liveness", format!("host {key_host:?}: {e}")),
                },
                Incoming::Command(robot, bytes) => published |= me.forward(&robot, &bytes)?,
            }
        }
        // The batch's heartbeats first, then the silences: a host heard in this batch is
        // not lost meanwhile. Here, not on the readings' thread: a host goes silent exactly
        // when its link does.
        let changes = {
            let mut p = presence.lock().expect("presence lock");
            let now = Instant::now();
            let mut c: Vec<Change> = heard.iter().flat_map(|a: &HostAlive| p.heard(a, now)).collect();
            c.extend(p.expire(now));
            c
        };
        log_changes(&changes);
        if published {
            me.notify()?;
        }
    }
    me.dropped.log();
    Ok(())
}

impl CommandsIn {
    /// Publishes a command from the key of robot `robot`; whether it did.
    fn forward(&mut self, robot: &str, bytes: &[u8]) -> anyhow::Result<bool> {
        let Some(robot) = robot.parse::<RobotId>().ok().filter(|r| self.carried.contains(r)) else {
            self.dropped.add("command_of_robot_not_carried", format!("key segment {robot:?}"));
            return Ok(false);
        };
        let command = match wire::decode::<ToWorld>("to world", bytes) {
            Ok(ToWorld::Command(b)) => wire::command(&b),
            Ok(ToWorld::Alive(_)) => {
                self.dropped.add("liveness_on_a_command_key", format!("robot {robot}"));
                return Ok(false);
            }
            Err(e) => Err(e),
        };
        let c = match command {
            Ok(c) if c.robot == robot.get() => c,
            Ok(c) => {
                self.dropped.add("command_naming_another_robot", format!("on robot {robot}'s key, naming robot {}", c.robot));
                return Ok(false);
            }
            Err(e) => {
                self.dropped.add("undecodable_command", format!("robot {robot}: {e}"));
                return Ok(false);
            }
        };
        if !self.publishers.contains_key(&robot) {
            match bus::services::command_publisher(&self.node, &self.names.commands(robot)) {
                Ok(p) => {
                    self.publishers.insert(robot, p);
                }
                Err(e) => {
                    self.dropped.add("command_before_the_world", format!("robot {robot}: {e}"));
                    return Ok(false);
                }
            }
        }
        self.publishers[&robot].send_copy(c).map_err(ipc_error).with_context(|| format!("publishing on {}", self.names.commands(robot)))?;
        Ok(true)
    }

    /// Wakes the world: commands are out.
    fn notify(&mut self) -> anyhow::Result<()> {
        if self.ready.is_none() {
            match bus::event_notifier(&self.node, &self.names.commands_ready(), Reach::Open) {
                Ok(n) => self.ready = Some(n),
                Err(e) => self.dropped.add("notification_before_the_world", e),
            }
        }
        if let Some(r) = &self.ready {
            r.notify_with_custom_event_id(EventId::new(event::DATA))
                .map_err(ipc_error)
                .with_context(|| format!("notifying {}", self.names.commands_ready()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::secure::Peer;

    #[test]
    fn a_heartbeat_may_name_only_its_own_host_s_robots() {
        let peers = vec![Peer { name: "b".into(), robots: vec![RobotId::nth(3), RobotId::nth(4)] }, Peer { name: "c".into(), robots: vec![RobotId::nth(5)] }];
        let options = Options {
            run: "r".into(),
            side: crate::Side::World,
            robots: vec![RobotId::nth(3), RobotId::nth(4), RobotId::nth(5)],
            world_silence: std::time::Duration::from_secs(1),
            peers,
        };
        let alive = |host: &str, serves: Vec<u32>, live: Vec<u32>| HostAlive { host: host.into(), serves, live, sent_ns: 1, clock: None };
        assert!(serves_its_own(&options, &alive("b", vec![3, 4], vec![4])));
        assert!(!serves_its_own(&options, &alive("b", vec![3, 4, 5], vec![])), "robot 5 is c's");
        assert!(!serves_its_own(&options, &alive("b", vec![3], vec![5])), "nor may b say 5 is alive");
        assert!(!serves_its_own(&options, &alive("d", vec![3], vec![])), "an unknown host serves nothing");
        assert!(!serves_its_own(&options, &alive("d", vec![], vec![])), "not even an empty list");
        let unknown = Options { peers: Vec::new(), ..options };
        assert!(serves_its_own(&unknown, &alive("d", vec![3, 4, 5], vec![5])), "without --peer the hosts are not known");
    }
}
