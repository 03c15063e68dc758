//! Whole runs of the safety layer on stale readings, in-process: rings under link delay,
//! jitter and loss, small, fast and aliased obstacles, and what validation must refuse.
//! No contact of any kind (at a step, between two, with the target) in any of them; the
//! full-length versions are rows of `scripts/safety.sh`.

use enclose_common::brief::Law;
use enclose_monitor::summary::Summary;
use enclose_truth::link::LinkSpec;
use enclose_truth::motion::Motion;
use enclose_truth::scenario::{paper_section4, ring_scenario, Obstacle, Scenario};

use enclose_tests::in_process_summary as run;

/// The sampled-data law at control period `cp` (s), other discs bounded by `bound` (m/s)
/// and readings up to `max_age` (s) old planned for.
fn sampled(mut s: Scenario, cp: f64, bound: f64, max_age: f64) -> Scenario {
    s.control_period = Some(cp);
    s.gains.law = Law::Sampled;
    s.safety.speed_bound = bound;
    s.safety.max_age = max_age;
    s
}

fn assert_no_contact(v: &Summary, what: &str) {
    assert_eq!(v.violations.collisions(), 0, "{what}: {:?} {:?}", v.violations, v.contacts);
    assert_eq!(v.violations.collision_between_steps, 0, "{what}");
    assert!(v.between_steps.intervals > 0, "{what}: the monitor checked between the steps");
}

fn link(spec: &str) -> LinkSpec {
    LinkSpec::parse(spec).unwrap()
}

/// The 20-robot ring for 6 s, sampled law at 0.05 s, discs bounded by `bound` (m/s),
/// readings up to 0.06 s old planned for.
fn short_ring(bound: f64) -> Scenario {
    let mut s = sampled(ring_scenario(20), 0.05, bound, 0.06);
    s.duration = 6.0;
    s
}

/// `s` run to its end on a link `spec`: no contact of any kind, and every step taken.
fn run_clear(s: &Scenario, spec: &str, what: &str) -> Summary {
    let v = run(s, Some(link(spec)));
    assert_no_contact(&v, what);
    assert_eq!(v.steps, (s.duration / s.step).round() as u64, "{what}: the whole run");
    v
}

#[test]
fn a_ring_on_a_delayed_jittered_and_lossy_link_keeps_every_disc_apart() {
    for (spec, bound, max_age) in [("delay=10,jitter=3", 5.0, 0.06), ("loss=0.2", 5.0, 0.06), ("delay=50,jitter=30", 4.0, 0.17)] {
        let mut s = sampled(ring_scenario(20), 0.05, bound, max_age);
        s.duration = 6.0;
        run_clear(&s, spec, spec);
    }
}

/// Late and noisy at once: a ring on a delayed, jittered link whose sensors are off by up
/// to their declared bounds (2 cm per component, 0.01 rad of compass, 5% of the target,
/// neighbour and obstacle readings missing, a field of view of 3 rad): no contact, and
/// the summary says which sensors ran.
#[test]
fn a_ring_with_noisy_sensors_on_a_delayed_link_keeps_every_disc_apart() {
    let mut s = short_ring(5.0);
    s.sensing.position_noise = 0.02;
    s.sensing.heading_noise = 0.01;
    s.sensing.dropout = 0.05;
    s.sensing.field_of_view = 3.0;
    s.sensing.seed = 2;
    let v = run_clear(&s, "delay=10,jitter=3", "noisy and late");
    assert_eq!(v.sensing.as_ref().map(|x| x.model.dropout), Some(0.05));
    assert!(v.estimation.is_some_and(|e| e.robot_steps > 0), "the target tracks ran: {:?}", v.estimation);
}

/// Real motors on a late, lossy link: a 50 ms lag, 2 m/s^2 and 10 rad/s^2 limits and 2%
/// of wheel scale error, commands lost and expiring (the world brakes hard at the
/// limits): no contact, and the summary names the motors.
#[test]
fn a_ring_with_real_motors_on_a_late_lossy_link_keeps_every_disc_apart() {
    let mut s = short_ring(3.0);
    s.safety.proximity_range = 2.0;
    s.actuation.lag = 0.05;
    s.actuation.max_accel = Some(2.0);
    s.actuation.max_angular_accel = Some(10.0);
    s.actuation.odometry_scale_error = 0.02;
    s.actuation.seed = 3;
    let v = run_clear(&s, "delay=10,jitter=3,loss=0.05", "real motors");
    assert!(v.fallbacks.outages.iter().any(|o| o.reason == "expired"), "a lost command expired and the world braked");
    assert_eq!(v.actuation.as_ref().map(|a| a.max_accel), Some(Some(2.0)));
    assert!(v.safety.brake_steps < 20 * 60_000 / 10, "the robots move, mostly on certified commands: {:?}", v.safety);
}

/// A proximity sensor that misses 5% of the discs (each robot plans for a disc missed up
/// to 6 readings in a row), on a delayed link: no contact. Until a robot has 7 readings
/// it cannot know that nothing it missed is next to it, and brakes.
#[test]
fn a_ring_whose_proximity_sensors_miss_discs_keeps_every_disc_apart() {
    let mut s = short_ring(3.0);
    s.safety.proximity_range = 3.0;
    s.sensing.proximity_dropout = 0.05;
    s.sensing.seed = 4;
    let v = run_clear(&s, "delay=10,jitter=3", "proximity dropout");
    assert_eq!(v.sensing.as_ref().map(|x| x.model.proximity_dropout), Some(0.05));
    // Six readings of 500 steps each for 20 robots, at least, braked at the start.
    assert!(v.safety.brake_steps >= 20 * 6 * 500, "{:?}", v.safety);
}

#[test]
fn a_lost_command_expires_with_its_certificate_and_the_world_brakes_the_robot() {
    let mut s = sampled(ring_scenario(20), 0.05, 5.0, 0.06);
    s.duration = 4.0;
    let v = run(&s, Some(link("loss=0.2")));
    let expired = v.fallbacks.outages.iter().filter(|o| o.reason == "expired").count();
    assert!(expired > 0, "a lost command leaves the robot on its last one only until it expires: {:?}", v.fallbacks.outages.first());
    assert_no_contact(&v, "loss=0.2");
}

#[test]
fn readings_older_than_max_age_are_certified_at_their_own_age_and_counted() {
    // A round trip of 100 ms and more on a filter built for 60 ms: every reading is stale,
    // certified at its own age (up to (1 - 0.05) / 5 - 0.05 = 0.14 s, what the 1 m range
    // carries at 5 m/s), and counted.
    let mut s = sampled(ring_scenario(20), 0.05, 5.0, 0.06);
    s.duration = 3.0;
    let v = run(&s, Some(link("delay=50")));
    assert!(v.safety.stale_reading_steps > 0, "{:?}", v.safety);
    assert!(v.safety.stale_steps < v.safety.stale_reading_steps, "not every stale reading is a brake: {:?}", v.safety);
    assert!(v.safety.stale_steps <= v.safety.brake_steps, "{:?}", v.safety);
    assert_no_contact(&v, "stale readings");
}

/// Section IV's sampled law at 0.01 s on a link whose round trip (20 ms and up to 6 ms
/// of jitter) exceeds the 15 ms `max_age` it plans for: nearly every reading is stale. An
/// agent that braked on each stale reading stood in the target's way and the target,
/// which no filter steers, ran into it (robot 1, from t = 15.07 s). Certified at their
/// own age, the commands keep every disc clear, the target's included, and the robots
/// keep moving: few of the stale steps are brakes.
#[test]
fn a_robot_on_stale_readings_keeps_clear_of_the_target_that_does_not_give_way() {
    let mut s = paper_section4();
    s.control_period = Some(0.01);
    s.gains.law = Law::Sampled;
    s.duration = 20.0;
    let v = run(&s, Some(link("delay=10,jitter=3")));
    assert_no_contact(&v, "stale readings near the target");
    assert!(v.safety.stale_reading_steps > 5 * 180_000, "nearly every robot-step answers a stale reading: {:?}", v.safety);
    assert!(v.safety.stale_steps * 10 < v.safety.stale_reading_steps, "a stale reading is not a brake: {:?}", v.safety);
}

/// Section IV with one more obstacle.
fn with_obstacle(radius: f64, motion: Motion) -> Scenario {
    let mut s = sampled(paper_section4(), 0.1, 5.0, 0.015);
    s.obstacles.push(Obstacle { radius, motion });
    s.duration = 16.0;
    s
}

#[test]
fn a_small_fast_obstacle_across_the_ring_is_avoided() {
    // 0.1 m at 1.2 m/s down through the circle, 4 m right of the target, keeping pace.
    let s = with_obstacle(0.1, Motion::ConstantVelocity { position: [9.0, 20.0], velocity: [0.2, -1.2] });
    let v = run(&s, None);
    assert_no_contact(&v, "small fast obstacle");
    assert!(v.extremes.min_clearance_obstacles.value < s.safety.proximity_range, "it came within the filter's sight: {:?}", v.extremes.min_clearance_obstacles);
}

#[test]
fn an_obstacle_that_looks_still_at_every_reading_is_avoided_or_refused() {
    // A velocity that swings once per 0.1 s hold: sampled at the control period the disc
    // seems to drift at 1 m/s; it moves at up to 3.4 m/s, within the bound of 5 m/s.
    let swinging = |amplitude| Motion::SinusoidalVelocity {
        position: [8.0, 19.0],
        mean_velocity: [0.2, -1.0],
        amplitude: [amplitude, 0.0],
        angular_frequency: std::f64::consts::TAU / 0.1,
        phase: 0.0,
    };
    let s = with_obstacle(0.3, swinging(3.0));
    let v = run(&s, None);
    assert_no_contact(&v, "aliased obstacle");
    assert!(v.extremes.min_clearance_obstacles.value < s.safety.proximity_range, "it came within the filter's sight: {:?}", v.extremes.min_clearance_obstacles);
    // At up to 18.3 m/s it is beyond the bound the filter plans against.
    let fast = with_obstacle(0.3, swinging(18.0)).validate().unwrap_err();
    assert!(fast.iter().any(|x| x.field == "obstacles[2].motion" && x.rule.contains("faster than safety.speed_bound")), "{fast:?}");
}

#[test]
fn settings_no_filter_of_this_kind_can_keep_safe_are_refused() {
    // Robots slower than the target, which carries them into its disc.
    let mut slow = paper_section4();
    for r in &mut slow.robots {
        r.max_speed = Some(0.1);
    }
    let v = slow.validate().unwrap_err();
    assert!(v.iter().any(|x| x.field == "robots[0].max_speed" && x.rule.contains("target")), "{v:?}");
    // Half-second steps with a disc at 12 m/s: it could cross the proximity range unseen.
    let mut coarse = paper_section4();
    coarse.step = 0.5;
    coarse.safety.speed_bound = 12.0;
    let v = coarse.validate().unwrap_err();
    assert!(v.iter().any(|x| x.field == "safety.speed_bound" && x.rule.contains("could not see it coming")), "{v:?}");
    // A proximity sensor that misses a fifth of the discs: one may be missed by 12
    // readings in a row, over which it and the robot close 3.6 m, more than the range.
    let mut missing = sampled(ring_scenario(20), 0.05, 3.0, 0.06);
    missing.safety.proximity_range = 3.0;
    missing.sensing.proximity_dropout = 0.2;
    let v = missing.validate().unwrap_err();
    assert!(v.iter().any(|x| x.field == "sensing.proximity_dropout" && x.rule.contains("12 readings in a row")), "{v:?}");
}
