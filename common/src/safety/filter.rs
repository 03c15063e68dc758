//! The safety filter: the smallest change of the law's command `(v, omega)` that keeps
//! the robot's disc clear of every disc it knows of, over the whole time the command may
//! be in force, against wherever the other discs may have gone since they were sensed.
//!
//! It works, as Robotarium's barrier certificates do, on the velocity `u = H(theta)
//! [v, omega]` (2) of the sensor point, the centre of the robot's disc; the map is
//! invertible (`det H = d`) and `|u - u_nom|` is the change minimised.
//!
//! **The window.** A reading sampled at `t_s` is answered by a command that reaches the
//! robot at some `t_s + a`, `0 <= a <= A` (the latest start the command states; the world
//! refuses it later), and stays in force until `t_s + A + H` at most (it then expires and
//! the world brakes the robot). Before it starts, the robot runs on commands already in
//! flight, each no faster than `S` and turning the heading by at most `beta` (rad) in
//! all. Over the hold the sensor point moves on an arc, `Delta(tau) = tau sinc(omega
//! tau / 2) R(omega tau / 2) R(dtheta) u` with `|dtheta| <= beta`, and since `|sinc(x)
//! R(x) R(y) - I| <= |x| + |y|` its advance along a unit vector `n` is
//!
//! `n . Delta(tau) <= tau n . u + tau |u| (|omega| tau / 2 + beta)`   (A)
//!
//! **The reachable sets.** Every other disc (robot, obstacle or target: the proximity
//! sensor gives no identities) moves at most at the speed bound `V`, so at `t_s + s` it
//! lies within `V s` of where it was sensed; a disc the robot's obstacle or target sensor
//! reports in the same reading, where the proximity sensor has it, is the target or an
//! obstacle and moves at most at `W <= V` (`[safety] obstacle_speed_bound`; robots and
//! anything not so reported stay at `V`). Below, `V` is that disc's bound `V_j`. Against a disc at centre offset `c_j`, radius `r_j`, gap
//! `g_j = |c_j| - r_i - r_j - delta` beyond the safety distance `delta`, the robot keeps,
//! for every start `a` and every `tau` up to the expiry,
//!
//! `S a + n_j . Delta(tau) + V (a + tau) <= gamma max(g_j, 0)`   (B)
//!
//! The left side is convex in `(a, tau)` over the quadrilateral `0 <= a <= A`, `0 <= tau
//! <= A + H - a`, so (B) holds everywhere once it holds at its corners: `(0, T)` with `T =
//! A + H` (the command starts at once and runs to its expiry), `(A, H)` (it starts as late
//! as it may), and `(A, 0)`, which does not depend on `u`: when it fails, what is already
//! in flight may reach the disc and no command is certified (the filter brakes). Each
//! robot alone keeps the gap against the worst its neighbour may do, so no sharing of the
//! budget is needed and a neighbour that stopped, died or went wild within `V` is covered.
//!
//! **Beyond the range** nothing is seen; anything there may come at `V` too, so the robot
//! keeps (B) against a disc at gap `R_h - delta` in every direction (`R_h`: the range, or
//! less when the reading overflowed): a bound on `|u|`. Its own `|u|` also stays within
//! `V`, which the others rely on (the world enforces it as a motor limit). With
//! `A = 0` (lockstep on a perfect link) the corners coincide and (B) is the discrete-time
//! barrier of Agrawal and Sreenath (2017) over one hold.
//!
//! Each (B) is a half-plane in `u` once the curvature term is fixed: the filter solves
//! with an allowance for it, checks (A) exactly on the result, and raises the allowance
//! if needed. When that finds nothing, it searches the whole command set with both inputs
//! free and every constraint exact ([`super::escape`]); only when that finds nothing
//! either it brakes (`v = omega = 0`: the sensor point stands still) and says so.

use super::qp::{nearest_feasible_in_disc, HalfPlane};
use crate::actuation::Motors;
use crate::math::geometry::{input_map, inverse_input_map};
use crate::math::motors::{excursion, VelocityBox};
use crate::Vec2;

/// Attempts at the curvature allowance before the filter slows its last candidate down
/// instead.
const ATTEMPTS: usize = 6;

/// Halvings of the share of the last candidate kept with real motors (to 2^-20 of it).
const SCALE_HALVINGS: usize = 20;

/// Everything the filter knows about its robot and the hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterParams {
    /// How long the command is held, `H` (s).
    pub hold: f64,
    /// Barrier rate `gamma` in (0, 1]: the share of a gap the robot may close in one window.
    pub rate: f64,
    /// Safety distance `delta` (m).
    pub distance: f64,
    /// Proximity range `R_p` (m).
    pub range: f64,
    /// The robot's radius `r_i` (m) and sensor offset `d` (m).
    pub radius: f64,
    pub offset: f64,
    /// Input limits (m/s, rad/s); None: unlimited.
    pub max_speed: Option<f64>,
    pub max_turn_rate: Option<f64>,
    /// `V` (m/s): the fastest any disc moves, this robot's sensor point included.
    pub speed_bound: f64,
    /// `W <= V` (m/s): the fastest the target and any obstacle moves ([`Neighbour`]).
    pub obstacle_speed_bound: f64,
    /// The robot's motors as declared (ideal: the command is the motion, at once).
    pub motors: Motors,
}

/// The time the command may act over and what is in force before it starts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Window {
    /// `A` (s): the latest age of the reading at which the command may start.
    pub age: f64,
    /// `S` (m/s): the fastest sensor-point speed of a command that may be in force until
    /// the new one starts.
    pub inflight_speed: f64,
    /// `beta` (rad): the most the heading may turn before the new command starts (at most
    /// 2, the bound of `|R(y) - I|` for any turn).
    pub inflight_turn: f64,
    /// Where the velocity state `(v, omega)` may be when the new command starts (with
    /// ideal motors unused: the command is the motion).
    pub start: VelocityBox,
}

impl Window {
    /// Lockstep on a perfect link: the command starts with the reading.
    pub const NOW: Window = Window { age: 0.0, inflight_speed: 0.0, inflight_turn: 0.0, start: VelocityBox::STILL };
}

/// One disc near the robot, as the filter sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Vector from the robot's sensor point to the disc's centre (m), as sensed.
    pub offset: Vec2,
    /// The disc's radius (m).
    pub radius: f64,
    /// `V_j` (m/s): the fastest it may move: `V`, or `W` when the robot's obstacle or
    /// target sensor reports it in the same reading (in (B), `V_j` stands for `V`).
    pub speed_bound: f64,
}

/// What the robot senses now, for the filter.
#[derive(Debug, Clone, Copy)]
pub struct Sight<'a> {
    /// Compass heading (rad).
    pub heading: f64,
    /// The discs within range.
    pub discs: &'a [Neighbour],
    /// Nothing unseen lies nearer than this clearance (m): the range, or less when the
    /// reading overflowed.
    pub horizon: f64,
    pub window: Window,
}

/// What the filter did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// The command was safe and within limits: passed on unchanged, bit for bit.
    Kept,
    /// Only the input limits changed it.
    Limited,
    /// It was changed to keep clear of a disc (or of what lies beyond the range).
    Avoided,
    /// As `Avoided`, by the search of the whole command set after the first solve found
    /// nothing ([`super::escape`]).
    Searched,
    /// No command kept clear of everything (none the search finds): the robot brakes.
    Braked,
}

/// The filtered command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    pub v: f64,
    pub omega: f64,
    pub action: Action,
    /// `|u - u_nom|` (m/s).
    pub change: f64,
}

/// One corner of (B): the command held for `tau` s after a start that leaves `budget` m.
#[derive(Debug, Clone, Copy)]
pub(super) struct Corner {
    pub tau: f64,
    pub budget: f64,
}

/// The most the sensor point can advance along the unit vector `normal` during `tau` s
/// under `u` (m/s) and `omega` (rad/s) after its heading turned by at most `beta` (rad):
/// the right side of (A).
pub fn advance_bound(tau: f64, u: &Vec2, omega: f64, beta: f64, normal: &Vec2) -> f64 {
    tau * normal.dot(u) + curvature(tau, u.norm(), omega, beta)
}

/// What real motors add to a gap (B) keeps ([`excursion`]): how far (m) the true path may
/// stray from the command's arc over the window and coast after it, and how long (s) the
/// brake may take, while a disc keeps coming at its bound.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Stray {
    pub path: f64,
    pub stop: f64,
}

impl Stray {
    /// The room (m) it takes against a disc no faster than `bound` (m/s).
    pub fn against(&self, bound: f64) -> f64 {
        self.path + bound * self.stop
    }
}

/// The curvature term `tau |u| (|omega| tau / 2 + beta)` of (A) (m), `speed = |u|`.
fn curvature(tau: f64, speed: f64, omega: f64, beta: f64) -> f64 {
    tau * speed * (0.5 * omega.abs() * tau + beta)
}

impl FilterParams {
    /// Gap `g_j` to `disc` beyond the safety distance (m).
    pub(super) fn gap(&self, disc: &Neighbour) -> f64 {
        disc.offset.norm() - self.radius - disc.radius - self.distance
    }

    fn within_limits(&self, v: f64, omega: f64) -> bool {
        self.max_speed.is_none_or(|m| v.abs() <= m) && self.max_turn_rate.is_none_or(|m| omega.abs() <= m)
    }

    /// The corners of (B) that depend on `u` for a gap `gap` (m) to a disc no faster than
    /// `bound` (m/s): `(0, T)` and, when the start may be late, `(A, H)`.
    pub(super) fn corners(&self, w: &Window, gap: f64, bound: f64) -> [Option<Corner>; 2] {
        let total = w.age + self.hold;
        let room = self.rate * gap.max(0.0) - bound * total;
        let early = Corner { tau: total, budget: room };
        let late = (w.age > 0.0).then_some(Corner { tau: self.hold, budget: room - w.inflight_speed * w.age });
        [Some(early), late]
    }

    /// Whether what is in flight may already close a gap `gap` to a disc no faster than
    /// `bound` before the command starts: the corner `(A, 0)` of (B).
    pub(super) fn overrun(&self, w: &Window, gap: f64, bound: f64) -> bool {
        w.age > 0.0 && w.inflight_speed * w.age + bound * w.age > self.rate * gap.max(0.0)
    }

    /// Largest `|u|` (m/s) the horizon and the speed bound allow.
    pub(super) fn top_speed(&self, sight: &Sight<'_>) -> f64 {
        self.top_speed_straying(sight, 0.0)
    }

    /// Largest `|u|` (m/s) the horizon and the speed bound allow to a robot whose path
    /// may stray `stray` m from its command's arc (against what is unseen: at `V`).
    pub(super) fn top_speed_straying(&self, sight: &Sight<'_>, stray: f64) -> f64 {
        let gap = sight.horizon - self.distance;
        let by_horizon =
            self.corners(&sight.window, gap, self.speed_bound).into_iter().flatten().map(|c| (c.budget - stray) / c.tau).fold(f64::INFINITY, f64::min);
        by_horizon.min(self.speed_bound)
    }

    /// How far (m) the true path under `(v, omega)` may stray from the command's arc over
    /// the window and coast after it, and how long the brake may take
    /// ([`excursion`]); nothing with ideal motors.
    pub(super) fn stray(&self, w: &Window, v: f64, omega: f64) -> Stray {
        if self.motors.is_ideal() {
            return Stray::default();
        }
        let e = excursion(&self.motors, self.offset, &w.start, (v, omega), w.age + self.hold, self.speed_bound);
        Stray { path: e.stray, stop: e.stop }
    }

    /// Whether `u` (with the `omega` it means) keeps (B) against every disc and the
    /// horizon, exactly as (A) bounds the arc and [`excursion`] the motors' straying.
    fn keeps_clear(&self, sight: &Sight<'_>, u: &Vec2, omega: f64) -> bool {
        let beta = sight.window.inflight_turn;
        let stray = if self.motors.is_ideal() {
            Stray::default()
        } else {
            let v = u.dot(&Vec2::new(sight.heading.cos(), sight.heading.sin()));
            self.stray(&sight.window, v, omega)
        };
        u.norm() <= self.top_speed_straying(sight, stray.against(self.speed_bound))
            && sight.discs.iter().all(|d| {
                let n = d.offset / d.offset.norm();
                let room = stray.against(d.speed_bound);
                self.corners(&sight.window, self.gap(d), d.speed_bound)
                    .into_iter()
                    .flatten()
                    .all(|c| advance_bound(c.tau, u, omega, beta, &n) + room <= c.budget)
            })
    }

    /// The constraints on `u` but the speed disc, with the curvature allowance `allow` in
    /// every (B).
    fn planes(&self, sight: &Sight<'_>, allow: &Allowance, out: &mut Vec<HalfPlane>) {
        out.clear();
        let heading = sight.heading;
        let along = Vec2::new(heading.cos(), heading.sin());
        let across = Vec2::new(-along.y, along.x);
        if let Some(m) = self.max_speed {
            out.extend([HalfPlane::new(along, m), HalfPlane::new(-along, m)].into_iter().flatten());
        }
        if let Some(m) = self.max_turn_rate {
            let w = m * self.offset.abs();
            out.extend([HalfPlane::new(across, w), HalfPlane::new(-across, w)].into_iter().flatten());
        }
        for d in sight.discs {
            let n = d.offset / d.offset.norm();
            for c in self.corners(&sight.window, self.gap(d), d.speed_bound).into_iter().flatten() {
                out.extend(HalfPlane::new(n, (c.budget - allow.at(c.tau) - allow.stray.against(d.speed_bound)) / c.tau));
            }
        }
    }
}

/// The allowance for the curvature term of (A) in the linear constraints: `tau (turning
/// tau / 2 + misalignment)` (m), with `turning ~ |u| |omega|` and `misalignment ~ |u|
/// beta` of the candidate, and for the motors' straying.
#[derive(Debug, Clone, Copy, Default)]
struct Allowance {
    turning: f64,
    misalignment: f64,
    stray: Stray,
}

impl Allowance {
    fn at(&self, tau: f64) -> f64 {
        tau * (0.5 * self.turning * tau + self.misalignment)
    }

    /// Raised to cover the candidate `u`, `omega` (straying by `stray`) with room to spare.
    fn raised(self, u: &Vec2, omega: f64, beta: f64, stray: Stray) -> Self {
        let speed = u.norm();
        Allowance {
            turning: self.turning.max(1.25 * speed * omega.abs()) + 1e-15,
            misalignment: self.misalignment.max(1.25 * speed * beta) + 1e-15,
            stray: Stray { path: self.stray.path.max(1.25 * stray.path), stop: self.stray.stop.max(1.25 * stray.stop) },
        }
    }
}

/// The filtered command for a robot whose law asks for `nominal = (v, omega)`, with what
/// it senses in `sight`. `scratch` is reused.
pub fn filter(p: &FilterParams, sight: &Sight<'_>, nominal: (f64, f64), scratch: &mut Vec<HalfPlane>) -> Filtered {
    let (v, omega) = nominal;
    let heading = sight.heading;
    // The range check: with no disc in range only the speed bound and the horizon bind,
    // and `|u|^2 = v^2 + d^2 omega^2` needs no trigonometry (H is a rotation times diag(1, d)).
    let top = p.top_speed(sight);
    // (A horizon nearer than the safety distance leaves no speed at all: `top` < 0.)
    if sight.discs.is_empty() && p.motors.is_ideal() && top > 0.0 && v * v + (p.offset * omega).powi(2) <= top * top && p.within_limits(v, omega) {
        return Filtered { v, omega, action: Action::Kept, change: 0.0 };
    }
    let u_nom = input_map(heading, p.offset, v, omega);
    let clear = p.keeps_clear(sight, &u_nom, omega);
    if clear && p.within_limits(v, omega) {
        return Filtered { v, omega, action: Action::Kept, change: 0.0 };
    }
    let brake = Filtered { v: 0.0, omega: 0.0, action: Action::Braked, change: u_nom.norm() };
    let w = &sight.window;
    // On top of another disc's centre there is no direction to leave by; and when what is
    // in flight may already close a gap (or the horizon), no command is certified.
    let blind = sight.discs.iter().any(|d| !(d.offset.norm() > 1e-9) || p.overrun(w, p.gap(d), d.speed_bound));
    if blind || p.overrun(w, sight.horizon - p.distance, p.speed_bound) || !(top > 0.0) {
        return brake;
    }
    // A command the input limits alone make safe is only limited.
    let (cv, co) = p.clamp((v, omega));
    if !p.within_limits(v, omega) && p.keeps_clear(sight, &input_map(heading, p.offset, cv, co), co) {
        let change = (input_map(heading, p.offset, cv, co) - u_nom).norm();
        return Filtered { v: cv, omega: co, action: Action::Limited, change };
    }
    let action = if clear { Action::Limited } else { Action::Avoided };
    let accept = |v: f64, o: f64| {
        let u = input_map(heading, p.offset, v, o);
        p.keeps_clear(sight, &u, o).then(|| Filtered { v, omega: o, action, change: (u - u_nom).norm() })
    };
    // The curvature allowance starts at nothing and grows to what the candidate needs.
    let mut allow = Allowance::default();
    let mut last = None;
    for _ in 0..ATTEMPTS {
        p.planes(sight, &allow, scratch);
        let unseen = allow.stray.against(p.speed_bound);
        let top = if unseen > 0.0 { p.top_speed_straying(sight, unseen) } else { top };
        let Some(u) = nearest_feasible_in_disc(u_nom, scratch, top) else { break };
        let (v, o) = p.clamp(inverse_input_map(heading, p.offset, &u));
        if let Some(done) = accept(v, o) {
            return done;
        }
        let u = input_map(heading, p.offset, v, o);
        allow = allow.raised(&u, o, w.inflight_turn, p.stray(w, v, o));
        last = Some((v, o));
    }
    // Still turning too sharply for its allowance: the same command, slower.
    if let Some((v, o)) = last {
        let s = p.safe_scale(sight, &input_map(heading, p.offset, v, o), o);
        if let Some(done) = s.and_then(|s| accept(s * v, s * o)) {
            return done;
        }
        // Real motors: the straying grows with the speed; the fastest share of the
        // command found by halving that keeps clear, if even a stop does.
        if !p.motors.is_ideal() && accept(0.0, 0.0).is_some() {
            let (mut inside, mut outside) = (0.0, 1.0);
            for _ in 0..SCALE_HALVINGS {
                let mid = 0.5 * (inside + outside);
                if accept(mid * v, mid * o).is_some() {
                    inside = mid;
                } else {
                    outside = mid;
                }
            }
            if let Some(done) = (inside > 0.0).then(|| accept(inside * v, inside * o)).flatten() {
                return done;
            }
        }
    }
    // Both inputs free, every constraint exact.
    let exact = |v: f64, o: f64| p.within_limits(v, o) && p.keeps_clear(sight, &input_map(heading, p.offset, v, o), o);
    match super::escape::search(p, sight, nominal, exact) {
        Some(f) => Filtered { v: f.v, omega: f.omega, action: if clear { Action::Limited } else { Action::Searched }, change: f.change },
        None => brake,
    }
}

impl FilterParams {
    /// `(v, omega)` within the input limits (rounding must not leave a command a hair
    /// outside what the world enforces).
    fn clamp(&self, (v, w): (f64, f64)) -> (f64, f64) {
        (self.max_speed.map_or(v, |m| v.clamp(-m, m)), self.max_turn_rate.map_or(w, |m| w.clamp(-m, m)))
    }

    /// The largest `s` in (0, 1] such that `s u` (turning at `s omega`) keeps (B) and the
    /// speed bounds, when every budget is non-negative (then small enough speeds are
    /// safe: the advance `s tau (n . u + |u| beta) + s^2 tau^2 |u| |omega| / 2` of (A)
    /// vanishes with `s`).
    fn safe_scale(&self, sight: &Sight<'_>, u: &Vec2, omega: f64) -> Option<f64> {
        let speed = u.norm();
        let beta = sight.window.inflight_turn;
        let mut s: f64 = 1.0;
        let top = self.top_speed(sight);
        if speed * s > top {
            s = top / speed;
        }
        for d in sight.discs {
            let n = d.offset / d.offset.norm();
            for c in self.corners(&sight.window, self.gap(d), d.speed_bound).into_iter().flatten() {
                let b = c.budget;
                if b < 0.0 {
                    return None;
                }
                let k = 0.5 * c.tau * c.tau * speed * omega.abs();
                let a = c.tau * (n.dot(u) + speed * beta);
                // Largest root of k s^2 + a s - b = 0 (the advance is at most b below it).
                let root = if k > 0.0 {
                    (-a + (a * a + 4.0 * k * b).sqrt()) / (2.0 * k)
                } else if a > 0.0 {
                    b / a
                } else {
                    f64::INFINITY
                };
                s = s.min(root);
            }
        }
        let s = s * (1.0 - 1e-9);
        (s > 0.0).then_some(s)
    }
}

#[cfg(test)]
impl FilterParams {
    /// The robot of the tests: radius 0.5 m, sensor 0.2 m ahead, proximity range 1 m,
    /// safety distance 0.05 m, rate 1, no input limits, ideal motors.
    pub(crate) fn for_tests(hold: f64, speed_bound: f64) -> Self {
        FilterParams {
            hold,
            rate: 1.0,
            distance: 0.05,
            range: 1.0,
            radius: 0.5,
            offset: 0.2,
            max_speed: None,
            max_turn_rate: None,
            speed_bound,
            obstacle_speed_bound: speed_bound,
            motors: Motors::default(),
        }
    }
}

#[cfg(test)]
#[path = "filter_tests.rs"]
mod tests;
