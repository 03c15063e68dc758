//! The real-time loop (`--clock realtime[,speed=X][,answer=...]`): the world integrates against the
//! wall clock at X times real time and never waits for an agent. At each control instant
//! it senses and publishes every robot's reading; a command takes effect at the step its
//! arrival falls in (zero-order hold until the next one); a robot whose commands stop
//! coming gets the fallback after [`WATCHDOG_PERIODS`] control periods. Every step is
//! still integrated exactly and sent to the monitor.
//!
//! Under link faults (`--link`) a reading reaches its agent, and a command its robot, later
//! by the link's delay (or never), drawn as in lockstep.
//!
//! The world sleeps between control instants (a plain `thread::sleep`: a high-resolution
//! timer, where an iceoryx2 listener's timed wait rounds up to the kernel's tick, 4 ms
//! here) and integrates the steps due at each wake. A command is on its robot the moment
//! it is published in shared memory, so its arrival is its publish stamp on the
//! machine's one clock, not the moment the world looks.
//!
//! Measured (in the report's `timing`): per robot the sensor-to-actuation latency (the
//! reading's sampling to its command taking effect), deadline misses (a control period
//! with no fresh command) and stale commands; the world's lateness at its control
//! instants against the wall-clock schedule (its tick jitter).

use crate::bookkeeping::{close_out, write_status, Ledger, Progress};
use crate::hops::{Hop, StepClock};
use crate::link_faults::LinkLines;
use crate::loop_types::{Flow, Link, RunOptions};
use crate::sim::{Applied, World};
use enclose_common::clock::Answer;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::{ByRobot, RobotId};
use enclose_truth::world_to_monitor::{Quantiles, RealtimeTiming, RobotTiming, RunReport};
use hdrhistogram::Histogram;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

// The watchdog's public path; it lives in crate::loop_types, shared with the faulted
// lockstep step.
pub use crate::loop_types::WATCHDOG_PERIODS;

/// Control instants whose publish time is kept for the latency of late commands.
const PUBLISHED_KEPT: usize = 4096;

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds")
}

fn quantiles(h: &Histogram<u64>) -> Quantiles {
    let ms = |ns: u64| ns as f64 / 1e6;
    if h.is_empty() {
        return Quantiles::default();
    }
    Quantiles { count: h.len(), p50: ms(h.value_at_quantile(0.5)), p99: ms(h.value_at_quantile(0.99)), max: ms(h.max()) }
}

/// A command that arrived, waiting for the step its arrival falls in.
#[derive(Debug, Clone, Copy)]
struct Arrived {
    effective: u64,
    command: Command,
    at: Instant,
}

/// One robot's actuation and its measurements.
struct Actuator {
    pending: VecDeque<Arrived>,
    /// Reading step of the newest command accepted (pending or applied).
    newest: Option<u64>,
    /// Step the last command took effect.
    last_fresh: Option<u64>,
    fresh_in_period: bool,
    applied: u64,
    latency: Histogram<u64>,
    latency_wall: Histogram<u64>,
    misses: u64,
    periods: u64,
    stale: u64,
    first: Option<u64>,
}

impl Actuator {
    fn new() -> Self {
        Self {
            pending: VecDeque::new(),
            newest: None,
            last_fresh: None,
            fresh_in_period: false,
            applied: 0,
            latency: histogram(),
            latency_wall: histogram(),
            misses: 0,
            periods: 0,
            stale: 0,
            first: None,
        }
    }
}

/// The wall-clock schedule: step `k` is due `k dt / speed` after the start.
struct Schedule {
    start: Instant,
    /// `start` on the system clock that stamps commands (ns since the Unix epoch).
    start_wall_ns: u64,
    /// Wall seconds per step.
    per_step: f64,
}

impl Schedule {
    /// The schedule of a run whose step `first` is due now.
    fn new(first: u64, per_step: f64) -> Self {
        let (now, wall) = (Instant::now(), enclose_common::logging::wall_ns());
        let behind = Duration::from_secs_f64(first as f64 * per_step);
        Self { start: now - behind, start_wall_ns: wall.saturating_sub(behind.as_nanos() as u64), per_step }
    }

    /// When a command stamped `sent_ns` reached its robot: its publish stamp, never
    /// before the start nor after `received` (when the world took it); `received` for an
    /// unknown stamp (0: an agent on another host before its bridge knew the clocks).
    fn arrival(&self, sent_ns: u64, received: Instant) -> Instant {
        if sent_ns == 0 {
            return received;
        }
        (self.start + Duration::from_nanos(sent_ns.saturating_sub(self.start_wall_ns))).min(received)
    }

    fn due(&self, step: u64) -> Instant {
        self.start + Duration::from_secs_f64(step as f64 * self.per_step)
    }

    /// The step the instant `at` falls in (the first not due before it).
    fn step_at(&self, at: Instant) -> u64 {
        (at.saturating_duration_since(self.start).as_secs_f64() / self.per_step).ceil() as u64
    }

    /// The last step due by `at`.
    fn due_by(&self, at: Instant) -> u64 {
        (at.saturating_duration_since(self.start).as_secs_f64() / self.per_step).floor() as u64
    }
}

/// Everything the loop keeps besides the world.
struct Loop<'a> {
    options: &'a RunOptions,
    schedule: Schedule,
    robots: Vec<Actuator>,
    applied: Vec<Applied>,
    last_valid: Vec<Option<(f64, f64, u64)>>,
    ledger: Ledger,
    /// (control step, wall instant of its readings' publish), oldest first.
    published: VecDeque<(u64, Instant)>,
    lateness: Histogram<u64>,
    inbox: Vec<Command>,
    readings: Vec<SensorReading>,
    /// Link faults: the delay lines (none: a perfect link).
    lines: Option<LinkLines>,
    /// Readings whose link delay ends at the current step.
    due: Vec<SensorReading>,
    period_steps: u64,
    dt: f64,
}

impl Loop<'_> {
    /// Takes in the commands that arrived, each effective from the step its arrival falls
    /// in (never before the current step).
    fn take_in(&mut self, link: &mut dyn Link, world: &World) -> anyhow::Result<Flow> {
        self.inbox.clear();
        let flow = link.poll_commands(&mut self.inbox)?;
        let now = Instant::now();
        let n = self.robots.len();
        for c in std::mem::take(&mut self.inbox) {
            let Some(robot) = c.robot_id().filter(|id| id.index() < n) else {
                self.ledger.drop_message("unknown_robot");
                continue;
            };
            // Everything but the step is checked as in lockstep; the step must be a
            // control instant published, newer than the robot's last accepted answer.
            if let Some(kind) = c.refusal(robot, c.step) {
                self.ledger.drop_message(kind);
                continue;
            }
            let published = self.published.back().is_some_and(|&(k, _)| c.step <= k) && c.step.is_multiple_of(self.period_steps);
            let a = self.robots.of_mut(robot);
            if !published {
                self.ledger.drop_message("wrong_step");
            } else if a.newest.is_some_and(|k| c.step <= k) {
                a.stale += 1;
                self.ledger.drop_message("stale_command");
            } else {
                a.newest = Some(c.step);
                let at = self.schedule.arrival(c.sent_ns, now);
                // Never before the first step not yet integrated.
                let arrived = self.schedule.step_at(at).max(world.step());
                // Then the link's delay, or its loss.
                let Some(effective) = self.lines.as_mut().map_or(Some(arrived), |l| l.delay_command(robot, arrived)) else { continue };
                a.pending.push_back(Arrived { effective, command: c, at });
            }
        }
        Ok(flow)
    }

    /// The wall instant robot readings of control step `k` were published, if still kept.
    fn published_at(&self, k: u64) -> Option<Instant> {
        let i = self.published.binary_search_by_key(&k, |&(s, _)| s).ok()?;
        Some(self.published[i].1)
    }

    /// What each robot gets over step `step`: a command whose arrival falls in it, the
    /// one held, or, past the watchdog, the fallback.
    fn actuate(&mut self, world: &World, step: u64) {
        let watchdog = WATCHDOG_PERIODS * self.period_steps;
        for robot in RobotId::all(self.robots.len()) {
            let i = robot.index();
            let mut newest = None;
            while self.robots[i].pending.front().is_some_and(|p| p.effective <= step) {
                newest = self.robots[i].pending.pop_front();
            }
            // Later than certified: refused, the robot keeps what it has until that expires.
            if newest.is_some_and(|p| p.command.late_at(step)) {
                self.ledger.drop_message("late_command");
                newest = None;
            }
            if let Some(p) = newest {
                let sampled = self.published_at(p.command.step);
                let a = &mut self.robots[i];
                a.applied += 1;
                a.last_fresh = Some(step);
                a.fresh_in_period = true;
                a.first.get_or_insert(step);
                a.latency.saturating_record(((step - p.command.step) as f64 * self.dt * 1e9) as u64 + 1);
                if let Some(at) = sampled {
                    a.latency_wall.saturating_record(p.at.saturating_duration_since(at).as_nanos() as u64 + 1);
                }
                self.ledger.resume(robot, step);
                let c = world.saturate(robot, p.command);
                self.last_valid[i] = Some((c.v, c.omega, step));
                self.applied[i] = Applied::Command(c);
            } else if matches!(self.applied[i], Applied::Command(c) if c.expired_at(step)) {
                self.ledger.stop(robot, step, "expired");
                self.applied[i] = self.options.fallback.applied(self.last_valid[i], step, self.dt);
            } else if self.robots[i].last_fresh.map_or(step > watchdog, |f| step - f > watchdog) {
                // Past the watchdog since its last command, or since the start without any:
                // a robot whose agent never answers is a missed deadline, not one at rest.
                self.ledger.stop(robot, step, "deadline");
                self.applied[i] = self.options.fallback.applied(self.last_valid[i], step, self.dt);
            }
        }
    }

    /// Publishes the readings whose link delay ends at `step` (under link faults).
    fn deliver(&mut self, link: &mut dyn Link, step: u64) -> anyhow::Result<Flow> {
        let Some(lines) = self.lines.as_mut() else { return Ok(Flow::Continue) };
        self.due.clear();
        lines.due_readings(step, &mut self.due);
        if self.due.is_empty() {
            return Ok(Flow::Continue);
        }
        link.send_readings(&self.due)
    }

    /// The next step the world must be awake at: the next control instant from `step`
    /// or, under link faults, the next reading due, if sooner.
    fn next_wake(&self, step: u64) -> u64 {
        let instant = step.next_multiple_of(self.period_steps);
        self.lines.as_ref().and_then(LinkLines::next_reading_due).map_or(instant, |due| instant.min(due.max(step)))
    }

    /// A control instant: deadline misses counted, every reading published (under link
    /// faults: handed to the reading path).
    fn control_instant(&mut self, world: &mut World, link: &mut dyn Link, clock: &mut StepClock, step: u64) -> anyhow::Result<Flow> {
        if step > 0 {
            for a in self.robots.iter_mut().filter(|a| a.first.is_some()) {
                a.periods += 1;
                a.misses += u64::from(!a.fresh_in_period);
                a.fresh_in_period = false;
            }
        }
        world.sense_all(&mut self.readings);
        clock.lap(Hop::Sense);
        let now = Instant::now();
        let flow = match self.lines.as_mut() {
            Some(lines) => {
                lines.send_readings(&self.readings, step);
                Flow::Continue
            }
            None => link.send_readings(&self.readings)?,
        };
        clock.lap(Hop::ReadingsOut);
        self.lateness.saturating_record(now.saturating_duration_since(self.schedule.due(step)).as_nanos() as u64 + 1);
        if self.published.len() == PUBLISHED_KEPT {
            self.published.pop_front();
        }
        self.published.push_back((step, now));
        Ok(flow)
    }

    /// The timing of a run at `speed` whose agents answered as `answer` says.
    fn timing(&self, speed: f64, answer: Answer, control_period: f64) -> RealtimeTiming {
        let (mut all, mut all_wall) = (histogram(), histogram());
        for a in &self.robots {
            let _ = all.add(&a.latency);
            let _ = all_wall.add(&a.latency_wall);
        }
        let mut latency_histogram = Vec::new();
        if !all.is_empty() {
            // Bins of a tenth of the control period, up to the largest latency.
            let bin = ((control_period * 1e9 / 10.0) as u64).max(1);
            latency_histogram = all.iter_linear(bin).map(|v| (v.value_iterated_to() as f64 / 1e6, v.count_since_last_iteration())).collect();
        }
        RealtimeTiming {
            speed,
            control_period,
            answer,
            watchdog_periods: WATCHDOG_PERIODS,
            tick_lateness_ms: quantiles(&self.lateness),
            latency_ms: quantiles(&all),
            latency_wall_ms: quantiles(&all_wall),
            robots: self
                .robots
                .by_robot()
                .map(|(robot, a)| RobotTiming {
                    robot: robot.get(),
                    commands_applied: a.applied,
                    latency_ms: quantiles(&a.latency),
                    latency_wall_ms: quantiles(&a.latency_wall),
                    deadline_misses: a.misses,
                    periods: a.periods,
                    stale_commands: a.stale,
                    first_command_s: a.first.map(|k| k as f64 * self.dt),
                })
                .collect(),
            latency_histogram,
        }
    }
}

/// Runs the scenario against the wall clock at `speed` times real time, from the world's
/// current step; returns the report (also handed to [`Link::finish`]). Each turn takes in
/// the commands that arrived, runs the steps that are due, reports progress and sleeps
/// until the next control instant.
pub fn run(world: &mut World, link: &mut dyn Link, options: &RunOptions, speed: f64) -> anyhow::Result<RunReport> {
    let mut rt = Realtime::start(world, options, speed);
    loop {
        if rt.lp.take_in(link, world)? == Flow::Stop || rt.run_due_steps(world, link)? == Flow::Stop {
            break;
        }
        rt.report_progress(world);
        rt.sleep_until_next(world);
    }
    rt.finish(world, link)
}

/// The real-time loop's state beside the world: the [`Loop`] of actuators, schedule and
/// bookkeeping, and what the driver keeps (the step clock, the frame, progress).
struct Realtime<'a> {
    lp: Loop<'a>,
    speed: f64,
    first_step: u64,
    last: u64,
    started: Instant,
    clock: StepClock,
    frame: enclose_truth::world_to_monitor::Frame,
    aborted: Option<String>,
    progress: Progress,
    last_print: Instant,
    last_status: Instant,
}

impl<'a> Realtime<'a> {
    fn start(world: &World, options: &'a RunOptions, speed: f64) -> Self {
        let s = world.scenario();
        let n = s.robot_count();
        let first_step = world.step();
        let started = Instant::now();
        let lp = Loop {
            options,
            schedule: Schedule::new(first_step, s.step / speed),
            robots: (0..n).map(|_| Actuator::new()).collect(),
            // Until its first command a robot stands still: not a fallback.
            applied: vec![Applied::Awaiting; n],
            last_valid: vec![None; n],
            ledger: Ledger::default(),
            published: VecDeque::with_capacity(PUBLISHED_KEPT),
            lateness: histogram(),
            inbox: Vec::with_capacity(4 * n),
            readings: Vec::with_capacity(n),
            lines: options.link.map(|spec| LinkLines::new(spec, n, s.step)),
            due: Vec::with_capacity(n),
            period_steps: s.steps_per_control(),
            dt: s.step,
        };
        let clock = options.timing.as_ref().map_or_else(StepClock::off, |(dir, detail)| StepClock::new(dir, *detail));
        let frame = world.frame(&lp.applied);
        Realtime {
            lp,
            speed,
            first_step,
            last: s.step_count(),
            started,
            clock,
            frame,
            aborted: None,
            progress: Progress::new(),
            last_print: started,
            last_status: started,
        }
    }

    /// Runs the steps through the control instant due next, if it is due (a late wake
    /// catches up one control period at a time, taking in commands in between). `Stop` when
    /// the run ends: its last step, a stop from the link, or a wild state.
    fn run_due_steps(&mut self, world: &mut World, link: &mut dyn Link) -> anyhow::Result<Flow> {
        let instant = self.lp.next_wake(world.step()).min(self.last);
        let due = self.lp.schedule.due_by(Instant::now()).min(instant);
        while world.step() <= due {
            if self.one_step(world, link)? == Flow::Stop {
                return Ok(Flow::Stop);
            }
        }
        Ok(Flow::Continue)
    }

    /// One world step: actuation, the control instant when there is one, the link's
    /// deliveries, the checks, the frame, the integration.
    fn one_step(&mut self, world: &mut World, link: &mut dyn Link) -> anyhow::Result<Flow> {
        let step = world.step();
        let (lp, clock) = (&mut self.lp, &mut self.clock);
        clock.start_step();
        lp.actuate(world, step);
        if world.scenario().is_control_step(step) && lp.control_instant(world, link, clock, step)? == Flow::Stop {
            return Ok(Flow::Stop);
        }
        if lp.deliver(link, step)? == Flow::Stop {
            return Ok(Flow::Stop);
        }
        if let Some(why) = world.wild_inputs(&lp.applied) {
            tracing::error!(step, "{why}: the run is stopped");
            self.aborted = Some(why);
        }
        clock.lap(Hop::Checks);
        world.frame_into(&lp.applied, &mut self.frame);
        if link.send_frame(&self.frame)? == Flow::Stop || self.aborted.is_some() {
            return Ok(Flow::Stop);
        }
        clock.lap(Hop::FrameOut);
        if step >= self.last {
            clock.end_step();
            return Ok(Flow::Stop);
        }
        world.advance(&lp.applied);
        clock.lap(Hop::Integrate);
        clock.end_step();
        if let Some(why) = world.wild_state() {
            tracing::error!(step = world.step(), "{why}: the run is stopped");
            self.aborted = Some(why);
            return Ok(Flow::Stop);
        }
        Ok(Flow::Continue)
    }

    /// The status file about every 50 ms, the progress line about once a second.
    fn report_progress(&mut self, world: &World) {
        if let Some(path) = self.lp.options.status_file.as_deref() {
            if self.last_status.elapsed() >= Duration::from_millis(50) {
                self.last_status = Instant::now();
                write_status(path, world, false);
            }
        }
        if self.lp.options.progress && self.last_print.elapsed() >= self.progress.every {
            self.last_print = Instant::now();
            self.progress.print(world, self.first_step, self.last, self.started);
        }
    }

    /// Sleeps until the next control instant is due (in slices, to notice a signal).
    fn sleep_until_next(&self, world: &World) {
        let next = self.lp.next_wake(world.step()).min(self.last);
        let wait = self.lp.schedule.due(next).saturating_duration_since(Instant::now());
        std::thread::sleep(wait.min(Duration::from_millis(50)));
    }

    /// The end of the run: closed out, its report made and handed to [`Link::finish`].
    fn finish(mut self, world: &World, link: &mut dyn Link) -> anyhow::Result<RunReport> {
        let options = self.lp.options;
        close_out(options, world, &mut self.clock, &self.progress, (self.first_step, self.last, self.started))?;
        let timing = self.lp.timing(self.speed, options.clock.answer().unwrap_or_default(), world.scenario().hold());
        let report = RunReport {
            steps: world.step(),
            fingerprint: world.fingerprint(),
            mode: options.mode.clone(),
            wall_seconds: self.started.elapsed().as_secs_f64(),
            fallback_steps: self.lp.ledger.fallback_steps,
            outages: self.lp.ledger.outages(),
            dropped: self.lp.ledger.dropped.kinds(),
            unmonitored_frames: link.unmonitored_frames(),
            resumed_from: Vec::new(),
            aborted: self.aborted,
            timing: Some(timing),
            link: self.lp.lines.as_ref().map(LinkLines::report),
        };
        link.finish(&report)?;
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_truth::scenario::paper_section4;
    use enclose_truth::world_to_monitor::Frame;

    /// Agents that never answer.
    struct Silent {
        frames: u64,
        fallbacks_at_end: u32,
    }

    impl Link for Silent {
        fn send_readings(&mut self, _: &[SensorReading]) -> anyhow::Result<Flow> {
            Ok(Flow::Continue)
        }
        fn collect_commands(&mut self, _: u64, _: &[Option<u64>], _: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
            unreachable!("a real-time world never collects")
        }
        fn poll_commands(&mut self, _: &mut Vec<Command>) -> anyhow::Result<Flow> {
            Ok(Flow::Continue)
        }
        fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
            self.frames += 1;
            self.fallbacks_at_end = f.robots.iter().map(|r| (r.fallback != 0) as u32).sum();
            Ok(Flow::Continue)
        }
        fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_command_arrives_at_its_stamp_within_the_run_and_an_unstamped_one_when_taken() {
        let s = Schedule::new(0, 0.01);
        let received = s.start + Duration::from_millis(30);
        let stamped = s.start_wall_ns + 10_000_000;
        assert_eq!(s.arrival(stamped, received), s.start + Duration::from_millis(10));
        assert_eq!(s.arrival(stamped + 50_000_000, received), received, "never after it was taken");
        assert_eq!(s.arrival(1, received), s.start, "never before the start");
        assert_eq!(s.arrival(0, received), received, "an unknown stamp: when taken");
    }

    #[test]
    fn robots_whose_agents_never_answer_miss_their_deadline() {
        let mut s = paper_section4();
        s.control_period = Some(0.01);
        s.duration = 0.1;
        let mut link = Silent { frames: 0, fallbacks_at_end: 0 };
        // 1000 steps at 100 times real time: 1 ms of wall time.
        let report = run(&mut World::new(s), &mut link, &RunOptions::default(), 100.0).unwrap();
        assert_eq!(link.frames, 1001, "every step integrated and sent");
        let watchdog = WATCHDOG_PERIODS * 100;
        assert_eq!(report.outages.len(), 5, "{:?}", report.outages);
        for o in &report.outages {
            assert_eq!((o.first_step, o.reason.as_str()), (watchdog + 1, "deadline"), "robot {}", o.robot);
        }
        assert_eq!(link.fallbacks_at_end, 5, "on the fallback at the end");
        assert_eq!(report.fallback_steps, 5 * (1000 - watchdog));
    }
}
