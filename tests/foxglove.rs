//! Foxglove, as a Foxglove user meets it: a live WebSocket client speaking
//! Foxglove's v1 WebSocket protocol (`foxglove.sdk.v1`, the current name of
//! `foxglove.websocket.v1`) to `pointwise launch --foxglove` during a real run,
//! and every message of a recording validated by independent Python tools
//! (the PyPI `mcap` reader, `jsonschema`, `protobuf`).
//!
//! The Python check needs `python3` with `mcap`, `jsonschema` and `protobuf`.
//! Without them the test says so and passes, unless
//! `POINTWISE_REQUIRE_CROSSCHECKS=1` (set by `.ci/run`, which installs them)
//! makes a missing package a failure.

mod common;

use common::*;
use foxglove::messages::SceneUpdate;
use foxglove::Decode;
use std::collections::BTreeMap;
use std::net::TcpStream;
use std::process::Command;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// Seconds of control in the live run: long enough for a client to connect
/// and subscribe on a loaded machine.
const LIVE_RUN: &str =
    "[realtime]\nfifo_priority = 0\nlock_memory = false\n[timing]\nduration_s = 3.0\n";

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// Connects with the Foxglove subprotocol, retrying until the server is up
/// (while `server` runs).
fn connect(
    port: u16,
    within: Duration,
    server: &mut Daemon,
) -> Result<WebSocket<MaybeTlsStream<TcpStream>>, String> {
    let started = Instant::now();
    loop {
        let mut request = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        // The Foxglove SDK 0.30 server negotiates the v1 protocol under its
        // current name, `foxglove.sdk.v1` (the messages of the former
        // `foxglove.websocket.v1`: serverInfo, advertise with inline
        // schemas, subscribe, binary message data); it refuses a client
        // that offers only the old name. A client offering both gets v1.
        request.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            "foxglove.websocket.v1, foxglove.sdk.v1".parse().unwrap(),
        );
        match tungstenite::connect(request) {
            Ok((socket, response)) => {
                assert_eq!(
                    response.headers()["Sec-WebSocket-Protocol"],
                    "foxglove.sdk.v1"
                );
                if let MaybeTlsStream::Plain(s) = socket.get_ref() {
                    s.set_read_timeout(Some(Duration::from_millis(200)))
                        .unwrap();
                }
                return Ok(socket);
            }
            Err(_) if started.elapsed() < within && server.is_running() => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => return Err(format!("no Foxglove server on port {port}: {e}")),
        }
    }
}

/// What a client received from a Foxglove server.
struct Received {
    /// The robot whose channels are subscribed to.
    robot: String,
    /// The `serverInfo` message.
    server_info: Option<serde_json::Value>,
    /// Schema name of each subscribed topic suffix.
    schemas: BTreeMap<String, String>,
    /// Payloads received per topic suffix.
    received: BTreeMap<String, Vec<Vec<u8>>>,
    /// Topic suffix of each subscription id.
    subscriptions: BTreeMap<u32, String>,
}

/// Subscribes to `/pointwise/ROBOT/{w}` for each `w` of `wanted` as the
/// server advertises them and reads until each has `min_each` messages (or
/// 30 s pass, or the server closes).
fn receive(
    socket: &mut WebSocket<MaybeTlsStream<TcpStream>>,
    robot: &str,
    wanted: &[&str],
    min_each: usize,
) -> Received {
    let mut out = Received {
        robot: robot.to_owned(),
        server_info: None,
        schemas: BTreeMap::new(),
        received: BTreeMap::new(),
        subscriptions: BTreeMap::new(),
    };
    receive_more(socket, wanted, min_each, &mut out);
    out
}

/// [`receive`] on a connection that has already received `out`.
fn receive_more(
    socket: &mut WebSocket<MaybeTlsStream<TcpStream>>,
    wanted: &[&str],
    min_each: usize,
    out: &mut Received,
) {
    let subscriptions = &mut out.subscriptions;
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(30) {
        let enough = wanted.iter().all(|w| {
            out.received
                .get(*w)
                .is_some_and(|v| v.len() >= min_each.min(sent_at_most(w)))
        });
        if enough {
            break;
        }
        let message = match socket.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(_) => break,
        };
        match message {
            Message::Text(text) => {
                let v: serde_json::Value = serde_json::from_str(&text).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => out.server_info = Some(v),
                    Some("advertise") => {
                        let mut subscribe = Vec::new();
                        for c in v["channels"].as_array().unwrap() {
                            let topic = c["topic"].as_str().unwrap();
                            for w in wanted {
                                if topic == format!("/pointwise/{}/{w}", out.robot) {
                                    let id = subscriptions.len() as u32 + 1;
                                    subscriptions.insert(id, w.to_string());
                                    out.schemas.insert(
                                        w.to_string(),
                                        c["schemaName"].as_str().unwrap().into(),
                                    );
                                    subscribe.push(serde_json::json!({
                                        "id": id, "channelId": c["id"]
                                    }));
                                }
                            }
                        }
                        if !subscribe.is_empty() {
                            let request = serde_json::json!({
                                "op": "subscribe", "subscriptions": subscribe
                            });
                            socket.send(Message::text(request.to_string())).unwrap();
                        }
                    }
                    _ => {}
                }
            }
            Message::Binary(data) => {
                // Message Data: opcode 1, subscription id (u32), log time (u64), payload.
                assert!(data.len() > 13, "a message data frame");
                if data[0] != 1 {
                    continue;
                }
                let id = u32::from_le_bytes(data[1..5].try_into().unwrap());
                let time = u64::from_le_bytes(data[5..13].try_into().unwrap());
                assert!(
                    time > 1_577_836_800_000_000_000,
                    "Unix-epoch log time {time}"
                );
                let topic = subscriptions[&id].clone();
                out.received
                    .entry(topic)
                    .or_default()
                    .push(data[13..].to_vec());
            }
            _ => {}
        }
    }
}

/// Messages a viewer gets on the channel `w` at most: the arm's model goes
/// to each viewer once.
fn sent_at_most(w: &str) -> usize {
    if w == "model" {
        1
    } else {
        usize::MAX
    }
}

/// The channels a live client of these tests subscribes to.
const LIVE_CHANNELS: [&str; 3] = ["joint_state", "transforms", "telemetry"];

/// Runs `pointwise launch --config cfg --foxglove=127.0.0.1:PORT`, connects
/// a Foxglove WebSocket client, takes at least 100 messages of each of
/// [`LIVE_CHANNELS`] and checks the launch succeeds and what every live
/// client must see: the server's name, each channel's schema, the counts.
fn watch_live(cfg: &std::path::Path, robot: &str, extra: &[&str]) -> Received {
    let port = free_port();
    let mut launch = Daemon::spawn(
        "launch --foxglove",
        Command::new(pointwise_bin())
            .args(["launch", "--config"])
            .arg(cfg)
            .arg(format!("--foxglove=127.0.0.1:{port}")),
    );
    let mut socket = match connect(port, Duration::from_secs(20), &mut launch) {
        Ok(s) => s,
        Err(e) => {
            let out = launch.wait(Duration::from_secs(30));
            panic!("{e}; launch: {}", String::from_utf8_lossy(&out.stderr));
        }
    };
    let channels: Vec<&str> = LIVE_CHANNELS.iter().chain(extra).copied().collect();
    let live = receive(&mut socket, robot, &channels, 100);
    let _ = socket.close(None);
    let out = launch.wait(Duration::from_secs(30));
    assert_success("launch --foxglove", &out);
    let info = live.server_info.as_ref().expect("a serverInfo message");
    assert_eq!(info["name"], "pointwise");
    assert_eq!(live.schemas["joint_state"], "pointwise.JointState");
    assert_eq!(live.schemas["transforms"], "foxglove.FrameTransforms");
    assert_eq!(live.schemas["telemetry"], "pointwise.Telemetry");
    for w in LIVE_CHANNELS {
        let n = live.received.get(w).map_or(0, Vec::len);
        assert!(n >= 100, "{w}: {n} messages");
    }
    live
}

/// Every live telemetry record has one torque per joint of `bound`, each
/// inside it, and the transforms name every frame of `frames`.
fn assert_live_arm(live: &Received, bound: &[f64], frames: &[&str]) {
    let received = |w: &str| live.received.get(w).cloned().unwrap_or_default();
    for payload in &received("telemetry") {
        let v: serde_json::Value = serde_json::from_slice(payload).unwrap();
        let tau = v["tau_nm"].as_array().expect("tau_nm");
        assert_eq!(tau.len(), bound.len(), "one torque per joint: {v}");
        for (t, max) in tau.iter().zip(bound) {
            let t = t.as_f64().unwrap();
            assert!(t.abs() <= *max, "torque {t} out of ±{max}");
        }
        assert!(v["faults"]["qp_failed"].is_boolean());
    }
    for payload in &received("joint_state") {
        let v: serde_json::Value = serde_json::from_slice(payload).unwrap();
        let q = v["q_rad"].as_array().expect("q_rad");
        assert_eq!(q.len(), bound.len(), "one angle per joint: {v}");
        assert!(q.iter().all(|a| a.as_f64().unwrap().is_finite()), "{v}");
    }
    // The transforms are protobuf; their frame names are plain bytes in them.
    let t = &received("transforms")[0];
    for frame in frames {
        assert!(
            t.windows(frame.len()).any(|w| w == frame.as_bytes()),
            "frame {frame} in the transforms"
        );
    }
}

#[test]
fn a_foxglove_client_receives_joint_states_transforms_and_telemetry_of_a_live_run() {
    let _turn = take_turn();
    let env = TestEnv::new("foxglove-live");
    let cfg = env.config("live.toml", "realtime", LIVE_RUN);
    let live = watch_live(&cfg, "scara", &[]);
    assert_live_arm(&live, &[4.0, 2.0], &["base", "link1", "link2", "tip"]);
}

/// The Panda live in Foxglove: 7-joint states and telemetry, every torque
/// inside the Panda's limits, its frames by the URDF's link names.
#[test]
fn a_foxglove_client_sees_the_panda_live_by_its_urdf_link_names() {
    let _turn = take_turn();
    let env = TestEnv::new("foxglove-live-panda");
    let cfg = panda_config(&env, "realtime");
    let live = watch_live(&cfg, "panda", &["model"]);
    let mut frames: Vec<String> = (0..=7).map(|i| format!("panda_link{i}")).collect();
    frames.push("panda_hand_tcp".into());
    let frames: Vec<&str> = frames.iter().map(String::as_str).collect();
    assert_live_arm(&live, &[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0], &frames);
    // The arm's meshes, once to this viewer, however late it subscribed.
    assert_eq!(live.schemas["model"], "foxglove.SceneUpdate");
    let models = &live.received["model"];
    assert_eq!(models.len(), 1);
    let model = SceneUpdate::decode(models[0].as_slice()).unwrap();
    assert_eq!(model.entities.len(), 11);
    let link0 = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config/robots/panda/meshes/visual/link0.dae"),
    )
    .unwrap();
    let first = &model.entities[0];
    assert_eq!(first.frame_id, "panda_link0");
    assert!(first.models[0].data == link0, "link0.dae embedded");
}

/// `None` when python3 has the three packages, else why not.
fn python_packages_missing() -> Option<String> {
    python_imports_missing("mcap, jsonschema, google.protobuf")
}

#[test]
fn every_message_of_a_recording_validates_against_its_schema_in_python() {
    if let Some(why) = python_packages_missing() {
        let required = std::env::var("POINTWISE_REQUIRE_CROSSCHECKS").is_ok_and(|v| v == "1");
        assert!(!required, "POINTWISE_REQUIRE_CROSSCHECKS=1 but: {why}");
        eprintln!("SKIPPED: needs python3 with `pip install mcap jsonschema protobuf` ({why})");
        return;
    }
    let _turn = take_turn();
    let env = TestEnv::new("foxglove-validate");
    let cfg = env.config(
        "short.toml",
        "lockstep",
        "[realtime]\nfifo_priority = 0\nlock_memory = false\n[timing]\nduration_s = 0.5\n",
    );
    let path = env.path("run.mcap");
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--record")
        .arg(&path)
        .output()
        .unwrap();
    assert_success("launch --record", &out);
    let v = validate_recording(&path);
    let by_schema = &v["by_schema"];
    // 0.5 s at 1 kHz: 501 telemetry records, each with transforms and two poses.
    assert_eq!(by_schema["pointwise.Telemetry"], 501, "{v}");
    assert_eq!(by_schema["foxglove.FrameTransforms"], 501, "{v}");
    assert_eq!(by_schema["foxglove.PoseInFrame"], 1002, "{v}");
    assert!(by_schema["foxglove.SceneUpdate"].as_u64() >= Some(1), "{v}");
    assert!(
        by_schema["pointwise.JointState"].as_u64() >= Some(501),
        "{v}"
    );
    assert_eq!(v["messages"], v["validated"]);

    // An independent validator must also say no: a message with a field
    // missing fails the schema of its channel.
    let corrupt = env.path("bad.json");
    std::fs::write(&corrupt, br#"{"sequence": 1}"#).unwrap();
    let check = format!(
        "import json, sys, jsonschema\nfrom mcap.reader import make_reader\n\
         r = make_reader(open({:?}, 'rb'))\n\
         s = next(s for s in r.get_summary().schemas.values() if s.name == 'pointwise.Telemetry')\n\
         jsonschema.validate(json.load(open({:?})), json.loads(s.data))\n",
        path.display().to_string(),
        corrupt.display().to_string()
    );
    let out = Command::new("python3")
        .args(["-c", &check])
        .output()
        .unwrap();
    assert!(
        !out.status.success(),
        "an incomplete telemetry message validated"
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("is a required property"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `pointwise replay FILE ARGS... --live=127.0.0.1:PORT` on a free port.
fn serve_replay(path: &std::path::Path, args: &[&str]) -> (Daemon, u16) {
    let port = free_port();
    let replay = Daemon::spawn(
        "replay",
        Command::new(pointwise_bin())
            .arg("replay")
            .arg(path)
            .args(args)
            .arg(format!("--live=127.0.0.1:{port}")),
    );
    (replay, port)
}

/// A client of `replay` on `port` (the replay handed back), or a panic with
/// the replay's stderr.
fn connect_to_replay(
    port: u16,
    mut replay: Daemon,
) -> (Daemon, WebSocket<MaybeTlsStream<TcpStream>>) {
    match connect(port, Duration::from_secs(20), &mut replay) {
        Ok(s) => (replay, s),
        Err(e) => {
            let out = replay.wait(Duration::from_secs(30));
            panic!("{e}; replay: {}", String::from_utf8_lossy(&out.stderr));
        }
    }
}

#[test]
fn a_recording_is_read_back_by_info_plot_and_replay() {
    let _turn = take_turn();
    let env = TestEnv::new("foxglove-readback");
    let cfg = env.config(
        "short.toml",
        "lockstep",
        "[realtime]\nfifo_priority = 0\nlock_memory = false\n[timing]\nduration_s = 0.5\n",
    );
    let path = env.path("run.mcap");
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--record")
        .arg(&path)
        .output()
        .unwrap();
    assert_success("launch --record", &out);

    // info: channels with counts, the lockstep run's 0.5 s of log time, no
    // drops, the run's configuration.
    let out = Command::new(pointwise_bin())
        .arg("info")
        .arg(&path)
        .output()
        .unwrap();
    assert_success("info", &out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("complete:  yes"), "{text}");
    assert!(text.contains("(0.500 s of log time)"), "{text}");
    let count = |topic: &str| -> u64 {
        let line = text
            .lines()
            .find(|l| {
                l.trim_start()
                    .starts_with(&format!("/pointwise/scara/{topic} "))
            })
            .unwrap_or_else(|| panic!("no {topic} in {text}"));
        line.split_whitespace().nth(1).unwrap().parse().unwrap()
    };
    assert_eq!(count("telemetry"), 501);
    assert_eq!(count("transforms"), 501);
    assert_eq!(count("torque_cmd"), 501);
    assert!(text.contains("recorder:  dropped 0 "), "{text}");
    assert!(text.contains("clock lockstep"), "{text}");
    assert!(
        text.contains(&format!("prefix = \"{}\"", env.prefix)),
        "{text}"
    );

    // plot: Fig. 4-7 from the recording's telemetry.
    let figs = env.path("figs");
    let out = Command::new(pointwise_bin())
        .arg("plot")
        .arg(&path)
        .arg("--out")
        .arg(&figs)
        .output()
        .unwrap();
    assert_success("plot FILE.mcap", &out);
    for stem in [
        "fig4_tip_path",
        "fig5_gains",
        "fig6_xy_errors",
        "fig7_torques",
    ] {
        for ext in ["png", "svg"] {
            let f = figs.join(format!("{stem}.{ext}"));
            assert!(
                f.metadata().is_ok_and(|m| m.len() > 1000),
                "{}",
                f.display()
            );
        }
    }

    // replay: the same channels and messages, live.
    let (replay, port) = serve_replay(&path, &[]);
    let (replay, mut socket) = connect_to_replay(port, replay);
    let mut live = receive(&mut socket, "scara", &["telemetry", "scene"], 1);
    // The replay goes on to the file's end; read what else comes.
    receive_more(&mut socket, &["telemetry"], 400, &mut live);
    let _ = socket.close(None);
    let out = replay.wait(Duration::from_secs(30));
    assert_success("replay", &out);
    assert_eq!(live.schemas["telemetry"], "pointwise.Telemetry");
    assert_eq!(live.schemas["scene"], "foxglove.SceneUpdate");
    let telemetry = live.received["telemetry"].len();
    assert!(
        (400..=501).contains(&telemetry),
        "{telemetry} telemetry records replayed"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("replay: "), "{stderr}");
}

/// A replayed Panda recording gives its meshes to the first viewer at their
/// place in the file, and to a viewer that connects after that on its own
/// subscription: once each.
#[test]
fn a_replay_gives_the_arm_model_to_a_viewer_that_connects_late() {
    let _turn = take_turn();
    let env = TestEnv::new("foxglove-replay-model");
    let cfg = panda_config(&env, "lockstep");
    let path = env.path("panda.mcap");
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(env.path("run"))
        .arg("--record")
        .arg(&path)
        .output()
        .unwrap();
    assert_success("launch --record", &out);
    // A quarter speed: the 2.5 s run plays for about 10 s.
    let (replay, port) = serve_replay(&path, &["--rate", "0.25"]);
    let (replay, mut first) = connect_to_replay(port, replay);
    let early = receive(&mut first, "panda", &["model", "telemetry"], 200);
    assert_eq!(early.received["model"].len(), 1, "the first viewer");
    // The model went out with the first cycle, 200 cycles ago.
    let (replay, mut late) = connect_to_replay(port, replay);
    let later = receive(&mut late, "panda", &["model", "telemetry"], 100);
    let models = &later.received["model"];
    assert_eq!(models.len(), 1, "the late viewer gets the model once");
    let model = SceneUpdate::decode(models[0].as_slice()).unwrap();
    assert_eq!(model.entities.len(), 11);
    assert!(later.received["telemetry"].len() >= 100);
    let _ = first.close(None);
    let _ = late.close(None);
    replay.signal(libc::SIGINT);
    let out = replay.wait(Duration::from_secs(30));
    assert_success("replay, stopped by SIGINT", &out);
}
