use super::*;
use crate::kinematics::{unicycle_step, Pose};
use crate::math::geometry::sensor_point;
use crate::math::motors::VelocityBox;
use proptest::prelude::*;

fn params(hold: f64) -> FilterParams {
    FilterParams::for_tests(hold, 2.0)
}

/// A disc that may move at the speed bound of [`params`], 2 m/s.
fn still(x: f64, y: f64, radius: f64) -> Neighbour {
    Neighbour { offset: Vec2::new(x, y), radius, speed_bound: 2.0 }
}

/// A disc that may move at `p`'s speed bound.
fn still_at(p: &FilterParams, x: f64, y: f64, radius: f64) -> Neighbour {
    Neighbour { speed_bound: p.speed_bound, ..still(x, y, radius) }
}

fn run_in(p: &FilterParams, heading: f64, nominal: (f64, f64), discs: &[Neighbour], window: Window) -> Filtered {
    let sight = Sight { heading, discs, horizon: p.range, window };
    filter(p, &sight, nominal, &mut Vec::new())
}

fn run(p: &FilterParams, heading: f64, nominal: (f64, f64), discs: &[Neighbour]) -> Filtered {
    run_in(p, heading, nominal, discs, Window::NOW)
}

/// The sensor point of a robot starting at the origin with `heading`, `tau` s into `v`,
/// `omega`, relative to its start, and the heading then.
fn arc(p: &FilterParams, heading: f64, v: f64, omega: f64, tau: f64) -> (Vec2, f64) {
    let start = Pose { x: 0.0, y: 0.0, theta: heading };
    let s0 = sensor_point(&start.position(), heading, p.offset);
    let q = unicycle_step(&start, v, omega, tau);
    (sensor_point(&q.position(), q.theta, p.offset) - s0, q.theta)
}

/// Where the sensor point is `t` s after the reading when the command in flight,
/// `(v0, w0)`, runs until the filtered `out` starts at `start` s.
fn own_at(p: &FilterParams, heading: f64, inflight: (f64, f64), start: f64, out: &Filtered, t: f64) -> Vec2 {
    if t <= start {
        return arc(p, heading, inflight.0, inflight.1, t).0;
    }
    let (before, turned) = arc(p, heading, inflight.0, inflight.1, start);
    before + arc(p, turned, out.v, out.omega, t - start).0
}

#[test]
fn nothing_near_and_slow_passes_bit_for_bit() {
    let p = params(0.01);
    let out = run(&p, 0.4, (1.2345, -0.321), &[]);
    assert_eq!((out.v, out.omega, out.action, out.change), (1.2345, -0.321, Action::Kept, 0.0));
    // A disc in range, far enough not to bind, changes nothing either.
    let out = run(&p, 0.4, (1.2345, -0.321), &[still(1.8, 0.3, 0.5)]);
    assert_eq!((out.v, out.omega, out.action), (1.2345, -0.321, Action::Kept));
}

#[test]
fn a_disc_ahead_leaves_the_robot_its_gap_less_the_discs_reach() {
    // Disc ahead at 1.2 m, radii 0.5 + 0.5, safety distance 0.05: gap 0.15 m; over a hold
    // of 0.05 s the disc may come 2 m/s * 0.05 s = 0.1 m: the robot may close 0.05 m.
    let p = params(0.05);
    let out = run(&p, 0.0, (2.0, 0.0), &[still(1.2, 0.0, 0.5)]);
    assert_eq!(out.action, Action::Avoided);
    assert!((out.v - 1.0).abs() < 1e-9 && out.omega.abs() < 1e-9, "{out:?}");
    assert!((out.change - 1.0).abs() < 1e-9);
}

#[test]
fn an_older_reading_leaves_less_and_a_fast_command_in_flight_less_still() {
    let p = params(0.05);
    let disc = [still(1.23, 0.0, 0.5)]; // gap 0.18 m
    let now = run(&p, 0.0, (4.0, 0.0), &disc);
    let aged = run_in(&p, 0.0, (4.0, 0.0), &disc, Window { age: 0.02, inflight_speed: 0.0, inflight_turn: 0.0, start: VelocityBox::STILL });
    let moving = run_in(&p, 0.0, (4.0, 0.0), &disc, Window { age: 0.02, inflight_speed: 1.0, inflight_turn: 0.0, start: VelocityBox::STILL });
    // Now: v H <= 0.18 - 2 * 0.05. Aged: the early corner, v (A + H) <= 0.18 - 2 (A + H).
    assert!((now.v - 0.08 / 0.05).abs() < 1e-9, "{now:?}");
    assert!((aged.v - (0.18 - 2.0 * 0.07) / 0.07).abs() < 1e-9, "{aged:?}");
    // In flight at 1 m/s for up to 0.02 s: the late corner, 0.02 + v H <= 0.18 - 0.14.
    assert!((moving.v - (0.18 - 0.14 - 0.02) / 0.05).abs() < 1e-9, "{moving:?}");
    // So much in flight that the disc may be reached before the command starts: brake.
    let late = run_in(&p, 0.0, (4.0, 0.0), &disc, Window { age: 0.1, inflight_speed: 1.0, inflight_turn: 0.0, start: VelocityBox::STILL });
    assert_eq!(late.action, Action::Braked);
}

#[test]
fn boxed_in_by_discs_that_may_close_in_it_brakes() {
    // Discs ahead and behind within reach of the speed bound over the hold: no command
    // keeps clear of both.
    let p = params(0.1);
    let out = run(&p, 0.0, (1.0, 0.0), &[still(1.2, 0.0, 0.5), still(-1.2, 0.0, 0.5)]);
    assert_eq!((out.v, out.omega, out.action), (0.0, 0.0, Action::Braked));
    assert!((out.change - 1.0).abs() < 1e-12);
}

#[test]
fn input_limits_are_met_by_clamping_each_input() {
    let p = FilterParams { max_speed: Some(1.0), max_turn_rate: Some(2.0), ..params(1e-4) };
    let out = run(&p, 0.7, (3.0, -10.0), &[]);
    assert_eq!(out.action, Action::Limited);
    assert!((out.v - 1.0).abs() < 1e-12 && (out.omega + 2.0).abs() < 1e-12, "{out:?}");
    // Limits and a disc together: the disc wins within the limits. Gap 0.14 m, less the
    // disc's reach 2 m/s * 0.05 s: v <= 0.04 / 0.05 = 0.8 m/s (and never above it; on the
    // boundary the filter may keep a margin of 1e-9 of the speed).
    let out = run(&FilterParams { hold: 0.05, ..p }, 0.0, (3.0, 0.0), &[still(1.19, 0.0, 0.5)]);
    assert_eq!(out.action, Action::Avoided);
    assert!(out.v <= 0.8 + 1e-12 && out.v > 0.8 * (1.0 - 2e-9), "{out:?}");
}

#[test]
fn the_speed_bound_and_the_horizon_bound_the_speed_where_nothing_is_seen() {
    // The speed bound: never faster than V, which every other robot relies on.
    let p = params(0.01);
    let out = run(&p, 0.0, (30.0, 0.0), &[]);
    assert_eq!(out.action, Action::Avoided);
    assert!(out.v <= p.speed_bound + 1e-12 && out.v > 0.9 * p.speed_bound, "{out:?}");
    // The horizon: a disc just beyond the range may come at V; with a long hold the
    // robot keeps v T + V T <= R_p - delta.
    let p = FilterParams { speed_bound: 5.0, ..params(0.1) };
    let out = run(&p, 0.0, (30.0, 0.0), &[]);
    let most = (p.range - p.distance) / p.hold - p.speed_bound;
    assert!(out.v <= most + 1e-12 && out.v > 0.9 * most, "{out:?}");
}

#[test]
fn the_advance_bound_holds_along_the_whole_arc_after_any_turn_in_flight() {
    // (A) with the heading turned by up to beta before the command starts.
    let p = params(0.05);
    for &(heading, v, omega, beta) in &[(0.3, 2.0, 40.0, 0.0), (-1.0, -1.5, -25.0, 0.3), (2.0, 0.0, 30.0, 1.0), (0.5, 3.0, 0.0, 2.0)] {
        let u = input_map(heading, p.offset, v, omega);
        for turn in [-beta, -0.5 * beta, 0.0, 0.5 * beta, beta] {
            for k in 0..16 {
                let a = k as f64 * 0.4;
                let n = Vec2::new(a.cos(), a.sin());
                for i in 0..=100 {
                    let tau = p.hold * i as f64 / 100.0;
                    let s = arc(&p, heading + turn, v, omega, tau).0;
                    let bound = advance_bound(tau, &u, omega, beta, &n);
                    assert!(n.dot(&s) <= bound + 1e-12, "tau {tau}, turn {turn}: {} > {bound}", n.dot(&s));
                }
            }
        }
    }
}

#[test]
fn a_sharp_turn_that_swings_the_sensor_point_towards_a_disc_is_caught() {
    // Heading away from a disc 1.3 m behind (gap 0.25 m), turning on the spot at 40 rad/s
    // for 0.05 s: the sensor point's velocity is sideways at the start, yet it swings
    // 0.28 m towards the disc.
    let p = FilterParams { speed_bound: 0.5, ..params(0.05) };
    let disc = still_at(&p, 1.3, 0.0, 0.5);
    let gap = |s: Vec2| (disc.offset - s).norm() - 1.05;
    let swing = (0..=200).map(|i| gap(arc(&p, std::f64::consts::PI, 0.0, 40.0, 0.05 * i as f64 / 200.0).0)).fold(f64::INFINITY, f64::min);
    assert!(swing < 0.0, "unfiltered, the turn would cross the safety distance: {swing}");
    let out = run(&p, std::f64::consts::PI, (0.0, 40.0), &[disc]);
    assert_eq!(out.action, Action::Avoided);
    let worst = (0..=200).map(|i| gap(arc(&p, std::f64::consts::PI, out.v, out.omega, 0.05 * i as f64 / 200.0).0)).fold(f64::INFINITY, f64::min);
    assert!(worst >= 0.5 * 0.05 - 1e-9, "{out:?}: {worst}, the disc may take V H = 0.025 m");
}

/// A disc's path: from `c` at its reading, at velocity `w1` until `switch` s, then `w2`.
#[derive(Debug, Clone, Copy)]
struct Mover {
    c: Vec2,
    r: f64,
    /// Its speed bound (m/s): the filter is told it.
    bound: f64,
    w1: Vec2,
    w2: Vec2,
    switch: f64,
}

impl Mover {
    fn at(&self, t: f64) -> Vec2 {
        self.c + self.w1 * t.min(self.switch) + self.w2 * (t - self.switch).max(0.0)
    }
}

fn velocity(speed: f64, angle: f64) -> Vec2 {
    speed * Vec2::new(angle.cos(), angle.sin())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Random discs moving anywhere within their speed bounds (V, or a smaller one of
    /// their own as the target's and the obstacles' are; changing velocity once), a
    /// random reading age, a command in flight within its bound, a random start up to the
    /// age: unless the filter brakes, no gap loses more than `gamma` of itself at any
    /// time until the command expires.
    #[test]
    fn every_clearance_holds_over_the_window_against_any_admissible_motion(
        heading in -3.2f64..3.2,
        v in -10.0f64..10.0,
        omega in -40.0f64..40.0,
        hold_exp in -3.5f64..-1.3,
        age_share in 0.0f64..1.5,
        start_share in 0.0f64..1.0,
        rate in 0.1f64..1.0,
        bound in 0.2f64..3.0,
        inflight in (0.0f64..1.0, -1.0f64..1.0),
        limits in proptest::option::of((0.5f64..5.0, 1.0f64..20.0)),
        raw in proptest::collection::vec((-3.2f64..3.2, 0.0f64..1.0, 0.1f64..2.0, (0.0f64..1.0, -3.2f64..3.2), (0.0f64..1.0, -3.2f64..3.2), 0.0f64..1.0, prop_oneof![Just(1.0), 0.05f64..1.0]), 1..5),
    ) {
        let hold = 10f64.powf(hold_exp);
        let p = FilterParams { hold, rate, speed_bound: bound, max_speed: limits.map(|l| l.0), max_turn_rate: limits.map(|l| l.1), ..params(hold) };
        let age = age_share * hold;
        let total = age + hold;
        // The command in flight: its sensor point no faster than S = bound / 2.
        let s_max = 0.5 * bound;
        let v0 = inflight.0 * s_max;
        let w0 = inflight.1 * (s_max * s_max - v0 * v0).sqrt() / p.offset;
        let window = Window { age, inflight_speed: s_max, inflight_turn: (w0.abs() * age).min(2.0), start: VelocityBox::STILL };
        let movers: Vec<Mover> = raw
            .iter()
            .map(|&(b, gap, r, (s1, a1), (s2, a2), switch, share)| {
                let n = Vec2::new(b.cos(), b.sin());
                let own = share * bound;
                Mover { c: n * (p.radius + r + p.distance + gap), r, bound: own, w1: velocity(s1 * own, a1), w2: velocity(s2 * own, a2), switch: switch * total }
            })
            .collect();
        let seen: Vec<Neighbour> = movers.iter().map(|m| Neighbour { offset: m.c, radius: m.r, speed_bound: m.bound }).collect();
        let out = run_in(&p, heading, (v, omega), &seen, window);
        prop_assert!(out.v.is_finite() && out.omega.is_finite());
        if let Some((vm, wm)) = limits {
            prop_assert!(out.v.abs() <= vm && out.omega.abs() <= wm, "{out:?}");
        }
        prop_assert!(input_map(heading, p.offset, out.v, out.omega).norm() <= bound + 1e-9, "{out:?} beyond the speed bound");
        if out.action != Action::Braked {
            let start = start_share * age;
            for m in &movers {
                let before = m.c.norm() - p.radius - m.r - p.distance;
                for i in 0..=200 {
                    let t = total * i as f64 / 200.0;
                    let now = (m.at(t) - own_at(&p, heading, (v0, w0), start, &out, t)).norm() - p.radius - m.r - p.distance;
                    prop_assert!(now >= (1.0 - rate) * before - 1e-9, "{out:?}: gap {before} -> {now} at t = {t}");
                }
            }
        }
    }

    /// Two robots that both run the filter on readings `age` old, each with a command in
    /// flight and starting its new one at its own random moment: unless both braked, they
    /// keep the safety distance.
    #[test]
    fn two_filtered_robots_on_stale_readings_never_meet(
        h1 in -3.2f64..3.2, h2 in -3.2f64..3.2,
        v1 in -10.0f64..10.0, v2 in -10.0f64..10.0,
        w1 in -40.0f64..40.0, w2 in -40.0f64..40.0,
        f1 in (0.0f64..1.0, -1.0f64..1.0), f2 in (0.0f64..1.0, -1.0f64..1.0),
        bearing in -3.2f64..3.2, gap in 0.0f64..1.0,
        hold_exp in -3.5f64..-1.3, age_share in 0.0f64..1.5,
        starts in (0.0f64..1.0, 0.0f64..1.0),
        bound in 0.2f64..3.0,
    ) {
        let hold = 10f64.powf(hold_exp);
        let p = FilterParams { hold, speed_bound: bound, ..params(hold) };
        let age = age_share * hold;
        let total = age + hold;
        let inflight = |f: (f64, f64)| {
            let v0 = f.0 * bound;
            (v0, f.1 * (bound * bound - v0 * v0).max(0.0).sqrt() / p.offset)
        };
        let (i1, i2) = (inflight(f1), inflight(f2));
        let window = |w0: f64| Window { age, inflight_speed: bound, inflight_turn: (w0.abs() * age).min(2.0), start: VelocityBox::STILL };
        let c = Vec2::new(bearing.cos(), bearing.sin()) * (1.0 + p.distance + gap);
        let a = run_in(&p, h1, (v1, w1), &[still_at(&p, c.x, c.y, 0.5)], window(i1.1));
        let b = run_in(&p, h2, (v2, w2), &[still_at(&p, -c.x, -c.y, 0.5)], window(i2.1));
        // Each certified command alone keeps the pair apart; only two brakes at once leave
        // what is in flight unchecked.
        let both_braked = a.action == Action::Braked && b.action == Action::Braked;
        for i in 0..=300 {
            let t = total * i as f64 / 300.0;
            let pa = own_at(&p, h1, i1, starts.0 * age, &a, t);
            let pb = c + own_at(&p, h2, i2, starts.1 * age, &b, t);
            let now = (pb - pa).norm() - 1.0 - p.distance;
            if !both_braked {
                prop_assert!(now >= -1e-9, "{a:?} {b:?}: {gap} -> {now} at t = {t}");
            }
        }
    }
}

/// The worst a disc straight ahead may do over the window: come straight at the robot at
/// `V`. Its smallest gap while `out` is held from the reading (`A = 0`).
fn worst_gap_ahead(p: &FilterParams, heading: f64, disc: &Neighbour, out: &Filtered) -> f64 {
    let toward = -disc.offset / disc.offset.norm();
    (0..=400)
        .map(|i| {
            let t = p.hold * i as f64 / 400.0;
            (disc.offset + toward * p.speed_bound * t - arc(p, heading, out.v, out.omega, t).0).norm() - p.radius - disc.radius - p.distance
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_sharp_nominal_turn_against_a_closing_disc_ahead_finds_the_retreat() {
    // T = 0.1 s, a disc 0.01 m beyond the safety distance straight ahead that may close
    // at 0.2 m/s, the law turning on the spot at 20 rad/s (2 rad over the hold): the
    // first solve's curvature allowance diverges, yet backing off at 0.1..0.2 m/s keeps
    // the gap.
    let p = FilterParams { speed_bound: 0.2, ..params(0.1) };
    let disc = still_at(&p, 1.06, 0.0, 0.5);
    let out = run(&p, 0.0, (0.0, 20.0), &[disc]);
    assert!(matches!(out.action, Action::Avoided | Action::Searched), "{out:?}");
    assert!(worst_gap_ahead(&p, 0.0, &disc, &out) >= -1e-12, "{out:?}");
    // The retreat straight back is what the search finds, as near the nominal as it can.
    let straight = run(&p, 0.0, (-0.15, 0.0), &[disc]);
    assert_eq!(straight.action, Action::Kept);
    assert!(out.change <= (0.15f64.powi(2) + (p.offset * 20.0).powi(2)).sqrt() + 1e-9, "{out:?}");
}

#[test]
fn the_speed_disc_is_exact_not_an_inscribed_polygon() {
    // Nothing near, a command far faster than V at 22.5 degrees off the heading (the
    // middle of an octagon's side): the filter keeps the full V.
    let p = params(0.01);
    let a = 22.5f64.to_radians();
    let (v, w) = crate::math::geometry::inverse_input_map(0.0, p.offset, &(Vec2::new(a.cos(), a.sin()) * 30.0));
    let out = run(&p, 0.0, (v, w), &[]);
    let speed = input_map(0.0, p.offset, out.v, out.omega).norm();
    assert!(speed <= p.speed_bound + 1e-12 && speed > p.speed_bound * (1.0 - 1e-9), "{out:?}: {speed}");
}

/// Whether the command `(v, omega)` keeps every constraint the filter must meet, in the
/// filter's own exact terms: the input limits, the corners of (B) against every disc and
/// the horizon, and nothing in flight that already closes a gap.
fn admissible(p: &FilterParams, sight: &Sight<'_>, v: f64, omega: f64) -> bool {
    let w = &sight.window;
    let overrun = sight.discs.iter().any(|d| p.overrun(w, p.gap(d), d.speed_bound)) || p.overrun(w, sight.horizon - p.distance, p.speed_bound);
    !overrun && p.within_limits(v, omega) && p.keeps_clear(sight, &input_map(sight.heading, p.offset, v, omega), omega)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(768))]

    /// Random tight cases (gaps near zero, discs that may close in, sharp nominal turns,
    /// stale windows): wherever a dense sampling of the command set finds a speed that
    /// keeps every constraint over a band of turn rates wider than the search's cell, the
    /// filter does not brake, and what it returns keeps every constraint.
    #[test]
    fn the_filter_brakes_only_when_no_escape_exists(
        heading in -3.2f64..3.2,
        v in -3.0f64..3.0,
        omega in -40.0f64..40.0,
        hold_exp in -3.0f64..-1.0,
        age_share in prop_oneof![Just(0.0), 0.0f64..1.0],
        rate in 0.2f64..1.0,
        bound in 0.2f64..3.0,
        limits in proptest::option::of((0.2f64..3.0, 1.0f64..10.0)),
        raw in proptest::collection::vec((-3.2f64..3.2, 0.0f64..0.05, 0.1f64..1.0), 1..4),
    ) {
        let hold = 10f64.powf(hold_exp);
        let p = FilterParams { hold, rate, speed_bound: bound, max_speed: limits.map(|l| l.0), max_turn_rate: limits.map(|l| l.1), ..params(hold) };
        let window = Window { age: age_share * hold, inflight_speed: 0.5 * bound, inflight_turn: 0.3 * age_share, start: VelocityBox::STILL };
        let discs: Vec<Neighbour> = raw.iter().map(|&(b, gap, r)| {
            let n = Vec2::new(b.cos(), b.sin());
            Neighbour { offset: n * (p.radius + r + p.distance + gap), radius: r, speed_bound: p.speed_bound }
        }).collect();
        let sight = Sight { heading, discs: &discs, horizon: p.range, window };
        let out = filter(&p, &sight, (v, omega), &mut Vec::new());
        if out.action != Action::Braked {
            prop_assert!(admissible(&p, &sight, out.v, out.omega), "{out:?} breaks a constraint");
            return Ok(());
        }
        // The search's range of turn rates and its cell.
        let top = p.top_speed(&sight);
        let v_top = p.max_speed.map_or(top, |m| m.min(top));
        let turn_top = p.max_turn_rate.map_or(top / p.offset, |m| m.min(top / p.offset));
        let cell = 2.0 * turn_top / crate::safety::escape::TURNS as f64;
        let band = 0.6 * cell;
        for i in 0..=120 {
            let vt = -v_top + 2.0 * v_top * i as f64 / 120.0;
            for j in 0..=120 {
                let wt = -turn_top + band + 2.0 * (turn_top - band) * j as f64 / 120.0;
                let mut probes = vec![wt - band, wt, wt + band];
                if (wt - band) * (wt + band) < 0.0 {
                    probes.push(0.0);
                }
                let escape = probes.iter().all(|&w| admissible(&p, &sight, vt, w));
                prop_assert!(!escape, "braked, but ({vt}, {wt} +- {band}) keeps every constraint");
            }
        }
    }
}

#[test]
fn when_the_first_solve_finds_nothing_the_search_does() {
    // A case from a random sweep: a small disc close on the right (gap 0.032 m, the disc
    // may close 0.038 m of it over the hold), the law turning hard at 28.8 rad/s. The
    // half-planes with a curvature allowance find nothing; a gentler turn escapes.
    let p = FilterParams { speed_bound: 2.1762988062225603, rate: 0.8972855356408236, ..params(0.017534864490566494) };
    let disc = still_at(&p, 0.23577170757854038, -0.6910864352004548, 0.1484152682330956);
    let heading = 1.5390133889942268;
    let out = run(&p, heading, (1.3816307306376627, 28.808879453903202), &[disc]);
    assert_eq!(out.action, Action::Searched, "{out:?}");
    let before = p.gap(&disc);
    let worst = worst_gap_ahead(&p, heading, &disc, &out);
    assert!(worst >= (1.0 - p.rate) * before - 1e-12, "{out:?}: {before} -> {worst}");
}
