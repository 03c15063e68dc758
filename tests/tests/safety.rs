//! Whole runs of the safety layer, in-process: no true collision at coarse steps, next to
//! a robot whose agent is gone, or in the generated rings. `scripts/safety.sh` runs the
//! full-length versions whose figures are in docs/safety-layer.md.

use enclose_common::msg::agent_to_world::Command;
use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::{ByRobot, RobotId};
use enclose_launch::inprocess::InProcessLink;
use enclose_monitor::summary::Summary;
use enclose_monitor::{Monitor, OutputRates};
use enclose_truth::scenario::{paper_section4, ring_scenario, Scenario};
use enclose_truth::world_to_monitor::{Frame, RunReport};
use enclose_world::lockstep::{self, Fallback, Flow, Link, RunOptions};
use enclose_world::World;

/// The in-process link with robot `robot`'s agent cut off over `steps`: the world gets
/// no command from it and applies its fallback, as when the agent is killed.
struct CutOff {
    inner: InProcessLink,
    robot: RobotId,
    steps: std::ops::RangeInclusive<u64>,
}

impl Link for CutOff {
    fn send_readings(&mut self, readings: &[SensorReading]) -> anyhow::Result<Flow> {
        self.inner.send_readings(readings)
    }
    fn collect_commands(&mut self, step: u64, expect: &[Option<u64>], out: &mut [Option<Command>], extra: &mut Vec<Command>) -> anyhow::Result<Flow> {
        let flow = self.inner.collect_commands(step, expect, out, extra)?;
        if self.steps.contains(&step) {
            *out.of_mut(self.robot) = None;
        }
        Ok(flow)
    }
    fn missing_reason(&self, _robot: RobotId) -> &'static str {
        "agent_absent"
    }
    fn send_frame(&mut self, frame: &Frame) -> anyhow::Result<Flow> {
        self.inner.send_frame(frame)
    }
    fn finish(&mut self, report: &RunReport) -> anyhow::Result<()> {
        self.inner.finish(report)
    }
}

/// Runs `s` in-process with `fallback`, robot `cut.0`'s agent cut off from `cut.1` to
/// `cut.2` s if given; returns the summary.
fn run(s: &Scenario, fallback: Fallback, cut: Option<(u32, f64, f64)>) -> Summary {
    run_in(&tempfile::tempdir().unwrap(), s, fallback, cut)
}

/// [`run`] with the run directory `dir`.
fn run_in(dir: &tempfile::TempDir, s: &Scenario, fallback: Fallback, cut: Option<(u32, f64, f64)>) -> Summary {
    let monitor = Monitor::create(dir.path(), s, OutputRates::default(), "safety").unwrap();
    let (robot, from, to) = cut.unwrap_or((1, 1.0, 0.0));
    let steps = (from / s.step).round() as u64..=(to / s.step).round() as u64;
    let mut link = CutOff { inner: InProcessLink::new(s, monitor).unwrap(), robot: RobotId::nth(robot), steps };
    let options = RunOptions { mode: "in-process".into(), fallback, ..RunOptions::default() };
    lockstep::run(&mut World::new(s.clone()), &mut link, &options).unwrap();
    link.inner.summary().expect("summary").clone()
}

fn with_step(step: f64) -> Scenario {
    let mut s = paper_section4();
    s.step = step;
    s
}

#[test]
fn section_4_at_coarse_steps_has_no_true_collision() {
    for step in [2e-4, 5e-4, 1e-3, 1e-2] {
        let s = with_step(step);
        s.validate().unwrap();
        let v = run(&s, Fallback::Stop, None);
        assert_eq!(v.violations.collisions(), 0, "step {step}: {:?}", v.violations);
        let x = &v.extremes;
        assert!(x.min_clearance_robots.value >= 0.0 && x.min_clearance_obstacles.value >= 0.0, "step {step}: {x:?}");
        assert!(v.safety.filter_steps > 0, "step {step}: the filter had work to do");
    }
}

#[test]
fn a_robot_whose_agent_is_gone_is_not_driven_into() {
    // Robot 3's agent cut off for 3 s from t = 20 s: with `stop` it stands in the path of
    // the formation, with `hold` it drives on under its last command.
    let mut s = paper_section4();
    s.duration = 30.0;
    for fallback in [Fallback::Stop, Fallback::Hold { limit: 5.0 }] {
        let v = run(&s, fallback, Some((3, 20.0, 23.0)));
        assert_eq!(v.fallbacks.world_stop_steps, 30_001, "{fallback:?}: the outage happened");
        assert_eq!(v.violations.collisions(), 0, "{fallback:?}: {:?} {:?}", v.violations, v.extremes.min_clearance_robots);
    }
    // Without the filter the robot behind drives into the stopped one: the test above can fail.
    s.safety.enabled = false;
    let v = run(&s, Fallback::Stop, Some((3, 20.0, 23.0)));
    assert!(v.violations.collision_robots > 0, "{:?}", v.extremes.min_clearance_robots);
}

#[test]
fn generated_rings_keep_every_constraint_and_never_collide() {
    for (n, duration) in [(20, 5.0), (100, 2.0), (256, 1.0)] {
        let mut s = ring_scenario(n);
        s.duration = duration;
        let v = run(&s, Fallback::Stop, None);
        assert_eq!(v.violations.collisions(), 0, "n = {n}: {:?}", v.violations);
        assert_eq!(v.verdict, "pass", "n = {n}: {:?}", v.violations);
    }
}

#[test]
fn input_limits_are_respected_by_the_filter_and_enforced_by_the_world() {
    let mut s = paper_section4();
    s.duration = 2.0;
    for r in &mut s.robots {
        r.max_speed = Some(1.5);
        r.max_turn_rate = Some(3.0);
    }
    let dir = tempfile::tempdir().unwrap();
    let v = run_in(&dir, &s, Fallback::Stop, None);
    assert!(v.safety.limit_steps > 0, "the law asks for more than 1.5 m/s at the start: {:?}", v.safety);
    assert_eq!(v.violations.collisions(), 0);
    assert_eq!(v.fallbacks.world_stop_steps, 0, "every filtered command is valid");
    let mut rows = csv::Reader::from_path(dir.path().join("margins.csv")).unwrap();
    let headers = rows.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let (v, w, flag) = (col("v"), col("omega"), col("safety"));
    let mut flagged = 0;
    for row in rows.records() {
        let row = row.unwrap();
        let num = |i: usize| row[i].parse::<f64>().unwrap();
        assert!(num(v).abs() <= 1.5 && num(w).abs() <= 3.0, "applied inputs within the limits: {row:?}");
        flagged += (&row[flag] == "1") as usize;
    }
    assert!(flagged > 0, "margins.csv flags the rows the filter changed");
}

/// Section IV with the sampled-data law at control period `cp` (s), step 1e-4 s.
fn sampled_at(cp: f64) -> Scenario {
    let mut s = paper_section4();
    s.control_period = Some(cp);
    s.gains.law = enclose_common::brief::Law::Sampled;
    s
}

#[test]
fn the_sampled_law_keeps_every_constraint_at_1e_3_s_and_the_hard_ones_at_1e_2_s() {
    let v = run(&sampled_at(1e-3), Fallback::Stop, None);
    assert_eq!(v.verdict, "pass", "{:?} {:?}", v.violations, v.extremes.min_funnel_margin_14);
    assert_eq!(v.steps, 2_000_000);
    let v = run(&sampled_at(1e-2), Fallback::Stop, None);
    let x = &v.violations;
    assert_eq!((x.distance_6, x.closing_angle_10, x.angle_11, x.obstacle_18), (0, 0, 0, 0), "{x:?}");
    assert_eq!(x.collisions(), 0);
}
