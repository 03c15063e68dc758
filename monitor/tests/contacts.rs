//! Contacts the monitor must not miss: an obstacle through a robot between two coarse
//! steps, and a robot's disc on the target's.

use enclose_common::kinematics::{unicycle_step, Pose};
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_monitor::summary::Summary;
use enclose_monitor::{Monitor, OutputRates};
use enclose_truth::motion::Motion;
use enclose_truth::scenario::{paper_section4, Obstacle, Scenario};
use enclose_truth::world_to_monitor::{Frame, FrameHeader, ObstacleTruth, RobotTruth, RunReport};

const TARGET: [f64; 2] = [5.0, 5.0];

/// Section IV with a static target at (5, 5), the given obstacles, and step `dt` over
/// one step.
fn scenario(dt: f64, obstacles: Vec<Obstacle>) -> Scenario {
    let mut s = paper_section4();
    (s.step, s.duration) = (dt, dt);
    s.target.motion = Motion::Static { position: TARGET };
    s.obstacles = obstacles;
    s
}

/// Robots whose sensor points are at `(rho, bearing)` about the target at t = 0, heading
/// 0, driving at `v` (m/s).
fn robots(s: &Scenario, at: &[(f64, f64)], v: f64) -> Vec<RobotTruth> {
    let d = s.sensor_offset;
    let pose = |&(rho, b): &(f64, f64)| [TARGET[0] + rho * f64::cos(b) - d, TARGET[1] + rho * f64::sin(b), 0.0];
    at.iter().map(|p| RobotTruth { pose: pose(p), v, ..RobotTruth::default() }).collect()
}

/// The frame of step `k` of `s` with `robots` moved exactly from their poses at step 0.
fn frame(s: &Scenario, robots: &[RobotTruth], k: u64) -> Frame {
    let t = k as f64 * s.step;
    let mut obstacles = [ObstacleTruth::default(); enclose_common::msg::MAX_SENSED_OBSTACLES];
    for (slot, o) in obstacles.iter_mut().zip(&s.obstacles) {
        *slot = ObstacleTruth { position: o.motion.position(t).into(), radius: o.radius };
    }
    let header = FrameHeader {
        version: PROTOCOL_VERSION,
        robot_count: robots.len() as u32,
        step: k,
        time: t,
        target: s.target.motion.position(t).into(),
        obstacle_count: s.obstacles.len() as u32,
        obstacles,
        ..FrameHeader::default()
    };
    let moved = robots.iter().map(|r| {
        let p = unicycle_step(&Pose { x: r.pose[0], y: r.pose[1], theta: r.pose[2] }, r.v, r.omega, t);
        RobotTruth { pose: [p.x, p.y, p.theta], ..*r }
    });
    Frame { header, robots: moved.collect() }
}

/// Monitors steps 0 and 1 of `s` with `robots`.
fn run(s: &Scenario, robots: &[RobotTruth]) -> Summary {
    let dir = tempfile::tempdir().unwrap();
    let mut m = Monitor::create(dir.path(), s, OutputRates::default(), "contacts").unwrap();
    for k in 0..=1 {
        assert_eq!(m.observe(&frame(s, robots, k)).unwrap(), None);
    }
    let summary = m.finish(&RunReport { steps: 1, mode: "test".into(), ..RunReport::default() }).unwrap();
    let (text, pass) = enclose_monitor::show::summary_text(dir.path()).unwrap();
    assert_eq!(pass, summary.verdict == "pass", "{text}");
    summary
}

/// 2 pi / 5: the robots evenly spread.
const SPREAD: f64 = 2.0 * std::f64::consts::PI / 5.0;

fn ring() -> Vec<(f64, f64)> {
    (0..5).map(|i| (5.0, 0.5 + i as f64 * SPREAD)).collect()
}

#[test]
fn a_fast_obstacle_through_a_slow_robot_between_two_coarse_steps_fails_the_run() {
    // Across robot 1's ray at its sensor point, tangentially: 4 m to one side at t = 0,
    // 4 m to the other at t = 0.1 s (80 m/s), outside every orbit at both steps.
    let b = 0.5f64;
    let (radial, tangent, dt) = ([b.cos(), b.sin()], [-b.sin(), b.cos()], 0.1);
    let start = [TARGET[0] + 5.0 * radial[0] - 4.0 * tangent[0], TARGET[1] + 5.0 * radial[1] - 4.0 * tangent[1]];
    let velocity = [80.0 * tangent[0], 80.0 * tangent[1]];
    let fast = Obstacle { radius: 0.3, motion: Motion::ConstantVelocity { position: start, velocity } };
    let s = scenario(dt, vec![fast]);
    let r = robots(&s, &ring(), 0.1);
    let v = run(&s, &r);
    let x = &v.violations;
    assert_eq!((x.collision_robots, x.collision_obstacles, x.collision_target), (0, 0, 0), "both step instants are clear: {x:?}");
    assert!(x.paper_constraints_hold(), "{x:?}");
    assert_eq!(x.collision_between_steps, 1, "robot 1, once: {x:?}");
    assert_eq!(v.verdict, "fail");
    assert!(v.extremes.min_clearance_obstacles.value > 2.0);
    assert!(v.extremes.min_clearance_between_steps.value < 0.0, "{:?}", v.extremes.min_clearance_between_steps);
    let c = &v.contacts[0];
    assert_eq!((c.robot.get(), c.other.as_str(), c.between_steps), (1, "obstacle 1", true), "{c:?}");
    assert!(c.t > 0.0 && c.t < dt && c.clearance < 0.0, "{c:?}");
    // 80 m/s for 0.1 s is more than any robot's clearance: stage one proves none clear,
    // and the bisection clears all but robot 1.
    assert_eq!((v.between_steps.intervals, v.between_steps.robot_intervals_bisected), (1, 5), "{:?}", v.between_steps);
}

#[test]
fn the_same_obstacle_passing_wide_of_the_robot_is_proven_clear() {
    let b = 0.5f64;
    let side = 1.5; // m off robot 1's ray: clearance 1.5 - 0.5 - 0.3 at the closest.
    let start = [TARGET[0] + 8.0 * b.cos() - side * b.sin(), TARGET[1] + 8.0 * b.sin() + side * b.cos()];
    let fast = Obstacle { radius: 0.3, motion: Motion::ConstantVelocity { position: start, velocity: [-60.0 * b.cos(), -60.0 * b.sin()] } };
    let s = scenario(0.1, vec![fast]);
    let v = run(&s, &robots(&s, &ring(), 0.1));
    assert_eq!(v.violations.collisions(), 0, "{:?}", v.violations);
    let m = v.extremes.min_clearance_between_steps;
    assert!(m.value >= 0.0 && m.value <= 0.7 + 1e-9 && m.robot == 1, "certified, below the true 0.7 m: {m:?}");
    assert!(v.contacts.is_empty());
}

#[test]
fn a_robot_on_the_target_is_a_collision_of_its_own() {
    // Robot 1's sensor point 1.2 m from the target's centre: r_1 + r_0 = 1.5 m.
    let mut at = ring();
    at[0].0 = 1.2;
    let s = scenario(1e-3, Vec::new());
    let v = run(&s, &robots(&s, &at, 0.0));
    let x = &v.violations;
    assert_eq!((x.collision_target, x.collision_robots, x.collision_between_steps), (2, 0, 0), "robot 1 at both steps: {x:?}");
    assert_eq!(v.verdict, "fail");
    let e = v.extremes.min_clearance_target;
    assert!((e.value + 0.3).abs() < 1e-9 && e.robot == 1, "{e:?}");
    let c = &v.contacts[0];
    assert_eq!((c.robot.get(), c.other.as_str(), c.between_steps), (1, "target", false), "{c:?}");
}
