//! How old a reading will be when its command starts, and the window the command is
//! certified for: the agent knows when the reading was sampled (`time`), when the world
//! sent it (`sent_time`) and its own clock as it answers (`now`: in lockstep the
//! simulated time the reading was handed over, which a delayed link puts after `time`;
//! in real time the world's publish stamp plus the wall time since). The way back it
//! takes to be at most the largest way out of its last readings (lockstep: `now - time`,
//! the link's delay; real time: `now - sent_time`, the transit, the world's own lateness
//! being no part of the way back). The command states the latest step it may start at
//! and the step it expires at ([`Certificate`]); the world refuses it later and brakes
//! the robot when it expires, so a wrong guess costs a brake, never a collision.

use enclose_common::clock::Clock;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::safety::Certificate;
use std::collections::VecDeque;

/// Readings whose way out is remembered for the way back's delay.
const DELAYS_KEPT: usize = 32;

/// Slack for the scheduling of real time (a share of the hold): the agent's clock and the
/// world's wake-ups jitter by a fraction of a period.
const REALTIME_SLACK: f64 = 0.5;

/// The window a command answering one reading is planned and certified for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Plan {
    /// `A` (s): the latest age of the reading at which the command may start, a whole
    /// number of world steps.
    pub age: f64,
    /// `E` (s): how much longer than the hold `H` the command stays in force once started:
    /// when the next command may come later than this one (its reading answered at a
    /// larger age, or real time's scheduling), as much as `max_age` leaves, so that
    /// `A + E <= max_age` and the window `A + H + E` is one the validation checked.
    pub extra: f64,
    pub certificate: Certificate,
    /// The age exceeds what the filter is built for: the agent brakes.
    pub stale: bool,
}

/// What the agent measures of its readings' ages.
#[derive(Debug, Clone)]
pub(crate) struct AgePlanner {
    /// World step (s) and steps per hold.
    dt: f64,
    hold_steps: u64,
    max_age: f64,
    clock: Clock,
    delays: VecDeque<f64>,
    /// The largest of `delays` (s).
    largest: f64,
}

impl AgePlanner {
    pub fn new(dt: f64, hold_steps: u64, max_age: f64, clock: Clock) -> Self {
        Self { dt, hold_steps, max_age, clock, delays: VecDeque::with_capacity(DELAYS_KEPT), largest: 0.0 }
    }

    /// The longest a command may be in force (world steps): the largest age accepted plus
    /// the hold.
    pub fn longest(&self) -> u64 {
        self.steps(self.max_age) + self.hold_steps
    }

    /// Whole world steps covering `seconds` (a hair of rounding is no step).
    fn steps(&self, seconds: f64) -> u64 {
        (seconds / self.dt - 1e-6).ceil().max(0.0) as u64
    }

    /// Remembers how long `reading` took to reach the agent at `now` (s) and returns the
    /// largest of those kept: the way back's delay taken. The largest is kept as they
    /// come and recomputed only when it leaves the window (once per step would cost as
    /// much as the filter).
    fn remember(&mut self, reading: &SensorReading, now: f64) -> f64 {
        let sent = if matches!(self.clock, Clock::Lockstep) { reading.time } else { reading.sent_time };
        let up = (now - sent).max(0.0);
        if self.delays.len() == DELAYS_KEPT {
            let gone = self.delays.pop_front().unwrap_or(0.0);
            if gone >= self.largest && self.largest > 0.0 {
                self.largest = self.delays.iter().cloned().fold(0.0, f64::max);
            }
        }
        self.delays.push_back(up);
        self.largest = self.largest.max(up);
        self.largest
    }

    /// The plan for the command answering `reading` as the agent answers at `now`
    /// (simulated s).
    pub fn plan(&mut self, reading: &SensorReading, now: f64) -> Plan {
        let down = self.remember(reading, now);
        let slack = if matches!(self.clock, Clock::Lockstep) { 0.0 } else { REALTIME_SLACK * self.hold_steps as f64 * self.dt };
        let own = (now - reading.time).max(0.0);
        if own == 0.0 && down == 0.0 && slack == 0.0 {
            // Lockstep on a perfect link, every step of the paper run: nothing to round.
            let certificate = Certificate { start_by: reading.step, valid_until: reading.step + self.hold_steps };
            return Plan { age: 0.0, extra: 0.0, certificate, stale: false };
        }
        let age_steps = self.steps(own + down + slack);
        let age = age_steps as f64 * self.dt;
        let stale = age > self.max_age + 1e-9;
        // The next command answers a reading one hold later at an age of up to `down` on the
        // way there and back, so it may start `down - own + slack` after this one's hold.
        let budget = self.steps(self.max_age).saturating_sub(age_steps);
        let extra_steps = self.steps(down - own + slack).min(budget);
        let start_by = reading.step + age_steps;
        let certificate = Certificate { start_by, valid_until: start_by + self.hold_steps + extra_steps };
        Plan { age, extra: extra_steps as f64 * self.dt, certificate, stale }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(step: u64, time: f64, sent: f64) -> SensorReading {
        let mut r = SensorReading::empty(1, step, time, 0.0);
        r.sent_time = sent;
        r
    }

    #[test]
    fn lockstep_on_a_perfect_link_starts_at_once_and_holds_one_period() {
        let mut p = AgePlanner::new(1e-4, 10, 0.05, Clock::Lockstep);
        let plan = p.plan(&reading(30, 3e-3, 3e-3), 3e-3);
        assert_eq!(plan, Plan { age: 0.0, extra: 0.0, certificate: Certificate { start_by: 30, valid_until: 40 }, stale: false });
    }

    #[test]
    fn a_delayed_link_plans_for_the_largest_recent_delay_both_ways() {
        let mut p = AgePlanner::new(1e-3, 10, 0.05, Clock::Lockstep);
        // Readings 5, 8 and 3 ms old when answered: the way back is taken to be up to 8 ms.
        for (k, up) in [(0, 5), (10, 8), (20, 3)] {
            let t = k as f64 * 1e-3;
            let s = t + up as f64 * 1e-3;
            let plan = p.plan(&reading(k, t, s), s);
            let want = if k == 0 { 10 } else { up + 8 };
            assert_eq!(plan.certificate.start_by, k + want, "reading {k}");
            // Answered 5 ms sooner than the 8 ms the next may take: in force 5 ms longer.
            let extra = if k == 20 { 5 } else { 0 };
            assert_eq!(plan.certificate.valid_until, plan.certificate.start_by + 10 + extra, "reading {k}");
            assert!((plan.extra - extra as f64 * 1e-3).abs() < 1e-12);
            assert!((plan.age - want as f64 * 1e-3).abs() < 1e-12 && !plan.stale);
        }
        // A reading 60 ms old is beyond the 50 ms the filter is built for.
        assert!(p.plan(&reading(100, 0.1, 0.16), 0.16).stale);
        assert_eq!(p.longest(), 50 + 10);
    }

    #[test]
    fn the_down_link_delay_is_the_largest_of_the_last_32_up_link_delays() {
        let mut p = AgePlanner::new(1e-3, 10, 1.0, Clock::Lockstep);
        let mut seen = Vec::new();
        // A delay pattern with repeated and departing maxima.
        for k in 0..200u64 {
            let up = ((k * 37 % 23) as f64 + if k % 50 == 7 { 40.0 } else { 0.0 }) * 1e-3;
            let t = k as f64 * 1e-3;
            seen.push((t + up) - t);
            let got = p.remember(&reading(k, t, t + up), t + up);
            let want = seen.iter().rev().take(DELAYS_KEPT).cloned().fold(0.0, f64::max);
            assert_eq!(got, want, "reading {k}");
        }
    }

    #[test]
    fn real_time_adds_the_agents_own_delay_and_slack() {
        let mut p = AgePlanner::new(1e-4, 100, 0.05, Clock::Realtime { speed: 1.0, answer: Default::default() });
        // Sampled and sent at 1.0 s, answered at 1.003 s: 3 ms there (the way out and the
        // agent's work), as much back, plus half a 10 ms hold.
        let plan = p.plan(&reading(10_000, 1.0, 1.0), 1.003);
        assert_eq!(plan.certificate.start_by, 10_000 + 110);
        assert!((plan.age - 11e-3).abs() < 1e-12);
        // The next may start half a hold later still: in force 5 ms past the hold (the
        // 50 ms max_age leaves room).
        assert_eq!(plan.certificate.valid_until, 10_000 + 110 + 100 + 50);
    }
}
