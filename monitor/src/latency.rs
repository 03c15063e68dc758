//! Timing of a run directory (`enclose-monitor --latency DIR`).
//!
//! First the timing of every step: the HdrHistogram logs `timing/*.hlog` each process
//! wrote ([`enclose_common::timing`]), merged per process kind (the world, restarted or
//! not; all agents) and hop. Then, from the tracing logs, the path sensor publish (world)
//! -> reading received (agent) -> command published (agent) -> commands received (world)
//! of every traced step (each traced step also pays for its own log writes).

use serde_json::Value;
use std::collections::HashMap;
use std::fmt::Write;
use std::path::Path;

/// Timing events of one log, keyed by step: message -> wall_ns.
type Events = HashMap<u64, HashMap<String, u64>>;

fn read_events(path: &Path) -> anyhow::Result<Events> {
    let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let mut out: Events = HashMap::new();
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<Value>(line) else { continue };
        let f = &v["fields"];
        if let (Some(m), Some(step), Some(ns)) = (f["message"].as_str(), f["step"].as_u64(), f["wall_ns"].as_u64()) {
            out.entry(step).or_default().insert(m.to_string(), ns);
        }
    }
    Ok(out)
}

fn percentiles(name: &str, mut us: Vec<f64>) -> String {
    if us.is_empty() {
        return format!("  {name:<36} no samples\n");
    }
    us.sort_by(f64::total_cmp);
    let at = |q: f64| us[((us.len() - 1) as f64 * q).round() as usize];
    format!("  {name:<36} n {:>5}  p50 {:>8.1}  p90 {:>8.1}  p99 {:>8.1}  max {:>8.1} us\n", us.len(), at(0.5), at(0.9), at(0.99), us[us.len() - 1])
}

/// The latency report of the run directory `dir`: the timing of every step (when the
/// run wrote any) and the traced steps (when the logs have any).
pub fn report(dir: &Path) -> anyhow::Result<String> {
    let mut s = crate::hops::report(dir)?;
    if dir.join("logs/world.jsonl").exists() {
        s += &traced_report(dir)?;
    } else if s.is_empty() {
        anyhow::bail!("{}: neither timing/*.hlog nor logs/world.jsonl: no timing to report (is it a run directory?)", dir.display());
    }
    Ok(s)
}

/// The hops of the traced steps, from the tracing logs.
fn traced_report(dir: &Path) -> anyhow::Result<String> {
    let logs = dir.join("logs");
    let world = read_events(&logs.join("world.jsonl"))?;
    let mut agents = Vec::new();
    for i in 1.. {
        let p = logs.join(format!("agent-{i}.jsonl"));
        if !p.exists() {
            break;
        }
        agents.push(read_events(&p)?);
    }
    let us = |a: u64, b: u64| (b as f64 - a as f64) / 1e3;
    let (mut to_agent, mut compute, mut to_world, mut step) = (vec![], vec![], vec![], vec![]);
    for (k, w) in &world {
        let (Some(&sent), Some(&back)) = (w.get("sensor_publish"), w.get("commands_received")) else { continue };
        step.push(us(sent, back));
        for a in &agents {
            let Some(e) = a.get(k) else { continue };
            if let (Some(&got), Some(&answered)) = (e.get("reading_received"), e.get("command_published")) {
                to_agent.push(us(sent, got));
                compute.push(us(got, answered));
                to_world.push(us(answered, back));
            }
        }
    }
    let mut s = String::new();
    let _ = writeln!(s, "lockstep timing from {} ({} traced steps, {} agents):", logs.display(), step.len(), agents.len());
    s += &percentiles("sensor publish -> agent receive", to_agent);
    s += &percentiles("agent receive -> command publish", compute);
    s += &percentiles("command publish -> world has all", to_world);
    s += &percentiles("whole step (publish -> all commands)", step);
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hops_are_timed_from_the_wall_ns_fields() {
        let dir = tempfile::tempdir().unwrap();
        let logs = dir.path().join("logs");
        std::fs::create_dir_all(&logs).unwrap();
        let ev = |m: &str, step: u64, ns: u64| format!(r#"{{"fields":{{"message":"{m}","step":{step},"wall_ns":{ns}}}}}"#);
        std::fs::write(logs.join("world.jsonl"), [ev("sensor_publish", 0, 1_000_000), ev("commands_received", 0, 1_090_000), "not json".into()].join("\n"))
            .unwrap();
        std::fs::write(logs.join("agent-1.jsonl"), [ev("reading_received", 0, 1_040_000), ev("command_published", 0, 1_050_000)].join("\n")).unwrap();
        let r = report(dir.path()).unwrap();
        assert!(r.contains("1 traced steps, 1 agents"), "{r}");
        assert!(r.lines().any(|l| l.contains("sensor publish -> agent receive") && l.contains("p50     40.0")), "{r}");
        assert!(r.lines().any(|l| l.contains("whole step") && l.contains("max     90.0")), "{r}");
    }
}
