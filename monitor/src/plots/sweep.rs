//! A sweep: many runs of one scenario and law at settings in order (noise levels, motor
//! lags), and one figure of how often each of the paper's constraints was violated and
//! how often discs touched, against the setting (`enclose-monitor --sweep-plot`).

use crate::summary::Summary;
use crate::summary_file::{self, SummaryFileError};
use std::path::PathBuf;

/// What the figure plots of one run (robot-steps; contacts: robot-steps at the steps plus
/// robot-intervals between them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SweepCounts {
    pub distance_6: u64,
    pub angle_11: u64,
    pub closing_angle_10: u64,
    pub funnel_14: u64,
    pub obstacle_18: u64,
    pub contacts: u64,
}

impl SweepCounts {
    pub fn of(s: &Summary) -> Self {
        let v = &s.violations;
        SweepCounts {
            distance_6: v.distance_6,
            angle_11: v.angle_11,
            closing_angle_10: v.closing_angle_10,
            funnel_14: v.funnel_14,
            obstacle_18: v.obstacle_18,
            contacts: v.collisions(),
        }
    }

    /// Every series with its legend, in the figure's order.
    pub fn series(&self) -> [(&'static str, u64); 6] {
        [
            ("(6) distance", self.distance_6),
            ("(11) included angle", self.angle_11),
            ("(10) closing angle", self.closing_angle_10),
            ("(14) funnel", self.funnel_14),
            ("(18) obstacle", self.obstacle_18),
            ("contacts", self.contacts),
        ]
    }
}

/// One run of the sweep: its setting's label and its counts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepPoint {
    pub label: String,
    pub counts: SweepCounts,
    /// Whether the run's verdict was pass.
    pub pass: bool,
}

/// The runs of a sweep, in the order of their settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sweep {
    pub title: String,
    pub points: Vec<SweepPoint>,
}

impl Sweep {
    /// Reads the summaries of `runs` (`(label, run directory)`, in order).
    pub fn read(title: &str, runs: &[(String, PathBuf)]) -> Result<Self, SummaryFileError> {
        let points = runs
            .iter()
            .map(|(label, dir)| {
                let s = summary_file::read(dir)?;
                Ok(SweepPoint { label: label.clone(), counts: SweepCounts::of(&s), pass: s.verdict == "pass" })
            })
            .collect::<Result<_, SummaryFileError>>()?;
        Ok(Sweep { title: title.to_string(), points })
    }
}

/// One `LABEL=RUN_DIR` of the command line.
pub fn parse_run(text: &str) -> Result<(String, PathBuf), String> {
    match text.split_once('=') {
        Some((label, dir)) if !label.is_empty() && !dir.is_empty() => Ok((label.to_string(), PathBuf::from(dir))),
        _ => Err(format!("'{text}' is not LABEL=RUN_DIR (a label, '=', a run directory)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_is_a_label_and_a_directory() {
        assert_eq!(parse_run("pos 0.02=runs/a=b"), Ok(("pos 0.02".to_string(), PathBuf::from("runs/a=b"))));
        for bad in ["runs/a", "=runs/a", "exact="] {
            assert!(parse_run(bad).unwrap_err().contains("is not LABEL=RUN_DIR"), "{bad}");
        }
    }
}
