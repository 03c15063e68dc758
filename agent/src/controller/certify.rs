//! How old a reading will be when its command starts, and the window the command is
//! certified for: the agent knows when the reading was sampled (`time`), when the world
//! handed it over (`sent_time`: the up-link's delay) and its own clock as it answers;
//! the down-link's delay it takes to be at most the largest up-link delay of the last
//! readings. The command states the latest step it may start at and the step it expires
//! at ([`Certificate`]); the world refuses it later and brakes the robot when it expires,
//! so a wrong guess costs a brake, never a collision.

use enclose_common::clock::Clock;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::safety::Certificate;
use std::collections::VecDeque;

/// Readings whose up-link delay is remembered for the down-link's.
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
}

impl AgePlanner {
    pub fn new(dt: f64, hold_steps: u64, max_age: f64, clock: Clock) -> Self {
        Self { dt, hold_steps, max_age, clock, delays: VecDeque::with_capacity(DELAYS_KEPT) }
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

    /// The plan for the command answering `reading` as the agent answers at `now`
    /// (simulated s).
    pub fn plan(&mut self, reading: &SensorReading, now: f64) -> Plan {
        let up = (reading.sent_time - reading.time).max(0.0);
        if self.delays.len() == DELAYS_KEPT {
            self.delays.pop_front();
        }
        self.delays.push_back(up);
        let down = self.delays.iter().cloned().fold(0.0, f64::max);
        let slack = if matches!(self.clock, Clock::Lockstep) { 0.0 } else { REALTIME_SLACK * self.hold_steps as f64 * self.dt };
        let age_steps = self.steps((now - reading.time).max(0.0) + down + slack);
        let age = age_steps as f64 * self.dt;
        let stale = age > self.max_age + 1e-9;
        let start_by = reading.step + age_steps;
        Plan { age, certificate: Certificate { start_by, valid_until: start_by + self.hold_steps }, stale }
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
        assert_eq!(plan, Plan { age: 0.0, certificate: Certificate { start_by: 30, valid_until: 40 }, stale: false });
    }

    #[test]
    fn a_delayed_link_plans_for_the_largest_recent_delay_both_ways() {
        let mut p = AgePlanner::new(1e-3, 10, 0.05, Clock::Lockstep);
        // Up-link delays of 5, 8 and 3 ms: the down-link is taken to be up to 8 ms.
        for (k, up) in [(0, 5), (10, 8), (20, 3)] {
            let t = k as f64 * 1e-3;
            let s = t + up as f64 * 1e-3;
            let plan = p.plan(&reading(k, t, s), s);
            let want = if k == 0 { 10 } else { up + 8 };
            assert_eq!(plan.certificate.start_by, k + want, "reading {k}");
            assert_eq!(plan.certificate.valid_until, plan.certificate.start_by + 10);
            assert!((plan.age - want as f64 * 1e-3).abs() < 1e-12 && !plan.stale);
        }
        // A reading 60 ms old is beyond the 50 ms the filter is built for.
        assert!(p.plan(&reading(100, 0.1, 0.16), 0.16).stale);
        assert_eq!(p.longest(), 50 + 10);
    }

    #[test]
    fn real_time_adds_the_agents_own_delay_and_slack() {
        let mut p = AgePlanner::new(1e-4, 100, 0.05, Clock::Realtime { speed: 1.0 });
        // Sampled and sent at 1.0 s, answered at 1.003 s: 3 ms, plus half a 10 ms hold.
        let plan = p.plan(&reading(10_000, 1.0, 1.0), 1.003);
        assert_eq!(plan.certificate.start_by, 10_000 + 80);
        assert!((plan.age - 8e-3).abs() < 1e-12);
    }
}
