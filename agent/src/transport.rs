//! The agent's side of the iceoryx2 transport: find the run, take this robot's brief,
//! then answer each sensor reading with a command until the world ends the run.

use crate::{reading, Controller};
use anyhow::{bail, Context};
use enclose_bus::watch::WorldWatch;
use enclose_bus::{self as bus, event, Names, Reach};
use enclose_common::drops::DropCounts;
use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::msg::PROTOCOL_VERSION;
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

/// Proof that this process is the only agent of one robot of one run: an exclusive
/// `flock` on a file in the temp directory, released by the kernel when the process
/// ends in any way (no clean-up by hand, not even after SIGKILL).
pub struct RobotClaim {
    _file: std::fs::File,
}

/// Claims robot `robot` of run `run`, or says which robot already has a live agent.
pub fn claim_robot(run: &str, robot: usize) -> anyhow::Result<RobotClaim> {
    let path = std::env::temp_dir().join(format!("enclose-{run}-robot-{robot}.lock"));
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

/// Runs robot `robot` of run `run` until the run ends or a termination signal.
pub fn run(node: &Node<ipc::Service>, run: &str, robot: usize, timeouts: AgentTimeouts, trace_every: u64) -> anyhow::Result<Ending> {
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
    let sensor_service = node
        .service_builder(&names.sensor(robot))
        .publish_subscribe::<SensorReading>()
        .open()
        .with_context(|| format!("opening service {}", names.sensor(robot)))?;
    let sensor = sensor_service.subscriber_builder().create()?;
    let wake = bus::event_listener(node, &names.robot_wake(robot), Reach::Open)?;
    let commands = node
        .service_builder(&names.commands())
        .publish_subscribe::<Command>()
        .open()
        .with_context(|| format!("opening service {}", names.commands()))?
        .publisher_builder()
        .create()?;
    let ready = bus::event_notifier(node, &names.commands_ready(), Reach::Open)?;
    tracing::info!(robot, run, n, "agent joined the run");
    let mut watch = WorldWatch::new("publishing nothing until it is back");
    let mut last_step: Option<u64> = None;
    let mut dropped = DropCounts::default();
    loop {
        if bus::termination_requested() {
            log_drops(&dropped);
            return Ok(Ending::Terminated);
        }
        let mut ended = false;
        bus::timed_wait(&wake, Duration::from_millis(200), |e| ended |= e.id.as_value() == event::END)?;
        // Only the newest valid reading matters; older ones are stale.
        let mut newest = None;
        while let Some(s) = sensor.receive().with_context(|| format!("receiving on {}", names.sensor(robot)))? {
            match reading::refusal(s.payload(), robot) {
                Some(kind) => dropped.add("agent", kind, 1),
                None => newest = Some(*s.payload()),
            }
        }
        if let Some(reading) = newest {
            watch.heard(reading.step);
            if last_step.is_some_and(|k| reading.step != k + brief.period_steps) {
                // A resumed world (or a gap): the observer and dead reckoning no longer
                // match what was applied. Start afresh, as a restarted agent does.
                tracing::warn!(step = reading.step, previous = last_step, "readings jumped: fresh observer and dead reckoning");
                controller = Controller::new(&brief);
            }
            last_step = Some(reading.step);
            answer(&mut controller, &reading, &commands, &ready, robot, trace_every)?;
        }
        if ended {
            log_drops(&dropped);
            return Ok(Ending::RunEnded);
        }
        watch.check(node, || sensor_service.dynamic_config().number_of_publishers());
        if watch.silence() > timeouts.world_silence {
            log_drops(&dropped);
            bail!("no sensor reading for {:?}: the world of run {run:?} is gone and did not come back", timeouts.world_silence);
        }
    }
}

/// Logs what the agent dropped over the run (each kind was logged once when first seen).
fn log_drops(dropped: &DropCounts) {
    if !dropped.is_empty() {
        tracing::warn!(dropped = ?dropped.kinds(), "sensor readings dropped over the run");
    }
}

/// Computes and publishes the command answering `reading` (one that
/// [`reading::refusal`] let through).
fn answer(
    controller: &mut Controller,
    reading: &SensorReading,
    commands: &iceoryx2::port::publisher::Publisher<ipc::Service, Command, ()>,
    ready: &iceoryx2::port::notifier::Notifier<ipc::Service>,
    robot: usize,
    trace_every: u64,
) -> anyhow::Result<()> {
    let traced = trace_every > 0 && reading.step.is_multiple_of(trace_every);
    if traced {
        tracing::info!(step = reading.step, wall_ns = enclose_common::logging::wall_ns(), "reading_received");
    }
    let started = Instant::now();
    let out = controller.step(reading);
    let mut diagnostics = out.diagnostics;
    diagnostics.compute_ns = started.elapsed().as_nanos() as u64;
    commands.send_copy(Command {
        version: PROTOCOL_VERSION,
        robot: robot as u32,
        step: reading.step,
        v: out.v,
        omega: out.omega,
        diagnostics,
    })?;
    ready.notify_with_custom_event_id(EventId::new(robot))?;
    if traced {
        tracing::info!(step = reading.step, wall_ns = enclose_common::logging::wall_ns(), "command_published");
    }
    Ok(())
}
