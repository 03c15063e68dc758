//! `enclose-monitor --row DIR`: one run as one line of named columns, tab-separated, from
//! its `summary.json` read as a [`Summary`]: what the figure scripts tabulate
//! (`scripts/safety.sh`, `rates.sh`, `noise.sh`, `realtime.sh`), so that they need no
//! parser of their own. `--row-header` prints the column names; `--row-format aligned`
//! pads each column to a fixed width instead, for a table read as it grows.

use crate::summary::Summary;
use std::path::Path;

/// The columns, in order: the run's name, contacts of each kind (robot-steps: robots,
/// obstacles, the target, and robot-intervals with a contact between two steps), the
/// smallest clearances to robots and to obstacles (m), what the safety filter did
/// (robot-steps changed, escapes found by the search, brakes, sampled-data guard), the
/// paper's constraints (robot-steps violating (6), (11), (10), (14), (18)), the verdict,
/// the wall time (s) and the fingerprint.
pub const COLUMNS: [&str; 17] = [
    "run",
    "coll_robots",
    "coll_obstacles",
    "coll_target",
    "coll_between",
    "clear_robots",
    "clear_obstacles",
    "filter",
    "escape",
    "brake",
    "guard",
    "v6",
    "v11",
    "v10",
    "v14",
    "v18",
    "verdict",
];

/// `--row-format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum RowFormat {
    /// Tab-separated cells.
    #[default]
    Tsv,
    /// Each cell padded to its column's width (the name left, numbers right).
    Aligned,
}

/// The columns after [`COLUMNS`].
const LAST: [&str; 2] = ["wall_s", "fingerprint"];

/// The width of column `k` in the aligned format.
fn width(k: usize) -> usize {
    match k {
        0 => 34,
        16 => 10,
        _ => COLUMNS.iter().chain(&LAST).nth(k).map_or(8, |c| c.len().max(7)),
    }
}

/// `cells` in `format`.
fn render(cells: &[String], format: RowFormat) -> String {
    match format {
        RowFormat::Tsv => cells.join("\t"),
        RowFormat::Aligned => {
            let pad = |(k, c): (usize, &String)| if k == 0 || k >= 16 { format!("{c:<w$}", w = width(k)) } else { format!("{c:>w$}", w = width(k)) };
            cells.iter().enumerate().map(pad).collect::<Vec<_>>().join(" ").trim_end().to_string()
        }
    }
}

/// The header line.
pub fn header(format: RowFormat) -> String {
    let cells: Vec<String> = COLUMNS.iter().chain(&LAST).map(|c| c.to_string()).collect();
    render(&cells, format)
}

/// A clearance with 3 decimals; `inf` where there was nothing to be near.
fn metres(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "inf".to_string()
    }
}

/// The row of `summary`, named `name`.
pub fn row(name: &str, s: &Summary, format: RowFormat) -> String {
    let (v, x, f) = (&s.violations, &s.extremes, &s.safety);
    let cells = [
        name.replace(['\t', '\n'], " "),
        v.collision_robots.to_string(),
        v.collision_obstacles.to_string(),
        v.collision_target.to_string(),
        v.collision_between_steps.to_string(),
        metres(x.min_clearance_robots.value),
        metres(x.min_clearance_obstacles.value),
        f.filter_steps.to_string(),
        f.search_steps.to_string(),
        f.brake_steps.to_string(),
        f.guard_steps.to_string(),
        v.distance_6.to_string(),
        v.angle_11.to_string(),
        v.closing_angle_10.to_string(),
        v.funnel_14.to_string(),
        v.obstacle_18.to_string(),
        s.verdict.clone(),
        if s.wall_seconds.is_finite() { format!("{:.1}", s.wall_seconds) } else { "nan".to_string() },
        s.fingerprint.clone(),
    ];
    render(&cells, format)
}

/// The row of the run in `dir` (named `name`); or, as the error, a row saying why there
/// is none (a run that wrote no summary is a row of the table too, and the caller fails).
pub fn row_of(name: &str, dir: &Path, format: RowFormat) -> Result<String, String> {
    match crate::summary_file::read(dir) {
        Ok(s) => Ok(row(name, &s, format)),
        Err(e) => Err(render(&[name.replace(['\t', '\n'], " "), format!("no summary: {e}")], format)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::SummaryBuilder;
    use enclose_truth::world_to_monitor::RunReport;

    #[test]
    fn a_row_has_a_cell_per_column_in_both_formats_and_a_missing_summary_is_a_row() {
        let mut s = SummaryBuilder::default().build(&enclose_truth::scenario::paper_section4(), &RunReport::default());
        s.violations.collision_target = 3;
        s.fingerprint = "abc".into();
        let tsv = row("a\tb", &s, RowFormat::Tsv);
        let cells: Vec<&str> = tsv.split('\t').collect();
        let names: Vec<String> = header(RowFormat::Tsv).split('\t').map(String::from).collect();
        assert_eq!(cells.len(), names.len(), "{tsv}");
        let at = |name: &str| cells[names.iter().position(|n| n == name).unwrap()];
        assert_eq!((at("run"), at("coll_target"), at("fingerprint"), at("clear_robots")), ("a b", "3", "abc", "inf"));
        let aligned = row("paper", &s, RowFormat::Aligned);
        assert_eq!(aligned.split_whitespace().count(), names.len(), "{aligned}");
        assert_eq!(header(RowFormat::Aligned).split_whitespace().count(), names.len());
        let dir = tempfile::tempdir().unwrap();
        let none = row_of("gone", dir.path(), RowFormat::Tsv).unwrap_err();
        assert!(none.starts_with("gone\tno summary: "), "{none}");
    }
}
