//! How old a reading will be when its command starts, and the window the command is
//! certified for: the agent knows when the reading was sampled (`time`), when it was
//! handed over to the agent (`sent_time`: later than `time` by a link's delay) and its
//! own clock as it answers (`now`: in lockstep `sent_time`; in real time the world's
//! publish stamp plus the wall time since). Its command starts the way back later: in
//! both clocks a command is on its robot when published, and then the link's delay on
//! the command path. That delay it takes to be at most the largest link delay of its
//! last readings (`sent_time - time`), a link being alike both ways, and no less than
//! their smoothed mean and four mean deviations (TCP's bound on its next round trip,
//! RFC 6298), which a few readings or a calm spell leave above the largest. In real time
//! half a hold of slack covers what the clocks cannot tell (the transit, the agent's
//! work, the world's lateness); the agent's own wait for its timer is part of its
//! reading's age, not of the way back. The command states the latest step it may start
//! at and the step it expires at ([`Certificate`]); the world refuses it later and
//! brakes the robot when it expires, so a wrong guess costs a brake, never a command
//! acting outside its certificate (a braked robot is still no escape from a body that
//! does not give way, the target's or an obstacle's: the guess should be generous).
//!
//! A reading older than `[safety] max_age` (what validation checked the range for) is
//! *stale*: flagged, and certified at its own age for as long as the filter can certify
//! anything at that age ([`FilterParams::oldest_certifiable`]); beyond that the agent
//! brakes. Braking blindly on every stale reading would leave the robot standing in the
//! way of a body that does not give way (the target, an obstacle).
//!
//! [`FilterParams::oldest_certifiable`]: enclose_common::safety::FilterParams::oldest_certifiable

use enclose_common::clock::{Clock, REALTIME_SLACK};
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::safety::Certificate;
use std::collections::VecDeque;

/// Readings whose link delay is remembered for the way back's bound: for delays alike
/// and independent, the next one exceeds the largest of the last N with chance
/// `1 / (N + 1)` (32 readings left 3% of the commands late on a jittered link).
const DELAYS_KEPT: usize = 1023;

/// The window a command answering one reading is planned and certified for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Plan {
    /// `A` (s): the latest age of the reading at which the command may start, a whole
    /// number of world steps.
    pub age: f64,
    /// `E` (s): how much longer than the hold `H` the command stays in force once started:
    /// when the next command may come later than this one (its reading answered at a
    /// larger age, or real time's scheduling), as much as `max_age` leaves, so that
    /// `A + E <= max_age` and the window `A + H + E` is one the validation checked (none
    /// for a stale command).
    pub extra: f64,
    pub certificate: Certificate,
    /// The age exceeds `max_age`: flagged, and certified at that age with no extension.
    pub stale: bool,
    /// The age exceeds what any command can be certified for: the agent brakes.
    pub uncertifiable: bool,
}

/// The largest of the last [`DELAYS_KEPT`] values pushed: a monotonic queue of the values
/// that may yet be the largest (each larger than every later one), so a push costs
/// O(1) amortised however the values fall or rise.
#[derive(Debug, Clone)]
struct RecentMax {
    /// (push number, value), values decreasing from the front.
    candidates: VecDeque<(u64, f64)>,
    pushed: u64,
}

impl RecentMax {
    fn new() -> Self {
        Self { candidates: VecDeque::new(), pushed: 0 }
    }

    /// Pushes `x` (>= 0) and returns the largest of the last [`DELAYS_KEPT`].
    fn push(&mut self, x: f64) -> f64 {
        while self.candidates.back().is_some_and(|&(_, y)| y <= x) {
            self.candidates.pop_back();
        }
        self.candidates.push_back((self.pushed, x));
        self.pushed += 1;
        while self.candidates.front().is_some_and(|&(k, _)| k + (DELAYS_KEPT as u64) < self.pushed) {
            self.candidates.pop_front();
        }
        self.candidates.front().map_or(x, |&(_, y)| y)
    }
}

/// A link delay's smoothed mean and mean deviation, as TCP's retransmission timer keeps
/// the round trip's (RFC 6298: gains 1/8 and 1/4, the bound mean + 4 deviations).
#[derive(Debug, Clone, Copy, Default)]
struct Smoothed {
    mean: f64,
    deviation: f64,
    started: bool,
}

impl Smoothed {
    /// Takes in the delay `x` (s) and returns the bound on the next.
    fn bound(&mut self, x: f64) -> f64 {
        if self.started {
            self.deviation += 0.25 * ((self.mean - x).abs() - self.deviation);
            self.mean += 0.125 * (x - self.mean);
        } else {
            (self.mean, self.deviation, self.started) = (x, 0.5 * x, true);
        }
        self.mean + 4.0 * self.deviation
    }
}

/// What the agent measures of its readings' ages.
#[derive(Debug, Clone)]
pub(crate) struct AgePlanner {
    /// World step (s) and steps per hold.
    dt: f64,
    hold_steps: u64,
    max_age: f64,
    /// The oldest age any command is certified at (s), at least `max_age`.
    limit: f64,
    clock: Clock,
    /// Readings' ages as answered (`now - time`).
    ages: RecentMax,
    /// Readings' link delays (`sent_time - time`): the way back's delay taken.
    links: RecentMax,
    /// The smoothed link delay and its deviation (s).
    jitter: Smoothed,
}

impl AgePlanner {
    pub fn new(dt: f64, hold_steps: u64, max_age: f64, clock: Clock) -> Self {
        Self { dt, hold_steps, max_age, limit: max_age, clock, ages: RecentMax::new(), links: RecentMax::new(), jitter: Smoothed::default() }
    }

    /// The same planner certifying stale readings up to `limit` (s) old (it never goes
    /// below `max_age`).
    pub fn with_limit(self, limit: f64) -> Self {
        Self { limit: limit.max(self.max_age), ..self }
    }

    /// The longest a command may be in force (world steps): the largest age certified
    /// plus the hold.
    pub fn longest(&self) -> u64 {
        self.within(self.limit) + self.hold_steps
    }

    /// Whole world steps covering `seconds` (a hair of rounding is no step).
    fn steps(&self, seconds: f64) -> u64 {
        (seconds / self.dt - 1e-6).ceil().max(0.0) as u64
    }

    /// Whole world steps within `seconds` (a hair of rounding short is a step).
    fn within(&self, seconds: f64) -> u64 {
        (seconds / self.dt + 1e-6).floor().max(0.0) as u64
    }

    /// The plan for the command answering `reading` as the agent answers at `now`
    /// (simulated s).
    pub fn plan(&mut self, reading: &SensorReading, now: f64) -> Plan {
        let own = (now - reading.time).max(0.0);
        let oldest = self.ages.push(own);
        let link = (reading.sent_time - reading.time).max(0.0);
        // The way back: the largest recent delay, and no less than the smoothed delay and
        // four deviations (a few readings, or a calm spell, are no bound on the next).
        let back = self.links.push(link).max(self.jitter.bound(link));
        let slack = if matches!(self.clock, Clock::Lockstep) { 0.0 } else { REALTIME_SLACK * self.hold_steps as f64 * self.dt };
        if own == 0.0 && back == 0.0 && slack == 0.0 {
            // Lockstep on a perfect link, every step of the paper run: nothing to round.
            let certificate = Certificate { start_by: reading.step, valid_until: reading.step + self.hold_steps };
            return Plan { age: 0.0, extra: 0.0, certificate, stale: false, uncertifiable: false };
        }
        let age_steps = self.steps(own + back + slack);
        let age = age_steps as f64 * self.dt;
        let stale = age > self.max_age + 1e-9;
        let uncertifiable = age_steps > self.within(self.limit);
        // The next command answers a reading one hold later at an age of up to `oldest`
        // (and real time's slack), so it may start `oldest - own + slack` after this one's
        // hold: within what `max_age` leaves (a stale command: nothing, as a longer window
        // leaves a robot less speed against what may come from beyond the range).
        let budget = self.within(self.max_age).saturating_sub(age_steps);
        let extra_steps = self.steps(oldest - own + slack).min(budget);
        let start_by = reading.step + age_steps;
        let certificate = Certificate { start_by, valid_until: start_by + self.hold_steps + extra_steps };
        Plan { age, extra: extra_steps as f64 * self.dt, certificate, stale, uncertifiable }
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
        let certificate = Certificate { start_by: 30, valid_until: 40 };
        assert_eq!(plan, Plan { age: 0.0, extra: 0.0, certificate, stale: false, uncertifiable: false });
    }

    /// Steps of 0.1 ms: a jittered link's delays of 3.0 to 7.0 ms, in an order that
    /// repeats every 41 readings.
    fn jittered(k: u64) -> f64 {
        (30 + (k * 37) % 41) as f64 * 1e-4
    }

    #[test]
    fn a_jittered_link_leaves_no_command_late_from_the_first_reading_on() {
        let mut p = AgePlanner::new(1e-4, 100, 0.05, Clock::Lockstep);
        for k in 0..3000u64 {
            let t = k as f64 * 0.01;
            let up = jittered(k);
            let plan = p.plan(&reading(k * 100, t, t + up), t + up);
            // The command goes back over the same link, answered at once on arrival.
            let back = jittered(k * 7 + 3);
            let arrives = k * 100 + ((up + back) / 1e-4).round() as u64;
            assert!(arrives <= plan.certificate.start_by, "reading {k}: the command would be late: {plan:?}");
            assert!(!plan.stale, "reading {k}: {plan:?}");
            if k > 100 {
                // Not needlessly old: the way back taken stays under the 7 ms largest delay
                // and three times the 2 ms jitter, 13 ms.
                assert!(plan.age <= up + 13e-3 + 1e-9, "reading {k}: {plan:?}");
            }
        }
    }

    #[test]
    fn a_delay_once_seen_stays_planned_for_a_thousand_readings() {
        let mut p = AgePlanner::new(1e-3, 10, 0.2, Clock::Lockstep);
        let plan_at = |p: &mut AgePlanner, k: u64, up_ms: u64| {
            let t = k as f64 * 0.01;
            let s = t + up_ms as f64 * 1e-3;
            p.plan(&reading(k * 10, t, s), s)
        };
        for k in 0..100 {
            plan_at(&mut p, k, 5);
        }
        // One reading 40 ms late: for the next 1 022 readings the way back may be 40 ms.
        plan_at(&mut p, 100, 40);
        for k in 101..1123 {
            let plan = plan_at(&mut p, k, 5);
            assert_eq!(plan.certificate.start_by, k * 10 + 5 + 40, "reading {k}");
        }
        // Then it is forgotten: 5 ms each way (the smoothed bound has long settled).
        let plan = plan_at(&mut p, 1123, 5);
        assert_eq!(plan.certificate.start_by, 1123 * 10 + 5 + 5);
        // 60 ms there and 67 ms back (the smoothed bound jumps) is within the 200 ms planned
        // for; 150 ms there is not, and beyond what anything is certified at (the limit,
        // here max_age).
        assert!(!plan_at(&mut p, 1124, 60).stale);
        let plan = plan_at(&mut p, 1125, 150);
        assert!(plan.stale && plan.uncertifiable, "{plan:?}");
        assert_eq!(p.longest(), 200 + 10);
    }

    #[test]
    fn the_first_readings_plan_for_more_than_their_delays() {
        let mut p = AgePlanner::new(1e-3, 10, 0.05, Clock::Lockstep);
        // One reading 5 ms old: the way back is bounded by 5 ms and four deviations of
        // half of it, 15 ms, not by the 5 ms seen.
        let plan = p.plan(&reading(0, 0.0, 0.005), 0.005);
        assert_eq!(plan.certificate.start_by, 5 + 15);
        // The next comes 8 ms old: mean 5.375 ms, deviation 2.5 + (3 - 2.5) / 4 = 2.625 ms,
        // the bound 15.875 ms: 16 steps.
        let plan = p.plan(&reading(10, 0.01, 0.018), 0.018);
        assert_eq!(plan.certificate.start_by, 10 + 8 + 16);
    }

    #[test]
    fn a_stale_reading_is_certified_at_its_own_age_up_to_the_limit() {
        let mut p = AgePlanner::new(1e-3, 10, 0.015, Clock::Lockstep).with_limit(0.0375);
        // 0.0375 s holds 37 whole steps: the limit admits 37.
        assert_eq!(p.longest(), 37 + 10);
        // A link of 14 and 12 ms in turn: the last reading 12 ms old, the way back 14 ms or
        // the smoothed 13 ms and four deviations of about 1 ms: about 29 ms at the start,
        // stale, certified; in force for its hold, though the next may come 2 ms older.
        let mut plan = None;
        for k in 0..200u64 {
            let (t, up) = (k as f64 * 0.01, if k % 2 == 0 { 0.014 } else { 0.012 });
            plan = Some(p.plan(&reading(k * 10, t, t + up), t + up));
        }
        let plan = plan.unwrap();
        assert!(plan.stale && !plan.uncertifiable, "{plan:?}");
        let age = plan.certificate.start_by - 1990;
        assert!((12 + 14..=12 + 18).contains(&age), "{plan:?}");
        assert_eq!(plan.certificate.valid_until, plan.certificate.start_by + 10, "{plan:?}");
        // 20 ms there and its bound back (21 ms): 41 ms, older than anything is certified at.
        let plan = p.plan(&reading(2000, 2.0, 2.02), 2.02);
        assert!(plan.stale && plan.uncertifiable, "{plan:?}");
        // A limit below max_age is max_age.
        assert_eq!(AgePlanner::new(1e-3, 10, 0.015, Clock::Lockstep).with_limit(0.001).longest(), 15 + 10);
    }

    #[test]
    fn the_largest_recent_delay_is_the_largest_of_those_kept() {
        let mut p = RecentMax::new();
        let mut seen = Vec::new();
        // Falling runs (a queue draining: the largest leaves at every push), repeated
        // values, rises and spikes, over several windows.
        for k in 0..5000u64 {
            let phase = k % 1500;
            let base = if phase < 700 { (1500 - phase) as f64 } else { (k * 37 % 23) as f64 };
            let up = (base + if k % 50 == 7 { 4000.0 } else { 0.0 }) * 1e-5;
            seen.push(up);
            let got = p.push(up);
            let want = seen.iter().rev().take(DELAYS_KEPT).cloned().fold(0.0, f64::max);
            assert_eq!(got, want, "reading {k}");
        }
        assert!(p.candidates.len() <= DELAYS_KEPT);
    }

    #[test]
    fn real_time_adds_the_agents_own_delay_and_slack_and_the_links_delay_back() {
        let mut p = AgePlanner::new(1e-4, 100, 0.05, Clock::Realtime { speed: 1.0, answer: Default::default() });
        // Sampled and sent at 1.0 s, answered at 1.003 s: 3 ms (the transit, the wait for
        // the agent's timer, its work), no link delay back, half a 10 ms hold of slack.
        let plan = p.plan(&reading(10_000, 1.0, 1.0), 1.003);
        assert_eq!(plan.certificate.start_by, 10_000 + 80);
        assert!((plan.age - 8e-3).abs() < 1e-12);
        // The next may start half a hold later still: in force 5 ms past the hold (the
        // 50 ms max_age leaves room).
        assert_eq!(plan.certificate.valid_until, 10_000 + 80 + 100 + 50);
        // Then a link of 5 ms: sampled at 1.01 s, handed over at 1.015 s, answered at
        // 1.016 s: 6 ms old; back 5 ms, or the smoothed bound, a mean of 0.625 ms and four
        // deviations of 1.25 ms: 5.625 ms; 5 ms of slack: 16.625 ms.
        let plan = p.plan(&reading(10_100, 1.01, 1.015), 1.016);
        assert_eq!(plan.certificate.start_by, 10_100 + 167);
        // No reading so far was older as answered: in force the slack past the hold.
        assert_eq!(plan.certificate.valid_until, plan.certificate.start_by + 100 + 50);
        assert!(!plan.stale);
    }
}
