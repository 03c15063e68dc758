use super::*;
use crate::motion::Motion;
use enclose_common::RobotId;

#[test]
fn paper_scenario_is_valid_and_round_trips_through_toml() {
    let s = paper_section4();
    s.validate().unwrap();
    let text = s.to_toml();
    let back = Scenario::from_toml_str(&text, "printed").unwrap();
    assert_eq!(back, s);
}

#[test]
fn paper_initial_errors_match_reference() {
    // tests/reference/paper-section4.json, t = 0.
    let s = paper_section4();
    let target = s.target.motion.position(0.0);
    let e_rho: Vec<f64> = RobotId::all(5).map(|i| (s.initial_sensor_point(i) - target).norm() - 5.0).collect();
    let want = [-0.34812, 1.91485, 3.34506, 3.82736, -1.19813];
    for (a, b) in e_rho.iter().zip(want) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}

#[test]
fn ring_scenarios_are_valid_and_feasible_for_every_n_up_to_the_limit() {
    for n in 2..=MAX_ROBOTS {
        let s = ring_scenario(n);
        if let Err(v) = s.validate() {
            panic!("n = {n}: {v:?}");
        }
        // At the desired radius, the smallest angle (11) allows keeps neighbours apart.
        let p = s.robot_params(RobotId::nth(1));
        let chord = 2.0 * p.desired_radius * (p.angle_min / 2.0).sin();
        assert!(chord >= 2.0 * p.radius + s.safety.distance - 1e-9, "n = {n}: chord {chord}");
    }
    let (five, paper) = (ring_scenario(5), paper_section4());
    assert_eq!((five.constraints.desired_radius, five.constraints.sensing_range), (5.0, 30.0));
    assert_eq!((&five.obstacles, five.gains.encircling_rate), (&paper.obstacles, 0.5), "up to 12 robots: the paper's scene");
    assert!(ring_scenario(12).constraints.desired_radius == 5.0 && ring_scenario(13).constraints.desired_radius > 5.0);
    let big = ring_scenario(256);
    assert!(big.constraints.desired_radius > 100.0 && big.constraints.sensing_range == big.constraints.desired_radius + 25.0);
}

#[test]
fn feasibility_rules_name_the_robots_and_the_rule() {
    // Two discs overlapping at the start (robot 2 moved onto robot 1).
    let v = broken(|s| s.robots[1].pose = [9.3, 7.2, 0.0]);
    assert!(v.iter().any(|x| x.field == "robots[1].pose" && x.rule.contains("robots 1 and 2") && x.rule.contains("overlap")), "{v:?}");
    // A robot's disc on an obstacle (obstacle 0 moved onto robot 3).
    let v = broken(|s| {
        s.obstacles[0].motion = Motion::Static { position: [-0.8, 13.0] };
        s.constraints.obstacle_range = 4.0;
    });
    assert!(v.iter().any(|x| x.rule.contains("overlaps obstacle 0")), "{v:?}");
    // On the target.
    let v = broken(|s| s.robots[2].pose = [5.3, 5.5, 0.0]);
    assert!(names(&v, "robots[2].pose", "overlaps the target"), "{v:?}");
    // A formation too tight for its robots: 20 robots desired 2 m from the target, 18
    // degrees apart, 0.63 m between neighbours.
    let mut tight = ring_scenario(20);
    tight.constraints.desired_radius = 2.0;
    let v = tight.validate().unwrap_err();
    assert!(v.iter().any(|x| x.field == "robots[0]" && x.rule.contains("robots 1 and 2") && x.rule.contains("cannot hold")), "{v:?}");
    assert!(v.iter().any(|x| x.field == "constraints.desired_angle" && x.rule.contains("robots 20 and 1")), "the leader's closing angle: {v:?}");
    // The safety table.
    let v = broken(|s| s.safety.rate = 1.5);
    assert!(names(&v, "safety.rate", "[0.000001, 1]") || names(&v, "safety.rate", "[1e-6, 1]"), "{v:?}");
    let v = broken(|s| s.safety.rate = 1e-320);
    assert!(names(&v, "safety.rate", "[1e-6, 1]"), "a subnormal rate: {v:?}");
    let v = broken(|s| s.safety.distance = -0.1);
    assert!(names(&v, "safety.distance", "[0, 10] m"), "{v:?}");
    let mut wide = ring_scenario(256);
    wide.safety.proximity_range = 6.0;
    let v = wide.validate().unwrap_err();
    assert!(names(&v, "safety.proximity_range", "more than the 64"), "{v:?}");
    let v = broken(|s| s.robots[0].max_speed = Some(0.0));
    assert!(names(&v, "robots[0].max_speed", "> 0"), "{v:?}");
    // A disc at the speed bound the proximity sensor cannot see coming within one hold.
    let v = broken(|s| {
        s.step = 0.5;
    });
    assert!(names(&v, "safety.speed_bound", "could not see it coming"), "{v:?}");
    // A body faster than the bound the filter plans against.
    let v = broken(|s| s.safety.speed_bound = 0.01);
    assert!(names(&v, "target.motion", "faster than safety.speed_bound = 0.01"), "{v:?}");
    // The target's and the obstacles' own bound: every one of them within it, and it
    // within the bound of every disc.
    let v = broken(|s| s.safety.obstacle_speed_bound = Some(0.5));
    assert!(names(&v, "obstacles[0].motion", "faster than safety.obstacle_speed_bound = 0.5"), "{v:?}");
    assert!(!names(&v, "target.motion", "obstacle_speed_bound"), "the target (0.28 m/s) is within it: {v:?}");
    let v = broken(|s| s.safety.obstacle_speed_bound = Some(25.0));
    assert!(names(&v, "safety.obstacle_speed_bound", "above safety.speed_bound = 20"), "{v:?}");
    let v = broken(|s| s.safety.obstacle_speed_bound = Some(-1.0));
    assert!(names(&v, "safety.obstacle_speed_bound", "the speed bound of the target and the obstacles"), "{v:?}");
    let mut ok = paper_section4();
    ok.safety.obstacle_speed_bound = Some(0.7);
    assert!(ok.validate().is_ok(), "Section IV's bodies go at most 0.6 m/s");
    // Acceleration-limited robots without it are told so before the run.
    let mut limited = paper_section4();
    assert!(limited.advisories().is_empty(), "ideal motors");
    limited.actuation.max_accel = Some(2.0);
    let said = limited.advisories();
    assert!(said.len() == 1 && said[0].contains("obstacle_speed_bound") && said[0].contains("0.600 m/s"), "{said:?}");
    limited.safety.obstacle_speed_bound = Some(0.7);
    assert!(limited.advisories().is_empty());
    // A robot slower than the target, which would carry it along.
    let v = broken(|s| s.robots[3].max_speed = Some(0.1));
    assert!(names(&v, "robots[3].max_speed", "below the top speed 0.2828 m/s of target"), "{v:?}");
}

#[test]
fn the_proximity_capacity_bound_counts_what_can_fit() {
    let mut s = ring_scenario(256);
    s.obstacles.clear();
    s.safety.proximity_range = 1.0;
    // r = 0.5, R_p = 1: ((0.5 + 1 + 2 * 0.5)^2 - 0.5^2) / 0.5^2 = 24 discs, and the target's.
    assert_eq!(proximity_capacity_needed(&s), 25);
    s.robots.truncate(4);
    assert_eq!(proximity_capacity_needed(&s), 4, "never more than the other robots and the target");
}

fn broken(edit: impl FnOnce(&mut Scenario)) -> Vec<Violation> {
    let mut s = paper_section4();
    edit(&mut s);
    s.validate().expect_err("the edit must be refused")
}

fn names(v: &[Violation], field: &str, rule_part: &str) -> bool {
    v.iter().any(|x| x.field == field && x.rule.contains(rule_part))
}

#[test]
fn each_rule_names_its_field_and_rule() {
    let v = broken(|s| s.robots.truncate(1));
    assert!(names(&v, "robots", "n >= 2"), "{v:?}");
    let v = broken(|s| s.constraints.desired_radius = 1.2);
    assert!(names(&v, "constraints.desired_radius", "(8)"), "{v:?}");
    let v = broken(|s| s.constraints.desired_angle = 1.6);
    assert!(names(&v, "constraints.desired_angle", "(13)"), "{v:?}");
    let v = broken(|s| s.constraints.angle_max = 1.6);
    assert!(names(&v, "constraints.angle_max", "(10)"), "{v:?}");
    let v = broken(|s| s.constraints.obstacle_range = 40.0);
    assert!(names(&v, "constraints.obstacle_range", "(r_c, rho_hi]"), "{v:?}");
    let v = broken(|s| s.constraints.obstacle_range = 2.0);
    assert!(names(&v, "constraints.obstacle_range", "(r_c, rho_hi]"), "{v:?}");
    let v = broken(|s| s.gains.k1 = 0.0);
    assert!(names(&v, "gains.k1", "> 0"), "{v:?}");
    let v = broken(|s| s.step = -1e-4);
    assert!(names(&v, "step", "> 0"), "{v:?}");
    let v = broken(|s| s.gains.observer_k[1] = f64::NAN);
    assert!(names(&v, "gains.observer_k[1]", "finite"), "{v:?}");
    let v = broken(|s| s.robots[2].pose = [5.0, 5.5, 0.0]);
    assert!(names(&v, "robots[2].pose", "Assumption 2"), "{v:?}");
    let v = broken(|s| s.robots[1].pose = [9.0, 7.5, 0.0]);
    assert!(names(&v, "robots[0].pose", "Assumption 3"), "{v:?}");
    let v = broken(|s| s.direction = Direction::CounterClockwise);
    assert!(names(&v, "robots[0].pose", "Assumption 3"), "{v:?}");
    let v = broken(|s| s.leader = Some(9));
    assert!(names(&v, "leader", "1..=5"), "{v:?}");
    let v = broken(|s| s.funnel.initial_upper = Some(1.0));
    assert!(names(&v, "funnel.initial_upper", "(15)"), "{v:?}");
    let v = broken(|s| s.obstacles[0].motion = Motion::Static { position: [7.0, 5.0] });
    assert!(names(&v, "obstacles[0].motion", "Assumption 5"), "{v:?}");
}

#[test]
fn unknown_keys_and_wrong_types_are_refused_with_their_name() {
    let text = paper_section4().to_toml().replace("k2 = 1.0", "k2 = 1.0\nk3 = 2.0");
    let e = Scenario::from_toml_str(&text, "x.toml").unwrap_err().to_string();
    assert!(e.contains("x.toml") && e.contains("k3"), "{e}");
    let text = paper_section4().to_toml().replace("k2 = 1.0", "k2 = \"one\"");
    let e = Scenario::from_toml_str(&text, "x.toml").unwrap_err().to_string();
    assert!(e.contains("k2"), "{e}");
}

#[test]
fn absurd_but_finite_numbers_are_refused_with_field_value_and_limit() {
    let circle = |s: &mut Scenario| match &mut s.obstacles[1].motion {
        Motion::Circular { angular_velocity, .. } => *angular_velocity = 5e3,
        _ => unreachable!(),
    };
    type Edit = Box<dyn Fn(&mut Scenario)>;
    let cases: Vec<(Edit, &str, &str)> = vec![
        (
            Box::new(|s| {
                s.target.motion = match s.target.motion {
                    Motion::SinusoidalVelocity { position, amplitude, angular_frequency, phase, .. } => {
                        Motion::SinusoidalVelocity { position, mean_velocity: [1e308, -1e308], amplitude, angular_frequency, phase }
                    }
                    m => m,
                }
            }),
            "target.motion",
            "top speed must lie in [0, 100] m/s",
        ),
        (Box::new(|s| s.robots[0].radius = 1e-320), "robots[0].radius", "[0.001, 1e5] m"),
        (Box::new(|s| s.gains.k2 = 1e308), "gains.k2", "[1e-6, 1e6]"),
        (Box::new(|s| s.gains.encircling_rate = 1e-320), "gains.encircling_rate", "[1e-6, 1000] 1/s"),
        (Box::new(|s| s.obstacles[0].motion = Motion::ConstantVelocity { position: [53.0, 19.0], velocity: [1e308, 0.0] }), "obstacles[0].motion", "top speed"),
        (Box::new(|s| s.robots[2].pose[0] = 3e6), "robots[2].pose[0]", "[-1e6, 1e6] m"),
        (Box::new(|s| s.step = 5.0), "step", "[1e-6, 1] s"),
        (Box::new(circle), "obstacles[1].motion.angular_velocity", "|angular velocity|"),
        (Box::new(|s| s.duration = 1e7), "duration", "[0, 1e6] s"),
    ];
    for (edit, field, limit) in cases {
        let v = broken(edit);
        assert!(v.iter().any(|x| x.field == field && x.rule.contains(limit)), "{field}: {v:?}");
        assert!(v.iter().all(|x| !x.value.is_empty()), "the value is named: {v:?}");
    }
    // A speed within its limit that still carries the target too far over the run.
    let v = broken(|s| {
        s.duration = 9e5;
        s.step = 1.0;
        s.target.motion = Motion::ConstantVelocity { position: [5.0, 5.0], velocity: [50.0, 0.0] };
    });
    assert!(names(&v, "target.motion", "would travel"), "{v:?}");
}

#[test]
fn a_first_command_that_would_overflow_is_refused() {
    // Robot 1's sensor point a hair outside rho_lo = 1.5 m: the distance barrier's terms
    // there are ~1e36, far beyond any speed.
    let v = broken(|s| {
        let target = s.target.motion.position(0.0);
        let at = target + Vec2::new(1.5 + 1e-12, 0.0) - Vec2::new(s.sensor_offset, 0.0);
        s.robots[0].pose = [at.x, at.y, 0.0];
        s.robots[0].angle_min = None;
    });
    assert!(v.iter().any(|x| x.field == "robots[0]" && x.rule.contains("first command")), "{v:?}");
}

#[test]
fn bad_sensing_values_are_refused_naming_the_field() {
    let v = broken(|s| {
        s.sensing.position_noise = -0.01;
        s.sensing.dropout = 1.0;
        s.sensing.field_of_view = 0.0;
    });
    for field in ["sensing.position_noise", "sensing.dropout", "sensing.field_of_view"] {
        assert!(v.iter().any(|x| x.field == field), "{field} not named: {v:?}");
    }
    let dropout = v.iter().find(|x| x.field == "sensing.dropout").unwrap();
    assert!(dropout.value == "1.0" && dropout.rule.contains("[0, 1)"), "{dropout:?}");
    // Noise so large that a disc at the edge of the proximity range cannot be told from
    // one in contact: refused by what it breaks.
    let v = broken(|s| s.sensing.position_noise = 0.3);
    assert!(v.iter().any(|x| x.field == "sensing.position_noise" && x.rule.contains("proximity range")), "{v:?}");
    // A modest table is valid, printed and read back, and absent when exact.
    let mut s = paper_section4();
    s.sensing.position_noise = 0.02;
    s.sensing.seed = 4;
    s.validate().unwrap();
    assert_eq!(Scenario::from_toml_str(&s.to_toml(), "printed").unwrap(), s);
    assert!(!paper_section4().to_toml().contains("[sensing]"));
}

#[test]
fn bad_actuation_values_are_refused_naming_the_field() {
    let v = broken(|s| {
        s.actuation.lag = -0.05;
        s.actuation.max_accel = Some(0.0);
        s.actuation.odometry_scale_error = 0.7;
    });
    for field in ["actuation.lag", "actuation.max_accel", "actuation.odometry_scale_error"] {
        assert!(v.iter().any(|x| x.field == field), "{field} not named: {v:?}");
    }
    let lag = v.iter().find(|x| x.field == "actuation.lag").unwrap();
    assert!(lag.value == "-0.05" && lag.rule.contains("[0, 10]"), "{lag:?}");
    // A table with limits is valid, printed and read back (an absent limit is none), and
    // absent when the motors are ideal.
    let mut s = paper_section4();
    s.actuation.lag = 0.05;
    s.actuation.max_accel = Some(2.0);
    s.validate().unwrap();
    let printed = s.to_toml();
    assert!(printed.contains("[actuation]") && !printed.contains("max_angular_accel"), "{printed}");
    assert_eq!(Scenario::from_toml_str(&printed, "printed").unwrap(), s);
    assert!(!paper_section4().to_toml().contains("[actuation]"));
}
