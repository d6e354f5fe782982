//! The control core the controller daemon's loop runs: the one controller
//! core, [`ArmController<N, D>`], on any arm's model (the SCARA's closed
//! form or a URDF arm's chain), behind one small trait, [`ControlCore`], so
//! that the loop (pacing, state checks, safe action, publishing) is written
//! once, generic over the joint count.

use crate::config::{arm::ArmSafety, SafetyConfig};
use crate::control::hold::HoldGains;
use crate::control::safety::{SafeAction, StateLimits};
use crate::ipc::{messages::padded, Telemetry, MAX_JOINTS};
use crate::law::Fallback;
use pointwise_core::arm::{ArmState, BoundedArmTorque};
use pointwise_core::control::{
    ArmController, ArmLawChoice, Joints, SupportedJoints, MAX_TASK_DIMENSION,
};
use pointwise_core::identification::IdentifiableModel;
use pointwise_core::model::SerialChain;
use pointwise_driver::wire::fill_telemetry;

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

impl<const N: usize> LoopSafety<N> {
    /// The SCARA scenario's safety settings for its two joints; joints
    /// beyond them (when `N` is [`MAX_JOINTS`], the control service's
    /// padded copy) get 0 and empty limits, which no loop reads.
    pub fn scara(safety: &SafetyConfig) -> Self {
        Self::padded(
            safety,
            &safety.damping_nm_s_rad,
            &safety.joint_position_limits_rad,
            &safety.joint_velocity_limit_rad_s,
        )
    }

    /// An arm scenario's safety settings for its first `N` joints; joints
    /// beyond the arm's (when `N` is [`MAX_JOINTS`], the control service's
    /// padded copy) get 0 and empty limits, which no loop reads.
    pub fn arm(safety: &ArmSafety) -> Self {
        Self::padded(
            &safety.common,
            &safety.damping_nm_s_rad,
            &safety.joint_position_limits_rad,
            &safety.joint_velocity_limit_rad_s,
        )
    }

    /// The `common` settings with the per-joint damping (N·m·s/rad),
    /// position limits (rad) and rate limits (rad/s) of the joints given,
    /// the joints beyond them 0 and empty.
    fn padded(
        common: &SafetyConfig,
        damping_nm_s_rad: &[f64],
        position_rad: &[[f64; 2]],
        velocity_rad_s: &[f64],
    ) -> Self {
        let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
        Self {
            safe_action: common.safe_action,
            damping_nm_s_rad: std::array::from_fn(|i| at(damping_nm_s_rad, i)),
            hold_gains: common.hold_gains(),
            state_timeout_periods: common.state_timeout_periods,
            limits: StateLimits {
                position_rad: std::array::from_fn(|i| {
                    position_rad.get(i).copied().unwrap_or([0.0; 2])
                }),
                velocity_rad_s: std::array::from_fn(|i| at(velocity_rad_s, i)),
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
pub struct LiveChange {
    /// The law (any kind: a switch changes `kind`), resolved for the
    /// task's dimension; only the live keys differ from the running ones.
    pub law: ArmLawChoice,
    /// The loop's safety settings, per joint for up to [`MAX_JOINTS`]
    /// joints of which the arm's first N are used.
    pub safety: LoopSafety<MAX_JOINTS>,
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
    /// nothing changed, for a law the controller refuses (the control
    /// service has checked it by the same checks).
    fn apply(&mut self, change: &LiveChange) -> Option<LoopSafety<N>>;
}

/// Any arm of `N` joints on its controller's model `D` (the SCARA's
/// closed form, a URDF arm's chain): the one controller core,
/// [`ArmController<N, D>`].
pub struct ArmCore<const N: usize, D = SerialChain<N>>
where
    D: IdentifiableModel<N>,
    Joints<N>: SupportedJoints<N, D>,
{
    /// The core's controller.
    pub controller: ArmController<N, D>,
}

fn arm_state<const N: usize>(q_rad: &[f64; N], qd_rad_s: &[f64; N]) -> ArmState<N> {
    ArmState {
        q: (*q_rad).into(),
        qd: (*qd_rad_s).into(),
    }
}

impl<const N: usize, D> ControlCore<N> for ArmCore<N, D>
where
    D: IdentifiableModel<N>,
    Joints<N>: SupportedJoints<N, D>,
{
    fn cycle(
        &mut self,
        t_s: f64,
        q_rad: &[f64; N],
        qd_rad_s: &[f64; N],
        t: &mut Telemetry,
    ) -> CoreCycle<N> {
        let step = self.controller.step(t_s, &arm_state(q_rad, qd_rad_s));
        fill_telemetry(t, &step, q_rad, qd_rad_s);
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
        // Checked on the control thread by the same checks (the scenario's
        // validation builds this law): a refusal here keeps the running
        // law and safety.
        self.controller.set_law(&change.law).ok()?;
        Some(change.safety.first::<N>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ArmScenario;
    use pointwise_core::arm::ArmTorqueLimits;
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
