//! `/scene`: one `foxglove.SceneUpdate` a recorded step, on the world's axes (frame
//! `world`, metres, z up): each robot as a disc with its heading and sensor point, its
//! sensing and proximity ranges and, while in range, the link to the neighbour it senses
//! (i -> i+); the
//! target, the desired circle around it, and the obstacles. A robot violating any
//! constraint at the step is drawn red.

use crate::checks::RobotMargins;
use enclose_common::math::geometry::sensor_point;
use enclose_common::Vec2;
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::Frame;
use foxglove::messages::{
    line_primitive, ArrowPrimitive, Color, CylinderPrimitive, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive,
    TextPrimitive, Timestamp, Vector3,
};

/// The coordinate frame every entity is drawn in.
pub const FRAME_ID: &str = "world";

/// What of the scenario the scene draws, resolved once.
pub struct SceneGeometry {
    offset: f64,
    radii: Vec<f64>,
    sensing: Vec<f64>,
    desired: f64,
    proximity: f64,
    target_radius: f64,
    /// `next[i]`: the robot (0-based) that robot i senses.
    next: Vec<usize>,
}

impl SceneGeometry {
    pub fn new(s: &Scenario) -> Self {
        let n = s.robot_count();
        let params: Vec<_> = (1..=n).map(|id| s.robot_params(id)).collect();
        Self {
            offset: s.sensor_offset,
            radii: params.iter().map(|p| p.radius).collect(),
            sensing: params.iter().map(|p| p.rho_max).collect(),
            desired: params.first().map_or(0.0, |p| p.desired_radius),
            proximity: s.safety.proximity_range,
            target_radius: s.target.radius,
            next: (1..=n).map(|id| s.next_neighbour(id) - 1).collect(),
        }
    }

    /// The scene of `frame` (its margins in `margins`, robot order).
    pub fn update(&self, frame: &Frame, margins: &[RobotMargins]) -> SceneUpdate {
        let stamp = timestamp(frame.header.time);
        let target = Vec2::new(frame.header.target[0], frame.header.target[1]);
        let points: Vec<Vec2> = frame.robots.iter().map(|r| sensor_point(&Vec2::new(r.pose[0], r.pose[1]), r.pose[2], self.offset)).collect();
        let mut entities = Vec::with_capacity(frame.robots.len() + 3);
        for (i, r) in frame.robots.iter().enumerate() {
            let violated = margins.get(i).is_some_and(RobotMargins::violated);
            let colour = if violated { RED } else { BLUE };
            let centre = Vec2::new(r.pose[0], r.pose[1]);
            let link = points[self.next[i]];
            // The link only while the robot senses its neighbour (within its range).
            let sensed = (link - points[i]).norm() <= self.sensing[i];
            entities.push(SceneEntity {
                timestamp: Some(stamp),
                frame_id: FRAME_ID.into(),
                id: format!("robot/{}", i + 1),
                cylinders: vec![disc(centre, self.radii[i], colour)],
                arrows: vec![ArrowPrimitive {
                    pose: Some(pose(centre, r.pose[2])),
                    shaft_length: self.radii[i],
                    shaft_diameter: 0.05 * self.radii[i],
                    head_length: 0.4 * self.radii[i],
                    head_diameter: 0.2 * self.radii[i],
                    color: Some(colour),
                }],
                spheres: vec![ball(points[i], 0.05, BLACK)],
                lines: [
                    Some(circle(points[i], self.sensing[i], FAINT)),
                    Some(circle(centre, self.radii[i] + self.proximity, FAINT_ORANGE)),
                    sensed.then(|| segment(points[i], link, if violated { RED } else { GREY })),
                ]
                .into_iter()
                .flatten()
                .collect(),
                texts: vec![label(centre, self.radii[i], i + 1)],
                ..Default::default()
            });
        }
        entities.push(SceneEntity {
            timestamp: Some(stamp),
            frame_id: FRAME_ID.into(),
            id: "target".into(),
            cylinders: vec![disc(target, self.target_radius, GREEN)],
            lines: vec![circle(target, self.desired, GREEN)],
            ..Default::default()
        });
        entities.push(SceneEntity {
            timestamp: Some(stamp),
            frame_id: FRAME_ID.into(),
            id: "obstacles".into(),
            cylinders: frame.obstacles().iter().map(|o| disc(Vec2::new(o.position[0], o.position[1]), o.radius, BROWN)).collect(),
            ..Default::default()
        });
        SceneUpdate { deletions: Vec::new(), entities }
    }
}

/// Simulated time (s) as a timestamp since the epoch.
pub fn timestamp(t: f64) -> Timestamp {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}
const RED: Color = rgba(0.85, 0.1, 0.1, 1.0);
const BLUE: Color = rgba(0.2, 0.4, 0.85, 0.9);
const GREEN: Color = rgba(0.1, 0.6, 0.2, 0.8);
const BROWN: Color = rgba(0.45, 0.3, 0.15, 0.9);
const BLACK: Color = rgba(0.0, 0.0, 0.0, 1.0);
const GREY: Color = rgba(0.4, 0.4, 0.4, 0.8);
const FAINT: Color = rgba(0.2, 0.4, 0.85, 0.25);
const FAINT_ORANGE: Color = rgba(0.95, 0.55, 0.1, 0.35);

fn pose(p: Vec2, heading: f64) -> Pose {
    let half = 0.5 * heading;
    Pose { position: Some(Vector3 { x: p.x, y: p.y, z: 0.0 }), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: half.sin(), w: half.cos() }) }
}

fn disc(centre: Vec2, radius: f64, color: Color) -> CylinderPrimitive {
    CylinderPrimitive {
        pose: Some(pose(centre, 0.0)),
        size: Some(Vector3 { x: 2.0 * radius, y: 2.0 * radius, z: 0.02 }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: Some(color),
    }
}

fn ball(centre: Vec2, radius: f64, color: Color) -> SpherePrimitive {
    SpherePrimitive { pose: Some(pose(centre, 0.0)), size: Some(Vector3 { x: 2.0 * radius, y: 2.0 * radius, z: 2.0 * radius }), color: Some(color) }
}

/// Sides of the polygon a circle is drawn as.
const CIRCLE_SIDES: usize = 24;

fn circle(centre: Vec2, radius: f64, color: Color) -> LinePrimitive {
    let points = (0..CIRCLE_SIDES)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / CIRCLE_SIDES as f64;
            Point3 { x: centre.x + radius * a.cos(), y: centre.y + radius * a.sin(), z: 0.0 }
        })
        .collect();
    line(line_primitive::Type::LineLoop, points, color)
}

fn segment(a: Vec2, b: Vec2, color: Color) -> LinePrimitive {
    line(line_primitive::Type::LineStrip, vec![Point3 { x: a.x, y: a.y, z: 0.0 }, Point3 { x: b.x, y: b.y, z: 0.0 }], color)
}

fn line(kind: line_primitive::Type, points: Vec<Point3>, color: Color) -> LinePrimitive {
    LinePrimitive { r#type: kind as i32, pose: Some(pose(Vec2::zeros(), 0.0)), thickness: 0.03, points, color: Some(color), ..Default::default() }
}

fn label(centre: Vec2, radius: f64, robot: usize) -> TextPrimitive {
    TextPrimitive {
        pose: Some(pose(centre + Vec2::new(0.0, 1.5 * radius), 0.0)),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: Some(BLACK),
        text: robot.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_truth::world_to_monitor::{FrameHeader, RobotTruth};

    fn margins(robot: usize, clearance: f64) -> RobotMargins {
        RobotMargins {
            robot,
            rho: 2.0,
            e_rho: 0.0,
            distance_margin: 0.5,
            alpha: 1.0,
            e_alpha: 0.0,
            angle_margin: 0.1,
            funnel_lo: -0.1,
            funnel_hi: 0.1,
            funnel_margin: 0.1,
            obstacle_margin: f64::INFINITY,
            clearance_robots: clearance,
            clearance_obstacles: f64::INFINITY,
            clearance_target: 1.0,
        }
    }

    #[test]
    fn a_violating_robot_is_red_and_a_link_is_drawn_only_within_sensing_range() {
        let s = enclose_truth::scenario::paper_section4();
        let g = SceneGeometry::new(&s);
        let range = s.robot_params(1).rho_max;
        // Robots 1..5 on a line: 1 and 2 close, 2 -> 3 beyond robot 2's range.
        let xs = [0.0, 1.0, 1.0 + 1.5 * range, 2.0 + 1.5 * range, 3.0 + 1.5 * range];
        let robots = xs.iter().map(|&x| RobotTruth { pose: [x, 0.0, 0.0], ..RobotTruth::default() }).collect();
        let frame = Frame { header: FrameHeader { robot_count: 5, time: 1.5, ..FrameHeader::default() }, robots };
        let m: Vec<RobotMargins> = (1..=5).map(|i| margins(i, if i == 1 { -0.01 } else { 0.3 })).collect();
        let u = g.update(&frame, &m);
        assert_eq!(u.entities.len(), 5 + 2, "five robots, the target, the obstacles");
        let robot = |i: usize| &u.entities[i - 1];
        assert_eq!(robot(1).cylinders[0].color, Some(RED));
        assert_eq!(robot(2).cylinders[0].color, Some(BLUE));
        assert_eq!(robot(1).lines.len(), 3, "ranges and the link to robot 2");
        assert_eq!(robot(2).lines.len(), 2, "robot 3 is out of robot 2's range: no link");
        assert_eq!(robot(1).timestamp, Some(Timestamp::new(1, 500_000_000)));
        assert_eq!(u.entities[5].id, "target");
    }
}
