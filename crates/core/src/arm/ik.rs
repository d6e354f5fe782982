//! Inverse kinematics of any task ([`ArmTask`]): the joint positions that
//! put the task error to zero, by damped least-squares Newton steps on the
//! task Jacobian from an initial guess,
//!
//! ```text
//! q ← q + Jᵀ (J Jᵀ + λ² I)⁻¹ e(q),
//! ```
//!
//! with a small fixed damping λ, so that a redundant arm moves as little as
//! the task allows (the least-norm step) and a step near a singularity stays
//! bounded. A step that does not reduce the error is halved (at most
//! [`MAX_HALVINGS`] times). It is set-up code (a start posture), not the
//! cycle: pure and allocation-free all the same.

use super::{damped_right_inverse, ArmState, ArmTask};
use crate::law::SingularityDamping;
use crate::model::chain::{JointVector, SerialChain};
use nalgebra::{Cholesky, SMatrix};

/// Newton steps [`solve`] takes at most.
pub const MAX_ITERATIONS: u32 = 50;

/// Task error norm [`solve`] accepts (m, or m and rad for the pose task):
/// far below a control law's resolution.
pub const TOLERANCE: f64 = 1e-10;

/// Damping λ of the Newton step (task units per joint unit).
pub const STEP_DAMPING: f64 = 1e-4;

/// Halvings of one step that does not reduce the error.
pub const MAX_HALVINGS: u32 = 20;

/// Why no posture was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkError {
    /// The task error stayed above [`TOLERANCE`] after [`MAX_ITERATIONS`]
    /// steps (the target is out of reach, or behind a singularity from the
    /// guess).
    NotConverged {
        /// The task error norm left (task units).
        residual: f64,
    },
    /// The posture found puts joint `joint` (0 = the first) at
    /// `position_rad`, outside its limits `[lower, upper]`.
    OutsideLimits {
        /// Which joint.
        joint: usize,
        /// Its position (rad, m).
        position_rad: f64,
        /// Its lower limit (rad, m).
        lower: f64,
        /// Its upper limit (rad, m).
        upper: f64,
    },
}

impl std::fmt::Display for IkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotConverged { residual } => write!(
                f,
                "inverse kinematics did not converge in {MAX_ITERATIONS} steps (task error left {residual:.3e})"
            ),
            Self::OutsideLimits {
                joint,
                position_rad,
                lower,
                upper,
            } => write!(
                f,
                "the posture found puts joint {} at {position_rad:.4}, outside its limits [{lower}, {upper}]",
                joint + 1
            ),
        }
    }
}

impl std::error::Error for IkError {}

/// The posture of `chain` at which `task` has no error against `desired`,
/// from the initial guess `guess`, inside `limits` (lower and upper per
/// joint; infinite for none). Its velocity part is not used.
pub fn solve<const N: usize, const M: usize, T: ArmTask<N, M>>(
    chain: &SerialChain<N>,
    task: &T,
    desired: &T::Desired,
    guess: &JointVector<N>,
    limits: &[[f64; 2]; N],
) -> Result<JointVector<N>, IkError> {
    let error_at = |q: &JointVector<N>| {
        let state = ArmState {
            q: *q,
            qd: JointVector::<N>::zeros(),
        };
        task.linearise(chain, &state, desired)
    };
    let mut q = *guess;
    let mut lin = error_at(&q);
    let mut residual = lin.e.norm();
    let mut iterations = 0;
    loop {
        if residual <= TOLERANCE {
            break;
        }
        if iterations == MAX_ITERATIONS || !residual.is_finite() {
            return Err(IkError::NotConverged { residual });
        }
        iterations += 1;
        let j = lin.jacobian;
        let damped = j * j.transpose() + SMatrix::<f64, M, M>::identity() * STEP_DAMPING.powi(2);
        let Some(step) = Cholesky::new(damped).map(|c| j.transpose() * c.solve(&lin.e)) else {
            return Err(IkError::NotConverged { residual });
        };
        let mut scale = 1.0;
        let mut halvings = 0;
        loop {
            let trial = q + step * scale;
            let trial_lin = error_at(&trial);
            let trial_residual = trial_lin.e.norm();
            if trial_residual < residual || halvings == MAX_HALVINGS {
                q = trial;
                lin = trial_lin;
                residual = trial_residual;
                break;
            }
            scale *= 0.5;
            halvings += 1;
        }
    }
    for (joint, ([lower, upper], position_rad)) in limits.iter().zip(q.iter()).enumerate() {
        if !(*lower..=*upper).contains(position_rad) {
            return Err(IkError::OutsideLimits {
                joint,
                position_rad: *position_rad,
                lower: *lower,
                upper: *upper,
            });
        }
    }
    Ok(q)
}

/// The joint rates at posture `q` that give `task` the rate `desired` asks
/// for: `q̇ = J# ẋ_d` with the damped right inverse of the laws
/// (`damping`; the least-norm rates of a redundant arm, exact away from a
/// singularity).
pub fn rates_for<const N: usize, const M: usize, T: ArmTask<N, M>>(
    chain: &SerialChain<N>,
    task: &T,
    desired: &T::Desired,
    q: &JointVector<N>,
    damping: &SingularityDamping,
) -> JointVector<N> {
    let state = ArmState {
        q: *q,
        qd: JointVector::<N>::zeros(),
    };
    // At rest the rate error is the desired rate itself.
    let lin = task.linearise(chain, &state, desired);
    let (inverse, _) = damped_right_inverse(&lin.jacobian, damping);
    inverse * lin.edot
}
