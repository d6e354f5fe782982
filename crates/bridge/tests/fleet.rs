//! A fleet on the loopback interface: real daemons on iceoryx2 shared
//! memory, a real bridge process, and remote tools (or this test's own Zenoh
//! peer) connected to it over `tcp/127.0.0.1:PORT`, multicast scouting off.

mod common;

use common::*;
use pointwise_bridge::frame;
use pointwise_bridge::remote::{Inbound, Received};
use std::process::Command;
use std::time::{Duration, Instant};

/// (topic, JSON) of every `pointwise.*` message of an MCAP file, in order.
fn json_messages(path: &std::path::Path) -> Vec<(String, serde_json::Value)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter_map(|m| {
            let m = m.unwrap();
            (m.channel.message_encoding == "json").then(|| {
                (
                    m.channel.topic.clone(),
                    serde_json::from_slice(&m.data).unwrap(),
                )
            })
        })
        .collect()
}

fn telemetry_of(messages: &[(String, serde_json::Value)]) -> Vec<serde_json::Value> {
    messages
        .iter()
        .filter(|(t, _)| t.ends_with("/telemetry"))
        .map(|(_, v)| v.clone())
        .collect()
}

#[test]
fn a_remote_recorder_holds_every_telemetry_message_of_a_lockstep_run_in_order() {
    let env = TestEnv::new("remote-record");
    let cfg = env.config("run.toml", "", "lockstep");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let bridge = start_bridge(
        &env,
        "bridge",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--host",
            &env.host,
            "--listen",
            &endpoint,
        ],
    );

    // The remote recorder, through `pointwise record --zenoh`.
    let (remote_mcap, ready) = (env.path("remote.mcap"), env.path("recorder.ready"));
    let mut recorder = Daemon::spawn(
        "pointwise record --zenoh",
        Command::new(sibling("pointwise"))
            .args([
                "record", "--zenoh", &endpoint, "--host", &env.host, "--config",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(&remote_mcap)
            .arg("--ready-file")
            .arg(&ready),
    );
    wait_for_file(&ready, Duration::from_secs(20), &mut recorder);

    // The run, recorded on its own host too (launch --record) for comparison.
    let local_mcap = env.path("local.mcap");
    let run = Command::new(sibling("pointwise"))
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--record")
        .arg(&local_mcap)
        .arg("--out")
        .arg(env.path("run"))
        .output()
        .unwrap();
    assert_success("launch --record", &run);
    std::thread::sleep(Duration::from_millis(1000));
    recorder.signal(libc::SIGTERM);
    let out = recorder.wait(Duration::from_secs(20));
    assert_success("pointwise record --zenoh", &out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("link gaps marked 0") && stderr.contains("refused 0"),
        "{stderr}"
    );

    let local = telemetry_of(&json_messages(&local_mcap));
    let remote = telemetry_of(&json_messages(&remote_mcap));
    assert!(
        local.len() >= 1982,
        "local recording: {} records",
        local.len()
    );
    let sequences: Vec<u64> = remote
        .iter()
        .map(|v| v["sequence"].as_u64().unwrap())
        .collect();
    let expected: Vec<u64> = (1..=local.len() as u64).collect();
    assert_eq!(sequences, expected, "every telemetry record, in order");
    assert_eq!(remote, local, "the same values as the local recording");

    bridge.signal(libc::SIGTERM);
    let out = bridge.wait(Duration::from_secs(10));
    assert_success("pointwise-bridge", &out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("dropped 0 the network could not take"),
        "{stderr}"
    );
}

#[test]
fn killing_the_bridge_mid_run_leaves_the_path_error_and_overruns_unchanged() {
    let env = TestEnv::new("bridge-kill");
    let alone = env.config("alone.toml", "alone/", "lockstep");
    let bridged = env.config("bridged.toml", "bridged/", "lockstep");
    let pointwise = sibling("pointwise");

    // Without a bridge.
    let out = Command::new(&pointwise)
        .args(["launch", "--config"])
        .arg(&alone)
        .arg("--out")
        .arg(env.path("alone"))
        .output()
        .unwrap();
    assert_success("launch without a bridge", &out);

    // With a bridge, killed with SIGKILL while the run goes on.
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let bridge = start_bridge(
        &env,
        "bridge",
        &[
            "--config",
            bridged.to_str().unwrap(),
            "--host",
            &env.host,
            "--listen",
            &endpoint,
        ],
    );
    let session = session_to(port);
    let mut inbound = Inbound::open(&session, &frame::key(&env.host, "*", "*")).unwrap();
    let start = Instant::now();
    while !matches!(
        inbound.recv(Duration::from_millis(100)),
        Some((_, _, Received::Status(_)))
    ) {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no bridge status"
        );
    }
    let mut launch = Daemon::spawn(
        "launch with a bridge",
        Command::new(&pointwise)
            .args(["launch", "--config"])
            .arg(&bridged)
            .arg("--out")
            .arg(env.path("bridged")),
    );
    let mut seen = 0;
    while seen < 100 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no telemetry over Zenoh"
        );
        if let Some((_, _, Received::Telemetry(t))) = inbound.recv(Duration::from_millis(100)) {
            seen = t.sequence;
        }
    }
    bridge.signal(libc::SIGKILL);
    assert!(
        launch.is_running(),
        "the run ended before the bridge was killed"
    );
    let _ = bridge.wait(Duration::from_secs(5));
    let out = launch.wait(Duration::from_secs(60));
    assert_success("launch with a killed bridge", &out);

    let a = read_json(&env.path("alone").join("summary.json"));
    let b = read_json(&env.path("bridged").join("summary.json"));
    for key in [
        "steps",
        "max_path_error_mm",
        "mean_path_error_mm",
        "max_abs_torque_nm",
        "overruns",
        "stale_states",
        "telemetry_dropped",
        "out_of_bounds_commands",
    ] {
        assert_eq!(
            a[key], b[key],
            "{key}: without {} / with a killed bridge {}",
            a[key], b[key]
        );
    }
    assert_eq!(b["out_of_bounds_commands"], 0);
}

#[test]
fn status_lists_every_robot_of_every_host() {
    let env = TestEnv::new("remote-status");
    let one = env.config("one.toml", "one/", "realtime");
    let two = env.config("two.toml", "two/", "realtime");
    let (p1, p2) = (free_port(), free_port());
    let (h1, h2) = (format!("{}-a", env.host), format!("{}-b", env.host));
    let (e1, e2) = (format!("tcp/127.0.0.1:{p1}"), format!("tcp/127.0.0.1:{p2}"));
    // Two hosts: the second bridge connects to the first (peer mode).
    let b1 = start_bridge(
        &env,
        "b1",
        &[
            "--config",
            one.to_str().unwrap(),
            "--host",
            &h1,
            "--listen",
            &e1,
        ],
    );
    let b2 = start_bridge(
        &env,
        "b2",
        &[
            "--config",
            two.to_str().unwrap(),
            "--host",
            &h2,
            "--rate",
            "50",
            "--listen",
            &e2,
            "--connect",
            &e1,
        ],
    );
    // A plant holding still on each robot gives joint states but no telemetry.
    let plant = |cfg: &std::path::Path| {
        Daemon::spawn(
            "plant-sim",
            Command::new(sibling("plant-sim"))
                .arg("--config")
                .arg(cfg)
                .arg("--hold"),
        )
    };
    let (_plant1, _plant2) = (plant(&one), plant(&two));
    std::thread::sleep(Duration::from_millis(500));
    let out = Command::new(sibling("pointwise"))
        .args(["status", "--json", "--timeout", "2", "--zenoh", &e1])
        .output()
        .unwrap();
    assert_success("pointwise status --zenoh", &out);
    let robots: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let robots = robots.as_array().unwrap();
    let hosts: Vec<(&str, &str)> = robots
        .iter()
        .map(|r| (r["host"].as_str().unwrap(), r["robot"].as_str().unwrap()))
        .collect();
    assert_eq!(
        hosts,
        [(h1.as_str(), "scara"), (h2.as_str(), "scara")],
        "{robots:?}"
    );
    for r in robots {
        assert!(r["last_state_sequence"].as_u64().is_some(), "{r}");
        assert!(
            r["bridge"]["forwarded"]["joint_state"].as_u64().unwrap() > 0,
            "{r}"
        );
        assert_eq!(r["refused"], 0);
    }
    assert_eq!(robots[0]["prefix"], format!("{}one/", env.prefix));
    // The second bridge forwards at most 50 joint states a second.
    let b = &robots[1]["bridge"];
    assert_eq!(b["rate_hz"], 50.0);
    let forwarded = b["forwarded"]["joint_state"].as_u64().unwrap();
    let limit = 50.0 * b["uptime_s"].as_f64().unwrap() + 2.0;
    assert!(forwarded as f64 <= limit, "{forwarded} forwarded in {b}");
    drop((b1, b2));
}

/// Sends `request` to the bridge's control queryable until a reply comes
/// (the queryable's declaration reaches this peer shortly after connecting).
fn remote_call(
    session: &zenoh::Session,
    key: &str,
    request: pointwise_driver::ipc::ControlRequest,
) -> Result<pointwise_driver::ipc::ControlResponse, String> {
    use pointwise_driver::ipc::{ControlRequest, ControlResponse, Message};
    use zenoh::Wait;
    let start = Instant::now();
    loop {
        let replies = session
            .get(key)
            .payload(frame::bytes_of(&request))
            .attachment(<ControlRequest as Message>::TYPE_NAME)
            .timeout(Duration::from_secs(3))
            .wait()
            .unwrap();
        if let Ok(reply) = replies.recv() {
            return match reply.result() {
                Ok(sample) => {
                    let name = sample.attachment().map(|a| a.to_bytes());
                    Ok(frame::decode::<ControlResponse>(
                        name.as_deref(),
                        &sample.payload().to_bytes(),
                    )
                    .unwrap())
                }
                Err(e) => Err(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned()),
            };
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no reply from {key}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn allow_control_behind_access_control_reaches_the_controller() {
    use pointwise_driver::ipc::{lifecycle, outcome, request, ControlRequest};
    let env = TestEnv::new("remote-control");
    let cfg = env.config("run.toml", "", "realtime");
    let acl = env.path("acl.json5");
    std::fs::write(
        &acl,
        r#"{ access_control: { enabled: true, default_permission: "allow", rules: [], subjects: [], policies: [] } }"#,
    )
    .unwrap();
    let _plant = Daemon::spawn(
        "plant-sim",
        Command::new(sibling("plant-sim"))
            .arg("--config")
            .arg(&cfg)
            .arg("--hold"),
    );
    let controller = Daemon::spawn(
        "controller",
        Command::new(sibling("pointwise"))
            .args(["controller", "--hold", "--inactive", "--config"])
            .arg(&cfg)
            .arg("--report")
            .arg(env.path("controller.json")),
    );
    let port = free_port();
    let bridge = start_bridge(
        &env,
        "bridge",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--host",
            &env.host,
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
            "--zenoh-config",
            acl.to_str().unwrap(),
            "--allow-control",
            "--rate",
            "50",
        ],
    );
    let bridge_started = Instant::now();
    let session = session_to(port);
    let key = frame::key(&env.host, "scara", "control");
    // The controller's control service may not exist for a moment yet.
    let start = Instant::now();
    let status = loop {
        match remote_call(
            &session,
            &key,
            ControlRequest::new(request::STATUS, 0, "scara", "", ""),
        ) {
            Ok(r) => break r,
            Err(e) => {
                assert!(start.elapsed() < Duration::from_secs(15), "{e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    };
    assert_eq!(status.outcome, outcome::DONE);
    assert_eq!(status.lifecycle, lifecycle::INACTIVE);
    let activated = remote_call(
        &session,
        &key,
        ControlRequest::new(request::ACTIVATE, 0, "scara", "", ""),
    )
    .unwrap();
    assert_eq!(activated.outcome, outcome::DONE);
    assert_eq!(activated.lifecycle, lifecycle::ACTIVE);
    // A robot the bridge does not forward gets an error reply, not silence.
    let other = frame::key(&env.host, "other", "control");
    let refused = remote_call(
        &session,
        &other,
        ControlRequest::new(request::STATUS, 0, "other", "", ""),
    );
    assert!(refused.unwrap_err().contains("no robot forwarded"));

    // The controller's 1 kHz telemetry went out at most 50 times a second.
    std::thread::sleep(Duration::from_millis(500));
    let seconds = bridge_started.elapsed().as_secs_f64();
    bridge.signal(libc::SIGTERM);
    let out = bridge.wait(Duration::from_secs(10));
    assert_success("bridge", &out);
    let line = String::from_utf8_lossy(&out.stderr).to_string();
    let number_after = |label: &str| -> u64 {
        let at = line
            .find(label)
            .unwrap_or_else(|| panic!("{label:?} in {line}"))
            + label.len();
        line[at..]
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let (telemetry, decimated) = (number_after("telemetry "), number_after("decimated "));
    assert!(
        telemetry as f64 <= 50.0 * seconds + 2.0,
        "{telemetry} in {seconds} s: {line}"
    );
    assert!(decimated > 10 * telemetry, "{line}");
    controller.signal(libc::SIGTERM);
    let _ = controller.wait(Duration::from_secs(10));
}

#[test]
fn a_remote_recorder_marks_the_gap_of_a_restarted_bridge_and_records_on() {
    let env = TestEnv::new("remote-gap");
    let cfg = env.config("run.toml", "", "realtime");
    let _plant = Daemon::spawn(
        "plant-sim",
        Command::new(sibling("plant-sim"))
            .arg("--config")
            .arg(&cfg)
            .arg("--hold"),
    );
    let controller = Daemon::spawn(
        "controller",
        Command::new(sibling("pointwise"))
            .args(["controller", "--hold", "--config"])
            .arg(&cfg)
            .arg("--report")
            .arg(env.path("controller.json")),
    );
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let bridge_args = [
        "--config",
        cfg.to_str().unwrap(),
        "--host",
        &env.host,
        "--listen",
        &endpoint,
    ];
    let first = start_bridge(&env, "first", &bridge_args);
    let (mcap_path, ready) = (env.path("remote.mcap"), env.path("recorder.ready"));
    let mut recorder = Daemon::spawn(
        "pointwise record --zenoh",
        Command::new(sibling("pointwise"))
            .args([
                "record", "--zenoh", &endpoint, "--host", &env.host, "--gap-ms", "300", "--config",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(&mcap_path)
            .arg("--ready-file")
            .arg(&ready),
    );
    wait_for_file(&ready, Duration::from_secs(20), &mut recorder);
    std::thread::sleep(Duration::from_millis(700));
    first.signal(libc::SIGKILL);
    let _ = first.wait(Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(800));
    let second = start_bridge(&env, "second", &bridge_args);
    std::thread::sleep(Duration::from_millis(2500));
    recorder.signal(libc::SIGTERM);
    let out = recorder.wait(Duration::from_secs(20));
    assert_success("pointwise record --zenoh", &out);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("link gaps marked 0"), "{stderr}");

    let messages = json_messages(&mcap_path);
    let sequences: Vec<u64> = telemetry_of(&messages)
        .iter()
        .map(|v| v["sequence"].as_u64().unwrap())
        .collect();
    let jump = sequences
        .windows(2)
        .position(|w| w[1] > w[0] + 100)
        .unwrap_or_else(|| {
            panic!(
                "no gap of more than 100 records in {} records",
                sequences.len()
            )
        });
    assert!(jump >= 300, "recorded before the kill: {jump}");
    assert!(
        sequences.len() - jump > 1000,
        "recorded after the restart: {}",
        sequences.len() - jump
    );
    assert!(sequences.windows(2).all(|w| w[1] > w[0]), "in order");
    let bytes = std::fs::read(&mcap_path).unwrap();
    let gaps: Vec<String> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.ends_with("/log"))
        .map(|m| String::from_utf8_lossy(&m.data).into_owned())
        .filter(|text| text.contains("link gap"))
        .collect();
    assert!(
        gaps.iter().any(|g| g.contains("telemetry sequences")),
        "no sequence gap on the log channel: {gaps:?}"
    );
    drop(second);
    controller.signal(libc::SIGTERM);
    let _ = controller.wait(Duration::from_secs(10));
}
