//! What the bridges dropped, in `summary.json`: each bridge leaves its counts in the run
//! directory when it ends (`dropped/bridge-NAME.PID.json`, see
//! `enclose_bridge::dropped_file`: one per process, a restarted bridge adds one), and the
//! launcher, once every process has ended, adds them up into the summary's
//! `dropped_messages` as `bridge-NAME/KIND`. A host of agents whose run directory is not
//! this one (a real remote host) leaves its file there; its counts are in its own run
//! directory and log.

use anyhow::Context;
use std::collections::BTreeMap;
use std::path::Path;

/// The largest bridge file read: a few dozen kinds take a few kilobytes.
const FILE_LIMIT: u64 = 1 << 20;

/// The bridges' counts found in `out/dropped/`, keyed `bridge-NAME/KIND`.
pub fn of_bridges(out: &Path) -> anyhow::Result<BTreeMap<String, u64>> {
    let dir = out.join("dropped");
    let mut all = BTreeMap::new();
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(all),
        Err(e) => return Err(e).with_context(|| format!("reading {}", dir.display())),
    };
    for entry in entries {
        let path = entry.with_context(|| format!("reading {}", dir.display()))?.path();
        // bridge-NAME.PID.json (a host's name has no '.'); anything else is not a bridge's.
        let name = path.file_name().and_then(|s| s.to_str()).unwrap_or_default();
        let Some(bridge) = name.strip_suffix(".json").and_then(|s| s.split_once('.')).map(|(bridge, _pid)| bridge.to_string()) else {
            continue;
        };
        let size = std::fs::metadata(&path).with_context(|| path.display().to_string())?.len();
        anyhow::ensure!(size <= FILE_LIMIT, "{}: {size} bytes, more than a bridge's counts take ({FILE_LIMIT})", path.display());
        let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
        let counts: BTreeMap<String, u64> = serde_json::from_str(&text).with_context(|| format!("{}: not a bridge's counts", path.display()))?;
        for (kind, n) in counts {
            *all.entry(format!("{bridge}/{kind}")).or_insert(0) += n;
        }
    }
    Ok(all)
}

/// Adds the bridges' counts to `out/summary.json` (replacing any of the same key, so that
/// doing it twice changes nothing); false when there were none.
pub fn add_to_summary(out: &Path) -> anyhow::Result<bool> {
    let bridges = of_bridges(out)?;
    if bridges.is_empty() {
        return Ok(false);
    }
    let mut summary = enclose_monitor::summary_file::read(out)?;
    summary.dropped_messages.extend(bridges);
    let path = out.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).context("serializing the summary")?;
    enclose_common::files::write_atomically(&path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_bridge_s_kinds_are_named_by_the_bridge() {
        let dir = tempfile::tempdir().unwrap();
        assert!(of_bridges(dir.path()).unwrap().is_empty(), "no bridges, nothing");
        std::fs::create_dir(dir.path().join("dropped")).unwrap();
        std::fs::write(dir.path().join("dropped/bridge-world.10.json"), r#"{ "queue_full": 2, "undecodable_liveness": 1 }"#).unwrap();
        // The same bridge restarted: its counts add up.
        std::fs::write(dir.path().join("dropped/bridge-world.11.json"), r#"{ "queue_full": 3 }"#).unwrap();
        std::fs::write(dir.path().join("dropped/bridge-b.12.json"), "{}").unwrap();
        std::fs::write(dir.path().join("dropped/bridge-b.12.json.tmp"), "half").unwrap();
        let all = of_bridges(dir.path()).unwrap();
        let want: BTreeMap<String, u64> = [("bridge-world/queue_full".to_string(), 5), ("bridge-world/undecodable_liveness".to_string(), 1)].into();
        assert_eq!(all, want);
        std::fs::write(dir.path().join("dropped/bridge-c.13.json"), "[1]").unwrap();
        let e = format!("{:#}", of_bridges(dir.path()).unwrap_err());
        assert!(e.contains("bridge-c.13.json") && e.contains("not a bridge's counts"), "{e}");
    }
}
