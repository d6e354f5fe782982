//! The daemons on a URDF arm: the Franka Panda of `config/panda.toml` run by
//! `pointwise launch` (controller daemon + plant-sim as real processes over
//! real iceoryx2 shared memory), against the offline simulator.

mod common;

use common::*;

/// The summary's promise that every published command was inside the
/// Panda's limits: every telemetry record (one per command, none lost)
/// checked by the launcher, and every command the plant received.
fn assert_every_command_in_bounds(s: &serde_json::Value) {
    assert_eq!(s["telemetry_dropped"], 0, "a command went unchecked");
    let checked = s["commands_checked"].as_u64().unwrap();
    assert!(checked >= s["samples"].as_u64().unwrap());
    assert_eq!(s["torques_outside_bound"], 0);
    assert_eq!(s["out_of_bounds_commands"], 0);
}

#[test]
fn panda_lockstep_launch_equals_the_offline_simulator_byte_for_byte() {
    let _turn = take_turn();
    let env = TestEnv::new("panda-lockstep");
    let cfg = panda_config(&env, "lockstep");
    let (ipc, offline) = (env.path("ipc"), env.path("offline"));
    run_pointwise(&["launch"], &cfg, &ipc);
    run_pointwise(&["sim"], &cfg, &offline);
    let a = std::fs::read(ipc.join("trace.csv")).unwrap();
    let b = std::fs::read(offline.join("trace.csv")).unwrap();
    let text = String::from_utf8(a.clone()).unwrap();
    assert_eq!(text.lines().count(), 2515, "header + k = 0..=2513");
    assert!(text.starts_with("time_s,xd_m"));
    assert!(
        a == b,
        "the lockstep Panda trace differs from the offline one"
    );
    let s = read_json(&ipc.join("summary.json"));
    assert_eq!(s["joints"], 7);
    assert_eq!(s["samples"], 2514);
    assert_every_command_in_bounds(&s);
    let o = read_json(&offline.join("summary.json"));
    assert_eq!(s["max_tip_error_mm"], o["max_tip_error_mm"]);
    assert_eq!(s["mean_tip_error_mm"], o["mean_tip_error_mm"]);
}

#[test]
fn panda_realtime_launch_tracks_within_twice_the_offline_error_inside_the_limits() {
    let _turn = take_turn();
    let env = TestEnv::new("panda-realtime");
    let cfg = panda_config(&env, "realtime");
    let (ipc, offline) = (env.path("ipc"), env.path("offline"));
    run_pointwise(&["launch"], &cfg, &ipc);
    run_pointwise(&["sim"], &cfg, &offline);
    let s = read_json(&ipc.join("summary.json"));
    let o = read_json(&offline.join("summary.json"));
    let (rt, off) = (
        s["mean_tip_error_mm"].as_f64().unwrap(),
        o["mean_tip_error_mm"].as_f64().unwrap(),
    );
    assert!(off > 0.0 && rt.is_finite());
    assert!(
        rt <= 2.0 * off,
        "realtime mean tip error {rt} mm is more than twice the offline {off} mm"
    );
    // Most steps are answered: a realtime run may skip periods when the
    // shared host stalls it. A fresh CI clone on 2026-12-25 answered 2232
    // of 2514 (733 overruns, the 3 us PD-optimal law's compute at p99
    // 475 us): the host, not the loop. A loop that answered every other
    // state would still fail here.
    let samples = s["samples"].as_u64().unwrap();
    assert!(
        samples * 5 >= 2514 * 4,
        "a realtime run answered {samples} of its 2514 steps, fewer than 80 %: {s}"
    );
    assert_every_command_in_bounds(&s);
}

#[test]
fn a_panda_run_that_loses_the_path_says_so_and_exits_3_in_sim_and_launch_as_the_scara() {
    let _turn = take_turn();
    let env = TestEnv::new("panda-lost");
    let cfg = panda_config(&env, "lockstep");
    // RMAC with gains of 1 leaves the circle (about 205 mm mean error).
    let weak = ["--law", "rmac", "--kv", "1", "--kp", "1"];
    let steps: Vec<u64> = ["sim", "launch"]
        .iter()
        .map(|c| assert_lost_path(c, &cfg, &env.path(c), &weak))
        .collect();
    assert_eq!(
        steps[0], steps[1],
        "sim and launch lose it at the same step"
    );
}

#[test]
fn a_panda_run_that_goes_non_finite_fails_with_exit_4_in_sim_and_launch() {
    let _turn = take_turn();
    let env = TestEnv::new("panda-non-finite");
    let cfg = panda_config(&env, "lockstep");
    let text = std::fs::read_to_string(&cfg).unwrap();
    let noise = format!("0.0\nposition_noise_rad = {NON_FINITE_NOISE_RAD}\nnoise_seed = 3");
    std::fs::write(&cfg, set_line(&text, "coulomb_friction_nm = ", &noise)).unwrap();
    let key = "max_tip_error_mm";
    // Offline, the law runs on the huge angles and its torque is not finite.
    let (_, sim) = assert_non_finite_run("sim", &cfg, &env.path("sim"), &[], key);
    assert_eq!(
        (sim["cause"].as_str(), sim["reaction"].as_str()),
        (Some("torque"), Some("zero-torque")),
        "{sim}"
    );
    // The controller daemon refuses every such state before its law runs
    // and answers the first infinite one with its safe action.
    let (_, launch) = assert_non_finite_run("launch", &cfg, &env.path("launch"), &[], key);
    assert_eq!(
        (launch["cause"].as_str(), launch["reaction"].as_str()),
        (Some("state"), Some("safe-action")),
        "{launch}"
    );
}

/// `pointwise ARGS... --prefix P --json` for robot `panda`: exit status,
/// the answer's JSON and stderr; retried while the control service is not
/// up yet.
fn operate(env: &TestEnv, args: &[&str]) -> (bool, serde_json::Value, String) {
    // `status` lists every robot on the machine; the others ask one.
    let scoped = ["--prefix", env.prefix.as_str(), "--json"];
    let options = if args[0] == "status" {
        &scoped[2..]
    } else {
        &scoped[..]
    };
    for _ in 0..100 {
        let out = std::process::Command::new(pointwise_bin())
            .args(args)
            .args(options)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        if let Ok(json) = serde_json::from_str(text.trim()) {
            return (out.status.success(), json, err);
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    panic!("the Panda controller's control service never answered {args:?}");
}

#[test]
fn an_arm_controller_serves_status_and_lifecycle() {
    let _turn = take_turn();
    let env = TestEnv::new("panda-operate");
    let cfg = panda_config(&env, "lockstep");
    let _controller = spawn_controller(&cfg, &env.path("c.json"), true);
    // `status` lists every robot on the machine: this test's Panda among them.
    let started = std::time::Instant::now();
    let panda = loop {
        let (ok, status, err) = operate(&env, &["status"]);
        assert!(ok, "status: {status} {err}");
        let ours = status.as_array().unwrap().iter().find(|r| {
            r["prefix"] == env.prefix.as_str()
                && r["robot"] == "panda"
                && r["controller"].is_object()
        });
        if let Some(p) = ours {
            break p.clone();
        }
        assert!(
            started.elapsed().as_secs() < 10,
            "no Panda controller of this test in {status}"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    assert_eq!(panda["controller"]["law"], "pd-optimal", "{panda}");
    assert_eq!(panda["controller"]["lifecycle"], "active", "{panda}");
    for (command, after) in [
        ("deactivate", "inactive"),
        ("activate", "active"),
        ("stop", "stopped"),
    ] {
        let (ok, json, err) = operate(&env, &[command, "panda"]);
        assert!(ok, "{command}: {json} {err}");
        assert_eq!(json["lifecycle"], after, "{command}: {json}");
    }
}
