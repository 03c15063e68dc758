//! A reading carried forward to the time its command takes effect (latency compensation
//! of the sampled-data law): a robot answering a reading of time `t` acts from `t + L`,
//! meanwhile moving under the commands already in flight. The law and the safety filter
//! then plan from the predicted state at `t + L`, over the hold that really follows.
//!
//! Predicted from local sensing only: the robot's own motion by dead reckoning, the
//! target at the observer's velocity estimate, the next neighbour turning about the
//! target at the rate estimated from its last two bearings, obstacles and other discs
//! at rest (they move at most about 0.6 m/s in the paper's scenario: 1 cm over 16 ms).

use enclose_common::msg::world_to_agent::SensorReading;
use enclose_common::Vec2;

/// What the robot knows of the lead time `lead` (s) it predicts over.
#[derive(Debug, Clone, Copy)]
pub(super) struct Lead {
    pub lead: f64,
    /// Its own sensor point's displacement over the lead (m) and heading change (rad).
    pub moved: Vec2,
    pub turned: f64,
    /// The target's estimated velocity (m/s).
    pub target_velocity: Vec2,
    /// The next neighbour's estimated angular rate about the target (rad/s,
    /// counter-clockwise positive).
    pub neighbour_rate: f64,
}

/// `reading` as the robot would sense it `l.lead` seconds after its sampling:
///
/// - target: `x_0' = x_0 + v̂_0 L - Δp`,
/// - next neighbour: `x_j' = x_0' + R(ω_j L) (x_j - x_0)`,
/// - obstacles and proximity discs: `x' = x - Δp`,
/// - heading `θ + Δθ`, time `t + L`;
///
/// where: `x_0`, `x_j`, `x` are the sensed vectors from the sensor point (m), `Δp`, `Δθ`
/// the robot's own motion over the lead, `v̂_0` the target velocity estimate (m/s),
/// `ω_j` the neighbour's angular rate about the target (rad/s), `L` the lead (s).
pub(super) fn reading_ahead(reading: &SensorReading, l: &Lead) -> SensorReading {
    let mut r = *reading;
    let target = Vec2::from(reading.target);
    let target_ahead = target + l.target_velocity * l.lead - l.moved;
    r.target = target_ahead.into();
    let about = Vec2::from(reading.neighbour) - target;
    let (sin, cos) = (l.neighbour_rate * l.lead).sin_cos();
    r.neighbour = (target_ahead + Vec2::new(cos * about.x - sin * about.y, sin * about.x + cos * about.y)).into();
    let count = r.obstacle_count as usize;
    for o in r.obstacles.iter_mut().take(count) {
        o.offset = (Vec2::from(o.offset) - l.moved).into();
    }
    let count = r.proximity_count as usize;
    for o in r.proximity.iter_mut().take(count) {
        o.offset = (Vec2::from(o.offset) - l.moved).into();
    }
    r.heading = reading.heading + l.turned;
    r.time = reading.time + l.lead;
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_common::msg::world_to_agent::SensedDisc;

    #[test]
    fn a_target_at_constant_velocity_and_a_neighbour_at_constant_rate_are_where_they_will_be() {
        // Truth: target at (1, 2) + (0.3, -0.1) t; neighbour at radius 4 about it, angle
        // 0.5 + 0.8 t; robot's sensor point at (-3, 0) + (1, 0.5) t; obstacle at (10, 10).
        let target = |t: f64| Vec2::new(1.0 + 0.3 * t, 2.0 - 0.1 * t);
        let neighbour = |t: f64| target(t) + 4.0 * Vec2::new((0.5 + 0.8 * t).cos(), (0.5 + 0.8 * t).sin());
        let me = |t: f64| Vec2::new(-3.0 + t, 0.5 * t);
        let obstacle = Vec2::new(10.0, 10.0);
        let sensed = |t: f64| {
            let mut r = SensorReading::empty(1, 0, t, 0.25);
            r.target = (target(t) - me(t)).into();
            r.neighbour = (neighbour(t) - me(t)).into();
            r.target_visible = 1;
            r.neighbour_visible = 1;
            r.obstacle_count = 1;
            r.obstacles[0] = SensedDisc { offset: (obstacle - me(t)).into(), radius: 2.0 };
            r
        };
        let (t, lead) = (2.0, 0.016);
        let l = Lead { lead, moved: me(t + lead) - me(t), turned: 0.01, target_velocity: Vec2::new(0.3, -0.1), neighbour_rate: 0.8 };
        let ahead = reading_ahead(&sensed(t), &l);
        let truth = sensed(t + lead);
        for (got, want, what) in [
            (ahead.target, truth.target, "target"),
            (ahead.neighbour, truth.neighbour, "neighbour"),
            (ahead.obstacles[0].offset, truth.obstacles[0].offset, "obstacle"),
        ] {
            assert!((Vec2::from(got) - Vec2::from(want)).norm() < 1e-12, "{what}: {got:?} vs {want:?}");
        }
        assert_eq!((ahead.time, ahead.heading, ahead.step), (t + lead, 0.26, 0));
        let none = reading_ahead(&sensed(t), &Lead { lead: 0.0, moved: Vec2::zeros(), turned: 0.0, ..l });
        assert_eq!(none.target, sensed(t).target, "no lead, no change");
    }
}
