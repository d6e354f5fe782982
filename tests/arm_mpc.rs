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
/// within their limits through the start-up. Checked with the cost before
/// 2026-12-25 (the joint damping about rest, whose start-up brought the
/// rates to 0.99 of their limits) at the default margin and at a wider
/// one (with the soft penalty alone, a margin of 0.02 put joints 5 and 7
/// 5 % past their limits), and at the defaults. The plant's RK4 may land a
/// fraction of a per cent beyond the guard's Euler prediction.
#[test]
fn the_mpc_keeps_the_pandas_joint_rates_within_their_limits() {
    let env = TestEnv::new("arm-mpc-rates");
    let cfg = arm_config_laps(&env, "panda", 0.25);
    let text = std::fs::read_to_string(&cfg).unwrap();
    let about_rest = "null_damping_reference = \"rest\"\nnull_damping_s2 = 0.1\n\
                      null_space_damping_s2 = 0.0\nvelocity_weight_s = 0.01";
    for (name, keys) in [
        ("rest-0.01", format!("{about_rest}\nrate_margin = 0.01")),
        ("rest-0.02", format!("{about_rest}\nrate_margin = 0.02")),
        ("defaults", String::new()),
    ] {
        let variant = env.path(&format!("panda-{name}.toml"));
        std::fs::write(&variant, format!("{text}\n[law.mpc]\n{keys}\n")).unwrap();
        let out = env.path(&format!("rates-{name}"));
        let run = run_pointwise(&["sim", "--law", "mpc"], &variant, &out);
        assert_success(&format!("pointwise sim --law mpc, {name}"), &run);
        let (header, rows) = read_trace(&out.join("trace.csv"));
        let peaks = rate_peaks(&header, &rows);
        assert_eq!(peaks.len(), 7);
        for (i, (peak, limit)) in peaks.iter().zip(PANDA_RATE_LIMITS_RAD_S).enumerate() {
            assert!(
                *peak <= limit * 1.002,
                "{name}: joint {} peaks at {peak} rad/s, limit {limit}",
                i + 1
            );
        }
    }
}

/// The MPC's default cost (the joint damping about the task's least-norm
/// joint rate, some null-space damping, velocity weight 0.005 s) tracks the
/// Panda's and the UR5's circles (a quarter lap) closer than its cost
/// before 2026-12-25 (the damping about rest, which resists the task's own
/// joint motion, and velocity weight 0.01 s), on the mean and the max,
/// with no torque outside the bound.
#[test]
fn the_mpcs_default_cost_tracks_closer_than_its_cost_damping_about_rest() {
    let env = TestEnv::new("arm-mpc-damping");
    for arm in ["panda", "ur5"] {
        let cfg = arm_config_laps(&env, arm, 0.25);
        let text = std::fs::read_to_string(&cfg).unwrap();
        let about_rest = env.path(&format!("{arm}-rest.toml"));
        std::fs::write(
            &about_rest,
            format!(
                "{text}\n[law.mpc]\nnull_damping_reference = \"rest\"\nnull_damping_s2 = 0.1\n\
                 null_space_damping_s2 = 0.0\nvelocity_weight_s = 0.01\n"
            ),
        )
        .unwrap();
        let run = |cfg: &std::path::Path, name: &str| {
            let out = env.path(&format!("{arm}-{name}"));
            let run = run_pointwise(&["sim", "--law", "mpc"], cfg, &out);
            assert_success(&format!("{arm}: pointwise sim --law mpc, {name}"), &run);
            read_json(&out.join("summary.json"))
        };
        let rest = run(&about_rest, "rest");
        let task_rate = run(&cfg, "task-rate");
        let f = |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap();
        eprintln!(
            "{arm}: default cost max {:.4} mean {:.4} mm; damping about rest max {:.4} mean {:.4} mm",
            f(&task_rate, "max_tip_error_mm"),
            f(&task_rate, "mean_tip_error_mm"),
            f(&rest, "max_tip_error_mm"),
            f(&rest, "mean_tip_error_mm"),
        );
        assert_eq!(task_rate["torques_outside_bound"], 0, "{task_rate}");
        assert!(
            f(&task_rate, "mean_tip_error_mm") < 0.95 * f(&rest, "mean_tip_error_mm"),
            "{arm}: {task_rate} against {rest}"
        );
        assert!(
            f(&task_rate, "max_tip_error_mm") <= f(&rest, "max_tip_error_mm"),
            "{arm}: {task_rate} against {rest}"
        );
    }
}

/// An unknown 2 kg payload on the Panda's tip, identified online: with up
/// to three DDP iterations a cycle (`iterations = 3`, which stops a cycle
/// once an iteration gains little) the MPC tracks it as well as a payload
/// known from the start, and better than with one iteration, whose plan
/// lags the estimate while it settles (a quarter lap: the start-up).
#[test]
fn with_three_iterations_the_mpc_tracks_an_identified_payload_as_a_known_one() {
    let env = TestEnv::new("arm-mpc-payload");
    let text = std::fs::read_to_string(arm_config_laps(&env, "panda", 0.25)).unwrap();
    let body = "mass_kg = 2.0\ncom_m = [0.0, 0.0, 0.05]\ninertia_kg_m2 = [0.002, 0.002, 0.001]\n";
    let unknown = format!("{text}\n[plant.payload]\n{body}");
    let three = "\n[law.mpc]\niterations = 3\n";
    let run = |name: &str, extra: &str| {
        let cfg = env.path(&format!("{name}.toml"));
        std::fs::write(&cfg, format!("{unknown}{extra}")).unwrap();
        let out = env.path(name);
        let run = run_pointwise(&["sim", "--law", "mpc"], &cfg, &out);
        assert_success(&format!("pointwise sim --law mpc, {name}"), &run);
        let summary = read_json(&out.join("summary.json"));
        assert_eq!(summary["torques_outside_bound"], 0, "{name}: {summary}");
        summary["mean_tip_error_mm"].as_f64().unwrap()
    };
    let identified = "\n[identification]\nmethod = \"rls\"\n";
    let one = run("identified-one", identified);
    let iterated = run("identified-three", &format!("{identified}{three}"));
    let known = run(
        "known-three",
        &format!("\n[controller_model.payload]\n{body}{three}"),
    );
    eprintln!(
        "mean tip error: identified, one iteration {one:.4} mm, three {iterated:.4} mm; known, three {known:.4} mm"
    );
    assert!(iterated <= 1.10 * known, "{iterated} against {known}");
    assert!(iterated < 0.8 * one, "{iterated} against {one}");
}
