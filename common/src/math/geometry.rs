//! Bearings, included angles and the sensor-point Jacobian (2), (3), (5), (9)-(10).

use crate::Vec2;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// Encircling direction: the sign `s` of PAPER-NOTES section 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// `s = +1`.
    CounterClockwise,
    /// `s = -1` (the paper's Section IV).
    Clockwise,
}

impl Direction {
    /// The sign `s`: +1 counter-clockwise, -1 clockwise.
    pub fn sign(self) -> f64 {
        match self {
            Direction::CounterClockwise => 1.0,
            Direction::Clockwise => -1.0,
        }
    }
}

/// Wraps an angle into `[0, 2 pi)`.
pub fn wrap_to_2pi(angle: f64) -> f64 {
    let w = angle.rem_euclid(TAU);
    // rem_euclid can return exactly TAU for tiny negative inputs through rounding.
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// Wraps an angle into `[-pi, pi)`.
pub fn wrap_to_pi(angle: f64) -> f64 {
    wrap_to_2pi(angle + PI) - PI
}

/// Bearing `phi` of a vector (5): the angle of `v` from the world's x axis, in `(-pi, pi]`.
pub fn bearing(v: &Vec2) -> f64 {
    v.y.atan2(v.x)
}

/// Signed, wrapped included angle between robot `i` and its next neighbour (9), with the
/// convention of PAPER-NOTES section 1:
/// `alpha_{i,i+} = wrap_[0,2pi)( s * (phi_i - phi_{i+}) )`.
///
/// where:
/// - `bearing_i`, `bearing_next`: bearings `phi_i`, `phi_{i+}` of the target-to-sensor vectors (rad)
/// - `direction`: encircling direction giving `s`
///
/// Returns the included angle in `[0, 2 pi)` (rad).
pub fn included_angle(bearing_i: f64, bearing_next: f64, direction: Direction) -> f64 {
    wrap_to_2pi(direction.sign() * (bearing_i - bearing_next))
}

/// Included angle of the robot that carries the encircling speed (10):
/// `alpha_{n,1} = 2 pi - sum_{i != n} alpha_{i,i+}`.
pub fn closing_angle(follower_angles: impl IntoIterator<Item = f64>) -> f64 {
    TAU - follower_angles.into_iter().sum::<f64>()
}

/// Distance (19) from robot `i`'s orbit to an obstacle's centre: `rho*_i = rho_0c - rho_i`,
/// with `rho_0c` (16) the target-to-obstacle distance.
///
/// where:
/// - `target_to_obstacle`: `p_ob - p0`, e.g. the difference of two sensed vectors (m)
/// - `rho`: `rho_i` (4) (m)
///
/// Returns `rho*_i` (m); (18) asks `rho*_i > r_ci`.
pub fn orbit_obstacle_distance(target_to_obstacle: &Vec2, rho: f64) -> f64 {
    target_to_obstacle.norm() - rho
}

/// Unit tangent `phibar_i = R(s pi/2) phi_i` (PAPER-NOTES section 1): `phi_i` rotated by
/// +90 degrees for counter-clockwise encircling and by -90 degrees for clockwise.
pub fn tangent(phi: &Vec2, direction: Direction) -> Vec2 {
    let s = direction.sign();
    Vec2::new(-s * phi.y, s * phi.x)
}

/// Sensor point of a robot: `p_si = p_i + d [cos theta_i, sin theta_i]` (below (1)).
///
/// where:
/// - `position`: robot position `p_i` (m)
/// - `heading`: heading `theta_i` (rad)
/// - `offset`: sensor offset `d` (m)
pub fn sensor_point(position: &Vec2, heading: f64, offset: f64) -> Vec2 {
    position + offset * Vec2::new(heading.cos(), heading.sin())
}

/// Inverse of the input matrix `H_i` of (3): maps a desired sensor-point velocity
/// `pdot_si` to the unicycle inputs `u_i = [v_i, omega_i] = H_i^{-1} pdot_si`.
///
/// `H_i = [[cos theta, -d sin theta], [sin theta, d cos theta]]`, `det H_i = d`, so
/// `H_i^{-1} = [[cos theta, sin theta], [-sin theta / d, cos theta / d]]`.
///
/// where:
/// - `heading`: `theta_i` (rad)
/// - `offset`: `d` (m), non-zero
/// - `velocity`: desired sensor-point velocity (m/s)
///
/// Returns `(v, omega)` in (m/s, rad/s).
pub fn inverse_input_map(heading: f64, offset: f64, velocity: &Vec2) -> (f64, f64) {
    let (s, c) = heading.sin_cos();
    let v = c * velocity.x + s * velocity.y;
    let omega = (-s * velocity.x + c * velocity.y) / offset;
    (v, omega)
}

/// The input matrix `H_i` of (3) applied to `u_i`: the sensor-point velocity (2).
pub fn input_map(heading: f64, offset: f64, v: f64, omega: f64) -> Vec2 {
    let (s, c) = heading.sin_cos();
    Vec2::new(c * v - offset * s * omega, s * v + offset * c * omega)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn paper_initial_angles_are_inside_bounds_only_clockwise() {
        // PAPER-NOTES section 1: bearings 27, 82, 135, 180, 236 degrees.
        let b: Vec<f64> = [27.0f64, 82.0, 135.0, 180.0, 236.0].iter().map(|d| d.to_radians()).collect();
        for i in 0..4 {
            let cw = included_angle(b[i], b[i + 1], Direction::Clockwise);
            assert!(cw > PI / 6.0 && cw < 11.0 * PI / 24.0, "clockwise angle {cw}");
            let ccw = included_angle(b[i], b[i + 1], Direction::CounterClockwise);
            assert!(ccw > 11.0 * PI / 24.0, "counter-clockwise angle {ccw}");
        }
    }

    #[test]
    fn orbit_obstacle_distance_is_the_gap_on_the_target_obstacle_line() {
        // Target at the origin, obstacle centre at (10, 0), orbit radius 4: the orbit's
        // point on that line is (4, 0), 6 m from the obstacle.
        assert_eq!(orbit_obstacle_distance(&Vec2::new(10.0, 0.0), 4.0), 6.0);
        let d = orbit_obstacle_distance(&Vec2::new(3.0, 4.0), 2.0);
        assert!((d - 3.0).abs() < 1e-15);
    }

    #[test]
    fn inverse_input_map_inverts_input_map() {
        let (v, w) = inverse_input_map(0.7, 0.2, &input_map(0.7, 0.2, 1.3, -0.4));
        assert!((v - 1.3).abs() < 1e-12 && (w + 0.4).abs() < 1e-12);
    }

    #[test]
    fn tangent_is_orthogonal_and_turns_with_direction() {
        let phi = Vec2::new(1.0, 0.0);
        assert_eq!(tangent(&phi, Direction::CounterClockwise), Vec2::new(0.0, 1.0));
        assert_eq!(tangent(&phi, Direction::Clockwise), Vec2::new(0.0, -1.0));
    }

    proptest! {
        #[test]
        fn wrap_to_2pi_is_in_range_and_congruent(a in -1e4f64..1e4) {
            let w = wrap_to_2pi(a);
            prop_assert!((0.0..TAU).contains(&w));
            let k = ((a - w) / TAU).round();
            prop_assert!((a - w - k * TAU).abs() < 1e-9);
        }

        #[test]
        fn wrap_to_pi_is_in_range(a in -1e4f64..1e4) {
            let w = wrap_to_pi(a);
            prop_assert!((-PI..PI).contains(&w));
            prop_assert!(wrap_to_2pi(w - a).min(TAU - wrap_to_2pi(w - a)) < 1e-9);
        }

        #[test]
        fn included_angles_of_an_ordered_ring_sum_to_2pi(
            start in -PI..PI,
            gaps in proptest::collection::vec(0.05f64..1.2, 2..8),
            ccw in any::<bool>(),
        ) {
            // Robots placed in encircling order: each next neighbour lies behind by `gap`
            // against the direction of motion, so its angle is `gap`.
            prop_assume!(gaps.iter().sum::<f64>() < TAU - 0.05);
            let dir = if ccw { Direction::CounterClockwise } else { Direction::Clockwise };
            let s = dir.sign();
            let mut bearings = vec![start];
            for g in &gaps { let last = *bearings.last().unwrap(); bearings.push(wrap_to_pi(last - s * g)); }
            let angles: Vec<f64> = bearings.windows(2).map(|w| included_angle(w[0], w[1], dir)).collect();
            for (a, g) in angles.iter().zip(&gaps) { prop_assert!((a - g).abs() < 1e-9); }
            let close = included_angle(*bearings.last().unwrap(), bearings[0], dir);
            prop_assert!((closing_angle(angles.iter().copied()) - close).abs() < 1e-9);
        }

        #[test]
        fn included_angle_swaps_to_complement(a in -PI..PI, b in -PI..PI) {
            prop_assume!(wrap_to_2pi(a - b) > 1e-9 && wrap_to_2pi(a - b) < TAU - 1e-9);
            let x = included_angle(a, b, Direction::Clockwise);
            let y = included_angle(b, a, Direction::Clockwise);
            prop_assert!((x + y - TAU).abs() < 1e-9);
            let z = included_angle(a, b, Direction::CounterClockwise);
            prop_assert!((x + z - TAU).abs() < 1e-9);
        }
    }
}
