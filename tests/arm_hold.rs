//! Arms under gravity stay where they were when the law stops commanding:
//! the Panda and the UR5 mid-circle, realtime, the real controller daemon and
//! plant-sim over real shared memory. After `stop`, after `deactivate` and
//! after a kill -9 of the controller (the plant's watchdog then holds the
//! arm) the tip stops within 30 mm of where the safe action began and drifts
//! at most 0.5 mm over the next 5 s; after `activate` the law resumes on the
//! re-timed path and the tip error is under 1 mm within 1 s of path time.
//! Run with `--nocapture` to see the figures (the book's dated results,
//! docs/src/results/faults.md, quote them).

mod common;

use common::*;
use pointwise::config::{dispatch, ArmScenario, WithJointCount};
use pointwise::control::{Joints, SupportedJoints};
use pointwise::ipc::{mode, status, JointState, ServiceNames, Telemetry, TorqueCommand};
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// How long a hold is given to come to rest, and then watched for drift
/// (plant periods of 1 ms).
const SETTLE_PERIODS: u64 = 500;
const DRIFT_PERIODS: u64 = 5000;

/// `pointwise VERB ROBOT --prefix P --json`: its answer, which must be done.
fn lifecycle(env: &TestEnv, verb: &str, robot: &str) -> Value {
    let out = Command::new(pointwise_bin())
        .args([verb, robot, "--prefix", &env.prefix, "--json"])
        .output()
        .unwrap();
    assert_success(&format!("pointwise {verb}"), &out);
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["outcome"], "done", "{json}");
    json
}

/// Waits until the plant has published state `sequence` (at most 20 s).
fn wait_for_state(states: &Collector<JointState>, sequence: u64) {
    let start = Instant::now();
    while states.last().is_none_or(|s| s.sequence < sequence) {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "state {sequence} never came: {:?}",
            states.last().map(|s| s.sequence)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// How one hold went: where the tip was when it began, where it came to
/// rest, and how far it moved after that (mm).
#[derive(Debug)]
struct Hold {
    began_at_state: u64,
    rest_from_start_mm: f64,
    drift_mm: f64,
}

/// The hold that began at state `began` (the first state the safe action
/// answers), judged on the tip the arm's true chain puts at each state.
fn judge_hold(states: &[JointState], began: u64, tip: &dyn Fn(&JointState) -> [f64; 3]) -> Hold {
    let at = |k: u64| {
        states
            .iter()
            .find(|s| s.sequence >= k)
            .unwrap_or_else(|| panic!("no state at or after {k}"))
    };
    let distance_mm =
        |a: [f64; 3], b: [f64; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt() * 1e3;
    let start = tip(at(began));
    let rest = tip(at(began + SETTLE_PERIODS));
    let drift_mm = states
        .iter()
        .filter(|s| {
            (began + SETTLE_PERIODS..=began + SETTLE_PERIODS + DRIFT_PERIODS).contains(&s.sequence)
        })
        .map(|s| distance_mm(tip(s), rest))
        .fold(0.0, f64::max);
    Hold {
        began_at_state: began,
        rest_from_start_mm: distance_mm(rest, start),
        drift_mm,
    }
}

/// The tip error (mm) the controller reported for states after `after`, in
/// the window `[after + from, after + to)` of states.
fn error_window_mm(telemetry: &[Telemetry], after: u64, from: u64, to: u64) -> f64 {
    telemetry
        .iter()
        .filter(|t| (after + from..after + to).contains(&t.state_sequence))
        .map(|t| t.error_m.iter().map(|e| e * e).sum::<f64>().sqrt() * 1e3)
        .fold(0.0, f64::max)
}

/// Everything checked of one arm: its scenario (`config/NAME.toml`, this
/// test's prefix, realtime, 30 s so that the plant outlives the phases).
struct HoldCase<'a> {
    env: &'a TestEnv,
    robot: &'a str,
}

impl WithJointCount for HoldCase<'_> {
    type Output = ();
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        let env = self.env;
        let chain = scenario.true_chain::<N>().unwrap();
        let max_nm = scenario.limits::<N>().unwrap().max_nm();
        let tip =
            |s: &JointState| -> [f64; 3] { chain.tip_position(&s.positions::<N>().into()).into() };
        let cfg = env.path(&format!("{}-realtime.toml", self.robot));
        let names = ServiceNames::new(&env.prefix, self.robot);
        let states = collect_states(&names);
        let commands = collect_commands(&names);
        let telemetry = collect_telemetry(&names);
        let controller = spawn_controller(&cfg, &env.path("controller.json"), false);
        let plant_report = env.path("plant.json");
        let plant = spawn_plant(&cfg, Some(&plant_report));

        // Mid-circle, then each way of leaving the law, each watched for
        // the settling time and the 5 s of drift.
        let watched = SETTLE_PERIODS + DRIFT_PERIODS + 100;
        wait_for_state(&states, 400);
        let stop = lifecycle(env, "stop", self.robot);
        let stopped_after = stop["effective_after_state"].as_u64().unwrap();
        wait_for_state(&states, stopped_after + watched);
        let resume = lifecycle(env, "activate", self.robot);
        let resumed_after = resume["effective_after_state"].as_u64().unwrap();
        wait_for_state(&states, resumed_after + 1200);
        let deactivate = lifecycle(env, "deactivate", self.robot);
        let deactivated_after = deactivate["effective_after_state"].as_u64().unwrap();
        wait_for_state(&states, deactivated_after + watched);
        lifecycle(env, "activate", self.robot);
        let before_kill = states.last().unwrap().sequence;
        wait_for_state(&states, before_kill + 300);
        controller.signal(libc::SIGKILL);
        let killed_at = states.last().unwrap().sequence;
        wait_for_state(&states, killed_at + watched + 100);
        plant.signal(libc::SIGINT);
        assert_success("plant-sim", &plant.wait(Duration::from_secs(10)));
        drop(controller);
        let (states, commands, telemetry) =
            (states.finish(), commands.finish(), telemetry.finish());

        // Every command inside the arm's bound, and none the plant clipped.
        assert!(!commands.is_empty());
        for c in &commands {
            let tau = c.torques::<N>();
            assert!(
                (0..N).all(|i| tau[i].is_finite() && tau[i].abs() <= max_nm[i]),
                "{c:?}"
            );
        }
        let report = read_json(&plant_report);
        assert_eq!(report["out_of_bounds_commands"], 0, "{report}");
        assert!(report["watchdog_trips"].as_u64().unwrap() >= 1, "{report}");

        let first_safe = |after: u64, held: u32| -> u64 {
            commands
                .iter()
                .find(|c: &&TorqueCommand| c.state_sequence > after && c.mode_flags & held != 0)
                .unwrap_or_else(|| panic!("no safe command after state {after}"))
                .state_sequence
        };
        let tripped = states
            .iter()
            .find(|s| s.sequence > killed_at && s.status_flags & status::FAULT_WATCHDOG != 0)
            .expect("the plant's watchdog tripped after the kill")
            .sequence;
        let holds = [
            (
                "stop",
                judge_hold(
                    &states,
                    first_safe(stopped_after, mode::OPERATOR_STOP),
                    &tip,
                ),
            ),
            (
                "deactivate",
                judge_hold(&states, first_safe(deactivated_after, mode::INACTIVE), &tip),
            ),
            ("kill -9", judge_hold(&states, tripped, &tip)),
        ];
        // After the activation: the law's own answers, the path re-timed.
        let resumed = commands
            .iter()
            .find(|c| c.state_sequence > resumed_after && c.mode_flags & mode::ACTIVE != 0)
            .expect("the law commands again after activate");
        let at_resume_mm = error_window_mm(&telemetry, resumed_after, 0, 100);
        let after_1s_mm = error_window_mm(&telemetry, resumed_after, 1000, 1200);
        println!(
            "{}: holds {holds:?}; after activate: first law command answers state {}, \
             tip error {at_resume_mm:.2} mm within 0.1 s, {after_1s_mm:.4} mm at 1.0-1.2 s",
            self.robot, resumed.state_sequence
        );
        for (what, h) in &holds {
            assert!(
                h.rest_from_start_mm <= 30.0 && h.drift_mm <= 0.5,
                "{}: after {what} (state {}) the tip came to rest {:.2} mm from where the hold began and drifted {:.3} mm",
                self.robot,
                h.began_at_state,
                h.rest_from_start_mm,
                h.drift_mm
            );
        }
        assert!(
            after_1s_mm < 1.0,
            "{}: the tip error is {after_1s_mm} mm 1 s after activate",
            self.robot
        );
    }
}

/// `config/NAME.toml` made this test's: its prefix, realtime, a 30 s run,
/// the URDF by absolute path.
fn write_arm_config(env: &TestEnv, robot: &str, urdf: &str) -> ArmScenario {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join(format!("config/{robot}.toml"))).unwrap();
    let absolute = root.join("config").join(urdf);
    let mut text = text.replace(
        &format!("urdf = {urdf:?}"),
        &format!("urdf = {:?}", absolute.display().to_string()),
    );
    assert!(
        text.contains(&absolute.display().to_string()),
        "the URDF line moved"
    );
    text = set_line(&text, "prefix = ", &format!("{:?}", env.prefix));
    text = set_line(&text, "clock = ", "\"realtime\"");
    text = text.replace("[timing]\n", "[timing]\nduration_s = 30.0\n");
    let path = env.path(&format!("{robot}-realtime.toml"));
    std::fs::write(&path, text).unwrap();
    ArmScenario::load(&path).unwrap()
}

#[test]
fn the_panda_holds_still_after_stop_deactivate_and_a_killed_controller() {
    let _turn = take_turn();
    let env = TestEnv::new("panda-hold");
    let scenario = write_arm_config(&env, "panda", "robots/panda/panda.urdf");
    assert_eq!(
        scenario.safety.common.safe_action.name(),
        "hold",
        "the Panda's default"
    );
    dispatch(
        &scenario,
        HoldCase {
            env: &env,
            robot: "panda",
        },
    )
    .unwrap();
}

#[test]
fn the_ur5_holds_still_after_stop_deactivate_and_a_killed_controller() {
    let _turn = take_turn();
    let env = TestEnv::new("ur5-hold");
    let scenario = write_arm_config(&env, "ur5", "robots/ur5/ur5_robot.urdf");
    dispatch(
        &scenario,
        HoldCase {
            env: &env,
            robot: "ur5",
        },
    )
    .unwrap();
}
