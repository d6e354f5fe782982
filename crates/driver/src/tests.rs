//! The runner with a fake arm and an in-process controller over real shared
//! memory: whatever the commands hold, the hardware only ever sees finite
//! torques inside the bound.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::*;
use crate::config::{ClockMode, SafetyConfig, WaitMode};
use crate::ipc::{mode, ControllerPorts, Message, ServiceNames, TorqueCommand, MAX_JOINTS};
use pointwise_core::arm::{ArmTorqueLimits, BoundedArmTorque};
use pointwise_core::control::hold::{HoldGains, SafeResponse};
use pointwise_core::control::safety::SafeAction;
use pointwise_core::model::{ChainJoint, JointKind, LinkInertia, SerialChain};
use proptest::prelude::*;

/// A simulated arm of `N` joints that records every torque written to it.
struct RecordingArm<const N: usize> {
    written: Arc<Mutex<Vec<[f64; N]>>>,
    periods: u64,
}

impl<const N: usize> Hardware<N> for RecordingArm<N> {
    fn read_state(&mut self) -> Result<HardwareState<N>, HardwareError> {
        Ok(HardwareState {
            q_rad: std::array::from_fn(|i| 0.1 * (i + 1) as f64),
            qd_rad_s: std::array::from_fn(|i| if i % 2 == 0 { 0.5 } else { -0.5 }),
            time_ns: self.periods * 1_000_000,
        })
    }

    fn write_torque(&mut self, tau: BoundedArmTorque<N>) -> Result<(), HardwareError> {
        self.written.lock().unwrap().push(tau.to_array());
        Ok(())
    }
}

impl<const N: usize> Simulator<N> for RecordingArm<N> {
    fn advance(&mut self, _period_s: f64) -> Result<(), HardwareError> {
        self.periods += 1;
        Ok(())
    }
}

/// `N` joints about vertical axes, 0.1 m apart, 1 kg at each joint.
fn planar_chain<const N: usize>() -> SerialChain<N> {
    let joint = ChainJoint {
        kind: JointKind::Revolute,
        origin: nalgebra::Isometry3::translation(0.1, 0.0, 0.0),
        axis: nalgebra::Vector3::z_axis(),
    };
    let link = LinkInertia::point(1.0, nalgebra::Vector3::new(0.1, 0.0, 0.0));
    SerialChain::new(
        [joint; N],
        [link; N],
        nalgebra::Isometry3::identity(),
        nalgebra::Vector3::zeros(),
    )
    .unwrap()
}

fn config<const N: usize>(tag: &str, steps: u64, limits: [f64; N]) -> RunnerConfig<N> {
    RunnerConfig {
        names: ServiceNames::new(
            &format!("pwtest_driver_{}_{tag}/", std::process::id()),
            "arm",
        ),
        node_name: format!("pwtest_driver_{}_{tag}_plant", std::process::id()),
        wait: WaitMode::Event,
        control_period_s: 0.001,
        steps: Some(steps),
        limits: ArmTorqueLimits::new(limits).unwrap(),
        safety: SafetyConfig::default(),
        safe_response: SafeResponse::new(
            SafeAction::ZeroTorque,
            [0.5; N],
            HoldGains::default(),
            planar_chain::<N>(),
            ArmTorqueLimits::new(limits).unwrap(),
        ),
        core: None,
        fifo_priority: 0,
        lock_memory: false,
        spin_finish_s: 0.0,
    }
}

/// Runs an `N`-joint recording arm in lockstep for `commands.len() - 1`
/// periods and answers state k with the forged command `commands[k]` (its
/// torque array and joint count as given); returns the report and every
/// torque the arm was written.
fn drive<const N: usize>(
    tag: &str,
    limits: [f64; N],
    commands: &[([f64; MAX_JOINTS], u32)],
) -> (PlantReport, Vec<[f64; N]>) {
    let cfg = config(tag, commands.len() as u64 - 1, limits);
    let written = Arc::new(Mutex::new(Vec::new()));
    let runner_cfg = cfg.clone();
    let log = written.clone();
    let plant = std::thread::spawn(move || {
        let mut arm = RecordingArm::<N> {
            written: log,
            periods: 0,
        };
        run_simulator(&mut arm, ClockMode::Lockstep, &runner_cfg)
    });
    // The controller side takes any joint count (it forges them).
    let mut ctrl =
        ControllerPorts::open(&cfg.names, &format!("{}_ctrl", cfg.node_name), N).unwrap();
    let mut answered = 0;
    let mut seq = 0;
    while answered < commands.len() {
        let Some(state) = ctrl.wait_state(Duration::from_secs(5)).unwrap() else {
            panic!("no state from the runner");
        };
        if state.sequence as usize != answered {
            continue; // a re-sent state already answered
        }
        seq += 1;
        // A forged wire message: the torque field is anybody's.
        let mut cmd = TorqueCommand::new(seq, mode::ACTIVE, &state, BoundedArmTorque::<N>::zero());
        (cmd.tau_nm, cmd.joint_count) = commands[answered];
        ctrl.publish_torque(&cmd).unwrap();
        // A refused command leaves the state unanswered: answer it properly.
        if cmd.check(Some(N as u32)).is_err() {
            seq += 1;
            let ok = TorqueCommand::new(seq, mode::ACTIVE, &state, BoundedArmTorque::<N>::zero());
            ctrl.publish_torque(&ok).unwrap();
        }
        answered += 1;
    }
    let report = plant.join().unwrap().unwrap();
    let written = written.lock().unwrap().clone();
    (report, written)
}

fn inside<const N: usize>(tau: &[f64; N], limits: &[f64; N]) -> bool {
    (0..N).all(|i| tau[i].is_finite() && tau[i].abs() <= limits[i])
}

#[test]
fn every_written_torque_is_finite_and_bounded_whatever_arrives() {
    let wild: Vec<([f64; MAX_JOINTS], u32)> = [
        [1.0, -1.0],
        [f64::NAN, 0.5],
        [1e9, -1e9],
        [f64::INFINITY, 0.0],
        [-4.5, 2.5],
        [0.25, f64::NEG_INFINITY],
        [3.0, 1.0],
    ]
    .into_iter()
    .map(|t| (crate::ipc::messages::padded(t), 2))
    .collect();
    let (report, written) = drive::<2>("bound", [4.0, 2.0], &wild);
    assert_eq!(report.periods, 6);
    assert_eq!(report.stop_reason, Some(crate::StopReason::EndOfPath));
    assert_eq!(report.out_of_bounds_commands, 5, "{report:?}");
    assert_eq!(report.watchdog_trips, 0, "lockstep never trips");
    assert!(!written.is_empty());
    for tau in written.iter() {
        assert!(inside(tau, &[4.0, 2.0]), "{tau:?}");
    }
    assert!(written.contains(&[4.0, -2.0]), "clipped, not dropped");
    assert!(written.contains(&[0.0, 0.0]), "non-finite becomes zero");
}

#[test]
fn a_seven_joint_runner_refuses_commands_for_another_joint_count() {
    let limits = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
    let big = [100.0; MAX_JOINTS];
    // State 1 is answered for 2 joints, state 2 with a stray 8th entry:
    // both refused (and answered again with zero torque), never written.
    let mut stray = [0.0; MAX_JOINTS];
    stray[7] = 5.0;
    let commands = [(big, 7), (big, 2), (stray, 7), (big, 7)];
    let mut masked = big;
    masked[7] = 0.0;
    let commands = commands.map(|(t, n)| {
        if n == 7 && t[7] != 5.0 {
            (masked, n)
        } else {
            (t, n)
        }
    });
    let (report, written) = drive::<7>("count7", limits, &commands);
    assert_eq!(report.refused_messages, 2, "{report:?}");
    assert_eq!(report.periods, 3);
    for tau in &written {
        assert!(inside(tau, &limits), "{tau:?}");
    }
    assert!(
        written.contains(&limits),
        "a 7-joint command is clipped joint by joint"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    /// Whatever a 7-joint runner receives (any torque, NaN, infinities, any
    /// joint count, stray entries past the count), every torque it writes
    /// is finite and inside the 7-joint bound.
    #[test]
    fn seven_joint_runner_writes_only_bounded_torques(
        tau in proptest::collection::vec(
            proptest::array::uniform8(prop_oneof![
                -500.0..500.0f64,
                Just(f64::NAN),
                Just(f64::INFINITY),
                Just(f64::NEG_INFINITY),
            ]),
            2..5,
        ),
        counts in proptest::collection::vec(prop_oneof![Just(7u32), 0u32..10], 5),
        case in 0u64..u64::MAX,
    ) {
        let limits = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
        let commands: Vec<_> = tau.iter().zip(&counts).map(|(t, n)| (*t, *n)).collect();
        let (_, written) = drive::<7>(&format!("prop7_{case:x}"), limits, &commands);
        for t in &written {
            prop_assert!(inside(t, &limits), "{:?}", t);
        }
    }
}
