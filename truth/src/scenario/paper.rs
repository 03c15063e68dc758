//! Section IV of the paper, the default scenario.

use super::{Constraints, FunnelSpec, Gains, Obstacle, RobotSpec, SafetySpec, Scenario, Target};
use crate::motion::Motion;
use enclose_common::math::Direction;
use std::f64::consts::{PI, SQRT_2};

/// The paper's Section IV: five robots, a sinusoidally moving target, two moving
/// obstacles, clockwise encircling (PAPER-NOTES section 1), 200 s at the paper-faithful
/// step of 1e-4 s (PAPER-NOTES section 4).
pub fn paper_section4() -> Scenario {
    let r2 = 35.0 * SQRT_2;
    let robot = |x: f64, y: f64, theta: f64| RobotSpec::at([x, y, theta], 0.5);
    Scenario {
        name: "paper-section4".into(),
        direction: Direction::Clockwise,
        leader: Some(5),
        step: 1e-4,
        control_period: None,
        duration: 200.0,
        sensor_offset: 0.2,
        target: Target {
            radius: 1.0,
            motion: Motion::SinusoidalVelocity { position: [5.0, 5.0], mean_velocity: [0.2, 0.0], amplitude: [0.0, 0.2], angular_frequency: 0.05, phase: 0.0 },
        },
        constraints: Constraints {
            sensing_range: 30.0,
            desired_radius: 5.0,
            angle_min: PI / 6.0,
            angle_max: 11.0 * PI / 24.0,
            desired_angle: 2.0 * PI / 5.0,
            obstacle_range: 15.0,
        },
        funnel: FunnelSpec { limit: 0.005, rate: 0.6, initial_lower: None, initial_upper: None },
        gains: Gains { law: Default::default(), k1: 5.0, k2: 1.0, encircling_rate: 0.5, observer_gamma: [60.0, 60.0], observer_k: [80.0, 80.0] },
        safety: SafetySpec::default(),
        sensing: Default::default(),
        actuation: Default::default(),
        obstacles: vec![
            Obstacle { radius: 3.0, motion: Motion::ConstantVelocity { position: [53.0, 19.0], velocity: [0.0, -0.6] } },
            // From (-5, 35(1 - sqrt 2)) with v = 7 sqrt2 pi/100 [cos(2 pi t/1000 - pi/4), -sin(...)]:
            // a clockwise circle of radius 35 sqrt 2 about (30, -35 sqrt 2), period 1000 s.
            Obstacle { radius: 2.0, motion: Motion::Circular { center: [30.0, -r2], radius: r2, angular_velocity: -2.0 * PI / 1000.0, phase: 0.75 * PI } },
        ],
        robots: vec![robot(9.0, 7.0, 0.0), robot(6.0, 12.0, -PI / 3.0), robot(-1.0, 11.0, 0.0), robot(-4.0, 5.0, PI / 6.0), robot(3.0, 2.0, -3.0 * PI / 4.0)],
    }
}
