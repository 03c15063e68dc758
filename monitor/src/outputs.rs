//! What the monitor does when it cannot write an output (a full disk, a file made
//! read-only): it says so once, stops writing that output, and keeps checking every
//! frame, so that `summary.json`, over every step, still comes out; a small reserve of
//! disk space taken at the start is given back just before the summary is written.

use std::path::{Path, PathBuf};

/// Bytes kept in reserve for `summary.json` (a summary with its 100 contacts and every
/// fault is some tens of kB).
const RESERVE_BYTES: usize = 256 * 1024;

/// The reserve's name in the run directory.
const RESERVE: &str = ".summary-reserve";

/// The outputs that failed and why.
#[derive(Debug, Default)]
pub struct OutputFaults {
    /// One line per output that failed: its path and the error.
    pub errors: Vec<String>,
    failed: Vec<&'static str>,
}

impl OutputFaults {
    /// Whether `output` (a file name of the run directory) is still written.
    pub fn writes(&self, output: &str) -> bool {
        !self.failed.contains(&output)
    }

    /// Records that writing `output` in `dir` failed with `error` (said once, at error
    /// level); the output is not written again.
    pub fn failed(&mut self, dir: &Path, output: &'static str, error: &std::io::Error) {
        if self.failed.contains(&output) {
            return;
        }
        let line = format!("{}: {error}", dir.join(output).display());
        tracing::error!(output, %error, "an output cannot be written: the monitor goes on checking without it");
        // (stderr may be a file on the same full disk: the line may be lost.)
        enclose_common::errln!("enclose-monitor: {line}: not written from here on; every frame is still checked");
        self.failed.push(output);
        self.errors.push(line);
    }
}

/// Takes the reserve in `dir` (best effort: without it the summary is written all the
/// same if there is room).
pub fn reserve(dir: &Path) {
    let _ = std::fs::write(dir.join(RESERVE), vec![0u8; RESERVE_BYTES]);
}

/// Gives the reserve in `dir` back.
pub fn release(dir: &Path) -> PathBuf {
    let path = dir.join(RESERVE);
    let _ = std::fs::remove_file(&path);
    path
}
