//! `--live`: a Foxglove WebSocket client connects to a running lockstep run, subscribes to
//! a robot's state and receives it; a second client subscribes and never reads, and the
//! run still finishes (the world waits for the monitor, so a monitor held up by a viewer
//! would hold the run up).

use enclose_tests::{bin, typed_summary, unique_run, Guarded};
use foxglove::ws_protocol::server::ServerMessage;
use std::net::TcpStream;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use tungstenite::{client::IntoClientRequest, stream::MaybeTlsStream, Message, WebSocket};

type Ws = WebSocket<MaybeTlsStream<TcpStream>>;

/// Waits (bounded) for the run's live.addr and connects to it.
fn connect(dir: &Path, deadline: Instant) -> Ws {
    let path = dir.join("live.addr");
    let addr = loop {
        if let Some(a) = std::fs::read_to_string(&path).ok().filter(|a| a.ends_with('\n')) {
            break a.trim().to_string();
        }
        assert!(Instant::now() < deadline, "no {} in time", path.display());
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut request = addr.as_str().into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (ws, _) = tungstenite::connect(request).expect("connects to the live view");
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    }
    ws
}

/// Reads (bounded) until the server has advertised every topic of `topics`; their
/// channel ids, in that order.
fn channels_of(ws: &mut Ws, topics: &[&str], deadline: Instant) -> Vec<u64> {
    let mut ids = vec![None; topics.len()];
    while ids.iter().any(Option::is_none) {
        assert!(Instant::now() < deadline, "{topics:?} were not advertised in time");
        if let Message::Text(text) = ws.read().expect("a message") {
            let v: serde_json::Value = serde_json::from_str(text.as_str()).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    if let Some(k) = topics.iter().position(|t| c["topic"] == *t) {
                        ids[k] = c["id"].as_u64();
                    }
                }
            }
        }
    }
    ids.into_iter().flatten().collect()
}

/// Reads (bounded) until the server advertises `topic`; its channel id.
fn channel_of(ws: &mut Ws, topic: &str, deadline: Instant) -> u64 {
    channels_of(ws, &[topic], deadline)[0]
}

/// Starts a lockstep run with a live view on a free port and no timing, into `d`, under a
/// unique run named after `name`, with `extra` flags.
fn live_run(d: &Path, name: &str, extra: &[&str]) -> Guarded {
    Guarded::spawn(Command::new(bin("enclose-launch")).args(["--live=0", "--no-timing", "--run", &unique_run(name), "--out"]).arg(d).args(extra))
}

fn subscribe(ws: &mut Ws, subscription: u32, channel: u64) {
    let msg = serde_json::json!({ "op": "subscribe", "subscriptions": [{ "id": subscription, "channelId": channel }] });
    ws.send(Message::text(msg.to_string())).unwrap();
}

#[test]
fn a_client_of_the_live_view_receives_a_robots_state_and_a_client_that_never_reads_stalls_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut run =
        Guarded::spawn(Command::new(bin("enclose-launch")).args(["--duration", "40", "--live=0", "--no-timing", "--run", &unique_run("live"), "--out"]).arg(d));
    // The silent client first: it subscribes to the scene and never reads again.
    let mut silent = connect(d, deadline);
    let scene = channel_of(&mut silent, "/scene", deadline);
    subscribe(&mut silent, 1, scene);

    let mut ws = connect(d, deadline);
    let state = channel_of(&mut ws, "/robot/1/state", deadline);
    subscribe(&mut ws, 7, state);
    let json = loop {
        assert!(Instant::now() < deadline, "no robot state came");
        if let Message::Binary(data) = ws.read().expect("a message") {
            if let Ok(ServerMessage::MessageData(m)) = ServerMessage::parse_binary(&data) {
                assert_eq!(m.subscription_id, 7);
                break serde_json::from_slice::<serde_json::Value>(&m.data).unwrap();
            }
        }
    };
    for field in ["t", "e_rho", "e_alpha", "margin_6", "v", "omega"] {
        assert!(json.get(field).is_some(), "{field} missing: {json}");
    }
    drop(ws);
    let status = run.wait_for(deadline.saturating_duration_since(Instant::now())).expect("the run finishes with a silent client connected");
    assert!(status.success(), "the 40 s paper run passes: {status:?}");
    let v = typed_summary(d);
    assert_eq!(v.frames_seen, 400_001, "every step checked: {v:#?}");
    drop(silent);
}

/// A live client across a world restart (the chaos schedule kills the world, which resumes
/// from its snapshot and replays the steps since): the stream's time never goes back, on
/// the state channel or on the events; the kill, the restart, the resumption and the
/// run's end are announced.
#[test]
fn a_live_client_across_a_world_restart_never_sees_time_go_back() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut run = live_run(d, "live-restart", &["--duration", "60", "--chaos", "kill-every=20,down=0.2,target=world"]);
    let mut ws = connect(d, deadline);
    let ids = channels_of(&mut ws, &["/robot/1/state", "/events"], deadline);
    subscribe(&mut ws, 1, ids[0]);
    subscribe(&mut ws, 2, ids[1]);
    let (mut last, mut states, mut resumed, mut events) = ([0u64; 3], 0, 0, Vec::new());
    loop {
        assert!(Instant::now() < deadline, "the run did not end in time");
        match ws.read() {
            Ok(Message::Binary(data)) => {
                if let Ok(ServerMessage::MessageData(m)) = ServerMessage::parse_binary(&data) {
                    let s = m.subscription_id as usize;
                    assert!(m.log_time >= last[s], "subscription {s}: time went back from {} to {} ns", last[s], m.log_time);
                    last[s] = m.log_time;
                    if s == 1 {
                        states += 1;
                    } else {
                        let text = String::from_utf8_lossy(&m.data).into_owned();
                        resumed += usize::from(text.contains("resumed the run from its snapshot"));
                        events.push(text);
                    }
                }
            }
            Ok(_) => {}
            // The run ended: the server closed, or fell silent.
            Err(_) => break,
        }
    }
    let status = run.wait_for(deadline.saturating_duration_since(Instant::now())).expect("the run finishes");
    assert!(status.code().is_some(), "{status:?}");
    let v = typed_summary(d);
    let restarts = v.world_restarts.len();
    assert!(restarts >= 1, "the world was restarted: {:?}", v.chaos_events);
    assert_eq!(resumed, restarts, "each resumption announced once");
    // The launcher's kills and restarts come live too, and the end of the run.
    let said = |needle: &str| events.iter().filter(|e| e.contains(needle)).count();
    assert_eq!(said("kill world"), restarts, "{events:#?}");
    assert_eq!(said("restart world"), restarts, "{events:#?}");
    assert_eq!(said("run ended: verdict"), 1, "{events:#?}");
    assert!(states > 100, "{states} states");
}

/// A monitor killed and restarted by the chaos schedule serves its live view on the port
/// it had (`--live=0` picks one free port for the run, not one per monitor), so that a
/// viewer reconnects where it was, and says which steps no monitor saw.
#[test]
fn a_restarted_monitor_serves_the_live_view_on_the_same_port() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut run = live_run(d, "live-mon", &["--duration", "60", "--chaos", "kill-every=20,down=0.2,target=monitor"]);
    let mut first = connect(d, deadline);
    channel_of(&mut first, "/scene", deadline);
    let address = std::fs::read_to_string(d.join("live.addr")).unwrap();
    drop(first);
    // The schedule's first restart of the monitor.
    let restarted = loop {
        assert!(Instant::now() < deadline, "no monitor restart in time");
        let events = std::fs::read_to_string(d.join("chaos.jsonl")).unwrap_or_default();
        if let Some(line) = events.lines().find(|l| l.contains("\"event\":\"restart\"") && l.contains("\"process\":\"monitor\"")) {
            break line.to_string();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    // The new monitor on the old address: a connection there is to it (the old one is dead).
    let mut again = loop {
        assert!(Instant::now() < deadline, "the restarted monitor did not serve {address:?} in time ({restarted})");
        let mut request = address.trim().into_client_request().unwrap();
        request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        if let Ok((ws, _)) = tungstenite::connect(request) {
            break ws;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    channel_of(&mut again, "/scene", deadline);
    assert_eq!(std::fs::read_to_string(d.join("live.addr")).unwrap(), address, "the same address");
    // The steps no monitor saw are announced (live on /events, and in the monitor's log).
    // (Bounded by the test's deadline against a hang, not by how fast a busy machine is.)
    let log = d.join("logs/monitor.jsonl");
    while !std::fs::read_to_string(&log).is_ok_and(|t| t.contains("no monitor checked or served steps")) {
        assert!(Instant::now() < deadline, "the restarted monitor did not announce the unchecked steps");
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(again);
    run.wait_for(deadline.saturating_duration_since(Instant::now())).expect("the run finishes");
}

/// `--live-wait`: the run waits (bounded) for a viewer to subscribe, so that it gets the
/// run from its very first frame, in-process and distributed.
#[test]
fn with_live_wait_a_viewer_gets_the_first_frame() {
    for mode in [&["--in-process"][..], &[][..]] {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let deadline = Instant::now() + Duration::from_secs(600);
        let mut run = live_run(d, "live-wait", &[mode, &["--duration", "2", "--live-wait", "60"]].concat());
        let mut ws = connect(d, deadline);
        let state = channel_of(&mut ws, "/robot/1/state", deadline);
        // The run holds for the viewer (it says so) until it subscribes.
        let log = if mode.is_empty() { "monitor.jsonl" } else { "in-process.jsonl" };
        enclose_tests::swarm::wait_for_log(d, log, "waiting for a viewer to subscribe");
        subscribe(&mut ws, 3, state);
        let first = loop {
            assert!(Instant::now() < deadline, "{mode:?}: no robot state came");
            if let Message::Binary(data) = ws.read().expect("a message") {
                if let Ok(ServerMessage::MessageData(m)) = ServerMessage::parse_binary(&data) {
                    break m.log_time;
                }
            }
        };
        assert_eq!(first, 0, "{mode:?}: the viewer's first state is the run's first frame");
        drop(ws);
        let status = run.wait_for(deadline.saturating_duration_since(Instant::now())).expect("the run finishes");
        assert!(status.success(), "{mode:?}: {status:?}");
    }
}

/// A viewer sending nothing but garbage (here 20 000 invalid messages while the run waits
/// for a subscription) is answered with errors and leaves the run's logs bounded; the run
/// then goes on as usual.
#[test]
fn a_flood_of_invalid_client_messages_leaves_the_logs_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The run holds for the subscription that ends the flood, however long a busy machine
    // takes to send it (a 60 s wait let the run end mid-flood and close the socket).
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut run = live_run(d, "live-flood", &["--duration", "1", "--live-wait", "600"]);
    let mut ws = connect(d, deadline);
    let state = channel_of(&mut ws, "/robot/1/state", deadline);
    // The server answers each invalid message with a status message, and closes a client
    // that lets its answers pile up: every 10 messages, read their answers before going on.
    let (mut sent, mut answered) = (0u64, 0u64);
    for k in 0..20_000 {
        ws.send(Message::text(format!("{{\"op\": \"no such op {k}\"}}"))).unwrap();
        sent += 1;
        if k % 10 == 9 {
            while answered < sent {
                assert!(Instant::now() < deadline, "{answered} of {sent} invalid messages answered");
                match ws.read() {
                    Ok(Message::Text(_)) => answered += 1,
                    Ok(_) => {}
                    Err(e) => panic!("after {sent} invalid messages, {answered} answered: {e}"),
                }
            }
        }
    }
    subscribe(&mut ws, 1, state);
    drop(ws);
    let status = run.wait_for(deadline.saturating_duration_since(Instant::now())).expect("the run finishes");
    assert!(status.success(), "{status:?}");
    for log in ["logs/monitor.jsonl", "logs/monitor.stderr"] {
        let size = std::fs::metadata(d.join(log)).map_or(0, |m| m.len());
        assert!(size < 200_000, "{log}: {size} bytes after 20 000 invalid messages");
    }
}

/// What a viewer is told of the run as a whole: the scenario when it subscribes (the run
/// held for it), the summary when the run ends; on `--timeline wall` the stream's clock
/// starts at the run's wall-clock start; `--pace` holds the in-process run to at most that
/// many simulated seconds per wall second (a lower bound on its wall time, which no load
/// can break).
#[test]
fn a_paced_live_run_serves_its_scenario_and_summary_on_the_wall_clock() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut run = live_run(d, "live-info", &["--in-process", "--duration", "2", "--pace", "4", "--live-wait", "60", "--timeline", "wall"]);
    let mut ws = connect(d, deadline);
    let ids = channels_of(&mut ws, &["/run/scenario", "/run/summary", "/robot/1/state"], deadline);
    // One message for all three: the first subscription releases the run, which must not
    // start before the state channel is subscribed.
    let all = serde_json::json!({ "op": "subscribe", "subscriptions": [
        { "id": 1, "channelId": ids[1] }, { "id": 2, "channelId": ids[2] }, { "id": 3, "channelId": ids[0] }
    ] });
    ws.send(Message::text(all.to_string())).unwrap();
    let (mut scenario, mut summary, mut first_state) = (None, None, None);
    while summary.is_none() {
        assert!(Instant::now() < deadline, "no summary came (scenario {scenario:?})");
        let Message::Binary(data) = ws.read().expect("a message until the summary") else { continue };
        let Ok(ServerMessage::MessageData(m)) = ServerMessage::parse_binary(&data) else { continue };
        let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        match m.subscription_id {
            1 => summary = Some((json, m.log_time)),
            2 => first_state = first_state.or(Some(m.log_time)),
            _ => scenario = Some(json),
        }
    }
    let scenario = scenario.expect("the scenario was served on subscribing");
    assert_eq!(scenario["name"], "paper-section4");
    assert!(scenario["toml"].as_str().unwrap().contains("[target.motion]"), "{scenario}");
    let (summary, end) = summary.unwrap();
    assert_eq!(summary["verdict"], "pass", "{summary}");
    drop(ws);
    let status = run.wait_for(deadline.saturating_duration_since(Instant::now())).expect("the run finishes");
    assert!(status.success(), "{status:?}");
    let file = enclose_tests::typed_summary(d);
    let started = file.started_unix_ns.expect("started_unix_ns");
    assert_eq!(summary["started_unix_ns"], started, "the summary served is summary.json's");
    assert_eq!(first_state, Some(started), "the first frame is stamped at the run's start");
    assert_eq!(end, started + 2_000_000_000, "the summary at the run's end");
    assert!(file.wall_seconds >= 2.0 / 4.0, "2 simulated s at pace 4 take at least 0.5 s of wall time: {}", file.wall_seconds);
}
