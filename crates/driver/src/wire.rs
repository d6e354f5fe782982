//! Conversions between the core's values and the wire messages, in one place so
//! every process encodes and decodes them the same way.

use crate::ipc::messages::padded;
use crate::ipc::Telemetry;
use pointwise_core::control::ArmControlStep;
use pointwise_core::law::Fallback;
use pointwise_core::qp::QpStatus;

/// Wire code of a QP outcome (`Telemetry::qp_status`): 0 no QP (RMAC),
/// 1 solved, 2 iteration cap, 3 infeasible, 4 not positive definite, 5 non-finite data.
pub fn qp_status_code(status: Option<QpStatus>) -> u32 {
    match status {
        None => 0,
        Some(QpStatus::Solved) => 1,
        Some(QpStatus::IterationCap) => 2,
        Some(QpStatus::Infeasible) => 3,
        Some(QpStatus::NotPositiveDefinite) => 4,
        Some(QpStatus::NonFinite) => 5,
    }
}

/// Inverse of [`qp_status_code`]; unknown codes read as `NonFinite`.
pub fn qp_status_from_code(code: u32) -> Option<QpStatus> {
    match code {
        0 => None,
        1 => Some(QpStatus::Solved),
        2 => Some(QpStatus::IterationCap),
        3 => Some(QpStatus::Infeasible),
        4 => Some(QpStatus::NotPositiveDefinite),
        _ => Some(QpStatus::NonFinite),
    }
}

/// Wire code of a fallback (`Telemetry::fallback`): the enum's discriminant.
pub fn fallback_code(f: Fallback) -> u32 {
    f as u32
}

/// Inverse of [`fallback_code`]; unknown codes read as `ZeroTorque`.
pub fn fallback_from_code(code: u32) -> Fallback {
    match code {
        0 => Fallback::None,
        1 => Fallback::ClippedIterate,
        2 => Fallback::Saturated,
        4 => Fallback::ShiftedPlan,
        _ => Fallback::ZeroTorque,
    }
}

/// Fills the per-cycle fields of a telemetry record of an `N`-joint arm
/// from one control step on the measured joint positions `q_rad` (rad, m)
/// and rates `qd_rad_s` (rad/s, m/s): time, joint count, task dimension,
/// tips, task error, q, q̇, the torque, gains and QP figures. Entries beyond
/// N joints and the task's dimension are 0.
pub fn fill_telemetry<const N: usize>(
    t: &mut Telemetry,
    step: &ArmControlStep<N>,
    q_rad: &[f64; N],
    qd_rad_s: &[f64; N],
) {
    t.time_s = step.t_s;
    t.joint_count = N as u32;
    t.task_dimension = step.task_dimension;
    t.desired_tip_m = step.desired_tip_m;
    t.actual_tip_m = step.actual_tip_m;
    t.error_m = step.error_m;
    t.task_error = step.task_error;
    t.q_rad = padded(*q_rad);
    t.qd_rad_s = padded(*qd_rad_s);
    t.tau_nm = padded(step.tau.to_array());
    t.kv_per_s = step.kv_per_s;
    t.kp_per_s2 = step.kp_per_s2;
    t.qp_iterations = step.qp_iterations;
    t.qp_status = qp_status_code(step.qp_status);
    t.active_bounds = step.active_bounds;
    t.fallback = fallback_code(step.fallback);
}

#[cfg(test)]
mod tests {
    use crate::config::{Config, Scenario};
    use crate::ipc::JointState;
    use pointwise_core::arm::ArmState;
    use pointwise_core::control::safety::StateLimits;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1000))]

        /// Any 168 bytes read as a JointState: the controller either refuses the
        /// state (and commands the safe action) or runs the law on it, and the
        /// torque is finite and in bounds either way.
        #[test]
        fn arbitrary_joint_state_bytes_never_give_an_unsafe_torque(bytes in proptest::collection::vec(any::<u8>(), 168)) {
            assert_eq!(std::mem::size_of::<JointState>(), 168);
            // SAFETY: JointState is a repr(C) plain struct of integers and floats,
            // every bit pattern is a valid value; read_unaligned needs no alignment.
            let msg: JointState = unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast()) };
            let _ = crate::ipc::Message::check(&msg, Some(2));
            let scenario = Scenario::new(Config::default()).unwrap();
            let (q, qd) = (msg.positions::<2>(), msg.velocities::<2>());
            let state = ArmState { q: q.into(), qd: qd.into() };
            let mut controller = scenario.make_controller();
            let t = scenario.time_of_step(msg.sequence);
            let step = controller.step(t, &state);
            prop_assert!(scenario.limits.contains(&step.tau.nm()), "{:?} -> {:?}", msg, step.tau);
            // What the daemon feeds the law passes the limits check first.
            if StateLimits::from_config(&scenario.config.safety).check_joints(&q, &qd).is_ok() {
                prop_assert!(state.q.iter().all(|v| v.is_finite()));
            }
        }
    }
}
