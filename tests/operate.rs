//! Operating a robot with the real daemons: `pointwise status` over two
//! robots, lifecycle and stop checked on every command, live parameters and
//! a law switch in a realtime run (and in a launched run's summary), refused
//! requests that change nothing; the same parameters and switch on a
//! launched URDF arm (the Panda, the UR5).
//! Run with `--nocapture` to see the measured timings.

mod common;

use common::*;
use pointwise::ipc::services::ControlClient;
use pointwise::ipc::{
    fault, mode, request, status, ControlRequest, ServiceNames, Telemetry, TorqueCommand,
};
use serde_json::Value;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// `pointwise ARGS... --json` for robot `scara` of `env`; the answer's JSON
/// (a refusal too) and the process output.
fn operate(env: &TestEnv, args: &[&str]) -> (Value, Output) {
    let out = Command::new(pointwise_bin())
        .args(args)
        .args(["--prefix", &env.prefix, "--json"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let json = serde_json::from_str(text.trim()).unwrap_or_else(|e| {
        panic!(
            "{args:?}: {e}: stdout {text:?} stderr {:?}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (json, out)
}

/// [`operate`] that must be done.
fn done(env: &TestEnv, args: &[&str]) -> Value {
    let (json, out) = operate(env, args);
    assert_success(&format!("pointwise {args:?}"), &out);
    assert_eq!(json["outcome"], "done", "{json}");
    json
}

/// [`operate`] that must be refused: exit 1, one error line naming `reason`.
fn refused(env: &TestEnv, args: &[&str], reason: &str) -> Value {
    let (json, out) = operate(env, args);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {json}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(reason), "{args:?}: {err}");
    assert_eq!(json["outcome"], "refused");
    json
}

/// Waits until the SCARA controller of `env` has answered `cycles` states.
fn wait_for_cycles(env: &TestEnv, cycles: u64) {
    wait_for_robot_cycles(env, "scara", cycles);
}

/// Waits until the controller of `robot` in `env` has answered `cycles` states.
fn wait_for_robot_cycles(env: &TestEnv, robot: &str, cycles: u64) {
    let start = Instant::now();
    loop {
        // Until the controller's service exists the answer is an error line.
        let out = Command::new(pointwise_bin())
            .args(["param", "get", robot, "law.kind", "--json"])
            .args(["--prefix", &env.prefix])
            .output()
            .unwrap();
        let json: Value = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
        if json["cycles"].as_u64().is_some_and(|c| c >= cycles) {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the run never started: {json}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// The first command of a new regime: the first one answering a state after
/// `effective_after_state`, and how long after `sent_ns` it was published (ms).
fn first_after(cmds: &[TorqueCommand], answer: &Value) -> (TorqueCommand, f64) {
    let e = answer["effective_after_state"].as_u64().unwrap();
    let first = *cmds
        .iter()
        .find(|c| c.state_sequence > e && c.mode_flags & mode::FAULT == 0)
        .unwrap_or_else(|| panic!("no command after state {e}"));
    let sent = answer["sent_ns"].as_u64().unwrap();
    (
        first,
        first.publish_time_ns.saturating_sub(sent) as f64 * 1e-6,
    )
}

#[test]
fn lifecycle_and_stop_change_the_command_at_the_next_state_checked_on_every_command() {
    let _turn = take_turn();
    let env = TestEnv::new("op-lifecycle");
    let cfg = env.config(
        "rt.toml",
        "realtime",
        // A stopped arm coasting at zero torque (or under the default weak
        // brake) can drift to its joint limits within a second; a firm
        // damping brake holds it (time constants about 0.1 to 0.25 s).
        "[timing]\nduration_s = 30.0\n[safety]\nsafe_action = \"damping\"\ndamping_nm_s_rad = [2.0, 1.0]\n",
    );
    let names = ServiceNames::new(&env.prefix, "scara");
    let report = env.path("controller.json");
    let mut cmd = Command::new(pointwise_bin());
    cmd.args(["controller", "--hold", "--inactive", "--config"])
        .arg(&cfg)
        .arg("--report")
        .arg(&report);
    let controller = Daemon::spawn("controller", &mut cmd);
    let commands = collect_commands(&names);
    let states = collect_states(&names);
    let mut plant_cmd = Command::new(plant_bin());
    plant_cmd.arg("--hold").arg("--config").arg(&cfg);
    let plant = Daemon::spawn("plant-sim", &mut plant_cmd);
    wait_for_cycles(&env, 200);

    // (answer, lifecycle it set) in order; the run starts inactive.
    let mut changes: Vec<(Value, &str)> = Vec::new();
    for (verb, after) in [
        ("activate", "active"),
        ("deactivate", "inactive"),
        ("activate", "active"),
        ("stop", "stopped"),
    ] {
        std::thread::sleep(Duration::from_millis(300));
        let a = done(&env, &[verb, "scara"]);
        assert_eq!(a["lifecycle"], after, "{a}");
        changes.push((a, after));
    }
    std::thread::sleep(Duration::from_millis(300));
    // A stop is left only by activate.
    let r = refused(
        &env,
        &["deactivate", "scara"],
        "only activate leaves the stop",
    );
    assert_eq!(r["lifecycle"], "stopped");
    std::thread::sleep(Duration::from_millis(300));
    let a = done(&env, &["activate", "scara"]);
    changes.push((a, "active"));
    std::thread::sleep(Duration::from_millis(300));

    // Status round trips, measured in this process (a client of its own).
    let mut client = ControlClient::open(&names, "test-client").unwrap();
    let mut rtt_ms: Vec<f64> = (0..200)
        .map(|_| {
            let t = Instant::now();
            let r = client
                .call(
                    ControlRequest::new(request::STATUS, 0, "scara", "", ""),
                    Duration::from_secs(2),
                )
                .unwrap();
            assert_eq!(r.outcome, pointwise::ipc::outcome::DONE);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let cmds = commands.finish();
    let states = states.finish();
    controller.signal(libc::SIGINT);
    let out = controller.wait(Duration::from_secs(10));
    assert_success("controller", &out);
    drop(plant);

    assert_bounded(&cmds);
    // The report logs each lifecycle change from the lifecycle it left.
    let log: Vec<(String, String, String)> = read_json(&report)["control_log"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let field = |k: &str| c[k].as_str().unwrap().to_owned();
            (field("request"), field("old"), field("new"))
        })
        .collect();
    let pairs = [
        ("activate", "inactive", "active"),
        ("deactivate", "active", "inactive"),
        ("activate", "inactive", "active"),
        ("stop", "active", "stopped"),
        ("activate", "stopped", "active"),
    ];
    assert_eq!(
        log,
        pairs.map(|(r, o, n)| (r.to_owned(), o.to_owned(), n.to_owned())),
        "control_log"
    );
    println!(
        "{} commands, states {:?}..{:?}; boundaries {:?}",
        cmds.len(),
        cmds.first().map(|c| c.state_sequence),
        cmds.last().map(|c| c.state_sequence),
        changes
            .iter()
            .map(|(a, l)| (a["effective_after_state"].as_u64().unwrap(), *l))
            .collect::<Vec<_>>()
    );
    let lifecycle_at = |state: u64| {
        changes
            .iter()
            .rfind(|(a, _)| a["effective_after_state"].as_u64().unwrap() < state)
            .map_or("inactive", |(_, l)| *l)
    };
    let mut per_phase = [0usize; 3];
    for c in cmds.iter().filter(|c| c.mode_flags & mode::FAULT == 0) {
        let expected = lifecycle_at(c.state_sequence);
        match expected {
            "active" => {
                assert!(c.mode_flags & mode::ACTIVE != 0, "{expected}: {c:?}");
                per_phase[0] += 1;
            }
            "inactive" => {
                assert_eq!(c.mode_flags, mode::SAFE_STOP | mode::INACTIVE, "{c:?}");
                per_phase[1] += 1;
            }
            _ => {
                assert_eq!(c.mode_flags, mode::SAFE_STOP | mode::OPERATOR_STOP, "{c:?}");
                per_phase[2] += 1;
            }
        }
    }
    assert!(
        per_phase.iter().all(|n| *n > 100),
        "commands per phase {per_phase:?}"
    );
    // Inactive and stopped, each (admitted) state is answered with the
    // damping brake on its own rates: tau = -D qd (D = 2, 1 N·m·s/rad),
    // clipped.
    let mut braked = 0;
    for c in cmds.iter().filter(|c| {
        c.mode_flags & (mode::INACTIVE | mode::OPERATOR_STOP) != 0
            && c.mode_flags & mode::FAULT == 0
    }) {
        if let Some(st) = states.iter().find(|st| st.sequence == c.state_sequence) {
            let expected = [
                (-2.0 * st.qd_rad_s[0]).clamp(-4.0, 4.0),
                (-st.qd_rad_s[1]).clamp(-2.0, 2.0),
            ];
            assert_eq!(c.torques::<2>(), expected, "{c:?} answering {st:?}");
            braked += 1;
        }
    }
    assert!(braked > 200, "{braked} brake commands checked");
    let mut to_command: Vec<f64> = Vec::new();
    for (a, after) in &changes {
        // (Every command after the boundary follows the change: checked
        // above. Under load a stall can make the controller skip states, so
        // the first one need not answer the very next state.)
        let (first, ms) = first_after(&cmds, a);
        to_command.push(ms);
        println!(
            "{after}: request sent -> first {after} command {ms:.2} ms, answering state {} (boundary after {}; answer after {:.2} ms)",
            first.state_sequence,
            a["effective_after_state"],
            a["round_trip_ms"].as_f64().unwrap()
        );
    }
    let stop_ms = to_command[3];
    println!(
        "stop request -> safe command {stop_ms:.2} ms; request -> changed command median {:.2} ms max {:.2} ms over {} changes; status round trip median {:.3} ms p99 {:.3} ms over {} requests",
        median(&mut to_command.clone()),
        to_command.iter().cloned().fold(0.0, f64::max),
        to_command.len(),
        median(&mut rtt_ms),
        rtt_ms[rtt_ms.len() * 99 / 100],
        rtt_ms.len()
    );
}

#[test]
fn live_gains_and_a_law_switch_in_a_realtime_run_keep_every_deadline_and_bound() {
    let _turn = take_turn();
    let env = TestEnv::new("op-live");
    let cfg = env.config(
        "rt.toml",
        "realtime",
        "[timing]\nduration_s = 4.0\n[law]\nkind = \"rmac\"\nkv = [12.0, 12.0]\nkp = [36.0, 36.0]\n",
    );
    let names = ServiceNames::new(&env.prefix, "scara");
    let creport = env.path("controller.json");
    let preport = env.path("plant.json");
    let controller = spawn_controller(&cfg, &creport, false);
    let commands = collect_commands(&names);
    let telemetry = collect_telemetry(&names);
    let states = collect_states(&names);
    let plant = spawn_plant(&cfg, Some(&preport));
    wait_for_cycles(&env, 300);

    let before = done(&env, &["param", "dump", "scara"]);
    // Refusals: unknown key, NaN, out of range, a key fixed for the run, a
    // wrong robot (at the server: the request names another robot), no
    // such robot (no service).
    refused(
        &env,
        &["param", "set", "scara", "law.gain", "1"],
        "unknown key \"law.gain\"",
    );
    refused(
        &env,
        &["param", "set", "scara", "law.kv", "[nan, 1.0]"],
        "law.kv[0]: NaN must be a finite number >= 0",
    );
    refused(
        &env,
        &["param", "set", "scara", "law.kp", "[-5.0, 36.0]"],
        "law.kp[0]",
    );
    refused(
        &env,
        &["param", "set", "scara", "timing.control_period_s", "0.002"],
        "fixed while the controller runs",
    );
    let mut client = ControlClient::open(&names, "test-client").unwrap();
    let wrong = client
        .call(
            ControlRequest::new(request::PARAM_SET, 0, "other-arm", "law.kv", "[1.0, 1.0]"),
            Duration::from_secs(2),
        )
        .unwrap();
    assert_eq!(wrong.outcome, pointwise::ipc::outcome::REFUSED);
    assert!(pointwise::ipc::messages::read_text(&wrong.text)
        .unwrap()
        .contains("serves robot \"scara\", not \"other-arm\""));
    let out = Command::new(pointwise_bin())
        .args(["param", "get", "nobody", "law.kv", "--prefix", &env.prefix])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no controller serves this robot"));
    let after_refusals = done(&env, &["param", "dump", "scara"]);
    assert_eq!(
        before["text"], after_refusals["text"],
        "a refusal changed the run"
    );
    assert_eq!(before["changes"], after_refusals["changes"]);

    std::thread::sleep(Duration::from_millis(200));
    let kv = done(&env, &["param", "set", "scara", "law.kv", "[54.0, 54.0]"]);
    let kp = done(&env, &["param", "set", "scara", "law.kp", "[300, 300]"]);
    assert_eq!(kp["text"], "law.kp = [300.0, 300.0]");
    std::thread::sleep(Duration::from_millis(300));
    let switch = done(&env, &["switch", "scara", "--law", "pd-optimal"]);
    assert_eq!(switch["law"], "pd-optimal");
    std::thread::sleep(Duration::from_millis(300));
    let horizon = done(
        &env,
        &["param", "set", "scara", "law.pd_optimal.horizon_s", "0.01"],
    );
    let got = done(&env, &["param", "get", "scara", "law.pd_optimal.horizon_s"]);
    assert_eq!(got["text"], "0.01");
    let dump = done(&env, &["param", "dump", "scara"]);
    let dump_file = env.path("dump.toml");
    std::fs::write(&dump_file, dump["text"].as_str().unwrap()).unwrap();
    let check = Command::new(pointwise_bin())
        .args(["check", "--config"])
        .arg(&dump_file)
        .output()
        .unwrap();
    assert_success("check of param dump", &check);
    let resolved = String::from_utf8_lossy(&check.stdout);
    assert!(resolved.contains("kind = \"pd-optimal\"") && resolved.contains("horizon_s = 0.01"));
    assert!(resolved.contains("kv = [54.0, 54.0]") && resolved.contains("kp = [300.0, 300.0]"));

    let plant_out = plant.wait(Duration::from_secs(20));
    assert_success("plant-sim", &plant_out);
    let ctl_out = controller.wait(Duration::from_secs(20));
    assert_success("controller", &ctl_out);
    let cmds = commands.finish();
    let tele = telemetry.finish();
    let states = states.finish();
    assert_bounded(&cmds);
    let plant_report = read_json(&preport);
    let ctl_report = read_json(&creport);
    let e = |a: &Value| a["effective_after_state"].as_u64().unwrap();
    let long_gaps: Vec<(u64, f64)> = cmds
        .windows(2)
        .map(|w| {
            (
                w[1].state_sequence,
                (w[1].publish_time_ns - w[0].publish_time_ns) as f64 * 1e-6,
            )
        })
        .filter(|(_, g)| *g > 2.5)
        .collect();
    println!(
        "changes after states {:?}; command gaps over 2.5 ms (state, ms): {long_gaps:?}",
        [e(&kv), e(&kp), e(&switch), e(&horizon)]
    );
    assert_eq!(plant_report["out_of_bounds_commands"], 0);
    assert_eq!(ctl_report["control_changes"], 4, "{ctl_report}");
    // The report records every change: request, key, old and new value,
    // and the boundary the answer named.
    let log = ctl_report["control_log"].as_array().unwrap();
    let recorded: Vec<(String, String, String, u64)> = log
        .iter()
        .map(|c| {
            (
                c["key"].as_str().unwrap().to_owned(),
                c["old"].as_str().unwrap().to_owned(),
                c["new"].as_str().unwrap().to_owned(),
                c["effective_after_state"].as_u64().unwrap(),
            )
        })
        .collect();
    let at = |a: &Value| a["effective_after_state"].as_u64().unwrap();
    assert_eq!(
        recorded,
        vec![
            (
                "law.kv".into(),
                "[12.0, 12.0]".into(),
                "[54.0, 54.0]".into(),
                at(&kv)
            ),
            (
                "law.kp".into(),
                "[36.0, 36.0]".into(),
                "[300.0, 300.0]".into(),
                at(&kp)
            ),
            (
                "law.kind".into(),
                "\"rmac\"".into(),
                "\"pd-optimal\"".into(),
                at(&switch)
            ),
            (
                "law.pd_optimal.horizon_s".into(),
                "0.005".into(),
                "0.01".into(),
                at(&horizon)
            ),
        ]
    );
    assert_eq!(log[2]["request"], "switch");
    let log = String::from_utf8_lossy(&ctl_out.stderr);
    assert_eq!(log.matches("parameter changed").count(), 4, "{log}");
    assert!(
        log.contains("key=\"law.kind\" old=\"rmac\" new=\"pd-optimal\""),
        "{log}"
    );

    // Telemetry: the gains change exactly at the boundary the answer names.
    let (e_kv, e_kp, e_switch) = (e(&kv), e(&kp), e(&switch));
    let controlled: Vec<&Telemetry> = tele
        .iter()
        .filter(|t| t.fault_flags & fault::SAFE_STOP == 0)
        .collect();
    for t in &controlled {
        let s = t.state_sequence;
        let expected = if s <= e_kv {
            Some([12.0, 12.0, 36.0, 36.0])
        } else if s > e_kp && s <= e_switch {
            Some([54.0, 54.0, 300.0, 300.0])
        } else {
            None
        };
        if let Some(g) = expected {
            assert_eq!(t.scara_gains(), g, "state {s}");
        }
    }
    let reconfigured: Vec<u64> = tele
        .iter()
        .filter(|t| t.fault_flags & fault::RECONFIGURED != 0)
        .map(|t| t.state_sequence)
        .collect();
    assert_eq!(
        reconfigured,
        vec![e_kv + 1, e_kp + 1, e_switch + 1, e(&horizon) + 1],
        "RECONFIGURED marks the first cycle of each change"
    );
    // Each change: the states on both sides answered by the law, the
    // cycle after it on time, and the plant's watchdog quiet for the next
    // four periods (it trips after three without a fresh command).
    let changes = [e_kv, e_kp, e_switch, e(&horizon)];
    for x in changes {
        for s in [x, x + 1] {
            let c = cmds
                .iter()
                .find(|c| c.state_sequence == s)
                .unwrap_or_else(|| panic!("state {s} next to a change was not answered"));
            assert!(c.mode_flags & mode::ACTIVE != 0, "state {s}: {c:?}");
        }
        let first = tele.iter().find(|t| t.state_sequence == x + 1).unwrap();
        assert_eq!(first.fault_flags & fault::OVERRUN, 0, "{first:?}");
        for st in states
            .iter()
            .filter(|st| st.sequence > x && st.sequence <= x + 4)
        {
            assert_eq!(st.status_flags & status::FAULT_WATCHDOG, 0, "{st:?}");
        }
    }
    let trips_outside: usize = states
        .windows(2)
        .filter(|w| {
            w[1].status_flags & status::FAULT_WATCHDOG != 0
                && w[0].status_flags & status::FAULT_WATCHDOG == 0
        })
        .count();
    // The switch: consecutive states answered by the law on both sides, and
    // the gap between the two commands against the run's median period.
    let at = cmds
        .iter()
        .position(|c| c.state_sequence == e_switch)
        .unwrap();
    let (last_old, first_new) = (cmds[at], cmds[at + 1]);
    assert_eq!(first_new.state_sequence, e_switch + 1);
    assert!(last_old.mode_flags & mode::ACTIVE != 0 && first_new.mode_flags & mode::ACTIVE != 0);
    let mut gaps: Vec<f64> = cmds
        .windows(2)
        .map(|w| (w[1].publish_time_ns - w[0].publish_time_ns) as f64 * 1e-6)
        .collect();
    let switch_gap = (first_new.publish_time_ns - last_old.publish_time_ns) as f64 * 1e-6;
    let kv_at = cmds.iter().position(|c| c.state_sequence == e_kv).unwrap();
    let kv_gap = (cmds[kv_at + 1].publish_time_ns - cmds[kv_at].publish_time_ns) as f64 * 1e-6;
    let (_, switch_ms) = first_after(&cmds, &switch);
    println!(
        "law switch: gap between the last rmac and the first pd-optimal command {switch_gap:.3} ms, gain change {kv_gap:.3} ms (median gap of the run {:.3} ms); switch request -> first new command {switch_ms:.2} ms; longest apply between two cycles {:.1} us; whole run: controller overruns {}, plant watchdog trips {} (observed {trips_outside}, none within 4 periods after a change)",
        median(&mut gaps),
        ctl_report["control_apply_max_ns"].as_f64().unwrap() * 1e-3,
        ctl_report["overruns"],
        plant_report["watchdog_trips"]
    );
}

#[test]
fn a_launched_run_s_summary_names_every_law_it_used_and_from_which_step() {
    let _turn = take_turn();
    let env = TestEnv::new("op-laws");
    let cfg = env.config("rt.toml", "realtime", "");
    let out = env.path("run");
    let mut cmd = Command::new(pointwise_bin());
    cmd.arg("launch")
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&out);
    let launch = Daemon::spawn("launch", &mut cmd);
    wait_for_cycles(&env, 300);
    let switch = done(&env, &["switch", "scara", "--law", "mpc"]);
    let from = switch["effective_after_state"].as_u64().unwrap() + 1;
    let run = launch.wait(Duration::from_secs(30));
    assert_success("launch", &run);

    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["law"], "pd-optimal", "`law` stays the starting law");
    let laws: Vec<(&str, u64, f64)> = s["laws"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            (
                l["law"].as_str().unwrap(),
                l["from_step"].as_u64().unwrap(),
                l["from_s"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        laws,
        [("pd-optimal", 0, 0.0), ("mpc", from, from as f64 * 0.001)]
    );
    assert!(
        from >= 300 && from <= s["steps"].as_u64().unwrap(),
        "{from}"
    );
    let line = String::from_utf8_lossy(&run.stdout);
    let at = format!("{:.3}", from as f64 * 0.001);
    let at = at.trim_end_matches('0').trim_end_matches('.');
    assert!(
        line.contains(&format!("laws: pd-optimal (from 0 s), mpc (from {at} s)")),
        "{line}"
    );

    // A run without a switch: the same key, one law.
    let offline = env.path("offline");
    let sim = run_pointwise(&["sim"], &cfg, &offline);
    let o = read_json(&offline.join("summary.json"));
    assert_eq!(
        o["laws"],
        serde_json::json!([{"law": "pd-optimal", "from_step": 0, "from_s": 0.0}])
    );
    assert!(!String::from_utf8_lossy(&sim.stdout).contains("laws:"));
}

#[test]
fn status_lists_two_robots_under_two_prefixes_with_their_figures() {
    let _turn = take_turn();
    let envs = [TestEnv::new("op-status-a"), TestEnv::new("op-status-b")];
    let laws = ["rmac", "pd-optimal"];
    let mut daemons = Vec::new();
    for (env, law) in envs.iter().zip(laws) {
        let cfg = env.config(
            "rt.toml",
            "realtime",
            &format!("[timing]\nduration_s = 30.0\n[law]\nkind = \"{law}\"\n[realtime]\nfifo_priority = 0\nlock_memory = false\n"),
        );
        let c = spawn_controller(&cfg, &env.path("c.json"), true);
        let mut plant_cmd = Command::new(plant_bin());
        plant_cmd.arg("--hold").arg("--config").arg(&cfg);
        let p = Daemon::spawn("plant-sim", &mut plant_cmd);
        daemons.push((c, p));
    }
    for env in &envs {
        wait_for_cycles(env, 1500);
    }
    // The watchdog field is the last state's flag: on a loaded machine a
    // single late command can trip it for a moment. Ask again (up to ten
    // times, 200 ms apart) until both robots' plants report "ok"; a
    // watchdog that stays tripped still fails.
    let mut all = Value::Null;
    for attempt in 0..10 {
        let out = Command::new(pointwise_bin())
            .args(["status", "--json"])
            .output()
            .unwrap();
        assert_success("status", &out);
        all = serde_json::from_slice(&out.stdout).unwrap();
        let ok = all.as_array().unwrap().iter().all(|r| {
            !envs.iter().any(|e| r["prefix"] == e.prefix.as_str())
                || r["controller"]["watchdog"] == "ok"
        });
        if ok {
            break;
        }
        eprintln!("status attempt {attempt}: a watchdog was tripped, asking again");
        std::thread::sleep(Duration::from_millis(200));
    }
    for ((env, law), (c, p)) in envs.iter().zip(laws).zip(&daemons) {
        let mine: Vec<&Value> = all
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["prefix"] == env.prefix.as_str())
            .collect();
        assert_eq!(mine.len(), 1, "{all}");
        let r = mine[0];
        assert_eq!(r["robot"], "scara");
        assert_eq!(
            r["plant_processes"],
            serde_json::json!([format!("pointwise-plant:{}", p.pid())]),
            "{r}"
        );
        let s = &r["controller"];
        assert_eq!(s["server_pid"].as_i64().unwrap(), i64::from(c.pid()), "{r}");
        assert_eq!(s["law"], law);
        assert_eq!(s["lifecycle"], "active");
        assert_eq!(s["clock"], "realtime");
        assert_eq!(s["watchdog"], "ok");
        let rate = s["rate_hz"].as_f64().unwrap();
        // A 1 kHz loop: never above it (10 % for the second's edges); on a
        // loaded 2-core machine it loses cycles, so only a floor that a
        // live loop always clears.
        assert!((400.0..=1100.0).contains(&rate), "rate {rate} Hz: {r}");
        let age = s["last_state_age_ms"].as_f64().unwrap();
        assert!(age < 100.0, "state age {age} ms: {r}");
        assert!(s["cycles"].as_u64().unwrap() >= 1500);
        println!(
            "{}: {law} at {rate:.1} Hz, state age {age:.2} ms, status round trip {:.3} ms",
            env.prefix,
            s["round_trip_ms"].as_f64().unwrap()
        );
    }
    let text = Command::new(pointwise_bin())
        .arg("status")
        .output()
        .unwrap();
    assert_success("status", &text);
    let table = String::from_utf8_lossy(&text.stdout);
    assert!(table.starts_with("ROBOT"), "{table}");
    for env in &envs {
        let line = table
            .lines()
            .find(|l| l.contains(env.prefix.as_str()))
            .unwrap_or_else(|| panic!("{table}"));
        assert!(
            line.contains("active") && line.contains("realtime"),
            "{line}"
        );
    }
    drop(daemons);
    // Once both are gone neither robot is listed any more.
    let out = Command::new(pointwise_bin())
        .args(["status", "--json"])
        .output()
        .unwrap();
    let after: Value = serde_json::from_slice(&out.stdout).unwrap();
    for env in &envs {
        assert!(
            !after
                .as_array()
                .unwrap()
                .iter()
                .any(|r| r["prefix"] == env.prefix.as_str() && r["controller"].is_object()),
            "{after}"
        );
    }
}

#[test]
fn a_controller_without_a_plant_says_it_is_waiting_once_a_second() {
    let env = TestEnv::new("op-waiting");
    let cfg = env.config("lk.toml", "lockstep", "");
    let c = spawn_controller(&cfg, &env.path("c.json"), false);
    std::thread::sleep(Duration::from_millis(2600));
    c.signal(libc::SIGINT);
    let out = c.wait(Duration::from_secs(10));
    let log = String::from_utf8_lossy(&out.stderr);
    let waiting: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("waiting for plant"))
        .collect();
    assert_eq!(waiting.len(), 2, "{log}");
    assert!(
        waiting[0].contains(&format!(
            "no joint state on {}pointwise/scara/joint_state for 1 s",
            env.prefix
        )),
        "{log}"
    );
}

#[test]
fn the_plant_serves_its_own_status_and_lifecycle_checked_on_every_state() {
    let _turn = take_turn();
    let env = TestEnv::new("op-plant");
    let cfg = env.config(
        "rt.toml",
        "realtime",
        "[timing]\nduration_s = 30.0\n[safety]\nsafe_action = \"damping\"\n",
    );
    let names = ServiceNames::new(&env.prefix, "scara");
    let controller = spawn_controller(&cfg, &env.path("c.json"), true);
    let states = collect_states(&names);
    let mut plant_cmd = Command::new(plant_bin());
    plant_cmd.arg("--hold").arg("--config").arg(&cfg);
    let plant = Daemon::spawn("plant-sim", &mut plant_cmd);
    wait_for_cycles(&env, 200);
    let mut changes: Vec<(Value, bool)> = Vec::new();
    for (verb, held) in [("deactivate", true), ("activate", false), ("stop", true)] {
        std::thread::sleep(Duration::from_millis(300));
        let a = done(&env, &[verb, "scara", "--plant"]);
        changes.push((a, held));
    }
    std::thread::sleep(Duration::from_millis(200));
    refused(
        &env,
        &["deactivate", "scara", "--plant"],
        "only activate leaves the stop",
    );
    refused(
        &env,
        &["param", "get", "scara", "law.kv", "--plant"],
        "a plant has no live parameters",
    );
    let out = Command::new(pointwise_bin())
        .args(["status", "--json"])
        .output()
        .unwrap();
    let all: Value = serde_json::from_slice(&out.stdout).unwrap();
    let mine = all
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["prefix"] == env.prefix.as_str())
        .unwrap();
    let p = &mine["plant"];
    assert_eq!(p["lifecycle"], "stopped", "{mine}");
    assert_eq!(p["pid"].as_i64().unwrap(), i64::from(plant.pid()));
    assert_eq!(p["clock"], "realtime");
    assert!(p["safe_periods"].as_u64().unwrap() >= 400, "{p}");
    std::thread::sleep(Duration::from_millis(200));
    let a = done(&env, &["activate", "scara", "--plant"]);
    changes.push((a, false));
    std::thread::sleep(Duration::from_millis(300));
    let states = states.finish();
    drop(plant);
    drop(controller);
    let held_at = |seq: u64| {
        changes
            .iter()
            .rfind(|(a, _)| a["effective_after_state"].as_u64().unwrap() < seq)
            .is_some_and(|(_, held)| *held)
    };
    let mut counts = [0usize; 2];
    for st in &states {
        let held = st.status_flags & status::HELD != 0;
        assert_eq!(held, held_at(st.sequence), "{st:?}");
        counts[usize::from(held)] += 1;
    }
    assert!(
        counts.iter().all(|n| *n > 200),
        "states free / held {counts:?}"
    );
}

#[test]
fn status_watch_prints_once_a_second_until_interrupted() {
    let env = TestEnv::new("op-watch");
    let cfg = env.config("lk.toml", "lockstep", "");
    let controller = spawn_controller(&cfg, &env.path("c.json"), true);
    wait_for_cycles(&env, 0);
    let mut cmd = Command::new(pointwise_bin());
    cmd.args(["status", "--watch", "--json"]);
    let watch = Daemon::spawn("status --watch", &mut cmd);
    std::thread::sleep(Duration::from_millis(2500));
    watch.signal(libc::SIGINT);
    let out = watch.wait(Duration::from_secs(5));
    assert_success("status --watch", &out);
    let prints: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!((2..=4).contains(&prints.len()), "{} prints", prints.len());
    for p in &prints {
        let mine = p
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["prefix"] == env.prefix.as_str())
            .unwrap_or_else(|| panic!("{p}"));
        // A controller without a plant: known, active, no state yet.
        assert_eq!(mine["controller"]["lifecycle"], "active");
        assert_eq!(mine["controller"]["watchdog"], "unknown");
        assert_eq!(mine["controller"]["last_state_sequence"], Value::Null);
    }
    drop(controller);
}

/// Live parameters and a law switch on a launched URDF arm (`robot`, from
/// `cfg`, of `joints` joints tracking a task of `m` coordinates), realtime:
/// `param dump` lists the live keys with per-axis values as arrays, `param
/// set` takes effect and `param get` shows it, bad values and keys are
/// refused in one line without changing the run, `--law mpc` is refused,
/// and `switch --law rmac` starts RMAC, with the new gain, between two
/// cycles: the summary names both laws, the trace's gains change from that
/// step on, and every traced torque is finite and inside the arm's bound.
fn arm_parameters_and_a_switch(
    env: &TestEnv,
    cfg: &std::path::Path,
    robot: &str,
    joints: usize,
    m: usize,
) {
    let out = env.path("run");
    let mut cmd = Command::new(pointwise_bin());
    cmd.arg("launch")
        .arg("--config")
        .arg(cfg)
        .arg("--out")
        .arg(&out);
    let launch = Daemon::spawn("launch", &mut cmd);
    wait_for_robot_cycles(env, robot, 300);

    let dump = done(env, &["param", "dump", robot]);
    let text = dump["text"].as_str().unwrap();
    let table: toml::Table = text.parse().unwrap_or_else(|e| panic!("{e}: {text}"));
    let law = table["law"].as_table().unwrap();
    assert_eq!(law["kind"].as_str(), Some("pd-optimal"), "{text}");
    for key in ["kv_per_s", "kp_per_s2", "q_weights"] {
        assert_eq!(law[key].as_array().map(Vec::len), Some(m), "{key}: {text}");
    }
    let safety = table["safety"].as_table().unwrap();
    let live: Vec<&str> = safety.keys().map(String::as_str).collect();
    assert_eq!(
        live,
        [
            "damping_nm_s_rad",
            "hold_damping_ratio",
            "hold_frequency_rad_s",
            "joint_position_limits_rad",
            "joint_velocity_limit_rad_s",
            "safe_action"
        ],
        "{text}"
    );
    assert_eq!(
        safety["joint_position_limits_rad"].as_array().map(Vec::len),
        Some(joints)
    );

    let set = done(env, &["param", "set", robot, "law.kv_per_s", "50"]);
    let fifty = format!("[{}]", vec!["50.0"; m].join(", "));
    assert_eq!(set["text"], format!("law.kv_per_s = {fifty}"), "{set}");
    let get = done(env, &["param", "get", robot, "law.kv_per_s"]);
    assert_eq!(get["text"], fifty.as_str());
    done(
        env,
        &["param", "set", robot, "safety.damping_nm_s_rad", "1.5"],
    );
    let damping = done(env, &["param", "get", robot, "safety.damping_nm_s_rad"]);
    assert_eq!(
        damping["text"],
        format!("[{}]", vec!["1.5"; joints].join(", "))
    );

    let before = done(env, &["param", "dump", robot]);
    refused(
        env,
        &["param", "set", robot, "law.kv_per_s", "-1"],
        "invalid value: law.kv_per_s[0]",
    );
    refused(
        env,
        &[
            "param",
            "set",
            robot,
            "law.q_weights",
            "[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]",
        ],
        "law.q_weights: has 9 values",
    );
    refused(
        env,
        &["param", "set", robot, "law.kv", "1"],
        "unknown key \"law.kv\"",
    );
    refused(
        env,
        &["param", "set", robot, "timing.control_period_s", "0.002"],
        "fixed while the controller runs",
    );
    refused(
        env,
        &["param", "set", robot, "law.mpc.iterations", "0"],
        "law.mpc.iterations",
    );
    let after = done(env, &["param", "dump", robot]);
    assert_eq!(before["text"], after["text"], "a refusal changed the run");
    assert_eq!(after["law"], "pd-optimal");

    let switch = done(env, &["switch", robot, "--law", "rmac"]);
    assert_eq!(switch["law"], "rmac", "{switch}");
    let from = switch["effective_after_state"].as_u64().unwrap() + 1;
    let run = launch.wait(Duration::from_secs(60));
    assert_success("launch", &run);

    let s = read_json(&out.join("summary.json"));
    let laws: Vec<(&str, u64)> = s["laws"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| (l["law"].as_str().unwrap(), l["from_step"].as_u64().unwrap()))
        .collect();
    assert_eq!(laws, [("pd-optimal", 0), ("rmac", from)], "{}", s["laws"]);
    assert_eq!(s["torques_outside_bound"], 0);
    let bound: Vec<f64> = s["torque_bound_nm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_f64().unwrap())
        .collect();
    assert_eq!(bound.len(), joints);

    // The trace: RMAC reports its fixed gain, so every row the law
    // answered from the switch on has kv = 50 (a safe-action row 0), and
    // PD-optimal's gains before it are its own.
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (time, kv1) = (col("time_s"), col("kv1_per_s"));
    let tau: Vec<usize> = (1..=joints).map(|j| col(&format!("tau{j}_nm"))).collect();
    let (mut rmac_rows, mut rows) = (0, 0);
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        for (j, &c) in tau.iter().enumerate() {
            assert!(
                v[c].is_finite() && v[c].abs() <= bound[j],
                "tau{} = {} at t = {} s outside ±{}",
                j + 1,
                v[c],
                v[time],
                bound[j]
            );
        }
        let step = (v[time] / 0.001).round() as u64;
        if step >= from {
            assert!(
                v[kv1] == 50.0 || v[kv1] == 0.0,
                "kv1 {} at step {step}",
                v[kv1]
            );
            rmac_rows += usize::from(v[kv1] == 50.0);
        }
        rows += 1;
    }
    assert!(
        rows >= 300 && rmac_rows > 0,
        "{rows} rows, {rmac_rows} after the switch"
    );
}

#[test]
fn a_running_panda_takes_live_parameters_and_a_law_switch() {
    let _turn = take_turn();
    let env = TestEnv::new("op-panda");
    let cfg = panda_config(&env, "realtime");
    arm_parameters_and_a_switch(&env, &cfg, "panda", 7, 3);
}

#[test]
fn a_running_ur5_takes_live_parameters_and_a_law_switch() {
    let _turn = take_turn();
    let env = TestEnv::new("op-ur5");
    let cfg = ur5_config(&env, "realtime");
    arm_parameters_and_a_switch(&env, &cfg, "ur5", 6, 3);
}
