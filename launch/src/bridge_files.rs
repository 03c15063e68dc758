//! What the bridges leave for `summary.json`. Each bridge, when it ends, leaves in the run
//! directory what it dropped (`dropped/bridge-NAME.PID.json`, see
//! `enclose_bridge::dropped_file`), and the world's bridge what each host of agents last
//! said of its clock (`clocks/bridge-world.PID.json`, `enclose_bridge::clocks_file`): one
//! file per process, so that a restarted bridge adds its own. Once every process has ended
//! the launcher adds the counts up into the summary's `dropped_messages` as
//! `bridge-NAME/KIND`, and takes each host's clock from the newest file that has it into
//! `host_clocks`. A host of agents whose run directory is not this one (a real remote
//! host) leaves its dropped file there; its counts are in its own run directory and log.

use anyhow::Context;
use enclose_common::msg::host_to_world::ClockReport;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The largest bridge file read: a few dozen kinds or hosts take a few kilobytes.
const FILE_LIMIT: u64 = 1 << 20;

/// The files `bridge-NAME.PID.json` of `out/sub/`, oldest first (by when they were
/// written), each with the bridge's name and its text.
fn files(out: &Path, sub: &str) -> anyhow::Result<Vec<(String, PathBuf, String)>> {
    let dir = out.join(sub);
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", dir.display())),
    };
    let mut found = Vec::new();
    for entry in entries {
        let path = entry.with_context(|| format!("reading {}", dir.display()))?.path();
        // bridge-NAME.PID.json (a host's name has no '.'); anything else is not a bridge's.
        let name = path.file_name().and_then(|s| s.to_str()).unwrap_or_default();
        let Some(bridge) = name.strip_suffix(".json").and_then(|s| s.split_once('.')).map(|(bridge, _pid)| bridge.to_string()) else {
            continue;
        };
        let meta = std::fs::metadata(&path).with_context(|| path.display().to_string())?;
        anyhow::ensure!(meta.len() <= FILE_LIMIT, "{}: {} bytes, more than a bridge's file takes ({FILE_LIMIT})", path.display(), meta.len());
        let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
        found.push((meta.modified().ok(), bridge, path, text));
    }
    found.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| a.2.cmp(&b.2)));
    Ok(found.into_iter().map(|(_, bridge, path, text)| (bridge, path, text)).collect())
}

/// The bridges' counts found in `out/dropped/`, keyed `bridge-NAME/KIND`.
pub fn of_bridges(out: &Path) -> anyhow::Result<BTreeMap<String, u64>> {
    let mut all = BTreeMap::new();
    for (bridge, path, text) in files(out, "dropped")? {
        let counts: BTreeMap<String, u64> = serde_json::from_str(&text).with_context(|| format!("{}: not a bridge's counts", path.display()))?;
        for (kind, n) in counts {
            *all.entry(format!("{bridge}/{kind}")).or_insert(0) += n;
        }
    }
    Ok(all)
}

/// Each host's clock from `out/clocks/`: the newest file's report of it.
pub fn host_clocks(out: &Path) -> anyhow::Result<BTreeMap<String, ClockReport>> {
    let mut all = BTreeMap::new();
    for (_, path, text) in files(out, "clocks")? {
        let clocks: BTreeMap<String, ClockReport> = serde_json::from_str(&text).with_context(|| format!("{}: not the hosts' clocks", path.display()))?;
        all.extend(clocks);
    }
    Ok(all)
}

/// Adds the bridges' counts and the hosts' clocks to `out/summary.json` (replacing any of
/// the same key, so that doing it twice changes nothing); false when there were none.
pub fn add_to_summary(out: &Path) -> anyhow::Result<bool> {
    let (bridges, clocks) = (of_bridges(out)?, host_clocks(out)?);
    if bridges.is_empty() && clocks.is_empty() {
        return Ok(false);
    }
    let mut summary = enclose_monitor::summary_file::read(out)?;
    summary.dropped_messages.extend(bridges);
    summary.host_clocks.extend(clocks);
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

    #[test]
    fn each_host_s_clock_comes_from_the_newest_file_that_has_it() {
        let dir = tempfile::tempdir().unwrap();
        assert!(host_clocks(dir.path()).unwrap().is_empty(), "no bridges, nothing");
        std::fs::create_dir(dir.path().join("clocks")).unwrap();
        let report = |offset_ns: i64| ClockReport { offset_ns, round_trip_ns: 80_000, samples: 3, round_trip_p50_ns: 90_000, round_trip_max_ns: 1_000_000 };
        let write = |name: &str, hosts: &[(&str, i64)], age_s: u64| {
            let map: BTreeMap<&str, ClockReport> = hosts.iter().map(|&(h, o)| (h, report(o))).collect();
            let path = dir.path().join("clocks").join(name);
            std::fs::write(&path, serde_json::to_string(&map).unwrap()).unwrap();
            let when = std::time::SystemTime::now() - std::time::Duration::from_secs(age_s);
            std::fs::File::options().write(true).open(&path).unwrap().set_modified(when).unwrap();
        };
        // A world bridge killed and restarted: the later one's figures for b stand.
        write("bridge-world.20.json", &[("b", 5), ("c", 7)], 60);
        write("bridge-world.9.json", &[("b", 6)], 10);
        let all = host_clocks(dir.path()).unwrap();
        assert_eq!(all.iter().map(|(h, r)| (h.as_str(), r.offset_ns)).collect::<Vec<_>>(), vec![("b", 6), ("c", 7)]);
        std::fs::write(dir.path().join("clocks/bridge-world.21.json"), r#"{ "b": 3 }"#).unwrap();
        let e = format!("{:#}", host_clocks(dir.path()).unwrap_err());
        assert!(e.contains("bridge-world.21.json") && e.contains("not the hosts' clocks"), "{e}");
    }
}
