//! `record.bin`: the run's ground-truth frames, append-only.
//!
//! Layout: the 8 magic bytes `ENCLREC4`, then entries, each a little-endian `u32` byte
//! length followed by that many bytes of one bincode-encoded [`Entry`] (standard config,
//! see `enclose_common::msg::codec`). The first entry is [`Entry::Start`]. Entries are
//! flushed as they are written, so a killed monitor loses at most the entry in flight;
//! [`read_record`] stops cleanly at a truncated tail and says so, and a new writer cuts
//! such a tail off before it appends, so the file stays readable after any kill.

use enclose_common::msg::codec::{self, CodecError};
use enclose_truth::world_to_monitor::{Frame, RunReport};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::Path;

/// File magic of `record.bin`.
pub const MAGIC: &[u8; 8] = b"ENCLREC4";

/// One entry of `record.bin`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Entry {
    /// Written when a monitor starts writing: the scenario as TOML, the step and the
    /// decimation (every `every`-th step is recorded).
    Start { scenario_toml: String, step: f64, every: u64 },
    /// A ground-truth frame.
    Frame(Box<Frame>),
    /// The world's end-of-run report.
    End(Box<RunReport>),
    /// A restarted world resumed the run from its snapshot at `step`: the frames of
    /// `step` and later written before this entry belong to the lost world and are
    /// superseded by those that follow.
    Resumed { step: u64 },
}

/// Appends entries to `record.bin`.
pub struct RecordWriter {
    out: BufWriter<File>,
    cut_tail: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a record file of this version of enclose (bad magic: its first 8 bytes are {found:?}, not {:?}; a record of another version cannot be read by this one)", String::from_utf8_lossy(MAGIC))]
    Magic { path: String, found: String },
    #[error("{path}: entry {index}: {source}")]
    Decode { path: String, index: usize, source: CodecError },
}

/// The whole entries after the magic at the start of `bytes`, each without its length
/// prefix; a last entry cut short (a write interrupted by a kill) is left out.
fn whole_entries(bytes: &[u8]) -> impl Iterator<Item = &[u8]> {
    let mut at = MAGIC.len();
    std::iter::from_fn(move || {
        let prefix: [u8; 4] = bytes.get(at..at + 4)?.try_into().ok()?;
        let body = bytes.get(at + 4..at + 4 + u32::from_le_bytes(prefix) as usize)?;
        at += 4 + body.len();
        Some(body)
    })
}

impl RecordWriter {
    /// Opens `path` for appending, writing the magic into a new file. What a killed
    /// writer left of the entry it was writing is cut off first, so that appended entries
    /// stay readable ([`RecordWriter::cut_tail`] says how many bytes went). A file that
    /// is not a record is refused, not overwritten.
    pub fn open(path: &Path) -> std::io::Result<Self> {
        let mut file = std::fs::OpenOptions::new().create(true).read(true).append(true).open(path)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)?;
        let keep = if bytes.len() < MAGIC.len() && MAGIC.starts_with(&bytes) {
            0
        } else if bytes.starts_with(MAGIC) {
            MAGIC.len() + whole_entries(&bytes).map(|e| 4 + e.len()).sum::<usize>()
        } else {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "not a record file of this version (bad magic: its first 8 bytes are {:?}, not {:?})",
                    String::from_utf8_lossy(&bytes[..bytes.len().min(MAGIC.len())]),
                    String::from_utf8_lossy(MAGIC)
                ),
            ));
        };
        if keep < bytes.len() {
            file.set_len(keep as u64)?;
        }
        let mut out = BufWriter::new(file);
        if keep == 0 {
            out.write_all(MAGIC)?;
        }
        Ok(Self { out, cut_tail: bytes.len() - keep })
    }

    /// Bytes of a partial entry that [`RecordWriter::open`] cut off the end of the file.
    pub fn cut_tail(&self) -> usize {
        self.cut_tail
    }

    /// Appends one entry and flushes it to the file.
    pub fn append(&mut self, entry: &Entry) -> std::io::Result<()> {
        let bytes = codec::encode("record entry", entry).map_err(std::io::Error::other)?;
        self.out.write_all(&(bytes.len() as u32).to_le_bytes())?;
        self.out.write_all(&bytes)?;
        self.out.flush()
    }
}

/// What [`read_record`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    pub entries: Vec<Entry>,
    /// Bytes at the end that did not form a whole entry (a write cut by a kill).
    pub truncated_tail: usize,
}

impl Record {
    /// The frames of the run as it stands: a [`Entry::Resumed`] supersedes the frames of
    /// its step and later recorded before it.
    pub fn effective_frames(&self) -> Vec<&Frame> {
        let mut frames: Vec<&Frame> = Vec::new();
        for e in &self.entries {
            match e {
                Entry::Frame(f) => frames.push(f),
                Entry::Resumed { step } => frames.retain(|f| f.header.step < *step),
                _ => {}
            }
        }
        frames
    }
}

/// Reads a whole `record.bin`.
pub fn read_record(path: &Path) -> Result<Record, RecordError> {
    let io = |source| RecordError::Io { path: path.display().to_string(), source };
    let mut bytes = Vec::new();
    File::open(path).and_then(|mut f| f.read_to_end(&mut bytes)).map_err(io)?;
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        let found = String::from_utf8_lossy(&bytes[..bytes.len().min(MAGIC.len())]).into_owned();
        return Err(RecordError::Magic { path: path.display().to_string(), found });
    }
    let mut at = MAGIC.len();
    let mut entries = Vec::new();
    for body in whole_entries(&bytes) {
        let entry =
            codec::decode("record entry", body).map_err(|source| RecordError::Decode { path: path.display().to_string(), index: entries.len(), source })?;
        entries.push(entry);
        at += 4 + body.len();
    }
    Ok(Record { entries, truncated_tail: bytes.len() - at })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_truncated_tail() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("record.bin");
        let mut w = RecordWriter::open(&path).unwrap();
        let start = Entry::Start { scenario_toml: "x".into(), step: 1e-4, every: 10 };
        w.append(&start).unwrap();
        drop(w);
        let mut w = RecordWriter::open(&path).unwrap();
        let end = Entry::End(Box::new(RunReport { steps: 3, fingerprint: "ab".into(), mode: "test".into(), ..RunReport::default() }));
        w.append(&end).unwrap();
        let r = read_record(&path).unwrap();
        assert_eq!(r.entries, vec![start.clone(), end]);
        assert_eq!(r.truncated_tail, 0);
        // A kill in the middle of a write leaves a partial entry: the rest stays readable.
        let mut f = std::fs::OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(&[200, 0, 0, 0, 1, 2]).unwrap();
        let r = read_record(&path).unwrap();
        assert_eq!(r.entries.len(), 2);
        assert_eq!(r.truncated_tail, 6);
    }

    #[test]
    fn a_new_writer_cuts_a_partial_entry_off_before_it_appends() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("record.bin");
        let start = Entry::Start { scenario_toml: "x".into(), step: 1e-4, every: 10 };
        RecordWriter::open(&path).unwrap().append(&start).unwrap();
        let whole = std::fs::metadata(&path).unwrap().len();
        // A kill cut a write short: the length prefix says 200 bytes, 2 are there.
        std::fs::OpenOptions::new().append(true).open(&path).unwrap().write_all(&[200, 0, 0, 0, 1, 2]).unwrap();
        let mut w = RecordWriter::open(&path).unwrap();
        assert_eq!(w.cut_tail(), 6);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), whole);
        let end = Entry::Resumed { step: 7 };
        w.append(&end).unwrap();
        let r = read_record(&path).unwrap();
        assert_eq!((r.entries, r.truncated_tail), (vec![start, end], 0));
    }

    #[test]
    fn a_cut_magic_is_rewritten_and_a_foreign_file_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("record.bin");
        std::fs::write(&path, &MAGIC[..3]).unwrap();
        let mut w = RecordWriter::open(&path).unwrap();
        assert_eq!(w.cut_tail(), 3);
        w.append(&Entry::Resumed { step: 1 }).unwrap();
        assert_eq!(read_record(&path).unwrap().entries, vec![Entry::Resumed { step: 1 }]);
        std::fs::write(&path, b"not a record at all").unwrap();
        let err = RecordWriter::open(&path).err().expect("refused");
        assert!(err.to_string().contains(r#"bad magic: its first 8 bytes are "not a re", not "ENCLREC4""#), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), b"not a record at all", "left as it was");
        // A record of the layout before (ENCLREC3) is refused by name, not misread.
        std::fs::write(&path, b"ENCLREC3\x04\x00\x00\x00abcd").unwrap();
        let err = read_record(&path).expect_err("refused");
        assert!(err.to_string().contains("not a record file of this version") && err.to_string().contains(r#""ENCLREC3", not "ENCLREC4""#), "{err}");
    }

    #[test]
    fn a_resumed_entry_supersedes_the_lost_worlds_frames() {
        let frame = |step: u64, x: f64| {
            let mut f = Frame { header: Default::default(), robots: vec![Default::default()] };
            f.header.step = step;
            f.robots[0].pose[0] = x;
            Entry::Frame(Box::new(f))
        };
        let record = Record {
            entries: vec![frame(0, 0.0), frame(10, 1.0), frame(20, 2.0), Entry::Resumed { step: 10 }, frame(10, 1.0), frame(20, 5.0)],
            truncated_tail: 0,
        };
        let kept: Vec<(u64, f64)> = record.effective_frames().iter().map(|f| (f.header.step, f.robots[0].pose[0])).collect();
        assert_eq!(kept, vec![(0, 0.0), (10, 1.0), (20, 5.0)]);
    }
}
