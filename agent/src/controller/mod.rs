//! One robot's controller: the observer (25) and the law (26) or (27), computed from a
//! [`SensorReading`] only: relative vectors, its own compass heading and its own commands.

use enclose_common::math::control::{encircling_speed, radial_drive, radial_input, sensor_velocity, tangential_input, TangentialInputs};
use enclose_common::math::geometry::{bearing, included_angle, inverse_input_map, orbit_obstacle_distance, tangent};
use enclose_common::math::observer::VelocityObserver;
use enclose_common::math::potential::PotentialValue;
use enclose_common::math::{BarrierBounds, Direction, PrecisionFunnel};
use enclose_common::msg::agent_to_world::{status, Command, Diagnostics};
use enclose_common::msg::world_to_agent::SensorReading;
mod certify;
mod odometry;
mod predict;
mod sampled;
mod track;

use certify::{AgePlanner, Plan};

use odometry::{Odometry, Reckoned};

use enclose_common::brief::{Gains, Law, RobotBrief, RobotParams};
use enclose_common::safety::{Action, Certificate, FilterParams, SafetyLayer};
use enclose_common::Vec2;

/// Largest magnitude of the saturated error used by the bounded fallback laws, in units
/// of the error (m or rad): the fallback speed is at most `k1` m/s radially and
/// `k2 rho` m/s tangentially.
const FALLBACK_SATURATION: f64 = 1.0;

/// Fraction of the distance to a barrier's boundary the sensor point may cover in one
/// step under the sampled-data guard (PAPER-NOTES section 4): the barrier terms grow
/// without bound near the boundary, and a held command could carry the robot across it
/// within one step. Far from the boundaries the guard never binds.
const GUARD_FRACTION: f64 = 0.5;

/// Clamps a speed `u` (m/s) so that one step of `dt` covers at most [`GUARD_FRACTION`]
/// of the room left in its direction: `room_up` for `u > 0`, `room_down` for `u < 0` (m).
fn guard(u: f64, room_up: f64, room_down: f64, dt: f64) -> f64 {
    let up = GUARD_FRACTION * room_up.max(0.0) / dt;
    let down = GUARD_FRACTION * room_down.max(0.0) / dt;
    u.clamp(-down, up)
}

/// The limits the world holds this robot's commands to (`World::limit`).
fn input_limits(brief: &RobotBrief) -> enclose_common::kinematics::InputLimits {
    enclose_common::kinematics::InputLimits {
        max_speed: brief.params.max_speed,
        max_turn_rate: brief.params.max_turn_rate,
        cap: brief.safety.enabled.then_some(brief.safety.speed_bound),
        offset: brief.sensor_offset,
    }
}

/// The command of one step and what the agent reports about it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub v: f64,
    pub omega: f64,
    /// The steps the command may start by and expires at.
    pub certificate: Certificate,
    /// Whether the robot is to brake as hard as its motors can (`Command::brake`): the
    /// safety layer certified no command.
    pub brake: bool,
    pub diagnostics: Diagnostics,
}

impl Output {
    /// The command robot `robot` sends answering the reading of step `step`, stamped
    /// `sent_ns` (wall ns; 0: not stamped).
    pub fn command(&self, robot: enclose_common::RobotId, step: u64, sent_ns: u64) -> Command {
        Command {
            version: enclose_common::msg::PROTOCOL_VERSION,
            robot: robot.get(),
            step,
            sent_ns,
            v: self.v,
            omega: self.omega,
            start_by: self.certificate.start_by,
            valid_until: self.certificate.valid_until,
            brake: self.brake as u32,
            reserved: 0,
            diagnostics: self.diagnostics,
        }
    }
}

/// Per-robot controller state.
#[derive(Debug, Clone)]
pub struct Controller {
    params: RobotParams,
    direction: Direction,
    offset: f64,
    gains: Gains,
    step: f64,
    funnel: PrecisionFunnel,
    observer: VelocityObserver,
    odometry: Odometry,
    funnel_reseeds: u64,
    /// The safety filter after the law (None: `[safety] enabled = false`).
    safety: Option<SafetyLayer>,
    /// How old each reading will be when its command starts.
    ages: AgePlanner,
    /// What the sampled-data law remembers from the last reading.
    memory: sampled::Memory,
    /// Kalman tracks of the target, the next neighbour and the obstacles, when the sensors
    /// are noisy (None: exact sensing): both laws plan from them.
    tracks: Option<track::Tracks>,
    /// How the sampled-data law paces itself for motors with acceleration limits.
    pace: Option<enclose_common::math::sampled::Pace>,
}

impl Controller {
    /// A fresh controller for the robot `brief` describes (a brief with no
    /// [`RobotBrief::problems`]).
    pub fn new(brief: &RobotBrief) -> Self {
        let g = brief.gains.clone();
        let dt = brief.step / brief.period_steps.max(1) as f64;
        let filter = FilterParams::of(brief);
        let ages = AgePlanner::new(dt, brief.period_steps.max(1), brief.safety.max_age, brief.clock).with_limit(filter.oldest_certifiable());
        Self {
            params: brief.params,
            direction: brief.direction,
            offset: brief.sensor_offset,
            funnel: brief.funnel,
            step: brief.step,
            observer: VelocityObserver::new(g.observer_gamma, g.observer_k, Vec2::zeros()),
            gains: g,
            odometry: Odometry::new(brief.motors, dt, input_limits(brief)),
            funnel_reseeds: 0,
            safety: brief.safety.enabled.then(|| SafetyLayer::new(filter, ages.longest()).with_sensing(brief.sensing)),
            ages,
            memory: sampled::Memory::default(),
            tracks: track::Tracks::new(brief.sensing, track::Gate::of(brief)),
            pace: sampled::pace(&brief.motors, brief.sensor_offset, brief.step),
        }
    }

    /// How often the precision funnel was re-seeded to hold the current error.
    pub fn funnel_reseeds(&self) -> u64 {
        self.funnel_reseeds
    }

    /// Computes the command answering `reading`, in effect from the time the world sent
    /// the reading (lockstep: the agent answers at once).
    pub fn step(&mut self, reading: &SensorReading) -> Output {
        self.step_at(reading, reading.sent_time)
    }

    /// Computes the command answering `reading`: the law (26)/(27) (or the sampled-data
    /// law), then the safety filter. `now` is the agent's own clock (simulated s) as it
    /// answers.
    ///
    /// The command takes effect at `now`, later by the link's delay, taken to be the same
    /// both ways (the reading's own is known: handed over at `sent_time`, sampled at
    /// `time`). The sampled-data law and the filter plan from the reading carried forward
    /// to that time ([`predict`]), its estimators run on the reading as sensed, the target
    /// velocity smoothed (see `sampled::Memory::smoothed`); the paper's law, for
    /// reproduction, answers the reading as it is. In lockstep on a perfect link the
    /// effect is at the reading's time: no prediction, and the result is bit for bit what
    /// it was. With noisy sensors both laws plan from the tracks, not the raw vectors.
    pub fn step_at(&mut self, reading: &SensorReading, now: f64) -> Output {
        let position = self.odometry.position_at(reading.time, self.offset);
        let effect = (now + (reading.sent_time - reading.time)).max(reading.time);
        let cleaned = self.tracks.as_mut().map(|t| t.clean(reading, position));
        let tracked = cleaned.as_ref().map_or(reading, |c| &c.0);
        let (nominal, mut d) = match self.gains.law {
            Law::Paper => self.law(tracked, position),
            Law::Sampled => {
                let est = self.estimate(tracked, position, effect > reading.time);
                let ahead = (effect > reading.time).then(|| self.ahead(tracked, position, effect, est.as_ref()));
                let sensed = ahead.as_ref().map_or(tracked, |(r, _)| r);
                self.sampled(sensed, est.as_ref())
            }
        };
        if let Some(nis) = cleaned.and_then(|c| c.1) {
            d.track_nis = nis;
            d.status |= status::TRACKED;
        }
        let plan = self.ages.plan(reading, now);
        let (v, omega) = self.protect(reading, &plan, nominal, &mut d);
        let brake = d.status & status::SAFETY_BRAKED != 0;
        let state = (reading.odometry[0], reading.odometry[1]);
        self.odometry.record(Reckoned { position, heading: reading.heading, time: reading.time, state }, effect, (v, omega), brake);
        Output { v, omega, certificate: plan.certificate, brake, diagnostics: d }
    }

    /// `reading` (the sensor point dead-reckoned at `position`) carried forward to `to`.
    fn ahead(&self, reading: &SensorReading, position: Vec2, to: f64, est: Option<&sampled::Estimates>) -> (SensorReading, Vec2) {
        let state = (reading.odometry[0], reading.odometry[1]);
        let (moved, turned) = self.odometry.motion(reading.time, reading.heading, state, to, self.offset);
        let lead = predict::Lead {
            lead: to - reading.time,
            moved,
            turned,
            target_velocity: est.map_or(Vec2::zeros(), |e| e.vhat),
            neighbour_rate: self.direction.sign() * est.map_or(0.0, |e| e.neighbour_rate),
        };
        (predict::reading_ahead(reading, &lead), position + moved)
    }

    /// The safety filter's verdict on the law's command for the reading as sensed (the
    /// filter accounts for its age itself, a stale one's included), recorded in the
    /// diagnostics; the command is remembered as in force until it expires. Only a
    /// reading too old for any certificate brakes without the filter.
    fn protect(&mut self, reading: &SensorReading, plan: &Plan, nominal: (f64, f64), d: &mut Diagnostics) -> (f64, f64) {
        let Some(layer) = self.safety.as_mut() else { return nominal };
        let f = if plan.uncertifiable {
            let change = enclose_common::math::geometry::input_map(reading.heading, self.offset, nominal.0, nominal.1).norm();
            enclose_common::safety::Filtered { v: 0.0, omega: 0.0, action: Action::Braked, change }
        } else {
            layer.apply(reading, enclose_common::safety::Horizon { age: plan.age, extra: plan.extra }, nominal)
        };
        d.status |= match f.action {
            Action::Kept => 0,
            Action::Limited => status::SAFETY_LIMITED,
            Action::Avoided => status::SAFETY_AVOIDED,
            Action::Searched => status::SAFETY_AVOIDED | status::SAFETY_SEARCHED,
            Action::Braked => status::SAFETY_BRAKED,
        };
        if plan.stale {
            d.status |= status::SAFETY_STALE;
        }
        if reading.proximity_overflow != 0 {
            d.status |= status::PROXIMITY_OVERFLOW;
        }
        d.safety_change = f.change;
        layer.sent(reading.step, plan.certificate, f.v, f.omega);
        (f.v, f.omega)
    }

    /// The paper law's command `(v, omega)` for `reading`, with the robot's dead-reckoned
    /// sensor point at `position`.
    fn law(&mut self, reading: &SensorReading, position: Vec2) -> ((f64, f64), Diagnostics) {
        let t = reading.time;
        let mut d = unmeasured();
        let Some(to_target) = reading.target_vector() else {
            // Without the target nothing of (25)-(27) is defined: stop and wait.
            return self.stop(d, status::TARGET_LOST);
        };
        let rel = -to_target;
        let rho = rel.norm();
        if rho.is_nan() || rho <= 1e-9 {
            // On top of the target (or a non-finite reading): no bearing exists. Stop.
            return self.stop(d, status::DISTANCE_OUTSIDE);
        }
        let phi = rel / rho;
        let phibar = tangent(&phi, self.direction);
        let target_estimate = position + to_target;
        let vhat = self.observer.advance(t, target_estimate);
        // Noisy sensors: the target track's velocity. The observer (25) differences
        // successive positions with the gain Gamma K = 4800 1/s, which turns millimetres of
        // noise into metres per second.
        let vhat = self.tracks.as_ref().and_then(|tracks| tracks.target_velocity()).unwrap_or(vhat);

        let (u1, drive) = self.radial(reading, &to_target, rho, &mut d);
        // Outwards the room is to rho_hi and to the obstacle; inwards to rho_lo.
        let room_out = (self.params.rho_max - rho).min(d.obstacle_margin);
        let u1_guarded = guard(u1, room_out, rho - self.params.rho_min, self.step);
        let (u1, drive) = if u1_guarded != u1 {
            d.status |= status::GUARDED;
            // The observer sees the drive that was applied.
            (u1_guarded, -u1_guarded / self.gains.k1)
        } else {
            (u1, drive)
        };
        let tangential =
            if self.params.leader { encircling_speed(self.gains.encircling_rate, rho) } else { self.tangential(reading, &to_target, rho, t, &mut d) };
        let velocity = sensor_velocity(&phi, &phibar, u1, tangential, &vhat);
        let command = inverse_input_map(reading.heading, self.offset, &velocity);
        self.observer.hold(t, target_estimate, phi, drive);
        if d.status & (status::DISTANCE_OUTSIDE | status::OBSTACLE_INSIDE | status::ANGLE_OUTSIDE_HARD) != 0 {
            d.status |= status::FALLBACK;
        }
        d.vhat = vhat.into();
        (command, d)
    }

    /// Stops the robot for this step, flagging `why` and forgetting the observer's sample.
    fn stop(&mut self, mut d: Diagnostics, why: u32) -> ((f64, f64), Diagnostics) {
        self.observer.forget_sample();
        d.status = why | status::FALLBACK;
        d.vhat = self.observer.estimate().into();
        ((0.0, 0.0), d)
    }

    /// `u_1i` (26)/(27) and the drive `g_i` it came from, or the bounded radial fallback
    /// when the sensed state leaves a barrier's domain.
    fn radial(&self, reading: &SensorReading, to_target: &Vec2, rho: f64, d: &mut Diagnostics) -> (f64, f64) {
        let p = &self.params;
        let e_rho = rho - p.desired_radius;
        d.e_rho = e_rho;
        let mut potential = Some(PotentialValue { delta: 0.0, d_distance: 0.0 });
        // Nearest obstacle: smallest margin rho* - r_c (PAPER-NOTES section 2).
        let nearest = reading
            .sensed_obstacles()
            .iter()
            .map(|o| {
                let rho_star = orbit_obstacle_distance(&(Vec2::from(o.offset) - to_target), rho);
                (rho_star, p.potential(o.radius))
            })
            .min_by(|a, b| (a.0 - a.1.safety).total_cmp(&(b.0 - b.1.safety)));
        if let Some((rho_star, pot)) = nearest {
            d.obstacle_margin = rho_star - pot.safety;
            potential = pot.evaluate(rho_star);
            if potential.is_none() {
                d.status |= status::OBSTACLE_INSIDE;
            }
        }
        match (p.distance_bounds().evaluate(e_rho), potential) {
            (Some(distance), Some(obstacle)) => {
                d.eta_rho = distance.eta;
                let g = radial_drive(&distance, &obstacle);
                (radial_input(self.gains.k1, g), g)
            }
            (distance, _) => {
                // Bounded recovery: back towards r_des, or inwards when the orbit cuts an obstacle.
                let error = match distance {
                    None => {
                        d.status |= status::DISTANCE_OUTSIDE;
                        e_rho.clamp(-FALLBACK_SATURATION, FALLBACK_SATURATION)
                    }
                    Some(v) => {
                        d.eta_rho = v.eta;
                        FALLBACK_SATURATION
                    }
                };
                (radial_input(self.gains.k1, error), error)
            }
        }
    }

    /// `u_2i` of (26), or the bounded tangential fallback.
    fn tangential(&mut self, reading: &SensorReading, to_target: &Vec2, rho: f64, t: f64, d: &mut Diagnostics) -> f64 {
        let Some(to_next) = reading.neighbour_vector() else {
            d.status |= status::NEIGHBOUR_LOST;
            return 0.0;
        };
        let alpha = included_angle(bearing(&-to_target), bearing(&(to_next - to_target)), self.direction);
        let e_alpha = alpha - self.params.desired_angle;
        d.e_alpha = e_alpha;
        let hard: BarrierBounds = self.params.angle_bounds();
        let k2 = self.gains.k2;
        let recovery = |d: &mut Diagnostics| {
            d.status |= status::ANGLE_OUTSIDE_HARD;
            -k2 * rho * e_alpha.clamp(-FALLBACK_SATURATION, FALLBACK_SATURATION)
        };
        if !self.funnel.bounds(t).contains(e_alpha) {
            d.status |= status::ANGLE_OUTSIDE_FUNNEL;
            match self.funnel.reseeded(t, e_alpha, hard) {
                Some(f) => {
                    self.funnel = f;
                    self.funnel_reseeds += 1;
                }
                None => return recovery(d),
            }
        }
        let bounds = self.funnel.bounds(t);
        // Only an error within rounding of a hard bound can miss the re-seeded funnel.
        let Some(angle) = bounds.evaluate(e_alpha) else { return recovery(d) };
        d.eta_alpha = angle.eta;
        let u2 = tangential_input(&TangentialInputs { k2: self.gains.k2, rho, bounds, bound_rates: self.funnel.rates(t), angle });
        // A positive u_2 opens the included angle (29): its room is up to Omega_hi.
        let guarded = guard(u2, rho * (bounds.upper - e_alpha), rho * (e_alpha + bounds.lower), self.step);
        if guarded != u2 {
            d.status |= status::GUARDED;
        }
        guarded
    }
}

/// Diagnostics before a law measured anything: errors unknown (NaN), no obstacle.
fn unmeasured() -> Diagnostics {
    Diagnostics { e_rho: f64::NAN, e_alpha: f64::NAN, eta_rho: f64::NAN, eta_alpha: f64::NAN, obstacle_margin: f64::INFINITY, ..Diagnostics::default() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_common::brief::SafetySpec;
    use enclose_common::math::{Direction, ExpFunnel, PrecisionFunnel};
    use enclose_common::msg::world_to_agent::SensedDisc;
    use enclose_common::RobotId;
    use std::f64::consts::PI;

    /// Robot `id`'s brief in the paper's Section IV (robot 5 leads), as the world sends it.
    fn paper(id: u32) -> RobotBrief {
        let id = RobotId::nth(id);
        let side = |initial| ExpFunnel { initial, limit: 0.005, rate: 0.6, start: 0.0 };
        let (min, max, des) = (PI / 6.0, 11.0 * PI / 24.0, 2.0 * PI / 5.0);
        RobotBrief {
            version: enclose_common::msg::PROTOCOL_VERSION,
            run: "test".into(),
            robots: 5,
            direction: Direction::Clockwise,
            step: 1e-4,
            period_steps: 1,
            clock: enclose_common::clock::Clock::Lockstep,
            sensor_offset: 0.2,
            params: RobotParams {
                id,
                leader: id == RobotId::nth(5),
                radius: 0.5,
                rho_min: 1.5,
                rho_max: 30.0,
                desired_radius: 5.0,
                angle_min: min,
                angle_max: max,
                desired_angle: des,
                obstacle_range: 15.0,
                max_speed: None,
                max_turn_rate: None,
            },
            funnel: PrecisionFunnel { lower: side(des - min), upper: side(max - des) },
            gains: Gains { law: Default::default(), k1: 5.0, k2: 1.0, encircling_rate: 0.5, observer_gamma: [60.0; 2], observer_k: [80.0; 2] },
            safety: SafetySpec::default(),
            sensing: Default::default(),
            motors: Default::default(),
        }
    }

    #[test]
    fn the_paper_brief_is_one_an_agent_accepts() {
        assert_eq!(paper(1).problems(RobotId::nth(1)), Vec::<String>::new());
        assert!(!paper(1).problems(RobotId::nth(2)).is_empty(), "another robot's brief");
        let mut b = paper(3);
        b.gains.k1 = f64::NAN;
        b.params.rho_max = 1.0;
        let p = b.problems(RobotId::nth(3));
        assert!(p.iter().any(|x| x.contains("k1")) && p.iter().any(|x| x.contains("(8)")), "{p:?}");
        // The obstacles' bound must be a speed no faster than every disc's.
        for w in [-1.0, 0.0, f64::NAN, 25.0] {
            let mut b = paper(1);
            b.safety.obstacle_speed_bound = Some(w);
            assert!(b.problems(RobotId::nth(1)).iter().any(|x| x.contains("obstacle_speed_bound")), "{w}");
        }
        let mut b = paper(1);
        b.safety.obstacle_speed_bound = Some(0.7);
        assert_eq!(b.problems(RobotId::nth(1)), Vec::<String>::new());
        // A proximity sensor that misses every disc (or NaN of them) is no sensor.
        for p in [1.0, 2.0, -0.1, f64::NAN] {
            let mut b = paper(1);
            b.sensing.proximity_miss = p;
            assert!(b.problems(RobotId::nth(1)).iter().any(|x| x.contains("proximity_miss")), "{p}");
        }
    }

    /// A reading of robot `id` placed at `rho` from the target at bearing `phi`, with its
    /// next neighbour at bearing `phi_next` on the same circle.
    fn reading(id: u32, rho: f64, phi: f64, phi_next: f64) -> SensorReading {
        let mut r = SensorReading::empty(id, 0, 0.0, 0.3);
        let me = rho * Vec2::new(phi.cos(), phi.sin());
        let next = rho * Vec2::new(phi_next.cos(), phi_next.sin());
        r.target = (-me).into();
        r.target_visible = 1;
        r.neighbour = (next - me).into();
        r.neighbour_visible = 1;
        r
    }

    #[test]
    fn nominal_follower_command_is_finite_and_flags_nothing() {
        let s = paper(1);
        let mut c = Controller::new(&s);
        // Clockwise: the next neighbour lies at a larger bearing.
        let out = c.step(&reading(1, 5.2, 0.2, 0.2 + 1.2));
        assert!(out.v.is_finite() && out.omega.is_finite());
        assert_eq!(out.diagnostics.status, 0);
        assert!((out.diagnostics.e_rho - 0.2).abs() < 1e-12);
        assert!((out.diagnostics.e_alpha - (1.2 - s.params.desired_angle)).abs() < 1e-12);
    }

    #[test]
    fn leader_moves_in_the_encircling_direction() {
        let s = paper(5);
        let mut c = Controller::new(&s);
        let r = reading(5, 5.0, 0.0, 1.0);
        let out = c.step(&r);
        // At bearing 0 and e_rho = 0 the sensor point must move along -y (clockwise).
        let pdot = enclose_common::math::geometry::input_map(r.heading, s.sensor_offset, out.v, out.omega);
        assert!(pdot.y < 0.0 && (pdot.y + 0.5 * 5.0).abs() < 1e-9, "{pdot:?}");
        assert!(out.diagnostics.e_alpha.is_nan());
    }

    #[test]
    fn violated_distance_uses_bounded_fallback_never_the_barrier() {
        let mut s = paper(1);
        // The law alone: the safety layer brakes a robot already inside the target's disc
        // (no command is certified there).
        s.safety.enabled = false;
        let mut c = Controller::new(&s);
        let out = c.step(&reading(1, 1.2, 0.2, 1.4)); // rho below rho_lo = 1.5
        assert_ne!(out.diagnostics.status & status::DISTANCE_OUTSIDE, 0);
        assert_ne!(out.diagnostics.status & status::FALLBACK, 0);
        assert!(out.diagnostics.eta_rho.is_nan());
        // Moves outwards, at a bounded speed.
        let pdot = enclose_common::math::geometry::input_map(0.3, s.sensor_offset, out.v, out.omega);
        let phi = Vec2::new(0.2f64.cos(), 0.2f64.sin());
        assert!(pdot.dot(&phi) > 0.0 && pdot.norm() < 2.0 * s.gains.k1 + 1e-9);
    }

    #[test]
    fn angle_outside_funnel_reseeds_and_outside_hard_bounds_falls_back() {
        let s = paper(1);
        let mut c = Controller::new(&s);
        let mut r = reading(1, 5.0, 0.2, 0.2 + 1.2);
        r.time = 50.0; // the funnel has closed to +-0.005 rad
        let out = c.step(&r);
        assert_ne!(out.diagnostics.status & status::ANGLE_OUTSIDE_FUNNEL, 0);
        assert_eq!(out.diagnostics.status & status::FALLBACK, 0);
        assert_eq!(c.funnel_reseeds(), 1);
        assert!(out.diagnostics.eta_alpha.is_finite());
        let mut r = reading(1, 5.0, 0.2, 0.2 + 0.3); // below alpha_lo = pi/6
        r.time = 50.1;
        let out = c.step(&r);
        assert_ne!(out.diagnostics.status & status::ANGLE_OUTSIDE_HARD, 0);
        assert_ne!(out.diagnostics.status & status::FALLBACK, 0);
        assert!(out.v.is_finite() && out.omega.is_finite());
    }

    #[test]
    fn obstacle_inside_its_safety_distance_falls_back_inwards() {
        let s = paper(5);
        let mut c = Controller::new(&s);
        let mut r = reading(5, 5.0, 0.0, 1.0);
        // Obstacle of radius 2 whose centre is 6.5 m from the target on the robot's ray:
        // rho* = 1.5 < r_c = 2.5.
        r.obstacles[0] = SensedDisc { offset: [1.5, 0.0], radius: 2.0 };
        r.obstacle_count = 1;
        let out = c.step(&r);
        assert_ne!(out.diagnostics.status & status::OBSTACLE_INSIDE, 0);
        assert!((out.diagnostics.obstacle_margin + 1.0).abs() < 1e-12);
        let pdot = enclose_common::math::geometry::input_map(r.heading, s.sensor_offset, out.v, out.omega);
        assert!(pdot.x < 0.0, "moves towards the target: {pdot:?}");
    }

    #[test]
    fn sampled_data_guard_keeps_one_step_inside_the_domain() {
        let s = paper(5);
        let mut c = Controller::new(&s);
        let mut r = reading(5, 5.0, 0.0, 1.0);
        // rho* - r_c = 1e-4 m: the potential's term is ~1e12, the nominal u_1 ~ -5e12 m/s.
        r.obstacles[0] = SensedDisc { offset: [2.5 + 1e-4, 0.0], radius: 2.0 };
        r.obstacle_count = 1;
        let out = c.step(&r);
        assert_ne!(out.diagnostics.status & status::GUARDED, 0);
        let pdot = enclose_common::math::geometry::input_map(r.heading, s.sensor_offset, out.v, out.omega);
        // Inwards by at most half the room to rho_lo = 1.5 m in one step (plus the tangential part).
        let inward = -pdot.x * s.step;
        assert!(inward > 0.0 && inward <= 0.5 * (5.0 - 1.5) + 1e-9, "{inward}");
        assert!(out.diagnostics.vhat[0].abs() < 1e3, "the observer saw the guarded drive");
    }

    #[test]
    fn guard_never_binds_in_the_nominal_case() {
        assert_eq!(guard(2.5, 1.0, 1.0, 1e-4), 2.5);
        assert_eq!(guard(-2.5, 1.0, 1.0, 1e-4), -2.5);
        assert_eq!(guard(1e9, 1.0, 1.0, 1e-4), 5000.0);
        assert_eq!(guard(-1e9, 1.0, 0.2, 1e-4), -1000.0);
        assert_eq!(guard(3.0, -1.0, 1.0, 1e-4), 0.0);
    }

    #[test]
    fn no_nan_command_on_top_of_the_target_or_from_a_nan_reading() {
        let s = paper(1);
        for target in [[0.0, 0.0], [f64::NAN, 1.0]] {
            let mut c = Controller::new(&s);
            let mut r = reading(1, 5.0, 0.2, 1.4);
            r.target = target;
            let out = c.step(&r);
            assert_eq!((out.v, out.omega), (0.0, 0.0));
            assert_ne!(out.diagnostics.status & status::DISTANCE_OUTSIDE, 0);
        }
    }

    #[test]
    fn the_safety_filter_acts_on_a_disc_in_the_way_and_only_when_enabled() {
        let mut s = paper(5);
        s.step = 0.01;
        // Other discs move at most 3 m/s: 0.03 m in a step; the leader's own 2.5 m/s is
        // within that bound.
        s.safety.speed_bound = 3.0;
        let r = reading(5, 5.0, 0.0, 1.0);
        let free = Controller::new(&s).step(&r);
        assert_eq!(free.diagnostics.status & status::SAFETY_CHANGED, 0);
        // A robot's disc just ahead of the leader's sensor point, in its direction of motion.
        let pdot = enclose_common::math::geometry::input_map(r.heading, s.sensor_offset, free.v, free.omega);
        let gap = 0.04;
        let ahead = pdot / pdot.norm() * (1.0 + s.safety.distance + gap);
        let mut blocked = r;
        blocked.proximity[0] = SensedDisc { offset: ahead.into(), radius: 0.5 };
        blocked.proximity_count = 1;
        let out = Controller::new(&s).step(&blocked);
        assert_ne!(out.diagnostics.status & status::SAFETY_AVOIDED, 0, "{out:?}");
        let moved = enclose_common::math::geometry::input_map(r.heading, s.sensor_offset, out.v, out.omega);
        let reach = s.safety.speed_bound * s.step;
        let advance = moved.dot(&(ahead / ahead.norm())) * s.step;
        assert!(advance <= gap - reach + 1e-12, "at most the gap less the disc's reach: {moved:?}");
        assert!(advance > 0.0, "still moving on: {moved:?}");
        assert!(out.diagnostics.safety_change > 0.0);
        s.safety.enabled = false;
        let unfiltered = Controller::new(&s).step(&blocked);
        assert_eq!((unfiltered.v, unfiltered.omega), (free.v, free.omega));
    }

    /// A reading older than `max_age` is filtered at its own age, not braked on: braking
    /// would leave the robot in the way of whatever does not give way. Only a reading too
    /// old for any certificate brakes, unfiltered. Both are flagged stale.
    #[test]
    fn a_stale_reading_is_filtered_at_its_age_and_only_a_hopeless_one_brakes() {
        let mut s = paper(5);
        s.step = 0.01;
        s.safety.speed_bound = 3.0;
        s.safety.max_age = 0.015;
        let mut r = reading(5, 5.0, 0.0, 1.0);
        let free = Controller::new(&s).step(&r);
        let pdot = enclose_common::math::geometry::input_map(r.heading, s.sensor_offset, free.v, free.omega);
        // A disc 0.2 m beyond the safety distance, ahead: read fresh, the leader's command
        // keeps clear of it unchanged.
        let gap = 0.2;
        let ahead = pdot / pdot.norm() * (1.0 + s.safety.distance + gap);
        r.proximity[0] = SensedDisc { offset: ahead.into(), radius: 0.5 };
        r.proximity_count = 1;
        let mut c = Controller::new(&s);
        let fresh = c.step(&r);
        assert_eq!(fresh.diagnostics.status & status::SAFETY_CHANGED, 0, "{fresh:?}");
        // The next reading handed over 10 ms after it was sensed: with the bound on the
        // way back (11.25 ms, from two readings) 30 ms old, beyond 15 ms. The disc may come
        // 0.12 m closer by the command's expiry: the filter slows the robot down, it does
        // not brake.
        r.step += s.period_steps.max(1);
        r.time += s.step;
        r.sent_time = r.time + 0.01;
        let out = c.step(&r);
        assert_ne!(out.diagnostics.status & status::SAFETY_STALE, 0, "{out:?}");
        assert_ne!(out.diagnostics.status & status::SAFETY_AVOIDED, 0, "{out:?}");
        assert_eq!(out.diagnostics.status & status::SAFETY_BRAKED, 0, "{out:?}");
        assert_eq!(out.certificate.start_by - r.step, 3, "{out:?}");
        let moved = enclose_common::math::geometry::input_map(r.heading, s.sensor_offset, out.v, out.omega);
        assert!(moved.norm() > 0.0, "{out:?}");
        // Certified over its whole window (the (0, A + H) corner of (B)): started at once
        // and run to its expiry, its advance and the disc's reach at 3 m/s keep the gap.
        let dt = s.step / s.period_steps.max(1) as f64;
        let window = (out.certificate.valid_until - r.step) as f64 * dt;
        assert!(window > 0.02, "{out:?}");
        let advance = moved.dot(&(ahead / ahead.norm())) * window;
        assert!(advance + s.safety.speed_bound * window <= s.safety.rate * gap + 1e-9, "{out:?}");
        // 0.2 s on the way out: beyond (1 - 0.05) / 3 - 0.01 = 0.307 s with the way back.
        r.sent_time = r.time + 0.2;
        let hopeless = Controller::new(&s).step(&r);
        assert_eq!((hopeless.v, hopeless.omega), (0.0, 0.0));
        assert_ne!(hopeless.diagnostics.status & status::SAFETY_STALE, 0);
        assert_ne!(hopeless.diagnostics.status & status::SAFETY_BRAKED, 0);
    }

    #[test]
    fn lost_target_stops() {
        let s = paper(2);
        let mut c = Controller::new(&s);
        let mut r = reading(2, 5.0, 0.0, 1.0);
        r.target_visible = 0;
        let out = c.step(&r);
        assert_eq!((out.v, out.omega), (0.0, 0.0));
        assert_ne!(out.diagnostics.status & status::TARGET_LOST, 0);
    }
}
