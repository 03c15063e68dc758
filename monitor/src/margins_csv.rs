//! `margins.csv`: one row per robot at every sampled step.

use crate::checks::RobotMargins;
use enclose_common::msg::world_to_monitor::Frame;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Column names of `margins.csv`, in order.
pub const COLUMNS: [&str; 19] = [
    "t", "robot", "x", "y", "theta", "rho", "e_rho", "alpha", "e_alpha", "funnel_lo", "funnel_hi",
    "obstacle_margin", "clearance_robots", "clearance_obstacles", "v", "omega", "world_fallback", "agent_status",
    "step",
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
    /// Creates (or appends to) `path`; a header row is written only into a new file.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let fresh = !path.exists() || std::fs::metadata(path)?.len() == 0;
        let file = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
        let mut out = csv::WriterBuilder::new().has_headers(false).from_writer(BufWriter::new(file));
        if fresh {
            out.write_record(COLUMNS)?;
        }
        Ok(Self { out })
    }

    /// Writes one row per robot. Angle columns are empty for the leader, which carries
    /// no angle constraint.
    pub fn write(&mut self, frame: &Frame, margins: &[RobotMargins], leader: usize) -> std::io::Result<()> {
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
                frame.header.step.to_string(),
            ])?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// Length of the file with every row so far written out.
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
