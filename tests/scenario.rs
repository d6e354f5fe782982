//! `pointwise scenario`: the resolved scenario a foreign driver reads, checked
//! against known answers, against docs/driver.md, and as a round trip.

mod common;

use common::*;
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::{Command, Output};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scenario(args: &[&str]) -> Output {
    Command::new(pointwise_bin())
        .arg("scenario")
        .args(args)
        .output()
        .unwrap()
}

/// `pointwise scenario --resolved --json ARGS`, parsed.
fn resolved(args: &[&str]) -> Value {
    let out = scenario(&[&["--resolved", "--json"], args].concat());
    assert_success("scenario --resolved --json", &out);
    serde_json::from_slice(&out.stdout).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn pair(v: &Value) -> [f64; 2] {
    [f(&v[0]), f(&v[1])]
}

/// The tip position of the SCARA (DESIGN.md section 1).
fn forward_kinematics(q: [f64; 2], l1: f64, l2: f64) -> [f64; 2] {
    [
        l1 * q[0].cos() + l2 * (q[0] + q[1]).cos(),
        l1 * q[0].sin() + l2 * (q[0] + q[1]).sin(),
    ]
}

#[test]
fn the_paper_scenario_resolves_to_its_known_values() {
    let paper = repo().join("config/paper.toml");
    let r = resolved(&["--config", paper.to_str().unwrap()]);
    assert_eq!(r, resolved(&[]), "config/paper.toml is the default");
    assert_eq!(r["schema"], "pointwise_scenario_v1");
    assert_eq!(r["robot"], "scara");
    assert_eq!(r["ipc"]["prefix"], "");
    assert_eq!(r["ipc"]["clock"], "realtime");
    assert_eq!(r["ipc"]["wait"], "event");
    let sv = &r["ipc"]["services"];
    assert_eq!(sv["joint_state"], "pointwise/scara/joint_state");
    assert_eq!(sv["joint_state_event"], "pointwise/scara/joint_state/event");
    assert_eq!(sv["torque_cmd"], "pointwise/scara/torque_cmd");
    assert_eq!(sv["torque_cmd_event"], "pointwise/scara/torque_cmd/event");
    assert_eq!(sv["telemetry"], "pointwise/scara/telemetry");

    let w = &r["wire"];
    assert_eq!(w["layout_version"], 2);
    assert_eq!(w["joints"], 2);
    assert_eq!(w["max_joints"], 8);
    let m = &w["messages"];
    assert_eq!(m["joint_state"]["type_name"], "pointwise_JointState_v2");
    assert_eq!(m["joint_state"]["size_bytes"], 168);
    assert_eq!(m["torque_cmd"]["type_name"], "pointwise_TorqueCommand_v2");
    assert_eq!(m["torque_cmd"]["size_bytes"], 112);
    assert_eq!(m["telemetry"]["size_bytes"], 560);
    assert_eq!(w["pubsub"]["joint_state"]["history_size"], 1);
    assert_eq!(w["pubsub"]["torque_cmd"]["history_size"], 0);
    assert_eq!(w["event"]["max_listeners"], 8);

    let t = &r["timing"];
    assert_eq!(f(&t["control_period_s"]), 0.001);
    assert_eq!(f(&t["plant_step_s"]), 0.0001);
    assert_eq!(t["substeps"], 10);
    assert_eq!(t["steps"], 1982);
    assert_eq!(t["samples"], 1983);
    assert_eq!(t["time_of_step"], "k * control_period_s");
    assert_eq!(f(&t["last_step_time_s"]), 1982.0 * 0.001);

    assert_eq!(pair(&r["limits"]["torque_max_nm"]), [4.0, 2.0]);
    let sf = &r["safety"];
    assert_eq!(sf["command_timeout_periods"], 3);
    assert_eq!(f(&sf["command_timeout_s"]), 0.003);
    assert_eq!(sf["safe_action"], "zero-torque");
    assert_eq!(pair(&sf["damping_nm_s_rad"]), [0.5, 0.2]);
    assert_eq!(sf["recovery"], "on-fresh-input");
    assert_eq!(pair(&sf["joint_position_limits_rad"][1]), [-3.1, 3.1]);
    assert_eq!(pair(&sf["joint_velocity_limit_rad_s"]), [20.0, 20.0]);

    // The start state puts the tip on the path's start, (480, 130) mm, at
    // rest, on the elbow branch q2 in (0, pi).
    let arm = &r["arm"];
    let (l1, l2) = (f(&arm["l1_m"]), f(&arm["l2_m"]));
    assert_eq!((l1, l2), (0.4, 0.3));
    assert_eq!(
        [f(&arm["m1_kg"]), f(&arm["m2_kg"]), f(&arm["mt_kg"])],
        [2.7, 1.7, 0.6]
    );
    assert_eq!(r["path"]["kind"], "circle");
    assert_eq!(pair(&r["path"]["start_m"]), [0.48, 0.13]);
    let q = pair(&r["initial_state"]["q_rad"]);
    let tip = forward_kinematics(q, l1, l2);
    assert!(
        (tip[0] - 0.48).abs() < 1e-12 && (tip[1] - 0.13).abs() < 1e-12,
        "q0 {q:?} puts the tip at {tip:?}"
    );
    assert!(q[1] > 0.0 && q[1] < std::f64::consts::PI, "{q:?}");
    assert_eq!(pair(&r["initial_state"]["qd_rad_s"]), [0.0, 0.0]);

    assert_eq!(f(&r["plant"]["encoder_resolution_rad"]), 0.0);
    assert_eq!(pair(&r["plant"]["viscous_friction_nm_s_rad"]), [0.0, 0.0]);
    assert_eq!(r["realtime"]["plant_core"], 0);
    assert_eq!(r["realtime"]["fifo_priority"], 80);
    assert_eq!(r["controller"]["law"], "pd-optimal");
    assert_eq!(r["controller"]["model"], r["arm"]);
}

#[test]
fn overrides_and_other_scenarios_resolve_to_their_own_values() {
    let env = TestEnv::new("scenario-other");
    let cfg = env.path("line.toml");
    std::fs::write(
        &cfg,
        "[robot]\nname = \"arm7\"\n\
         [path]\nkind = \"line\"\nstart_m = [0.5, -0.1]\nend_m = [0.4, 0.2]\nduration_s = 0.75\nelbow = \"negative\"\n\
         [timing]\ncontrol_period_s = 0.002\nplant_step_s = 0.0005\nduration_s = 0.5\n\
         [safety]\nsafe_action = \"damping\"\ncommand_timeout_periods = 5\njoint_position_limits_rad = [[-4.0, 4.0], [-3.0, 3.0]]\n\
         [realtime]\nplant_core = 1\n\
         [controller_model]\nmass_scale = 0.5\n",
    )
    .unwrap();
    let r = resolved(&[
        "--config",
        cfg.to_str().unwrap(),
        "--clock",
        "lockstep",
        "--prefix",
        "test-x/",
        "--law",
        "rmac",
    ]);
    assert_eq!(r["robot"], "arm7");
    assert_eq!(r["ipc"]["clock"], "lockstep");
    assert_eq!(r["ipc"]["prefix"], "test-x/");
    assert_eq!(
        r["ipc"]["services"]["torque_cmd_event"],
        "test-x/pointwise/arm7/torque_cmd/event"
    );
    let t = &r["timing"];
    assert_eq!(f(&t["control_period_s"]), 0.002);
    assert_eq!(t["substeps"], 4);
    assert_eq!(t["steps"], 250, "0.5 s of 2 ms steps");
    assert_eq!(f(&t["last_step_time_s"]), 0.5);
    assert_eq!(f(&r["path"]["duration_s"]), 0.75);
    assert_eq!(r["path"]["elbow"], "negative");
    let q = pair(&r["initial_state"]["q_rad"]);
    let tip = forward_kinematics(q, 0.4, 0.3);
    assert!(
        (tip[0] - 0.5).abs() < 1e-12 && (tip[1] + 0.1).abs() < 1e-12,
        "q0 {q:?} puts the tip at {tip:?}"
    );
    assert!(q[1] < 0.0, "the negative elbow branch: {q:?}");
    assert_eq!(r["safety"]["safe_action"], "damping");
    assert_eq!(r["safety"]["command_timeout_periods"], 5);
    assert_eq!(f(&r["safety"]["command_timeout_s"]), 5.0 * 0.002);
    assert_eq!(
        pair(&r["safety"]["joint_position_limits_rad"][0]),
        [-4.0, 4.0]
    );
    assert_eq!(r["realtime"]["plant_core"], 1);
    assert_eq!(r["controller"]["law"], "rmac");
    assert_eq!(f(&r["controller"]["model"]["m1_kg"]), 2.7 * 0.5);
    assert_eq!(f(&r["arm"]["m1_kg"]), 2.7);
}

#[test]
fn the_filled_in_configuration_reads_back_to_the_same_scenario() {
    let env = TestEnv::new("scenario-roundtrip");
    let cfg = env.path("in.toml");
    std::fs::write(
        &cfg,
        "[timing]\nduration_s = 1.0\n[safety]\nrecovery = \"explicit-reset\"\n[plant]\nposition_noise_rad = 1e-4\n",
    )
    .unwrap();
    let cfg = cfg.to_str().unwrap();
    let out = scenario(&["--config", cfg, "--clock", "lockstep"]);
    assert_success("scenario", &out);
    let filled = env.path("filled.toml");
    std::fs::write(&filled, &out.stdout).unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("[safety]") && text.contains("spin_finish_s"),
        "{text}"
    );
    let direct = resolved(&["--config", cfg, "--clock", "lockstep"]);
    assert_eq!(direct, resolved(&["--config", filled.to_str().unwrap()]));
    assert_eq!(direct["timing"]["steps"], 1000);
    assert_eq!(direct["safety"]["recovery"], "explicit-reset");
    assert_eq!(f(&direct["plant"]["position_noise_rad"]), 1e-4);
    // The same configuration as JSON, and the short text form.
    let json = scenario(&["--config", cfg, "--json"]);
    assert_success("scenario --json", &json);
    let c: Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(c["timing"]["duration_s"], 1.0);
    let short = scenario(&["--config", cfg, "--resolved"]);
    assert_success("scenario --resolved", &short);
    let short = String::from_utf8_lossy(&short.stdout);
    assert!(short.contains("K = 1000 steps"), "{short}");
    assert!(short.contains("pointwise/scara/joint_state"), "{short}");
}

#[test]
fn a_bad_scenario_gives_one_error_line_and_a_non_zero_exit() {
    let env = TestEnv::new("scenario-bad");
    let cases = [
        ("[timing]\nbogus = 1\n", "unknown field `bogus`"),
        (
            "[limits]\ntorque_max_nm = [4.0, -2.0]\n",
            "limits.torque_max_nm[1]",
        ),
        (
            "[safety]\ncommand_timeout_periods = 0\n",
            "safety.command_timeout_periods",
        ),
        (
            "[ipc]\nclock = \"sometimes\"\n",
            "unknown variant `sometimes`",
        ),
        ("[timing\n", "bad.toml"),
    ];
    let path = env.path("bad.toml");
    for (text, needle) in cases {
        std::fs::write(&path, text).unwrap();
        for flags in [&["--resolved", "--json"][..], &[]] {
            let out = scenario(&[flags, &["--config", path.to_str().unwrap()]].concat());
            assert_eq!(out.status.code(), Some(1), "{text:?} {flags:?}");
            assert!(out.stdout.is_empty(), "{text:?}: nothing on stdout");
            let err = String::from_utf8_lossy(&out.stderr);
            let lines: Vec<&str> = err.lines().collect();
            assert_eq!(lines.len(), 1, "{text:?} gave {err:?}");
            assert!(
                lines[0].starts_with("error: ") && lines[0].contains(needle),
                "{text:?} gave {err:?}"
            );
        }
    }
    let out = scenario(&["--resolved", "--json", "--prefix", "bad prefix/"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("ipc.prefix"));
    let out = scenario(&["--resolved", "--json", "--clock", "sometimes"]);
    assert_eq!(out.status.code(), Some(2), "bad usage");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("invalid value 'sometimes' for '--clock <CLOCK>'")
            && err.contains("[possible values: realtime, lockstep]"),
        "{err}"
    );
}

/// Dotted paths of every leaf (non-object value) of `v`.
fn leaves(v: &Value, prefix: &str, out: &mut BTreeSet<String>) {
    match v {
        Value::Object(m) => {
            for (k, child) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(child, &key, out);
            }
        }
        _ => {
            out.insert(prefix.to_owned());
        }
    }
}

/// The keys documented under `heading` are exactly the leaves of `printed`.
fn assert_documented_exactly(heading: &str, printed: &Value) {
    let documented = driver_md_keys(heading);
    assert!(documented.len() > 50, "table not found: {documented:?}");
    let mut leaves_printed = BTreeSet::new();
    leaves(printed, "", &mut leaves_printed);
    let undocumented: Vec<_> = leaves_printed.difference(&documented).collect();
    let missing: Vec<_> = documented.difference(&leaves_printed).collect();
    assert!(
        undocumented.is_empty() && missing.is_empty(),
        "{heading}: printed but not in docs/driver.md: {undocumented:?}; documented but not printed: {missing:?}"
    );
}

#[test]
fn docs_driver_md_documents_exactly_the_keys_printed() {
    assert_documented_exactly("## The resolved scenario", &resolved(&[]));
    let panda = repo().join("config/panda.toml");
    assert_documented_exactly(
        "### The resolved arm scenario",
        &resolved(&["--config", panda.to_str().unwrap()]),
    );
}

/// The Panda's scenario resolves to its file's values, one entry per joint,
/// its URDF by absolute path; the filled-in configuration printed without
/// `--resolved` reads back, from another directory, to the same document.
#[test]
fn the_panda_scenario_resolves_for_a_foreign_plant() {
    let env = TestEnv::new("scenario-panda");
    let panda = repo().join("config/panda.toml");
    let cfg = panda.to_str().unwrap();
    let lockstep = [
        "--config",
        cfg,
        "--clock",
        "lockstep",
        "--prefix",
        &env.prefix,
    ];
    let r = resolved(&lockstep);
    assert_eq!(r["schema"], "pointwise_arm_scenario_v1");
    assert_eq!(r["robot"], "panda");
    assert_eq!(r["ipc"]["clock"], "lockstep");
    assert_eq!(
        r["ipc"]["services"]["torque_cmd"],
        format!("{}pointwise/panda/torque_cmd", env.prefix)
    );
    assert_eq!(r["wire"]["joints"], 7);
    assert_eq!(r["wire"]["layout_version"], 2);
    assert_eq!(r["timing"]["steps"], 2513);
    assert_eq!(r["timing"]["substeps"], 10);
    assert_eq!(r["task"]["kind"], "tip-position");
    assert_eq!(r["task"]["dimension"], 3);
    assert_eq!(r["path"]["kind"], "circle");
    let limits: Vec<f64> = r["limits"]["torque_max_nm"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert_eq!(limits, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]);
    assert_eq!(r["initial_state"]["q_rad"][3], -2.356);
    assert_eq!(r["initial_state"]["qd_rad_s"].as_array().unwrap().len(), 7);
    assert_eq!(r["safety"]["damping_nm_s_rad"].as_array().unwrap().len(), 7);
    // The URDF's limits: joint 4 of the Panda moves in [-3.0718, -0.0698] rad.
    assert_eq!(
        pair(&r["safety"]["joint_position_limits_rad"][3]),
        [-3.0718, -0.0698]
    );
    let urdf = &r["urdf"];
    let urdf_path = PathBuf::from(urdf["path"].as_str().unwrap());
    assert!(urdf_path.is_absolute() && urdf_path.is_file(), "{urdf}");
    assert_eq!(
        urdf_path,
        repo()
            .join("config/robots/panda/panda.urdf")
            .canonicalize()
            .unwrap()
    );
    assert_eq!(urdf["tip_link"], "panda_hand_tcp");
    assert_eq!(urdf["joint_names"][0], "panda_joint1");
    assert_eq!(urdf["joint_names"].as_array().unwrap().len(), 7);
    assert_eq!(f(&urdf["gravity_m_s2"][2]), -9.81);
    assert_eq!(
        r["plant"]["coulomb_friction_nm"].as_array().unwrap().len(),
        7
    );
    assert_eq!(r["controller"]["law"], "pd-optimal");
    assert_eq!(f(&r["controller"]["model"]["mass_scale"]), 1.0);
    // The configuration with defaults filled in holds on its own elsewhere.
    let out = scenario(&lockstep);
    assert_success("scenario --config panda.toml", &out);
    let filled = env.path("elsewhere.toml");
    std::fs::write(&filled, &out.stdout).unwrap();
    assert_eq!(r, resolved(&["--config", filled.to_str().unwrap()]));
    // The sim overrides reach the document; the text form names the arm.
    let rmac = resolved(&["--config", cfg, "--law", "rmac", "--model-scale", "1.5"]);
    assert_eq!(rmac["controller"]["law"], "rmac");
    assert_eq!(f(&rmac["controller"]["model"]["mass_scale"]), 1.5);
    let short = scenario(&["--config", cfg, "--resolved"]);
    assert_success("scenario --resolved (panda)", &short);
    let short = String::from_utf8_lossy(&short.stdout);
    assert!(short.contains("7 joints"), "{short}");
    assert!(short.contains("tip panda_hand_tcp"), "{short}");
    assert!(short.contains("K = 2513 steps"), "{short}");
}

/// A bad arm scenario gives one line naming its field, for each form.
#[test]
fn a_bad_arm_scenario_gives_one_error_line() {
    let env = TestEnv::new("scenario-bad-arm");
    let text = std::fs::read_to_string(repo().join("config/panda.toml")).unwrap();
    let urdf = repo().join("config/robots/panda/panda.urdf");
    let text = text.replace(
        "urdf = \"robots/panda/panda.urdf\"",
        &format!("urdf = {:?}", urdf.display().to_string()),
    );
    let cases = [
        (
            text.replace(
                "torque_max_nm = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]",
                "torque_max_nm = [87.0, 87.0]",
            ),
            "limits.torque_max_nm",
        ),
        (
            text.replace("tip = \"panda_hand_tcp\"", "tip = \"no_such_link\""),
            "robot.urdf",
        ),
    ];
    let path = env.path("bad-arm.toml");
    for (text, needle) in cases {
        std::fs::write(&path, &text).unwrap();
        for flags in [&["--resolved", "--json"][..], &["--resolved"], &[]] {
            let out = scenario(&[flags, &["--config", path.to_str().unwrap()]].concat());
            assert_eq!(out.status.code(), Some(1), "{needle} {flags:?}");
            assert!(out.stdout.is_empty(), "{needle}: nothing on stdout");
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(err.lines().count(), 1, "{needle} gave {err:?}");
            assert!(err.starts_with("error: ") && err.contains(needle), "{err}");
        }
    }
    let out = scenario(&[
        "--resolved",
        "--config",
        repo().join("config/panda.toml").to_str().unwrap(),
        "--prefix",
        "bad prefix/",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("ipc.prefix"));
}
