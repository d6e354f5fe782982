//! The per-cycle linearisation every law shares: kinematics, a damped inverse
//! Jacobian, and the controller's model terms at the measured state.

use crate::model::{JointState2, Mat2, Scara, Task2};
use crate::path::PathSample;
use crate::settings::{positive, SettingsError};
use serde::{Deserialize, Serialize};

/// Damped least-squares inverse of the Jacobian near singular configurations
/// (Nakamura–Hanafusa style): `J# = J' (J J' + lambda² I)^-1`, with
/// `lambda² = max_damping_m² (1 − (sigma_min / threshold_m)²)` when the smallest
/// singular value `sigma_min` of J falls below `threshold_m`, and 0 otherwise, so
/// the exact inverse is used away from the singularity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SingularityDamping {
    /// Smallest singular value of J below which damping starts (m/rad).
    pub threshold_m: f64,
    /// Damping reached at the singularity itself (m/rad).
    pub max_damping_m: f64,
}

impl Default for SingularityDamping {
    fn default() -> Self {
        Self {
            threshold_m: 0.01,
            max_damping_m: 0.01,
        }
    }
}

impl SingularityDamping {
    /// Checks that both values are finite and positive.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("threshold_m", self.threshold_m)?;
        positive("max_damping_m", self.max_damping_m).map(|_| ())
    }
}

/// Everything a law needs about the arm at the measured state, computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSpace {
    /// Tip position x (m).
    pub tip: Task2,
    /// Tip velocity J qd (m/s).
    pub tip_velocity: Task2,
    /// Position error e = x_d − x (m).
    pub e: Task2,
    /// Velocity error edot = xdot_d − J qd (m/s).
    pub edot: Task2,
    /// Jacobian J (m/rad).
    pub jacobian: Mat2,
    /// Damped inverse Jacobian J# (rad/m).
    pub jacobian_inverse: Mat2,
    /// Damping used (m/rad); 0 away from singularities.
    pub damping_m: f64,
    /// Jdot qd (m/s²).
    pub jdot_qdot: Task2,
    /// Controller-model mass matrix M^ (kg·m²).
    pub mass: Mat2,
    /// Controller-model Coriolis/centripetal torque c^ (N·m).
    pub bias: Task2,
}

impl TaskSpace {
    /// Linearises `model` at `state` against the `desired` tip motion.
    pub fn new(
        model: &Scara,
        state: &JointState2,
        desired: &PathSample,
        damping: &SingularityDamping,
    ) -> Self {
        let j = model.jacobian(&state.q);
        let tip = model.forward_kinematics(&state.q);
        let tip_velocity = j * state.qd;
        let (jacobian_inverse, damping_m) = damped_inverse(&j, damping);
        Self {
            tip,
            tip_velocity,
            e: desired.position - tip,
            edot: desired.velocity - tip_velocity,
            jacobian: j,
            jacobian_inverse,
            damping_m,
            jdot_qdot: model.jdot_qdot(&state.q, &state.qd),
            mass: model.mass_matrix(&state.q),
            bias: model.bias(&state.q, &state.qd),
        }
    }

    /// The torque `M^ J# (a − Jdot qd) + c^` that realises tip acceleration `a`
    /// under the controller's model (N·m).
    pub fn torque_for(&self, a: &Task2) -> Task2 {
        self.mass * (self.jacobian_inverse * (a - self.jdot_qdot)) + self.bias
    }
}

/// Returns (J#, lambda) for a 2x2 Jacobian.
fn damped_inverse(j: &Mat2, damping: &SingularityDamping) -> (Mat2, f64) {
    let jjt = j * j.transpose();
    let tr = jjt.trace();
    let det = jjt.determinant();
    let disc = (tr * tr - 4.0 * det).max(0.0).sqrt();
    let sigma_min = ((tr - disc) / 2.0).max(0.0).sqrt();
    let ratio = sigma_min / damping.threshold_m;
    let lambda2 = if ratio < 1.0 {
        damping.max_damping_m * damping.max_damping_m * (1.0 - ratio * ratio)
    } else {
        0.0
    };
    if lambda2 == 0.0 {
        if let Some(inv) = j.try_inverse() {
            return (inv, 0.0);
        }
    }
    let reg = jjt + Mat2::identity() * lambda2.max(f64::MIN_POSITIVE);
    let inv = reg.try_inverse().unwrap_or_else(Mat2::zeros);
    (j.transpose() * inv, lambda2.sqrt())
}
