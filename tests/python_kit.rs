//! The Python driver kit (examples/python/pointwise_driver) without MuJoCo:
//! its own tests, and its smallest plant (examples/python/inertia_plant.py)
//! against the real controller over real shared memory.
//!
//! Needs `python3` (3.9 or newer); the plant tests also the PyPI package
//! `iceoryx2==0.10.0` (`.ci/run` installs it). Without them the tests print
//! `SKIPPED: ...` and pass.

mod common;

use common::*;
use pointwise::ipc::{status, JointState, ServiceNames, StateObserver};
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

const NO_FIFO: &str = "[realtime]\nfifo_priority = 0\nlock_memory = false\n";

/// The inertias the plant is started with (kg·m²).
const INERTIA: [f64; 2] = [0.6, 0.1];

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn plant_script() -> PathBuf {
    repo().join("examples/python/inertia_plant.py")
}

/// `None` when python3 runs `code`, else why not.
fn python_lacks(code: &str) -> Option<String> {
    match Command::new("python3").args(["-c", code]).output() {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(String::from_utf8_lossy(&o.stderr).trim().to_owned()),
        Err(e) => Some(format!("python3: {e}")),
    }
}

macro_rules! require_python {
    ($code:expr, $what:expr) => {
        if let Some(why) = python_lacks($code) {
            eprintln!("SKIPPED: the Python driver kit needs {} ({why})", $what);
            return;
        }
    };
}

/// The plant's command line (for `launch --plant` or alone).
fn plant_words() -> Vec<String> {
    vec![
        "python3".into(),
        plant_script().display().to_string(),
        "--pointwise".into(),
        pointwise_bin().display().to_string(),
        "--inertia-kg-m2".into(),
        format!("{},{}", INERTIA[0], INERTIA[1]),
    ]
}

#[test]
fn the_kit_s_own_tests_pass() {
    let _turn = take_turn();
    require_python!(
        "import sys; assert sys.version_info >= (3, 9)",
        "python3 >= 3.9"
    );
    let out = Command::new("python3")
        .arg(repo().join("examples/python/test_pointwise_driver.py"))
        .env("POINTWISE_BIN", pointwise_bin())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{err}");
    assert_success("test_pointwise_driver.py", &out);
    assert!(err.contains("\nOK"), "{err}");
}

/// One row of trace.csv: the state the controller used at step k and the torque it answered with.
struct Row {
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
}

/// The header and rows of a trace of `n` joints whose columns are named
/// `q{i}{units[0]}`, `qd{i}{units[1]}`, `tau{i}{units[2]}` (the SCARA's
/// without units, an arm's `_rad`, `_rad_s`, `_nm`); every cell a number.
fn read_trace(path: &std::path::Path, n: usize, units: [&str; 3]) -> (String, Vec<Row>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_owned();
    let columns: Vec<&str> = header.split(',').collect();
    let find = |name: String| {
        columns
            .iter()
            .position(|c| *c == name)
            .unwrap_or_else(|| panic!("no column {name} in {header}"))
    };
    let pick = |v: &[f64], stem: &str, unit: &str| -> Vec<f64> {
        (1..=n)
            .map(|i| v[find(format!("{stem}{i}{unit}"))])
            .collect()
    };
    let rows = lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(v.len(), columns.len(), "{l}");
            Row {
                q: pick(&v, "q", units[0]),
                qd: pick(&v, "qd", units[1]),
                tau: pick(&v, "tau", units[2]),
            }
        })
        .collect();
    (header, rows)
}

/// Every state k + 1 is state k integrated for one period under the torque
/// answering k: ten semi-implicit Euler steps of 0.1 ms per joint, the same
/// floating point operations as the plant, so the same bits.
fn assert_integrated_by_the_inertias(rows: &[Row], inertia: &[f64]) {
    let h = 0.001 / 10.0;
    for (k, w) in rows.windows(2).enumerate() {
        let (mut q, mut qd) = (w[0].q.clone(), w[0].qd.clone());
        for _ in 0..10 {
            for i in 0..inertia.len() {
                qd[i] += w[0].tau[i] / inertia[i] * h;
                q[i] += qd[i] * h;
            }
        }
        assert_eq!(
            (&q, &qd),
            (&w[1].q, &w[1].qd),
            "state {} from state {k}",
            k + 1
        );
    }
}

#[test]
fn the_inertia_plant_applies_each_answer_for_exactly_one_period_in_lockstep() {
    let _turn = take_turn();
    require_python!("import iceoryx2", "`pip install iceoryx2==0.10.0`");
    let env = TestEnv::new("kit-lockstep");
    let cfg = env.config("l.toml", "lockstep", NO_FIFO);
    let out_dir = env.path("run");
    let out = Command::new(pointwise_bin())
        .args(["launch", "--plant", &plant_words().join(" "), "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_success("launch --plant inertia_plant.py", &out);
    let s = read_json(&out_dir.join("summary.json"));
    eprintln!(
        "inertia plant, lockstep: path error max {} mean {} mm; plant {}",
        s["max_path_error_mm"], s["mean_path_error_mm"], s["plant"]
    );
    assert_eq!(s["steps"], 1982);
    let p = &s["plant"];
    assert_eq!(p["periods"], 1982, "{p}");
    assert_eq!(p["states_published"], 1983, "{p}");
    assert_eq!(p["stop_reason"], "end-of-path", "{p}");
    assert_eq!(p["late_commands"], 0, "{p}");
    assert_eq!(p["watchdog_trips"], 0, "{p}");
    assert_eq!(p["out_of_bounds_commands"], 0, "{p}");

    let (header, rows) = read_trace(&out_dir.join("trace.csv"), 2, ["", "", ""]);
    assert_eq!(
        header,
        "t,xd,yd,x,y,ex,ey,q1,q2,qd1,qd2,tau1,tau2,kv1,kv2,kp1,kp2,qp_iterations"
    );
    assert_eq!(rows.len(), 1983);
    assert_integrated_by_the_inertias(&rows, &INERTIA);
    for r in &rows {
        assert!(r.tau[0].abs() <= 4.0 && r.tau[1].abs() <= 2.0);
    }
    // The resolved initial state: the tip starts on the path's start.
    let (q, l1, l2) = (&rows[0].q, 0.4, 0.3);
    let tip = [
        l1 * q[0].cos() + l2 * (q[0] + q[1]).cos(),
        l1 * q[0].sin() + l2 * (q[0] + q[1]).sin(),
    ];
    assert!((tip[0] - 0.48).abs() < 1e-12 && (tip[1] - 0.13).abs() < 1e-12);
    assert_eq!(rows[0].qd, [0.0, 0.0]);
    // Not the controller's model, yet it stays near the path (measured 5.8 mm).
    assert!(s["max_path_error_mm"].as_f64().unwrap() < 20.0, "{s}");
}

/// The inertias the plant defaults to for `joints` joints, read from the
/// script itself.
fn default_inertia(joints: usize) -> Vec<f64> {
    let code = format!(
        "import sys; sys.path.insert(0, sys.argv[1]); import inertia_plant; \
         print(','.join(repr(v) for v in inertia_plant.DEFAULT_INERTIA_KG_M2[{joints}]))"
    );
    let out = Command::new("python3")
        .args(["-c", &code])
        .arg(repo().join("examples/python"))
        .output()
        .unwrap();
    assert_success("inertia_plant.DEFAULT_INERTIA_KG_M2", &out);
    let text = String::from_utf8(out.stdout).unwrap();
    text.trim().split(',').map(|v| v.parse().unwrap()).collect()
}

/// The same plant on the Panda's seven joints with its default inertias: the
/// contract on another joint count, not the Panda's dynamics (no gravity, no
/// coupling), so the controller's model is wrong for it.
#[test]
fn the_inertia_plant_runs_the_panda_s_seven_joints_to_the_end_in_lockstep() {
    let _turn = take_turn();
    require_python!("import iceoryx2", "`pip install iceoryx2==0.10.0`");
    let env = TestEnv::new("kit-panda");
    let cfg = panda_config(&env, "lockstep");
    let out_dir = env.path("run");
    let plant = plant_words()[..4].join(" "); // without --inertia-kg-m2
    let out = Command::new(pointwise_bin())
        .args(["launch", "--plant", &plant, "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "launch --plant inertia_plant.py on the Panda:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = read_json(&out_dir.join("summary.json"));
    eprintln!(
        "inertia plant on the Panda, lockstep: tip error max {} mean {} mm",
        s["max_tip_error_mm"], s["mean_tip_error_mm"]
    );
    assert_eq!(s["joints"], 7);
    assert_eq!(s["samples"], 2514);
    assert_eq!(s["states_published"], 2514, "{s}");
    assert_eq!(s["tracking_lost"], false, "{s}");
    assert_eq!(s["torques_outside_bound"], 0, "{s}");
    assert_eq!(s["out_of_bounds_commands"], 0, "{s}");
    let bound = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
    assert_eq!(s["torque_bound_nm"], serde_json::json!(bound));

    let (header, rows) = read_trace(&out_dir.join("trace.csv"), 7, ["_rad", "_rad_s", "_nm"]);
    assert!(!header.contains("q8_rad"), "{header}");
    assert_eq!(rows.len(), 2514);
    for (k, r) in rows.iter().enumerate() {
        assert!(
            r.q.iter().chain(&r.qd).chain(&r.tau).all(|v| v.is_finite()),
            "row {k}"
        );
        assert!(
            r.tau.iter().zip(bound).all(|(t, b)| t.abs() <= b),
            "row {k}: {:?}",
            r.tau
        );
    }
    assert_integrated_by_the_inertias(&rows, &default_inertia(7));
}

#[test]
fn the_inertia_plant_brakes_when_the_controller_is_killed() {
    let _turn = take_turn();
    require_python!("import iceoryx2", "`pip install iceoryx2==0.10.0`");
    let env = TestEnv::new("kit-watchdog");
    // The default real-time settings (pinned, SCHED_FIFO when granted): without
    // them a Python loop on a busy machine misses deadlines and trips early.
    let extra = "[timing]\nduration_s = 2.0\n[safety]\nsafe_action = \"damping\"\ndamping_nm_s_rad = [2.0, 1.0]\n";
    let cfg = env.config("w.toml", "realtime", extra);
    let report = env.path("plant.json");
    let mut states = StateObserver::open(
        &ServiceNames::new(&env.prefix, "scara"),
        "test-state-observer",
        4096,
    )
    .unwrap();
    let words = plant_words();
    let mut plant = Daemon::spawn(
        "inertia-plant",
        Command::new(&words[0])
            .args(&words[1..])
            .arg("--config")
            .arg(&cfg)
            .arg("--report")
            .arg(&report),
    );
    let controller = Daemon::spawn(
        "controller",
        Command::new(pointwise_bin())
            .args(["controller", "--hold", "--config"])
            .arg(&cfg),
    );
    let mut seen: Vec<JointState> = Vec::new();
    let start = Instant::now();
    while seen.last().is_none_or(|s| s.sequence < 600) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the plant never reached state 600"
        );
        states
            .wait_drain(Duration::from_millis(10), |s| seen.push(*s))
            .unwrap();
    }
    let killed_at = seen.len();
    controller.signal(libc::SIGKILL);
    drop(controller);
    while plant.is_running() {
        assert!(start.elapsed() < Duration::from_secs(60), "the plant hangs");
        states
            .wait_drain(Duration::from_millis(10), |s| seen.push(*s))
            .unwrap();
    }
    assert_success("inertia-plant", &plant.wait(Duration::from_secs(5)));
    let r = read_json(&report);
    eprintln!("inertia plant after the controller's SIGKILL: {r}");
    assert_eq!(r["stop_reason"], "end-of-path");
    assert!(r["watchdog_trips"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["watchdog_tripped_at_end"], true, "{r}");
    assert!(r["watchdog_periods"].as_u64().unwrap() > 500, "{r}");
    let first = killed_at
        + seen[killed_at..]
            .iter()
            .position(|s| s.status_flags & status::FAULT_WATCHDOG != 0)
            .expect("a state with FAULT_WATCHDOG after the kill");
    assert!(
        seen[first..]
            .iter()
            .all(|s| s.status_flags & status::FAULT_WATCHDOG != 0),
        "the flag stays set once commands stopped"
    );
    // The damping brake: q̇ decays as exp(-D t / I), time constants 0.3 s and 0.1 s.
    let speed = |s: &JointState| s.qd_rad_s[0].hypot(s.qd_rad_s[1]);
    let last = seen.last().unwrap();
    eprintln!(
        "joint speed at the trip {} rad/s, at the end {} rad/s",
        speed(&seen[first]),
        speed(last)
    );
    assert!(
        speed(last) < 0.2 * speed(&seen[first]),
        "{:?} -> {last:?}",
        seen[first]
    );
}

/// The kit's control client against the real controller: a status request
/// is answered, and one of another layout version is refused with the
/// controller's own version (it used to get no answer at all).
#[test]
fn the_kit_s_control_client_gets_a_status_and_a_refusal_of_another_layout() {
    let _turn = take_turn();
    require_python!("import iceoryx2", "`pip install iceoryx2==0.10.0`");
    let env = TestEnv::new("kit-control");
    let cfg = env.config("c.toml", "realtime", NO_FIFO);
    let controller = spawn_controller(&cfg, &env.path("c.json"), true);
    let script = r#"
import sys, time
sys.path.insert(0, sys.argv[1])
from pointwise_driver import DriverError, load_scenario
from pointwise_driver.control import ControlClient
from pointwise_driver.messages import REQUEST_STATUS, control_request
s = load_scenario(sys.argv[2], sys.argv[3])
deadline = time.monotonic() + 10
while True:
    try:
        client = ControlClient(s.services["control"], "test-kit-control-client")
        break
    except Exception:
        if time.monotonic() > deadline:
            raise
        time.sleep(0.05)
r = client.call(control_request(REQUEST_STATUS, s.robot))
print("status", r.outcome, r.layout_version, r.server_pid)
old = control_request(REQUEST_STATUS, s.robot)
old.layout_version = 1
try:
    client.call(old)
    print("answered")
except DriverError as e:
    print("refused:", e)
"#;
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(repo().join("examples/python"))
        .arg(pointwise_bin())
        .arg(&cfg)
        .output()
        .unwrap();
    let pid = controller.pid().to_string();
    drop(controller);
    assert_success("the kit's control client", &out);
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines();
    let status: Vec<&str> = lines.next().unwrap_or("").split(' ').collect();
    assert_eq!(status, ["status", "0", "2", pid.as_str()], "{text}");
    let refusal = lines.next().unwrap_or("");
    assert!(
        refusal.starts_with("refused: ")
            && refusal.ends_with(
                "speaks layout version 2: unsupported layout version 1: this server speaks 2"
            ),
        "{text}"
    );
}
