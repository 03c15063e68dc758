//! Timing of every step: each process keeps one in-memory HdrHistogram per hop (in ns),
//! records every step into it, and at the end writes them into
//! `<run dir>/timing/<process>.hlog`, an HdrHistogram interval log (one histogram per
//! hop, tagged with the hop's name), readable by the HdrHistogram tools as well as by
//! [`read_log`]. `enclose-monitor --latency` merges the logs of a run.
//!
//! Recording costs one clock read per hop end and an append to a small buffer, folded
//! into the histograms every [`PENDING`] values: a histogram of 1 ns .. 60 s at 3 digits
//! is about 200 KB, and a record straight into it costs a cache and TLB miss whenever
//! the process runs cold (hundreds of agents taking turns on a core). The overhead is
//! measured by `scripts/timing.sh` (with and without `--no-timing`).

use hdrhistogram::serialization::interval_log::{IntervalLogIterator, IntervalLogWriterBuilder, LogEntry, Tag};
use hdrhistogram::serialization::{Deserializer, V2Serializer};
use hdrhistogram::Histogram;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// Largest value a hop histogram holds (ns): one minute. Longer values are recorded as this.
pub const MAX_NS: u64 = 60_000_000_000;

/// Significant decimal digits of the histograms.
const DIGITS: u8 = 3;

/// Values buffered before they are folded into the histograms.
pub const PENDING: usize = 512;

/// Errors of writing or reading a timing log.
#[derive(Debug, thiserror::Error)]
pub enum TimingError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {what}")]
    Format { path: PathBuf, what: String },
}

/// One process's histograms, one per hop, in the order of the names given to [`Hops::new`].
#[derive(Debug, Clone)]
pub struct Hops {
    names: Vec<&'static str>,
    hists: Vec<Histogram<u64>>,
    /// Recorded, not yet folded in: (hop, ns).
    pending: Vec<(usize, u64)>,
    started: SystemTime,
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, MAX_NS, DIGITS).expect("1 ns .. 60 s at 3 digits is a valid histogram")
}

impl Hops {
    /// Empty histograms for the hops `names`.
    pub fn new(names: &[&'static str]) -> Self {
        let hists = names.iter().map(|_| histogram()).collect();
        Self { names: names.to_vec(), hists, pending: Vec::with_capacity(PENDING), started: SystemTime::now() }
    }

    /// Records `ns` nanoseconds for hop `hop` (its index in the names). A value beyond
    /// [`MAX_NS`] counts as `MAX_NS`, zero as 1 ns.
    #[inline]
    pub fn record(&mut self, hop: usize, ns: u64) {
        self.pending.push((hop, ns));
        if self.pending.len() == PENDING {
            self.fold();
        }
    }

    /// Folds the buffered values into the histograms.
    fn fold(&mut self) {
        for (hop, ns) in self.pending.drain(..) {
            self.hists[hop].saturating_record(ns.clamp(1, MAX_NS));
        }
    }

    /// Records the time since `since` for hop `hop` and returns now (the start of the
    /// next hop).
    #[inline]
    pub fn lap(&mut self, hop: usize, since: Instant) -> Instant {
        let now = Instant::now();
        self.record(hop, now.duration_since(since).as_nanos() as u64);
        now
    }

    /// The histogram of hop `name`, with every value recorded so far.
    pub fn get(&mut self, name: &str) -> Option<&Histogram<u64>> {
        self.fold();
        self.names.iter().position(|n| *n == name).map(|i| &self.hists[i])
    }

    /// Writes the histograms into `<run_dir>/timing/<process>.hlog` and returns its path.
    /// A process started again in the same run (a restarted agent or world) writes
    /// `<process>.2.hlog`, `.3`, ...: no earlier log is replaced.
    pub fn write(&mut self, run_dir: &Path, process: &str) -> Result<PathBuf, TimingError> {
        self.fold();
        let dir = run_dir.join("timing");
        let tmp = dir.join(format!(".{process}.{}.tmp", std::process::id()));
        let io = |source| TimingError::Io { path: tmp.clone(), source };
        std::fs::create_dir_all(&dir).map_err(io)?;
        let mut bytes = Vec::new();
        let mut serializer = V2Serializer::new();
        let span = SystemTime::now().duration_since(self.started).unwrap_or_default();
        let start = self.started.duration_since(SystemTime::UNIX_EPOCH).unwrap_or_default();
        {
            let mut log = IntervalLogWriterBuilder::new()
                .add_comment(&format!("enclose timing of {process}: one histogram per hop, values in ns"))
                .with_start_time(self.started)
                .begin_log_with(&mut bytes, &mut serializer)
                .map_err(io)?;
            for (name, h) in self.names.iter().zip(&self.hists) {
                let bad = |what| TimingError::Format { path: tmp.clone(), what };
                let tag = Tag::new(name).ok_or_else(|| bad(format!("hop name {name:?} is no valid tag")))?;
                log.write_histogram(h, start, span, Some(tag)).map_err(|e| bad(format!("writing hop {name}: {e}")))?;
            }
        }
        std::fs::write(&tmp, &bytes).map_err(io)?;
        // A hard link fails on an existing name: the first free one is taken atomically.
        let mut k = 1;
        let path = loop {
            let path = dir.join(if k == 1 { format!("{process}.hlog") } else { format!("{process}.{k}.hlog") });
            match std::fs::hard_link(&tmp, &path) {
                Ok(()) => break path,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && k < 10_000 => k += 1,
                Err(source) => return Err(TimingError::Io { path, source }),
            }
        };
        std::fs::remove_file(&tmp).map_err(io)?;
        Ok(path)
    }
}

/// The hop histograms of one timing log, in the order written.
pub fn read_log(path: &Path) -> Result<Vec<(String, Histogram<u64>)>, TimingError> {
    use base64::Engine;
    let bytes = std::fs::read(path).map_err(|source| TimingError::Io { path: path.to_path_buf(), source })?;
    let bad = |what: String| TimingError::Format { path: path.to_path_buf(), what };
    let mut out = Vec::new();
    let mut deserializer = Deserializer::new();
    for entry in IntervalLogIterator::new(&bytes) {
        let LogEntry::Interval(h) = entry.map_err(|e| bad(format!("not an HdrHistogram interval log: {e:?}")))? else { continue };
        let name = h.tag().map(|t| t.as_str().to_string()).ok_or_else(|| bad("a histogram without a hop tag".into()))?;
        let raw = base64::engine::general_purpose::STANDARD.decode(h.encoded_histogram()).map_err(|e| bad(format!("hop {name}: {e}")))?;
        let hist: Histogram<u64> = deserializer.deserialize(&mut raw.as_slice()).map_err(|e| bad(format!("hop {name}: {e:?}")))?;
        out.push((name, hist));
    }
    Ok(out)
}

/// Nanoseconds of `d`, saturating.
pub fn ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_reads_back_as_written() {
        let mut hops = Hops::new(&["sense", "round_trip"]);
        for k in 1..=1000u64 {
            hops.record(0, 1000 * k);
            hops.record(1, 50_000 + k);
        }
        hops.record(1, u64::MAX); // saturates at MAX_NS
        let dir = tempfile::tempdir().unwrap();
        let path = hops.write(dir.path(), "world").unwrap();
        assert_eq!(path, dir.path().join("timing/world.hlog"));
        let back = read_log(&path).unwrap();
        assert_eq!(back.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(), ["sense", "round_trip"]);
        assert_eq!(back[0].1.len(), 1000);
        assert_eq!(back[1].1.len(), 1001);
        assert!(back[1].1.equivalent(back[1].1.max(), MAX_NS));
        let p50 = back[0].1.value_at_quantile(0.5);
        assert!(back[0].1.equivalent(p50, 500_000), "p50 {p50}");
        assert_eq!(&back[0].1, hops.get("sense").unwrap());
        let again = hops.write(dir.path(), "world").unwrap();
        assert_eq!(again, dir.path().join("timing/world.2.hlog"), "a second log never replaces the first");
        assert_eq!(std::fs::read_dir(dir.path().join("timing")).unwrap().count(), 2, "no temporary file is left");
    }

    #[test]
    fn a_file_that_is_no_log_is_refused_with_its_path() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.hlog");
        std::fs::write(&path, "#[StartTime: 1 (seconds since epoch)]\nTag=sense,0.0,1.0,1.0,@@notbase64\n").unwrap();
        let e = read_log(&path).unwrap_err().to_string();
        assert!(e.contains("x.hlog"), "{e}");
        let missing = read_log(&dir.path().join("none.hlog")).unwrap_err().to_string();
        assert!(missing.contains("none.hlog"), "{missing}");
    }
}
