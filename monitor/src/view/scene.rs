//! `/scene`: one `foxglove.SceneUpdate` a recorded step, on the world's axes (frame
//! `world`, metres, z up): each robot as the disc the collision model, the safety filter
//! and the monitor's clearances use, centred on its sensor point `d` ahead of the axle,
//! with its axle, its heading, its sensing and proximity ranges and, while in range, the
//! link to the neighbour it senses (i -> i+); the target, the desired circle around it,
//! and the obstacles. A robot violating any constraint at the step is drawn red.
//!
//! `/tf`: one `foxglove.FrameTransforms` a recorded step: a frame `robot/<I>` per robot at
//! its axle, x along its heading, and `target` at the target, all children of `world`, so
//! that the 3D panel can follow any of them.

use crate::checks::RobotMargins;
use enclose_common::math::geometry::sensor_point;
use enclose_common::Vec2;
use enclose_common::{ByRobot, RobotId};
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::Frame;
use foxglove::messages::{
    line_primitive, ArrowPrimitive, Color, CylinderPrimitive, FrameTransform, FrameTransforms, LinePrimitive, Point3, Pose, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector3,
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
    /// How simulated time is stamped.
    timeline: Timeline,
}

impl SceneGeometry {
    /// The geometry of a run of `s`, stamped on `timeline`.
    pub fn new(s: &Scenario, timeline: Timeline) -> Self {
        let n = s.robot_count();
        let params: Vec<_> = RobotId::all(n).map(|id| s.robot_params(id)).collect();
        Self {
            offset: s.sensor_offset,
            radii: params.iter().map(|p| p.radius).collect(),
            sensing: params.iter().map(|p| p.rho_max).collect(),
            desired: params.first().map_or(0.0, |p| p.desired_radius),
            proximity: s.safety.proximity_range,
            target_radius: s.target.radius,
            next: RobotId::all(n).map(|id| s.next_neighbour(id).index()).collect(),
            timeline,
        }
    }

    /// Stamps from here on with `timeline`.
    pub fn set_timeline(&mut self, timeline: Timeline) {
        self.timeline = timeline;
    }

    /// The sensor offset `d` (m): how far ahead of the axle each disc is centred.
    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// The scene of `frame` (its margins in `margins`, robot order).
    pub fn update(&self, frame: &Frame, margins: &[RobotMargins]) -> SceneUpdate {
        let stamp = self.timeline.timestamp(frame.header.time);
        let target = Vec2::new(frame.header.target[0], frame.header.target[1]);
        let points: Vec<Vec2> = frame.robots.iter().map(|r| sensor_point(&Vec2::new(r.pose[0], r.pose[1]), r.pose[2], self.offset)).collect();
        let mut entities = Vec::with_capacity(frame.robots.len() + 3);
        for (i, r) in frame.robots.iter().enumerate() {
            let violated = margins.get(i).is_some_and(RobotMargins::violated);
            let colour = if violated { RED } else { BLUE };
            // The disc is where the collision model has it: on the sensor point.
            let (axle, centre) = (Vec2::new(r.pose[0], r.pose[1]), points[i]);
            let link = points[self.next[i]];
            // The link only while the robot senses its neighbour (within its range).
            let sensed = (link - points[i]).norm() <= self.sensing[i];
            entities.push(SceneEntity {
                timestamp: Some(stamp),
                frame_id: FRAME_ID.into(),
                id: robot_frame(RobotId::from_index(i)),
                cylinders: vec![disc(centre, self.radii[i], colour)],
                arrows: vec![ArrowPrimitive {
                    pose: Some(pose(axle, r.pose[2])),
                    shaft_length: self.radii[i],
                    shaft_diameter: 0.05 * self.radii[i],
                    head_length: 0.4 * self.radii[i],
                    head_diameter: 0.2 * self.radii[i],
                    color: Some(colour),
                }],
                spheres: vec![ball(axle, 0.05, BLACK)],
                lines: [
                    Some(circle(points[i], self.sensing[i], FAINT)),
                    Some(circle(centre, self.radii[i] + self.proximity, FAINT_ORANGE)),
                    sensed.then(|| segment(points[i], link, if violated { RED } else { GREY })),
                ]
                .into_iter()
                .flatten()
                .collect(),
                texts: vec![label(centre, self.radii[i], RobotId::from_index(i))],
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

impl SceneGeometry {
    /// The frames of `frame`: `robot/<I>` at each axle along its heading, `target` at the
    /// target, children of [`FRAME_ID`].
    pub fn transforms(&self, frame: &Frame) -> FrameTransforms {
        let stamp = self.timeline.timestamp(frame.header.time);
        let child = |id: String, at: Vec2, heading: f64| {
            let p = pose(at, heading);
            FrameTransform { timestamp: Some(stamp), parent_frame_id: FRAME_ID.into(), child_frame_id: id, translation: p.position, rotation: p.orientation }
        };
        let robots = frame.robots.by_robot().map(|(id, r)| child(robot_frame(id), Vec2::new(r.pose[0], r.pose[1]), r.pose[2]));
        let target = child(TARGET_FRAME.into(), Vec2::new(frame.header.target[0], frame.header.target[1]), 0.0);
        FrameTransforms { transforms: robots.chain(std::iter::once(target)).collect() }
    }
}

/// The frame of robot `id`: its axle, x along its heading.
pub fn robot_frame(id: RobotId) -> String {
    format!("robot/{id}")
}

/// The target's frame (its centre).
pub const TARGET_FRAME: &str = "target";

/// `--timeline`: what a recording's or a live view's clock reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum TimelineChoice {
    /// Simulated time from the Unix epoch (1970-01-01 00:00:00 + t).
    #[default]
    Simulated,
    /// Simulated time from the wall-clock instant the run's world started.
    Wall,
}

/// Where the timeline of a recording or a live view starts: simulated time `t` is
/// stamped `origin + t`, the origin being the Unix epoch (the default: the timeline reads
/// 1970-01-01 00:00:00 + t) or the run's wall-clock start (`--timeline wall`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Timeline {
    /// The origin, ns since the Unix epoch.
    origin_ns: u64,
}

impl Timeline {
    /// Simulated time from the Unix epoch.
    pub const SIMULATED: Timeline = Timeline { origin_ns: 0 };

    /// Simulated time from the wall-clock instant `unix_ns` (ns since the Unix epoch).
    pub fn starting_at(unix_ns: u64) -> Self {
        Timeline { origin_ns: unix_ns }
    }

    /// Simulated time `t` (s) as ns since the Unix epoch.
    pub fn ns(&self, t: f64) -> u64 {
        self.origin_ns.saturating_add((t.max(0.0) * 1e9).round() as u64)
    }

    /// Simulated time `t` (s) as a timestamp.
    pub fn timestamp(&self, t: f64) -> Timestamp {
        let ns = self.ns(t);
        Timestamp::new((ns / 1_000_000_000).min(u32::MAX as u64) as u32, (ns % 1_000_000_000) as u32)
    }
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

/// The most a circle's polygon may fall inside the circle (m): half the lines' thickness,
/// so that the line still covers the true circle; and its fewest and most sides.
const CIRCLE_SAG: f64 = 0.5 * LINE_THICKNESS;
const CIRCLE_SIDES: std::ops::RangeInclusive<usize> = 24..=720;

/// Sides of the polygon a circle of `radius` m is drawn as: its sag `r (1 - cos(pi /
/// N))` within [`CIRCLE_SAG`] where the most sides allow.
fn circle_sides(radius: f64) -> usize {
    let (few, most) = (*CIRCLE_SIDES.start(), *CIRCLE_SIDES.end());
    if !(radius > CIRCLE_SAG) {
        return few;
    }
    let n = std::f64::consts::PI / (1.0 - CIRCLE_SAG / radius).acos();
    (n.ceil() as usize).clamp(few, most)
}

/// A circle as a polygon about its centre, the line's pose: its points are the same at
/// every frame, so that a recording compresses them away.
fn circle(centre: Vec2, radius: f64, color: Color) -> LinePrimitive {
    let sides = circle_sides(radius);
    let points = (0..sides)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / sides as f64;
            Point3 { x: radius * a.cos(), y: radius * a.sin(), z: 0.0 }
        })
        .collect();
    line(line_primitive::Type::LineLoop, centre, points, color)
}

fn segment(a: Vec2, b: Vec2, color: Color) -> LinePrimitive {
    line(line_primitive::Type::LineStrip, Vec2::zeros(), vec![Point3 { x: a.x, y: a.y, z: 0.0 }, Point3 { x: b.x, y: b.y, z: 0.0 }], color)
}

/// The lines' thickness (m).
const LINE_THICKNESS: f64 = 0.03;

fn line(kind: line_primitive::Type, at: Vec2, points: Vec<Point3>, color: Color) -> LinePrimitive {
    LinePrimitive { r#type: kind as i32, pose: Some(pose(at, 0.0)), thickness: LINE_THICKNESS, points, color: Some(color), ..Default::default() }
}

fn label(centre: Vec2, radius: f64, robot: RobotId) -> TextPrimitive {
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

    fn margins(robot: u32, clearance: f64) -> RobotMargins {
        let robot = RobotId::nth(robot);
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
            vhat: [0.0; 2],
            vhat_error: 0.0,
        }
    }

    #[test]
    fn a_violating_robot_is_red_and_a_link_is_drawn_only_within_sensing_range() {
        let s = enclose_truth::scenario::paper_section4();
        let g = SceneGeometry::new(&s, Timeline::SIMULATED);
        let range = s.robot_params(RobotId::nth(1)).rho_max;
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

    /// The disc and the proximity ring are centred on the sensor point, where the
    /// collision model has the disc; the axle is where the pose is and the arrow starts.
    #[test]
    fn a_robot_disc_is_drawn_on_its_sensor_point_and_its_frame_is_on_its_axle() {
        let s = enclose_truth::scenario::paper_section4();
        let g = SceneGeometry::new(&s, Timeline::SIMULATED);
        let (x, y, heading) = (1.0, -2.0, 0.7);
        let robots = (0..5).map(|i| RobotTruth { pose: [x + 10.0 * i as f64, y, heading], ..RobotTruth::default() }).collect();
        let frame = Frame { header: FrameHeader { robot_count: 5, time: 0.5, target: [4.0, 5.0], ..FrameHeader::default() }, robots };
        let m: Vec<RobotMargins> = (1..=5).map(|i| margins(i, 0.3)).collect();
        let u = g.update(&frame, &m);
        let d = s.sensor_offset;
        let (sx, sy) = (x + d * heading.cos(), y + d * heading.sin());
        let disc = u.entities[0].cylinders[0].pose.unwrap().position.unwrap();
        assert!((disc.x - sx).abs() < 1e-12 && (disc.y - sy).abs() < 1e-12, "{disc:?}");
        let axle = u.entities[0].arrows[0].pose.unwrap().position.unwrap();
        assert_eq!((axle.x, axle.y), (x, y));
        // The proximity ring around the disc's centre, radius r_i + R_p.
        let ring = &u.entities[0].lines[1];
        let r = s.robot_params(RobotId::nth(1)).radius + s.safety.proximity_range;
        let c = ring.pose.unwrap().position.unwrap();
        for p in &ring.points {
            assert!((((c.x + p.x - sx).powi(2) + (c.y + p.y - sy).powi(2)).sqrt() - r).abs() < 1e-9);
        }
        let tf = g.transforms(&frame);
        assert_eq!(tf.transforms.len(), 6);
        let t1 = &tf.transforms[0];
        assert_eq!((t1.parent_frame_id.as_str(), t1.child_frame_id.as_str()), ("world", "robot/1"));
        let (tr, q) = (t1.translation.unwrap(), t1.rotation.unwrap());
        assert_eq!((tr.x, tr.y), (x, y));
        assert!((2.0 * q.z.atan2(q.w) - heading).abs() < 1e-12);
        assert_eq!(tf.transforms[5].child_frame_id, "target");
        assert_eq!(tf.transforms[5].translation.unwrap().x, 4.0);
    }

    /// A circle's polygon falls at most half a line's thickness (15 mm) inside it, so the
    /// line covers the circle (a 30 m ring was 0.26 m off).
    #[test]
    fn circles_are_drawn_within_their_sag() {
        for r in [0.01, 0.5, 1.0, 6.0, 30.0] {
            let n = circle_sides(r) as f64;
            let sag = r * (1.0 - (std::f64::consts::PI / n).cos());
            assert!(sag <= CIRCLE_SAG + 1e-12, "r {r}: {n} sides sag {sag}");
        }
        assert_eq!(circle_sides(0.0), 24);
        assert_eq!(circle_sides(f64::NAN), 24);
        assert_eq!(circle_sides(1e9), 720);
    }
}
