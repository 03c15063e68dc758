//! Whole runs, in-process, of the sampled-data law alone (the safety filter off) on
//! motors with an acceleration limit: the law plans each hold within what the motors can
//! stop from, so that a robot far from its place does not arrive faster than it can brake.
//! Planning as if any speed could be taken within a hold, the same run had robot 2 in the
//! target at 4.8 s and the robots colliding after.

use enclose_common::brief::Law;
use enclose_tests::in_process_summary as run;
use enclose_truth::scenario::paper_section4;

/// Section IV, 30 s, the sampled law at a 0.01 s period, a 50 ms lag and 2 m/s^2, with
/// exact sensors, with 2 cm + 0.01 rad + 5% dropout, and with wheels (and their odometry)
/// off by up to 10% per robot: no contact, and the distance bounds (6), the closing angle
/// (10) and the obstacle margin (18) hold.
#[test]
fn the_sampled_law_alone_keeps_its_distances_on_acceleration_limited_motors() {
    let cases = [("exact sensors", 0.0, 0.0, 0.0, 0.0), ("noisy sensors", 0.02, 0.01, 0.05, 0.0), ("wheels off by up to 10%", 0.0, 0.0, 0.0, 0.1)];
    for (what, noise, compass, dropout, wheels) in cases {
        let mut s = paper_section4();
        s.duration = 30.0;
        s.control_period = Some(0.01);
        s.gains.law = Law::Sampled;
        s.safety.enabled = false;
        s.actuation.lag = 0.05;
        s.actuation.max_accel = Some(2.0);
        s.actuation.odometry_scale_error = wheels;
        s.actuation.seed = 1;
        s.sensing.position_noise = noise;
        s.sensing.heading_noise = compass;
        s.sensing.dropout = dropout;
        s.sensing.seed = 1;
        let v = run(&s, None);
        let c = &v.violations;
        assert_eq!(c.collisions(), 0, "{what}: {c:?} {:?}", v.contacts);
        assert_eq!((c.distance_6, c.closing_angle_10, c.obstacle_18), (0, 0, 0), "{what}: {c:?}");
    }
}
