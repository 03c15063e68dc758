//! Joining a run: reading what the world announces on a bincode topic kept as history
//! (a robot's brief for an agent, the run announcement for the monitor), with bounded
//! waits and tolerance for a foreign or broken publisher on the same topic.

use crate::node_wait;
use enclose_common::msg::{codec, PROTOCOL_VERSION};
use iceoryx2::prelude::*;
use serde::de::DeserializeOwned;
use std::time::{Duration, Instant};

/// Why joining a run failed.
#[derive(Debug, thiserror::Error)]
pub enum JoinError {
    #[error("run {run:?}: {what} not available after {waited:?}: is its world running? (last error: {detail})")]
    NotFound { run: String, what: String, waited: Duration, detail: String },
    #[error("run {run:?}: {what} has protocol version {got}, this program speaks {PROTOCOL_VERSION}")]
    Version { run: String, what: &'static str, got: u32 },
    #[error("run {run:?}: iceoryx2: {detail}")]
    Ipc { run: String, detail: String },
}

/// Retries `f` every 50 ms (waiting on the node, so a signal ends the wait) until it
/// succeeds or `timeout` passes. `Ok(None)`: a termination signal came first.
pub fn retry<T, E: std::fmt::Debug>(
    node: &Node<ipc::Service>,
    run: &str,
    what: &str,
    timeout: Duration,
    mut f: impl FnMut() -> Result<T, E>,
) -> Result<Option<T>, JoinError> {
    let deadline = Instant::now() + timeout;
    loop {
        match f() {
            Ok(v) => return Ok(Some(v)),
            Err(e) if Instant::now() >= deadline => {
                return Err(JoinError::NotFound { run: run.into(), what: what.into(), waited: timeout, detail: format!("{e:?}") })
            }
            Err(_) => {
                if !node_wait(node, Duration::from_millis(50)) {
                    return Ok(None);
                }
            }
        }
    }
}

/// What a joining process reads from an announcement topic: the message type, what it is
/// called in messages ("robot brief", "run announcement") and where its protocol version
/// is.
#[derive(Debug, Clone, Copy)]
pub struct Announced<T> {
    pub what: &'static str,
    pub version: fn(&T) -> u32,
}

/// A robot's brief, as its agent reads it.
pub const ROBOT_BRIEF: Announced<enclose_common::brief::RobotBrief> = Announced { what: "robot brief", version: |b| b.version };

/// What a process joining a run read from the world's announcement.
#[derive(Debug, Clone)]
pub struct Joined<T> {
    pub announced: T,
    /// Payloads on the topic that failed to decode and were dropped (logged once).
    pub undecodable: u64,
}

/// Of a message kept so far and one just received, the one to keep: the first of this
/// protocol version, else the latest of another.
fn preferred<T>(kept: Option<T>, got: T, version: fn(&T) -> u32) -> T {
    match kept {
        Some(k) if version(&k) == PROTOCOL_VERSION => k,
        _ => got,
    }
}

/// Reads the `T` the world keeps as history on `service` of run `run`, waiting up to
/// `timeout` for the topic and for a decodable message. A payload that fails to decode
/// (not from a world of this protocol) is dropped, counted and logged once, and the wait
/// goes on; one of another protocol version is taken only if it is all there is (a world
/// binary of another version: a clear error at once rather than a wait to the timeout).
/// `Ok(None)`: a termination signal came first.
pub fn receive_announcement<T: DeserializeOwned>(
    node: &Node<ipc::Service>,
    run: &str,
    service: &ServiceName,
    kind: Announced<T>,
    timeout: Duration,
) -> Result<Option<Joined<T>>, JoinError> {
    let opened = retry(node, run, &format!("service {service}"), timeout, || node.service_builder(service).publish_subscribe::<[u8]>().open())?;
    let Some(opened) = opened else { return Ok(None) };
    let sub = opened.subscriber_builder().create().map_err(|e| JoinError::Ipc { run: run.into(), detail: format!("subscribing to {service}: {e:?}") })?;
    let mut undecodable = 0u64;
    let got = retry(node, run, &format!("a decodable {}", kind.what), timeout, || {
        let mut found = None;
        loop {
            match sub.receive() {
                Ok(Some(s)) => match codec::decode::<T>(kind.what, s.payload()) {
                    Ok(a) => found = Some(preferred(found.take(), a, kind.version)),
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
    let Some(announced) = got else { return Ok(None) };
    if (kind.version)(&announced) != PROTOCOL_VERSION {
        return Err(JoinError::Version { run: run.into(), what: kind.what, got: (kind.version)(&announced) });
    }
    Ok(Some(Joined { announced, undecodable }))
}

#[cfg(test)]
mod tests {
    use super::*;

    struct A {
        version: u32,
        from: String,
    }

    #[test]
    fn a_message_of_this_version_wins_whatever_the_order() {
        let a = |version, from: &str| A { version, from: from.into() };
        let v = |x: &A| x.version;
        let (ours, other) = (PROTOCOL_VERSION, PROTOCOL_VERSION + 1);
        assert_eq!(preferred(Some(a(other, "x")), a(ours, "world"), v).from, "world");
        assert_eq!(preferred(Some(a(ours, "world")), a(other, "x"), v).from, "world");
        assert_eq!(preferred(Some(a(ours, "world")), a(ours, "later"), v).from, "world", "the first one stays");
        assert_eq!(preferred(None, a(other, "x"), v).version, other, "alone, it is kept: a clear version error follows");
    }
}
