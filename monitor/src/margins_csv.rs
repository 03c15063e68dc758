//! `margins.csv`: one row per robot at every sampled step.

use crate::checks::RobotMargins;
use enclose_common::msg::agent_to_world::status;
use enclose_common::RobotId;
use enclose_truth::world_to_monitor::Frame;
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::Path;

/// Column names of `margins.csv`, in order.
pub const COLUMNS: [&str; 23] = [
    "t",
    "robot",
    "x",
    "y",
    "theta",
    "rho",
    "e_rho",
    "alpha",
    "e_alpha",
    "funnel_lo",
    "funnel_hi",
    "obstacle_margin",
    "clearance_robots",
    "clearance_obstacles",
    "v",
    "omega",
    "world_fallback",
    "agent_status",
    "safety",
    "step",
    "vhat_x",
    "vhat_y",
    "vhat_error",
];

/// Writer of `margins.csv`.
pub struct MarginsCsv {
    out: csv::Writer<BufWriter<File>>,
}

fn cell(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x}")
    }
}

impl MarginsCsv {
    /// Creates (or appends to) `path`; a header row is written only into a new file. A
    /// row a killed monitor left half-written is cut off first, so that every line of the
    /// file stays a whole row.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let mut file = std::fs::OpenOptions::new().create(true).read(true).append(true).open(path)?;
        let mut text = Vec::new();
        file.read_to_end(&mut text)?;
        let keep = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        if keep < text.len() {
            file.set_len(keep as u64)?;
        }
        let mut out = csv::WriterBuilder::new().has_headers(false).from_writer(BufWriter::new(file));
        if keep == 0 {
            out.write_record(COLUMNS)?;
        }
        Ok(Self { out })
    }

    /// Writes one row per robot and flushes them (rows come every `--csv-interval` s of
    /// the run, so a killed monitor loses at most the rows in flight). Angle columns are
    /// empty for the leader, which carries no angle constraint.
    pub fn write(&mut self, frame: &Frame, margins: &[RobotMargins], leader: RobotId) -> std::io::Result<()> {
        for (m, r) in margins.iter().zip(&frame.robots) {
            let follower = m.robot != leader;
            let angle = |x: f64| if follower { cell(x) } else { String::new() };
            self.out.write_record([
                cell(frame.header.time),
                m.robot.to_string(),
                cell(r.pose[0]),
                cell(r.pose[1]),
                cell(r.pose[2]),
                cell(m.rho),
                cell(m.e_rho),
                angle(m.alpha),
                angle(m.e_alpha),
                angle(m.funnel_lo),
                angle(m.funnel_hi),
                cell(m.obstacle_margin),
                cell(m.clearance_robots),
                cell(m.clearance_obstacles),
                cell(r.v),
                cell(r.omega),
                r.fallback.to_string(),
                r.diagnostics.status.to_string(),
                ((r.diagnostics.status & status::SAFETY_CHANGED != 0) as u8).to_string(),
                frame.header.step.to_string(),
                cell(m.vhat[0]),
                cell(m.vhat[1]),
                cell(m.vhat_error),
            ])?;
        }
        self.out.flush()
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// Length of the file with every row so far written out.
    // A byte length that flushes first and can fail; an `is_empty` would have no use.
    #[allow(clippy::len_without_is_empty)]
    pub fn len(&mut self) -> std::io::Result<u64> {
        self.out.flush()?;
        Ok(self.out.get_ref().get_ref().metadata()?.len())
    }

    /// Cuts the file back to `len` bytes (a length [`MarginsCsv::len`] returned): the
    /// rows of a world that was lost and resumed from an earlier snapshot go.
    pub fn truncate(&mut self, len: u64) -> std::io::Result<()> {
        self.out.flush()?;
        // Appends go to the end of the file, wherever that now is.
        self.out.get_ref().get_ref().set_len(len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn a_half_written_row_is_cut_off_before_rows_are_appended() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("margins.csv");
        let mut frame = Frame { header: Default::default(), robots: vec![Default::default(); 5] };
        frame.header.robot_count = 5;
        for (i, r) in frame.robots.iter_mut().enumerate() {
            r.pose = [3.0 * (i as f64).cos(), 3.0 * (i as f64).sin(), 0.0];
        }
        let mut margins = Vec::new();
        crate::checks::Checker::new(&enclose_truth::scenario::paper_section4()).check(&frame, &mut margins);
        MarginsCsv::create(&path).unwrap().write(&frame, &margins, RobotId::nth(5)).unwrap();
        let whole = std::fs::read_to_string(&path).unwrap();
        assert_eq!(whole.lines().count(), 6, "header and a row per robot, flushed as written: {whole}");
        std::fs::OpenOptions::new().append(true).open(&path).unwrap().write_all(b"0.1,1,999.25").unwrap();
        MarginsCsv::create(&path).unwrap().write(&frame, &margins, RobotId::nth(5)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut rows = csv::Reader::from_path(&path).unwrap();
        assert_eq!(rows.records().map(|r| r.unwrap().len()).collect::<Vec<_>>(), vec![COLUMNS.len(); 10], "{text}");
        assert!(text.starts_with(&whole) && !text.contains("999.25"), "{text}");
    }
}
