//! The agent's side of the iceoryx2 transport: find the run, take this robot's brief,
//! then answer each sensor reading with a command until the world ends the run.

use crate::{reading, Controller};
use anyhow::{bail, Context};
use enclose_bus::watch::WorldWatch;
use enclose_bus::{self as bus, event, Names, Reach};
use enclose_common::clock::Clock;
use enclose_common::drops::DropCounts;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::timing::Hops;
use enclose_common::RobotId;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// How an agent run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The world announced the end of the run.
    RunEnded,
    /// SIGINT or SIGTERM.
    Terminated,
}

/// Bounded waits of the agent.
#[derive(Debug, Clone, Copy)]
pub struct AgentTimeouts {
    /// How long to look for the run's world before giving up.
    pub connect: Duration,
    /// How long to wait for a lost world (killed, restarting) to come back before the
    /// agent gives up on the run.
    pub world_silence: Duration,
}

/// How an agent runs and reports on itself.
#[derive(Debug, Clone)]
pub struct AgentOptions {
    pub timeouts: AgentTimeouts,
    /// Log the timing events of every N-th step (0: none).
    pub trace_every: u64,
    /// Run directory the timing of every answer goes into, as `timing/agent-<I>.hlog`
    /// (none: no timing).
    pub timing: Option<std::path::PathBuf>,
}

/// The agent's hops, for every reading it answers.
pub const HOPS: [&str; 3] = [
    "reading_age", // the world's publish (its wall stamp) -> the agent has the reading
    "compute",     // law and safety filter
    "publish",     // command published and the world notified
];
const READING_AGE: usize = 0;
const COMPUTE: usize = 1;
const PUBLISH: usize = 2;

/// Proof that this process is the only agent of one robot of one run: an exclusive
/// `flock` on a file in the temp directory, released by the kernel when the process
/// ends in any way (no clean-up by hand, not even after SIGKILL).
pub struct RobotClaim {
    _file: std::fs::File,
}

/// Claims robot `robot` of run `run`, or says which robot already has a live agent.
pub fn claim_robot(run: &str, robot: RobotId) -> anyhow::Result<RobotClaim> {
    let path = bus::claim_path(run, robot);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("opening the claim file {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => Ok(RobotClaim { _file: file }),
        Err(std::fs::TryLockError::WouldBlock) => {
            bail!("robot {robot} of run {run:?} already has a live agent (claim {} is held); refusing to start a second one", path.display())
        }
        Err(std::fs::TryLockError::Error(e)) => Err(e).with_context(|| format!("locking {}", path.display())),
    }
}

/// Runs robot `robot` of run `run` until the run ends or a termination signal; then
/// (however it ended) writes its timing.
pub fn run(node: &Node<ipc::Service>, run: &str, robot: RobotId, options: &AgentOptions) -> anyhow::Result<Ending> {
    let mut hops = options.timing.as_ref().map(|_| Hops::new(&HOPS));
    let ending = serve(node, run, robot, options, &mut hops);
    if let (Some(h), Some(dir)) = (&mut hops, &options.timing) {
        match h.write(dir, &format!("agent-{robot}")) {
            Ok(path) => tracing::info!(path = %path.display(), "timing of every answer written"),
            // The run's own ending (perhaps an error) is what the exit status tells.
            Err(e) => tracing::warn!("the timing of robot {robot}'s answers is lost: {e}"),
        }
    }
    ending
}

fn serve(node: &Node<ipc::Service>, run: &str, robot: RobotId, options: &AgentOptions, hops: &mut Option<Hops>) -> anyhow::Result<Ending> {
    let (timeouts, trace_every) = (options.timeouts, options.trace_every);
    let names = Names::new(run);
    let Some(joined) = bus::receive_announcement(node, run, &names.brief(robot), bus::ROBOT_BRIEF, timeouts.connect)? else {
        return Ok(Ending::Terminated);
    };
    let brief = joined.announced;
    let problems = brief.problems(robot);
    if !problems.is_empty() {
        bail!("robot {robot}'s brief from run {run:?} refused: {}", problems.join("; "));
    }
    let n = brief.robots;
    let mut controller = Controller::new(&brief);
    let sensor_service = bus::services::open_sensor(node, &names.sensor(robot))?;
    let sensor = sensor_service.subscriber_builder().create().with_context(|| format!("subscribing to {}", names.sensor(robot)))?;
    let wake = bus::event_listener(node, &names.robot_wake(robot), Reach::Open)?;
    let commands = bus::services::command_publisher(node, &names.commands(robot))?;
    let ready = bus::event_notifier(node, &names.commands_ready(), Reach::Open)?;
    tracing::info!(robot = robot.get(), run, n, "agent joined the run");
    let mut watch = WorldWatch::new("publishing nothing until it is back");
    let mut last_step: Option<u64> = None;
    let mut dropped = DropCounts::default();
    // Real time: the agent's own timer, at its control period in wall time (none when it
    // answers each reading as it arrives).
    let mut timer = brief.clock.agent_timer(brief.step).map(Timer::new);
    let lockstep = brief.clock.speed().is_none();
    loop {
        if bus::termination_requested() {
            log_drops(&dropped);
            return Ok(Ending::Terminated);
        }
        let mut ended = false;
        match timer.as_mut() {
            None => {
                // Spinning pays in lockstep only, where the next reading comes within
                // microseconds; in real time it comes a control period later.
                if !(lockstep && bus::spin_until(bus::SPIN, || sensor.has_samples().unwrap_or(true))) {
                    bus::timed_wait(&wake, Duration::from_millis(200), |e| ended |= e.id.as_value() == event::END)?;
                }
            }
            Some(t) => {
                t.wait();
                wake.try_wait(|e| ended |= e.id.as_value() == event::END)?;
            }
        }
        // Only the newest valid reading matters; older ones are stale.
        let mut newest = None;
        while let Some(s) = sensor.receive().with_context(|| format!("receiving on {}", names.sensor(robot)))? {
            match reading::refusal(s.payload(), robot) {
                Some(kind) => dropped.add("agent", kind, 1),
                None => newest = Some(*s.payload()),
            }
        }
        // In real time a tick may find no new reading (the world's instant fell after it):
        // nothing new to answer.
        let fresh = newest.filter(|r| lockstep || last_step.is_none_or(|k| r.step > k));
        if let Some(reading) = fresh {
            let age = (reading.published_ns > 0).then(|| enclose_common::logging::wall_ns().saturating_sub(reading.published_ns));
            if let (Some(h), Some(age)) = (hops.as_mut(), age) {
                h.record(READING_AGE, age);
            }
            if let (Some(t), Some(age)) = (timer.as_mut(), age) {
                t.trim(Duration::from_nanos(age));
            }
            watch.heard(reading.step);
            // The next reading, or one a few periods on: on its own timer (real time) an
            // agent may miss a reading now and then, and a faulty link may lose some.
            let expected = |k: u64| reading.step > k && reading.step - k <= GAP_PERIODS * brief.period_steps;
            if last_step.is_some_and(|k| !expected(k)) {
                // A resumed world (or a gap): the observer and dead reckoning no longer
                // match what was applied. Start afresh, as a restarted agent does.
                tracing::warn!(step = reading.step, previous = last_step, "readings jumped: fresh observer and dead reckoning");
                controller = Controller::new(&brief);
            }
            last_step = Some(reading.step);
            let ports = Ports { commands: &commands, ready: &ready };
            let now = agent_time(&reading, brief.clock);
            answer(&mut controller, &reading, now, &ports, robot, trace_every, hops)?;
        }
        if ended {
            log_drops(&dropped);
            if let Some(t) = &timer {
                tracing::info!(ticks = t.ticks, overruns = t.overruns, "agent timer over the run");
            }
            return Ok(Ending::RunEnded);
        }
        watch.check(node, || sensor_service.dynamic_config().number_of_publishers());
        if watch.silence() > timeouts.world_silence {
            log_drops(&dropped);
            bail!("no sensor reading for {:?}: the world of run {run:?} is gone and did not come back", timeouts.world_silence);
        }
    }
}

/// The agent's clock in simulated time as it answers `reading`: in lockstep the time the
/// world sent it; in real time that plus the wall time since the world's publish stamp,
/// scaled by the clock's speed (the publish stamp on this host's clock: across hosts the
/// bridge puts it there, from the clock offset it measures; 0 until it knows it).
fn agent_time(reading: &SensorReading, clock: Clock) -> f64 {
    match clock.speed() {
        Some(speed) if reading.published_ns > 0 => {
            let wall = enclose_common::logging::wall_ns().saturating_sub(reading.published_ns) as f64 * 1e-9;
            reading.sent_time + wall * speed
        }
        _ => reading.sent_time,
    }
}

/// Control periods between two readings beyond which an agent starts afresh.
const GAP_PERIODS: u64 = 10;

/// The agent's own timer in real time: ticks `period` apart on the wall clock, from its
/// start (a tick that overran is not made up: the next is a period after it). It sleeps
/// on the high-resolution timer (`thread::sleep`): an iceoryx2 listener's timed wait
/// rounds up to the kernel's tick (4 ms here, longer than a period at speed 4).
///
/// Its phase is trimmed toward [`PHASE_TARGET`] of a period after the readings arrive
/// (a phase lock, as a robot synchronises its control loop to its sensor): on a free
/// phase a reading waits up to a whole period for its tick, and the law answers it that
/// much later.
struct Timer {
    period: Duration,
    next: Instant,
    ticks: u64,
    overruns: u64,
}

/// Where in its period the timer aims to tick after a reading arrives.
const PHASE_TARGET: f64 = enclose_common::clock::TIMER_PHASE;
/// Share of the phase error corrected per tick (at most a quarter period a tick).
const PHASE_GAIN: f64 = 0.3;

impl Timer {
    fn new(period: Duration) -> Self {
        Self { period, next: Instant::now() + period, ticks: 0, overruns: 0 }
    }

    /// Trims the next tick by the answered reading's wait `age` (wall, since its publish)
    /// against the target phase, the error wrapped into half a period either way.
    fn trim(&mut self, age: Duration) {
        let p = self.period.as_secs_f64();
        let error = (age.as_secs_f64() - PHASE_TARGET * p + 0.5 * p).rem_euclid(p) - 0.5 * p;
        let shift = (PHASE_GAIN * error).clamp(-0.25 * p, 0.25 * p);
        // A reading that waited too long: tick earlier; one just in: later.
        self.next = if shift >= 0.0 { self.next - Duration::from_secs_f64(shift) } else { self.next + Duration::from_secs_f64(-shift) };
    }

    /// Sleeps until the next tick, in slices of at most 200 ms; returns early on a
    /// termination signal.
    fn wait(&mut self) {
        loop {
            let now = Instant::now();
            if now >= self.next {
                break;
            }
            std::thread::sleep((self.next - now).min(Duration::from_millis(200)));
            if bus::termination_requested() {
                return;
            }
        }
        self.ticks += 1;
        self.next += self.period;
        let now = Instant::now();
        if self.next <= now {
            self.overruns += 1;
            self.next = now + self.period;
        }
    }
}

/// Logs what the agent dropped over the run (each kind was logged once when first seen).
fn log_drops(dropped: &DropCounts) {
    if !dropped.is_empty() {
        tracing::warn!(dropped = ?dropped.kinds(), "sensor readings dropped over the run");
    }
}

/// The ports an answer goes out on.
struct Ports<'a> {
    commands: &'a iceoryx2::port::publisher::Publisher<ipc::Service, Command, ()>,
    ready: &'a iceoryx2::port::notifier::Notifier<ipc::Service>,
}

/// Computes and publishes the command answering `reading` (one that
/// [`reading::refusal`] let through).
fn answer(
    controller: &mut Controller,
    reading: &SensorReading,
    now: f64,
    ports: &Ports<'_>,
    robot: RobotId,
    trace_every: u64,
    hops: &mut Option<Hops>,
) -> anyhow::Result<()> {
    let traced = trace_every > 0 && reading.step.is_multiple_of(trace_every);
    if traced {
        tracing::info!(step = reading.step, wall_ns = enclose_common::logging::wall_ns(), "reading_received");
    }
    let started = Instant::now();
    let out = controller.step_at(reading, now);
    let mut diagnostics = out.diagnostics;
    let computed = Instant::now();
    diagnostics.compute_ns = computed.duration_since(started).as_nanos() as u64;
    ports.commands.send_copy(Command { diagnostics, ..out.command(robot, reading.step, enclose_common::logging::wall_ns()) })?;
    ports.ready.notify_with_custom_event_id(EventId::new(event::DATA))?;
    if let Some(h) = hops.as_mut() {
        h.record(COMPUTE, diagnostics.compute_ns);
        h.lap(PUBLISH, computed);
    }
    if traced {
        tracing::info!(step = reading.step, wall_ns = enclose_common::logging::wall_ns(), "command_published");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timer_locks_its_phase_a_quarter_period_after_the_readings() {
        let period = Duration::from_millis(4);
        let p = period.as_secs_f64();
        // Readings arrive at phase 0; the timer ticks at phase `tick` (s into the period).
        let mut tick = 0.9 * p;
        for _ in 0..40 {
            let mut t = Timer::new(period);
            let before = t.next;
            // The reading it answers arrived `tick` ago (at phase 0).
            t.trim(Duration::from_secs_f64(tick));
            let shift = before.duration_since(t.next).as_secs_f64() - t.next.duration_since(before).as_secs_f64();
            assert!(shift.abs() <= 0.25 * p + 1e-12, "at most a quarter period per tick");
            tick = (tick - shift).rem_euclid(p);
        }
        assert!((tick - 0.25 * p).abs() < 1e-6 * p, "locked at {} of a period", tick / p);
        // A reading that came just after the tick (it waited almost a period): later, not
        // three quarters earlier.
        let mut t = Timer::new(period);
        let before = t.next;
        t.trim(Duration::from_secs_f64(0.99 * p));
        assert!(t.next > before);
    }
}
