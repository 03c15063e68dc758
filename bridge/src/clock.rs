//! A host of agents' clock against the world's host's, measured over the heartbeat with
//! NTP's on-wire exchange and clock filter (RFC 5905, sections 8 and 10).
//!
//! Each heartbeat carries the host's wall clock as it is sent (`t0`); the world's bridge
//! answers it with `t0`, its own clock when the heartbeat came (`t1`) and when it answers
//! (`t2`); the host reads its clock when the answer comes (`t3`). With the host's clock
//! ahead of the world's by `theta`, the trip out took `t1 + theta - t0 >= 0` and the trip
//! back `t3 - t2 - theta >= 0`, so
//!
//! ```text
//! t0 - t1  <=  theta  <=  t3 - t2
//! ```
//!
//! an interval as wide as the round trip `delta = (t3 - t0) - (t2 - t1)`. Its midpoint is
//! the estimate, within `delta / 2` of the truth whatever the two trips took. Of the last
//! [`WINDOW`] exchanges the one with the shortest round trip is used (the one queues held
//! up least), as NTP's clock filter does.
//!
//! The host's bridge uses the estimate to put the world's stamps on its own clock (the
//! readings' publish stamps, for the agents' reading age and real-time clock) and its
//! agents' stamps on the world's (the commands' send stamps, for the world's command age
//! and real-time arrival). Until the first answer it knows no offset, and the stamps it
//! passes are 0 ("unknown"), which every reader skips.

pub use enclose_common::msg::host_to_world::ClockReport;
use hdrhistogram::Histogram;
use std::collections::VecDeque;

/// Heartbeats whose answer is still taken (older answers are dropped as stale): 1.6 s of
/// them.
const OUTSTANDING: usize = 32;

/// Exchanges the clock filter picks from: more than [`OUTSTANDING`], so that the burst
/// of late answers a link delivers when it comes back (heartbeats queued while it was
/// down, answered at once, round trips of up to 1.6 s measured here) can never push out
/// every exchange from before, and the estimate stays on a short round trip. About 3 s
/// of heartbeats: a clock drifting 10 ppm moves 30 us meanwhile.
pub const WINDOW: usize = 2 * OUTSTANDING;

/// One exchange's four stamps, in nanoseconds since the Unix epoch on the clock of the
/// host that read them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exchange {
    /// The host of agents sent its heartbeat (host clock).
    pub t0: u64,
    /// The world's bridge received it (world clock).
    pub t1: u64,
    /// The world's bridge answered (world clock).
    pub t2: u64,
    /// The host's bridge received the answer (host clock).
    pub t3: u64,
}

/// What one exchange says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    /// The host's clock minus the world's, ns: the midpoint of the interval.
    pub offset_ns: i64,
    /// The round trip less the world's time between receipt and answer, ns: the
    /// interval's width, twice the estimate's worst error.
    pub round_trip_ns: u64,
}

impl Exchange {
    /// The exchange's offset and round trip; None when its stamps cannot be (an answer
    /// before its heartbeat, on either clock).
    pub fn sample(&self) -> Option<Sample> {
        let (t0, t1, t2, t3) = (i128::from(self.t0), i128::from(self.t1), i128::from(self.t2), i128::from(self.t3));
        let round_trip = (t3 - t0) - (t2 - t1);
        if t3 < t0 || t2 < t1 || round_trip < 0 {
            return None;
        }
        let offset = ((t0 - t1) + (t3 - t2)) / 2;
        Some(Sample { offset_ns: i64::try_from(offset).ok()?, round_trip_ns: u64::try_from(round_trip).ok()? })
    }
}

/// The host's side of the exchanges: the heartbeats it sent, the recent samples, every
/// round trip.
pub struct ClockSync {
    sent: VecDeque<u64>,
    window: VecDeque<Sample>,
    round_trips: Histogram<u64>,
    samples: u64,
}

impl Default for ClockSync {
    fn default() -> Self {
        Self::new()
    }
}

impl ClockSync {
    pub fn new() -> Self {
        Self {
            sent: VecDeque::with_capacity(OUTSTANDING),
            window: VecDeque::with_capacity(WINDOW),
            // Up to an hour, three significant digits.
            round_trips: Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds"),
            samples: 0,
        }
    }

    /// A heartbeat stamped `t0` goes out.
    pub fn sent(&mut self, t0: u64) {
        if self.sent.len() == OUTSTANDING {
            self.sent.pop_front();
        }
        self.sent.push_back(t0);
    }

    /// An answer: taken when it answers one of the recent heartbeats (once) and its
    /// stamps can be; the sample, then, or why not (a kind of dropped message).
    pub fn answered(&mut self, e: &Exchange) -> Result<Sample, &'static str> {
        let k = self.sent.iter().position(|&t| t == e.t0).ok_or("clock_echo_of_no_recent_heartbeat")?;
        self.sent.remove(k);
        let s = e.sample().ok_or("clock_echo_with_impossible_stamps")?;
        if self.window.len() == WINDOW {
            self.window.pop_front();
        }
        self.window.push_back(s);
        self.round_trips.saturating_record(s.round_trip_ns.max(1));
        self.samples += 1;
        Ok(s)
    }

    /// The estimate in use: the recent sample with the shortest round trip.
    pub fn estimate(&self) -> Option<Sample> {
        self.window.iter().min_by_key(|s| s.round_trip_ns).copied()
    }

    /// What the heartbeat says of the clock (None before the first answer).
    pub fn report(&self) -> Option<ClockReport> {
        let best = self.estimate()?;
        Some(ClockReport {
            offset_ns: best.offset_ns,
            round_trip_ns: best.round_trip_ns,
            samples: self.samples,
            round_trip_p50_ns: self.round_trips.value_at_quantile(0.5),
            round_trip_max_ns: self.round_trips.max(),
        })
    }
}

/// A stamp of the world's clock on the host's (`offset_ns`: host minus world); 0, the
/// unknown stamp, stays 0, and so does any stamp when the offset is not known.
pub fn to_host(world_ns: u64, offset_ns: Option<i64>) -> u64 {
    shift(world_ns, offset_ns)
}

/// A stamp of the host's clock on the world's.
pub fn to_world(host_ns: u64, offset_ns: Option<i64>) -> u64 {
    shift(host_ns, offset_ns.map(|o| o.saturating_neg()))
}

fn shift(ns: u64, by: Option<i64>) -> u64 {
    match by {
        Some(by) if ns > 0 => ns.saturating_add_signed(by).max(1),
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The exchange seen by a host whose clock is `theta` ahead, with trips `out` and
    /// `back` and the world answering `hold` after receipt (all ns, world time from `at`).
    fn exchange(at: u64, theta: i64, out: u64, hold: u64, back: u64) -> Exchange {
        let host = |world: u64| world.checked_add_signed(theta).expect("in range");
        Exchange { t0: host(at), t1: at + out, t2: at + out + hold, t3: host(at + out + hold + back) }
    }

    proptest! {
        #[test]
        fn the_estimate_is_within_half_the_round_trip_of_the_truth(
            theta in -3_600_000_000_000i64..3_600_000_000_000,
            out in 0u64..2_000_000_000, hold in 0u64..100_000_000, back in 0u64..2_000_000_000,
        ) {
            let s = exchange(1_800_000_000_000_000_000, theta, out, hold, back).sample().expect("a possible exchange");
            prop_assert_eq!(s.round_trip_ns, out + back, "the world's hold is not the link's");
            // Integer halving: within half a nanosecond more.
            prop_assert!(2 * (s.offset_ns - theta).unsigned_abs() <= s.round_trip_ns + 1, "{:?} for theta {}", s, theta);
            if out == back {
                prop_assert!((s.offset_ns - theta).abs() <= 1, "symmetric trips give the truth");
            }
        }
    }

    #[test]
    fn impossible_stamps_give_no_sample() {
        let e = Exchange { t0: 100, t1: 50, t2: 40, t3: 120 };
        assert_eq!(e.sample(), None, "answered before it was received");
        let e = Exchange { t0: 100, t1: 50, t2: 90, t3: 110 };
        assert_eq!(e.sample(), None, "the world held it longer than the whole trip");
        let e = Exchange { t0: 100, t1: 50, t2: 60, t3: 90 };
        assert_eq!(e.sample(), None, "the answer came before the heartbeat left");
    }

    #[test]
    fn the_shortest_recent_round_trip_wins_and_answers_count_once() {
        let theta = -2_500_000_000; // the host 2.5 s behind
        let mut c = ClockSync::new();
        assert_eq!(c.report(), None, "nothing before the first answer");
        let trips = [(900_000, 100_000), (50_000, 50_000), (2_000_000, 10_000)];
        let mut exchanges = Vec::new();
        for (k, (out, back)) in trips.into_iter().enumerate() {
            let e = exchange(1_000_000_000_000 + k as u64 * 50_000_000, theta, out, 20_000, back);
            c.sent(e.t0);
            exchanges.push(e);
        }
        for e in &exchanges {
            assert!(c.answered(e).is_ok());
        }
        assert_eq!(c.answered(&exchanges[0]), Err("clock_echo_of_no_recent_heartbeat"), "a duplicate answer is not a second sample");
        let unasked = exchange(7_000_000_000_000, theta, 10, 10, 10);
        assert_eq!(c.answered(&unasked), Err("clock_echo_of_no_recent_heartbeat"), "an answer to no heartbeat of this host");
        c.sent(500);
        assert_eq!(c.answered(&Exchange { t0: 500, t1: 50, t2: 40, t3: 600 }), Err("clock_echo_with_impossible_stamps"));
        let r = c.report().unwrap();
        assert_eq!((r.offset_ns, r.round_trip_ns, r.samples), (theta, 100_000, 3), "the symmetric, shortest one");
        assert!(r.round_trip_max_ns.abs_diff(2_010_000) <= 2_010, "2.01 ms to three digits: {r:?}");
        assert!(r.round_trip_p50_ns.abs_diff(1_000_000) <= 1_000, "the median, 1 ms: {r:?}");
        // A link back from a cut: every outstanding heartbeat answered at once, each
        // having waited in a queue on the way out. The estimate stays on the short one.
        for k in 0..OUTSTANDING as u64 {
            let e = exchange(1_500_000_000_000 + k * 50_000_000, theta, 1_600_000_000 - k * 50_000_000, 0, 100_000);
            c.sent(e.t0);
            c.answered(&e).unwrap();
        }
        let r = c.report().unwrap();
        assert_eq!((r.offset_ns, r.round_trip_ns), (theta, 100_000), "a burst of late answers does not move it");
        // It leaves the window after WINDOW more.
        for k in 0..WINDOW as u64 {
            let e = exchange(2_000_000_000_000 + k * 50_000_000, theta, 400_000, 0, 0);
            c.sent(e.t0);
            c.answered(&e).unwrap();
        }
        let r = c.report().unwrap();
        assert_eq!((r.round_trip_ns, r.offset_ns), (400_000, theta - 200_000), "the old best is gone; a one-way trip is off by half");
    }

    #[test]
    fn stamps_cross_to_the_other_clock_and_unknown_stays_unknown() {
        assert_eq!(to_host(10_000, Some(-3_000)), 7_000);
        assert_eq!(to_world(7_000, Some(-3_000)), 10_000);
        assert_eq!(to_host(0, Some(5)), 0, "an unknown stamp");
        assert_eq!(to_host(10_000, None), 0, "no offset known yet: unknown");
        assert_eq!(to_host(10, Some(-3_000)), 1, "never 0, which means unknown");
    }
}
