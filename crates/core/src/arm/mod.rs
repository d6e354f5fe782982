//! The paper's three bounded-torque laws for any serial arm of `N` joints
//! ([`SerialChain`]), tracking a task of dimension `M`: a joint-space
//! trajectory (M = N), the tip's x-y (M = 2), the tip position in 3-D
//! (M = 3) or the full tip pose (M = 6). The paper's experiment runs these
//! same laws on the SCARA's closed form ([`Rmac`](crate::law::Rmac),
//! [`PointwiseOptimal`](crate::law::PointwiseOptimal) and
//! [`PdOptimal`](crate::law::PdOptimal) name them with its sizes); on
//! [`scara_chain`](crate::model::scara_chain) they give its torques to
//! 3e-9 N·m (`tests.rs`).
//!
//! # The shared linearisation
//!
//! At the measured state each cycle computes, with the controller's model:
//! the mass matrix M^(q), the bias h^(q, q̇) **with gravity** (so gravity is
//! compensated through the model, like Coriolis and centripetal terms), the
//! task error e, its rate ė, the task Jacobian J and J̇q̇ (see [`task`]), and
//! the damped right inverse `J# = Jᵀ (J Jᵀ + λ² I)⁻¹` with the damping λ of
//! [`SingularityDamping`] (zero away from a singularity; σ_min is the
//! smallest singular value of J). A task acceleration `a` is realised by
//!
//! ```text
//! q̈(a) = J# (a − J̇q̇) + P q̈₀,     τ(a) = M^ q̈(a) + h^,
//! ```
//!
//! where, for a redundant arm (N > M) only, `P = I − J# J` projects the
//! null-space term `q̈₀` of a [`NullSpacePosture`] (joint damping toward a
//! posture; `q̈₀ = 0` without one) into the motions the task does not see;
//! for N = M there is no null space and no such term. `P` is the kinematic projector, not the
//! dynamically consistent one: exact in the task while J# is the exact
//! inverse, it leaks slightly into the task where J# is damped.
//!
//! # The laws
//!
//! * [`ArmRmac`]: `a = ẍ_d + Kv ė + Kp e`, `τ = τ(a)` clipped to the bound.
//! * [`ArmPointwiseOptimal`]: the torque in the box closest to producing
//!   the same `a`: `min ||a − (J M^⁻¹ (τ − h^) + J̇q̇)||²_Q`, for a redundant
//!   arm plus `w₀ ||P (M^⁻¹ (τ − h^) − q̈₀)||²`, which makes the QP strictly
//!   convex and, when the bound does not bind, gives exactly RMAC's torque
//!   (its small ridge is centred on that torque, so it biases nothing).
//! * [`ArmPdOptimal`]: the paper's law with 2M gains (kv and kp per task
//!   axis) as the decision variable, 2N + 2M rows (`|G k + r| <= τ_max`,
//!   `k >= 0`) in the order of the paper's eq. 22, solved by Hildreth's
//!   method specialised to the QP's structure (`gain_qp`; the dense
//!   [`Hildreth`](crate::qp::Hildreth) path stays as
//!   [`ArmPdOptimal::dense_reference`]).
//! * [`ArmMpc`]: a model-predictive law over a 100 ms plan, one
//!   box-constrained DDP iteration per cycle (`mpc`), which needs the
//!   desired motion ahead ([`ArmPreview`], through
//!   [`ArmLaw::step_with_preview`]).
//!
//! Every torque leaves through [`ArmTorqueLimits::bound`] as a
//! [`BoundedArmTorque`]: finite and within the bound whatever the state,
//! model or gains (`tests.rs` checks it with proptest). Nothing allocates in
//! a step; the QP scratch space lives in the law.

mod gain_qp;
pub mod ik;
mod limits;
mod mpc;
mod pd_optimal;
mod pointwise_optimal;
mod rmac;
pub mod task;

pub use limits::{ArmTorqueLimits, ArmTorqueLimitsError, BoundedArmTorque};
pub use mpc::{
    ArmMpc, ArmMpcSettings, ArmPreview, JointDampingReference, LinearisedPreview, TaskPreview,
    MAX_MPC_ITERATIONS, MPC_INTERVALS, MPC_INTERVAL_PERIODS,
};
pub use pd_optimal::{check_horizons, ArmPdOptimal, ArmPdOptimalSettings, ArmPdProblem, PdTarget};
pub use pointwise_optimal::{ArmPointwiseOptimal, ArmPointwiseOptimalSettings};
pub use rmac::{ArmRmac, ArmRmacSettings};
pub use task::{
    ArmTask, JointSpaceTask, PlanarTipTask, TaskLinearisation, TipPoseTask, TipPositionTask,
};

use crate::law::{Fallback, SingularityDamping};
use crate::model::chain::{JointMatrix, JointVector, SerialChain};
use crate::model::ArmDynamics;
use crate::qp::QpStatus;
use crate::settings::{non_negative, SettingsError};
use nalgebra::{Cholesky, SMatrix, SVector};

/// Joint positions and rates of an `N`-joint arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState<const N: usize> {
    /// Joint positions q (rad, m).
    pub q: JointVector<N>,
    /// Joint rates q̇ (rad/s, m/s).
    pub qd: JointVector<N>,
}

impl From<crate::model::JointState2> for ArmState<2> {
    /// The SCARA's state as an arm's (the same numbers).
    fn from(s: crate::model::JointState2) -> Self {
        Self { q: s.q, qd: s.qd }
    }
}

impl From<ArmState<2>> for crate::model::JointState2 {
    /// A two-joint arm's state as the SCARA's (the same numbers).
    fn from(s: ArmState<2>) -> Self {
        Self { q: s.q, qd: s.qd }
    }
}

/// The null-space term of a redundant arm: joint damping toward a posture,
/// `q̈₀ = k_p (q_posture − q) − k_d q̇`, applied through the projector
/// `P = I − J# J` so that the task does not see it. Ignored when N equals
/// the task dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NullSpacePosture<const N: usize> {
    /// The posture the free motions are pulled toward (rad, m).
    pub posture: JointVector<N>,
    /// Stiffness toward the posture (1/s², >= 0).
    pub stiffness_1_s2: f64,
    /// Joint damping (1/s, >= 0).
    pub damping_1_s: f64,
}

impl<const N: usize> NullSpacePosture<N> {
    /// Checks the posture is finite and both gains are finite and >= 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if !self.posture.iter().all(|v| v.is_finite()) {
            return Err(SettingsError::new(
                "posture",
                "every joint's posture must be a finite number",
            ));
        }
        non_negative("stiffness_1_s2", self.stiffness_1_s2)?;
        non_negative("damping_1_s", self.damping_1_s).map(|_| ())
    }

    /// The null-space acceleration `q̈₀` at `state` (rad/s², m/s²).
    pub fn acceleration(&self, state: &ArmState<N>) -> JointVector<N> {
        (self.posture - state.q) * self.stiffness_1_s2 - state.qd * self.damping_1_s
    }
}

/// Diagnostics of one arm-law step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmDiagnostics {
    /// QP sweeps (Hildreth iterations); 0 for RMAC or an unconstrained optimum.
    pub qp_iterations: u32,
    /// QP outcome; `None` for RMAC.
    pub qp_status: Option<QpStatus>,
    /// Bit i set when the QP's constraint row i was active (rows below 32).
    pub qp_active_rows: u32,
    /// Bit i set when joint i's torque is at its bound.
    pub torque_at_bound: u32,
    /// Fallback used, if any.
    pub fallback: Fallback,
    /// Damping λ of the inverse Jacobian near a singularity (task units per
    /// joint unit); 0 away from it.
    pub jacobian_damping: f64,
}

/// The result of one arm-law step: a bounded torque, the gains and what
/// happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLawOutput<const N: usize, const M: usize> {
    /// Commanded joint torque, finite and within the bound (N·m, N).
    pub torque: BoundedArmTorque<N>,
    /// Velocity gains used per task axis (1/s).
    pub kv: SVector<f64, M>,
    /// Position gains used per task axis (1/s²).
    pub kp: SVector<f64, M>,
    /// What the law did.
    pub diagnostics: ArmDiagnostics,
}

/// A bounded-torque law for an `N`-joint arm and a task of dimension `M`
/// over the controller's model `D` (any [`ArmDynamics`]; a serial chain
/// unless said otherwise): pure, deterministic, allocation-free per step.
pub trait ArmLaw<const N: usize, const M: usize, D: ArmDynamics<N> + ?Sized = SerialChain<N>> {
    /// The torque for the measured `state`, given the `task` linearised at
    /// it, with the controller's model `model`.
    fn step(
        &mut self,
        model: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) -> ArmLawOutput<N, M>;

    /// The same with the desired motion ahead of the control time, for a
    /// law that plans ([`ArmMpc`]); the others ignore `preview`.
    fn step_with_preview(
        &mut self,
        model: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
        preview: &dyn ArmPreview<N, M, D>,
    ) -> ArmLawOutput<N, M> {
        let _ = preview;
        self.step(model, state, task)
    }

    /// Forgets state carried between cycles (the QP's warm start).
    fn reset(&mut self) {}
}

/// One control step: linearise `task` against `desired` at `state`, then
/// step `law`.
pub fn control_step<
    const N: usize,
    const M: usize,
    D: ArmDynamics<N> + ?Sized,
    T: ArmTask<N, M>,
>(
    law: &mut impl ArmLaw<N, M, D>,
    model: &D,
    task: &T,
    state: &ArmState<N>,
    desired: &T::Desired,
) -> ArmLawOutput<N, M> {
    let linearised = task.linearise(model, state, desired);
    law.step(model, state, &linearised)
}

/// Checks per-axis weights or gains: every entry finite and > 0 (`positive`)
/// or >= 0.
pub(crate) fn check_each<const M: usize>(
    field: &str,
    values: &[f64; M],
    positive: bool,
) -> Result<(), SettingsError> {
    for (i, v) in values.iter().enumerate() {
        let ok = v.is_finite() && (*v > 0.0 || (!positive && *v == 0.0));
        if !ok {
            let bound = if positive { "> 0" } else { ">= 0" };
            return Err(SettingsError::new(
                format!("{field}[{i}]"),
                format!("{v:?} must be a finite number {bound}"),
            ));
        }
    }
    Ok(())
}

/// Everything the laws need about the arm and the task at the measured
/// state, computed once per step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ArmLinearisation<const N: usize, const M: usize> {
    /// The task's error and kinematics.
    pub task: TaskLinearisation<N, M>,
    /// Controller-model mass matrix M^ (kg·m², kg).
    pub mass: JointMatrix<N>,
    /// Controller-model bias h^ with gravity (N·m, N).
    pub bias: JointVector<N>,
    /// Damped right inverse J#.
    pub jacobian_inverse: SMatrix<f64, N, M>,
    /// Damping λ used; 0 away from a singularity.
    pub damping: f64,
    /// The projected null-space acceleration P q̈₀ (zero unless N > M and a
    /// posture is given: without one the free motions get q̈₀ = 0).
    pub null_acceleration: JointVector<N>,
    /// The projector P = I − J# J when N > M (a redundant arm).
    pub projector: Option<JointMatrix<N>>,
}

impl<const N: usize, const M: usize> ArmLinearisation<N, M> {
    /// The model terms of `model` at `state` for `task`.
    pub fn new<D: ArmDynamics<N> + ?Sized>(
        model: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
        damping: &SingularityDamping,
        posture: Option<&NullSpacePosture<N>>,
    ) -> Self {
        let (jacobian_inverse, lambda) = damped_right_inverse(&task.jacobian, damping);
        let projector =
            (N > M).then(|| JointMatrix::<N>::identity() - jacobian_inverse * task.jacobian);
        let null_acceleration = match (posture, &projector) {
            (Some(p), Some(projector)) => projector * p.acceleration(state),
            _ => JointVector::<N>::zeros(),
        };
        let (mass, bias) = model.mass_and_bias(&state.q, &state.qd);
        Self {
            task: *task,
            mass,
            bias,
            jacobian_inverse,
            damping: lambda,
            null_acceleration,
            projector,
        }
    }

    /// The joint acceleration `J# (a − J̇q̇) + P q̈₀` that realises task
    /// acceleration `a`.
    pub fn joint_acceleration_for(&self, a: &SVector<f64, M>) -> JointVector<N> {
        self.jacobian_inverse * (a - self.task.jdot_qdot) + self.null_acceleration
    }

    /// The torque `M^ q̈(a) + h^` that realises task acceleration `a` under
    /// the controller's model.
    pub fn torque_for(&self, a: &SVector<f64, M>) -> JointVector<N> {
        self.mass * self.joint_acceleration_for(a) + self.bias
    }
}

/// `(J#, λ)`: the damped right inverse `Jᵀ (J Jᵀ + λ² I)⁻¹` with
/// `λ² = λ_max² (1 − (σ_min / threshold)²)` below the threshold and 0 above
/// it (then the exact right inverse; for a square J, J⁻¹). All zero when
/// even the damped system cannot be solved (a non-finite J).
fn damped_right_inverse<const N: usize, const M: usize>(
    j: &SMatrix<f64, M, N>,
    damping: &SingularityDamping,
) -> (SMatrix<f64, N, M>, f64) {
    let jjt = j * j.transpose();
    if !jjt.iter().all(|v| v.is_finite()) {
        return (SMatrix::zeros(), 0.0);
    }
    let smallest = smallest_eigenvalue(&jjt).max(0.0);
    let ratio = smallest.sqrt() / damping.threshold_m;
    let lambda2 = if ratio < 1.0 {
        damping.max_damping_m * damping.max_damping_m * (1.0 - ratio * ratio)
    } else {
        0.0
    };
    let solve = |reg: f64| {
        Cholesky::new(jjt + SMatrix::<f64, M, M>::identity() * reg).map(|c| c.solve(j).transpose())
    };
    if lambda2 == 0.0 {
        if let Some(inverse) = solve(0.0) {
            return (inverse, 0.0);
        }
    }
    match solve(lambda2.max(f64::MIN_POSITIVE)) {
        Some(inverse) => (inverse, lambda2.sqrt()),
        None => (SMatrix::zeros(), lambda2.sqrt()),
    }
}

/// The smallest eigenvalue of the symmetric matrix `a`, by cyclic Jacobi
/// rotations until the off-diagonal part is below 1e-15 of the whole (at
/// most 50 sweeps; a 6 × 6 matrix takes about 6). nalgebra's eigen
/// decomposition needs a size it can reduce by one, which a const generic
/// size is not.
pub(crate) fn smallest_eigenvalue<const M: usize>(a: &SMatrix<f64, M, M>) -> f64 {
    let mut a = *a;
    let total = a.norm_squared();
    for _ in 0..50 {
        let mut off = 0.0;
        for p in 0..M {
            for q in p + 1..M {
                off += 2.0 * a[(p, q)] * a[(p, q)];
            }
        }
        if off <= 1e-30 * total || !off.is_finite() {
            break;
        }
        for p in 0..M {
            for q in p + 1..M {
                let apq = a[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..M {
                    let (akp, akq) = (a[(k, p)], a[(k, q)]);
                    a[(k, p)] = c * akp - s * akq;
                    a[(k, q)] = s * akp + c * akq;
                }
                for k in 0..M {
                    let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                    a[(p, k)] = c * apk - s * aqk;
                    a[(q, k)] = s * apk + c * aqk;
                }
            }
        }
    }
    (0..M).map(|i| a[(i, i)]).fold(f64::INFINITY, f64::min)
}

/// The fallback for a step whose bounded torque was (`finite`) or was not
/// finite before the bound.
pub(crate) fn after_bound(fallback: Fallback, finite: bool) -> Fallback {
    if finite {
        fallback
    } else {
        Fallback::ZeroTorque
    }
}

#[cfg(test)]
mod tests;
