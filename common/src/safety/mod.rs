//! The safety layer every agent runs after the paper's law: from its proximity sensor
//! (which reports every disc near it, the target's included; the obstacle and target
//! sensors only tell which of those discs are the slower target and obstacles), the
//! smallest change of the command that keeps its disc
//! clear of every other disc wherever that disc may have gone since it was sensed, over
//! the whole time the command may be in force ([`filter`]). Each command states that
//! time ([`Certificate`]): the world refuses it later than its latest start and brakes
//! the robot when it expires.

pub mod escape;
pub mod filter;
pub mod memory;
pub mod qp;

pub use filter::{Action, FilterParams, Filtered, Neighbour, Sight, Window};

use crate::brief::RobotBrief;
use crate::math::motors::VelocityBox;
use crate::msg::world_to_agent::SensorReading;
use crate::sensing::SensingBounds;
use crate::Vec2;
use qp::HalfPlane;

impl FilterParams {
    /// The filter of the robot `brief` describes.
    pub fn of(brief: &RobotBrief) -> Self {
        let (p, s) = (&brief.params, &brief.safety);
        FilterParams {
            hold: brief.step,
            rate: s.rate,
            distance: s.distance,
            range: s.proximity_range,
            radius: p.radius,
            offset: brief.sensor_offset,
            max_speed: p.max_speed,
            max_turn_rate: p.max_turn_rate,
            speed_bound: s.speed_bound,
            obstacle_speed_bound: s.obstacle_speed_bound.unwrap_or(s.speed_bound).min(s.speed_bound),
            motors: brief.motors,
        }
    }

    /// `A_max` (s): the oldest a reading may be when its command starts for the filter to
    /// certify any command at all, braking included, against what lies beyond the range:
    /// an unseen disc at the range's edge coming at `V` reaches the safety distance within
    /// the hold of a standing robot once `V (A + H) >= gamma (R_p - delta)`, so
    ///
    /// `A_max = gamma (R_p - delta) / V - H`
    ///
    /// where: `gamma` the barrier rate, `R_p` the proximity range (m), `delta` the safety
    /// distance (m), `V` the speed bound (m/s), `H` the hold (s). Validation keeps
    /// `[safety] max_age` below it; an older reading is filtered at its own age up to it.
    pub fn oldest_certifiable(&self) -> f64 {
        (self.rate * (self.range - self.distance) / self.speed_bound - self.hold).max(0.0)
    }
}

/// The world steps over which a command answering a reading of step `k` may act: it
/// must start by `start_by` and expires at `valid_until` (the world brakes the robot
/// then, unless a newer command came).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Certificate {
    pub start_by: u64,
    pub valid_until: u64,
}

/// When a command may act, relative to its reading: it starts at most `age` s after the
/// reading was sampled and stays in force at most its hold plus `extra` s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Horizon {
    pub age: f64,
    pub extra: f64,
}

/// Whether the proximity disc at `offset` (m) of radius `radius` (m) is one the obstacle
/// sensor (same radius) or the target sensor reports in the same `reading`, where the
/// proximity sensor has it within both sensors' errors (`tol`): then it is that body.
/// Another body there would lie within `2 tol` of it, which discs that do not overlap
/// cannot when their radii add up to more (for the target, whose radius the robot is
/// not told, the proximity disc's own radius must be more): only then is it taken.
fn is_target_or_obstacle(reading: &SensorReading, blur: &SensingBounds, offset: Vec2, radius: f64) -> bool {
    let r = offset.norm();
    let tol = |other: Vec2| blur.position_error(r) + blur.position_error(other.norm()) + 1e-9 * (1.0 + r);
    let at = |other: Vec2, radii: f64| (other - offset).norm() <= tol(other) && radii > 2.0 * tol(other);
    reading.sensed_obstacles().iter().any(|o| o.radius == radius && at(Vec2::from(o.offset), 2.0 * radius))
        || reading.target_vector().is_some_and(|t| at(t, radius))
}

/// A command sent and the step it expires at: what may still be in force.
#[derive(Debug, Clone, Copy)]
struct Sent {
    until: u64,
    speed: f64,
    turn: f64,
    v: f64,
    omega: f64,
}

/// One robot's safety layer: its filter, the commands it sent that may still be in
/// force, and its scratch space.
#[derive(Debug, Clone)]
pub struct SafetyLayer {
    params: FilterParams,
    sent: std::collections::VecDeque<Sent>,
    /// The longest a command may be in force, in world steps (the largest age accepted
    /// plus the hold).
    longest: u64,
    /// From which reading step on every command that may be in force is one of `sent`:
    /// after a start a robot may still run on a predecessor's command (a restarted agent)
    /// until that expires. None before the first command.
    known_from: Option<u64>,
    neighbours: Vec<Neighbour>,
    planes: Vec<HalfPlane>,
    /// The largest errors of the sensed vectors: each disc may lie that much nearer than
    /// sensed, so the filter sees it that much larger.
    blur: SensingBounds,
    /// The discs a proximity sensor that may miss some has seen (None: it misses none).
    memory: Option<memory::ProximityMemory>,
    /// The raw radii of this reading's discs, in order (scratch for the memory).
    radii: Vec<f64>,
}

impl SafetyLayer {
    /// The layer of a robot whose commands stay in force at most `longest` world steps.
    pub fn new(params: FilterParams, longest: u64) -> Self {
        Self {
            params,
            sent: Default::default(),
            longest,
            known_from: None,
            neighbours: Vec::new(),
            planes: Vec::new(),
            blur: SensingBounds::default(),
            memory: None,
            radii: Vec::new(),
        }
    }

    /// The same layer for sensors whose vectors are off by at most `blur` (a compass
    /// error turns the whole reading and keeps its distances: it needs nothing), and
    /// whose proximity sensor misses discs as `blur` says ([`memory`]).
    pub fn with_sensing(self, blur: SensingBounds) -> Self {
        let memory = memory::ProximityMemory::new(&blur, self.params.speed_bound);
        Self { blur, memory, ..self }
    }

    pub fn params(&self) -> &FilterParams {
        &self.params
    }

    /// What may be in force between the reading `reading` and the latest start `age` (s)
    /// later: the commands sent that have not expired by then, or, before the layer knows
    /// its own commands, anything within the speed bound. With real motors, also where
    /// the velocity state may be when the new command starts.
    fn window(&self, reading: &SensorReading, age: f64) -> Window {
        let p = &self.params;
        if p.motors.is_ideal() {
            return self.window_ideal(reading.step, age);
        }
        // The state at the reading, as odometry off by the scale error reports it; until
        // the start it heads for a command in flight, or for a stop when one expires.
        let eps = p.motors.scale_error;
        let [v, omega] = reading.odometry;
        let mut start = VelocityBox::measured(v, omega, eps);
        if age > 0.0 {
            start = start.with(0.0, 0.0, 0.0);
            if self.known_from.is_none_or(|k| reading.step < k) {
                let v_top = p.max_speed.map_or(p.speed_bound, |m| m.min(p.speed_bound));
                let w_top = if p.offset > 0.0 { p.speed_bound / p.offset } else { f64::INFINITY };
                let w_top = p.max_turn_rate.map_or(w_top, |m| m.min(w_top));
                start = start.with(v_top, w_top, 0.0).with(-v_top, -w_top, 0.0);
            } else {
                for c in self.sent.iter().filter(|c| c.until > reading.step) {
                    start = start.with(c.v, c.omega, eps);
                }
            }
        }
        let (lv, lw) = start.largest();
        let speed = (lv * lv + (p.offset * lw).powi(2)).sqrt().min(p.speed_bound);
        if age <= 0.0 {
            return Window { start, ..Window::NOW };
        }
        Window { age, inflight_speed: speed, inflight_turn: (lw * age).min(2.0), start }
    }

    /// [`SafetyLayer::window`] with ideal motors.
    fn window_ideal(&self, step: u64, age: f64) -> Window {
        if age <= 0.0 {
            return Window::NOW;
        }
        if self.known_from.is_none_or(|k| step < k) {
            return Window { age, inflight_speed: self.params.speed_bound, inflight_turn: 2.0, start: VelocityBox::STILL };
        }
        let live = self.sent.iter().filter(|s| s.until > step);
        let (speed, turn) = live.fold((0.0, 0.0), |(s, t): (f64, f64), c| (s.max(c.speed), t.max(c.turn)));
        Window { age, inflight_speed: speed, inflight_turn: (turn * age).min(2.0), start: VelocityBox::STILL }
    }

    /// Filters the law's command `nominal = (v, omega)` for `reading`, for a command that
    /// may start up to `when.age` s after the reading was sampled and stays in force its
    /// hold plus `when.extra` s.
    pub fn apply(&mut self, reading: &SensorReading, when: Horizon, nominal: (f64, f64)) -> Filtered {
        let Horizon { age, extra } = when;
        self.neighbours.clear();
        let blur = self.blur;
        let (v, w) = (self.params.speed_bound, self.params.obstacle_speed_bound);
        let seen = |offset: Vec2, radius: f64| {
            let speed_bound = if w < v && is_target_or_obstacle(reading, &blur, offset, radius) { w } else { v };
            Neighbour { offset, radius: radius + blur.position_error(offset.norm()), speed_bound }
        };
        self.neighbours.extend(reading.proximity_discs().iter().map(|d| seen(Vec2::from(d.offset), d.radius)));
        // With more discs in range than the reading holds, the nearest are given: nothing
        // unseen lies nearer than the farthest of them.
        let horizon = if reading.proximity_overflow != 0 {
            // (Each true clearance may be less than sensed by what the sensor may be off by.)
            let gap = |d: &crate::msg::world_to_agent::SensedDisc| {
                let r = Vec2::from(d.offset).norm();
                r - self.params.radius - d.radius - blur.position_error(r)
            };
            reading.proximity_discs().iter().map(gap).fold(0.0, f64::max)
        } else {
            self.params.range
        };
        // A sensor that may miss discs: the ones it saw lately and cannot have seen again,
        // and less room for the ones it never saw.
        let horizon = match self.memory.as_mut() {
            Some(memory) => {
                self.radii.clear();
                self.radii.extend(reading.proximity_discs().iter().map(|d| d.radius));
                memory.update(reading.time, horizon, &mut self.neighbours, &self.radii)
            }
            None => horizon,
        };
        let sight = Sight { heading: reading.heading, discs: &self.neighbours, horizon, window: self.window(reading, age) };
        let mut params = self.params;
        if extra > 0.0 {
            params.hold += extra;
        }
        filter::filter(&params, &sight, nominal, &mut self.planes)
    }

    /// Records the command `(v, omega)` answering the reading of step `step`, sent under
    /// `certificate`: in force at most until it expires.
    pub fn sent(&mut self, step: u64, certificate: Certificate, v: f64, omega: f64) {
        // Nothing was commanded before the run's first reading: an agent that answers it
        // is no successor (the robots await their first command standing still).
        self.known_from.get_or_insert(if step == 0 { 0 } else { step + self.longest });
        // Every command that may still be in force is kept, however old its reading (a
        // stale one's may be in force up to `longest` steps after it): only an expired one
        // goes, as no later reading can see it in force.
        self.sent.retain(|c| c.until > step);
        let speed = (v * v + (self.params.offset * omega).powi(2)).sqrt();
        self.sent.push_back(Sent { until: certificate.valid_until, speed, turn: omega.abs(), v, omega });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::sensor_point_change;
    use crate::msg::world_to_agent::SensedDisc;
    use proptest::prelude::*;

    fn params(hold: f64, speed_bound: f64) -> FilterParams {
        FilterParams::for_tests(hold, speed_bound)
    }

    fn turned(v: Vec2, angle: f64) -> Vec2 {
        let (s, c) = angle.sin_cos();
        Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y)
    }

    /// The layer keeps clear of what the proximity sensor reports, the target's disc
    /// among them; the target sensor (which may miss it: dropout, field of view) is not a
    /// second source of discs, so a target sensed but not in proximity range asks for
    /// nothing.
    #[test]
    fn the_target_is_a_proximity_disc_and_the_target_sensor_adds_no_disc() {
        let mut layer = SafetyLayer::new(params(0.01, 2.0), 100).with_sensing(SensingBounds { may_miss: true, ..Default::default() });
        // The target's disc (radius 1 m) 0.025 m beyond the safety distance, straight ahead.
        let mut near = SensorReading::empty(1, 100, 1.0, 0.0);
        near.target = [1.575, 0.0];
        near.target_visible = 1;
        let free = layer.apply(&near, Horizon::default(), (1.0, 0.0));
        assert_eq!(free.action, Action::Kept, "{free:?}");
        near.proximity[0] = SensedDisc { offset: [1.575, 0.0], radius: 1.0 };
        near.proximity_count = 1;
        near.target_visible = 0;
        let out = layer.apply(&near, Horizon::default(), (1.0, 0.0));
        // 0.025 m of room less V H = 0.02 m the disc may close: 0.5 m/s over the hold.
        assert_eq!(out.action, Action::Avoided);
        assert!((out.v - 0.5).abs() < 1e-6, "{out:?}");
    }

    /// A proximity disc is taken for the target or an obstacle (and planned against at
    /// their bound) only where the obstacle sensor (same radius) or the target sensor has
    /// it in the same reading, within both sensors' errors; never a disc the obstacle
    /// sensor missed, one of another radius, one farther off than the errors allow, nor
    /// one too small to tell from another body there.
    #[test]
    fn only_a_disc_the_obstacle_or_target_sensor_reports_there_is_slow() {
        let blur = SensingBounds { position: 0.02, ..Default::default() };
        let mut r = SensorReading::empty(1, 10, 0.1, 0.0);
        r.obstacles[0] = SensedDisc { offset: [3.0, 0.0], radius: 2.0 };
        r.obstacle_count = 1;
        r.target = [0.0, 4.0];
        r.target_visible = 1;
        let known = |r: &SensorReading, x: f64, y: f64, radius: f64| is_target_or_obstacle(r, &blur, Vec2::new(x, y), radius);
        assert!(known(&r, 3.03, 0.0, 2.0), "within 2 x 0.02 of the obstacle");
        assert!(!known(&r, 3.05, 0.0, 2.0), "farther than both errors");
        assert!(!known(&r, 3.0, 0.0, 0.5), "another radius: a robot");
        assert!(known(&r, 0.0, 4.03, 1.0), "the target");
        assert!(!known(&r, 0.0, 4.03, 0.07), "too small to tell from another disc within 2 x 0.04 of it");
        r.target_visible = 0;
        r.obstacle_count = 0;
        assert!(!known(&r, 3.0, 0.0, 2.0) && !known(&r, 0.0, 4.0, 1.0), "the sensors missed them: unknown, at V");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// Sensors within their declared bounds, at their worst: every sensed vector off
        /// by up to the bound in any direction, the compass off by up to its bound (which
        /// turns the whole reading). Discs moving anywhere within V. Unless the filter
        /// brakes, every true clearance stays above the safety distance over the hold.
        #[test]
        fn the_filter_keeps_true_gaps_under_worst_case_bounded_noise(
            heading in -3.2f64..3.2,
            compass_error in -0.2f64..0.2,
            v in -3.0f64..3.0, omega in -20.0f64..20.0,
            hold_exp in -3.0f64..-1.3,
            bound in 0.2f64..3.0,
            blur in 0.0f64..0.05, per_range in 0.0f64..0.02,
            raw in proptest::collection::vec((-3.2f64..3.2, 0.0f64..0.6, 0.1f64..1.0, 0.9f64..1.0), 1..4),
        ) {
            let hold = 10f64.powf(hold_exp);
            let params = params(hold, bound);
            let bounds = SensingBounds { position: blur, position_per_range: per_range, heading: 0.2, may_miss: false, proximity_miss: 0.0 };
            let mut layer = SafetyLayer::new(params, 100).with_sensing(bounds);
            let mut reading = SensorReading::empty(1, 500, 50.0, heading + compass_error);
            let mut truth = Vec::new();
            for (k, &(b, gap, r, e)) in raw.iter().enumerate() {
                let n = Vec2::new(b.cos(), b.sin());
                let c = n * (params.radius + r + params.distance + gap);
                // The worst: the disc sensed farther than it is by (nearly) the bound, and
                // coming straight at the robot at V.
                let err = turned(n, compass_error) * e * (blur + per_range * c.norm());
                reading.proximity[k] = SensedDisc { offset: (turned(c, compass_error) + err).into(), radius: r };
                truth.push((c, r, -n * bound));
            }
            reading.proximity_count = raw.len() as u8;
            let out = layer.apply(&reading, Horizon::default(), (v, omega));
            if out.action != Action::Braked {
                for (c, r, w) in truth {
                    // Where the sensed discs say the robot starts with room: it keeps it.
                    let sensed_gap = (turned(c, compass_error)).norm() - params.radius - r - params.distance;
                    if sensed_gap - bounds.position_error(c.norm()) < 0.0 {
                        continue;
                    }
                    for i in 0..=200 {
                        let t = hold * i as f64 / 200.0;
                        let own = sensor_point_change(heading, out.v, out.omega, t, params.offset);
                        let clearance = (c + w * t - own).norm() - params.radius - r;
                        prop_assert!(clearance >= params.distance - 1e-9, "{out:?}: clearance {clearance} at t = {t}");
                    }
                }
            }
        }
    }

    /// A proximity sensor that misses a disc now and then (5%: K = 7). The layer brakes
    /// until it has 7 readings (something it never saw may be next to it); a disc seen
    /// and then missed is still kept clear of, grown by both speeds since; after 7
    /// readings without it, it is forgotten. Without the memory the command straight at
    /// the missed disc, 0.085 m off, would pass unchanged and, with the disc coming at V,
    /// end the hold inside the safety distance.
    #[test]
    fn a_disc_the_proximity_sensor_missed_is_still_kept_clear_of() {
        let params = params(0.01, 1.0);
        let blur = SensingBounds { proximity_miss: 0.05, ..Default::default() };
        let mut layer = SafetyLayer::new(params, 100).with_sensing(blur);
        let mut forgetful = SafetyLayer::new(params, 100);
        let reading = |k: u64, seen: bool| {
            let mut r = SensorReading::empty(1, 100 * k, 0.01 * k as f64, 0.0);
            if seen {
                r.proximity[0] = SensedDisc { offset: [0.5 + 0.3 + 0.085, 0.0], radius: 0.3 };
                r.proximity_count = 1;
            }
            r
        };
        for k in 0..6 {
            assert_eq!(layer.apply(&reading(k, true), Horizon::default(), (1.0, 0.0)).action, Action::Braked, "reading {k}");
        }
        assert_eq!(layer.apply(&reading(6, true), Horizon::default(), (1.0, 0.0)).action, Action::Kept);
        let missed = reading(7, false);
        assert_eq!(forgetful.apply(&missed, Horizon::default(), (1.0, 0.0)).action, Action::Kept, "what a layer without memory does");
        let out = layer.apply(&missed, Horizon::default(), (1.0, 0.0));
        assert_eq!(out.action, Action::Avoided);
        // The gap 0.085 m less the safety distance, the disc's growth since it was seen at
        // (1 + 1) m/s x 0.01 s and what it may close over the hold at 1 m/s: 0.005 m.
        assert!(out.v * 0.01 <= 0.085 - 0.05 - 0.02 - 0.01 + 1e-9 && out.v > 0.4, "{out:?}");
        for k in 8..13 {
            assert_ne!(layer.apply(&reading(k, false), Horizon::default(), (1.0, 0.0)).action, Action::Kept, "reading {k}: still remembered");
        }
        assert_eq!(layer.apply(&reading(13, false), Horizon::default(), (1.0, 0.0)).action, Action::Kept, "forgotten");
    }

    #[test]
    fn the_oldest_certifiable_age_is_where_an_unseen_disc_could_reach_a_standing_robot() {
        // (1 - 0.05) / 2 - 0.01 s: a disc at the range's edge covers the rest at 2 m/s.
        let p = params(0.01, 2.0);
        assert!((p.oldest_certifiable() - 0.465).abs() < 1e-12);
        assert_eq!(params(0.01, 200.0).oldest_certifiable(), 0.0, "never negative");
    }

    /// An agent that answered the run's first reading is nobody's successor: from then on
    /// only its own commands can be in force. One that started later assumes anything
    /// within V was in flight until its predecessor's commands must have expired.
    #[test]
    fn only_an_agent_that_started_after_the_first_reading_assumes_a_predecessor() {
        let p = params(0.01, 2.0);
        let at = |step: u64| SensorReading::empty(1, step, step as f64 * 1e-3, 0.0);
        let certificate = |step: u64| Certificate { start_by: step + 5, valid_until: step + 15 };
        let mut first = SafetyLayer::new(p, 100);
        first.sent(0, certificate(0), 0.0, 0.0);
        let mut later = SafetyLayer::new(p, 100);
        later.sent(500, certificate(500), 0.0, 0.0);
        assert_eq!(first.window(&at(10), 0.005).inflight_speed, 0.0, "its own stop only");
        assert_eq!(later.window(&at(510), 0.005).inflight_speed, 2.0, "anything within V");
        assert_eq!(later.window(&at(600), 0.005).inflight_speed, 0.0, "after the longest a command lasts");
    }

    /// A layer that has just started (a restarted agent, or the run's first reading)
    /// knows nothing of the disc's motion nor of what is in flight; it still meets a disc
    /// coming straight at it at the speed bound, with the worst command in flight, and
    /// keeps the safety distance. No tracker has to see the disc twice first.
    #[test]
    fn a_layer_started_next_to_a_moving_disc_keeps_the_gap() {
        let params = params(0.1, 1.25);
        for age in [0.0, 0.005, 0.01] {
            let mut layer = SafetyLayer::new(params, 100);
            // 0.2 m of clearance straight ahead to an obstacle of radius 0.3 m that comes at
            // V = 1.25 m/s, a hold's worth 0.125 m.
            let mut reading = SensorReading::empty(1, 500, 50.0, 0.0);
            let centre = params.radius + 0.3 + 0.2;
            reading.proximity[0] = SensedDisc { offset: [centre, 0.0], radius: 0.3 };
            reading.proximity_count = 1;
            let out = layer.apply(&reading, Horizon { age, extra: 0.0 }, (1.0, 0.0));
            assert_ne!(out.action, Action::Braked, "age {age}: {out:?}");
            // Until the command starts the robot may run at V straight at the disc (the
            // layer knows nothing of what its predecessor sent).
            let gap_at = |t: f64| {
                let own = if t <= age {
                    Vec2::new(params.speed_bound * t, 0.0)
                } else {
                    Vec2::new(params.speed_bound * age, 0.0) + sensor_point_change(0.0, out.v, out.omega, t - age, params.offset)
                };
                (Vec2::new(centre - params.speed_bound * t, 0.0) - own).norm() - params.radius - 0.3 - params.distance
            };
            let worst = (0..=1000).map(|i| gap_at((age + params.hold) * i as f64 / 1000.0)).fold(f64::INFINITY, f64::min);
            assert!(worst >= -1e-12, "age {age}: {out:?} leaves {worst}");
        }
    }
}

#[cfg(test)]
#[path = "motors_tests.rs"]
mod motors_tests;
