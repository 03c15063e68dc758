//! Names and configuration shared by every process of a run over iceoryx2.
//!
//! Every process of a run uses the same [`run_config`]: its file prefix isolates the run
//! (two runs with different names never see each other's services, files or shared
//! memory) and its limits are sized for [`MAX_IPC_ROBOTS`] robots plus restarts. Service
//! names all start with `enclose/<run>/`.

use iceoryx2::prelude::*;
use crate::msg::world_to_agent::RunAnnouncement;

/// Event ids on a robot's wake-up service and on the monitor's.
pub mod event {
    /// A new sensor reading (or frame batch) is waiting.
    pub const DATA: usize = 0;
    /// The run has ended: exit cleanly.
    pub const END: usize = 1;
}

/// Most robots a distributed run supports: the iceoryx2 limits below are sized for it
/// (and a robot's number is its event id on the commands-ready service, at most 255).
/// Larger scenarios (up to [`crate::scenario::MAX_ROBOTS`]) run in-process.
pub const MAX_IPC_ROBOTS: usize = 64;

static TERMINATION: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Installs iceoryx2's SIGINT/SIGTERM handler (it restarts interrupted system calls, so
/// every wait in this project is a timed one and checks [`termination_requested`]).
pub fn install_signal_handling() {
    termination_requested();
}

/// Whether SIGINT or SIGTERM arrived; stays true once it did. Cheap enough to call
/// every step.
pub fn termination_requested() -> bool {
    use std::sync::atomic::Ordering;
    if TERMINATION.load(Ordering::Relaxed) {
        return true;
    }
    let now = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    if now {
        TERMINATION.store(true, Ordering::Relaxed);
    }
    now
}

/// Sleeps on the node for `d`; returns false (and latches [`termination_requested`])
/// when a termination signal ends the wait.
pub fn node_wait(node: &Node<ipc::Service>, d: std::time::Duration) -> bool {
    if termination_requested() || node.wait(d).is_err() {
        TERMINATION.store(true, std::sync::atomic::Ordering::Relaxed);
        return false;
    }
    true
}

/// Waits up to `timeout` for events on `listener`, calling `on_event` for each. A signal
/// interrupting the wait is not an error: the caller's loop checks
/// [`termination_requested`] next.
pub fn timed_wait(
    listener: &iceoryx2::port::listener::Listener<ipc::Service>,
    timeout: std::time::Duration,
    on_event: impl FnMut(iceoryx2::port::EventActivation),
) -> Result<(), iceoryx2::port::listener::ListenerWaitError> {
    match listener.timed_wait(on_event, timeout) {
        Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(e),
    }
}

/// An event service could not be opened (or created), or a port on it not made.
#[derive(Debug, thiserror::Error)]
#[error("event service {service}: {detail}")]
pub struct EventPortError {
    pub service: String,
    pub detail: String,
}

/// How to reach an event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reach {
    /// Open it: it must exist (a peer joining a run).
    Open,
    /// Open it, or create it if it does not exist (the world).
    OpenOrCreate,
}

fn event_service(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    reach: Reach,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, EventPortError> {
    let builder = node.service_builder(name).event();
    let service = match reach {
        Reach::Open => builder.open().map_err(|e| format!("{e:?}")),
        Reach::OpenOrCreate => builder.open_or_create().map_err(|e| format!("{e:?}")),
    };
    service.map_err(|detail| EventPortError { service: name.to_string(), detail })
}

/// A listener on event service `name`.
pub fn event_listener(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    reach: Reach,
) -> Result<iceoryx2::port::listener::Listener<ipc::Service>, EventPortError> {
    event_service(node, name, reach)?
        .listener_builder()
        .create()
        .map_err(|e| EventPortError { service: name.to_string(), detail: format!("creating a listener: {e:?}") })
}

/// A notifier on event service `name`.
pub fn event_notifier(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    reach: Reach,
) -> Result<iceoryx2::port::notifier::Notifier<ipc::Service>, EventPortError> {
    event_service(node, name, reach)?
        .notifier_builder()
        .create()
        .map_err(|e| EventPortError { service: name.to_string(), detail: format!("creating a notifier: {e:?}") })
}

/// Why a run name is refused.
#[derive(Debug, thiserror::Error)]
#[error("run name {0:?} is not usable: use 1-64 characters of [A-Za-z0-9_-]")]
pub struct BadRunName(pub String);

/// Checks a run name: it becomes part of file names and service names.
pub fn check_run_name(run: &str) -> Result<(), BadRunName> {
    let ok = !run.is_empty()
        && run.len() <= 64
        && run.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(BadRunName(run.to_string()))
    }
}

/// The iceoryx2 configuration of run `run` (a checked run name).
pub fn run_config(run: &str) -> Config {
    let mut c = Config::default();
    c.global.prefix = FileName::new(format!("iox2_enclose_{run}_").as_bytes()).expect("checked run name");
    let slots = MAX_IPC_ROBOTS + 8;
    let ps = &mut c.defaults.publish_subscribe;
    ps.max_subscribers = 8;
    ps.max_publishers = slots;
    ps.max_nodes = slots + 8;
    let ev = &mut c.defaults.event;
    ev.max_listeners = 8;
    ev.max_notifiers = slots + 8;
    ev.max_nodes = slots + 8;
    ev.event_id_max_value = 255;
    c
}

/// Service names of run `run`.
#[derive(Debug, Clone)]
pub struct Names {
    run: String,
}

impl Names {
    pub fn new(run: &str) -> Self {
        Self { run: run.to_string() }
    }

    fn name(&self, rest: &str) -> ServiceName {
        ServiceName::new(&format!("enclose/{}/{rest}", self.run)).expect("checked run name gives a valid service name")
    }

    /// World to agents: the [`crate::msg::world_to_agent::RunAnnouncement`] (bincode, history 1).
    pub fn announcement(&self) -> ServiceName {
        self.name("run/announcement")
    }
    /// World to robot `id`: its sensor readings.
    pub fn sensor(&self, id: usize) -> ServiceName {
        self.name(&format!("robot/{id}/sensor"))
    }
    /// World to robot `id`: wake-ups ([`event::DATA`], [`event::END`]).
    pub fn robot_wake(&self, id: usize) -> ServiceName {
        self.name(&format!("robot/{id}/wake"))
    }
    /// Agents to world: commands of every robot.
    pub fn commands(&self) -> ServiceName {
        self.name("world/commands")
    }
    /// Agents to world: "my command is out" (event id = robot number).
    pub fn commands_ready(&self) -> ServiceName {
        self.name("world/commands-ready")
    }
    /// World to monitor: ground-truth frames (header + robot slice).
    pub fn frames(&self) -> ServiceName {
        self.name("monitor/frames")
    }
    /// World to monitor: frame wake-ups ([`event::DATA`], [`event::END`]).
    pub fn frames_ready(&self) -> ServiceName {
        self.name("monitor/frames-ready")
    }
    /// Monitor to world: "I drained my buffer".
    pub fn monitor_progress(&self) -> ServiceName {
        self.name("monitor/progress")
    }
    /// World to monitor: the end-of-run report (bincode, history 1).
    pub fn report(&self) -> ServiceName {
        self.name("monitor/report")
    }
}

/// Subscriber buffer of the frame service: how far the monitor may lag before the world
/// waits for it.
pub const FRAME_BUFFER: usize = 4096;

/// Creates the node of one process of run `run`.
pub fn node(run: &str, name: &str) -> Result<Node<ipc::Service>, iceoryx2::node::NodeCreationFailure> {
    let config = run_config(run);
    let node_name = NodeName::new(name).unwrap_or_else(|_| NodeName::new("enclose").expect("valid"));
    NodeBuilder::new().name(&node_name).config(&config).create::<ipc::Service>()
}

/// Quiets iceoryx2's own logging unless `IOX2_LOG_LEVEL` asks for more.
pub fn quiet_iceoryx_logs() {
    set_log_level_from_env_or(LogLevel::Error);
}

/// Why joining a run failed.
#[derive(Debug, thiserror::Error)]
pub enum JoinError {
    #[error("run {run:?}: {what} not available after {waited:?}: is its world running? (last error: {detail})")]
    NotFound { run: String, what: String, waited: std::time::Duration, detail: String },
    #[error("run {run:?}: announcement has protocol version {got}, this program speaks {}", crate::msg::PROTOCOL_VERSION)]
    Version { run: String, got: u32 },
    #[error("run {run:?}: announced scenario refused: {source}")]
    Scenario { run: String, source: crate::scenario::ScenarioError },
    #[error("run {run:?}: iceoryx2: {detail}")]
    Ipc { run: String, detail: String },
}

/// Retries `f` every 50 ms (waiting on the node, so a signal ends the wait) until it
/// succeeds or `timeout` passes. `Ok(None)`: a termination signal came first.
pub fn retry<T, E: std::fmt::Debug>(
    node: &Node<ipc::Service>,
    run: &str,
    what: &str,
    timeout: std::time::Duration,
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<Option<T>, JoinError> {
    let deadline = std::time::Instant::now() + timeout;
    loop {
        match f() {
            Ok(v) => return Ok(Some(v)),
            Err(e) if std::time::Instant::now() >= deadline => {
                return Err(JoinError::NotFound { run: run.into(), what: what.into(), waited: timeout, detail: format!("{e:?}") })
            }
            Err(_) => {
                if !node_wait(node, std::time::Duration::from_millis(50)) {
                    return Ok(None);
                }
            }
        }
    }
}

/// Finds run `run` and reads its scenario from the world's announcement (kept as
/// history), validating it again. `Ok(None)`: a termination signal came first.
pub fn receive_scenario(
    node: &Node<ipc::Service>,
    run: &str,
    timeout: std::time::Duration,
) -> Result<Option<crate::scenario::Scenario>, JoinError> {
    Ok(receive_announcement(node, run, timeout)?.map(|j| j.scenario))
}

/// What a process joining a run learns from the world's announcement.
#[derive(Debug, Clone)]
pub struct Joined {
    pub scenario: crate::scenario::Scenario,
    pub announcement: crate::msg::world_to_agent::RunAnnouncement,
    /// Announcement payloads that failed to decode and were dropped (logged once).
    pub undecodable: u64,
}

/// Of an announcement kept so far and one just received, the one to keep: the first of
/// this protocol version, else the latest of another.
fn preferred(kept: Option<RunAnnouncement>, got: RunAnnouncement) -> RunAnnouncement {
    match kept {
        Some(k) if k.version == crate::msg::PROTOCOL_VERSION => k,
        _ => got,
    }
}

/// Like [`receive_scenario`], with the whole announcement (epoch, snapshot interval). A
/// payload on the announcement topic that fails to decode (not from a world of this
/// protocol) is dropped, counted and logged once; the wait goes on for a valid one.
pub fn receive_announcement(node: &Node<ipc::Service>, run: &str, timeout: std::time::Duration) -> Result<Option<Joined>, JoinError> {
    let names = Names::new(run);
    let service = names.announcement();
    let opened = retry(node, run, &format!("service {service}"), timeout, || {
        node.service_builder(&service).publish_subscribe::<[u8]>().open()
    })?;
    let Some(opened) = opened else { return Ok(None) };
    let sub = opened
        .subscriber_builder()
        .create()
        .map_err(|e| JoinError::Ipc { run: run.into(), detail: format!("subscribing to {service}: {e:?}") })?;
    let mut undecodable = 0u64;
    // Drain what is there (the history of every publisher on the topic): the first
    // announcement of this protocol version wins, every payload that fails to decode is
    // counted; one of another version only if there is nothing else (a world binary of
    // another version: a clear error at once rather than a wait to the timeout).
    let got = retry(node, run, "a decodable run announcement", timeout, || {
        let mut found = None;
        loop {
            match sub.receive() {
                Ok(Some(s)) => match crate::msg::codec::decode::<RunAnnouncement>("run announcement", s.payload()) {
                    Ok(a) => found = Some(preferred(found.take(), a)),
                    Err(e) => {
                        if undecodable == 0 {
                            tracing::warn!(service = %service, "dropping an announcement that fails to decode (logged once): {e}");
                        }
                        undecodable += 1;
                    }
                },
                Ok(None) => return found.ok_or_else(|| "nothing received yet".to_string()),
                Err(e) => return Err(format!("{e:?}")),
            }
        }
    })?;
    let Some(a) = got else { return Ok(None) };
    if a.version != crate::msg::PROTOCOL_VERSION {
        return Err(JoinError::Version { run: run.into(), got: a.version });
    }
    crate::scenario::Scenario::from_toml_str(&a.scenario_toml, "run announcement")
        .map(|scenario| Some(Joined { scenario, announcement: a, undecodable }))
        .map_err(|source| JoinError::Scenario { run: run.into(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_announcement_of_this_version_wins_whatever_the_order() {
        let a = |version, run: &str| RunAnnouncement { version, run: run.into(), epoch: 0, snapshot_every: 0, scenario_toml: String::new() };
        let (ours, other) = (crate::msg::PROTOCOL_VERSION, crate::msg::PROTOCOL_VERSION + 1);
        assert_eq!(preferred(Some(a(other, "x")), a(ours, "world")).run, "world");
        assert_eq!(preferred(Some(a(ours, "world")), a(other, "x")).run, "world");
        assert_eq!(preferred(Some(a(ours, "world")), a(ours, "later")).run, "world", "the first one stays");
        assert_eq!(preferred(None, a(other, "x")).version, other, "alone, it is kept: a clear version error follows");
    }

    #[test]
    fn run_names() {
        assert!(check_run_name("paper-1_a").is_ok());
        assert!(check_run_name("").is_err());
        assert!(check_run_name("a/b").is_err());
        assert!(check_run_name(&"x".repeat(65)).is_err());
        let n = Names::new(&"x".repeat(64));
        let _ = (n.sensor(64), n.commands_ready(), n.frames(), n.announcement());
    }
}
