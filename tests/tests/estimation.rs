//! Whole runs, in-process, of the paper's law on noisy sensors: it plans from the agent's
//! tracks (the target's, the neighbour's, the obstacles'), not from the raw readings, and
//! its estimate of the target's velocity is the target track's, not the observer (25)'s
//! difference of noisy positions (off by about 30 m/s rms at 5 mm of noise).

use enclose_tests::in_process_summary;
use enclose_truth::scenario::paper_section4;

/// Section IV, 12 s, at the paper's 1e-4 s step: 5 mm of position noise per component,
/// or 5% of the target, neighbour and obstacle readings missing. The target's velocity
/// is estimated within centimetres per second, no agent falls back (a missed target is
/// predicted on), and the paper's constraints hold.
#[test]
fn the_papers_law_on_noisy_or_missing_readings_keeps_its_constraints() {
    for (what, noise, dropout) in [("5 mm of noise", 0.005, 0.0), ("5% dropout", 0.0, 0.05)] {
        let mut s = paper_section4();
        s.duration = 12.0;
        s.sensing.position_noise = noise;
        s.sensing.dropout = dropout;
        s.sensing.seed = 5;
        let v = in_process_summary(&s, None);
        let e = v.target_velocity_error.as_ref().expect("the estimates were compared with the truth");
        assert!(e.robot_steps > 0 && e.rms_after_10s < 0.02, "{what}: {e:?}");
        assert_eq!(v.fallbacks.agent_fallback_steps, 0, "{what}: {:?}", v.fallbacks);
        assert!(v.violations.paper_constraints_hold() && v.violations.collisions() == 0, "{what}: {:?}", v.violations);
        assert!(v.estimation.is_some_and(|x| x.robot_steps > 0), "{what}: the tracks ran");
    }
}
