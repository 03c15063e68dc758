//! What crosses between hosts, and under which Zenoh keys. Only what an agent may see:
//! a robot's brief, its readings and the run's end (world to agents), its commands and
//! which agents are alive (agents to world), and the heartbeats' answers that measure
//! the hosts' clocks. Every message is one bincode envelope (the
//! project's one codec, which refuses trailing bytes) with the protocol version; readings
//! and commands inside it are the very bytes iceoryx2 carries (`#[repr(C)]`, no padding:
//! [`bytemuck::Pod`]). Hosts must share the byte order (little-endian, as x86-64 and
//! arm64 are).

use crate::clock::ClockReport;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::codec::{self, CodecError};
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_common::RobotId;
use serde::{Deserialize, Serialize};

#[cfg(target_endian = "big")]
compile_error!("the bridge carries messages as little-endian bytes: a big-endian host would read them wrong");

/// The Zenoh keys of run `run`.
#[derive(Debug, Clone)]
pub struct Keys {
    run: String,
}

impl Keys {
    pub fn new(run: &str) -> Self {
        Self { run: run.to_string() }
    }
    /// World to robot `id`'s agent: [`ToAgent`].
    pub fn to_agent(&self, id: RobotId) -> String {
        format!("enclose/{}/w2a/{id}", self.run)
    }
    /// Robot `id`'s agent to the world: [`ToWorld::Command`].
    pub fn to_world(&self, id: RobotId) -> String {
        format!("enclose/{}/a2w/{id}", self.run)
    }
    /// Every robot's commands, for the world's host.
    pub fn to_world_all(&self) -> String {
        format!("enclose/{}/a2w/*", self.run)
    }
    /// A host of agents to the world's host: [`ToWorld::Alive`].
    pub fn host(&self, name: &str) -> String {
        format!("enclose/{}/hosts/{name}", self.run)
    }
    /// Every host's liveness.
    pub fn hosts_all(&self) -> String {
        format!("enclose/{}/hosts/*", self.run)
    }
    /// The world's host to host `name`: [`Echo`], its heartbeats answered.
    pub fn clock(&self, name: &str) -> String {
        format!("enclose/{}/clock/{name}", self.run)
    }
}

/// World to one robot's agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ToAgent {
    /// A sensor reading ([`SensorReading`]'s bytes).
    Reading(Vec<u8>),
    /// The robot's brief, as the world publishes it (bincode of `RobotBrief`).
    Brief(Vec<u8>),
    /// The run has ended.
    End,
}

/// A host of agents to the world's host.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HostAlive {
    /// The host's name (its bridge's `--host`).
    pub host: String,
    /// Robots whose agents run there.
    pub serves: Vec<u32>,
    /// Of those, the robots whose agent is subscribed to its readings now.
    pub live: Vec<u32>,
    /// The host's wall clock as it sent this, ns since the Unix epoch (`t0` of
    /// [`crate::clock`]): the world's host answers it with an [`Echo`].
    pub sent_ns: u64,
    /// What the host knows of its clock against the world's host's so far.
    pub clock: Option<ClockReport>,
}

/// The world's host's answer to a heartbeat, for the host's clock ([`crate::clock`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Echo {
    /// The heartbeat's [`HostAlive::sent_ns`].
    pub t0: u64,
    /// The world's host's wall clock when the heartbeat came, and when it answered.
    pub t1: u64,
    pub t2: u64,
}

/// One robot's agent (or its host) to the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ToWorld {
    /// A command ([`Command`]'s bytes).
    Command(Vec<u8>),
    Alive(HostAlive),
}

#[derive(Serialize, Deserialize)]
struct Envelope<T> {
    version: u32,
    body: T,
}

/// Why a message from the other side was dropped.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    #[error(transparent)]
    Codec(#[from] CodecError),
    #[error("protocol version {got}, this bridge speaks {PROTOCOL_VERSION}")]
    Version { got: u32 },
    #[error("a {what} of {got} bytes, expected {expected}")]
    Size { what: &'static str, got: usize, expected: usize },
}

/// Encodes `body` with this protocol's version.
pub fn encode<T: Serialize>(what: &'static str, body: &T) -> Result<Vec<u8>, CodecError> {
    codec::encode(what, &Envelope { version: PROTOCOL_VERSION, body })
}

/// Decodes a message of this protocol version that fills `bytes` exactly.
pub fn decode<T: serde::de::DeserializeOwned>(what: &'static str, bytes: &[u8]) -> Result<T, WireError> {
    #[derive(Deserialize)]
    struct Version {
        version: u32,
    }
    // The version first: another protocol's body need not decode as this one's.
    let (v, _): (Version, usize) =
        bincode::serde::decode_from_slice(bytes, bincode::config::standard()).map_err(|e| CodecError::Decode { what, message: e.to_string() })?;
    if v.version != PROTOCOL_VERSION {
        return Err(WireError::Version { got: v.version });
    }
    let e: Envelope<T> = codec::decode(what, bytes)?;
    Ok(e.body)
}

/// The bytes of a reading or a command.
pub fn bytes_of<T: bytemuck::Pod>(value: &T) -> Vec<u8> {
    bytemuck::bytes_of(value).to_vec()
}

fn read<T: bytemuck::Pod>(what: &'static str, bytes: &[u8]) -> Result<T, WireError> {
    bytemuck::try_pod_read_unaligned(bytes).map_err(|_| WireError::Size { what, got: bytes.len(), expected: std::mem::size_of::<T>() })
}

/// A reading from its bytes.
pub fn reading(bytes: &[u8]) -> Result<SensorReading, WireError> {
    read("sensor reading", bytes)
}

/// A command from its bytes.
pub fn command(bytes: &[u8]) -> Result<Command, WireError> {
    read("command", bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_and_commands_cross_bit_for_bit() {
        let mut r = SensorReading::empty(3, 41, 0.25, 0.5);
        r.heading = -0.1f64.next_down();
        r.target = [1.0 / 3.0, f64::MIN_POSITIVE];
        let m = encode("to agent", &ToAgent::Reading(bytes_of(&r))).unwrap();
        let ToAgent::Reading(b) = decode::<ToAgent>("to agent", &m).unwrap() else { panic!("a reading") };
        assert_eq!(bytemuck::bytes_of(&reading(&b).unwrap()), bytemuck::bytes_of(&r));
        assert!(matches!(reading(&b[1..]), Err(WireError::Size { .. })));
        assert!(matches!(command(&b), Err(WireError::Size { .. })), "a reading is not a command");
    }

    #[test]
    fn other_versions_and_trailing_bytes_are_refused() {
        let clock = Some(ClockReport { offset_ns: -7, round_trip_ns: 90, samples: 3, round_trip_p50_ns: 95, round_trip_max_ns: 99 });
        let alive = ToWorld::Alive(HostAlive { host: "b".into(), serves: vec![4, 5], live: vec![5], sent_ns: 12, clock });
        let mut m = encode("to world", &alive).unwrap();
        assert_eq!(decode::<ToWorld>("to world", &m).unwrap(), alive);
        m.push(0);
        assert!(matches!(decode::<ToWorld>("to world", &m), Err(WireError::Codec(CodecError::TrailingBytes { .. }))));
        let other = codec::encode("x", &Envelope { version: PROTOCOL_VERSION + 1, body: 7u8 }).unwrap();
        assert!(matches!(decode::<ToWorld>("to world", &other), Err(WireError::Version { got }) if got == PROTOCOL_VERSION + 1));
    }

    #[test]
    fn keys_of_two_runs_do_not_meet() {
        let (a, b) = (Keys::new("a"), Keys::new("b"));
        assert_ne!(a.to_agent(RobotId::nth(1)), b.to_agent(RobotId::nth(1)));
        assert!(a.to_world(RobotId::nth(3)).starts_with(a.to_world_all().trim_end_matches('*')));
        assert!(a.host("h").starts_with(a.hosts_all().trim_end_matches('*')));
        assert!(!a.clock("h").starts_with(a.hosts_all().trim_end_matches('*')), "an echo is not a heartbeat");
    }
}
