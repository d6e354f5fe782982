//! Arm scenarios end to end with the real `pointwise` binary and real files:
//! `pointwise sim` on `config/panda.toml` (the Panda's trace and summary,
//! every torque of every step inside the Panda's limits, bit-identical
//! reruns), every law and every task kind, the SCARA URDF as a 2-joint arm,
//! `pointwise compare`, and bad input refused with one line naming the field.

mod common;

use common::{assert_success, pointwise_bin, read_json, read_trace, TestEnv};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The Panda's published joint torque limits (N·m).
const PANDA_LIMITS_NM: [f64; 7] = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn pointwise(args: &[&str]) -> Output {
    Command::new(pointwise_bin()).args(args).output().unwrap()
}

/// Asserts every torque column `tau{i}_nm` of every row is within `limits`.
fn assert_torques_within(header: &[String], rows: &[Vec<f64>], limits: &[f64]) -> usize {
    let mut checked = 0;
    for (i, limit) in limits.iter().enumerate() {
        let col = header
            .iter()
            .position(|h| *h == format!("tau{}_nm", i + 1))
            .unwrap();
        for (k, r) in rows.iter().enumerate() {
            assert!(
                r[col].is_finite() && r[col].abs() <= *limit,
                "row {k}: tau{} = {} outside ±{limit}",
                i + 1,
                r[col]
            );
            checked += 1;
        }
    }
    checked
}

/// `config/panda.toml` with `replace` applied (pairs of old, new text),
/// written to the test's directory with the URDF path made absolute.
fn panda_variant(env: &TestEnv, name: &str, replace: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(repo("config/panda.toml")).unwrap();
    let urdf = repo("config/robots/panda/panda.urdf");
    text = text.replace(
        "urdf = \"robots/panda/panda.urdf\"",
        &format!("urdf = {:?}", urdf.display().to_string()),
    );
    for (old, new) in replace {
        assert!(text.contains(old), "{old:?} is not in config/panda.toml");
        text = text.replace(old, new);
    }
    let path = env.path(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_panda_tracks_its_circle_within_its_torque_limits_and_reruns_bit_for_bit() {
    let env = TestEnv::new("arm-sim-panda");
    let (a, b) = (env.path("a"), env.path("b"));
    let config = repo("config/panda.toml");
    for out in [&a, &b] {
        let run = pointwise(&[
            "sim",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_success("pointwise sim", &run);
    }
    let trace = std::fs::read(a.join("trace.csv")).unwrap();
    assert_eq!(trace, std::fs::read(b.join("trace.csv")).unwrap());
    assert_eq!(
        std::fs::read(a.join("summary.json")).unwrap(),
        std::fs::read(b.join("summary.json")).unwrap()
    );
    let (header, rows) = read_trace(&a.join("trace.csv"));
    // time, 3 x 3 tip columns, 3 task errors, 7 x 3 joint columns, 3 + 3
    // gains, 4 QP columns.
    assert_eq!(header.len(), 1 + 9 + 3 + 21 + 6 + 4);
    assert_eq!(&header[..4], ["time_s", "xd_m", "yd_m", "zd_m"]);
    assert_eq!(rows.len(), 2514);
    assert_eq!(
        assert_torques_within(&header, &rows, &PANDA_LIMITS_NM),
        2514 * 7
    );
    let s = read_json(&a.join("summary.json"));
    assert_eq!(s["joints"], 7);
    assert_eq!(s["law"], "pd-optimal");
    assert_eq!(s["torques_checked"], 2514 * 7);
    assert_eq!(s["torques_outside_bound"], 0);
    assert!(s["max_torque_ratio"].as_f64().unwrap() <= 1.0);
    // PD-optimal with the exact model: well under a millimetre once the
    // start transient (the arm starts at rest, the path at 0.5 m/s) is over.
    assert!(s["max_tip_error_second_half_mm"].as_f64().unwrap() < 0.05);
    assert!(s["tracking_lost_at_s"].is_null());
}

#[test]
fn every_law_and_task_kind_keeps_every_torque_within_the_limits() {
    let env = TestEnv::new("arm-sim-laws");
    let pose = panda_variant(
        &env,
        "pose.toml",
        &[("kind = \"tip-position\"", "kind = \"pose\"")],
    );
    let joint = panda_variant(
        &env,
        "joint.toml",
        &[
            ("kind = \"tip-position\"", "kind = \"joint\""),
            (
                "kind = \"circle\"",
                "kind = \"joint-trajectory\"\nwaypoints_rad = [[0.3, -0.5, 0.2, -2.0, 0.2, 1.8, 0.5], [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]]\ndurations_s = [0.8, 0.8]\n#",
            ),
            ("radius_m = 0.1", ""),
            ("speed_m_s = 0.5", ""),
            ("laps = 2.0", ""),
            ("normal = [0.8660254037844387, 0.0, 0.5]", ""),
            ("start_direction = [0.0, 1.0, 0.0]", ""),
        ],
    );
    for config in [repo("config/panda.toml"), pose, joint] {
        for law in ["rmac", "pointwise-optimal", "pd-optimal"] {
            let out = env.path(&format!(
                "{}-{law}",
                config.file_stem().unwrap().to_str().unwrap()
            ));
            let run = pointwise(&[
                "sim",
                "--config",
                config.to_str().unwrap(),
                "--law",
                law,
                "--out",
                out.to_str().unwrap(),
            ]);
            assert_success(&format!("sim {} --law {law}", config.display()), &run);
            let (header, rows) = read_trace(&out.join("trace.csv"));
            assert_torques_within(&header, &rows, &PANDA_LIMITS_NM);
            let s = read_json(&out.join("summary.json"));
            assert_eq!(s["law"], law);
            assert_eq!(s["torques_outside_bound"], 0);
            assert!(
                s["max_tip_error_second_half_mm"].as_f64().unwrap() < 1.0,
                "{} {law}: {}",
                config.display(),
                s
            );
        }
    }
}

#[test]
fn the_scara_urdf_runs_as_a_two_joint_arm_with_the_planar_task() {
    let env = TestEnv::new("arm-sim-scara");
    let config = env.path("scara-arm.toml");
    let urdf = repo("config/scara.urdf");
    std::fs::write(
        &config,
        format!(
            "[robot]\nname = \"scara-arm\"\nurdf = {:?}\ntip = \"tip\"\ngravity_m_s2 = [0.0, 0.0, 0.0]\n\
             [limits]\ntorque_max_nm = [4.0, 2.0]\n[task]\nkind = \"planar-tip\"\n\
             [path]\nkind = \"circle\"\ncenter_m = [0.45, 0.13, 0.0]\nradius_m = 0.03\nspeed_m_s = 0.1902\nlaps = 2.0\n\
             normal = [0.0, 0.0, 1.0]\nstart_direction = [1.0, 0.0, 0.0]\n\
             [start]\nq_rad = [-0.38266, 1.58205]\n",
            urdf.display().to_string()
        ),
    )
    .unwrap();
    let out = env.path("out");
    let run = pointwise(&[
        "sim",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_success("sim scara-arm", &run);
    let (header, rows) = read_trace(&out.join("trace.csv"));
    assert_eq!(header.len(), 1 + 9 + 2 + 6 + 4 + 4);
    assert_torques_within(&header, &rows, &[4.0, 2.0]);
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["joints"], 2);
    assert_eq!(s["task"], "planar-tip");
}

#[test]
fn compare_runs_the_three_laws_and_the_sweep_within_the_limits() {
    let env = TestEnv::new("arm-compare");
    let out = env.path("compare");
    let run = pointwise(&[
        "compare",
        "--config",
        repo("config/panda.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_success("pointwise compare", &run);
    let report = read_json(&out.join("compare.json"));
    let runs = report["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 15);
    for r in runs {
        assert_eq!(r["torques_checked"], 2514 * 7);
        assert_eq!(r["torques_outside_bound"], 0, "{r}");
        assert!(r["max_torque_ratio"].as_f64().unwrap() <= 1.0);
    }
    let law_scales: Vec<(String, f64)> = runs
        .iter()
        .map(|r| {
            (
                r["law"].as_str().unwrap().to_string(),
                r["mass_scale"].as_f64().unwrap(),
            )
        })
        .collect();
    assert!(law_scales.contains(&("pd-optimal".into(), 0.5)));
    assert!(law_scales.contains(&("rmac".into(), 1.5)));
    // With the exact model, PD-optimal's mean tip error is below RMAC's.
    let mean = |law: &str| {
        runs.iter()
            .find(|r| r["law"] == law && r["mass_scale"] == 1.0)
            .unwrap()["mean_tip_error_mm"]
            .as_f64()
            .unwrap()
    };
    assert!(mean("pd-optimal") < mean("rmac"));
    let csv = std::fs::read_to_string(out.join("compare.csv")).unwrap();
    assert_eq!(csv.lines().count(), 16);
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| pd-optimal |"))
            .count(),
        5
    );
    for f in ["tip_errors", "model_error"] {
        for ext in ["png", "svg"] {
            let len = std::fs::metadata(out.join(format!("{f}.{ext}")))
                .unwrap()
                .len();
            assert!(len > 1000, "{f}.{ext}: {len} bytes");
        }
    }
}

/// Runs `args`, expects a failure with one stderr line holding `needle`.
fn refused(args: &[&str], needle: &str) {
    let out = pointwise(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(stderr.contains(needle), "{args:?}: {stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
}

#[test]
fn bad_arm_scenarios_are_refused_with_one_line_naming_the_field() {
    let env = TestEnv::new("arm-bad");
    let out = env.path("out");
    let out = out.to_str().unwrap();
    for (name, replace, needle) in [
        (
            "unknown.toml",
            ("mass_scale = 1.0", "mass_scale = 1.0\nmass = 2.0"),
            "unknown field `mass`",
        ),
        (
            "radius.toml",
            ("radius_m = 0.1", "radius_m = 0.0"),
            "path.radius_m",
        ),
        (
            "limits.toml",
            ("12.0, 12.0, 12.0]", "12.0, 12.0]"),
            "limits.torque_max_nm",
        ),
        (
            "start.toml",
            (
                "q_rad = [0.0, -0.785, 0.0, -2.356",
                "q_rad = [0.0, -0.785, 0.0, 2.356",
            ),
            "start.q_rad[3]",
        ),
        (
            "gain.toml",
            ("kv_per_s = 40.0", "kv_per_s = -1.0"),
            "law.kv_per_s[0]",
        ),
        (
            "scale.toml",
            ("mass_scale = 1.0", "mass_scale = 0.0"),
            "controller_model.mass_scale",
        ),
        (
            "urdf.toml",
            ("tip = \"panda_hand_tcp\"", "tip = \"no_such_link\""),
            "robot.urdf",
        ),
        (
            "posture.toml",
            ("damping_1_s = 10.0", "damping_1_s = -10.0"),
            "posture.damping_1_s",
        ),
    ] {
        let config = panda_variant(&env, name, &[replace]);
        refused(
            &["sim", "--config", config.to_str().unwrap(), "--out", out],
            needle,
        );
    }
    let panda = repo("config/panda.toml");
    let panda = panda.to_str().unwrap();
    // The MPC's own table is checked like the others.
    let config = panda_variant(
        &env,
        "mpc.toml",
        &[(
            "horizon_s = 0.005",
            "horizon_s = 0.005
[law.mpc]
iterations = 0",
        )],
    );
    refused(
        &["sim", "--config", config.to_str().unwrap(), "--law", "mpc"],
        "law.mpc.iterations",
    );
    // The SCARA-only commands name the arm scenario instead of an unknown key.
    refused(
        &["paper", "--config", panda, "--out", out],
        "an arm scenario",
    );
    // compare needs an arm scenario.
    refused(
        &[
            "compare",
            "--config",
            repo("config/paper.toml").to_str().unwrap(),
            "--out",
            out,
        ],
        "not an arm scenario",
    );
    // check validates an arm scenario.
    let checked = pointwise(&["check", "--config", panda]);
    assert_success("check panda", &checked);
    assert!(String::from_utf8_lossy(&checked.stdout).contains("7 joints"));
}
