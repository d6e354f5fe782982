//! `--law mpc` on the URDF arms, end to end with the real `pointwise`
//! binary: `pointwise sim` of a shortened Panda circle and UR5 circle (the
//! repository's files with fewer laps) with the MPC and with PD-optimal;
//! the MPC's run exits 0, keeps every torque inside the bound, never loses
//! the path, and its tip error is finite and of the order of PD-optimal's;
//! on the Panda its joint rates stay within the URDF's limits.

mod common;

use common::{
    arm_config_laps, assert_success, rate_peaks, read_json, read_trace, run_pointwise, TestEnv,
};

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

/// The Panda URDF's joint rate limits (rad/s), base to tip.
const PANDA_RATE_LIMITS_RAD_S: [f64; 7] = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];

/// The MPC's rate penalty is soft; its rate guard keeps the Panda's joints
/// within their limits through the start-up, at the default margin and at
/// a wider one (with the soft penalty alone, a margin of 0.02 put joints 5
/// and 7 5 % past their limits). The plant's RK4 may land a fraction of a
/// per cent beyond the guard's Euler prediction.
#[test]
fn the_mpc_keeps_the_pandas_joint_rates_within_their_limits() {
    let env = TestEnv::new("arm-mpc-rates");
    let cfg = arm_config_laps(&env, "panda", 0.25);
    let text = std::fs::read_to_string(&cfg).unwrap();
    for margin in ["0.01", "0.02"] {
        let variant = env.path(&format!("panda-{margin}.toml"));
        std::fs::write(
            &variant,
            format!("{text}\n[law.mpc]\nrate_margin = {margin}\n"),
        )
        .unwrap();
        let out = env.path(&format!("rates-{margin}"));
        let run = run_pointwise(&["sim", "--law", "mpc"], &variant, &out);
        assert_success(
            &format!("pointwise sim --law mpc, rate_margin {margin}"),
            &run,
        );
        let (header, rows) = read_trace(&out.join("trace.csv"));
        let peaks = rate_peaks(&header, &rows);
        assert_eq!(peaks.len(), 7);
        for (i, (peak, limit)) in peaks.iter().zip(PANDA_RATE_LIMITS_RAD_S).enumerate() {
            assert!(
                *peak <= limit * 1.002,
                "rate_margin {margin}: joint {} peaks at {peak} rad/s, limit {limit}",
                i + 1
            );
        }
    }
}
