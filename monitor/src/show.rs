//! The one-screen text summary of a run directory (`enclose-monitor --show DIR`), from
//! its `summary.json` read as a [`Summary`].

use crate::summary::{Extreme, Summary};
use enclose_common::clock::Answer;
use enclose_truth::link::LinkReport;
use enclose_truth::world_to_monitor::{Quantiles, RealtimeTiming};
use std::fmt::Write;
use std::path::Path;

/// A value as summary.json writes it (`4.0`, `null` for NaN, `{"late_command":3}`).
fn json<T: serde::Serialize + ?Sized>(x: &T) -> String {
    serde_json::to_string(x).unwrap_or_else(|_| "?".to_string())
}

fn extreme(e: &Extreme, unit: &str) -> String {
    if e.value.is_finite() && e.t.is_finite() {
        format!("{:.4} {unit} at t = {:.2} s (robot {})", e.value, e.t, e.robot)
    } else {
        "n/a".to_string()
    }
}

/// A number with `digits` decimals, `-` when there is none (NaN).
fn fixed(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".to_string()
    }
}

/// p50 / p99 / max of a quantiles object (ms).
fn quantiles(q: &Quantiles) -> String {
    format!("p50 {} / p99 {} / max {} ms", fixed(q.p50, 2), fixed(q.p99, 2), fixed(q.max, 2))
}

/// The lines of a real-time run's `timing`.
fn timing_lines(s: &mut String, t: &RealtimeTiming) {
    let misses: u64 = t.robots.iter().map(|r| r.deadline_misses).sum();
    let periods: u64 = t.robots.iter().map(|r| r.periods).sum();
    let stale: u64 = t.robots.iter().map(|r| r.stale_commands).sum();
    let share = if periods > 0 { 100.0 * misses as f64 / periods as f64 } else { 0.0 };
    let _ = writeln!(
        s,
        "real time at speed {} (control period {} s, agents answering {}): sensor-to-actuation latency {} (simulated), {} (wall)",
        json(&t.speed),
        json(&t.control_period),
        match t.answer {
            Answer::Timer => "on their timers",
            Answer::Reading => "each reading as it arrives",
        },
        quantiles(&t.latency_ms),
        if t.latency_wall_ms.count > 0 { quantiles(&t.latency_wall_ms) } else { "not recorded".to_string() }
    );
    let _ = writeln!(
        s,
        "  deadline misses {misses} of {periods} robot-periods ({share:.1}%), stale commands {stale}; world tick lateness {} (wall)",
        quantiles(&t.tick_lateness_ms)
    );
    for r in &t.robots {
        let _ = writeln!(
            s,
            "  robot {}: {} commands, latency {}, wall {}, misses {}",
            r.robot,
            r.commands_applied,
            quantiles(&r.latency_ms),
            quantiles(&r.latency_wall_ms),
            r.deadline_misses
        );
    }
}

/// The lines of a run's link faults.
fn link_lines(s: &mut String, l: &LinkReport) {
    let spec = &l.spec;
    let robot = spec.robot.map_or("every robot".to_string(), |i| format!("robot {i}"));
    let _ = writeln!(
        s,
        "link faults on {robot}: delay {} ms, jitter {} ms, loss {}, seed {} (simulated ms)",
        json(&spec.delay_ms),
        json(&spec.jitter_ms),
        json(&spec.loss),
        spec.seed
    );
    for (path, p) in [("readings", &l.readings), ("commands", &l.commands)] {
        let _ = writeln!(
            s,
            "  {path}: {} sent, {} delivered, {} lost; delay mean {} / max {} ms",
            p.sent,
            p.delivered,
            p.lost,
            fixed(p.delay_ms_mean, 2),
            fixed(p.delay_ms_max, 2)
        );
    }
}

/// Contacts listed at most, from the summary's `contacts`.
const CONTACTS_SHOWN: usize = 12;

/// Where and when the first contacts happened.
fn contact_lines(s: &mut String, v: &Summary) {
    for c in v.contacts.iter().take(CONTACTS_SHOWN) {
        let when = if c.between_steps { "between steps" } else { "at a step" };
        let _ = writeln!(s, "  t = {:.4} s: robot {} touched {} ({when}), clearance {:.4} m", c.t, c.robot, c.other, c.clearance);
    }
    if v.contacts.len() > CONTACTS_SHOWN {
        let _ = writeln!(s, "  ... {} more in summary.json (the first 100 are kept)", v.contacts.len() - CONTACTS_SHOWN);
    }
}

/// The outputs the run directory `dir`'s summary says could not be written (none when
/// there is no summary to read).
pub fn output_errors(dir: &Path) -> Vec<String> {
    crate::summary_file::read(dir).map(|s| s.output_errors).unwrap_or_default()
}

/// Renders `summary.json` of `dir` as text; returns it with whether the verdict is "pass".
pub fn summary_text(dir: &Path) -> anyhow::Result<(String, bool)> {
    let v = crate::summary_file::read(dir)?;
    Ok((render(&v), v.verdict == "pass"))
}

/// The one-screen text of a summary.
pub fn render(v: &Summary) -> String {
    let mut s = String::new();
    let vi = &v.violations;
    let wall = if v.wall_seconds.is_finite() { format!("{:.1} s wall", v.wall_seconds) } else { "an unknown wall time".to_string() };
    let _ = writeln!(s, "enclose run '{}' ({}, {} robots): {} steps, {:.1} s simulated in {wall}", v.scenario, v.mode, v.n, v.steps, v.simulated_seconds);
    if let Some(why) = &v.aborted {
        let _ = writeln!(s, "ABORTED: the world stopped the run: {why}");
    }
    if v.fingerprint.is_empty() {
        let _ = writeln!(s, "fingerprint: none (the world's report of the run never came)");
    } else {
        let _ = writeln!(s, "fingerprint {}", v.fingerprint);
    }
    let collision_line = format!(
        "true collisions: robot-robot {}, robot-obstacle {}, robot-target {} robot-steps, between steps {} robot-intervals   min clearance {} / {}",
        vi.collision_robots,
        vi.collision_obstacles,
        vi.collision_target,
        vi.collision_between_steps,
        extreme(&v.extremes.min_clearance_robots, "m"),
        extreme(&v.extremes.min_clearance_obstacles, "m")
    );
    if vi.collisions() > 0 {
        // The one thing a reader must not miss comes first, with where and when.
        let _ = writeln!(s, "COLLISIONS: {collision_line}");
        contact_lines(&mut s, v);
    }
    let _ = writeln!(s, "violations (robot-steps; every step checked from ground truth):");
    let x = &v.extremes;
    for (label, count, min, unit) in [
        ("(6)  distance bounds ", vi.distance_6, &x.min_distance_margin_6, "m"),
        ("(11) included angles ", vi.angle_11, &x.min_angle_margin_11, "rad"),
        ("(10) closing angle   ", vi.closing_angle_10, &x.min_closing_angle_margin_10, "rad"),
        ("(14) precision funnel", vi.funnel_14, &x.min_funnel_margin_14, "rad"),
        ("(18) obstacle margin ", vi.obstacle_18, &x.min_obstacle_margin_18, "m"),
    ] {
        let _ = writeln!(s, "  {label} {count:>8}   min margin {}", extreme(min, unit));
    }
    if vi.collisions() == 0 {
        let _ = writeln!(s, "  {collision_line}");
    }
    let _ = writeln!(
        s,
        "min clearance to the target {}; between steps (certified) {}",
        extreme(&x.min_clearance_target, "m"),
        extreme(&x.min_clearance_between_steps, "m")
    );
    let _ = writeln!(s, "min rho {}", extreme(&x.min_rho, "m"));
    let _ = writeln!(s, "max |e_alpha| after 10 s {}", extreme(&x.max_abs_e_alpha_after_10s, "rad"));
    final_lines(&mut s, v);
    fallback_lines(&mut s, v);
    model_lines(&mut s, v);
    if let Some(t) = &v.timing {
        timing_lines(&mut s, t);
    }
    if let Some(l) = &v.link {
        link_lines(&mut s, l);
    }
    fault_lines(&mut s, v);
    for e in &v.output_errors {
        let _ = writeln!(s, "OUTPUT NOT WRITTEN: {e} (every frame was still checked; the figures above cover the whole run)");
    }
    let _ = writeln!(s, "verdict: {}", v.verdict.to_uppercase());
    s
}

/// The last step's errors.
fn final_lines(s: &mut String, v: &Summary) {
    let fe = &v.final_errors;
    let list = |xs: &[f64]| xs.iter().map(|x| if x.is_finite() { format!("{x:+.2e}") } else { "-".into() }).collect::<Vec<_>>().join(" ");
    let _ = writeln!(s, "final (t = {:.2} s): e_rho [{}] m", fe.t, list(&fe.e_rho));
    let _ = writeln!(s, "                    e_alpha [{}] rad (leader: closing-angle error)", list(&fe.e_alpha));
}

/// What the world and the safety layer did instead of the nominal commands.
fn fallback_lines(s: &mut String, v: &Summary) {
    let fb = &v.fallbacks;
    let _ = writeln!(
        s,
        "fallbacks: world fallback {} robot-steps ({} outages), agent fallbacks {}; dropped messages {}",
        fb.world_stop_steps,
        fb.outages.len(),
        fb.agent_fallback_steps,
        json(&v.dropped_messages)
    );
    for (host, c) in &v.host_clocks {
        let ms = |ns: u64| ns as f64 / 1e6;
        let _ = writeln!(
            s,
            "host {host}: clock {:+.6} s against the world's host's (within {:.3} ms), {} exchanges over the heartbeat, round trip p50 {:.3} / max {:.3} ms",
            c.offset_ns as f64 / 1e9,
            ms(c.round_trip_ns) / 2.0,
            c.samples,
            ms(c.round_trip_p50_ns),
            ms(c.round_trip_max_ns)
        );
    }
    if fb.uncertified_hold_steps > 0 {
        let _ = writeln!(s, "UNCERTIFIED: {} robot-steps moved on held inputs (--fallback hold) that no safety certificate covered", fb.uncertified_hold_steps);
    }
    let sf = &v.safety;
    let c = &sf.max_change;
    let largest = if c.value > 0.0 && c.value.is_finite() && c.t.is_finite() {
        format!(", largest change {:.4} m/s at t = {:.2} s (robot {})", c.value, c.t, c.robot)
    } else {
        String::new()
    };
    let _ = writeln!(
        s,
        "safety filter: changed {} robot-steps (escapes found by the search {}, braked {}, of which on stale readings {}, input limits {}){largest}; sampled-data guard {}; proximity overflow {}",
        sf.filter_steps, sf.search_steps, sf.brake_steps, sf.stale_steps, sf.limit_steps, sf.guard_steps, sf.proximity_overflow_steps
    );
    if sf.stale_reading_steps > 0 {
        let _ =
            writeln!(s, "  stale readings (older than max_age when their command started, certified at their own age): {} robot-steps", sf.stale_reading_steps);
    }
}

/// The motor and sensor models, and what the estimators made of them.
fn model_lines(s: &mut String, v: &Summary) {
    if let Some(a) = &v.actuation {
        let limit = |x: Option<f64>, unit: &str| x.map_or("unlimited".to_string(), |l| format!("{l} {unit}"));
        let _ = writeln!(
            s,
            "actuation: lag {} s, acceleration {}, angular acceleration {}, wheel scale error up to {} (seed {})",
            json(&a.lag),
            limit(a.max_accel, "m/s^2"),
            limit(a.max_angular_accel, "rad/s^2"),
            json(&a.odometry_scale_error),
            a.seed
        );
    }
    if let Some(sensing) = &v.sensing {
        let (m, b) = (&sensing.model, &sensing.bounds);
        let _ = writeln!(
            s,
            "sensing: vectors off by at most {:.4} m + {:.4} of their length, compass by {:.4} rad; dropout {}, field of view {:.3} rad (seed {})",
            b.position, b.position_per_range, b.heading, m.dropout, m.field_of_view, m.seed
        );
        if m.proximity_dropout > 0.0 {
            let _ = writeln!(
                s,
                "  proximity sensor: each disc missing with probability {}; the safety layer remembers a disc over {} readings",
                m.proximity_dropout,
                b.missed_readings()
            );
        }
    }
    if let Some(e) = &v.estimation {
        let _ = writeln!(
            s,
            "estimation: the target tracks' mean normalised innovation squared {:.2} over {} robot-steps (about 2 when their model fits)",
            e.target_nis_mean, e.robot_steps
        );
    }
    if let Some(e) = &v.target_velocity_error {
        let _ = writeln!(
            s,
            "target velocity estimate: off the truth by {} m/s rms ({} after 10 s, at most {})",
            fixed(e.rms, 4),
            fixed(e.rms_after_10s, 4),
            extreme(&e.max_after_10s, "m/s")
        );
    }
}

/// Outages from ground truth and the launcher's kills, restarts and deaths.
fn fault_lines(s: &mut String, v: &Summary) {
    if !v.faults.is_empty() {
        let _ = writeln!(s, "faults (from ground truth): {} outage(s)", v.faults.len());
        for f in v.faults.iter().take(12) {
            let rec = f.recovery_seconds.map_or("not recovered".to_string(), |r| format!("recovered in {r:.2} s"));
            let _ = writeln!(
                s,
                "  robot {} on the world's fallback, steps {}-{} ({} steps), {}, collision robot-steps {}",
                f.robot, f.first_step, f.last_step, f.outage_steps, rec, f.collision_steps
            );
        }
        if v.faults.len() > 12 {
            let _ = writeln!(s, "  ... {} more in summary.json", v.faults.len() - 12);
        }
    }
    let events = &v.chaos_events;
    if !events.is_empty() {
        let kills = events.iter().filter(|e| e["event"] == "kill").count();
        let restarts = events.iter().filter(|e| e["event"] == "restart").count();
        let _ = writeln!(s, "chaos: {kills} kill(s), {restarts} restart(s) (chaos_events in summary.json)");
        for e in events.iter().filter(|e| crate::summary::is_death(e)) {
            let when = e["t"].as_f64().map_or_else(|| "?".to_string(), |t| format!("{t:.2}"));
            let _ = writeln!(s, "DIED: {} at t = {when} s: {}", e["process"].as_str().unwrap_or("?"), e["detail"].as_str().unwrap_or("?"));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::{ContactRecord, Estimation, SensingReport, SummaryBuilder};
    use enclose_common::RobotId;
    use enclose_truth::world_to_monitor::{RobotTiming, RunReport};

    /// A summary of a 10-step run of Section IV, written and shown from its file.
    fn base() -> Summary {
        let report = RunReport { mode: "in-process".into(), ..RunReport::default() };
        let mut s = SummaryBuilder::default().build(&enclose_truth::scenario::paper_section4(), &report);
        s.steps = 10;
        s
    }

    fn shown_from_file(s: &Summary) -> String {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("summary.json"), serde_json::to_string_pretty(s).unwrap()).unwrap();
        summary_text(dir.path()).unwrap().0
    }

    fn shown(collision_robots: u64) -> String {
        let mut s = base();
        s.verdict = if collision_robots > 0 { "fail" } else { "pass" }.into();
        s.violations.collision_robots = collision_robots;
        s.contacts = vec![ContactRecord { t: 1.5, robot: RobotId::nth(2), other: "obstacle 1".into(), clearance: -0.2, between_steps: true }];
        s.extremes.min_clearance_robots = Extreme { value: -0.2, t: 1.5, robot: 2 };
        s.safety.filter_steps = 7;
        s.safety.search_steps = 2;
        s.safety.brake_steps = 1;
        s.safety.stale_reading_steps = 3;
        s.safety.stale_steps = 1;
        s.safety.max_change = Extreme { value: 0.5, t: 1.0, robot: 3 };
        shown_from_file(&s)
    }

    #[test]
    fn collisions_come_first_and_the_safety_layer_is_reported() {
        let text = shown(12);
        let first = text.lines().position(|l| l.starts_with("COLLISIONS")).expect(&text);
        let violations = text.lines().position(|l| l.starts_with("violations")).unwrap();
        assert!(first < violations && text.contains("robot-robot 12"), "{text}");
        assert!(text.contains("  t = 1.5000 s: robot 2 touched obstacle 1 (between steps), clearance -0.2000 m"), "{text}");
        assert!(text.contains("safety filter: changed 7 robot-steps (escapes found by the search 2, braked 1, of which on stale readings 1, input limits 0), largest change 0.5000 m/s at t = 1.00 s (robot 3)"), "{text}");
        assert!(text.contains("  stale readings (older than max_age when their command started, certified at their own age): 3 robot-steps"), "{text}");
        assert!(!text.contains("sensing:"), "exact sensing says nothing");
        assert!(!text.contains("host "), "one host, no clocks");
        let clean = shown(0);
        assert!(!clean.contains("COLLISIONS") && clean.contains("  true collisions: robot-robot 0"), "{clean}");
    }

    #[test]
    fn a_run_that_never_reported_shows_what_is_unknown() {
        let mut s = base();
        s.wall_seconds = f64::NAN;
        s.fingerprint.clear();
        let text = shown_from_file(&s);
        assert!(text.contains("10 steps, 0.0 s simulated in an unknown wall time"), "{text}");
        assert!(text.contains("fingerprint: none"), "{text}");
        assert!(text.contains("min rho n/a"), "an extreme no step set: {text}");
    }

    #[test]
    fn a_run_with_noisy_sensors_says_what_they_may_be_off_by() {
        let mut s = base();
        let mut model = enclose_common::sensing::SensingSpec { dropout: 0.05, seed: 3, ..Default::default() };
        model.field_of_view = std::f64::consts::TAU;
        let bounds = enclose_common::sensing::SensingBounds { position: 0.0849, position_per_range: 0.0, heading: 0.03, may_miss: true, proximity_miss: 0.0 };
        s.sensing = Some(SensingReport { model, bounds });
        s.estimation = Some(Estimation { target_nis_mean: 2.125, robot_steps: 900 });
        let max_after_10s = crate::summary::Extreme { value: 0.25, t: 12.5, robot: 3 };
        s.target_velocity_error = Some(crate::summary::VelocityError { rms: 0.5, rms_after_10s: 0.0625, max_after_10s, robot_steps: 900 });
        let text = shown_from_file(&s);
        assert!(text.contains("target velocity estimate: off the truth by 0.5000 m/s rms (0.0625 after 10 s, at most "), "{text}");
        assert!(text.contains("estimation: the target tracks' mean normalised innovation squared 2.12 over 900 robot-steps"), "{text}");
        assert!(
            text.contains(
                "sensing: vectors off by at most 0.0849 m + 0.0000 of their length, compass by 0.0300 rad; dropout 0.05, field of view 6.283 rad (seed 3)"
            ),
            "{text}"
        );
    }

    #[test]
    fn each_host_s_clock_is_shown_with_its_error_bound() {
        let mut s = base();
        let c = enclose_common::msg::host_to_world::ClockReport {
            offset_ns: -5_000_120_976,
            round_trip_ns: 779_499,
            samples: 106,
            round_trip_p50_ns: 782_335,
            round_trip_max_ns: 2_813_951,
        };
        s.host_clocks.insert("b".into(), c);
        let text = shown_from_file(&s);
        let line =
            "host b: clock -5.000121 s against the world's host's (within 0.390 ms), 106 exchanges over the heartbeat, round trip p50 0.782 / max 2.814 ms";
        assert!(text.contains(line), "{line:?} not in\n{text}");
    }

    #[test]
    fn a_real_time_run_shows_latency_misses_and_tick_lateness() {
        let q = |p50: f64, p99: f64, max: f64| Quantiles { count: 10, p50, p99, max };
        let robot = |i: u32, misses: u64| RobotTiming {
            robot: i,
            commands_applied: 990,
            latency_ms: q(6.0, 9.0, 12.0),
            latency_wall_ms: q(1.5, 2.3, 3.0),
            deadline_misses: misses,
            periods: 1000,
            stale_commands: 0,
            first_command_s: Some(0.01),
        };
        let mut s = base();
        s.timing = Some(RealtimeTiming {
            speed: 4.0,
            control_period: 0.01,
            watchdog_periods: 5,
            tick_lateness_ms: q(0.2, 0.5, 5.8),
            latency_ms: q(6.4, 10.9, 24.8),
            latency_wall_ms: q(1.6, 2.4, 3.1),
            answer: Answer::Timer,
            robots: vec![robot(1, 10), robot(2, 30)],
            latency_histogram: Vec::new(),
        });
        let text = shown_from_file(&s);
        for line in [
            "real time at speed 4.0 (control period 0.01 s, agents answering on their timers): sensor-to-actuation latency p50 6.40 / p99 10.90 / max 24.80 ms (simulated), p50 1.60 / p99 2.40 / max 3.10 ms (wall)",
            "deadline misses 40 of 2000 robot-periods (2.0%), stale commands 0; world tick lateness p50 0.20 / p99 0.50 / max 5.80 ms (wall)",
            "robot 2: 990 commands, latency p50 6.00 / p99 9.00 / max 12.00 ms, wall p50 1.50 / p99 2.30 / max 3.00 ms, misses 30",
        ] {
            assert!(text.contains(line), "{line:?} not in\n{text}");
        }
        assert!(!shown(0).contains("real time"), "a lockstep run has no timing lines");
    }
}
