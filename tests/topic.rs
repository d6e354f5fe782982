//! The everyday operator tools against a real `launch` (plant and controller
//! processes over iceoryx2): `launch --prefix`, `topic list|echo|hz`,
//! `status`'s joint count and plant column beside an observer, and the
//! robot's prefix found by discovery for `param` (refused, with the list,
//! when two robots share the name).

mod common;

use common::*;
use serde_json::Value;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// `pointwise ARGS...` to its end.
fn pointwise(args: &[&str]) -> Output {
    Command::new(pointwise_bin()).args(args).output().unwrap()
}

/// The JSON lines of a successful `pointwise ARGS...`.
fn json_lines(args: &[&str]) -> Vec<Value> {
    let out = pointwise(args);
    assert_success(&format!("pointwise {args:?}"), &out);
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{args:?}: {e}: {l}")))
        .collect()
}

/// A realtime SCARA run of `seconds` named `robot`, started by `launch
/// --prefix PREFIX` (the file's own prefix, `unused/`, is overridden).
fn launch(env: &TestEnv, file: &str, robot: &str, prefix: &str, seconds: f64) -> Daemon {
    let cfg = env.path(file);
    std::fs::write(
        &cfg,
        format!(
            "[robot]\nname = \"{robot}\"\n[ipc]\nprefix = \"unused/\"\nclock = \"realtime\"\n\
             [timing]\nduration_s = {seconds}\n"
        ),
    )
    .unwrap();
    let mut cmd = Command::new(pointwise_bin());
    cmd.arg("launch")
        .arg("--config")
        .arg(&cfg)
        .args(["--prefix", prefix]);
    Daemon::spawn("launch", &mut cmd)
}

/// Waits until the controller of `robot` under `prefix` answers a status.
fn wait_until_running(robot: &str, prefix: &str) {
    let start = Instant::now();
    while !pointwise(&["param", "get", robot, "law.kind", "--prefix", prefix])
        .status
        .success()
    {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "{robot} never started"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn topics_of_a_launched_robot_are_listed_echoed_and_timed_under_its_prefix() {
    let _turn = take_turn();
    let env = TestEnv::new("topic-tools");
    let robot = format!("topics{}", std::process::id());
    let run = launch(&env, "rt.toml", &robot, &env.prefix, 6.0);
    wait_until_running(&robot, &env.prefix);

    // Every topic of the robot, under the prefix launch was given.
    let listed = json_lines(&["topic", "list", "--json"]);
    let base = format!("{}pointwise/{robot}", env.prefix);
    let mine: Vec<(String, String)> = listed[0]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["service"].as_str().unwrap().starts_with(&base))
        .map(|t| {
            (
                t["service"].as_str().unwrap().to_owned(),
                t["message"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    assert_eq!(
        mine,
        [
            ("joint_state", "pointwise_JointState_v2"),
            ("torque_cmd", "pointwise_TorqueCommand_v2"),
            ("telemetry", "pointwise_Telemetry_v2"),
        ]
        .map(|(s, m)| (format!("{base}/{s}"), m.to_owned())),
        "{listed:?}"
    );
    assert!(!listed[0].to_string().contains("unused/"), "{listed:?}");

    // Echo, its prefix found by discovery: consecutive states of 2 joints.
    let states = json_lines(&["topic", "echo", &robot, "joint_state", "--count", "3"]);
    assert_eq!(states.len(), 3);
    for pair in states.windows(2) {
        assert!(
            pair[1]["sequence"].as_u64() > pair[0]["sequence"].as_u64(),
            "{pair:?}"
        );
    }
    for s in &states {
        assert_eq!(s["joint_count"], 2, "{s}");
        assert_eq!(s["q_rad"].as_array().unwrap().len(), 2, "{s}");
    }
    let commands = json_lines(&["topic", "echo", &robot, "torque_cmd", "--count", "2"]);
    assert_eq!(commands[0]["tau_nm"].as_array().unwrap().len(), 2);
    let telemetry = json_lines(&["topic", "echo", &robot, "telemetry", "--count", "1"]);
    assert_eq!(telemetry[0]["task_dimension"], 2);

    // One window of the command rate: counted messages, consistent figures.
    let hz = json_lines(&[
        "topic",
        "hz",
        &robot,
        "torque_cmd",
        "--window",
        "0.5",
        "--reports",
        "1",
        "--json",
    ]);
    let r = &hz[0];
    let n = r["messages"].as_u64().unwrap();
    assert!(n >= 10, "{r}");
    let (rate, mean) = (
        r["rate_hz"].as_f64().unwrap(),
        r["period_mean_ms"].as_f64().unwrap(),
    );
    assert!(rate.is_finite() && rate > 0.0, "{r}");
    assert!(
        (rate * mean * 1e-3 - 1.0).abs() < 1e-9,
        "rate is 1 / mean period: {r}"
    );
    assert!(
        r["period_min_ms"].as_f64() <= r["period_max_ms"].as_f64(),
        "{r}"
    );

    // status beside an observer of the joint states: the joint count, and
    // only the plant in the plant column.
    let names = pointwise::ipc::ServiceNames::new(&env.prefix, &robot);
    let observer = collect_states(&names);
    let status = json_lines(&["status", "--json"]);
    let entry = status[0]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["robot"] == robot.as_str())
        .unwrap_or_else(|| panic!("{robot} not in {status:?}"))
        .clone();
    assert_eq!(entry["joints"], 2, "{entry}");
    let plants = entry["plant_processes"].as_array().unwrap();
    assert_eq!(plants.len(), 1, "{entry}");
    assert!(
        plants[0].as_str().unwrap().starts_with("pointwise-plant:"),
        "{entry}"
    );
    assert!(!observer.finish().is_empty());

    let out = run.wait(Duration::from_secs(20));
    assert_success("launch", &out);
}

#[test]
fn a_robot_name_under_two_prefixes_is_refused_with_both_and_one_is_found() {
    let _turn = take_turn();
    let env = TestEnv::new("topic-discover");
    let robot = format!("twins{}", std::process::id());
    let (a, b) = (format!("{}a/", env.prefix), format!("{}b/", env.prefix));
    let first = launch(&env, "a.toml", &robot, &a, 6.0);
    wait_until_running(&robot, &a);
    // One robot of that name: found without --prefix.
    let found = json_lines(&["param", "get", &robot, "law.kind", "--json"]);
    assert_eq!(found[0]["outcome"], "done", "{found:?}");
    assert_eq!(found[0]["text"], "\"pd-optimal\"", "{found:?}");

    let second = launch(&env, "b.toml", &robot, &b, 6.0);
    wait_until_running(&robot, &b);
    for args in [
        vec!["param", "get", &robot, "law.kind"],
        vec!["switch", &robot, "--law", "rmac"],
        vec!["topic", "echo", &robot, "joint_state", "--count", "1"],
    ] {
        let out = pointwise(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains("runs under 2 prefixes")
                && err.contains(&format!("{a:?}"))
                && err.contains(&format!("{b:?}"))
                && err.contains("--prefix"),
            "{args:?}: {err}"
        );
    }
    // Nothing was switched: each still runs its law.
    for p in [&a, &b] {
        let law = json_lines(&["param", "get", &robot, "law.kind", "--prefix", p, "--json"]);
        assert_eq!(law[0]["text"], "\"pd-optimal\"", "{law:?}");
    }
    assert_success("first launch", &first.wait(Duration::from_secs(20)));
    assert_success("second launch", &second.wait(Duration::from_secs(20)));
}
