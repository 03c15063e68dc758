//! The lockstep loop's tests: scripted links against [`super::run`] and its variants.

use super::*;
use crate::realtime::WATCHDOG_PERIODS;
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_common::RobotId;
use enclose_truth::link::LinkSpec;
use enclose_truth::scenario::{paper_section4, Scenario};
use std::collections::BTreeMap;

/// A link whose agents answer every reading with a command that varies with the step
/// and the robot, robot 2's with a scripted twist.
struct Scripted {
    twist: fn(u64, &mut Command),
    frames: Vec<Frame>,
}

impl Link for Scripted {
    fn send_readings(&mut self, _: &[SensorReading]) -> anyhow::Result<Flow> {
        Ok(Flow::Continue)
    }
    fn collect_commands(&mut self, step: u64, _: &[Option<u64>], out: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
        for (i, slot) in out.iter_mut().enumerate() {
            let (robot, k) = (i as u32 + 1, step as f64);
            let v = 0.5 + 0.01 * k + 0.1 * robot as f64;
            *slot = Some(Command {
                version: PROTOCOL_VERSION,
                robot,
                step,
                sent_ns: 0,
                v,
                omega: 0.2 - 0.01 * k,
                start_by: u64::MAX - 1,
                valid_until: u64::MAX,
                diagnostics: Default::default(),
                brake: 0,
                reserved: 0,
            });
        }
        if let Some(c) = out[1].as_mut() {
            (self.twist)(step, c);
        }
        if step == 3 {
            out[2] = None; // robot 3 misses step 3
        }
        Ok(Flow::Continue)
    }
    fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
        self.frames.push(f.clone());
        Ok(Flow::Continue)
    }
    fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
        Ok(())
    }
}

fn run_with(twist: fn(u64, &mut Command)) -> (RunReport, Vec<Frame>) {
    run_with_fallback(twist, Fallback::Stop)
}

fn run_with_fallback(twist: fn(u64, &mut Command), fallback: Fallback) -> (RunReport, Vec<Frame>) {
    run_on(paper_section4(), twist, fallback)
}

fn run_on(mut s: Scenario, twist: fn(u64, &mut Command), fallback: Fallback) -> (RunReport, Vec<Frame>) {
    s.duration = 10.0 * s.step;
    let mut link = Scripted { twist, frames: vec![] };
    let mut world = World::new(s);
    let options = RunOptions { fallback, ..RunOptions::default() };
    let report = run(&mut world, &mut link, &options).unwrap();
    (report, link.frames)
}

#[test]
fn hold_fallback_keeps_the_last_valid_inputs_for_a_bounded_time() {
    let (_, frames) = run_with_fallback(
        |step, c| {
            if step >= 5 {
                c.v = f64::NAN
            }
        },
        Fallback::Hold { limit: 3e-4 },
    );
    let r = |k: usize| frames[k].robots[1];
    assert_eq!(r(4).fallback, 0);
    for k in 5..=7 {
        assert_eq!(r(k).fallback, crate::sim::FALLBACK_HOLD);
        assert_eq!((r(k).v, r(k).omega), (r(4).v, r(4).omega), "step {k} holds step 4's inputs");
    }
    assert_eq!((r(8).v, r(8).omega), (0.0, 0.0), "after the hold limit the robot stops");
}

/// Notes every gate action applied; a return is waited for until `gone()` says its
/// process exited (at most 200 polls, as a bounded wait would give up).
#[derive(Default)]
struct GateLog {
    applied: Vec<(u64, GateAction, bool)>,
}

impl Link for GateLog {
    fn send_readings(&mut self, _: &[SensorReading]) -> anyhow::Result<Flow> {
        Ok(Flow::Continue)
    }
    fn collect_commands(&mut self, _: u64, _: &[Option<u64>], _: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
        Ok(Flow::Continue)
    }
    fn send_frame(&mut self, _: &Frame) -> anyhow::Result<Flow> {
        Ok(Flow::Continue)
    }
    fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
        Ok(())
    }
    fn apply_gate(&mut self, action: GateAction, step: u64, gone: &mut dyn FnMut() -> anyhow::Result<bool>) -> anyhow::Result<Flow> {
        let mut heard_gone = false;
        if action.is_return() {
            for _ in 0..200 {
                if gone()? {
                    heard_gone = true;
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
        }
        self.applied.push((step, action, heard_gone));
        Ok(Flow::Continue)
    }
}

#[test]
fn no_order_of_events_at_a_gate_leaves_the_world_waiting_for_a_killed_agent() {
    use crate::gate::{Gate, Peer, ToWorld};
    use GateAction::*;
    let mut s = paper_section4();
    s.duration = 10.0 * s.step;
    let gates = vec![
        // Robot 2 back and killed again at one gate (kill-every = down, the same victim).
        Gate { step: 3, action: AgentUp { robot: RobotId::nth(2) } },
        Gate { step: 3, action: AgentDown { robot: RobotId::nth(2) } },
        // Robot 2 back, robot 4 killed.
        Gate { step: 5, action: AgentUp { robot: RobotId::nth(2) } },
        Gate { step: 5, action: AgentDown { robot: RobotId::nth(4) } },
        // Robot 4 back, but its new agent dies before it answers.
        Gate { step: 7, action: AgentUp { robot: RobotId::nth(4) } },
    ];
    let (tx, rx) = std::sync::mpsc::channel();
    let send = |m: &ToWorld| tx.send(serde_json::to_string(m).unwrap()).unwrap();
    send(&ToWorld::Plan { gates });
    // A launcher that reports both halves of step 3 (as one that does not settle would).
    send(&ToWorld::Release { step: 3, done: vec![AgentUp { robot: RobotId::nth(2) }, AgentDown { robot: RobotId::nth(2) }] });
    send(&ToWorld::Release { step: 5, done: vec![AgentUp { robot: RobotId::nth(2) }, AgentDown { robot: RobotId::nth(4) }] });
    send(&ToWorld::Gone { peer: Peer::Agent { robot: RobotId::nth(4) } });
    send(&ToWorld::Release { step: 7, done: vec![AgentUp { robot: RobotId::nth(4) }] });
    send(&ToWorld::Gone { peer: Peer::Agent { robot: RobotId::nth(4) } });
    let mut keeper = Gatekeeper::start(rx, Box::new(std::io::sink()), std::time::Duration::from_secs(5)).unwrap();
    let mut link = GateLog::default();
    let report = run_gated(&mut World::new(s), &mut link, &RunOptions::default(), LoopState::default(), &mut keeper).unwrap();
    assert_eq!(report.steps, 10, "every step run");
    assert_eq!(
        link.applied,
        vec![
            (3, AgentDown { robot: RobotId::nth(2) }, false),
            (5, AgentUp { robot: RobotId::nth(2) }, false),
            (5, AgentDown { robot: RobotId::nth(4) }, false),
            (7, AgentUp { robot: RobotId::nth(4) }, true),
        ],
        "never a return killed at its own gate; the exit of robot 4's old agent (before step 7's release) is not its new one's"
    );
}

/// Counts control instants; every robot answers (1, 0.1 i) + 0.01 step.
struct Counting {
    instants: Vec<u64>,
    frames: Vec<Frame>,
}

impl Link for Counting {
    fn send_readings(&mut self, r: &[SensorReading]) -> anyhow::Result<Flow> {
        self.instants.push(r[0].step);
        Ok(Flow::Continue)
    }
    fn collect_commands(&mut self, step: u64, _: &[Option<u64>], out: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
        for (i, slot) in out.iter_mut().enumerate() {
            let robot = i as u32 + 1;
            *slot = Some(Command {
                version: PROTOCOL_VERSION,
                robot,
                step,
                sent_ns: 0,
                v: 1.0 + 0.01 * step as f64,
                omega: 0.1 * robot as f64,
                start_by: u64::MAX - 1,
                valid_until: u64::MAX,
                diagnostics: Default::default(),
                brake: 0,
                reserved: 0,
            });
        }
        Ok(Flow::Continue)
    }
    fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
        self.frames.push(f.clone());
        Ok(Flow::Continue)
    }
    fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
        Ok(())
    }
}

#[test]
fn two_rates_sense_at_control_instants_and_integrate_the_held_command_exactly() {
    let mut s = paper_section4();
    s.control_period = Some(10.0 * s.step);
    s.duration = 30.0 * s.step;
    let mut link = Counting { instants: vec![], frames: vec![] };
    let options = RunOptions::default();
    run(&mut World::new(s.clone()), &mut link, &options).unwrap();
    assert_eq!(link.instants, vec![0, 10, 20, 30], "readings and commands only at control instants");
    assert_eq!(link.frames.len(), 31, "every world step is sent to the monitor");
    // Robot 2 holds (1.0, 0.2) over steps 0-9 and (1.1, 0.2) over 10-19: its pose at step
    // 20 is the exact unicycle update over each whole period.
    let start = s.initial_pose(RobotId::nth(2));
    let exact = enclose_common::kinematics::unicycle_step;
    let after = exact(&exact(&start, 1.0, 0.2, 10.0 * s.step), 1.1, 0.2, 10.0 * s.step);
    let p = link.frames[20].robots[1].pose;
    assert!((p[0] - after.x).abs() < 1e-12 && (p[1] - after.y).abs() < 1e-12 && (p[2] - after.theta).abs() < 1e-12, "{p:?} vs {after:?}");
    assert!(link.frames[15].robots[1].v == 1.1 && link.frames[9].robots[1].v == 1.0, "the held command is what each frame records");
}

/// Answers each reading it is given with v = 0.01 (sample step), and notes (robot,
/// sample step, world step it came at).
struct Echo {
    deliveries: Vec<(u32, u64, u64)>,
    pending: Vec<SensorReading>,
    frames: Vec<Frame>,
}

impl Link for Echo {
    fn send_readings(&mut self, r: &[SensorReading]) -> anyhow::Result<Flow> {
        self.pending = r.to_vec();
        Ok(Flow::Continue)
    }
    fn collect_commands(&mut self, step: u64, expect: &[Option<u64>], out: &mut [Option<Command>], _: &mut Vec<Command>) -> anyhow::Result<Flow> {
        for r in self.pending.drain(..) {
            assert_eq!(expect[r.robot as usize - 1], Some(r.step), "the world waits for the answer to what it delivered");
            assert_eq!(r.sent_time, step as f64 * 1e-4, "stamped with the time it was handed over");
            self.deliveries.push((r.robot, r.step, step));
            let v = 0.01 * r.step as f64;
            out[r.robot as usize - 1] = Some(Command {
                version: PROTOCOL_VERSION,
                robot: r.robot,
                step: r.step,
                sent_ns: 0,
                v,
                omega: 0.0,
                start_by: u64::MAX - 1,
                valid_until: u64::MAX,
                diagnostics: Default::default(),
                brake: 0,
                reserved: 0,
            });
        }
        Ok(Flow::Continue)
    }
    fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
        self.frames.push(f.clone());
        Ok(Flow::Continue)
    }
    fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
        Ok(())
    }
}

fn echo_run(spec: LinkSpec) -> (RunReport, Echo) {
    let mut s = paper_section4();
    s.control_period = Some(10.0 * s.step);
    s.duration = 100.0 * s.step;
    let mut link = Echo { deliveries: vec![], pending: vec![], frames: vec![] };
    let options = RunOptions { link: Some(spec), ..RunOptions::default() };
    let report = run(&mut World::new(s), &mut link, &options).unwrap();
    (report, link)
}

#[test]
fn link_delays_shift_readings_and_commands_by_whole_steps() {
    // 0.3 ms = 3 steps each way, robot 2's link only.
    let spec = LinkSpec { delay_ms: 0.3, jitter_ms: 0.0, loss: 0.0, robot: Some(2), seed: 1 };
    let (report, link) = echo_run(spec);
    for &(robot, sampled, at) in &link.deliveries {
        assert_eq!(at - sampled, if robot == 2 { 3 } else { 0 }, "robot {robot}'s reading of step {sampled}");
    }
    let v = |k: usize, robot: usize| link.frames[k].robots[robot - 1].v;
    assert_eq!((v(0, 1), v(5, 2)), (0.0, 0.0), "robot 2 stands still until its first command arrives");
    assert_eq!(link.frames[5].robots[1].fallback, 0, "waiting for the first command is no fallback");
    assert_eq!(v(6, 2), 0.0, "the answer to step 0 arrives 3 + 3 steps on");
    assert_eq!((v(15, 2), v(16, 2), v(25, 2)), (0.0, 0.1, 0.1), "then each answer 6 steps after its reading");
    assert_eq!((v(10, 1), v(19, 1)), (0.1, 0.1), "robot 1's link is perfect");
    let l = report.link.unwrap();
    assert_eq!((l.readings.sent, l.readings.lost), (11, 0));
    assert!((l.readings.delay_ms_max - 0.3).abs() < 1e-12 && (l.commands.delay_ms_mean - 0.3).abs() < 1e-12, "{l:?}");
    assert_eq!(report.fallback_steps, 0);
}

#[test]
fn a_robot_whose_first_command_never_comes_misses_its_deadline_and_the_run_cannot_pass() {
    // Robot 4's link delays by 100 ms, the whole run of 10 ms: it never gets a command.
    let spec = LinkSpec { delay_ms: 100.0, jitter_ms: 0.0, loss: 0.0, robot: Some(4), seed: 1 };
    let (report, link) = echo_run(spec);
    let watchdog = WATCHDOG_PERIODS * 10;
    let o: Vec<_> = report.outages.iter().filter(|o| o.robot == RobotId::nth(4)).collect();
    assert_eq!(o.len(), 1, "{:?}", report.outages);
    assert_eq!((o[0].first_step, o[0].reason.as_str()), (watchdog + 1, "deadline"));
    assert_eq!(link.frames[watchdog as usize].robots[3].fallback, 0, "waiting within the watchdog is no fallback");
    assert_eq!(link.frames[watchdog as usize + 1].robots[3].fallback, 1);
    assert_eq!(report.fallback_steps, 100 - watchdog, "every step after the watchdog counts");
    assert!(report.outages.iter().all(|o| o.robot == RobotId::nth(4)));
}

#[test]
fn lost_messages_hold_the_last_command_and_the_watchdog_stops_the_robot() {
    let spec = LinkSpec { delay_ms: 0.0, jitter_ms: 0.0, loss: 0.5, robot: Some(3), seed: 11 };
    let (report, link) = echo_run(spec);
    let got: Vec<u64> = link.deliveries.iter().filter(|d| d.0 == 3).map(|d| d.1).collect();
    assert!(got.len() < 11 && !got.is_empty(), "robot 3 got {got:?} of 11 readings");
    assert_eq!(echo_run(spec).1.deliveries, link.deliveries, "the same seed loses the same messages");
    let l = report.link.unwrap();
    assert_eq!(l.readings.sent, 11);
    assert_eq!(l.readings.lost + l.readings.delivered, 11);
    // Between arrivals robot 3 holds the last command that reached it.
    let v3: Vec<f64> = link.frames.iter().map(|f| f.robots[2].v).collect();
    for w in v3.windows(2).filter(|w| w[0] != w[1]) {
        assert!(w[1] > w[0] || w[1] == 0.0, "a change is a newer command (or the watchdog's stop): {w:?}");
    }
    let deadline: Vec<_> = report.outages.iter().filter(|o| o.reason == "deadline").collect();
    assert!(deadline.iter().all(|o| o.robot == RobotId::nth(3)), "only robot 3 can miss its deadline");
}

#[test]
fn a_run_gone_wild_is_stopped_with_the_robot_step_and_quantity() {
    // With the safety layer on, the world holds every sensor point to the speed bound.
    let (report, frames) = run_with(|step, c| {
        if step == 5 {
            c.v = 3e12
        }
    });
    assert!(report.aborted.is_none(), "{:?}", report.aborted);
    let r = frames[5].robots[1];
    let bound = paper_section4().safety.speed_bound;
    assert!((r.v.hypot(paper_section4().sensor_offset * r.omega) - bound).abs() < 1e-9 * bound, "{r:?}");
    // Without it, a wild command is stopped before it is integrated.
    let mut unsafe_run = paper_section4();
    unsafe_run.safety.enabled = false;
    let (report, frames) = run_on(
        unsafe_run.clone(),
        |step, c| {
            if step == 5 {
                c.v = 3e12
            }
        },
        Fallback::Stop,
    );
    let why = report.aborted.expect("aborted");
    assert!(why.contains("robot 2 at step 5") && why.contains("speed 3e12 m/s"), "{why}");
    assert_eq!(frames.len(), 6, "steps 0-5 recorded, nothing integrated after");
    assert_eq!(report.steps, 5);
    let (report, _) = run_on(unsafe_run, |_, c| c.v = 1e8, Fallback::Stop);
    assert!(report.aborted.is_none(), "fast but not wild");
}

#[test]
fn invalid_commands_never_reach_the_integrator() {
    let (report, frames) = run_with(|step, c| match step {
        2 => c.v = f64::NAN,
        4 => c.omega = f64::INFINITY,
        6 => c.step -= 1,
        8 => c.version += 1,
        _ => {}
    });
    assert_eq!(frames.len(), 11);
    for f in &frames {
        for r in &f.robots {
            assert!(r.v.is_finite() && r.omega.is_finite() && r.pose.iter().all(|x| x.is_finite()));
        }
    }
    for step in [2usize, 4, 6, 8] {
        assert_eq!(frames[step].robots[1].fallback, 1, "step {step}");
        assert_eq!((frames[step].robots[1].v, frames[step].robots[1].omega), (0.0, 0.0));
    }
    assert_eq!(frames[3].robots[2].fallback, 1);
    assert_eq!(frames[5].robots[1].fallback, 0);
    let dropped: BTreeMap<String, u64> = report.dropped.into_iter().collect();
    assert_eq!(dropped["non_finite_command"], 2);
    assert_eq!(dropped["stale_step"], 1);
    assert_eq!(dropped["wrong_version"], 1);
    assert_eq!(report.fallback_steps, 5);
    assert_eq!(report.outages.len(), 5);
    assert!(report.outages.iter().any(|o| o.robot == RobotId::nth(3) && o.first_step == 3 && o.reason == "timeout"));
}

/// Agents without memory: robot i answers (1, 0.1 i), robot 2 sends NaN in steps 7-9
/// and a stale duplicate in step 5; the outage of robot 2 spans the snapshot at 8.
struct Stateless {
    frames: Vec<Frame>,
}

impl Link for Stateless {
    fn send_readings(&mut self, _: &[SensorReading]) -> anyhow::Result<Flow> {
        Ok(Flow::Continue)
    }
    fn collect_commands(&mut self, step: u64, _: &[Option<u64>], out: &mut [Option<Command>], extra: &mut Vec<Command>) -> anyhow::Result<Flow> {
        for (i, slot) in out.iter_mut().enumerate() {
            let robot = i as u32 + 1;
            let bad = robot == 2 && (7..=9).contains(&step);
            let v = if bad { f64::NAN } else { 1.0 };
            let c = Command {
                version: PROTOCOL_VERSION,
                robot,
                step,
                sent_ns: 0,
                v,
                omega: 0.1 * robot as f64,
                start_by: u64::MAX - 1,
                valid_until: u64::MAX,
                diagnostics: Default::default(),
                brake: 0,
                reserved: 0,
            };
            *slot = Some(c);
            if robot == 2 && step == 5 {
                extra.push(Command { step: 4, ..c });
            }
        }
        Ok(Flow::Continue)
    }
    fn send_frame(&mut self, f: &Frame) -> anyhow::Result<Flow> {
        self.frames.push(f.clone());
        Ok(Flow::Continue)
    }
    /// As if no monitor were ever connected.
    fn unmonitored_frames(&self) -> u64 {
        self.frames.len() as u64
    }
    fn finish(&mut self, _: &RunReport) -> anyhow::Result<()> {
        Ok(())
    }
}

#[test]
fn a_run_resumed_from_its_snapshot_ends_as_the_uninterrupted_one() {
    let mut s = paper_section4();
    s.duration = 12.0 * s.step;
    let dir = tempfile::tempdir().unwrap();
    let plan = SnapshotPlan { dir: dir.path().to_path_buf(), every: 4, run: "r".into(), epoch: 7 };
    let hold = Fallback::Hold { limit: 1.0 };
    let options = |snapshot| RunOptions { fallback: hold, snapshot, ..RunOptions::default() };
    let mut whole = Stateless { frames: vec![] };
    let want = run(&mut World::new(s.clone()), &mut whole, &options(Some(plan.clone()))).unwrap();

    // The latest snapshot is of step 12; take the one of step 8 by running to 11.
    let mut cut = s.clone();
    cut.duration = 11.0 * s.step;
    run(&mut World::new(cut), &mut Stateless { frames: vec![] }, &options(Some(plan))).unwrap();
    let snap = crate::snapshot::Snapshot::load(dir.path(), "r").unwrap();
    assert_eq!((snap.world.step, snap.epoch), (8, 7));
    let mut world = World::restore(s.clone(), snap.world).unwrap();
    let mut resumed = Stateless { frames: vec![] };
    let got = run_from(&mut world, &mut resumed, &options(None), snap.progress.resuming(8)).unwrap();

    assert_eq!(got.fingerprint, want.fingerprint);
    assert_eq!((got.steps, got.fallback_steps), (want.steps, want.fallback_steps));
    assert_eq!(got.outages, want.outages, "the outage open at the snapshot goes on");
    assert_eq!(got.dropped, want.dropped);
    assert_eq!(got.unmonitored_frames, want.unmonitored_frames, "frames nobody received before the restart count too");
    assert_eq!(got.resumed_from, vec![8]);
    assert!(resumed.frames.iter().all(|f| f.header.incarnation == 1), "frames of a resumed world say so");
    let mut again = resumed.frames.clone();
    again.iter_mut().for_each(|f| f.header.incarnation = 0);
    assert_eq!(again[..], whole.frames[8..], "the same frames from step 8 on (hold inputs included)");
}

#[test]
fn a_saved_loop_state_must_fit_its_run() {
    let state = |last_valid, resumed_from| LoopState { last_valid, resumed_from, ..LoopState::default() };
    assert_eq!(state(vec![Some((0.5, 0.1, 90)), None], vec![40]).check(2, 100), Ok(()));
    let err = |s: LoopState| s.check(2, 100).unwrap_err();
    assert!(err(state(vec![None; 3], vec![])).contains("3 robots"));
    assert!(err(state(vec![None, Some((f64::NAN, 0.0, 5))], vec![])).contains("robot 2's last valid inputs"));
    assert!(err(state(vec![Some((0.1, 0.0, 101))], vec![])).contains("after step 100"));
    assert!(err(state(vec![], vec![150])).contains("resumed from step 150"));
}
