//! `enclose-inject --run NAME --run-dir DIR --robot I`: a faulty peer for the IPC
//! bad-input tests. It joins a run over iceoryx2 as a real process would and sends what
//! a broken or foreign program could:
//!
//! 1. at once, on robot I's brief topic and on the monitor's announcement topic (under the
//!    run's truth key, from `ENCLOSE_TRUTH_KEY`), a payload that fails to decode and a
//!    message of another protocol version (each from its own publisher, so that both stay
//!    in the topic's history for late joiners);
//! 2. once the world's `status` file shows `--after-step`, for each of robot I's first
//!    `--count` readings: a command of the wrong protocol version, one for the previous
//!    step, one with v = NaN, one with omega = inf, and one for a robot the run does not
//!    have; on robot I's sensor topic, beside the world's reading, one of the wrong
//!    protocol version, one with a NaN heading or one addressed to another robot, in
//!    turn; and,
//!    with the first reading, four frames on the monitor's topic: one of the wrong
//!    protocol version, one with one robot, one with a NaN target and one of a step long
//!    past;
//! 3. it stays until the world's status says the run finished (its samples live in its
//!    memory).
//!
//! With `--garbage-only` there is no world: it offers only undecodable payloads on
//! robot I's brief topic and the monitor's announcement topic. With `--commands-only` it
//! sends only the bad commands of 2, without the run's truth key: a hostile program on a
//! host of agents, where there is no monitor and no truth.
//! Every wait is bounded by `--timeout`.

use anyhow::{bail, Context};
use clap::Parser;
use enclose_bus::{self as ipc, Names, Reach, TruthKey, TruthNames};
use enclose_common::msg::agent_to_world::{Command, Diagnostics};
use enclose_common::msg::codec;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_common::RobotId;
use enclose_truth::scenario::paper_section4;
use enclose_truth::world_to_monitor::{FrameHeader, RobotTruth, RunAnnouncement};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, Parser)]
struct Args {
    #[arg(long)]
    run: String,
    #[arg(long)]
    run_dir: PathBuf,
    #[arg(long)]
    robot: RobotId,
    /// Robots of the run.
    #[arg(long, default_value_t = 5)]
    robots: usize,
    /// Readings of the robot to answer with bad commands.
    #[arg(long, default_value_t = 50)]
    count: usize,
    /// Start once the world's status shows this step (the monitor has seen frames).
    #[arg(long, default_value_t = 1)]
    after_step: u64,
    /// Seconds every wait is bounded by.
    #[arg(long, default_value_t = 30.0)]
    timeout: f64,
    /// No world: create the announcement topic and keep offering only undecodable
    /// payloads on it (every 10 ms, to late joiners too) until `--timeout`.
    #[arg(long)]
    garbage_only: bool,
    /// Only the bad commands (no brief, no announcement, no frame, no fake reading).
    #[arg(long, conflicts_with = "garbage_only")]
    commands_only: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    ipc::quiet_iceoryx_logs();
    let node = ipc::node(&args.run, "injector")?;
    let names = Names::new(&args.run);
    let limit = Duration::from_secs_f64(args.timeout);
    let deadline = Instant::now() + limit;
    if args.commands_only {
        wait_for_step(&args.run_dir, args.after_step, deadline)?;
        return bad_commands(&args, &node, &names, deadline);
    }
    let truth = TruthNames::new(&args.run, &TruthKey::from_env()?);
    let topics = [names.brief(args.robot), truth.announcement()];

    if args.garbage_only {
        let mut garbage = Vec::new();
        for t in &topics {
            let service = node.service_builder(t).publish_subscribe::<[u8]>().history_size(1).open_or_create()?;
            garbage.push(service.publisher_builder().initial_max_slice_len(16).create()?);
        }
        while Instant::now() < deadline {
            for g in &garbage {
                g.loan_slice_uninit(7)?.write_from_slice(&[0xff; 7]).send()?;
                g.update_connections()?;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        return Ok(());
    }
    // One brief of robot I and one run announcement, both of another protocol version.
    let mut brief = paper_section4().brief(&args.run, args.robot.min(RobotId::nth(5)));
    brief.version = PROTOCOL_VERSION + 1;
    let announcement = RunAnnouncement { version: PROTOCOL_VERSION + 1, run: args.run.clone(), epoch: 0, snapshot_every: 0, scenario_toml: String::new() };
    let foreign = [codec::encode("robot brief", &brief)?, codec::encode("run announcement", &announcement)?];
    let mut keep = Vec::new();
    for (t, bytes) in topics.iter().zip(&foreign) {
        let service =
            ipc::retry(&node, &args.run, &format!("topic {t}"), limit, || node.service_builder(t).publish_subscribe::<[u8]>().open())?.context("terminated")?;
        let garbage = service.publisher_builder().initial_max_slice_len(16).create()?;
        garbage.loan_slice_uninit(7)?.write_from_slice(&[0xff; 7]).send()?;
        let other_version = service.publisher_builder().initial_max_slice_len(bytes.len()).create()?;
        other_version.loan_slice_uninit(bytes.len())?.write_from_slice(bytes).send()?;
        keep.push((garbage, other_version));
    }
    std::fs::write(args.run_dir.join("inject.ready"), "announcement\n")?;

    wait_for_step(&args.run_dir, args.after_step, deadline)?;
    let sensor_service = node.service_builder(&names.sensor(args.robot)).publish_subscribe::<SensorReading>().open()?;
    let sensor = sensor_service.subscriber_builder().create()?;
    let fake_readings = sensor_service.publisher_builder().create()?;
    let wake = ipc::event_listener(&node, &names.robot_wake(args.robot), Reach::Open)?;
    let commands = node.service_builder(&names.commands(args.robot)).publish_subscribe::<Command>().open()?.publisher_builder().create()?;
    let ready = ipc::event_notifier(&node, &names.commands_ready(), Reach::Open)?;
    let frames = node
        .service_builder(&truth.frames())
        .publish_subscribe::<[RobotTruth]>()
        .user_header::<FrameHeader>()
        .open()?
        .publisher_builder()
        .initial_max_slice_len(args.robots)
        .create()?;

    let mut answered = 0;
    while answered < args.count {
        if Instant::now() >= deadline {
            bail!("only {answered} of {} readings of robot {} within {limit:?}", args.count, args.robot);
        }
        ipc::timed_wait(&wake, Duration::from_millis(100), |_| {})?;
        while let Some(s) = sensor.receive()? {
            let r = *s.payload();
            if r.version != PROTOCOL_VERSION || r.robot != args.robot.get() || !r.is_finite() {
                continue; // one of ours
            }
            // One per reading, kinds in turn: the agent's buffer keeps the newest two.
            let fake = match answered % 3 {
                0 => SensorReading { version: PROTOCOL_VERSION + 1, ..r },
                1 => SensorReading { heading: f64::NAN, ..r },
                _ => SensorReading { robot: r.robot % args.robots as u32 + 1, ..r },
            };
            fake_readings.send_copy(fake)?;
            if answered == 0 {
                let one = [RobotTruth::default()];
                let n = args.robots;
                let all = vec![RobotTruth::default(); n];
                let header = FrameHeader { version: PROTOCOL_VERSION, robot_count: n as u32, step: r.step / 2, ..FrameHeader::default() };
                for (h, robots) in [
                    (FrameHeader { version: PROTOCOL_VERSION + 1, ..header }, &one[..]),
                    (FrameHeader { robot_count: 1, ..header }, &one[..]),
                    (FrameHeader { target: [f64::NAN, 0.0], ..header }, &all[..]),
                    (header, &all[..]),
                ] {
                    let mut f = frames.loan_slice_uninit(robots.len())?;
                    *f.user_header_mut() = h;
                    f.write_from_slice(robots).send()?;
                }
            }
            for bad in bad_commands_for(args.robot, r.step) {
                commands.send_copy(bad)?;
            }
            ready.notify_with_custom_event_id(EventId::new(enclose_bus::event::DATA))?;
            answered += 1;
        }
    }
    // A sample lives in its publisher's memory: stay until the run has finished, so the
    // monitor reads the frame before it goes.
    until_finished(&args.run_dir, deadline)
}

fn until_finished(run_dir: &Path, deadline: Instant) -> anyhow::Result<()> {
    while status(run_dir).is_none_or(|(_, state)| state != "finished") {
        if Instant::now() >= deadline {
            bail!("the run did not finish in time");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

/// For a reading of `robot` at `step`: a command of the wrong protocol version, one for
/// the previous step, one with v = NaN, one with omega = inf and one for robot 999.
fn bad_commands_for(robot: RobotId, step: u64) -> [Command; 5] {
    let good = Command {
        version: PROTOCOL_VERSION,
        robot: robot.get(),
        step,
        sent_ns: 0,
        v: 0.1,
        omega: 0.0,
        start_by: step,
        valid_until: step + 1,
        diagnostics: Diagnostics::default(),
        brake: 0,
        reserved: 0,
    };
    [
        Command { version: PROTOCOL_VERSION + 1, ..good },
        Command { step: step.wrapping_sub(1), ..good },
        Command { v: f64::NAN, ..good },
        Command { omega: f64::INFINITY, ..good },
        Command { robot: 999, ..good },
    ]
}

/// `--commands-only`: the bad commands for each of robot I's first `--count` readings,
/// then it stays until the run has finished.
fn bad_commands(args: &Args, node: &Node<iceoryx2::service::ipc::Service>, names: &Names, deadline: Instant) -> anyhow::Result<()> {
    let sensor = node.service_builder(&names.sensor(args.robot)).publish_subscribe::<SensorReading>().open()?.subscriber_builder().create()?;
    let wake = ipc::event_listener(node, &names.robot_wake(args.robot), Reach::Open)?;
    let commands = node.service_builder(&names.commands(args.robot)).publish_subscribe::<Command>().open()?.publisher_builder().create()?;
    let ready = ipc::event_notifier(node, &names.commands_ready(), Reach::Open)?;
    let mut answered = 0;
    while answered < args.count {
        if Instant::now() >= deadline {
            bail!("only {answered} of {} readings of robot {} in time", args.count, args.robot);
        }
        ipc::timed_wait(&wake, Duration::from_millis(100), |_| {})?;
        while let Some(s) = sensor.receive()? {
            if answered == args.count {
                break;
            }
            for bad in bad_commands_for(args.robot, s.payload().step) {
                commands.send_copy(bad)?;
            }
            ready.notify_with_custom_event_id(EventId::new(enclose_bus::event::DATA))?;
            answered += 1;
        }
    }
    std::fs::write(args.run_dir.join("inject.done"), format!("{answered}\n"))?;
    until_finished(&args.run_dir, deadline)
}

/// The world's status file: (step, "running" | "finished").
fn status(dir: &Path) -> Option<(u64, String)> {
    let text = std::fs::read_to_string(dir.join("status")).ok()?;
    let mut words = text.split_whitespace();
    let step = words.next()?.parse().ok()?;
    Some((step, words.nth(1).unwrap_or("").to_string()))
}

/// Waits (bounded) until the world's status file shows step `step`.
fn wait_for_step(dir: &Path, step: u64, deadline: Instant) -> anyhow::Result<()> {
    loop {
        if status(dir).is_some_and(|(done, _)| done >= step) {
            return Ok(());
        }
        if Instant::now() >= deadline {
            bail!("the world of the run did not start stepping");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
