//! Ground truth: robots, target and obstacles, advanced by the exact update of (1).

use crate::fingerprint::Fingerprint;
use crate::motors::Drives;
use crate::noise::{Noise, NoiseState};
use enclose_common::kinematics::{unicycle_step, InputLimits, Pose};
use enclose_common::math::geometry::sensor_point;
use enclose_common::msg::agent_to_world::{status, Command, Diagnostics};
use enclose_common::msg::world_to_agent::{SensedDisc, SensorReading};
use enclose_common::msg::{MAX_PROXIMITY_DISCS, MAX_SENSED_OBSTACLES, PROTOCOL_VERSION};
use enclose_common::spatial::SweepIndex;
use enclose_common::{ByRobot, RobotId, Vec2};
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::{Frame, FrameHeader, ObstacleTruth, RobotTruth};
use serde::{Deserialize, Serialize};

/// Fastest a sensor point may be commanded to move (m/s) before the run counts as gone
/// numerically wild: far beyond any robot, short of an overflow.
pub const WILD_SPEED: f64 = 1e9;

/// [`RobotTruth::fallback`] of a robot the world stopped for want of a valid command.
pub const FALLBACK_STOP: u32 = enclose_truth::world_to_monitor::FALLBACK_STOP;
/// ... and of one it kept on its last inputs (`--fallback hold`): moving on a command no
/// certificate covers any more.
pub const FALLBACK_HOLD: u32 = enclose_truth::world_to_monitor::FALLBACK_HOLD;

/// Farthest a robot may be from the origin (m) before the run counts as gone wild
/// (validation keeps every start within 1e6 m).
pub const WILD_POSITION: f64 = 1e9;

/// What the world applies to one robot over a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Applied {
    /// The agent's command for this step.
    Command(Command),
    /// The safe fallback: stop (`v = omega = 0`), for want of a valid command.
    Stop,
    /// The alternative fallback: keep the robot's last valid inputs `(v, omega)`.
    Hold { v: f64, omega: f64 },
    /// Real time, before the robot's first command took effect: it stands still
    /// (`v = omega = 0`), which is no fallback.
    Awaiting,
}

impl Applied {
    /// The inputs applied over the step (none for a command that asks to brake).
    pub fn inputs(&self) -> (f64, f64) {
        match *self {
            Applied::Command(c) if c.brake != 0 => (0.0, 0.0),
            Applied::Command(c) => (c.v, c.omega),
            Applied::Stop | Applied::Awaiting => (0.0, 0.0),
            Applied::Hold { v, omega } => (v, omega),
        }
    }
}

/// The simulated world.
#[derive(Debug, Clone)]
pub struct World {
    scenario: Scenario,
    poses: Vec<Pose>,
    step: u64,
    fingerprint: Fingerprint,
    hash_buffer: Vec<u8>,
    senses: Senses,
    /// The imperfect sensors of `[sensing]` (None: exact sensing).
    noise: Option<Noise>,
    /// The motors of `[actuation]` (None: ideal, the command is the motion).
    drives: Option<Drives>,
    /// Each robot's velocity `(v, omega)` over the last step: its motors' state.
    velocities: Vec<(f64, f64)>,
}

/// What sensing needs besides the poses, rebuilt from them each step.
#[derive(Debug, Clone, Default)]
struct Senses {
    /// Sensor points (disc centres) of the robots and their radii.
    points: Vec<Vec2>,
    radii: Vec<f64>,
    r_max: f64,
    index: SweepIndex,
    /// The target's and the obstacles' positions at the current step.
    target: Vec2,
    obstacles: Vec<Vec2>,
    /// Discs found in proximity range of one robot: (clearance, tie-break, offset, radius).
    found: Vec<(f64, usize, Vec2, f64)>,
}

/// The part of a [`World`] that changes as it runs: what a snapshot saves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldState {
    pub step: u64,
    pub poses: Vec<Pose>,
    pub fingerprint: Fingerprint,
    /// The sensors' slowly varying biases (None with exact sensing). Always written: the
    /// snapshot is bincode, which has no optional fields.
    pub sensing: Option<NoiseState>,
    /// Each robot's velocity `(v, omega)` over the last step (the motors' state, and what
    /// the odometry reports).
    pub velocities: Vec<(f64, f64)>,
}

impl World {
    /// The world at step 0 of a validated scenario.
    pub fn new(scenario: Scenario) -> Self {
        let poses = RobotId::all(scenario.robot_count()).map(|id| scenario.initial_pose(id)).collect();
        Self::from_parts(scenario, poses, 0, Fingerprint::default(), true)
    }

    fn from_parts(scenario: Scenario, poses: Vec<Pose>, step: u64, fingerprint: Fingerprint, fresh: bool) -> Self {
        let radii: Vec<f64> = scenario.robots.iter().map(|r| r.radius).collect();
        let r_max = radii.iter().cloned().fold(0.0, f64::max);
        let senses = Senses { radii, r_max, ..Senses::default() };
        let noise = Noise::new(&scenario.sensing, poses.len());
        let drives = Drives::new(&scenario.actuation, poses.len());
        let velocities = vec![(0.0, 0.0); poses.len()];
        let mut world = Self { scenario, poses, step, fingerprint, hash_buffer: Vec::new(), senses, noise, drives, velocities };
        if fresh {
            world.hash_state();
        }
        world
    }

    /// The world of `scenario` in a saved state, or why the state cannot belong to it.
    pub fn restore(scenario: Scenario, state: WorldState) -> Result<Self, String> {
        if state.poses.len() != scenario.robot_count() {
            return Err(format!("it holds {} robots, the scenario has {}", state.poses.len(), scenario.robot_count()));
        }
        if state.step > scenario.step_count() {
            return Err(format!("its step {} lies beyond the scenario's last step {}", state.step, scenario.step_count()));
        }
        if let Some((id, _)) = state.poses.by_robot().find(|(_, p)| ![p.x, p.y, p.theta].iter().all(|x| x.is_finite())) {
            return Err(format!("robot {id}'s pose is not finite"));
        }
        state.fingerprint.check()?;
        if state.velocities.len() != state.poses.len() || state.velocities.iter().any(|(v, w)| !(v.is_finite() && w.is_finite())) {
            return Err(format!("its {} robot velocities do not fit its {} robots or are not finite", state.velocities.len(), state.poses.len()));
        }
        let velocities = state.velocities;
        let mut world = Self::from_parts(scenario, state.poses, state.step, state.fingerprint, false);
        world.velocities = velocities;
        match (world.noise.as_mut(), state.sensing) {
            (Some(noise), Some(saved)) => noise.restore(saved)?,
            (None, Some(_)) => return Err("it holds a sensor state, the scenario senses exactly".into()),
            // A snapshot of before the first reading: the biases start afresh.
            (_, None) => {}
        }
        Ok(world)
    }

    /// The state a snapshot saves (the scenario is saved beside it).
    pub fn state(&self) -> WorldState {
        WorldState {
            step: self.step,
            poses: self.poses.clone(),
            fingerprint: self.fingerprint.clone(),
            sensing: self.noise.as_ref().map(|n| n.state().clone()),
            velocities: self.velocities.clone(),
        }
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Current step `k`.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// `t_k = k dt` (s), computed from the step index so no rounding accumulates.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.scenario.step
    }

    /// Whether the scenario's duration has been simulated.
    pub fn finished(&self) -> bool {
        self.step >= self.scenario.step_count()
    }

    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Every robot's sensor reading at the current step into `out` (one per robot,
    /// reused from step to step).
    pub fn sense_all(&mut self, out: &mut Vec<SensorReading>) {
        let n = self.poses.len();
        self.locate();
        out.resize(n, SensorReading::empty(0, 0, 0.0, 0.0));
        let mut found = std::mem::take(&mut self.senses.found);
        if let Some(noise) = self.noise.as_mut() {
            noise.advance(self.step as f64 * self.scenario.step, self.step);
        }
        for (id, r) in out.by_robot_mut() {
            self.sense_into(id, r, &mut found);
        }
        self.senses.found = found;
    }

    /// Robot `id`'s sensor reading at the current step (see [`World::sense_all`]).
    pub fn sense(&mut self, id: RobotId) -> SensorReading {
        self.locate();
        let mut r = SensorReading::empty(0, 0, 0.0, 0.0);
        let mut found = Vec::new();
        self.sense_into(id, &mut r, &mut found);
        r
    }

    /// Where everything is at this step (the robots' sensor points and their index, the
    /// target, the obstacles), for this step's sensing.
    fn locate(&mut self) {
        let (d, t) = (self.scenario.sensor_offset, self.time());
        let senses = &mut self.senses;
        senses.target = self.scenario.target.motion.position(t);
        senses.obstacles.clear();
        senses.obstacles.extend(self.scenario.obstacles.iter().map(|o| o.motion.position(t)));
        senses.points.clear();
        senses.points.extend(self.poses.iter().map(|p| sensor_point(&p.position(), p.theta, d)));
        senses.index.update(&senses.points);
    }

    /// Robot `id`'s reading: compass heading and relative vectors to what lies within its
    /// sensors' ranges, nothing else (no identities, no velocities).
    fn sense_into(&self, id: RobotId, r: &mut SensorReading, found: &mut Vec<(f64, usize, Vec2, f64)>) {
        let s = &self.scenario;
        let t = self.time();
        let me = *self.senses.points.of(id);
        let range = s.robot_params(id).rho_max;
        r.reset(id.get(), self.step, t, self.poses.of(id).theta);
        let (v, omega) = *self.velocities.of(id);
        let k = self.drives.as_ref().map_or(1.0, |d| d.scale(id));
        r.odometry = [v / k, omega / k];
        let to_target = self.senses.target - me;
        if to_target.norm() <= range {
            r.target = to_target.into();
            r.target_visible = 1;
        }
        let to_next = self.senses.points.of(s.next_neighbour(id)) - me;
        if to_next.norm() <= range {
            r.neighbour = to_next.into();
            r.neighbour_visible = 1;
        }
        let mut count = 0;
        for (o, at) in s.obstacles.iter().zip(&self.senses.obstacles) {
            let offset = at - me;
            if offset.norm() <= range && count < MAX_SENSED_OBSTACLES {
                r.obstacles[count] = SensedDisc { offset: offset.into(), radius: o.radius };
                count += 1;
            }
        }
        r.obstacle_count = count as u8;
        self.sense_proximity(id, r, found);
        if let Some(noise) = &self.noise {
            noise.apply(id, self.poses.of(id).theta, r);
        }
    }

    /// The proximity sensor of robot `id`: every robot, obstacle and target disc whose
    /// clearance to its disc is within `safety.proximity_range`, nearest surface first
    /// (ties in a fixed order, so runs stay deterministic). It sees all round and misses
    /// nothing, unlike the target sensor: the safety filter relies on it alone.
    fn sense_proximity(&self, id: RobotId, r: &mut SensorReading, found: &mut Vec<(f64, usize, Vec2, f64)>) {
        let s = &self.scenario;
        let (me, mine) = (*self.senses.points.of(id), *self.senses.radii.of(id));
        let range = s.safety.proximity_range;
        found.clear();
        let n = self.poses.len();
        self.senses.index.for_each_near(me.x, mine + range + self.senses.r_max, Some(id.index()), |j| {
            let offset = self.senses.points[j] - me;
            let clearance = offset.norm() - mine - self.senses.radii[j];
            if clearance <= range {
                found.push((clearance, j, offset, self.senses.radii[j]));
            }
        });
        for (k, (o, at)) in s.obstacles.iter().zip(&self.senses.obstacles).enumerate() {
            let offset = at - me;
            let clearance = offset.norm() - mine - o.radius;
            if clearance <= range {
                found.push((clearance, n + k, offset, o.radius));
            }
        }
        let to_target = self.senses.target - me;
        let clearance = to_target.norm() - mine - s.target.radius;
        if clearance <= range {
            found.push((clearance, n + s.obstacles.len(), to_target, s.target.radius));
        }
        found.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let count = found.len().min(MAX_PROXIMITY_DISCS);
        for (slot, f) in r.proximity.iter_mut().zip(found.iter()) {
            *slot = SensedDisc { offset: f.2.into(), radius: f.3 };
        }
        r.proximity_count = count as u8;
        r.proximity_overflow = (found.len() > MAX_PROXIMITY_DISCS) as u8;
    }

    /// Why the inputs `applied` over this step are numerically wild, if they are: a robot's
    /// sensor point asked to move faster than [`WILD_SPEED`].
    pub fn wild_inputs(&self, applied: &[Applied]) -> Option<String> {
        let d = self.scenario.sensor_offset;
        applied.by_robot().find_map(|(id, a)| {
            let (v, omega) = a.inputs();
            let speed = (v * v + (d * omega).powi(2)).sqrt();
            (!(speed <= WILD_SPEED)).then(|| {
                format!(
                    "robot {id} at step {} (t = {} s): commanded sensor-point speed {speed:e} m/s (v = {v:e} m/s, omega = {omega:e} rad/s) beyond {WILD_SPEED:e} m/s",
                    self.step,
                    self.time()
                )
            })
        })
    }

    /// Why the state is numerically wild, if it is: a robot beyond [`WILD_POSITION`] of the
    /// origin (or not finite).
    pub fn wild_state(&self) -> Option<String> {
        self.poses.by_robot().find_map(|(id, p)| {
            let far = !(p.x.abs() <= WILD_POSITION && p.y.abs() <= WILD_POSITION && p.theta.is_finite());
            far.then(|| {
                format!(
                    "robot {id} at step {} (t = {} s): pose ({:e} m, {:e} m, {:e} rad) beyond {WILD_POSITION:e} m of the origin or not finite",
                    self.step,
                    self.time(),
                    p.x,
                    p.y,
                    p.theta
                )
            })
        })
    }

    /// Robot `id`'s command within its input limits (`max_speed`, `max_turn_rate`):
    /// each input clamped, as the motor drivers do; and, with the safety layer on, its
    /// sensor point's speed `sqrt(v^2 + d^2 omega^2)` within `[safety] speed_bound`
    /// (both inputs scaled), which every other robot's filter relies on. Unchanged, bit
    /// for bit, within them.
    pub fn saturate(&self, id: RobotId, mut c: Command) -> Command {
        (c.v, c.omega) = self.limit(id, (c.v, c.omega));
        c
    }

    /// Inputs `(v, omega)` within robot `id`'s limits, as [`World::saturate`] says.
    fn limit(&self, id: RobotId, inputs: (f64, f64)) -> (f64, f64) {
        let r = self.scenario.robots.of(id);
        let safety = &self.scenario.safety;
        let limits = InputLimits {
            max_speed: r.max_speed,
            max_turn_rate: r.max_turn_rate,
            cap: safety.enabled.then_some(safety.speed_bound),
            offset: self.scenario.sensor_offset,
        };
        limits.apply(inputs)
    }

    /// Robot `id`'s true velocity over this step under `applied`: the inputs themselves
    /// with ideal motors; else its motors' response to them as its wheels turn them
    /// (scaled, then within its limits), from its velocity over the last step; a stop for
    /// want of a valid command, and a command that asks to brake (`Command::brake`), is
    /// the drivers' hard brake (at the acceleration limits, without the lag), which the
    /// agents' safety filters plan for.
    fn actual(&self, id: RobotId, applied: &Applied) -> (f64, f64) {
        let (v, omega) = applied.inputs();
        let hard = match applied {
            Applied::Stop => true,
            Applied::Command(c) => c.brake != 0,
            _ => false,
        };
        match &self.drives {
            None => (v, omega),
            Some(d) if hard => d.brake(*self.velocities.of(id), self.scenario.step),
            Some(d) => {
                let k = d.scale(id);
                d.respond(*self.velocities.of(id), self.limit(id, (k * v, k * omega)), self.scenario.step)
            }
        }
    }

    /// The ground-truth frame of the current step with the inputs applied over it.
    pub fn frame(&self, applied: &[Applied]) -> Frame {
        let mut f = Frame { header: FrameHeader::default(), robots: Vec::new() };
        self.frame_into(applied, &mut f);
        f
    }

    /// [`World::frame`] into an existing frame, reusing its allocation.
    pub fn frame_into(&self, applied: &[Applied], out: &mut Frame) {
        let s = &self.scenario;
        let t = self.time();
        let mut obstacles = [ObstacleTruth::default(); MAX_SENSED_OBSTACLES];
        for (slot, o) in obstacles.iter_mut().zip(&s.obstacles) {
            *slot = ObstacleTruth { position: o.motion.position(t).into(), radius: o.radius };
        }
        out.header = FrameHeader {
            version: PROTOCOL_VERSION,
            robot_count: self.poses.len() as u32,
            step: self.step,
            time: t,
            target: s.target.motion.position(t).into(),
            obstacle_count: s.obstacles.len() as u32,
            incarnation: 0,
            obstacles,
        };
        out.robots.clear();
        out.robots.extend(self.poses.by_robot().zip(applied).map(|((id, p), a)| {
            let (v, omega) = self.actual(id, a);
            // Without a command of its own in force no agent estimated anything.
            let none = Diagnostics { status: status::NO_COMMAND, ..Diagnostics::default() };
            let (fallback, diagnostics) = match a {
                Applied::Command(c) => (0, c.diagnostics),
                Applied::Awaiting => (0, none),
                Applied::Stop => (FALLBACK_STOP, none),
                Applied::Hold { .. } => (FALLBACK_HOLD, none),
            };
            RobotTruth { pose: [p.x, p.y, p.theta], v, omega, fallback, reserved: 0, diagnostics }
        }));
    }

    /// Integrates (1) over one step with each robot's true velocity held, exactly (the
    /// applied inputs with ideal motors).
    pub fn advance(&mut self, applied: &[Applied]) {
        let dt = self.scenario.step;
        for (id, a) in applied.by_robot().take(self.poses.len()) {
            let (v, omega) = self.actual(id, a);
            *self.velocities.of_mut(id) = (v, omega);
            let pose = self.poses.of_mut(id);
            *pose = unicycle_step(pose, v, omega, dt);
        }
        self.step += 1;
        self.hash_state();
    }

    /// Folds the current ground truth (step, robot poses) into the fingerprint: the step
    /// index then x, y, theta of every robot, little-endian.
    fn hash_state(&mut self) {
        let mut bytes = std::mem::take(&mut self.hash_buffer);
        bytes.clear();
        bytes.extend_from_slice(&self.step.to_le_bytes());
        for p in &self.poses {
            for x in [p.x, p.y, p.theta] {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
        }
        self.fingerprint.add_step(&bytes);
        self.hash_buffer = bytes;
    }

    /// Hash of the full ground-truth trajectory so far (hex; see [`Fingerprint`]).
    pub fn fingerprint(&self) -> String {
        self.fingerprint.hex()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_truth::scenario::paper_section4;

    #[test]
    fn readings_hold_relative_vectors_within_range_only() {
        let s = paper_section4();
        let mut w = World::new(s.clone());
        let target = s.target.motion.position(0.0);
        for id in RobotId::all(5) {
            let r = w.sense(id);
            let me = s.initial_sensor_point(id);
            assert_eq!(r.robot_id(), Some(id));
            assert_eq!(r.heading, s.initial_pose(id).theta);
            assert!((Vec2::from(r.target) - (target - me)).norm() < 1e-12);
            let next = s.initial_sensor_point(s.next_neighbour(id));
            assert!((Vec2::from(r.neighbour) - (next - me)).norm() < 1e-12);
            // Exactly the obstacles whose centres lie within the 30 m range, as offsets.
            let seen: Vec<Vec2> = r.sensed_obstacles().iter().map(|o| Vec2::from(o.offset)).collect();
            let want: Vec<Vec2> = s.obstacles.iter().map(|o| o.motion.position(0.0) - me).filter(|v| v.norm() <= 30.0).collect();
            assert_eq!(seen.len(), want.len(), "robot {id}");
            for (a, b) in seen.iter().zip(&want) {
                assert!((a - b).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn the_proximity_sensor_reports_every_disc_within_range_nearest_first() {
        let mut s = enclose_truth::scenario::ring_scenario(40);
        s.safety.proximity_range = 2.0;
        // An obstacle 0.7 m beyond robot 3's disc.
        let p3 = s.initial_sensor_point(RobotId::nth(3));
        s.obstacles[1].motion = enclose_truth::motion::Motion::Static { position: (p3 + Vec2::new(0.0, 1.0 + 0.7 + 0.5)).into() };
        let mut w = World::new(s.clone());
        let mut all = Vec::new();
        w.sense_all(&mut all);
        let points: Vec<Vec2> = RobotId::all(40).map(|id| s.initial_sensor_point(id)).collect();
        for id in RobotId::all(40) {
            let r = all.of(id);
            assert_eq!(r, &w.sense(id), "one robot's reading as in the batch");
            let me = *points.of(id);
            let mut want: Vec<(f64, Vec2, f64)> = (0..40)
                .filter(|&j| j != id.index())
                .map(|j| ((points[j] - me).norm() - 1.0, points[j] - me, 0.5))
                .chain(s.obstacles.iter().map(|o| {
                    let c = o.motion.position(0.0) - me;
                    (c.norm() - 0.5 - o.radius, c, o.radius)
                }))
                .chain(std::iter::once({
                    let c = s.target.motion.position(0.0) - me;
                    (c.norm() - 0.5 - s.target.radius, c, s.target.radius)
                }))
                .filter(|d| d.0 <= 2.0)
                .collect();
            want.sort_by(|a, b| a.0.total_cmp(&b.0));
            let got: Vec<(Vec2, f64)> = r.proximity_discs().iter().map(|d| (Vec2::from(d.offset), d.radius)).collect();
            assert_eq!(got.len(), want.len(), "robot {id}");
            for (g, w) in got.iter().zip(&want) {
                assert!((g.0 - w.1).norm() < 1e-12 && g.1 == w.2, "robot {id}: {g:?} vs {w:?}");
            }
            assert_eq!(r.proximity_overflow, 0);
        }
        assert!(all[2].proximity_discs().iter().any(|d| d.radius == 2.0), "robot 3 senses the obstacle");
        let sensed: usize = all.iter().map(|r| r.proximity_count as usize).sum();
        assert!(sensed > 40, "the comparison is not vacuous: {sensed} discs sensed in all");
    }

    /// The target's disc is one of the proximity sensor's discs, seen all round and
    /// never dropped, also where the target sensor misses it (behind the robot, outside
    /// a narrow field of view, in a dropout).
    #[test]
    fn the_proximity_sensor_sees_the_target_where_the_target_sensor_does_not() {
        let mut s = paper_section4();
        s.sensing.field_of_view = 0.5;
        s.sensing.dropout = 0.5;
        // The target's disc 0.3 m beyond robot 1's disc, straight behind its sensor point.
        let (p1, theta) = (s.initial_sensor_point(RobotId::nth(1)), s.robots[0].pose[2]);
        let behind = p1 - (s.robots[0].radius + s.target.radius + 0.3) * Vec2::new(theta.cos(), theta.sin());
        s.target.motion = enclose_truth::motion::Motion::Static { position: behind.into() };
        let mut w = World::new(s.clone());
        for _ in 0..20 {
            let r = w.sense(RobotId::nth(1));
            assert_eq!(r.target_visible, 0, "behind, outside the field of view");
            let disc = r.proximity_discs().iter().find(|d| d.radius == s.target.radius);
            let disc = disc.unwrap_or_else(|| panic!("step {}: no target disc in {:?}", w.step(), r.proximity_discs()));
            assert!((Vec2::from(disc.offset) - (behind - p1)).norm() < 1e-12, "{disc:?}");
            w.advance(&[Applied::Hold { v: 0.0, omega: 0.0 }; 5]);
        }
    }

    #[test]
    fn stop_holds_the_pose_and_steps_advance_time_exactly() {
        let s = paper_section4();
        let mut w = World::new(s.clone());
        let before = w.poses().to_vec();
        let h0 = w.fingerprint();
        w.advance(&vec![Applied::Stop; 5]);
        assert_eq!(w.poses(), &before[..]);
        assert_eq!(w.time(), s.step);
        assert_ne!(w.fingerprint(), h0, "the step index is part of the fingerprint");
        let frame = w.frame(&vec![Applied::Stop; 5]);
        assert!(frame.robots.iter().all(|r| r.fallback == 1));
        assert_eq!(frame.header.obstacle_count, 2);
    }

    #[test]
    fn a_restored_world_goes_on_exactly_as_the_saved_one() {
        let s = paper_section4();
        let turn = |k: u64| vec![Applied::Hold { v: 1.0 + k as f64 * 1e-3, omega: 0.3 }; 5];
        let mut a = World::new(s.clone());
        (0..1500).for_each(|k| a.advance(&turn(k)));
        let mut b = World::new(s.clone());
        (0..700).for_each(|k| b.advance(&turn(k)));
        let mut b = World::restore(s.clone(), b.state()).unwrap();
        (700..1500).for_each(|k| b.advance(&turn(k)));
        assert_eq!(a.poses(), b.poses());
        assert_eq!(a.fingerprint(), b.fingerprint());
        let mut bad = a.state();
        bad.poses.pop();
        assert!(World::restore(s.clone(), bad).unwrap_err().contains("4 robots"));
        let mut bad = a.state();
        bad.poses[2].x = f64::NAN;
        assert!(World::restore(s, bad).unwrap_err().contains("robot 3"));
    }

    /// Real motors: the frame reports the true velocity (the lagged, rate-limited response,
    /// scaled by the robot's wheels), the pose follows it, odometry reads it off by the
    /// wheels' factor, an expired command brakes hard at the acceleration limit, and a
    /// restored world goes on exactly.
    #[test]
    fn real_motors_lag_and_limit_the_motion_and_odometry_reads_it() {
        let mut s = paper_section4();
        s.actuation = enclose_truth::scenario::ActuationSpec { lag: 0.05, max_accel: Some(2.0), max_angular_accel: None, odometry_scale_error: 0.1, seed: 2 };
        let mut w = World::new(s.clone());
        let c = Command {
            version: PROTOCOL_VERSION,
            robot: 1,
            step: 0,
            sent_ns: 0,
            v: 1.0,
            omega: 0.5,
            start_by: u64::MAX - 1,
            valid_until: u64::MAX,
            diagnostics: Default::default(),
            brake: 0,
            reserved: 0,
        };
        let go = vec![Applied::Command(c); 5];
        let k = w.drives.as_ref().unwrap().scale(RobotId::nth(1));
        assert!(k != 1.0 && (0.9..=1.1).contains(&k));
        for _ in 0..100 {
            w.advance(&go);
        }
        // 0.01 s at 2 m/s^2 at most: 0.02 m/s; the lag alone would give 1 - e^(-0.2) of k.
        let (v, omega) = w.velocities[0];
        assert!(v > 0.0 && v <= 0.02 + 1e-12 && omega > 0.0, "{v} {omega}");
        assert_eq!(w.frame(&go).robots[0].v, w.actual(RobotId::nth(1), &go[0]).0, "the frame reports the true velocity");
        let r = w.sense(RobotId::nth(1));
        assert!((r.odometry[0] - v / k).abs() < 1e-15 && (r.odometry[1] - omega / k).abs() < 1e-15, "{:?}", r.odometry);
        let saved = w.state();
        let mut again = World::restore(s.clone(), saved).unwrap();
        for _ in 0..500 {
            w.advance(&go);
            again.advance(&go);
        }
        assert_eq!(w.poses(), again.poses(), "a restored world goes on exactly");
        // A hard brake at 2 m/s^2 from v: v / 2 s (and omega with it, on the same line).
        let v = w.velocities[0].0;
        let stop = vec![Applied::Stop; 5];
        let steps = (v / 2.0 / s.step).ceil() as usize;
        for _ in 0..steps {
            w.advance(&stop);
        }
        assert_eq!(w.velocities[0], (0.0, 0.0), "stopped after {steps} steps from {v} m/s");
        // A command that asks to brake (the safety filter certified none) is the same hard
        // brake; a command of 0 follows the lag and is still rolling then.
        for _ in 0..500 {
            w.advance(&go);
        }
        let mut plain = World::restore(s.clone(), w.state()).unwrap();
        let v = w.velocities[0].0;
        let steps = (v / 2.0 / s.step).ceil() as usize;
        let halt = vec![Applied::Command(Command { v: 0.0, omega: 0.0, brake: 1, ..c }); 5];
        let zero = vec![Applied::Command(Command { v: 0.0, omega: 0.0, ..c }); 5];
        for _ in 0..steps {
            w.advance(&halt);
            plain.advance(&zero);
        }
        assert_eq!(w.velocities[0], (0.0, 0.0), "braked in {steps} steps from {v} m/s");
        assert!(plain.velocities[0].0 > 0.1 * v, "a plain 0 through the lag: {:?}", plain.velocities[0]);
        // Ideal motors: the command is the motion, and odometry reads it exactly.
        let mut ideal = World::new(paper_section4());
        ideal.advance(&go);
        assert_eq!(ideal.velocities[0], (1.0, 0.5));
        assert_eq!(ideal.sense(RobotId::nth(1)).odometry, [1.0, 0.5]);
    }

    /// With noisy sensors a restored world senses what the saved one would have: the
    /// slowly varying biases travel with the snapshot.
    #[test]
    fn a_restored_world_with_noisy_sensors_senses_as_the_saved_one() {
        let mut s = paper_section4();
        s.sensing.position_noise = 0.01;
        s.sensing.position_dynamic_bias_stddev = 0.01;
        s.sensing.position_dynamic_bias_correlation_time = 0.05;
        s.sensing.heading_dynamic_bias_stddev = 0.002;
        s.sensing.seed = 9;
        let hold = vec![Applied::Hold { v: 0.5, omega: 0.1 }; 5];
        let (mut a, mut b) = (World::new(s.clone()), World::new(s.clone()));
        let (mut ra, mut rb) = (Vec::new(), Vec::new());
        for _ in 0..300 {
            a.sense_all(&mut ra);
            a.advance(&hold);
            b.sense_all(&mut rb);
            b.advance(&hold);
        }
        let mut b = World::restore(s.clone(), b.state()).unwrap();
        for _ in 0..300 {
            a.sense_all(&mut ra);
            b.sense_all(&mut rb);
            assert_eq!(ra, rb, "step {}", a.step());
            a.advance(&hold);
            b.advance(&hold);
        }
        assert_ne!(
            ra[0].target,
            {
                let mut exact = World::new(paper_section4());
                (0..600).for_each(|_| exact.advance(&hold));
                exact.sense(RobotId::nth(1)).target
            },
            "noise applied"
        );
        let mut exact = a.state();
        exact.sensing = None;
        assert!(World::restore(s, exact).is_ok(), "a snapshot from before the first reading starts the biases afresh");
    }
}
