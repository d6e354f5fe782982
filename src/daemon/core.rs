//! The control cores the controller daemon's loop runs: the SCARA's
//! [`Controller`] and any URDF arm's [`ArmController<N>`], behind one small
//! trait, [`ControlCore`], so that the loop (pacing, state checks, safe
//! action, publishing) is written once, generic over the joint count.

use crate::config::{arm::ArmSafety, SafetyConfig};
use crate::control::hold::HoldGains;
use crate::control::safety::{SafeAction, StateLimits};
use crate::control::Controller;
use crate::ipc::{messages::padded, Telemetry, MAX_JOINTS};
use crate::law::{Fallback, LawSettings, TorqueLimits};
use pointwise_core::arm::{ArmState, ArmTorqueLimits, BoundedArmTorque};
use pointwise_core::control::{
    ArmController, ArmLawChoice, Joints, SupportedJoints, MAX_TASK_DIMENSION,
};
use pointwise_driver::wire::{fallback_code, fill_telemetry, joint_state, qp_status_code};

/// The safety settings the loop uses, resolved for its `N` joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSafety<const N: usize> {
    /// Safe action (zero torque, a damping brake, or the hold).
    pub safe_action: SafeAction,
    /// Damping of the damping brake per joint (N·m·s/rad).
    pub damping_nm_s_rad: [f64; N],
    /// Stiffness of the hold.
    pub hold_gains: HoldGains,
    /// A state older than this many control periods is stale.
    pub state_timeout_periods: u32,
    /// The joint limits a state must respect.
    pub limits: StateLimits<N>,
}

impl LoopSafety<2> {
    /// The SCARA scenario's safety settings.
    pub fn scara(safety: &SafetyConfig) -> Self {
        Self {
            safe_action: safety.safe_action,
            damping_nm_s_rad: safety.damping_nm_s_rad,
            hold_gains: safety.hold_gains(),
            state_timeout_periods: safety.state_timeout_periods,
            limits: StateLimits {
                position_rad: safety.joint_position_limits_rad,
                velocity_rad_s: safety.joint_velocity_limit_rad_s,
            },
        }
    }
}

impl<const N: usize> LoopSafety<N> {
    /// An arm scenario's safety settings for its first `N` joints; joints
    /// beyond the arm's (when `N` is [`MAX_JOINTS`], the control service's
    /// padded copy) get 0 and empty limits, which no loop reads.
    pub fn arm(safety: &ArmSafety) -> Self {
        let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
        Self {
            safe_action: safety.common.safe_action,
            damping_nm_s_rad: std::array::from_fn(|i| at(&safety.damping_nm_s_rad, i)),
            hold_gains: safety.common.hold_gains(),
            state_timeout_periods: safety.common.state_timeout_periods,
            limits: StateLimits {
                position_rad: std::array::from_fn(|i| {
                    safety
                        .joint_position_limits_rad
                        .get(i)
                        .copied()
                        .unwrap_or([0.0; 2])
                }),
                velocity_rad_s: std::array::from_fn(|i| at(&safety.joint_velocity_limit_rad_s, i)),
            },
        }
    }

    /// The same settings for the first `K` joints (`K <= N`).
    pub fn first<const K: usize>(&self) -> LoopSafety<K> {
        const { assert!(K <= N, "more joints than the settings hold") };
        LoopSafety {
            safe_action: self.safe_action,
            damping_nm_s_rad: std::array::from_fn(|i| self.damping_nm_s_rad[i]),
            hold_gains: self.hold_gains,
            state_timeout_periods: self.state_timeout_periods,
            limits: StateLimits {
                position_rad: std::array::from_fn(|i| self.limits.position_rad[i]),
                velocity_rad_s: std::array::from_fn(|i| self.limits.velocity_rad_s[i]),
            },
        }
    }
}

/// Checked law and safety settings the control service hands the loop,
/// held inline (no heap: the loop copies them and rebuilds the law).
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum LiveChange {
    /// The SCARA's law (any kind: a switch changes `kind`) and safety;
    /// only the live keys differ from the running ones.
    Scara {
        /// The law settings.
        law: LawSettings,
        /// The safety settings.
        safety: SafetyConfig,
    },
    /// An arm's law (any kind) and safety settings, per joint for up to
    /// [`MAX_JOINTS`] joints of which the arm's first N are used.
    Arm {
        /// The law, resolved for the task's dimension.
        law: ArmLawChoice,
        /// The loop's safety settings.
        safety: LoopSafety<MAX_JOINTS>,
    },
}

/// What one law cycle tells the loop beyond the telemetry it filled.
#[derive(Debug, Clone, Copy)]
pub struct CoreCycle<const N: usize> {
    /// The bounded torque to publish.
    pub tau: BoundedArmTorque<N>,
    /// Some joint's torque is at its bound.
    pub saturated: bool,
    /// The law used a fallback answer.
    pub fallback: bool,
    /// The tracking monitor says the path is lost.
    pub tracking_lost: bool,
}

/// A control core of an `N`-joint arm as the daemon loop runs it: pure, no
/// allocation in [`ControlCore::cycle`] or [`ControlCore::observe`].
pub trait ControlCore<const N: usize> {
    /// Runs the law at `t_s` (s) on the measured joint positions (rad) and
    /// rates (rad/s), fills the law's telemetry fields (time, joint count,
    /// task dimension, tips, task error, q, q̇, gains, QP figures) and
    /// returns the bounded torque.
    fn cycle(
        &mut self,
        t_s: f64,
        q_rad: &[f64; N],
        qd_rad_s: &[f64; N],
        telemetry: &mut Telemetry,
    ) -> CoreCycle<N>;

    /// Fills the telemetry of a cycle answered by the safe action: time,
    /// tips, q, q̇ of the measured state; gains, task error and QP figures 0.
    fn observe(&self, t_s: f64, q_rad: &[f64; N], qd_rad_s: &[f64; N], telemetry: &mut Telemetry);

    /// Forgets warm starts and plans (the next cycle starts clean).
    fn reset(&mut self);

    /// When the tracking monitor declared the path lost (s), if it did.
    fn tracking_lost_at_s(&self) -> Option<f64>;

    /// Rebuilds the law from `change` (between two cycles, without heap
    /// allocation) and returns the loop's new safety settings; `None`, and
    /// nothing changed, for a change of the other kind of scenario (the
    /// control service only sends its own).
    fn apply(&mut self, change: &LiveChange) -> Option<LoopSafety<N>>;
}

/// The SCARA: the paper's controller, exactly as before.
pub struct ScaraCore {
    /// The core's controller.
    pub controller: Controller,
    /// The scenario's torque bound (a new law is built for it).
    pub torque_limits: TorqueLimits,
    /// The same bound per joint, as the arm torque type.
    pub arm_limits: ArmTorqueLimits<2>,
    /// Control period T (s).
    pub control_period_s: f64,
}

impl ControlCore<2> for ScaraCore {
    fn cycle(
        &mut self,
        t_s: f64,
        q_rad: &[f64; 2],
        qd_rad_s: &[f64; 2],
        telemetry: &mut Telemetry,
    ) -> CoreCycle<2> {
        let measured = scara_state(q_rad, qd_rad_s);
        let step = self.controller.step(t_s, &measured);
        fill_telemetry(telemetry, &step, &measured);
        CoreCycle {
            // Bounding an already bounded torque again by the same bound
            // changes no bit: it only changes its type.
            tau: self.arm_limits.bound(&step.tau.nm()).0,
            saturated: step.diagnostics.torque_at_bound != 0,
            fallback: step.diagnostics.fallback != Fallback::None,
            tracking_lost: step.tracking_lost,
        }
    }

    fn observe(&self, t_s: f64, q_rad: &[f64; 2], qd_rad_s: &[f64; 2], t: &mut Telemetry) {
        let (desired, tip, error) = self.controller.observe(t_s, &scara_state(q_rad, qd_rad_s));
        t.time_s = t_s;
        t.set_planar_tip(desired.position.into(), tip.into(), error.into());
        t.q_rad = padded(*q_rad);
        t.qd_rad_s = padded(*qd_rad_s);
        t.set_scara_gains([0.0; 4]);
        t.qp_iterations = 0;
        t.qp_status = 0;
        t.active_bounds = 0;
        t.fallback = 0;
    }

    fn reset(&mut self) {
        self.controller.reset();
    }

    fn tracking_lost_at_s(&self) -> Option<f64> {
        self.controller.tracking_lost_at_s()
    }

    fn apply(&mut self, change: &LiveChange) -> Option<LoopSafety<2>> {
        let LiveChange::Scara { law, safety } = change else {
            return None;
        };
        self.controller
            .set_law(law.build(self.torque_limits, self.control_period_s));
        Some(LoopSafety::scara(safety))
    }
}

/// The SCARA's state from the wire's first two joints.
fn scara_state(q_rad: &[f64; 2], qd_rad_s: &[f64; 2]) -> pointwise_core::model::JointState2 {
    let mut msg = crate::ipc::JointState::default();
    msg.q_rad[..2].copy_from_slice(q_rad);
    msg.qd_rad_s[..2].copy_from_slice(qd_rad_s);
    joint_state(&msg)
}

/// Any URDF arm of `N` joints: the core's [`ArmController<N>`].
pub struct ArmCore<const N: usize>
where
    Joints<N>: SupportedJoints<N>,
{
    /// The core's controller.
    pub controller: ArmController<N>,
}

fn arm_state<const N: usize>(q_rad: &[f64; N], qd_rad_s: &[f64; N]) -> ArmState<N> {
    ArmState {
        q: (*q_rad).into(),
        qd: (*qd_rad_s).into(),
    }
}

impl<const N: usize> ControlCore<N> for ArmCore<N>
where
    Joints<N>: SupportedJoints<N>,
{
    fn cycle(
        &mut self,
        t_s: f64,
        q_rad: &[f64; N],
        qd_rad_s: &[f64; N],
        t: &mut Telemetry,
    ) -> CoreCycle<N> {
        let step = self.controller.step(t_s, &arm_state(q_rad, qd_rad_s));
        t.time_s = step.t_s;
        t.joint_count = N as u32;
        t.task_dimension = step.task_dimension;
        t.desired_tip_m = step.desired_tip_m;
        t.actual_tip_m = step.actual_tip_m;
        t.error_m = step.error_m;
        t.task_error = step.task_error;
        t.q_rad = padded(*q_rad);
        t.qd_rad_s = padded(*qd_rad_s);
        t.kv_per_s = step.kv_per_s;
        t.kp_per_s2 = step.kp_per_s2;
        t.qp_iterations = step.qp_iterations;
        t.qp_status = qp_status_code(step.qp_status);
        t.active_bounds = step.active_bounds;
        t.fallback = fallback_code(step.fallback);
        CoreCycle {
            tau: step.tau,
            saturated: step.active_bounds != 0,
            fallback: step.fallback != Fallback::None,
            tracking_lost: step.tracking_lost,
        }
    }

    fn observe(&self, t_s: f64, q_rad: &[f64; N], qd_rad_s: &[f64; N], t: &mut Telemetry) {
        let (desired, actual, error) = self.controller.observe(t_s, &arm_state(q_rad, qd_rad_s));
        t.time_s = t_s;
        t.joint_count = N as u32;
        t.desired_tip_m = desired;
        t.actual_tip_m = actual;
        t.error_m = error;
        t.task_error = [0.0; MAX_TASK_DIMENSION];
        t.q_rad = padded(*q_rad);
        t.qd_rad_s = padded(*qd_rad_s);
        t.kv_per_s = [0.0; MAX_TASK_DIMENSION];
        t.kp_per_s2 = [0.0; MAX_TASK_DIMENSION];
        t.qp_iterations = 0;
        t.qp_status = 0;
        t.active_bounds = 0;
        t.fallback = 0;
    }

    fn reset(&mut self) {
        self.controller.reset();
    }

    fn tracking_lost_at_s(&self) -> Option<f64> {
        self.controller.tracking_lost_at_s()
    }

    fn apply(&mut self, change: &LiveChange) -> Option<LoopSafety<N>> {
        let LiveChange::Arm { law, safety } = change else {
            return None;
        };
        // Checked on the control thread by the same checks (the arm
        // scenario's validation builds this law): a refusal here keeps the
        // running law and safety.
        self.controller.set_law(law).ok()?;
        Some(safety.first::<N>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ArmScenario;
    use proptest::prelude::*;

    fn panda_core() -> (ArmCore<7>, ArmTorqueLimits<7>) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/panda.toml");
        let scenario = ArmScenario::load(&path).unwrap();
        let core = ArmCore {
            controller: scenario.make_controller::<7>().unwrap(),
        };
        (core, scenario.limits::<7>().unwrap())
    }

    fn any_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            8 => -10.0f64..10.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => -1e9f64..1e9,
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Any measured state (NaN, infinite and huge values included), at
        /// any time, through the arm core the daemon runs: the torque is
        /// finite and inside the Panda's limits, and the telemetry says 7
        /// joints with the unused entries 0.
        #[test]
        fn the_arm_core_never_gives_a_torque_outside_the_limits(
            q in proptest::array::uniform7(any_value()),
            qd in proptest::array::uniform7(any_value()),
            t_s in -1.0f64..5.0,
        ) {
            let (mut core, limits) = panda_core();
            let mut telemetry = Telemetry::default();
            let step = core.cycle(t_s, &q, &qd, &mut telemetry);
            let tau = step.tau.to_array();
            let max = limits.max_nm();
            for i in 0..7 {
                prop_assert!(tau[i].is_finite() && tau[i].abs() <= max[i], "{tau:?}");
            }
            prop_assert_eq!(telemetry.joint_count, 7);
            prop_assert_eq!(telemetry.q_rad[7], 0.0);
            prop_assert!(telemetry.kv_per_s[3..].iter().all(|k| *k == 0.0));
            core.observe(t_s, &q, &qd, &mut telemetry);
            prop_assert_eq!(telemetry.kv_per_s, [0.0; MAX_TASK_DIMENSION]);
        }
    }
}
