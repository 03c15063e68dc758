//! Clearances between two steps, certified: pure functions that prove a robot's disc
//! clear of another body over a whole step interval, or find the instant they overlap.
//!
//! Symbols and units, over the interval `[t_k, t_k + h]` between two frames:
//! - `tau` (s): time since `t_k`, `0 <= tau <= h`; `h` is the step `dt`.
//! - `g(tau)` (m): the exact clearance `|p_si - p_b| - r_i - r_b` of robot `i`'s disc
//!   (centred on its sensor point `p_si`, radius `r_i`) and body `b`'s disc.
//! - `L` (m/s): a Lipschitz constant of `g` over a sub-interval, `|u_i| + s_b`, where
//!   `|u_i| = sqrt(v^2 + (d omega)^2)` is the sensor point's speed under the held
//!   command `(v, omega)` (constant over the step) and `s_b` bounds body `b`'s speed
//!   there: a clearance cannot change faster than the two centres move.
//!
//! The bound: if `g(a) = ga`, `g(b) = gb` and `g` is `L`-Lipschitz on `[a, b]`, then
//! `min g >= (ga + gb - L (b - a)) / 2`, attained at the latest no earlier than
//! `a + (ga - gb + L (b - a)) / (2 L)`: the two cones `ga - L (tau - a)` and
//! `gb - L (b - tau)` meet there.

use enclose_common::kinematics::{unicycle_step, Pose};
use enclose_common::math::geometry::sensor_point;
use enclose_common::Vec2;
use enclose_truth::motion::Motion;

/// Halvings after which an interval still unresolved is counted as a contact.
pub const MAX_DEPTH: u32 = 40;
/// Clearance evaluations per pair after which the check gives up (counted as a contact):
/// only a pass that grazes within rounding of touching comes near it.
pub const MAX_EVALUATIONS: u32 = 1 << 14;

/// One step interval's two end clearances and length: the cheap first stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ends {
    /// `h` (s).
    pub h: f64,
    /// Clearance at `tau = 0` (m).
    pub c0: f64,
    /// Clearance at `tau = h` (m).
    pub c1: f64,
}

/// A certified lower bound of a clearance over an interval and where it is attained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// `(c0 + c1 - L h) / 2` (m): no clearance over the interval is smaller.
    pub lower: f64,
    /// `tau` (s) at which the bound is attained.
    pub tau: f64,
}

impl Ends {
    /// The Lipschitz bound with constant `l` (m/s): see the module's doc.
    pub fn bound(&self, l: f64) -> Bound {
        let lower = 0.5 * (self.c0 + self.c1 - l * self.h);
        let tau = if l > 0.0 { (0.5 * (self.c0 - self.c1 + l * self.h) / l).clamp(0.0, self.h) } else { 0.0 };
        Bound { lower, tau }
    }
}

/// A robot's sensor-point disc over a step, moved exactly from its pose at `t_k` under
/// its held command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotPath {
    /// Pose at `t_k` (m, m, rad).
    pub start: Pose,
    /// Held `v` (m/s) and `omega` (rad/s).
    pub v: f64,
    pub omega: f64,
    /// Sensor offset `d` (m).
    pub offset: f64,
    /// `r_i` (m).
    pub radius: f64,
}

impl RobotPath {
    /// The sensor point at `tau` (s) after `t_k`.
    pub fn centre(&self, tau: f64) -> Vec2 {
        let p = unicycle_step(&self.start, self.v, self.omega, tau);
        sensor_point(&p.position(), p.theta, self.offset)
    }

    /// `|u_i| = sqrt(v^2 + (d omega)^2)` (m/s): the sensor point's speed, the same at every
    /// instant of the step.
    pub fn speed(&self) -> f64 {
        // No overflow to guard against at robot speeds; hypot costs several times more.
        (self.v * self.v + (self.offset * self.omega).powi(2)).sqrt()
    }
}

/// What a robot's disc is checked against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Body<'a> {
    /// Another robot over the same step.
    Robot(RobotPath),
    /// An obstacle or the target: a disc moving in closed form.
    Moving { motion: &'a Motion, radius: f64 },
}

/// A robot's disc and another body's over the step from `t_k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair<'a> {
    pub me: RobotPath,
    pub other: Body<'a>,
    /// `t_k` (s): the closed-form motions take absolute time.
    pub t_k: f64,
}

impl Pair<'_> {
    /// The exact clearance `g(tau)` (m).
    pub fn clearance(&self, tau: f64) -> f64 {
        let me = self.me.centre(tau);
        match self.other {
            Body::Robot(r) => (r.centre(tau) - me).norm() - self.me.radius - r.radius,
            Body::Moving { motion, radius } => (motion.position(self.t_k + tau) - me).norm() - self.me.radius - radius,
        }
    }

    /// `L` over `[a, b]` (s after `t_k`, m/s).
    pub fn lipschitz(&self, a: f64, b: f64) -> f64 {
        let other = match self.other {
            Body::Robot(r) => r.speed(),
            Body::Moving { motion, .. } => motion.speed_bound(self.t_k + a, self.t_k + b),
        };
        self.me.speed() + other
    }
}

/// What the bisection of one pair's interval found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Finding {
    /// Proven clear over the whole interval.
    Clear,
    /// An evaluated clearance below zero at `tau` (s after `t_k`).
    Contact { tau: f64, clearance: f64 },
    /// Neither proven clear nor a contact found within [`MAX_DEPTH`] halvings or
    /// [`MAX_EVALUATIONS`]: counted as a contact (conservative), near `tau`.
    Unresolved { tau: f64 },
}

/// A pair's interval, certified.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Certified {
    /// No clearance of the pair over the interval is below this (m), with the `tau` of
    /// the sub-interval that gave it.
    pub bound: Bound,
    pub finding: Finding,
    /// Clearances evaluated.
    pub evaluations: u32,
}

/// A sub-interval with its end clearances and its own bound.
#[derive(Debug, Clone, Copy)]
struct Span {
    a: f64,
    ga: f64,
    b: f64,
    gb: f64,
    depth: u32,
    bound: Bound,
}

impl Span {
    fn new(pair: &Pair<'_>, (a, ga): (f64, f64), (b, gb): (f64, f64), depth: u32) -> Self {
        let Bound { lower, tau } = Ends { h: b - a, c0: ga, c1: gb }.bound(pair.lipschitz(a, b));
        Span { a, ga, b, gb, depth, bound: Bound { lower, tau: a + tau } }
    }
}

fn lowest(bounds: impl Iterator<Item = Bound>) -> Bound {
    bounds.fold(Bound { lower: f64::INFINITY, tau: 0.0 }, |m, b| if b.lower < m.lower { b } else { m })
}

/// Proves `pair` clear over `[0, h]` (s after `t_k`) or finds a contact, by bisection:
/// a sub-interval whose Lipschitz bound is `>= 0` is clear; otherwise its midpoint is
/// evaluated (a clearance `< 0` there is a contact) and both halves are examined, the
/// one with the lower bound first. The returned bound is the smallest over the
/// sub-intervals the interval was split into when the search stopped, so it is a lower
/// bound of the whole interval's clearance even when a contact ended the search early.
pub fn certify(pair: &Pair<'_>, h: f64) -> Certified {
    let ends = ((0.0, pair.clearance(0.0)), (h, pair.clearance(h)));
    let mut evaluations = 2;
    let mut done = Bound { lower: f64::INFINITY, tau: 0.0 };
    let whole = Span::new(pair, ends.0, ends.1, 0);
    // The caller checks intervals whose ends are clear; one that rounds below zero here
    // is a contact all the same.
    for (tau, clearance) in [ends.0, ends.1] {
        if clearance < 0.0 {
            let bound = lowest([whole.bound, Bound { lower: clearance, tau }].into_iter());
            return Certified { bound, finding: Finding::Contact { tau, clearance }, evaluations };
        }
    }
    let mut stack = vec![whole];
    while let Some(s) = stack.pop() {
        if s.bound.lower >= 0.0 {
            done = lowest([done, s.bound].into_iter());
            continue;
        }
        let open = || lowest(stack.iter().map(|x| x.bound).chain([done, s.bound]));
        if s.depth >= MAX_DEPTH || evaluations >= MAX_EVALUATIONS {
            return Certified { bound: open(), finding: Finding::Unresolved { tau: s.bound.tau }, evaluations };
        }
        let m = 0.5 * (s.a + s.b);
        let gm = pair.clearance(m);
        evaluations += 1;
        if gm < 0.0 {
            return Certified { bound: open(), finding: Finding::Contact { tau: m, clearance: gm }, evaluations };
        }
        let left = Span::new(pair, (s.a, s.ga), (m, gm), s.depth + 1);
        let right = Span::new(pair, (m, gm), (s.b, s.gb), s.depth + 1);
        // Depth first, into the half more likely to hold a contact.
        let (first, second) = if left.bound.lower <= right.bound.lower { (left, right) } else { (right, left) };
        stack.push(second);
        stack.push(first);
    }
    Certified { bound: done, finding: Finding::Clear, evaluations }
}

#[cfg(test)]
mod tests;
