//! Accumulates every step's margins into the run summary (`summary.json`).

use crate::between_steps::IntervalReport;
use crate::checks::{Other, RobotMargins};
use crate::faults::{FaultRecord, FaultTracker};
use enclose_common::msg::agent_to_world::status;
use enclose_common::RobotId;
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::{Frame, Outage, RealtimeTiming, RunReport, FALLBACK_HOLD};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Where and when a margin was smallest.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Extreme {
    pub value: f64,
    pub t: f64,
    pub robot: usize,
}

impl Extreme {
    /// No value yet: +inf for a minimum (`sign` 1), -inf for a maximum (`sign` -1).
    pub fn none(sign: f64) -> Self {
        Extreme { value: sign * f64::INFINITY, t: f64::NAN, robot: 0 }
    }
}

/// Violation counts (robot-steps) per constraint, over every step.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Violations {
    /// (6): `rho_lo < rho_i < rho_hi`.
    pub distance_6: u64,
    /// (11): `alpha_lo < alpha_{i,i+} < alpha_hi` for the followers.
    pub angle_11: u64,
    /// (10): the closing angle `alpha_{n,1}` above its minimum `alpha_lo_{n,1}`.
    pub closing_angle_10: u64,
    /// (14): the precision funnel.
    pub funnel_14: u64,
    /// (18): `rho*_i > r_ci` for every obstacle.
    pub obstacle_18: u64,
    /// True collisions: sensor-point discs of two robots overlapping.
    pub collision_robots: u64,
    /// True collisions: a robot's disc overlapping an obstacle.
    pub collision_obstacles: u64,
    /// True collisions: a robot's disc overlapping the target's (`|p_si - p_0| < r_i + r_0`).
    #[serde(default)]
    pub collision_target: u64,
    /// Robot-intervals with a contact of any kind found strictly between two steps
    /// (both step instants clear), or left unresolved by the bisection (counted as one).
    /// A robot-robot contact counts for both robots, as at the steps.
    #[serde(default)]
    pub collision_between_steps: u64,
}

impl Violations {
    /// Whether none of the paper's constraints (6), (10), (11), (14), (18) was violated.
    pub fn paper_constraints_hold(&self) -> bool {
        self.distance_6 == 0 && self.angle_11 == 0 && self.closing_angle_10 == 0 && self.funnel_14 == 0 && self.obstacle_18 == 0
    }

    /// True collisions: robot-steps with a robot's disc overlapping another robot's, an
    /// obstacle's or the target's, plus robot-intervals with a contact between steps.
    pub fn collisions(&self) -> u64 {
        self.collision_robots + self.collision_obstacles + self.collision_target + self.collision_between_steps
    }
}

/// Smallest (or largest) values over the run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Extremes {
    pub min_rho: Extreme,
    pub max_rho: Extreme,
    pub min_distance_margin_6: Extreme,
    pub min_angle_margin_11: Extreme,
    pub min_closing_angle_margin_10: Extreme,
    pub min_funnel_margin_14: Extreme,
    pub min_obstacle_margin_18: Extreme,
    pub min_clearance_robots: Extreme,
    pub min_clearance_obstacles: Extreme,
    /// Smallest `|p_si - p_0| - r_i - r_0` at the steps (m).
    pub min_clearance_target: Extreme,
    /// Smallest clearance to anything over the intervals between steps (m), certified:
    /// no clearance over a checked interval is below it (a Lipschitz bound, or a
    /// bisection's); negative when a contact was found there.
    pub min_clearance_between_steps: Extreme,
    /// Largest `|e_alpha|` of a follower after t = 10 s (rad).
    pub max_abs_e_alpha_after_10s: Extreme,
}

/// State of every robot at the last step.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct FinalErrors {
    pub t: f64,
    pub e_rho: Vec<f64>,
    /// Followers' `e_alpha`; the leader's entry is the closing-angle error `e_alpha_n` of Remark 1.
    pub e_alpha: Vec<f64>,
    pub poses: Vec<[f64; 3]>,
}

/// What the world and the agents did instead of the nominal laws.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Fallbacks {
    /// Robot-steps in which the world applied its fallback (`--fallback`: stop, or hold
    /// then stop) to a robot with a missing or invalid command. The name predates `hold`.
    pub world_stop_steps: u64,
    /// Of those, robot-steps in which the robot moved on held inputs (`--fallback hold`)
    /// that no certificate covered: the safety layer vouched for nothing there.
    #[serde(default)]
    pub uncertified_hold_steps: u64,
    /// Robot-steps in which an agent reported a fallback law (sensed constraint violation).
    pub agent_fallback_steps: u64,
    /// Robot-steps in which an agent reported its sensed angle outside the funnel.
    pub agent_outside_funnel_steps: u64,
    pub outages: Vec<Outage>,
}

/// What the agents' safety layers did, from the status bits they report (robot-steps).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Safety {
    /// The safety filter changed the command (to keep clear of a disc, to brake, or to
    /// meet the input limits).
    pub filter_steps: u64,
    /// No command kept clear of every sensed disc: the robot braked.
    pub brake_steps: u64,
    /// Only the input limits changed the command.
    pub limit_steps: u64,
    /// The law's sampled-data guard shortened the command (status bit `GUARDED`).
    pub guard_steps: u64,
    /// More discs were in proximity range than a reading carries.
    pub proximity_overflow_steps: u64,
    /// Of the braked steps, those on a reading older than `[safety] max_age` (status bits
    /// `SAFETY_STALE` and `SAFETY_BRAKED`).
    #[serde(default)]
    pub stale_steps: u64,
    /// Robot-steps whose command answered such a stale reading, certified at its own age
    /// (braked or not; summaries before 2026-12-25 have none: their agents braked on
    /// every stale reading).
    #[serde(default)]
    pub stale_reading_steps: u64,
    /// Of the changed steps, those whose command the filter's search of the whole
    /// command set found after its first solve found nothing (status bit
    /// `SAFETY_SEARCHED`): without the search these would have braked.
    #[serde(default)]
    pub search_steps: u64,
    /// Largest change `|u - u_nominal|` of the sensor point's velocity (m/s).
    pub max_change: Extreme,
}

impl Default for Safety {
    fn default() -> Self {
        Self {
            filter_steps: 0,
            brake_steps: 0,
            limit_steps: 0,
            guard_steps: 0,
            proximity_overflow_steps: 0,
            stale_steps: 0,
            stale_reading_steps: 0,
            search_steps: 0,
            max_change: Extreme { value: 0.0, t: f64::NAN, robot: 0 },
        }
    }
}

impl Safety {
    fn add(&mut self, status_bits: u32, change: f64, t: f64, robot: usize) {
        use status::*;
        let has = |bit: u32| (status_bits & bit != 0) as u64;
        self.filter_steps += (status_bits & SAFETY_CHANGED != 0) as u64;
        self.brake_steps += has(SAFETY_BRAKED);
        self.limit_steps += has(SAFETY_LIMITED);
        self.guard_steps += has(GUARDED);
        self.proximity_overflow_steps += has(PROXIMITY_OVERFLOW);
        self.stale_steps += has(SAFETY_STALE) & has(SAFETY_BRAKED);
        self.stale_reading_steps += has(SAFETY_STALE);
        self.search_steps += has(SAFETY_SEARCHED);
        if change > self.max_change.value {
            self.max_change = Extreme { value: change, t, robot };
        }
    }
}

/// The whole `summary.json` (read back with [`crate::summary_file::read`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    pub scenario: String,
    pub mode: String,
    pub n: usize,
    pub steps: u64,
    pub simulated_seconds: f64,
    pub wall_seconds: f64,
    /// When the run's world started, ns since the Unix epoch (the origin of `--timeline
    /// wall`); absent when the monitor was not told (a monitor of a test harness).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub started_unix_ns: Option<u64>,
    pub frames_seen: u64,
    /// Steps no monitor checked (a monitor was down); the counts below exclude them.
    pub unchecked_gaps: Vec<Gap>,
    /// Every world restart: the counts below cover the run as resumed, not the steps the
    /// lost world ran past its last snapshot (unless a restart says `exact: false`).
    pub world_restarts: Vec<WorldRestart>,
    pub violations: Violations,
    pub extremes: Extremes,
    pub final_errors: FinalErrors,
    pub fallbacks: Fallbacks,
    pub safety: Safety,
    /// The first [`CONTACTS_KEPT`] contacts, at steps and between them, in the order found.
    pub contacts: Vec<ContactRecord>,
    /// What the between-step check did.
    pub between_steps: BetweenStats,
    /// Every outage seen from ground truth, with its recovery time.
    pub faults: Vec<FaultRecord>,
    /// Kills and restarts by the launcher (`chaos.jsonl` of the run directory).
    pub chaos_events: Vec<serde_json::Value>,
    /// Outputs of the run directory that could not be written (a full disk): each path and
    /// its error. The checks went on without them: the figures here cover every frame.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub output_errors: Vec<String>,
    pub dropped_messages: BTreeMap<String, u64>,
    /// Each host of agents' clock against the world's host's, as its bridge last measured
    /// it over the heartbeat (a `--hosts` run; the launcher adds it). The agents' reading
    /// ages and the world's command ages of those robots are on one clock through it.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub host_clocks: BTreeMap<String, enclose_common::msg::host_to_world::ClockReport>,
    /// Frames the world sent while no monitor was connected (not checked).
    pub unmonitored_frames: u64,
    pub fingerprint: String,
    /// Why the world stopped the run because it went numerically wild, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub aborted: Option<String>,
    /// A real-time run's latency, deadline misses and tick jitter (absent in lockstep).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timing: Option<RealtimeTiming>,
    /// The link faults applied (`--link`): the spec and what each path delivered, lost
    /// and delayed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<enclose_truth::link::LinkReport>,
    /// The sensor models applied (`[sensing]`; absent: exact sensing) and the error bounds
    /// the agents were told.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensing: Option<SensingReport>,
    /// The motor model applied (`[actuation]`; absent: ideal motors), as the agents were
    /// told it (the per-robot scale errors drawn are not reported to them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuation: Option<enclose_common::actuation::ActuationSpec>,
    /// What the agents' estimators did (absent when none ran: exact sensing, or the
    /// paper's law).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimation: Option<Estimation>,
    /// How far the agents' estimates of the target's velocity were from the truth
    /// (absent when no robot-step was checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_velocity_error: Option<VelocityError>,
    /// "pass" when the whole duration ran, every step was checked, no constraint of the
    /// paper was violated, no two discs touched (robots, obstacles, the target; at a step or
    /// between two) and no fallback was used; "incomplete" when it stopped early
    /// without a violation; "crashed" when it stopped early because the world or the
    /// monitor died for good (a `chaos_events` entry says how), without a violation;
    /// "fail" otherwise.
    pub verdict: String,
}

/// Launcher events (in `chaos.jsonl`) of a process that died on its own: `exited` (not
/// restarted), `died` (restarted) or `gave-up` (its restart limit reached).
pub fn is_death(event: &serde_json::Value) -> bool {
    matches!(event["event"].as_str(), Some("exited" | "died" | "gave-up"))
}

impl Summary {
    /// Takes in the launcher's events: a run the world or the monitor died out of for
    /// good is "crashed" (unless something checked already failed it).
    pub fn with_chaos_events(mut self, events: Vec<serde_json::Value>) -> Self {
        let fatal =
            |e: &&serde_json::Value| matches!(e["event"].as_str(), Some("exited" | "gave-up")) && matches!(e["process"].as_str(), Some("world" | "monitor"));
        if self.verdict != "fail" && events.iter().any(|e| fatal(&e)) {
            self.verdict = "crashed".to_string();
        }
        self.chaos_events = events;
        self
    }
}

/// The agents' target tracks, from the status bit `TRACKED` and `Diagnostics::track_nis`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Estimation {
    /// Mean normalised innovation squared of the target tracks' measurements: about 2
    /// when the tracks' model (the declared noise, the planned acceleration) fits; much
    /// more means the tracks trust themselves too much, much less that the declared
    /// bounds are loose.
    pub target_nis_mean: f64,
    /// Robot-steps over which it was taken (each measurement counts for the steps its
    /// command is held).
    pub robot_steps: u64,
}

/// The agents' estimates `vhat` of the target's velocity (`Diagnostics::vhat`: the
/// observer (25), or the target track with noisy sensors) against the target's true
/// velocity: `|vhat - v_0(t)|` (m/s) over every checked robot-step, and after the first
/// 10 s (the observers' transient from their start at rest).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct VelocityError {
    pub rms: f64,
    /// NaN (null) when the run checked nothing after 10 s.
    pub rms_after_10s: f64,
    pub max_after_10s: Extreme,
    pub robot_steps: u64,
}

/// Sums of squares of the velocity errors and their counts: all, and after 10 s.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct VelocityErrorSums {
    all: (f64, u64),
    late: (f64, u64),
    max_late: Option<Extreme>,
}

impl VelocityErrorSums {
    fn add(&mut self, error: f64, t: f64, robot: usize) {
        if !error.is_finite() {
            return;
        }
        self.all = (self.all.0 + error * error, self.all.1 + 1);
        if t > 10.0 {
            self.late = (self.late.0 + error * error, self.late.1 + 1);
            let max = self.max_late.get_or_insert(Extreme::none(-1.0));
            raise(max, error, t, robot);
        }
    }

    fn finish(&self) -> Option<VelocityError> {
        let rms = |(sum, count): (f64, u64)| if count > 0 { (sum / count as f64).sqrt() } else { f64::NAN };
        (self.all.1 > 0).then(|| VelocityError {
            rms: rms(self.all),
            rms_after_10s: rms(self.late),
            max_after_10s: self.max_late.unwrap_or(Extreme::none(f64::NAN)),
            robot_steps: self.all.1,
        })
    }
}

/// The sensors of a run: the `[sensing]` table and the bounds it gives.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SensingReport {
    pub model: enclose_common::sensing::SensingSpec,
    pub bounds: enclose_common::sensing::SensingBounds,
}

/// A restart of the world, as the monitor saw it: the run went on from the world's
/// snapshot at `resumed_from_step`, and the steps the lost world had run since were
/// discarded.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct WorldRestart {
    pub resumed_from_step: u64,
    /// Simulated time of that step (s).
    pub resumed_from_time: f64,
    /// Steps of the lost world that the resumed run replaced (0: the monitor had not
    /// seen them).
    pub discarded_steps: u64,
    /// Whether the summary was rolled back to the snapshot's step, so that it counts the
    /// run as it stands; when false the discarded steps are counted as well.
    pub exact: bool,
}

/// Steps no monitor checked (the monitor was down), as an inclusive range.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Gap {
    pub first_step: u64,
    pub last_step: u64,
}

/// One contact of a robot's disc with another body, at a step or between two.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ContactRecord {
    /// When (s).
    pub t: f64,
    pub robot: RobotId,
    /// "robot J", "obstacle K" (1-based, in the scenario's order) or "target".
    pub other: String,
    /// The clearance there (m, negative); for an interval the bisection left
    /// unresolved, its lower bound.
    pub clearance: f64,
    /// Found strictly between two steps, not at one.
    pub between_steps: bool,
}

/// Contacts kept in the summary: the first ones say where and when; the counts say how many.
pub const CONTACTS_KEPT: usize = 100;

/// What the between-step check did.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct BetweenStats {
    /// Intervals between two consecutive frames of one world that were checked.
    pub intervals: u64,
    /// Frames after the first whose interval was not checked: the previous frame was not
    /// the previous step of the same world (a gap, a restart, a refused frame).
    pub intervals_skipped: u64,
    /// Robot-intervals the Lipschitz bound alone did not prove clear, whose pairs were
    /// bisected.
    pub robot_intervals_bisected: u64,
    /// Clearances the bisections evaluated.
    pub evaluations: u64,
}

/// Everything folded in so far; also the monitor's checkpoint (`monitor-state.bin`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SummaryBuilder {
    violations: Violations,
    extremes: Extremes,
    fallbacks: Fallbacks,
    safety: Safety,
    final_errors: FinalErrors,
    frames: u64,
    last_step: u64,
    last_time: f64,
    gaps: Vec<Gap>,
    faults: FaultTracker,
    world_restarts: Vec<WorldRestart>,
    /// Incarnation of the world whose frames are being folded in.
    incarnation: u32,
    contacts: Vec<ContactRecord>,
    between: BetweenStats,
    /// Sum of the target tracks' NIS and its robot-steps.
    nis: (f64, u64),
    #[serde(default)]
    velocity_errors: VelocityErrorSums,
}

fn lower(e: &mut Extreme, value: f64, t: f64, robot: usize) {
    if value < e.value {
        *e = Extreme { value, t, robot };
    }
}

fn raise(e: &mut Extreme, value: f64, t: f64, robot: usize) {
    if value > e.value {
        *e = Extreme { value, t, robot };
    }
}

impl Default for SummaryBuilder {
    fn default() -> Self {
        let lo = Extreme::none(1.0);
        Self {
            violations: Violations::default(),
            extremes: Extremes {
                min_rho: lo,
                max_rho: Extreme::none(-1.0),
                min_distance_margin_6: lo,
                min_angle_margin_11: lo,
                min_closing_angle_margin_10: lo,
                min_funnel_margin_14: lo,
                min_obstacle_margin_18: lo,
                min_clearance_robots: lo,
                min_clearance_obstacles: lo,
                min_clearance_target: lo,
                min_clearance_between_steps: lo,
                max_abs_e_alpha_after_10s: Extreme::none(-1.0),
            },
            fallbacks: Fallbacks::default(),
            safety: Safety::default(),
            final_errors: FinalErrors::default(),
            nis: (0.0, 0),
            velocity_errors: VelocityErrorSums::default(),
            frames: 0,
            last_step: 0,
            last_time: 0.0,
            gaps: Vec::new(),
            faults: FaultTracker::default(),
            world_restarts: Vec::new(),
            incarnation: 0,
            contacts: Vec::new(),
            between: BetweenStats::default(),
        }
    }
}

impl SummaryBuilder {
    /// Whether a checkpoint's state fits a run of `n` robots (a damaged one is ignored).
    pub fn is_consistent(&self, n: usize) -> bool {
        self.faults.is_consistent(n)
    }
}

/// The monitor's restarts plus those only the world's report knows of (a restart before
/// the monitor joined, or one whose frames the monitor never saw go back).
fn with_reported_restarts(mut seen: Vec<WorldRestart>, report: &RunReport, dt: f64) -> Vec<WorldRestart> {
    for &step in &report.resumed_from {
        if !seen.iter().any(|r| r.resumed_from_step == step) {
            seen.push(WorldRestart { resumed_from_step: step, resumed_from_time: step as f64 * dt, discarded_steps: 0, exact: true });
        }
    }
    seen
}

impl SummaryBuilder {
    /// Folds one frame and its margins in.
    pub fn add(&mut self, frame: &Frame, margins: &[RobotMargins], leader: RobotId) {
        let t = frame.header.time;
        let step = frame.header.step;
        let expected = if self.frames == 0 { 0 } else { self.last_step + 1 };
        if step > expected {
            self.gaps.push(Gap { first_step: expected, last_step: step - 1 });
        }
        self.frames += 1;
        self.last_step = frame.header.step;
        self.last_time = t;
        let (v, x) = (&mut self.violations, &mut self.extremes);
        for (m, r) in margins.iter().zip(&frame.robots) {
            // An extreme names its robot by number, 0 before any.
            let i = m.robot.get() as usize;
            v.distance_6 += (m.distance_margin <= 0.0) as u64;
            v.obstacle_18 += (m.obstacle_margin <= 0.0) as u64;
            v.collision_robots += (m.clearance_robots < 0.0) as u64;
            v.collision_obstacles += (m.clearance_obstacles < 0.0) as u64;
            v.collision_target += (m.clearance_target < 0.0) as u64;
            lower(&mut x.min_rho, m.rho, t, i);
            raise(&mut x.max_rho, m.rho, t, i);
            lower(&mut x.min_distance_margin_6, m.distance_margin, t, i);
            lower(&mut x.min_obstacle_margin_18, m.obstacle_margin, t, i);
            lower(&mut x.min_clearance_robots, m.clearance_robots, t, i);
            lower(&mut x.min_clearance_obstacles, m.clearance_obstacles, t, i);
            lower(&mut x.min_clearance_target, m.clearance_target, t, i);
            if m.robot == leader {
                v.closing_angle_10 += (m.angle_margin <= 0.0) as u64;
                lower(&mut x.min_closing_angle_margin_10, m.angle_margin, t, i);
            } else {
                v.angle_11 += (m.angle_margin <= 0.0) as u64;
                v.funnel_14 += (m.funnel_margin <= 0.0) as u64;
                lower(&mut x.min_angle_margin_11, m.angle_margin, t, i);
                lower(&mut x.min_funnel_margin_14, m.funnel_margin, t, i);
                if t > 10.0 {
                    raise(&mut x.max_abs_e_alpha_after_10s, m.e_alpha.abs(), t, i);
                }
            }
            self.fallbacks.world_stop_steps += (r.fallback != 0) as u64;
            self.fallbacks.uncertified_hold_steps += (r.fallback == FALLBACK_HOLD && (r.v != 0.0 || r.omega != 0.0)) as u64;
            let s = r.diagnostics.status;
            self.fallbacks.agent_fallback_steps += (s & status::FALLBACK != 0) as u64;
            self.fallbacks.agent_outside_funnel_steps += (s & status::ANGLE_OUTSIDE_FUNNEL != 0) as u64;
            self.safety.add(s, r.diagnostics.safety_change, t, i);
            self.velocity_errors.add(m.vhat_error, t, i);
            if s & status::TRACKED != 0 && r.diagnostics.track_nis.is_finite() {
                self.nis = (self.nis.0 + r.diagnostics.track_nis, self.nis.1 + 1);
            }
        }
        self.faults.add(frame, margins, leader);
        let f = &mut self.final_errors;
        f.t = t;
        f.e_rho = margins.iter().map(|m| m.e_rho).collect();
        f.e_alpha = margins.iter().map(|m| m.e_alpha).collect();
        f.poses = frame.robots.iter().map(|r| r.pose).collect();
    }

    /// Whether contacts are still wanted: the summary keeps the first [`CONTACTS_KEPT`].
    pub fn wants_contacts(&self) -> bool {
        self.contacts.len() < CONTACTS_KEPT
    }

    /// Keeps a contact found at step time `t` (s), robot `robot`, with `other`.
    pub fn step_contact(&mut self, t: f64, robot: RobotId, other: Other, clearance: f64) {
        if self.wants_contacts() {
            self.contacts.push(ContactRecord { t, robot, other: other.to_string(), clearance, between_steps: false });
        }
    }

    /// Folds in the between-step check of the interval the last frame closed (call after
    /// [`SummaryBuilder::add`] of that frame).
    pub fn add_between(&mut self, r: &IntervalReport) {
        if !r.checked {
            self.between.intervals_skipped += (self.frames > 1) as u64;
            return;
        }
        self.between.intervals += 1;
        self.between.robot_intervals_bisected += r.bisected;
        self.between.evaluations += r.evaluations;
        self.violations.collision_between_steps += r.robots_in_contact;
        let e = r.lowest;
        lower(&mut self.extremes.min_clearance_between_steps, e.value, e.t, e.robot);
        for c in &r.contacts {
            if !self.wants_contacts() {
                break;
            }
            self.contacts.push(ContactRecord { t: c.t, robot: c.robot, other: c.other.to_string(), clearance: c.clearance, between_steps: true });
        }
    }

    /// Rolls back to `earlier` (this builder as it was before the step a restarted world
    /// resumed from), keeping the record of world restarts, and adds `restart`.
    pub fn roll_back(&mut self, earlier: Option<SummaryBuilder>, restart: WorldRestart, incarnation: u32) {
        let mut restarts = std::mem::take(&mut self.world_restarts);
        if let Some(e) = earlier {
            *self = e;
        }
        restarts.push(restart);
        self.world_restarts = restarts;
        self.incarnation = incarnation;
    }

    /// Incarnation of the world whose frames are being folded in.
    pub fn incarnation(&self) -> u32 {
        self.incarnation
    }

    /// Adopts the incarnation of the first frame a fresh monitor sees.
    pub fn adopt_incarnation(&mut self, incarnation: u32) {
        self.incarnation = incarnation;
    }

    /// Step of the last frame folded in (None before the first).
    pub fn last_step(&self) -> Option<u64> {
        (self.frames > 0).then_some(self.last_step)
    }

    /// Stretches of steps no monitor checked.
    pub fn gaps(&self) -> &[Gap] {
        &self.gaps
    }

    /// Frames folded in so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The finished summary.
    pub fn build(self, scenario: &Scenario, report: &RunReport) -> Summary {
        let (n, dt) = (scenario.robot_count(), scenario.step);
        let complete = report.steps >= scenario.step_count() && !report.mode.contains("incomplete");
        let mut fallbacks = self.fallbacks;
        fallbacks.outages = report.outages.clone();
        let clean = self.violations.paper_constraints_hold()
            && self.violations.collisions() == 0
            && report.unmonitored_frames == 0
            && self.gaps.is_empty()
            && self.world_restarts.iter().all(|r| r.exact)
            && fallbacks.world_stop_steps == 0
            && fallbacks.agent_fallback_steps == 0;
        let verdict = match (clean && report.aborted.is_none(), complete) {
            (true, true) => "pass",
            (true, false) => "incomplete",
            (false, _) => "fail",
        };
        Summary {
            scenario: scenario.name.clone(),
            mode: report.mode.clone(),
            n,
            steps: report.steps,
            simulated_seconds: report.steps as f64 * dt,
            wall_seconds: report.wall_seconds,
            started_unix_ns: None,
            frames_seen: self.frames,
            unchecked_gaps: self.gaps,
            world_restarts: with_reported_restarts(self.world_restarts, report, dt),
            violations: self.violations,
            extremes: self.extremes,
            final_errors: self.final_errors,
            fallbacks,
            safety: self.safety,
            contacts: self.contacts,
            between_steps: self.between,
            faults: self.faults.records().to_vec(),
            chaos_events: Vec::new(),
            output_errors: Vec::new(),
            dropped_messages: report.dropped.iter().cloned().collect(),
            host_clocks: BTreeMap::new(),
            unmonitored_frames: report.unmonitored_frames,
            fingerprint: report.fingerprint.clone(),
            aborted: report.aborted.clone(),
            timing: report.timing.clone(),
            link: report.link,
            sensing: (!scenario.sensing.is_exact()).then(|| SensingReport { model: scenario.sensing.clone(), bounds: scenario.sensing.bounds() }),
            actuation: (!scenario.actuation.is_ideal()).then(|| scenario.actuation.clone()),
            estimation: (self.nis.1 > 0).then(|| Estimation { target_nis_mean: self.nis.0 / self.nis.1 as f64, robot_steps: self.nis.1 }),
            target_velocity_error: self.velocity_errors.finish(),
            verdict: verdict.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checks::Checker;
    use enclose_common::msg::PROTOCOL_VERSION;
    use enclose_truth::scenario::paper_section4;
    use enclose_truth::world_to_monitor::{FrameHeader, RobotTruth};

    /// The velocity errors: robot-steps without an estimate (NaN: the world's fallback)
    /// are left out, the rms is over the rest, and only those after 10 s count for the
    /// late figures.
    #[test]
    fn velocity_errors_leave_out_steps_without_an_estimate() {
        let mut e = VelocityErrorSums::default();
        assert_eq!(e.finish(), None, "nothing checked: no block");
        e.add(3.0, 1.0, 1);
        e.add(f64::NAN, 11.0, 2);
        e.add(4.0, 12.0, 3);
        let v = e.finish().unwrap();
        assert_eq!(v.robot_steps, 2);
        assert!((v.rms - 12.5f64.sqrt()).abs() < 1e-12 && v.rms_after_10s == 4.0, "{v:?}");
        assert_eq!(v.max_after_10s, Extreme { value: 4.0, t: 12.0, robot: 3 });
    }

    /// The checker reads the agents' estimates, but not from a frame in which no command
    /// of the agent's was in force (the world's fallback): that one has none.
    #[test]
    fn a_step_without_a_command_has_no_estimate() {
        let s = paper_section4();
        let header = FrameHeader { version: PROTOCOL_VERSION, robot_count: 5, target: [5.0, 5.0], ..FrameHeader::default() };
        let mut robots = vec![RobotTruth::default(); 5];
        robots[0].diagnostics.vhat = [0.2, 0.0];
        robots[1].diagnostics.status = status::NO_COMMAND;
        let (mut checker, mut margins) = (Checker::new(&s), Vec::new());
        checker.check(&Frame { header, robots }, &mut margins);
        // The target's velocity at t = 0: (0.2, 0.2 cos 0 ...) of its sinusoidal motion.
        let truth = s.target.motion.velocity(0.0);
        assert!((margins[0].vhat_error - (enclose_common::Vec2::new(0.2, 0.0) - truth).norm()).abs() < 1e-15);
        assert!(margins[1].vhat_error.is_nan() && margins[1].vhat[0].is_nan(), "{:?}", margins[1]);
    }

    /// A one-step run of the paper's scenario with the robots at `poses`.
    fn one_step(poses: &[[f64; 3]]) -> Summary {
        let mut s = paper_section4();
        s.duration = s.step;
        let header = FrameHeader { version: PROTOCOL_VERSION, robot_count: 5, target: [5.0, 5.0], ..FrameHeader::default() };
        let robots = poses.iter().map(|&pose| RobotTruth { pose, ..RobotTruth::default() }).collect();
        let frame = Frame { header, robots };
        let (mut checker, mut margins, mut b) = (Checker::new(&s), Vec::new(), SummaryBuilder::default());
        for step in 0..=1 {
            let mut f = frame.clone();
            f.header.step = step;
            f.header.time = step as f64 * s.step;
            checker.check(&f, &mut margins);
            b.add(&f, &margins, RobotId::nth(5));
        }
        b.build(&s, &RunReport { steps: 1, mode: "test".into(), ..RunReport::default() })
    }

    /// Sensor points at `(rho, bearing)` around the target (5, 5), headings 0.
    fn placed(at: &[(f64, f64)]) -> Vec<[f64; 3]> {
        let d = paper_section4().sensor_offset;
        at.iter().map(|&(rho, b): &(f64, f64)| [5.0 + rho * b.cos() - d, 5.0 + rho * b.sin(), 0.0]).collect()
    }

    #[test]
    fn a_collision_fails_the_verdict_even_when_every_paper_constraint_holds() {
        let spread = 1.2566370614359172;
        let clean = one_step(&placed(&(0..5).map(|i| (5.0, 0.5 + i as f64 * spread)).collect::<Vec<_>>()));
        assert_eq!(clean.verdict, "pass", "{:?}", clean.violations);
        // Robots 1 and 2 at rho = 1.6 m (> rho_lo = 1.5 m), 0.6 rad apart (> alpha_lo =
        // pi/6): (6), (10), (11) and the funnel hold, yet their sensor points are 0.95 m
        // apart, less than r_1 + r_2 = 1 m (PAPER-NOTES section 4).
        let hit = one_step(&placed(&[(1.6, 0.5), (1.6, 1.1), (5.0, 2.45), (5.0, 3.8), (5.0, 5.15)]));
        assert!(hit.violations.paper_constraints_hold(), "{:?}", hit.violations);
        assert_eq!(hit.violations.collision_robots, 4, "robots 1 and 2, at both steps");
        assert_eq!(hit.verdict, "fail");
    }
}
