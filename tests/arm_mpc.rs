//! `--law mpc` on the URDF arms, end to end with the real `pointwise`
//! binary: `pointwise sim` of a shortened Panda circle and UR5 circle (the
//! repository's files with fewer laps) with the MPC and with PD-optimal;
//! the MPC's run exits 0, keeps every torque inside the bound, never loses
//! the path, and its tip error is finite and of the order of PD-optimal's.

mod common;

use common::{arm_config_laps, assert_success, read_json, run_pointwise, TestEnv};

/// The summary of `pointwise sim --law LAW` on `cfg`.
fn sim(env: &TestEnv, cfg: &std::path::Path, law: &str) -> serde_json::Value {
    let out = env.path(law);
    let run = run_pointwise(&["sim", "--law", law], cfg, &out);
    assert_success(&format!("pointwise sim --law {law}"), &run);
    read_json(&out.join("summary.json"))
}

fn check_arm(name: &str) {
    let env = TestEnv::new(&format!("arm-mpc-{name}"));
    let cfg = arm_config_laps(&env, name, 0.25);
    let mpc = sim(&env, &cfg, "mpc");
    let pd = sim(&env, &cfg, "pd-optimal");
    let f = |s: &serde_json::Value, key: &str| s[key].as_f64().unwrap();
    println!(
        "{name}: mpc max {:.4} mm mean {:.4} mm; pd-optimal max {:.4} mm mean {:.4} mm",
        f(&mpc, "max_tip_error_mm"),
        f(&mpc, "mean_tip_error_mm"),
        f(&pd, "max_tip_error_mm"),
        f(&pd, "mean_tip_error_mm"),
    );
    assert_eq!(mpc["law"], "mpc");
    assert_eq!(mpc["torques_outside_bound"], 0, "{mpc}");
    assert!(mpc["torques_checked"].as_u64().unwrap() > 0);
    assert_eq!(mpc["tracking_lost"], false, "{mpc}");
    assert!(mpc["non_finite"].is_null(), "{mpc}");
    for key in ["max_tip_error_mm", "mean_tip_error_mm"] {
        let (m, p) = (f(&mpc, key), f(&pd, key));
        assert!(
            m.is_finite() && m < 3.0 * p + 0.05,
            "{name} {key}: mpc {m} vs pd-optimal {p}"
        );
    }
}

#[test]
fn the_mpc_tracks_the_pandas_circle_within_its_bound() {
    check_arm("panda");
}

#[test]
fn the_mpc_tracks_the_ur5s_circle_within_its_bound() {
    check_arm("ur5");
}
