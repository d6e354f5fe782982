//! The driver runner's plant watchdog, with the real `plant-sim` and
//! `pointwise controller` processes over real shared memory: the safe action
//! when commands stop, the fault flag, recovery, and lockstep's waiting.

mod common;

use common::*;
use pointwise::ipc::{status, JointState, ServiceNames, StateObserver};
use pointwise::model::{Joint2, Scara, ScaraParams};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

const NO_FIFO: &str = "[realtime]\nfifo_priority = 0\nlock_memory = false\n";

fn speed(s: &JointState) -> f64 {
    s.qd_rad_s[0].hypot(s.qd_rad_s[1])
}

/// Kinetic energy of the paper's arm in state `s` (J).
fn energy(s: &JointState) -> f64 {
    let arm = Scara::new(ScaraParams::PAPER).unwrap();
    arm.kinetic_energy(
        &Joint2::from(s.positions::<2>()),
        &Joint2::from(s.velocities::<2>()),
    )
}

struct Run {
    report: serde_json::Value,
    states: Vec<JointState>,
}

/// Realtime tests share the two cores under SCHED_FIFO: one at a time.
static REALTIME: Mutex<()> = Mutex::new(());

/// Drains `observer` into `states` until `done` holds for the newest state
/// (or panics after `timeout`).
fn wait_for(
    observer: &mut StateObserver,
    states: &mut Vec<JointState>,
    timeout: Duration,
    done: impl Fn(&JointState) -> bool,
) {
    let start = Instant::now();
    loop {
        observer
            .wait_drain(Duration::from_millis(10), |s| states.push(*s))
            .unwrap();
        if states.last().is_some_and(&done) {
            return;
        }
        assert!(start.elapsed() < timeout, "the plant never got there");
    }
}

/// A realtime plant-sim of `duration_s` under the default real-time settings;
/// a controller killed with SIGKILL once state `kill_at` was published, and
/// (optionally) a second one started `restart_after` faulted states later.
fn kill_the_controller(
    name: &str,
    safety: &str,
    duration_s: f64,
    kill_at: u64,
    restart_after: Option<u64>,
) -> Run {
    let _one_at_a_time = REALTIME.lock().unwrap_or_else(|e| e.into_inner());
    let env = TestEnv::new(name);
    let extra = format!("[timing]\nduration_s = {duration_s}\n[safety]\n{safety}\n");
    let cfg = env.config("w.toml", "realtime", &extra);
    let mut observer = StateObserver::open(
        &ServiceNames::new(&env.prefix, "scara"),
        "test-states",
        4096,
    )
    .unwrap();
    let report = env.path("plant.json");
    let mut plant = spawn_plant(&cfg, Some(&report));
    let controller = |label| {
        Daemon::spawn(
            label,
            Command::new(pointwise_bin())
                .args(["controller", "--hold", "--config"])
                .arg(&cfg),
        )
    };
    let mut states = Vec::new();
    let first = controller("controller");
    let patience = Duration::from_secs(20);
    wait_for(&mut observer, &mut states, patience, |s| {
        s.sequence >= kill_at
    });
    first.signal(libc::SIGKILL);
    drop(first);
    let second = restart_after.map(|n| {
        wait_for(&mut observer, &mut states, patience, |s| {
            s.status_flags & status::FAULT_WATCHDOG != 0 && s.sequence >= kill_at + n
        });
        controller("second controller")
    });
    // Keep draining while the plant runs: what is still queued when its
    // publisher goes away is lost.
    let start = Instant::now();
    while plant.is_running() {
        assert!(start.elapsed() < Duration::from_secs(30), "plant-sim hangs");
        observer
            .wait_drain(Duration::from_millis(10), |s| states.push(*s))
            .unwrap();
    }
    assert_success("plant-sim", &plant.wait(Duration::from_secs(5)));
    drop(second);
    Run {
        report: read_json(&report),
        states,
    }
}

#[test]
fn a_killed_controller_trips_the_watchdog_within_the_timeout_and_a_new_one_clears_it() {
    let _turn = take_turn();
    let run = kill_the_controller(
        "wd-recover",
        "command_timeout_periods = 3\nsafe_action = \"zero-torque\"",
        2.5,
        700,
        Some(500),
    );
    let r = &run.report;
    eprintln!("plant report: {r}");
    assert_eq!(r["stop_reason"], "end-of-path");
    assert!(r["watchdog_trips"].as_u64().unwrap() >= 1, "{r}");
    assert!(r["watchdog_recoveries"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["watchdog_tripped_at_end"], false, "{r}");
    // Time from the last fresh command to the safe torque: the timeout
    // (3 periods) plus at most one period to the next deadline. A loaded
    // machine adds trips of its own (a stalled controller or plant) with
    // longer times, so the median is held to the bound and the worst printed.
    let to_safe = &r["watchdog_time_to_safe_ns"];
    let (median_ms, max_ms) = (
        to_safe["p50"].as_f64().unwrap() / 1e6,
        to_safe["max"].as_f64().unwrap() / 1e6,
    );
    eprintln!(
        "time to the safe state: median {median_ms:.3} ms, max {max_ms:.3} ms over {} trips (SCHED_FIFO {})",
        to_safe["count"], r["sched_fifo"]
    );
    let limit_ms = if r["sched_fifo"] == true { 10.0 } else { 100.0 };
    assert!(median_ms <= limit_ms, "{r}");
    assert_eq!(r["out_of_bounds_commands"], 0);
    // The fault is published while it lasts, and cleared on the wire when
    // the second controller takes over.
    let flagged = |s: &JointState| s.status_flags & status::FAULT_WATCHDOG != 0;
    let faulted = run.states.iter().filter(|s| flagged(s)).count();
    assert!(faulted > 100, "{faulted} states carried FAULT_WATCHDOG");
    let first_fault = run.states.iter().position(flagged).unwrap();
    assert!(
        run.states[first_fault..].iter().any(|s| !flagged(s)),
        "FAULT_WATCHDOG never cleared"
    );
}

#[test]
fn the_damping_brake_stops_the_arm_after_the_controller_dies() {
    let _turn = take_turn();
    let run = kill_the_controller(
        "wd-damping",
        "safe_action = \"damping\"\ndamping_nm_s_rad = [2.0, 1.0]",
        2.0,
        600,
        None,
    );
    let r = &run.report;
    assert_eq!(r["watchdog_tripped_at_end"], true, "{r}");
    // The trip the kill at state 600 causes. A controller slow to start on
    // a loaded host can let the plant trip before its first answer too (a
    // fresh CI clone, 2026-12-25: a trip at state 7, the arm nearly at
    // rest), which is not the one this test is about.
    let first = run
        .states
        .iter()
        .find(|s| s.sequence >= 600 && s.status_flags & status::FAULT_WATCHDOG != 0)
        .expect("a state with FAULT_WATCHDOG after the kill");
    let last = run.states.last().unwrap();
    eprintln!(
        "joint speed {} rad/s at the trip, {} rad/s at the end",
        speed(first),
        speed(last)
    );
    assert!(speed(first) > 0.1, "{first:?}");
    assert!(speed(last) < 0.05 * speed(first), "{last:?}");
}

#[test]
fn zero_torque_lets_the_arm_coast_and_explicit_reset_latches_the_fault() {
    let _turn = take_turn();
    let run = kill_the_controller(
        "wd-latch",
        "safe_action = \"zero-torque\"\nrecovery = \"explicit-reset\"",
        2.0,
        600,
        Some(300),
    );
    let r = &run.report;
    eprintln!("plant report: {r}");
    assert_eq!(r["watchdog_tripped_at_end"], true, "{r}");
    assert_eq!(r["watchdog_recoveries"], 0, "{r}");
    assert_ne!(
        run.states.last().unwrap().status_flags & status::FAULT_WATCHDOG,
        0
    );
    // Zero torque and no friction: the arm coasts and keeps its kinetic
    // energy (the joint speeds themselves change with the configuration).
    let first = run
        .states
        .iter()
        .find(|s| s.status_flags & status::FAULT_WATCHDOG != 0)
        .unwrap();
    let last = run.states.last().unwrap();
    eprintln!(
        "kinetic energy {} J at the trip, {} J at the end",
        energy(first),
        energy(last)
    );
    let drift = (energy(last) - energy(first)).abs();
    assert!(drift <= 1e-6 * energy(first), "{first:?} -> {last:?}");
}

#[test]
fn lockstep_waits_for_a_stopped_controller_without_tripping() {
    let _turn = take_turn();
    let env = TestEnv::new("wd-lockstep");
    let extra = format!("{NO_FIFO}[timing]\nduration_s = 4.0\n");
    let cfg = env.config("l.toml", "lockstep", &extra);
    let report = env.path("plant.json");
    let plant = spawn_plant(&cfg, Some(&report));
    // The plant waits at state 0 for a controller that comes late ...
    std::thread::sleep(Duration::from_millis(300));
    let controller = Daemon::spawn(
        "controller",
        Command::new(pointwise_bin())
            .args(["controller", "--config"])
            .arg(&cfg),
    );
    // ... and again while the controller is frozen mid-run.
    std::thread::sleep(Duration::from_millis(150));
    controller.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(300));
    controller.signal(libc::SIGCONT);
    assert_success("plant-sim", &plant.wait(Duration::from_secs(30)));
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
    let r = read_json(&report);
    assert_eq!(r["periods"], 4000, "{r}");
    assert_eq!(r["watchdog_trips"], 0, "{r}");
    assert_eq!(r["watchdog_periods"], 0, "{r}");
    assert_eq!(r["late_commands"], 0, "{r}");
}
