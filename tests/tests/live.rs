//! `--live`: a Foxglove WebSocket client connects to a running lockstep run, subscribes to
//! a robot's state and receives it; a second client subscribes and never reads, and the
//! run still finishes (the world waits for the monitor, so a monitor held up by a viewer
//! would hold the run up).

use enclose_tests::{bin, summary, unique_run, Guarded};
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

/// Reads (bounded) until the server advertises `topic`; its channel id.
fn channel_of(ws: &mut Ws, topic: &str, deadline: Instant) -> u64 {
    loop {
        assert!(Instant::now() < deadline, "{topic} was not advertised in time");
        if let Message::Text(text) = ws.read().expect("a message") {
            let v: serde_json::Value = serde_json::from_str(text.as_str()).unwrap();
            if v["op"] == "advertise" {
                if let Some(c) = v["channels"].as_array().unwrap().iter().find(|c| c["topic"] == topic) {
                    return c["id"].as_u64().unwrap();
                }
            }
        }
    }
}

fn subscribe(ws: &mut Ws, subscription: u32, channel: u64) {
    let msg = serde_json::json!({ "op": "subscribe", "subscriptions": [{ "id": subscription, "channelId": channel }] });
    ws.send(Message::text(msg.to_string())).unwrap();
}

#[test]
fn a_client_of_the_live_view_receives_a_robots_state_and_a_client_that_never_reads_stalls_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let deadline = Instant::now() + Duration::from_secs(60);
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
    let v = summary(d);
    assert_eq!(v["frames_seen"], 400_001, "every step checked: {v:#}");
    drop(silent);
}
