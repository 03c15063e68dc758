use super::*;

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
    // shared/reference/paper-section4.json, t = 0.
    let s = paper_section4();
    let target = s.target.motion.position(0.0);
    let e_rho: Vec<f64> = (1..=5).map(|i| (s.initial_sensor_point(i) - target).norm() - 5.0).collect();
    let want = [-0.34812, 1.91485, 3.34506, 3.82736, -1.19813];
    for (a, b) in e_rho.iter().zip(want) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}

#[test]
fn ring_scenarios_are_valid() {
    for n in [2, 3, 4, 5, 6, 8, 12, 20, 40, 64] {
        let s = ring_scenario(n);
        if let Err(v) = s.validate() {
            panic!("n = {n}: {v:?}");
        }
    }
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
