//! `--mcap` and `enclose-monitor --export-mcap`: a run as an MCAP file with the Foxglove
//! schemas, read back with the `mcap` crate (an independent reader).

use enclose_monitor::record::read_record;
use enclose_tests::{bin, typed_summary, unique_run};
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
    want.extend(["/scene".to_string(), "/tf".to_string(), "/events".to_string()]);
    assert_eq!(topics, want);
    for c in s.channels.values() {
        let schema = c.schema.as_ref().expect("every channel has a schema");
        let (name, encoding, message) = match c.topic.as_str() {
            "/scene" => ("foxglove.SceneUpdate", "protobuf", "protobuf"),
            "/events" => ("foxglove.Log", "protobuf", "protobuf"),
            "/tf" => ("foxglove.FrameTransforms", "protobuf", "protobuf"),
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
    let v = typed_summary(d);
    let chaos = v.chaos_events.len() as u64;
    assert!(chaos >= 2, "{v:#?}");
    assert!(by_stats["/events"] > chaos, "the chaos events and at least one outage: {by_stats:?}");
    // Written in time order, events among the frames: a reader streaming the file meets
    // each message at its time.
    let times: Vec<(u64, String)> = mcap::MessageStream::new(&bytes).unwrap().map(|m| m.unwrap()).map(|m| (m.log_time, m.channel.topic.clone())).collect();
    for w in times.windows(2) {
        assert!(w[0].0 <= w[1].0, "{:?} then {:?}", w[0], w[1]);
    }
    let first_event = times.iter().position(|m| m.1 == "/events").unwrap();
    assert!(first_event < times.len() - 10, "the events are not all at the end");

    // A robot's state is JSON with its schema's fields, stamped with its simulated time.
    let state =
        mcap::MessageStream::new(&bytes).unwrap().map(Result::unwrap).find(|m| m.channel.topic == "/robot/2/state" && m.log_time > 1_000_000_000).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&state.data).unwrap();
    assert!((json["t"].as_f64().unwrap() * 1e9 - state.log_time as f64).abs() < 1.0, "{json}");
    for field in
        ["x", "y", "theta", "alpha", "target_x", "e_rho", "e_alpha", "margin_6", "margin_11", "margin_14", "margin_18", "v", "omega", "status", "fallback"]
    {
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
    want.insert("/tf".into(), frames);
    assert_eq!(by_stats, want);
    assert_eq!(typed_summary(d).frames_seen, 2_000_001);
}

/// Decodes message `name` from `data` with the schema the recording embeds for it (a
/// FileDescriptorSet): a reader that shares no code with the writer.
fn decode(schema: &mcap::Schema<'_>, name: &str, data: &[u8]) -> prost_reflect::DynamicMessage {
    let pool = prost_reflect::DescriptorPool::decode(schema.data.as_ref()).expect("the embedded descriptor set");
    prost_reflect::DynamicMessage::decode(pool.get_message_by_name(name).expect(name), data).expect("a message of its schema")
}

/// Field `path` (dot-separated) of a decoded message.
fn field(m: &prost_reflect::DynamicMessage, path: &str) -> prost_reflect::Value {
    let (head, rest) = path.split_once('.').map_or((path, None), |(h, r)| (h, Some(r)));
    let v = m.get_field_by_name(head).unwrap_or_else(|| panic!("no field {head}")).into_owned();
    match rest {
        Some(rest) => field(v.as_message().unwrap_or_else(|| panic!("{head} is not a message")), rest),
        None => v,
    }
}

/// Every robot disc of the recorded scene is centred on its sensor point (where the
/// collision model, the filter and the clearances have it), at every frame; the frames of
/// `/tf` put `robot/<I>` on its axle along its heading and `target` on the target; the
/// state channel says the same. All read back from the file, against record.bin.
#[test]
fn the_recorded_discs_are_on_the_sensor_points_and_the_frames_on_the_axles() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = Command::new(bin("enclose-launch"))
        .args(["--in-process", "--mcap", "--duration", "2", "--run", &unique_run("mcap-geo"), "--out"])
        .arg(d)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let bytes = std::fs::read(d.join("run.mcap")).unwrap();
    let offset = enclose_truth::scenario::paper_section4().sensor_offset;
    let record = read_record(&d.join("record.bin")).unwrap();
    let frames: BTreeMap<u64, &enclose_truth::world_to_monitor::Frame> =
        record.effective_frames().into_iter().map(|f| ((f.header.time * 1e9).round() as u64, f)).collect();
    let (mut discs, mut transforms) = (0, 0);
    for m in mcap::MessageStream::new(&bytes).unwrap().map(Result::unwrap) {
        let frame = frames.get(&m.log_time).unwrap_or_else(|| panic!("{} at {} ns: no such frame in record.bin", m.channel.topic, m.log_time));
        let sensor = |i: usize| {
            let [x, y, theta] = frame.robots[i].pose;
            (x + offset * theta.cos(), y + offset * theta.sin())
        };
        let schema = m.channel.schema.as_ref().unwrap();
        match m.channel.topic.as_str() {
            "/scene" => {
                let u = decode(schema, "foxglove.SceneUpdate", &m.data);
                for e in field(&u, "entities").as_list().unwrap() {
                    let e = e.as_message().unwrap();
                    let id = field(e, "id").as_str().unwrap().to_string();
                    let Some(i) = id.strip_prefix("robot/").map(|i| i.parse::<usize>().unwrap() - 1) else { continue };
                    let disc = field(e, "cylinders").as_list().unwrap()[0].as_message().unwrap().clone();
                    let at = (field(&disc, "pose.position.x").as_f64().unwrap(), field(&disc, "pose.position.y").as_f64().unwrap());
                    let want = sensor(i);
                    assert!((at.0 - want.0).abs() < 1e-9 && (at.1 - want.1).abs() < 1e-9, "{id} at {} ns: disc at {at:?}, sensor point {want:?}", m.log_time);
                    discs += 1;
                }
            }
            "/tf" => {
                let tf = decode(schema, "foxglove.FrameTransforms", &m.data);
                for t in field(&tf, "transforms").as_list().unwrap() {
                    let t = t.as_message().unwrap();
                    assert_eq!(field(t, "parent_frame_id").as_str(), Some("world"));
                    let child = field(t, "child_frame_id").as_str().unwrap().to_string();
                    let at = [field(t, "translation.x").as_f64().unwrap(), field(t, "translation.y").as_f64().unwrap()];
                    if child == "target" {
                        assert_eq!(at, frame.header.target, "target at {} ns", m.log_time);
                        continue;
                    }
                    let i = child.strip_prefix("robot/").expect("robot/<I> or target").parse::<usize>().unwrap() - 1;
                    let [x, y, theta] = frame.robots[i].pose;
                    assert_eq!(at, [x, y], "{child} at {} ns", m.log_time);
                    let (qz, qw) = (field(t, "rotation.z").as_f64().unwrap(), field(t, "rotation.w").as_f64().unwrap());
                    let turned = 2.0 * qz.atan2(qw) - theta;
                    assert!(turned.sin().abs() < 1e-9 && turned.cos() > 0.0, "{child} heading at {} ns", m.log_time);
                    transforms += 1;
                }
            }
            topic if topic.ends_with("/state") => {
                let i: usize = topic.trim_start_matches("/robot/").trim_end_matches("/state").parse::<usize>().unwrap() - 1;
                let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let want = sensor(i);
                assert!((json["sensor_x"].as_f64().unwrap() - want.0).abs() < 1e-9 && (json["sensor_y"].as_f64().unwrap() - want.1).abs() < 1e-9, "{json}");
                assert_eq!([json["x"].as_f64().unwrap(), json["y"].as_f64().unwrap()], [frame.robots[i].pose[0], frame.robots[i].pose[1]]);
                assert_eq!([json["target_x"].as_f64().unwrap(), json["target_y"].as_f64().unwrap()], frame.header.target);
            }
            _ => {}
        }
    }
    let n = frames.len();
    assert!(n >= 40, "{n} frames");
    assert_eq!(discs, 5 * n, "every robot disc of every frame");
    assert_eq!(transforms, 5 * n, "every robot frame of every frame");
}

/// `--record-interval` sets the recording's rate. `--timeline wall`: every message of the recording is stamped at the run's wall-clock
/// start (summary.json's started_unix_ns) plus its simulated time, the default export of
/// the same run at the simulated time alone; the layout written beside it plots only
/// channels the recording has, and the one shipped in examples/ is the paper's.
#[test]
fn a_wall_clock_timeline_starts_at_the_run_and_the_layout_names_recorded_channels() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = Command::new(bin("enclose-launch"))
        .args(["--in-process", "--duration", "1", "--mcap", "--timeline", "wall", "--record-interval", "0.125", "--run", &unique_run("mcap-wall"), "--out"])
        .arg(d)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let started = enclose_tests::typed_summary(d).started_unix_ns.expect("the start is recorded");
    let before = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64;
    assert!(started < before && before - started < 3_600_000_000_000, "started {started} is not within the hour before {before}");
    let stamps = |bytes: &[u8]| -> Vec<(String, u64)> {
        mcap::MessageStream::new(bytes).unwrap().map(|m| m.unwrap()).map(|m| (m.channel.topic.clone(), m.log_time)).collect()
    };
    let wall = stamps(&std::fs::read(d.join("run.mcap")).unwrap());
    let export = Command::new(bin("enclose-monitor")).arg("--export-mcap").arg(d).output().unwrap();
    assert!(export.status.success(), "{}", String::from_utf8_lossy(&export.stderr));
    let simulated = stamps(&std::fs::read(d.join("run.mcap")).unwrap());
    assert_eq!(wall.len(), simulated.len());
    assert_eq!(wall.iter().filter(|(t, _)| t == "/scene").count(), 9, "--record-interval 0.125 over 1 s: 9 frames");
    for ((topic, w), (topic2, s)) in wall.iter().zip(&simulated) {
        assert_eq!(topic, topic2);
        assert_eq!(*w, started + s, "{topic}: wall {w}, simulated {s}");
    }
    assert!(simulated.iter().all(|(_, s)| *s <= 1_000_000_000), "the simulated timeline covers the 1 s run");

    let layout: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("foxglove-layout.json")).unwrap()).unwrap();
    let topics: BTreeSet<String> = simulated.iter().map(|(t, _)| t.clone()).collect();
    let mut named = 0;
    for (id, config) in layout["configById"].as_object().unwrap() {
        let paths = config["paths"].as_array().into_iter().flatten().map(|p| p["value"].as_str().unwrap().split_once('.').unwrap().0.to_string());
        let scene = config["topics"].as_object().into_iter().flat_map(|t| t.keys().cloned());
        for topic in paths.chain(scene) {
            assert!(topics.contains(&topic), "{id} names {topic}, which the recording does not have ({topics:?})");
            named += 1;
        }
    }
    assert!(named >= 16, "{named} channel references");
    let shipped: serde_json::Value =
        serde_json::from_slice(&std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/foxglove-layout.json")).unwrap()).unwrap();
    assert_eq!(
        shipped, layout,
        "examples/foxglove-layout.json is the paper run's layout: copy it from the run directory of `enclose-launch --in-process --duration 0.1 --mcap`"
    );

    // A summary without a start (a test harness's monitor) cannot give a wall timeline.
    let text = std::fs::read_to_string(d.join("summary.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v.as_object_mut().unwrap().remove("started_unix_ns");
    std::fs::write(d.join("summary.json"), serde_json::to_string(&v).unwrap()).unwrap();
    let refused = Command::new(bin("enclose-monitor")).args(["--timeline", "wall", "--export-mcap"]).arg(d).output().unwrap();
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("started_unix_ns") && stderr.contains("--timeline wall"), "{stderr}");
}
