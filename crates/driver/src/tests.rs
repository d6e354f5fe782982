//! The runner with a fake arm and an in-process controller over real shared
//! memory: whatever the commands hold, the hardware only ever sees finite
//! torques inside the bound.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::*;
use crate::config::{ClockMode, SafetyConfig, WaitMode};
use crate::ipc::{mode, ControllerPorts, ServiceNames, TorqueCommand, JOINTS};
use pointwise_core::law::{BoundedTorque, TorqueLimits};

/// A simulated arm that records every torque written to it.
struct RecordingArm {
    written: Arc<Mutex<Vec<[f64; JOINTS]>>>,
    periods: u64,
}

impl Hardware for RecordingArm {
    fn read_state(&mut self) -> Result<HardwareState, HardwareError> {
        Ok(HardwareState {
            q_rad: [0.1, 1.0],
            qd_rad_s: [0.5, -0.5],
            time_ns: self.periods * 1_000_000,
        })
    }

    fn write_torque(&mut self, tau: BoundedTorque) -> Result<(), HardwareError> {
        self.written.lock().unwrap().push(tau.to_array());
        Ok(())
    }
}

impl Simulator for RecordingArm {
    fn advance(&mut self, _period_s: f64) -> Result<(), HardwareError> {
        self.periods += 1;
        Ok(())
    }
}

fn config(tag: &str, steps: u64) -> RunnerConfig {
    RunnerConfig {
        names: ServiceNames::new(
            &format!("pwtest_driver_{}_{tag}/", std::process::id()),
            "arm",
        ),
        node_name: format!("pwtest_driver_{}_{tag}_plant", std::process::id()),
        wait: WaitMode::Event,
        control_period_s: 0.001,
        steps: Some(steps),
        limits: TorqueLimits::new([4.0, 2.0]).unwrap(),
        safety: SafetyConfig::default(),
        core: None,
        fifo_priority: 0,
        lock_memory: false,
        spin_finish_s: 0.0,
    }
}

#[test]
fn every_written_torque_is_finite_and_bounded_whatever_arrives() {
    let cfg = config("bound", 6);
    let written = Arc::new(Mutex::new(Vec::new()));
    let runner_cfg = cfg.clone();
    let log = written.clone();
    let plant = std::thread::spawn(move || {
        let mut arm = RecordingArm {
            written: log,
            periods: 0,
        };
        run_simulator(&mut arm, ClockMode::Lockstep, &runner_cfg)
    });
    let mut ctrl = ControllerPorts::open(&cfg.names, &format!("{}_ctrl", cfg.node_name)).unwrap();
    let wild = [
        [1.0, -1.0],
        [f64::NAN, 0.5],
        [1e9, -1e9],
        [f64::INFINITY, 0.0],
        [-4.5, 2.5],
        [0.25, f64::NEG_INFINITY],
        [3.0, 1.0],
    ];
    let mut answered = 0;
    let mut seq = 0;
    while answered < wild.len() {
        let Some(state) = ctrl.wait_state(Duration::from_secs(5)).unwrap() else {
            panic!("no state from the runner");
        };
        if state.sequence as usize != answered {
            continue; // a re-sent state already answered
        }
        seq += 1;
        // A forged wire message: the torque field is anybody's.
        let mut cmd = TorqueCommand::new(seq, mode::ACTIVE, &state, BoundedTorque::ZERO);
        cmd.tau_nm = wild[answered];
        ctrl.publish_torque(&cmd).unwrap();
        answered += 1;
    }
    let report = plant.join().unwrap().unwrap();
    assert_eq!(report.periods, 6);
    assert_eq!(report.stop_reason, Some(crate::StopReason::EndOfPath));
    assert_eq!(report.out_of_bounds_commands, 5, "{report:?}");
    assert_eq!(report.watchdog_trips, 0, "lockstep never trips");
    let written = written.lock().unwrap();
    assert!(!written.is_empty());
    for tau in written.iter() {
        assert!(tau[0].is_finite() && tau[0].abs() <= 4.0, "{tau:?}");
        assert!(tau[1].is_finite() && tau[1].abs() <= 2.0, "{tau:?}");
    }
    assert!(written.contains(&[4.0, -2.0]), "clipped, not dropped");
    assert!(written.contains(&[0.0, 0.0]), "non-finite becomes zero");
}
