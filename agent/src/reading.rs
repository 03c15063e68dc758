//! Which sensor readings an agent takes: checked before anything of them reaches the
//! controller, so that a bad one cannot reset or poison its state.

use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::msg::PROTOCOL_VERSION;
use enclose_common::RobotId;

/// Why robot `robot`'s agent drops `reading`, if it does (the kind is counted and logged
/// once): another protocol version, a reading meant for another robot, or a NaN or
/// infinite value.
pub fn refusal(reading: &SensorReading, robot: RobotId) -> Option<&'static str> {
    if reading.version != PROTOCOL_VERSION {
        Some("agent_wrong_version")
    } else if reading.robot != robot.get() {
        Some("agent_wrong_robot")
    } else if !reading.is_finite() {
        Some("agent_non_finite_reading")
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_finite_readings_of_this_version_for_this_robot_are_taken() {
        let good = SensorReading::empty(2, 7, 0.1, 0.3);
        assert_eq!(refusal(&good, RobotId::nth(2)), None);
        assert_eq!(refusal(&good, RobotId::nth(3)), Some("agent_wrong_robot"));
        let mut r = good;
        r.version += 1;
        assert_eq!(refusal(&r, RobotId::nth(2)), Some("agent_wrong_version"));
        let poisons: [fn(&mut SensorReading); 6] = [
            |r| r.time = f64::NAN,
            |r| r.heading = f64::INFINITY,
            |r| r.target[1] = f64::NAN,
            |r| r.neighbour[0] = f64::NEG_INFINITY,
            |r| {
                r.obstacle_count = 1;
                r.obstacles[0].radius = f64::NAN;
            },
            |r| {
                r.proximity_count = 2;
                r.proximity[1].offset[1] = f64::NAN;
            },
        ];
        for poison in poisons {
            let mut r = good;
            poison(&mut r);
            assert_eq!(refusal(&r, RobotId::nth(2)), Some("agent_non_finite_reading"), "{r:?}");
        }
        // An entry past obstacle_count is not part of the reading.
        let mut r = good;
        r.obstacles[3].offset[0] = f64::NAN;
        assert_eq!(refusal(&r, RobotId::nth(2)), None);
    }
}
