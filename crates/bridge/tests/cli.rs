//! The bridge binary as a user meets it: refusals with one clear line and a
//! non-zero exit, and the receiving side's layout check. (As a test target
//! this also makes `cargo test --workspace` build `pointwise-bridge`, which
//! `pointwise record --zenoh` and `status --zenoh` run.)

mod common;

use common::*;
use pointwise_bridge::forward::STATUS_TYPE_NAME;
use pointwise_bridge::frame::{self, bytes_of};
use pointwise_driver::ipc::{fault, Message, Telemetry, LAYOUT_VERSION};
use std::process::Command;
use std::time::{Duration, Instant};
use zenoh::Wait;

fn one_line_error(out: &std::process::Output) -> String {
    assert!(!out.status.success(), "expected a failure");
    assert_eq!(out.status.code(), Some(1), "exit code");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    stderr
}

#[test]
fn allow_control_is_refused_without_access_control_or_tls() {
    let env = TestEnv::new("allow-control");
    let port = free_port();
    let started = Instant::now();
    let out = Command::new(bridge_bin())
        .args([
            "--robot",
            "scara",
            "--prefix",
            &env.prefix,
            "--host",
            &env.host,
        ])
        .args([
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
            "--allow-control",
        ])
        .output()
        .unwrap();
    let line = one_line_error(&out);
    assert!(
        line.contains("--allow-control needs Zenoh access control"),
        "{line}"
    );
    assert!(started.elapsed() < Duration::from_secs(5));

    // With access control enabled in the Zenoh configuration it starts.
    let zcfg = env.path("acl.json5");
    std::fs::write(
        &zcfg,
        r#"{ access_control: { enabled: true, default_permission: "allow", rules: [], subjects: [], policies: [] } }"#,
    )
    .unwrap();
    let bridge = start_bridge(
        &env,
        "acl",
        &[
            "--robot",
            "scara",
            "--prefix",
            &env.prefix,
            "--host",
            &env.host,
            "--listen",
            &format!("tcp/127.0.0.1:{}", free_port()),
            "--zenoh-config",
            zcfg.to_str().unwrap(),
            "--allow-control",
        ],
    );
    bridge.signal(libc::SIGTERM);
    let out = bridge.wait(Duration::from_secs(10));
    assert_success("bridge with access control", &out);
}

#[test]
fn bad_endpoints_and_names_are_one_line_errors() {
    for args in [
        &["--robot", "r", "--listen", "127.0.0.1:7447"][..],
        &["--robot", "r", "--connect", "udp/127.0.0.1:7447"],
        &["--robot", "r"],
        &["--robot", "a/b", "--listen", "tcp/127.0.0.1:1"],
        &["status", "--connect", "tcp/127.0.0.1:1", "--window", "nan"],
    ] {
        let out = Command::new(bridge_bin()).args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(!out.status.success(), "{args:?} succeeded");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    }
}

#[test]
fn a_message_of_another_layout_version_is_refused_and_counted() {
    let env = TestEnv::new("foreign-layout");
    let port = free_port();
    let status = Daemon::spawn(
        "pointwise-bridge status",
        Command::new(bridge_bin()).args([
            "status",
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
            "--window",
            "4",
            "--json",
        ]),
    );
    // This test plays a bridge of another build.
    let session = session_to(port);
    let key = frame::key(&env.host, "scara", "telemetry");
    let publisher = session.declare_publisher(key.clone()).wait().unwrap();
    let start = Instant::now();
    while !publisher.matching_status().wait().unwrap().matching() {
        assert!(
            start.elapsed() < Duration::from_secs(3),
            "the status tool never subscribed"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut good = Telemetry {
        fault_flags: fault::OVERRUN | fault::TRACKING_LOST,
        ..Telemetry::default()
    };
    let mut newer = good;
    newer.layout_version = LAYOUT_VERSION + 1;
    let name = Telemetry::TYPE_NAME;
    for seq in 1..=3u64 {
        good.sequence = seq;
        newer.sequence = seq;
        publisher
            .put(bytes_of(&good))
            .attachment(name)
            .wait()
            .unwrap();
        publisher
            .put(bytes_of(&newer))
            .attachment(name)
            .wait()
            .unwrap();
        // Another build's type name, and a payload of another size.
        publisher
            .put(bytes_of(&good))
            .attachment("pointwise_Telemetry_v999")
            .wait()
            .unwrap();
        publisher
            .put(&bytes_of(&good)[..100])
            .attachment(name)
            .wait()
            .unwrap();
    }
    // A status sample that is not JSON is ignored, not fatal.
    session
        .put(frame::key(&env.host, "scara", "bridge"), "not json")
        .attachment(STATUS_TYPE_NAME)
        .wait()
        .unwrap();
    let out = status.wait(Duration::from_secs(15));
    assert_success("status", &out);
    let robots: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &robots[0];
    assert_eq!(r["host"], env.host.as_str(), "{robots}");
    assert_eq!(r["received"], 3, "{r}");
    assert_eq!(r["refused"], 9, "{r}");
    assert_eq!(r["last_sequence"], 3);
    assert_eq!(r["faults"], serde_json::json!(["OVERRUN", "TRACKING_LOST"]));
    // One log line per key and reason, not per sample.
    let stderr = String::from_utf8_lossy(&out.stderr);
    let refusals: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("refused a sample"))
        .collect();
    assert_eq!(refusals.len(), 3, "{stderr}");
    assert!(
        refusals
            .iter()
            .any(|l| l.contains(&format!("layout version {}", LAYOUT_VERSION + 1))),
        "{stderr}"
    );
    assert!(
        refusals
            .iter()
            .any(|l| l.contains("pointwise_Telemetry_v999")),
        "{stderr}"
    );
}
