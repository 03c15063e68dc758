//! A host of agents to the world's host: what it measured of its clock against the
//! world's host's (carried in its heartbeat by the bridge, left for the run's summary by
//! the world's bridge).

use serde::{Deserialize, Serialize};

/// A host of agents' clock against the world's host's, from the exchanges over its
/// heartbeat (NTP's on-wire exchange and clock filter: `enclose_bridge::clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClockReport {
    /// The estimate in use: the host's wall clock minus the world's host's, ns.
    pub offset_ns: i64,
    /// The round trip of the exchange it comes from, ns: the estimate is within half of
    /// it of the truth, whatever the two ways took.
    pub round_trip_ns: u64,
    /// Exchanges so far.
    pub samples: u64,
    /// Every exchange's round trip so far: the median and the largest, ns.
    pub round_trip_p50_ns: u64,
    pub round_trip_max_ns: u64,
}
