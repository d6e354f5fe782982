//! Fault injection with the real controller daemon over real shared memory.
//! The test process itself plays a misbehaving plant (NaN, jumps, stale and
//! out-of-limit states) through the library's plant ports, or freezes and kills
//! the real plant-sim, and checks every torque command the controller sent.

mod common;

use common::*;
use pointwise::ipc::{
    mode, monotonic_ns, JointState, PlantPorts, ServiceNames, TorqueCommand, TorqueObserver,
};
use std::process::Command;
use std::time::{Duration, Instant};

const NO_FIFO: &str = "[realtime]\nfifo_priority = 0\nlock_memory = false\n";
/// The paper scenario's start: at rest on (480, 130) mm.
const Q0: [f64; 2] = [-0.383_054_244_670_802_2, 1.582_046_564_113_100_5];

fn names(env: &TestEnv) -> ServiceNames {
    ServiceNames::new(&env.prefix, "scara")
}

/// Publishes one state (again every 100 ms, as a plant does, until a
/// controller that attached late sees it) and returns the first command that
/// answers it. (A realtime controller may answer the same state again later,
/// with the safe action once no newer state came for the state timeout; a
/// stalled test thread must not take that for the answer.)
fn exchange(
    plant: &mut PlantPorts,
    seq: u64,
    q: [f64; 2],
    qd: [f64; 2],
    age_ns: u64,
) -> TorqueCommand {
    exchange_flagged(plant, seq, q, qd, age_ns, 0)
}

/// [`exchange`] with the driver's `status_flags` set on the state.
fn exchange_flagged(
    plant: &mut PlantPorts,
    seq: u64,
    q: [f64; 2],
    qd: [f64; 2],
    age_ns: u64,
    status_flags: u32,
) -> TorqueCommand {
    let start = Instant::now();
    loop {
        let mut s = JointState::new(seq, seq * 1_000_000, q, qd);
        s.status_flags = status_flags;
        s.publish_time_ns = monotonic_ns() - age_ns;
        plant.publish_state(&s).unwrap();
        let sent = Instant::now();
        while sent.elapsed() < Duration::from_millis(100) {
            let mut answer = None;
            plant
                .drain_torque(|c| {
                    if c.state_sequence == seq && answer.is_none() {
                        answer = Some(*c);
                    }
                })
                .unwrap();
            if let Some(c) = answer {
                return c;
            }
            std::thread::sleep(Duration::from_micros(100));
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no answer to state {seq}"
        );
    }
}

fn safe(c: &TorqueCommand) -> bool {
    c.mode_flags & mode::SAFE_STOP != 0 && c.mode_flags & mode::ACTIVE == 0
}

#[test]
fn bad_states_are_answered_with_the_safe_action_and_control_resumes() {
    let _turn = take_turn();
    let env = TestEnv::new("badstates");
    let cfg = env.config(
        "c.toml",
        "lockstep",
        &format!("{NO_FIFO}[safety]\nsafe_action = \"damping\"\n"),
    );
    let report = env.path("controller.json");
    let controller = spawn_controller(&cfg, &report, true);
    let mut plant = PlantPorts::open(&names(&env), "test-plant", 2).unwrap();
    let mut observer = TorqueObserver::open(&names(&env), "test-observer", 4096).unwrap();
    let mut answers = Vec::new();
    let rest = [0.0, 0.0];
    for k in 0..10 {
        answers.push(exchange(&mut plant, k, Q0, rest, 0));
    }
    assert!(
        answers.iter().all(|c| c.mode_flags & mode::ACTIVE != 0),
        "{answers:?}"
    );
    let cases: [(u64, [f64; 2], [f64; 2], bool); 10] = [
        (10, [f64::NAN, Q0[1]], rest, true),  // non-finite angle
        (11, Q0, rest, false),                // valid again: recovered
        (12, Q0, [f64::INFINITY, 0.0], true), // non-finite rate
        (13, [Q0[0], 3.2], rest, true),       // joint 2 beyond its limit
        (14, Q0, [0.0, 25.0], true),          // joint 2 too fast
        (15, Q0, rest, false),
        (7, Q0, rest, true),            // sequence went backwards
        (1000, Q0, rest, true),         // sequence jumped ahead
        (1001, Q0, rest, false),        // consecutive again: accepted
        (1002, Q0, [3.0, -3.0], false), // moving, valid
    ];
    for (seq, q, qd, must_be_safe) in cases {
        let c = exchange(&mut plant, seq, q, qd, 0);
        assert_eq!(
            safe(&c),
            must_be_safe,
            "state {seq} {q:?} {qd:?} answered {c:?}"
        );
        if must_be_safe && qd[0].is_finite() && qd[1].abs() < 20.0 && q[0].is_finite() {
            // Damping brake on a finite rate: -D qd, clipped.
            assert_eq!(
                c.torques::<2>(),
                [-0.5 * qd[0], -0.2 * qd[1]],
                "state {seq}"
            );
        }
        answers.push(c);
    }
    // Drain while the controller runs: what is still queued when its
    // publisher goes away is lost.
    let mut seen = Vec::new();
    observer.drain(|c| seen.push(*c)).unwrap();
    controller.signal(libc::SIGINT);
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
    assert!(
        seen.len() >= answers.len(),
        "observer saw {} of {}",
        seen.len(),
        answers.len()
    );
    assert_bounded(&seen);
    let r = read_json(&report);
    assert_eq!(r["state_faults"], 6, "{r}");
    assert_eq!(r["out_of_sequence_states"], 2, "{r}");
}

#[test]
fn the_damping_brake_never_uses_a_refused_reading_and_a_flagged_sensor_is_refused() {
    let _turn = take_turn();
    let env = TestEnv::new("brake");
    let cfg = env.config(
        "c.toml",
        "lockstep",
        &format!("{NO_FIFO}[safety]\nsafe_action = \"damping\"\n"),
    );
    let report = env.path("controller.json");
    let controller = spawn_controller(&cfg, &report, true);
    let mut plant = PlantPorts::open(&names(&env), "test-plant", 2).unwrap();
    for k in 0..5 {
        assert!(!safe(&exchange(&mut plant, k, Q0, [0.0; 2], 0)));
    }
    // Admitted while moving slowly, then one bogus reading of q̇1 = 25 rad/s.
    let moving = [0.48, -0.5];
    assert!(!safe(&exchange(&mut plant, 5, Q0, moving, 0)));
    let c = exchange(&mut plant, 6, Q0, [25.0, -0.5], 0);
    assert!(safe(&c), "the bogus reading was controlled: {c:?}");
    assert_eq!(
        c.torques::<2>(),
        [-0.5 * moving[0], -0.2 * moving[1]],
        "the brake uses the last admitted rates, not the refused ones"
    );
    // A finite reading the driver itself flags as faulty is not controlled.
    let c = exchange_flagged(
        &mut plant,
        7,
        Q0,
        moving,
        0,
        pointwise::ipc::status::FAULT_SENSOR,
    );
    assert!(safe(&c), "a FAULT_SENSOR reading was controlled: {c:?}");
    assert_eq!(c.torques::<2>(), [-0.5 * moving[0], -0.2 * moving[1]]);
    // The driver's own watchdog flag is no reason to stop controlling: the
    // controller's commands are what clears it.
    let c = exchange_flagged(
        &mut plant,
        8,
        Q0,
        moving,
        0,
        pointwise::ipc::status::FAULT_WATCHDOG,
    );
    assert!(!safe(&c), "{c:?}");
    // Refused long after the last admitted state: zero torque.
    let c = exchange(&mut plant, 20, Q0, [f64::NAN, 0.0], 0);
    assert!(safe(&c) && c.torques::<2>() == [0.0, 0.0], "{c:?}");
    controller.signal(libc::SIGINT);
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
    let r = read_json(&report);
    assert_eq!(r["state_faults"], 3, "{r}");
}

#[test]
fn a_foreign_layout_is_dropped_and_counted_and_both_daemons_keep_running() {
    let _turn = take_turn();
    let env = TestEnv::new("foreign");
    let cfg = env.config(
        "c.toml",
        "lockstep",
        &format!("{NO_FIFO}[timing]\nduration_s = 0.01\n"),
    );
    // The controller meets a JointState of layout version 1, one of another
    // arm (3 joints), then good ones.
    let report = env.path("controller.json");
    let controller = spawn_controller(&cfg, &report, true);
    let mut plant = PlantPorts::open(&names(&env), "test-plant", 2).unwrap();
    for k in 0..3 {
        assert!(!safe(&exchange(&mut plant, k, Q0, [0.0; 2], 0)));
    }
    let mut foreign = JointState::new(3, 3_000_000, Q0, [0.0; 2]);
    foreign.layout_version = 1;
    foreign.publish_time_ns = monotonic_ns();
    plant.publish_state(&foreign).unwrap();
    let mut other_arm = JointState::new(3, 3_000_000, [Q0[0], Q0[1], 0.0], [0.0; 3]);
    other_arm.publish_time_ns = monotonic_ns();
    plant.publish_state(&other_arm).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let mut answered_foreign = false;
    plant
        .drain_torque(|c| answered_foreign |= c.state_sequence == 3)
        .unwrap();
    assert!(!answered_foreign, "a foreign state was answered");
    for k in 3..6 {
        assert!(
            !safe(&exchange(&mut plant, k, Q0, [0.0; 2], 0)),
            "state {k}"
        );
    }
    controller.signal(libc::SIGINT);
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
    let r = read_json(&report);
    assert_eq!(r["refused_messages"], 2, "{r}");
    drop(plant);

    // plant-sim meets a TorqueCommand of layout version 0, then good ones.
    let plant_report = env.path("plant.json");
    let plant_sim = spawn_plant(&cfg, Some(&plant_report));
    let mut ctrl =
        pointwise::ipc::ControllerPorts::open(&names(&env), "test-controller", 2).unwrap();
    let mut seq = 0;
    let mut answered = 0u64;
    let deadline = Instant::now() + Duration::from_secs(10);
    while answered <= 10 && Instant::now() < deadline {
        let Some(state) = ctrl.wait_state(Duration::from_millis(100)).unwrap() else {
            continue;
        };
        if state.sequence < answered {
            continue; // a re-send already answered
        }
        if state.sequence == 4 && seq < 10 {
            seq += 1;
            let mut bad = TorqueCommand::scara(seq, mode::ACTIVE, &state, Default::default());
            bad.layout_version = 0;
            bad.tau_nm = pointwise::ipc::messages::padded([3.0, -1.0]);
            ctrl.publish_torque(&bad).unwrap();
            // A command for a 7-joint arm: refused as well, never applied.
            let mut wide = bad;
            wide.layout_version = pointwise::ipc::LAYOUT_VERSION;
            wide.joint_count = 7;
            wide.tau_nm = [100.0; 8];
            wide.tau_nm[7] = 0.0;
            ctrl.publish_torque(&wide).unwrap();
            seq = 10;
        }
        seq += 1;
        let cmd = TorqueCommand::scara(seq, mode::ACTIVE, &state, Default::default());
        ctrl.publish_torque(&cmd).unwrap();
        answered = state.sequence + 1;
    }
    assert_success("plant-sim", &plant_sim.wait(Duration::from_secs(10)));
    let r = read_json(&plant_report);
    assert_eq!(r["refused_messages"], 2, "{r}");
    assert_eq!(
        r["out_of_bounds_commands"], 0,
        "the wide command was never bounded: {r}"
    );
    assert_eq!(r["stop_reason"], "end-of-path", "{r}");
    assert_eq!(r["states_published"], 11, "{r}");
}

#[test]
fn explicit_reset_latches_the_safe_action_until_restart() {
    let _turn = take_turn();
    let env = TestEnv::new("latch");
    let cfg = env.config(
        "c.toml",
        "lockstep",
        &format!("{NO_FIFO}[safety]\nrecovery = \"explicit-reset\"\n"),
    );
    let report = env.path("controller.json");
    let controller = spawn_controller(&cfg, &report, true);
    let mut plant = PlantPorts::open(&names(&env), "test-plant", 2).unwrap();
    let mut telemetry =
        pointwise::ipc::TelemetrySubscriber::open(&names(&env), "test-telemetry", 4096).unwrap();
    assert!(!safe(&exchange(&mut plant, 0, Q0, [0.0; 2], 0)));
    assert!(safe(&exchange(
        &mut plant,
        1,
        [Q0[0], f64::NAN],
        [0.0; 2],
        0
    )));
    // Latched: the arm coasts away from the path (q1 grows) while every
    // state is answered with the safe action.
    let coasting = |k: u64| [Q0[0] + 0.01 * k as f64, Q0[1]];
    for k in 2..20 {
        let c = exchange(&mut plant, k, coasting(k), [0.0; 2], 0);
        assert!(
            safe(&c) && c.torques::<2>() == [0.0, 0.0],
            "state {k}: {c:?}"
        );
    }
    // Telemetry describes each measured state, not the last controlled one.
    let model = pointwise::model::Scara::new(pointwise::model::ScaraParams::PAPER).unwrap();
    let mut records = Vec::new();
    telemetry.drain(|t| records.push(*t)).unwrap();
    let last = records
        .iter()
        .rfind(|t| t.state_sequence == 19)
        .expect("telemetry of state 19");
    let tip = model.forward_kinematics(&pointwise::model::Joint2::from(coasting(19)));
    assert!(
        (last.actual_tip_m[0] - tip[0]).abs() < 1e-12
            && (last.actual_tip_m[1] - tip[1]).abs() < 1e-12,
        "telemetry tip {:?}, measured {tip:?}",
        last.actual_tip_m
    );
    let error_m = (last.error_m[0].powi(2) + last.error_m[1].powi(2)).sqrt();
    assert!(
        error_m > 0.05,
        "the tip is {error_m} m off the path, telemetry must say so"
    );
    controller.signal(libc::SIGINT);
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
    // A restarted controller controls again.
    let report2 = env.path("controller2.json");
    let controller = spawn_controller(&cfg, &report2, true);
    assert!(!safe(&exchange(&mut plant, 20, Q0, [0.0; 2], 0)));
    controller.signal(libc::SIGINT);
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
}

#[test]
fn realtime_stale_states_and_a_silent_plant_bring_the_safe_action_in_time() {
    let _turn = take_turn();
    let env = TestEnv::new("silent");
    let cfg = env.config("c.toml", "realtime", "");
    let report = env.path("controller.json");
    let controller = spawn_controller(&cfg, &report, true);
    let mut plant = PlantPorts::open(&names(&env), "test-plant", 2).unwrap();
    let mut observer = TorqueObserver::open(&names(&env), "test-observer", 4096).unwrap();
    let period = Duration::from_millis(1);
    // A few good periods, then a state 10 ms old, then good again.
    let mut next = Instant::now();
    let mut k = 0;
    let mut answers = Vec::new();
    while k < 50 {
        let age = if k == 30 { 10_000_000 } else { 0 };
        answers.push((k, exchange(&mut plant, k, Q0, [0.0; 2], age)));
        k += 1;
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    for (k, c) in &answers[1..] {
        // A state that reached the controller late (the test thread itself can be
        // preempted between stamping and sending) is stale by the same rule, so a
        // safe answer to another state must have come more than 3 periods after it.
        let late = c.publish_time_ns - c.state_publish_time_ns > 3_000_000;
        if *k == 30 {
            assert!(safe(c), "the 10 ms old state {k} was controlled: {c:?}");
        } else {
            assert!(!safe(c) || late, "state {k} refused in time: {c:?}");
        }
    }
    let controlled = answers.iter().filter(|(_, c)| !safe(c)).count();
    assert!(
        controlled >= 40,
        "only {controlled} of 50 states controlled"
    );
    // Go silent: the controller must command the safe action within the state
    // timeout (3 periods) plus one period of alignment, measured from the last
    // state's publish time to the first safe command's, both on the monotonic clock.
    let silent_since = answers.last().unwrap().1.state_publish_time_ns;
    std::thread::sleep(Duration::from_millis(50));
    let mut seen = Vec::new();
    observer.drain(|c| seen.push(*c)).unwrap();
    assert_bounded(&seen);
    let first_safe = *seen
        .iter()
        .find(|c| safe(c) && c.publish_time_ns > silent_since)
        .expect("no safe action after the plant went silent");
    let delay_ms = (first_safe.publish_time_ns - silent_since) as f64 / 1e6;
    println!("controller safe action {delay_ms:.2} ms after the plant went silent");
    assert!(delay_ms <= 6.0, "safe action only after {delay_ms} ms");
    assert_eq!(first_safe.torques::<2>(), [0.0, 0.0]);
    controller.signal(libc::SIGINT);
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
    let r = read_json(&report);
    assert!(r["safe_commands"].as_u64().unwrap() >= 2, "{r}");
}

#[test]
fn freezing_and_killing_the_plant_never_produces_an_unsafe_command() {
    let _turn = take_turn();
    let env = TestEnv::new("freeze");
    let cfg = env.config("c.toml", "realtime", "[timing]\nduration_s = 2.0\n");
    let report = env.path("controller.json");
    let controller = spawn_controller(&cfg, &report, true);
    let mut observer = TorqueObserver::open(&names(&env), "test-observer", 4096).unwrap();
    let mut seen = Vec::new();
    let plant = spawn_plant(&cfg, None);
    let collect = |observer: &mut TorqueObserver, seen: &mut Vec<TorqueCommand>, for_ms: u64| {
        let until = Instant::now() + Duration::from_millis(for_ms);
        while Instant::now() < until {
            observer
                .wait_drain(Duration::from_millis(5), |c| seen.push(*c))
                .unwrap();
        }
    };
    // From the plant's first state on (its start-up is slow on a loaded machine).
    let start = Instant::now();
    while seen.is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no command at all"
        );
        collect(&mut observer, &mut seen, 10);
    }
    collect(&mut observer, &mut seen, 400);
    let before = seen.len();
    // A shared 2-core VM can stall the plant for a few periods; the controller
    // then rightly commands the safe action. Normal operation is control, not
    // perfection: most commands are active (measured 93-100 % with two
    // compilers running beside the test).
    let active = |cmds: &[TorqueCommand]| cmds.iter().filter(|c| !safe(c)).count();
    assert!(
        before > 300 && active(&seen) * 100 >= before * 80,
        "{} of {before} active",
        active(&seen)
    );
    plant.signal(libc::SIGSTOP);
    collect(&mut observer, &mut seen, 200);
    let frozen: Vec<_> = seen[before..].to_vec();
    assert!(
        frozen.iter().any(safe),
        "no safe action while the plant was frozen"
    );
    plant.signal(libc::SIGCONT);
    // Control resumes: 80 of the last 100 commands after SIGCONT active.
    // At 1 kHz those 100 take 100 ms (measured 101-103 ms: control resumed at
    // once); a VM stall inside that window must not fail the test, so any
    // such window within 2 s counts.
    let thawed = Instant::now();
    loop {
        collect(&mut observer, &mut seen, 20);
        let tail = &seen[seen.len().saturating_sub(100)..];
        if seen.len() >= before + frozen.len() + 100 && active(tail) >= 80 {
            break;
        }
        assert!(
            thawed.elapsed() < Duration::from_secs(2),
            "control did not resume within 2 s: {} of the last 100 active",
            active(tail)
        );
    }
    println!(
        "control resumed {:.0} ms after SIGCONT",
        thawed.elapsed().as_secs_f64() * 1e3
    );
    let resumed = seen.len();
    // kill -9 the plant: the controller goes safe, and a new plant attaches
    // despite the dead plant's shared-memory leftovers.
    plant.signal(libc::SIGKILL);
    drop(plant);
    collect(&mut observer, &mut seen, 100);
    assert!(
        seen[resumed..].iter().any(safe),
        "no safe action after the plant died"
    );
    let second = Command::new(plant_bin())
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_success("second plant-sim", &second);
    collect(&mut observer, &mut seen, 50);
    controller.signal(libc::SIGINT);
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
    observer.drain(|c| seen.push(*c)).unwrap();
    assert_bounded(&seen);
    let r = read_json(&report);
    assert!(r["plant_restarts"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["last_state_sequence"], 2000, "{r}");
}
