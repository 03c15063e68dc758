//! The per-robot services as their owner creates them: the world on its host, and
//! `enclose-bridge` on a host of agents, which stands in for the world there. One place
//! for their settings: an opener asking for other settings than the creator's fails.

use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

/// A service could not be created or opened, or a port on it not made.
#[derive(Debug, thiserror::Error)]
#[error("service {service}: {detail}")]
pub struct ServiceError {
    pub service: String,
    pub detail: String,
}

type Error = ServiceError;

/// A publisher of bincode payloads.
pub type BytesPublisher = iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>;

fn failed(name: &ServiceName, what: &str, e: impl std::fmt::Debug) -> Error {
    Error { service: name.to_string(), detail: format!("{what}: {e:?}") }
}

/// Commands a robot's command topic holds for the world: its agent's one a step, and
/// room for what a broken or foreign peer adds (the bad-input tests send five a reading,
/// and may answer two readings before the world looks). Beyond it the oldest are lost
/// uncounted: iceoryx2 overwrites them.
pub const COMMAND_BUFFER: usize = 16;

/// Robot `id`'s sensor service (opened, or created): a buffer of two readings, no history.
pub fn sensor(node: &Node<ipc::Service>, name: &ServiceName) -> Result<PortFactory<ipc::Service, SensorReading, ()>, Error> {
    node.service_builder(name)
        .publish_subscribe::<SensorReading>()
        .subscriber_max_buffer_size(2)
        .history_size(0)
        .open_or_create()
        .map_err(|e| failed(name, "creating it", e))
}

/// A subscriber to robot `id`'s command service (opened, or created), holding
/// [`COMMAND_BUFFER`] commands.
pub fn command_subscriber(node: &Node<ipc::Service>, name: &ServiceName) -> Result<iceoryx2::port::subscriber::Subscriber<ipc::Service, Command, ()>, Error> {
    node.service_builder(name)
        .publish_subscribe::<Command>()
        .subscriber_max_buffer_size(COMMAND_BUFFER)
        .history_size(0)
        .open_or_create()
        .map_err(|e| failed(name, "creating it", e))?
        .subscriber_builder()
        .buffer_size(COMMAND_BUFFER)
        .create()
        .map_err(|e| failed(name, "creating a subscriber", e))
}

/// A publisher on a bincode topic with history 1 (a robot's brief, the run announcement,
/// the report), readable by every agent and the monitor; payloads up to `max_len` bytes
/// to start with, more on demand.
pub fn bytes_publisher(node: &Node<ipc::Service>, name: &ServiceName, max_len: usize) -> Result<BytesPublisher, Error> {
    node.service_builder(name)
        .publish_subscribe::<[u8]>()
        .max_subscribers(crate::MAX_IPC_ROBOTS + 8)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .open_or_create()
        .map_err(|e| failed(name, "creating it", e))?
        .publisher_builder()
        .initial_max_slice_len(max_len)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| failed(name, "creating a publisher", e))
}

/// Publishes `bytes` on a [`bytes_publisher`] of service `name`.
pub fn publish_bytes(p: &BytesPublisher, name: &ServiceName, bytes: &[u8]) -> Result<(), Error> {
    let sample = p.loan_slice_uninit(bytes.len()).map_err(|e| failed(name, &format!("loaning {} bytes", bytes.len()), e))?;
    sample.write_from_slice(bytes).send().map_err(|e| failed(name, "sending", e))?;
    Ok(())
}

/// A subscriber to an existing bincode topic (a robot's brief, as a peer of the world).
pub fn bytes_subscriber(node: &Node<ipc::Service>, name: &ServiceName) -> Result<iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], ()>, Error> {
    node.service_builder(name)
        .publish_subscribe::<[u8]>()
        .open()
        .map_err(|e| failed(name, "opening it", e))?
        .subscriber_builder()
        .create()
        .map_err(|e| failed(name, "creating a subscriber", e))
}

/// Robot `id`'s existing sensor service, as its agent opens it (the agent also watches
/// its publishers: the world, or the bridge standing in for it).
pub fn open_sensor(node: &Node<ipc::Service>, name: &ServiceName) -> Result<PortFactory<ipc::Service, SensorReading, ()>, Error> {
    node.service_builder(name).publish_subscribe::<SensorReading>().open().map_err(|e| failed(name, "opening it", e))
}

/// A subscriber to robot `id`'s existing sensor service, as its agent has.
pub fn reading_subscriber(
    node: &Node<ipc::Service>,
    name: &ServiceName,
) -> Result<iceoryx2::port::subscriber::Subscriber<ipc::Service, SensorReading, ()>, Error> {
    open_sensor(node, name)?.subscriber_builder().create().map_err(|e| failed(name, "creating a subscriber", e))
}

/// The world's subscriber to the monitor's "checked" service (the last step the monitor
/// checked), which it creates if need be: history 1, one sample buffered, so a late or
/// restarted reader gets the newest step at once.
pub fn checked_subscriber(node: &Node<ipc::Service>, name: &ServiceName) -> Result<iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>, Error> {
    node.service_builder(name)
        .publish_subscribe::<u64>()
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .open_or_create()
        .map_err(|e| failed(name, "creating it", e))?
        .subscriber_builder()
        .create()
        .map_err(|e| failed(name, "creating a subscriber", e))
}

/// A publisher on the monitor's existing "checked" service (the last step it checked),
/// which the world creates ([`checked_subscriber`]).
pub fn checked_publisher(node: &Node<ipc::Service>, name: &ServiceName) -> Result<iceoryx2::port::publisher::Publisher<ipc::Service, u64, ()>, Error> {
    node.service_builder(name)
        .publish_subscribe::<u64>()
        .open()
        .map_err(|e| failed(name, "opening it", e))?
        .publisher_builder()
        .create()
        .map_err(|e| failed(name, "creating a publisher", e))
}

/// A publisher on robot `id`'s existing command service, as its agent has.
pub fn command_publisher(node: &Node<ipc::Service>, name: &ServiceName) -> Result<iceoryx2::port::publisher::Publisher<ipc::Service, Command, ()>, Error> {
    node.service_builder(name)
        .publish_subscribe::<Command>()
        .open()
        .map_err(|e| failed(name, "opening it", e))?
        .publisher_builder()
        .create()
        .map_err(|e| failed(name, "creating a publisher", e))
}
