//! The controller against a plant that is not ours: the MuJoCo arm in Python
//! (examples/mujoco-plant/plant.py, on the driver kit in examples/python/)
//! over the iceoryx2 Python bindings, as real processes on real shared memory.
//! The plant resolves its scenario with this build's `pointwise scenario`.
//!
//! Needs `python3` with the PyPI packages `iceoryx2==0.10.0` and `mujoco`
//! (`.ci/run` installs them). Without them every test here prints
//! `SKIPPED: ...` and passes.

mod common;

use common::*;
use pointwise::ipc::{status, ServiceNames, StateObserver, TorqueObserver};
use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Realtime tests share the two cores under SCHED_FIFO: one at a time.
static REALTIME: Mutex<()> = Mutex::new(());

const NO_FIFO: &str = "[realtime]\nfifo_priority = 0\nlock_memory = false\n";

/// Lockstep: the MuJoCo plant's path error may differ from the Rust plant's
/// by at most this much (mm). Measured: ~1e-15 mm (both integrate the same
/// equations with RK4 at 0.1 ms; only rounding differs).
const LOCKSTEP_TOLERANCE_MM: f64 = 1e-6;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn plant_script() -> PathBuf {
    repo().join("examples/mujoco-plant/plant.py")
}

/// `None` when python3 can import iceoryx2 and mujoco, else why not.
fn python_missing() -> Option<String> {
    python_imports_missing("iceoryx2, mujoco")
}

macro_rules! require_python {
    () => {
        if let Some(why) = python_missing() {
            eprintln!(
                "SKIPPED: the MuJoCo plant needs python3 with `pip install iceoryx2==0.10.0 mujoco` ({why})"
            );
            return;
        }
    };
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn the_mjcf_arm_equals_the_rust_model_at_random_states() {
    let _turn = take_turn();
    require_python!();
    let out = Command::new("python3")
        .arg(repo().join("examples/mujoco-plant/crosscheck.py"))
        .arg("--pointwise")
        .arg(pointwise_bin())
        .args(["--states", "1000", "--seed", "7", "--tolerance", "1e-9"])
        .output()
        .unwrap();
    assert_success("crosscheck.py", &out);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("cross-check: {r}");
    assert_eq!(r["states"], 1000);
    assert!(f(&r["max_abs_mass_matrix_diff_kg_m2"]) <= 1e-9, "{r}");
    assert!(f(&r["max_abs_bias_diff_nm"]) <= 1e-9, "{r}");
}

/// The Panda as the MuJoCo plant loads it from its URDF (plant.py's
/// `load_arm_model`: damping off, motors limited to the URDF effort,
/// gravity on) has our chain's mass matrix and bias with gravity at 1000
/// random states, to 1e-9 relative, one motor per chain joint, and our
/// gravity torque as its control holds it at rest.
#[test]
fn the_plants_urdf_panda_equals_our_chain_at_random_states() {
    let _turn = take_turn();
    require_python!();
    let out = Command::new("python3")
        .arg(repo().join("examples/mujoco-plant/crosscheck.py"))
        .arg("--pointwise")
        .arg(pointwise_bin())
        .arg("--model")
        .arg(repo().join("config/robots/panda/panda.urdf"))
        .args(["--tip", "panda_hand_tcp"])
        .args(["--states", "1000", "--seed", "7", "--tolerance", "1e-9"])
        .output()
        .unwrap();
    assert_success("crosscheck.py --model panda.urdf", &out);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("cross-check: {r}");
    assert_eq!(r["states"], 1000);
    assert_eq!(r["joints"], 7);
    assert_eq!(r["motors_match_urdf"], true);
    assert!(f(&r["max_rel_mass_matrix_diff"]) <= 1e-9, "{r}");
    assert!(f(&r["max_rel_bias_diff"]) <= 1e-9, "{r}");
    // Its motors apply our gravity torque as joint torques: the arm stays at rest.
    assert!(r["held_states"].as_u64().unwrap() > 0, "{r}");
    assert!(
        f(&r["max_speed_held_by_gravity_torque_rad_s"]) <= 1e-6,
        "{r}"
    );
}

/// One torque command's used entries (its `joint_count` of them).
fn used_torques(c: &pointwise::ipc::TorqueCommand) -> Vec<f64> {
    c.tau_nm[..(c.joint_count as usize).min(c.tau_nm.len())].to_vec()
}

/// Records every torque command on the robot's service from a thread of its
/// own (iceoryx2 ports stay on the thread that made them), from before the
/// processes start until [`TorqueWatcher::stop`].
struct TorqueWatcher {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Vec<Vec<f64>>>,
}

impl TorqueWatcher {
    fn start(prefix: &str, robot: &str) -> Self {
        let names = ServiceNames::new(prefix, robot);
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut observer = TorqueObserver::open(&names, "test-torque-observer", 4096).unwrap();
            ready_tx.send(()).unwrap();
            let mut torques = Vec::new();
            while !flag.load(Ordering::SeqCst) {
                observer
                    .wait_drain(Duration::from_millis(5), |c| torques.push(used_torques(c)))
                    .unwrap();
            }
            observer.drain(|c| torques.push(used_torques(c))).unwrap();
            torques
        });
        ready_rx.recv().unwrap();
        Self { stop, thread }
    }

    fn stop(self) -> Vec<Vec<f64>> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.join().unwrap()
    }
}

/// Runs `pointwise launch --plant <mujoco>` and `pointwise sim` on one config;
/// returns (launch summary, sim summary, every torque command published).
fn run_against_mujoco(
    env: &TestEnv,
    clock: &str,
    extra: &str,
) -> (serde_json::Value, serde_json::Value, Vec<Vec<f64>>) {
    let cfg = env.config(&format!("{clock}.toml"), clock, extra);
    run_config_against_mujoco(env, &cfg, "scara")
}

/// Runs `pointwise launch --plant <mujoco>` and `pointwise sim` on `cfg`
/// (robot `robot`); returns (launch summary, sim summary, every torque
/// command published).
fn run_config_against_mujoco(
    env: &TestEnv,
    cfg: &std::path::Path,
    robot: &str,
) -> (serde_json::Value, serde_json::Value, Vec<Vec<f64>>) {
    let observer = TorqueWatcher::start(&env.prefix, robot);
    let (mj, rs) = (env.path("mujoco"), env.path("rust"));
    let plant = format!(
        "python3 {} --pointwise {}",
        plant_script().display(),
        pointwise_bin().display()
    );
    let out = Command::new(pointwise_bin())
        .args(["launch", "--plant", &plant, "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(&mj)
        .output()
        .unwrap();
    assert_success("launch --plant mujoco", &out);
    let out = Command::new(pointwise_bin())
        .args(["sim", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(&rs)
        .output()
        .unwrap();
    assert_success("sim", &out);
    let torques = observer.stop();
    (
        read_json(&mj.join("summary.json")),
        read_json(&rs.join("summary.json")),
        torques,
    )
}

/// Every command has the arm's joint count and every entry is finite and
/// inside the bound.
fn assert_within_bounds(torques: &[Vec<f64>], bound: &[f64]) {
    for (i, tau) in torques.iter().enumerate() {
        assert_eq!(tau.len(), bound.len(), "command {i}: joint count");
        for j in 0..bound.len() {
            assert!(
                tau[j].is_finite() && tau[j].abs() <= bound[j],
                "command {i}: tau[{j}] = {} outside ±{}",
                tau[j],
                bound[j]
            );
        }
    }
}

#[test]
fn the_controller_tracks_the_circle_against_the_mujoco_plant_in_lockstep() {
    let _turn = take_turn();
    require_python!();
    let env = TestEnv::new("mujoco-lockstep");
    let (s, o, torques) = run_against_mujoco(&env, "lockstep", NO_FIFO);
    let (max_mj, max_rs) = (f(&s["max_path_error_mm"]), f(&o["max_path_error_mm"]));
    let (mean_mj, mean_rs) = (f(&s["mean_path_error_mm"]), f(&o["mean_path_error_mm"]));
    eprintln!(
        "lockstep path error: MuJoCo max {max_mj} mean {mean_mj} mm; Rust plant max {max_rs} mean {mean_rs} mm"
    );
    assert_eq!(s["steps"], 1982);
    assert!((max_mj - max_rs).abs() <= LOCKSTEP_TOLERANCE_MM, "{s}");
    assert!((mean_mj - mean_rs).abs() <= LOCKSTEP_TOLERANCE_MM, "{s}");
    assert_eq!(s["telemetry_dropped"], 0);
    let p = &s["plant"];
    assert_eq!(p["periods"], 1982, "{p}");
    assert_eq!(p["late_commands"], 0, "{p}");
    assert_eq!(p["watchdog_trips"], 0, "{p}");
    assert_eq!(p["out_of_bounds_commands"], 0, "{p}");
    assert_eq!(torques.len(), 1983, "every state answered once");
    assert_within_bounds(&torques, &[4.0, 2.0]);
}

#[test]
fn the_controller_tracks_the_circle_against_the_mujoco_plant_in_realtime() {
    let _turn = take_turn();
    require_python!();
    let _one_at_a_time = REALTIME.lock().unwrap_or_else(|e| e.into_inner());
    let env = TestEnv::new("mujoco-realtime");
    // The default real-time settings: pinned, SCHED_FIFO when granted.
    let (s, o, torques) = run_against_mujoco(&env, "realtime", "");
    let (max_mj, max_rs) = (f(&s["max_path_error_mm"]), f(&o["max_path_error_mm"]));
    let (mean_mj, mean_rs) = (f(&s["mean_path_error_mm"]), f(&o["mean_path_error_mm"]));
    eprintln!(
        "realtime path error: MuJoCo max {max_mj} mean {mean_mj} mm; Rust plant (offline) max {max_rs} mean {mean_rs} mm; plant {}",
        s["plant"]
    );
    // A Python plant on a shared machine misses deadlines: the same loose
    // bound as the Rust plant's realtime test.
    assert!(max_mj <= 2.0 * max_rs, "{s}");
    assert!(mean_mj <= 2.0 * mean_rs, "{s}");
    assert!(s["samples"].as_u64().unwrap() > 1500, "{s}");
    assert!(torques.len() > 1500, "{} commands", torques.len());
    assert_within_bounds(&torques, &[4.0, 2.0]);
    assert_eq!(s["plant"]["out_of_bounds_commands"], 0);
}

#[test]
fn the_mujoco_plant_brakes_when_the_controller_is_killed() {
    let _turn = take_turn();
    require_python!();
    let _one_at_a_time = REALTIME.lock().unwrap_or_else(|e| e.into_inner());
    let env = TestEnv::new("mujoco-watchdog");
    let extra = "[timing]\nduration_s = 2.0\n[safety]\nsafe_action = \"damping\"\ndamping_nm_s_rad = [2.0, 1.0]\n";
    let cfg = env.config("w.toml", "realtime", extra);
    let report = env.path("plant.json");
    let mut states = StateObserver::open(
        &ServiceNames::new(&env.prefix, "scara"),
        "test-state-observer",
        4096,
    )
    .unwrap();
    let mut plant = Daemon::spawn(
        "mujoco-plant",
        Command::new("python3")
            .arg(plant_script())
            .arg("--pointwise")
            .arg(pointwise_bin())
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
    // Kill the controller once the plant runs under control (state 600).
    let mut seen = Vec::new();
    let start = Instant::now();
    while seen
        .last()
        .is_none_or(|s: &pointwise::ipc::JointState| s.sequence < 600)
    {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the plant never reached state 600"
        );
        states
            .wait_drain(Duration::from_millis(10), |s| seen.push(*s))
            .unwrap();
    }
    controller.signal(libc::SIGKILL);
    drop(controller);
    // Keep draining while the plant runs: what is still queued when its
    // publisher goes away is lost.
    while plant.is_running() {
        assert!(start.elapsed() < Duration::from_secs(60), "the plant hangs");
        states
            .wait_drain(Duration::from_millis(10), |s| seen.push(*s))
            .unwrap();
    }
    assert_success("mujoco-plant", &plant.wait(Duration::from_secs(5)));
    let r = read_json(&report);
    eprintln!("mujoco plant after the controller's SIGKILL: {r}");
    assert_eq!(r["stop_reason"], "end-of-path");
    assert!(r["watchdog_trips"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["watchdog_tripped_at_end"], true, "{r}");
    assert!(r["watchdog_periods"].as_u64().unwrap() > 500, "{r}");
    // The damping brake slows the arm down: joint speed at the end is a
    // small fraction of the speed when the watchdog tripped.
    let first = seen
        .iter()
        .find(|s| s.status_flags & status::FAULT_WATCHDOG != 0)
        .expect("a state with FAULT_WATCHDOG");
    let last = seen.last().unwrap();
    assert_ne!(last.status_flags & status::FAULT_WATCHDOG, 0);
    let speed = |s: &pointwise::ipc::JointState| s.qd_rad_s[0].hypot(s.qd_rad_s[1]);
    eprintln!(
        "joint speed at the trip {} rad/s, at the end {} rad/s",
        speed(first),
        speed(last)
    );
    assert!(speed(last) < 0.2 * speed(first), "{first:?} -> {last:?}");
}

/// The Panda's published torque limits (config/panda.toml), N·m.
const PANDA_LIMITS_NM: [f64; 7] = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];

/// Lockstep: the MuJoCo Panda's tip error may differ from our chain's by
/// at most this much (mm): the same dynamics (checked to 1e-9 relative
/// above), integrated by RK4 at the same step, differ only by rounding.
const PANDA_LOCKSTEP_TOLERANCE_MM: f64 = 1e-6;

/// The 7-joint Panda of config/panda.toml, its URDF loaded by MuJoCo from
/// the resolved scenario (no `--model`), run by `launch --plant` in
/// lockstep: it tracks the circle as our own plant does, every state is
/// answered once, and every command is inside the Panda's limits.
#[test]
fn the_panda_tracks_its_circle_against_the_mujoco_plant_in_lockstep() {
    let _turn = take_turn();
    require_python!();
    let env = TestEnv::new("mujoco-panda-lockstep");
    let cfg = panda_config(&env, "lockstep");
    let (s, o, torques) = run_config_against_mujoco(&env, &cfg, "panda");
    let (max_mj, max_rs) = (f(&s["max_tip_error_mm"]), f(&o["max_tip_error_mm"]));
    let (mean_mj, mean_rs) = (f(&s["mean_tip_error_mm"]), f(&o["mean_tip_error_mm"]));
    eprintln!(
        "Panda lockstep tip error: MuJoCo max {max_mj} mean {mean_mj} mm; our plant max {max_rs} mean {mean_rs} mm"
    );
    assert_eq!(s["joints"], 7, "{s}");
    assert_eq!(s["samples"], 2514, "{s}");
    assert!(
        (max_mj - max_rs).abs() <= PANDA_LOCKSTEP_TOLERANCE_MM,
        "{s}"
    );
    assert!(
        (mean_mj - mean_rs).abs() <= PANDA_LOCKSTEP_TOLERANCE_MM,
        "{s}"
    );
    assert_eq!(s["telemetry_dropped"], 0, "{s}");
    assert_eq!(s["torques_outside_bound"], 0, "{s}");
    assert_eq!(s["out_of_bounds_commands"], 0, "{s}");
    assert_eq!(torques.len(), 2514, "every state answered once");
    assert_within_bounds(&torques, &PANDA_LIMITS_NM);
    // Step by step, the two arms move alike: measured 1.4e-14 rad.
    let (mj, rs) = (
        joint_angles(&env.path("mujoco").join("trace.csv")),
        joint_angles(&env.path("rust").join("trace.csv")),
    );
    assert_eq!(mj.len(), rs.len());
    let worst = mj
        .iter()
        .zip(&rs)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max);
    eprintln!("Panda lockstep: largest joint-angle difference {worst:e} rad");
    assert!(worst <= 1e-9, "joint angles differ by {worst} rad");
}

/// The columns `q1_rad..q7_rad` of an arm trace, one row per step.
fn joint_angles(trace: &std::path::Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(trace).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let columns: Vec<usize> = (1..=7)
        .map(|i| {
            header
                .iter()
                .position(|h| *h == format!("q{i}_rad"))
                .unwrap_or_else(|| panic!("{}: no column q{i}_rad", trace.display()))
        })
        .collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            columns.iter().map(|&c| cells[c].parse().unwrap()).collect()
        })
        .collect()
}

/// The Panda against the MuJoCo plant in real time (pinned, SCHED_FIFO when
/// granted): a Python plant on a shared machine misses a few deadlines, so
/// the mean tip error must stay within twice the offline one, at least 80 %
/// of the steps answered, every command inside the Panda's limits.
#[test]
fn the_panda_tracks_its_circle_against_the_mujoco_plant_in_realtime() {
    let _turn = take_turn();
    require_python!();
    let _one_at_a_time = REALTIME.lock().unwrap_or_else(|e| e.into_inner());
    let env = TestEnv::new("mujoco-panda-realtime");
    let cfg = panda_config(&env, "realtime");
    let (s, o, torques) = run_config_against_mujoco(&env, &cfg, "panda");
    let (mean_mj, mean_rs) = (f(&s["mean_tip_error_mm"]), f(&o["mean_tip_error_mm"]));
    eprintln!(
        "Panda realtime tip error: MuJoCo max {} mean {mean_mj} mm; offline mean {mean_rs} mm; overruns {}",
        s["max_tip_error_mm"], s["overruns"]
    );
    assert!(mean_mj <= 2.0 * mean_rs, "{s}");
    // Most steps are answered, as in `arm_daemons.rs`: a fresh CI clone on
    // 2026-12-25 answered 2313 of 2514 (401 overruns, loop round trip at
    // p99 3.0 ms, the 3 us PD-optimal law's cycle at p99 299 us): the
    // shared host stalled the Python plant, not the loop. A loop that
    // answered every other state would still fail here.
    let samples = s["samples"].as_u64().unwrap();
    assert!(
        samples * 5 >= 2514 * 4,
        "answered {samples} of 2514 steps, fewer than 80 %: {s}"
    );
    assert!(torques.len() * 5 >= 2514 * 4, "{} commands", torques.len());
    assert_within_bounds(&torques, &PANDA_LIMITS_NM);
    assert_eq!(s["torques_outside_bound"], 0, "{s}");
    assert_eq!(s["out_of_bounds_commands"], 0, "{s}");
}
