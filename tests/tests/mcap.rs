//! `--mcap` and `enclose-monitor --export-mcap`: a run as an MCAP file with the Foxglove
//! schemas, read back with the `mcap` crate (an independent reader).

use enclose_monitor::record::read_record;
use enclose_tests::{bin, summary, unique_run};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

/// Messages per topic, from the file's statistics and from reading every message.
fn counts(bytes: &[u8]) -> (BTreeMap<String, u64>, BTreeMap<String, u64>) {
    let s = mcap::Summary::read(bytes).unwrap().expect("a summary section");
    let stats = s.stats.clone().expect("statistics");
    let by_stats = stats.channel_message_counts.iter().map(|(id, n)| (s.channels[id].topic.clone(), *n)).collect();
    let mut by_reading = BTreeMap::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        *by_reading.entry(m.unwrap().channel.topic.clone()).or_insert(0) += 1;
    }
    (by_stats, by_reading)
}

#[test]
fn a_distributed_run_with_faults_records_an_mcap_file_an_independent_reader_opens() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = Command::new(bin("enclose-launch"))
        .args(["--duration", "2", "--mcap", "--chaos", "kill-every=0.8,down=0.1,target=agent-2,until=1.5", "--run", &unique_run("mcap"), "--out"])
        .arg(d)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("recording:"), "{stderr}");
    let bytes = std::fs::read(d.join("run.mcap")).expect("run.mcap");

    let s = mcap::Summary::read(&bytes).unwrap().unwrap();
    let topics: BTreeSet<String> = s.channels.values().map(|c| c.topic.clone()).collect();
    let mut want: BTreeSet<String> = (1..=5).map(|i| format!("/robot/{i}/state")).collect();
    want.extend(["/scene".to_string(), "/events".to_string()]);
    assert_eq!(topics, want);
    for c in s.channels.values() {
        let schema = c.schema.as_ref().expect("every channel has a schema");
        let (name, encoding, message) = match c.topic.as_str() {
            "/scene" => ("foxglove.SceneUpdate", "protobuf", "protobuf"),
            "/events" => ("foxglove.Log", "protobuf", "protobuf"),
            _ => ("enclose.RobotState", "jsonschema", "json"),
        };
        assert_eq!((schema.name.as_str(), schema.encoding.as_str(), c.message_encoding.as_str()), (name, encoding, message), "{}", c.topic);
        assert!(!schema.data.is_empty(), "{}: an empty schema", c.topic);
    }

    // Every recorded frame is in the file, once per channel: the counts of the file's own
    // statistics and of reading it through agree with record.bin.
    let frames = read_record(&d.join("record.bin")).unwrap().effective_frames().len() as u64;
    assert!(frames >= 40, "{frames} frames recorded for 2 s at 20 Hz");
    let (by_stats, by_reading) = counts(&bytes);
    assert_eq!(by_stats, by_reading);
    for topic in want.iter().filter(|t| *t != "/events") {
        assert_eq!(by_stats[topic], frames, "{topic}");
    }
    // The faults: each kill and restart of the schedule, and the outage they caused.
    let v = summary(d);
    let chaos = v["chaos_events"].as_array().map_or(0, |a| a.len()) as u64;
    assert!(chaos >= 2, "{v:#}");
    assert!(by_stats["/events"] > chaos, "the chaos events and at least one outage: {by_stats:?}");

    // A robot's state is JSON with its schema's fields, stamped with its simulated time.
    let state =
        mcap::MessageStream::new(&bytes).unwrap().map(Result::unwrap).find(|m| m.channel.topic == "/robot/2/state" && m.log_time > 1_000_000_000).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&state.data).unwrap();
    assert!((json["t"].as_f64().unwrap() * 1e9 - state.log_time as f64).abs() < 1.0, "{json}");
    for field in ["e_rho", "e_alpha", "margin_6", "margin_11", "margin_14", "margin_18", "v", "omega", "status", "fallback"] {
        assert!(json.get(field).is_some(), "{field} missing: {json}");
    }
    // Scenario and summary as metadata.
    let names: BTreeSet<String> = s.metadata_indexes.iter().map(|m| m.name.clone()).collect();
    assert_eq!(names, BTreeSet::from(["scenario".to_string(), "summary".to_string()]));
    let scenario = s.metadata_indexes.iter().find(|m| m.name == "scenario").unwrap();
    let scenario = mcap::read::metadata(&bytes, scenario).unwrap();
    assert!(scenario.metadata["toml"].contains("sensor_offset"), "{:?}", scenario.metadata);
}

#[test]
fn an_export_again_replaces_the_file_and_a_directory_without_a_record_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = Command::new(bin("enclose-launch")).args(["--in-process", "--duration", "1", "--run", &unique_run("mcap2"), "--out"]).arg(d).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(!d.join("run.mcap").exists(), "no recording without --mcap");
    let export = |dir: &Path| Command::new(bin("enclose-monitor")).arg("--export-mcap").arg(dir).output().unwrap();
    let first = export(d);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let bytes = std::fs::read(d.join("run.mcap")).unwrap();
    let again = export(d);
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    assert_eq!(counts(&std::fs::read(d.join("run.mcap")).unwrap()).0, counts(&bytes).0);
    assert!(!d.join(".run.mcap.partial").exists());

    let empty = tempfile::tempdir().unwrap();
    let refused = export(empty.path());
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("record.bin"), "{stderr}");
}

#[test]
fn the_paper_run_with_mcap_holds_every_recorded_frame_on_each_channel() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = Command::new(bin("enclose-launch")).args(["--in-process", "--mcap", "--run", &unique_run("mcap-paper"), "--out"]).arg(d).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let bytes = std::fs::read(d.join("run.mcap")).unwrap();
    let (by_stats, by_reading) = counts(&bytes);
    assert_eq!(by_stats, by_reading);
    // 200 s at 0.05 s: 4 001 frames, each on the scene and on every robot's state; a clean
    // run has no events (and a channel without messages is not written).
    let frames = read_record(&d.join("record.bin")).unwrap().effective_frames().len() as u64;
    assert_eq!(frames, 4_001);
    let mut want: BTreeMap<String, u64> = (1..=5).map(|i| (format!("/robot/{i}/state"), frames)).collect();
    want.insert("/scene".into(), frames);
    assert_eq!(by_stats, want);
    assert_eq!(summary(d)["frames_seen"], 2_000_001);
}
