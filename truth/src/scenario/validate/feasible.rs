//! Rules that keep a scenario physically feasible, beyond the paper's assumptions: discs
//! that do not overlap at the start, a desired formation that has room for its robots,
//! and a `[safety]` table whose proximity sensor can carry every disc it may see.

use super::Checker;
use crate::scenario::Scenario;
use enclose_common::msg::MAX_PROXIMITY_DISCS;
use enclose_common::{ByRobot, RobotId};
use std::f64::consts::TAU;

/// Overlaps reported one by one before the rest are summed up in one line.
const LISTED_OVERLAPS: usize = 8;

/// How many discs one proximity reading may have to carry in `s`: every obstacle and the
/// target, plus the most robot discs that fit, without overlapping each other or the sensing robot,
/// within `proximity_range` of a robot's disc.
///
/// Each such disc `j` holds a disc of the smallest robot radius `r_min` touching its
/// point nearest to the sensing robot's centre; those are disjoint and lie in the ring
/// between radii `r_max` and `r_max + R_p + 2 r_min` about that centre, so at most
/// `((r_max + R_p + 2 r_min)^2 - r_max^2) / r_min^2` of them fit (an area bound).
///
/// where `R_p` is the proximity range and `r_min`, `r_max` the smallest and largest robot
/// radius (m).
pub fn proximity_capacity_needed(s: &Scenario) -> usize {
    let radii = s.robots.iter().map(|r| r.radius);
    let r_min = radii.clone().fold(f64::INFINITY, f64::min);
    let r_max = radii.fold(0.0, f64::max);
    let outer = r_max + s.safety.proximity_range + 2.0 * r_min;
    let robots = ((outer * outer - r_max * r_max) / (r_min * r_min)).floor();
    let robots = if robots.is_finite() { (robots as usize).min(s.robots.len().saturating_sub(1)) } else { usize::MAX };
    robots.saturating_add(s.obstacles.len() + 1)
}

/// The `[safety]` table and what it implies for the sensor reading and the obstacles.
pub(super) fn check_safety(c: &mut Checker, s: &Scenario) {
    // (The proximity range and the safety distance are within their limits, limits.rs.)
    let k = &s.safety;
    if c.finite("safety.rate", k.rate) && !(k.rate > 0.0 && k.rate <= 1.0) {
        c.fail("safety.rate", k.rate, "must lie in (0, 1]: the share of the gap a robot may close over one command's window (discrete-time barrier)");
    }
    if !c.out.is_empty() {
        return;
    }
    let needed = proximity_capacity_needed(s);
    if needed > MAX_PROXIMITY_DISCS {
        c.fail(
            "safety.proximity_range",
            k.proximity_range,
            format!(
                "a proximity reading may have to carry {needed} discs (robots that fit within range of a robot, plus {} obstacles and the target), more than the {MAX_PROXIMITY_DISCS} it holds: shorten the range",
                s.obstacles.len()
            ),
        );
    }
    if !k.enabled {
        return;
    }
    check_reach(c, s);
}

/// The filter plans against every disc moving at most `speed_bound` and against what
/// lies beyond the proximity range coming at that speed over a whole window (the largest
/// age planned for plus the hold): the target and the obstacles must keep to the bound,
/// and the range must see a disc coming before it can arrive (`enclose_common::safety`).
fn check_reach(c: &mut Checker, s: &Scenario) {
    let k = &s.safety;
    let bound = k.speed_bound;
    let bodies = std::iter::once(("target.motion".to_string(), &s.target.motion))
        .chain(s.obstacles.iter().enumerate().map(|(j, o)| (format!("obstacles[{j}].motion"), &o.motion)));
    for (field, motion) in bodies {
        let top = motion.top_speed();
        // A robot slower than a body coming at it cannot get away: no filter keeps it clear.
        let slower = s.robots.iter().enumerate().find(|(_, r)| r.max_speed.is_some_and(|m| m < top));
        if let Some((i, r)) = slower {
            c.fail(
                format!("robots[{i}].max_speed"),
                r.max_speed.unwrap_or_default(),
                format!("is below the top speed {top:.4} m/s of {}: a robot slower than a disc heading at it cannot keep clear of it, which the safety filter cannot change (raise the robot's max_speed or slow the motion)", field.trim_end_matches(".motion")),
            );
        }
        if top > bound {
            c.fail(
                field,
                format!("top speed {top:.4} m/s"),
                format!("is faster than safety.speed_bound = {bound} m/s: the safety filter plans against discs no faster than that and could not keep clear of this one (raise speed_bound, which also caps every robot, or slow the motion)"),
            );
        } else if let Some(w) = k.obstacle_speed_bound.filter(|&w| top > w) {
            c.fail(
                field,
                format!("top speed {top:.4} m/s"),
                format!("is faster than safety.obstacle_speed_bound = {w} m/s: the safety filter plans against the target and the obstacles no faster than that and could not keep clear of this one (raise the bound, or leave it out to plan at speed_bound)"),
            );
        }
    }
    if let Some(w) = k.obstacle_speed_bound.filter(|&w| w > bound) {
        c.fail(
            "safety.obstacle_speed_bound",
            w,
            format!(
                "is above safety.speed_bound = {bound} m/s, the bound of every disc: the target and the obstacles are discs too (lower it, or leave it out)"
            ),
        );
    }
    let window = k.max_age + s.hold();
    let reach = bound * window;
    // A sensed disc may lie this much nearer than it appears (the farthest one in range
    // the most): the filter takes it off every gap.
    let r_max = s.robots.iter().map(|r| r.radius).fold(s.obstacles.iter().map(|o| o.radius).fold(0.0, f64::max), f64::max);
    let blur = s.sensing.bounds().position_error(k.proximity_range + 2.0 * r_max);
    let room = k.rate * (k.proximity_range - k.distance - blur);
    if blur > 0.0 && !(room > 0.0) {
        c.fail(
            "sensing.position_noise",
            format!("error bound {blur:.4} m"),
            format!("the sensed position of a disc at the edge of the proximity range may be off by {blur:.4} m, not less than proximity_range - distance = {:.4} m: the filter could not tell a disc at the edge from one in contact (lower the noise or lengthen safety.proximity_range)", k.proximity_range - k.distance),
        );
        return;
    }
    // A proximity sensor that may miss discs: one no reading of the last K saw may be
    // nearer than the range by what both discs cover over K - 1 holds.
    let bounds = s.sensing.bounds();
    let unseen = 2.0 * bound * (bounds.missed_readings() - 1) as f64 * s.hold();
    if bounds.proximity_miss > 0.0 && !(reach + unseen < room) {
        c.fail(
            "sensing.proximity_dropout",
            s.sensing.proximity_dropout,
            format!(
                "a disc may be missed by {} readings in a row (the chance of more is below 1e-9), over which it and the robot close up to {unseen:.4} m at safety.speed_bound = {bound} m/s; with the {reach:.4} m a command's window needs, that is not less than rate * (proximity_range - distance) = {room:.4} m: the proximity sensor could not be relied on (lengthen safety.proximity_range, shorten the hold, or lower the bound)",
                bounds.missed_readings() - 1
            ),
        );
        return;
    }
    if !(reach < room) {
        c.fail(
            "safety.speed_bound",
            bound,
            format!(
                "a disc at this speed covers {reach:.4} m over the window a command is planned for (max_age {} s + hold {} s), not less than rate * (proximity_range - distance) = {room:.4} m: the proximity sensor could not see it coming (lengthen safety.proximity_range, shorten the hold or max_age, or lower the bound)",
                k.max_age,
                s.hold()
            ),
        );
    }
}

/// Chord between two points at radii `a`, `b` (m) about a centre, `angle` (rad) apart.
fn chord(a: f64, b: f64, angle: f64) -> f64 {
    (a * a + b * b - 2.0 * a * b * angle.cos()).max(0.0).sqrt()
}

/// The desired formation must hold its robots: neighbours at their desired radii and
/// desired included angle (the leader's: the closing angle `2 pi - sum alpha_des`) must
/// be at least the two radii plus the safety distance apart.
pub(super) fn check_formation(c: &mut Checker, s: &Scenario) {
    let n = s.robot_count();
    let leader = s.leader_id();
    let params: Vec<_> = RobotId::all(n).map(|id| s.robot_params(id)).collect();
    let closing = TAU - params.iter().filter(|p| !p.leader).map(|p| p.desired_angle).sum::<f64>();
    for p in &params {
        let q = params.of(s.next_neighbour(p.id));
        let angle = if p.id == leader { closing } else { p.desired_angle };
        let gap = chord(p.desired_radius, q.desired_radius, angle);
        let need = p.radius + q.radius + s.safety.distance;
        if gap < need {
            let field = if p.id == leader { "constraints.desired_angle".to_string() } else { format!("robots[{}]", p.id.index()) };
            c.fail(
                field,
                format!("{angle:.6} rad"),
                format!(
                    "robots {} and {}: at the desired radii ({} m, {} m) and this desired included angle their sensor points are {gap:.4} m apart, less than r_{} + r_{} + safety.distance = {need:.4} m: the desired formation cannot hold the robots (grow desired_radius or use fewer robots)",
                    p.id, q.id, p.desired_radius, q.desired_radius, p.id, q.id
                ),
            );
        }
    }
}

/// No two discs overlap at `t = 0`: robot with robot, robot with obstacle (robot with the
/// target is Assumption 2).
pub(super) fn check_initial_discs(c: &mut Checker, s: &Scenario) {
    let n = s.robot_count();
    let points: Vec<_> = RobotId::all(n).map(|id| s.initial_sensor_point(id)).collect();
    let mut overlaps = 0usize;
    let mut report = |c: &mut Checker, field: String, value: String, rule: String| {
        overlaps += 1;
        if overlaps <= LISTED_OVERLAPS {
            c.fail(field, value, rule);
        }
    };
    for i in 0..n {
        let ri = s.robots[i].radius;
        for j in i + 1..n {
            let (apart, touch) = ((points[i] - points[j]).norm(), ri + s.robots[j].radius);
            if apart < touch {
                report(
                    c,
                    format!("robots[{j}].pose"),
                    format!("{:?}", s.robots[j].pose),
                    format!(
                        "robots {} and {}: their discs overlap at t = 0 (sensor points {apart:.4} m apart, less than r_i + r_j = {touch} m)",
                        RobotId::from_index(i),
                        RobotId::from_index(j)
                    ),
                );
            }
        }
        for (k, o) in s.obstacles.iter().enumerate() {
            let (apart, touch) = ((points[i] - o.motion.position(0.0)).norm(), ri + o.radius);
            if apart < touch {
                report(
                    c,
                    format!("robots[{i}].pose"),
                    format!("{:?}", s.robots[i].pose),
                    format!(
                        "robot {} overlaps obstacle {k} at t = 0 (sensor point {apart:.4} m from its centre, less than r_i + r_ob = {touch} m)",
                        RobotId::from_index(i)
                    ),
                );
            }
        }
    }
    if overlaps > LISTED_OVERLAPS {
        c.fail("robots", format!("{overlaps} overlaps"), format!("and {} more overlapping pairs at t = 0", overlaps - LISTED_OVERLAPS));
    }
}
