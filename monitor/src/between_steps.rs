//! The between-step check of the whole swarm: for every interval `[t_k, t_k+1]` between
//! two consecutive frames of one world, each robot is proven clear of every other body
//! over the whole interval, or a contact is found (see [`crate::between`]).
//!
//! Stage one, per robot `i`, costs O(1): its clearance to anything is `L_i`-Lipschitz
//! with `L_i = |u_i| + s_max` (m/s), where `s_max` bounds the speed of every other body
//! over the interval (the fastest other robot, obstacle or the target), so with its
//! clearances `c0`, `c1` at both frames the interval's minimum is at least
//! `(c0 + c1 - L_i h) / 2`. Only when that is below zero are the robot's pairs bisected.

use crate::between::{certify, Body, Bound, Ends, Finding, Pair, RobotPath};
use crate::checks::{Other, RobotMargins};
use crate::summary::Extreme;
use enclose_common::kinematics::Pose;
use enclose_common::spatial::SweepIndex;
use enclose_common::RobotId;
use enclose_common::Vec2;
use enclose_truth::motion::Motion;
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::Frame;

/// A contact found strictly between two steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// When (s).
    pub t: f64,
    /// Which robot.
    pub robot: RobotId,
    pub other: Other,
    /// The evaluated clearance there (m); for an unresolved interval, its lower bound.
    pub clearance: f64,
    /// Neither proven clear nor a contact found: counted as one.
    pub unresolved: bool,
}

/// What the check of one interval found.
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalReport {
    /// Whether the frame closed an interval that was checked (false for the first frame
    /// of a world and after a gap, a restart or a refused frame).
    pub checked: bool,
    /// The smallest certified lower bound over the robots (m), with its time and robot.
    pub lowest: Extreme,
    pub contacts: Vec<Contact>,
    /// Robots with a contact in the interval.
    pub robots_in_contact: u64,
    /// Robots whose pairs had to be bisected.
    pub bisected: u64,
    /// Clearances evaluated by the bisections.
    pub evaluations: u64,
}

impl Default for IntervalReport {
    fn default() -> Self {
        Self {
            checked: false,
            lowest: Extreme { value: f64::INFINITY, t: f64::NAN, robot: 0 },
            contacts: Vec::new(),
            robots_in_contact: 0,
            bisected: 0,
            evaluations: 0,
        }
    }
}

impl IntervalReport {
    fn lower(&mut self, value: f64, t: f64, robot: RobotId) {
        if value < self.lowest.value {
            self.lowest = Extreme { value, t, robot: robot.get() as usize };
        }
    }
}

/// The robots as a frame left them: what the next frame's interval starts from.
#[derive(Debug, Clone, Default)]
struct Start {
    step: u64,
    incarnation: u32,
    time: f64,
    paths: Vec<RobotPath>,
    /// Each robot's clearance to anything at the frame (m).
    clearance: Vec<f64>,
}

/// Keeps the last frame's robots and checks each new frame's interval.
#[derive(Debug, Clone)]
pub struct BetweenSteps {
    /// `h` (s).
    dt: f64,
    offset: f64,
    radii: Vec<f64>,
    r_max: f64,
    target: (Motion, f64),
    obstacles: Vec<(Motion, f64)>,
    start: Option<Start>,
    next: Start,
    index: SweepIndex,
    points: Vec<Vec2>,
    near: Vec<usize>,
}

/// The robot whose pairs are bisected, and what stage one knew of it.
struct Suspect {
    i: usize,
    c0: f64,
    lipschitz: f64,
}

impl BetweenSteps {
    pub fn new(s: &Scenario) -> Self {
        let radii: Vec<f64> = s.robots.iter().map(|r| r.radius).collect();
        Self {
            dt: s.step,
            offset: s.sensor_offset,
            r_max: radii.iter().cloned().fold(0.0, f64::max),
            radii,
            target: (s.target.motion, s.target.radius),
            obstacles: s.obstacles.iter().map(|o| (o.motion, o.radius)).collect(),
            start: None,
            next: Start::default(),
            index: SweepIndex::default(),
            points: Vec::new(),
            near: Vec::new(),
        }
    }

    /// Forgets the last frame: the next one starts afresh (a world restart).
    pub fn forget(&mut self) {
        self.start = None;
    }

    /// Checks the interval from the last frame to `frame` (with its `margins`) into
    /// `report`, if the two are consecutive steps of one world, and keeps `frame` as the
    /// start of the next interval.
    pub fn check(&mut self, frame: &Frame, margins: &[RobotMargins], report: &mut IntervalReport) {
        report.checked = false;
        report.lowest = IntervalReport::default().lowest;
        report.contacts.clear();
        (report.robots_in_contact, report.bisected, report.evaluations) = (0, 0, 0);
        let h = &frame.header;
        if let Some(start) = self.start.take() {
            if start.incarnation == h.incarnation && h.step == start.step + 1 && start.paths.len() == margins.len() {
                self.interval(&start, margins, report);
            }
            self.next = start;
        }
        let mut next = std::mem::take(&mut self.next);
        (next.step, next.incarnation, next.time) = (h.step, h.incarnation, h.time);
        next.paths.clear();
        next.paths.extend(frame.robots.iter().zip(&self.radii).map(|(r, &radius)| RobotPath {
            start: Pose { x: r.pose[0], y: r.pose[1], theta: r.pose[2] },
            v: r.v,
            omega: r.omega,
            offset: self.offset,
            radius,
        }));
        next.clearance.clear();
        next.clearance.extend(margins.iter().map(RobotMargins::clearance));
        self.start = Some(next);
    }

    fn interval(&mut self, start: &Start, margins: &[RobotMargins], report: &mut IntervalReport) {
        report.checked = true;
        let (t_k, h) = (start.time, self.dt);
        let bodies = self.obstacles.iter().chain([&self.target]);
        let s_bodies = bodies.map(|(m, _)| m.speed_bound(t_k, t_k + h)).fold(0.0, f64::max);
        // The fastest and second fastest robots: the fastest other than `i` is one of them.
        let (mut first, mut second) = ((usize::MAX, 0.0), 0.0);
        for (i, p) in start.paths.iter().enumerate() {
            let s = p.speed();
            if s > first.1 {
                (first, second) = ((i, s), first.1);
            } else if s > second {
                second = s;
            }
        }
        let mut indexed = false;
        for (i, m) in margins.iter().enumerate() {
            let (c0, c1) = (start.clearance[i], m.clearance());
            // A frame with a contact was counted at its step.
            if !(c0 >= 0.0 && c1 >= 0.0) {
                continue;
            }
            let s_robots = if i == first.0 { second } else { first.1 };
            let lipschitz = start.paths[i].speed() + s_robots.max(s_bodies);
            let b = Ends { h, c0, c1 }.bound(lipschitz);
            if b.lower >= 0.0 {
                report.lower(b.lower, t_k + b.tau, RobotId::from_index(i));
                continue;
            }
            if !indexed {
                self.points.clear();
                self.points.extend(start.paths.iter().map(|p| p.centre(0.0)));
                self.index.update(&self.points);
                indexed = true;
            }
            self.bisect(start, Suspect { i, c0, lipschitz }, report);
        }
    }

    /// Bisects every pair of robot `s.i` that could come within reach over the interval.
    fn bisect(&mut self, start: &Start, s: Suspect, report: &mut IntervalReport) {
        report.bisected += 1;
        let (i, t_k, h) = (s.i, start.time, self.dt);
        let me = start.paths[i];
        // A robot further than this at t_k stays more than `c0` away over the interval, so
        // `c0` bounds what the robots left out contribute.
        let reach = s.lipschitz * h + me.radius + self.r_max + s.c0;
        self.near.clear();
        self.index.for_each_near(self.points[i].x, reach, Some(i), |j| self.near.push(j));
        let robots = self.near.iter().map(|&j| (Body::Robot(start.paths[j]), Other::Robot(RobotId::from_index(j))));
        let obstacles = self.obstacles.iter().enumerate().map(|(k, (motion, radius))| (Body::Moving { motion, radius: *radius }, Other::Obstacle(k + 1)));
        let target = (Body::Moving { motion: &self.target.0, radius: self.target.1 }, Other::Target);
        let mut lowest = Bound { lower: s.c0, tau: 0.0 };
        let mut hit = false;
        for (other, who) in robots.chain(obstacles).chain([target]) {
            let c = certify(&Pair { me, other, t_k }, h);
            report.evaluations += u64::from(c.evaluations);
            if c.bound.lower < lowest.lower {
                lowest = c.bound;
            }
            let (tau, clearance, unresolved) = match c.finding {
                Finding::Clear => continue,
                Finding::Contact { tau, clearance } => (tau, clearance, false),
                Finding::Unresolved { tau } => (tau, c.bound.lower, true),
            };
            hit = true;
            report.contacts.push(Contact { t: t_k + tau, robot: RobotId::from_index(i), other: who, clearance, unresolved });
        }
        report.lower(lowest.lower, t_k + lowest.tau, RobotId::from_index(i));
        report.robots_in_contact += hit as u64;
    }
}
