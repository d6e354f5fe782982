//! The compiled examples against the real controller: the Rust driver of
//! `examples/panda_driver.rs`, run by `pointwise launch --plant` on the
//! Panda of `config/panda.toml` in lockstep, against the offline simulator.

mod common;

use common::*;
use std::path::PathBuf;
use std::process::Command;

/// Builds the root package's example `name` with this test's cargo, profile
/// and target directory and returns its binary: `cargo test --workspace`
/// builds the examples, `cargo test --workspace --test examples` does not.
/// Built as the workspace's (`--workspace`, the test command's features), so
/// after `cargo test --workspace` this is a no-op.
fn example_bin(name: &str) -> PathBuf {
    let dir = pointwise_bin().parent().unwrap().to_path_buf(); // target/<profile>
    let profile = match dir.file_name().unwrap().to_str().unwrap() {
        "debug" => "dev",
        other => other,
    };
    let out = Command::new(env!("CARGO"))
        .args([
            "build",
            "--workspace",
            "--example",
            name,
            "--profile",
            profile,
        ])
        .arg("--manifest-path")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"))
        .arg("--target-dir")
        .arg(dir.parent().unwrap())
        .output()
        .unwrap();
    assert_success(&format!("cargo build --example {name}"), &out);
    let bin = dir.join("examples").join(name);
    assert!(bin.is_file(), "{} is missing", bin.display());
    bin
}

/// The columns of an arm trace's header.
fn columns(header: &str) -> Vec<&str> {
    header.split(',').collect()
}

#[test]
fn the_rust_panda_driver_tracks_as_the_offline_simulator_under_the_real_controller() {
    let driver = example_bin("panda_driver");
    let _turn = take_turn();
    let env = TestEnv::new("example-panda");
    let cfg = panda_config(&env, "lockstep");
    let (ipc, offline) = (env.path("ipc"), env.path("offline"));
    let run = Command::new(pointwise_bin())
        .arg("launch")
        .arg("--plant")
        .arg(&driver)
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&ipc)
        .output()
        .unwrap();
    assert_eq!(
        run.status.code(),
        Some(0),
        "launch --plant panda_driver:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    run_pointwise(&["sim"], &cfg, &offline);
    let s = read_json(&ipc.join("summary.json"));
    let o = read_json(&offline.join("summary.json"));
    eprintln!(
        "panda_driver: tip error max {} mean {} mm; sim: max {} mean {} mm",
        s["max_tip_error_mm"],
        s["mean_tip_error_mm"],
        o["max_tip_error_mm"],
        o["mean_tip_error_mm"]
    );
    assert_eq!(s["joints"], 7);
    assert_eq!(s["clock"], "lockstep");
    assert_eq!(s["tracking_lost"], false, "{s}");
    assert_eq!(s["torques_outside_bound"], 0, "{s}");
    // Every state the driver published answered, none lost, none late.
    assert_eq!(s["states_published"], s["samples"], "{s}");
    assert_eq!(s["samples"], o["samples"], "{s}");
    assert_eq!(s["out_of_bounds_commands"], 0, "{s}");
    assert_eq!(s["telemetry_dropped"], 0, "{s}");
    assert_eq!(s["stale_states"], 0, "{s}");
    // The example integrates the scenario's own model: it tracks as the
    // offline simulator does (in these builds the traces are even the same).
    for key in ["max_tip_error_mm", "mean_tip_error_mm"] {
        let (a, b) = (s[key].as_f64().unwrap(), o[key].as_f64().unwrap());
        assert!(
            b > 0.0 && (a - b).abs() <= 0.02 * b,
            "{key}: {a} with the example, {b} offline"
        );
    }

    // Every traced torque of the 7 joints finite and inside the scenario's bound.
    let bound: Vec<f64> = s["torque_bound_nm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(bound, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]);
    let trace = std::fs::read_to_string(ipc.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    let header = columns(lines.next().unwrap());
    let col = |name: &str| header.iter().position(|c| *c == name);
    assert!(
        col("q7_rad").is_some() && col("q8_rad").is_none(),
        "{header:?}"
    );
    let tau: Vec<usize> = (1..=7)
        .map(|i| col(&format!("tau{i}_nm")).unwrap())
        .collect();
    let mut rows = 0;
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), header.len());
        for (i, &c) in tau.iter().enumerate() {
            assert!(
                v[c].is_finite() && v[c].abs() <= bound[i],
                "row {rows}: {line}"
            );
        }
        rows += 1;
    }
    assert_eq!(rows, s["samples"].as_u64().unwrap());
}
