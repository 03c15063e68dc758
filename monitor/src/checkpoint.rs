//! The monitor's checkpoint (`monitor-state.bin`): what it has folded into the summary so
//! far, so that a monitor restarted after a kill resumes the same run's summary instead
//! of starting over. Written atomically (temporary file, then rename).

use crate::summary::SummaryBuilder;
use enclose_common::msg::codec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of the checkpoint in the run directory.
pub const FILE: &str = "monitor-state.bin";

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Checkpoint {
    run: String,
    scenario_toml: String,
    summary: SummaryBuilder,
}

fn path(dir: &Path) -> PathBuf {
    dir.join(FILE)
}

/// Saves the summary state of run `run`.
pub fn save(dir: &Path, run: &str, scenario_toml: &str, summary: &SummaryBuilder) -> std::io::Result<()> {
    let c = Checkpoint { run: run.to_string(), scenario_toml: scenario_toml.to_string(), summary: summary.clone() };
    let bytes = codec::encode("monitor checkpoint", &c).map_err(std::io::Error::other)?;
    enclose_common::files::write_atomically(&path(dir), bytes)
}

/// The saved state, if `dir` holds a checkpoint of this very run and scenario (of `n`
/// robots) that is whole.
pub fn load(dir: &Path, run: &str, scenario_toml: &str, n: usize) -> Option<SummaryBuilder> {
    let bytes = std::fs::read(path(dir)).ok()?;
    match codec::decode::<Checkpoint>("monitor checkpoint", &bytes) {
        Ok(c) if c.run == run && c.scenario_toml == scenario_toml && c.summary.is_consistent(n) => Some(c.summary),
        Ok(c) if c.run == run && c.scenario_toml == scenario_toml => {
            tracing::warn!("ignoring {}: its state does not fit a run of {n} robots", path(dir).display());
            None
        }
        Ok(_) => None,
        Err(e) => {
            tracing::warn!("ignoring {}: {e}", path(dir).display());
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::between_steps::{Contact, IntervalReport};
    use crate::checks::Other;
    use enclose_common::RobotId;
    use enclose_truth::scenario::paper_section4;
    use enclose_truth::world_to_monitor::RunReport;

    #[test]
    fn the_contacts_and_the_between_step_figures_survive_a_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let mut b = SummaryBuilder::default();
        b.step_contact(0.5, RobotId::nth(2), Other::Target, -0.1);
        let mut r = IntervalReport { checked: true, bisected: 1, evaluations: 9, robots_in_contact: 1, ..IntervalReport::default() };
        r.contacts.push(Contact { t: 0.55, robot: RobotId::nth(3), other: Other::Obstacle(1), clearance: -0.2, unresolved: false });
        r.lowest = crate::summary::Extreme { value: -0.25, t: 0.55, robot: 3 };
        b.add_between(&r);
        save(dir.path(), "r", "toml", &b).unwrap();
        let loaded = load(dir.path(), "r", "toml", 5).expect("the checkpoint loads");
        let (s, report) = (paper_section4(), RunReport::default());
        let (want, got) = (b.build(&s, &report), loaded.build(&s, &report));
        assert_eq!(got.contacts.len(), 2);
        assert_eq!((got.violations.collision_between_steps, got.between_steps.evaluations), (1, 9));
        // NaN times keep the summaries from comparing equal: compare their JSON.
        assert_eq!(serde_json::to_string(&got).unwrap(), serde_json::to_string(&want).unwrap());
    }
}
