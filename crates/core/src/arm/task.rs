//! What an arm law tracks: a task maps the measured joint state and the
//! desired motion to the task error, its rate and the task Jacobian.
//!
//! | task | dimension m | error e | Jacobian J | J̇q̇ |
//! |---|---|---|---|---|
//! | [`JointSpaceTask`] | N | q_d − q (rad, m) | I | 0 |
//! | [`PlanarTipTask`] | 2 | x-y of the tip (m) | first two rows of the linear tip Jacobian | likewise |
//! | [`TipPositionTask`] | 3 | x_d − x (m) | linear tip Jacobian | linear J̇q̇ |
//! | [`TipPoseTask`] | 6 | (x_d − x, log(R_d Rᵀ)) (m, rad) | (linear; angular) | (linear; angular) |
//!
//! The orientation error of the pose task is the rotation vector of
//! `R_d Rᵀ` in the base frame (axis times angle, |angle| <= π): for small
//! errors its rate is ω_d − ω, which is the rate the task uses.

use super::ArmState;
use crate::model::{ArmDynamics, TipKinematics};
use crate::path::{JointSample, PathSample, PointSample, PoseSample};
use nalgebra::{SMatrix, SVector};

/// The task at the measured state: what every arm law needs of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskLinearisation<const N: usize, const M: usize> {
    /// Task error e = x_d − x (m, rad or per the task's table row).
    pub e: SVector<f64, M>,
    /// Task rate error ė = ẋ_d − J q̇ (per second).
    pub edot: SVector<f64, M>,
    /// Desired task acceleration ẍ_d (per second²).
    pub desired_acceleration: SVector<f64, M>,
    /// Task Jacobian J (task units per joint unit).
    pub jacobian: SMatrix<f64, M, N>,
    /// J̇ q̇ (task units per second²).
    pub jdot_qdot: SVector<f64, M>,
}

/// A task of dimension `M` for an `N`-joint arm. Pure and allocation-free.
pub trait ArmTask<const N: usize, const M: usize> {
    /// The desired motion the task follows.
    type Desired;

    /// The task error and kinematics of `model` at `state` against
    /// `desired` (one evaluation of the model's tip kinematics).
    fn linearise<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        desired: &Self::Desired,
    ) -> TaskLinearisation<N, M>;

    /// [`ArmTask::linearise`] with the tip's kinematics taken at rest
    /// ([`ArmDynamics::tip_kinematics_at_rest`]), so `jdot_qdot` is zero:
    /// for a cost that uses only e, ė and J (a model-predictive law's), at
    /// less cost. The default is [`ArmTask::linearise`].
    fn linearise_without_jdot<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        desired: &Self::Desired,
    ) -> TaskLinearisation<N, M> {
        self.linearise(model, state, desired)
    }
}

/// Track a joint-space trajectory (m = N).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct JointSpaceTask;

impl<const N: usize> ArmTask<N, N> for JointSpaceTask {
    type Desired = JointSample<N>;

    fn linearise<D: ArmDynamics<N> + ?Sized>(
        &self,
        _model: &D,
        state: &ArmState<N>,
        desired: &JointSample<N>,
    ) -> TaskLinearisation<N, N> {
        TaskLinearisation {
            e: desired.position - state.q,
            edot: desired.velocity - state.qd,
            desired_acceleration: desired.acceleration,
            jacobian: SMatrix::<f64, N, N>::identity(),
            jdot_qdot: SVector::zeros(),
        }
    }
}

/// Track the x and y of the tip position in the base frame (m = 2): the
/// SCARA's task, and any planar arm's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlanarTipTask;

impl<const N: usize> ArmTask<N, 2> for PlanarTipTask {
    type Desired = PathSample;

    fn linearise<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        desired: &PathSample,
    ) -> TaskLinearisation<N, 2> {
        planar_tip(&model.tip_kinematics(&state.q, &state.qd), state, desired)
    }

    fn linearise_without_jdot<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        desired: &PathSample,
    ) -> TaskLinearisation<N, 2> {
        planar_tip(&model.tip_kinematics_at_rest(&state.q), state, desired)
    }
}

/// [`PlanarTipTask`] from the tip's kinematics `tip` at `state`.
fn planar_tip<const N: usize>(
    tip: &TipKinematics<N>,
    state: &ArmState<N>,
    desired: &PathSample,
) -> TaskLinearisation<N, 2> {
    let jacobian = tip.jacobian_linear.fixed_rows::<2>(0).into_owned();
    TaskLinearisation {
        e: desired.position - tip.pose.translation.vector.xy(),
        edot: desired.velocity - jacobian * state.qd,
        desired_acceleration: desired.acceleration,
        jacobian,
        jdot_qdot: tip.jdot_qdot_linear.xy(),
    }
}

/// Track the tip position in 3-D (m = 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TipPositionTask;

impl<const N: usize> ArmTask<N, 3> for TipPositionTask {
    type Desired = PointSample;

    fn linearise<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        desired: &PointSample,
    ) -> TaskLinearisation<N, 3> {
        tip_position(&model.tip_kinematics(&state.q, &state.qd), state, desired)
    }

    fn linearise_without_jdot<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        desired: &PointSample,
    ) -> TaskLinearisation<N, 3> {
        tip_position(&model.tip_kinematics_at_rest(&state.q), state, desired)
    }
}

/// [`TipPositionTask`] from the tip's kinematics `tip` at `state`.
fn tip_position<const N: usize>(
    tip: &TipKinematics<N>,
    state: &ArmState<N>,
    desired: &PointSample,
) -> TaskLinearisation<N, 3> {
    let jacobian = tip.jacobian_linear;
    TaskLinearisation {
        e: desired.position - tip.pose.translation.vector,
        edot: desired.velocity - jacobian * state.qd,
        desired_acceleration: desired.acceleration,
        jacobian,
        jdot_qdot: tip.jdot_qdot_linear,
    }
}

/// Track the full pose of the tip frame (m = 6: position, then orientation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TipPoseTask;

impl<const N: usize> ArmTask<N, 6> for TipPoseTask {
    type Desired = PoseSample;

    fn linearise<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        desired: &PoseSample,
    ) -> TaskLinearisation<N, 6> {
        tip_pose(&model.tip_kinematics(&state.q, &state.qd), state, desired)
    }

    fn linearise_without_jdot<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        desired: &PoseSample,
    ) -> TaskLinearisation<N, 6> {
        tip_pose(&model.tip_kinematics_at_rest(&state.q), state, desired)
    }
}

/// [`TipPoseTask`] from the tip's kinematics `tip` at `state`.
fn tip_pose<const N: usize>(
    tip: &TipKinematics<N>,
    state: &ArmState<N>,
    desired: &PoseSample,
) -> TaskLinearisation<N, 6> {
    let pose = tip.pose;
    let mut jacobian = SMatrix::<f64, 6, N>::zeros();
    jacobian
        .fixed_rows_mut::<3>(0)
        .copy_from(&tip.jacobian_linear);
    jacobian
        .fixed_rows_mut::<3>(3)
        .copy_from(&tip.jacobian_angular);
    let velocity = jacobian * state.qd;
    let orientation_error = (desired.orientation * pose.rotation.inverse()).scaled_axis();
    let stack = |a: nalgebra::Vector3<f64>, b: nalgebra::Vector3<f64>| {
        SVector::<f64, 6>::new(a.x, a.y, a.z, b.x, b.y, b.z)
    };
    let desired_velocity = stack(desired.point.velocity, desired.angular_velocity);
    TaskLinearisation {
        e: stack(
            desired.point.position - pose.translation.vector,
            orientation_error,
        ),
        edot: desired_velocity - velocity,
        desired_acceleration: stack(desired.point.acceleration, desired.angular_acceleration),
        jacobian,
        jdot_qdot: stack(tip.jdot_qdot_linear, tip.jdot_qdot_angular),
    }
}
