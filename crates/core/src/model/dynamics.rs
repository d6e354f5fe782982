//! The one model abstraction every algorithm above the model is written
//! against: [`ArmDynamics`], what the laws, the plant, a model-predictive law
//! and the offline bound ask of an arm of `N` joints (mass matrix, bias with
//! gravity, forward dynamics and its derivatives, and the tip's kinematics).
//!
//! Two models implement it: [`SerialChain`], any serial arm by the recursive
//! algorithms, and [`Scara`], the paper's two-joint arm in closed form (its
//! fast model, and the reference the chain is checked against). The pair
//! follows Pinocchio's habit of one model and many algorithms: an
//! algorithm takes `&impl ArmDynamics<N>` and does not know which it got.
//!
//! The tip's kinematics come as one [`TipKinematics`], computed in one pass
//! over the links, because a task needs the pose, the Jacobian and J̇q̇ at
//! the same state; likewise [`ArmDynamics::mass_and_bias`].

use super::chain::{ForwardDynamicsDerivatives, Jacobian3, JointMatrix, JointVector, SerialChain};
use super::Scara;
use nalgebra::{Cholesky, Isometry3, Matrix2, Translation3, UnitQuaternion, Vector2, Vector3};

/// The tip frame's kinematics at one state `(q, q̇)`, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipKinematics<const N: usize> {
    /// Pose of the tip frame (m, rotation).
    pub pose: Isometry3<f64>,
    /// Linear part of the geometric Jacobian: tip velocity = `linear q̇` (m/s).
    pub jacobian_linear: Jacobian3<N>,
    /// Angular part: tip angular velocity = `angular q̇` (rad/s).
    pub jacobian_angular: Jacobian3<N>,
    /// Linear velocity-product acceleration J̇q̇ of the tip point (m/s²).
    pub jdot_qdot_linear: Vector3<f64>,
    /// Angular velocity-product acceleration J̇q̇ (rad/s²).
    pub jdot_qdot_angular: Vector3<f64>,
}

/// The rigid-body model of an `N`-joint arm, as the algorithms above it
/// use it. Pure, deterministic and allocation-free; SI units (kg, m, rad,
/// s, N·m or N for a prismatic joint). Gravity is part of the model: the
/// bias and the forward dynamics include it.
pub trait ArmDynamics<const N: usize> {
    /// Mass matrix M(q), symmetric positive definite for a valid model.
    fn mass_matrix(&self, q: &JointVector<N>) -> JointMatrix<N>;

    /// Bias torque h(q, q̇): Coriolis, centripetal and gravity.
    fn bias(&self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N>;

    /// `(M(q), h(q, q̇))` together, for a model that shares work between
    /// them; the default computes each.
    fn mass_and_bias(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> (JointMatrix<N>, JointVector<N>) {
        (self.mass_matrix(q), self.bias(q, qd))
    }

    /// Forward dynamics q̈ = M⁻¹ (τ − h) under `tau`, or `None` when the
    /// mass matrix is not positive definite.
    fn forward_dynamics(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tau: &JointVector<N>,
    ) -> Option<JointVector<N>>;

    /// Forward dynamics and its partial derivatives by q, q̇ and τ, for a
    /// DDP; `None` as [`ArmDynamics::forward_dynamics`].
    fn forward_dynamics_derivatives(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tau: &JointVector<N>,
    ) -> Option<ForwardDynamicsDerivatives<N>>;

    /// The tip frame's pose, Jacobian and J̇q̇ at `(q, q̇)`, in one pass.
    fn tip_kinematics(&self, q: &JointVector<N>, qd: &JointVector<N>) -> TipKinematics<N>;

    /// [`ArmDynamics::tip_kinematics`] at rest (q̇ = 0): the pose and the
    /// Jacobian, with J̇q̇ zero, for a cost that needs no J̇q̇; a model may
    /// skip J̇q̇'s pass over the links. The default calls
    /// [`ArmDynamics::tip_kinematics`] with q̇ = 0.
    fn tip_kinematics_at_rest(&self, q: &JointVector<N>) -> TipKinematics<N> {
        self.tip_kinematics(q, &JointVector::<N>::zeros())
    }

    /// The tip frame's pose in the base frame at `q`.
    fn tip_pose(&self, q: &JointVector<N>) -> Isometry3<f64>;

    /// The tip frame's origin in the base frame at `q` (m): the translation
    /// of [`ArmDynamics::tip_pose`], for a model that finds it without the
    /// orientation.
    fn tip_position(&self, q: &JointVector<N>) -> Vector3<f64> {
        self.tip_pose(q).translation.vector
    }
}

impl<const N: usize> ArmDynamics<N> for SerialChain<N> {
    fn mass_matrix(&self, q: &JointVector<N>) -> JointMatrix<N> {
        SerialChain::mass_matrix(self, q)
    }

    fn bias(&self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        SerialChain::bias(self, q, qd)
    }

    fn mass_and_bias(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> (JointMatrix<N>, JointVector<N>) {
        SerialChain::mass_and_bias(self, q, qd)
    }

    fn forward_dynamics(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tau: &JointVector<N>,
    ) -> Option<JointVector<N>> {
        SerialChain::forward_dynamics(self, q, qd, tau)
    }

    fn forward_dynamics_derivatives(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tau: &JointVector<N>,
    ) -> Option<ForwardDynamicsDerivatives<N>> {
        SerialChain::forward_dynamics_derivatives(self, q, qd, tau)
    }

    fn tip_kinematics(&self, q: &JointVector<N>, qd: &JointVector<N>) -> TipKinematics<N> {
        SerialChain::tip_kinematics(self, q, qd)
    }

    fn tip_kinematics_at_rest(&self, q: &JointVector<N>) -> TipKinematics<N> {
        SerialChain::tip_kinematics_at_rest(self, q)
    }

    fn tip_pose(&self, q: &JointVector<N>) -> Isometry3<f64> {
        SerialChain::tip_pose(self, q)
    }

    fn tip_position(&self, q: &JointVector<N>) -> Vector3<f64> {
        SerialChain::tip_position(self, q)
    }
}

/// The SCARA's closed form: its two joints turn about vertical axes through
/// the base origin and the elbow, the tip frame sits at the end of link 2
/// (x along the link), and gravity does not load the joints. Each term is
/// exactly [`Scara`]'s own (the same floating-point operations), and
/// agrees with [`scara_chain`](super::scara_chain)'s recursive algorithms to
/// rounding (`tests.rs`).
impl ArmDynamics<2> for Scara {
    fn mass_matrix(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        Scara::mass_matrix(self, q)
    }

    fn bias(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Vector2<f64> {
        Scara::bias(self, q, qd)
    }

    fn forward_dynamics(
        &self,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        tau: &Vector2<f64>,
    ) -> Option<Vector2<f64>> {
        Some(Scara::forward_dynamics(self, q, qd, tau))
    }

    /// q̈ = M⁻¹ (τ − h) with M and h depending on q₂ only:
    /// ∂q̈/∂q₂ = −M⁻¹ (∂M/∂q₂ q̈ + ∂h/∂q₂), ∂q̈/∂q̇ = −M⁻¹ ∂h/∂q̇,
    /// ∂q̈/∂τ = M⁻¹.
    fn forward_dynamics_derivatives(
        &self,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        tau: &Vector2<f64>,
    ) -> Option<ForwardDynamicsDerivatives<2>> {
        let mass = Scara::mass_matrix(self, q);
        let cholesky = Cholesky::new(mass)?;
        let qdd = Scara::forward_dynamics(self, q, qd, tau);
        let inverse = cholesky.inverse();
        let minv = (inverse + inverse.transpose()) * 0.5;
        let (s2, c2) = q[1].sin_cos();
        let (b11, b12, g) = self.coefficients();
        let d_mass_d_q2 = Matrix2::new(b11, b12, b12, 0.0) * (-s2);
        let velocity_products = Vector2::new(-(2.0 * qd[0] * qd[1] + qd[1] * qd[1]), qd[0] * qd[0]);
        let d_bias_d_q2 = velocity_products * (g * c2);
        let mut d_tau_d_q = Matrix2::zeros();
        d_tau_d_q.set_column(1, &(d_mass_d_q2 * qdd + d_bias_d_q2));
        let d_tau_d_qd =
            Matrix2::new(-2.0 * qd[1], -2.0 * (qd[0] + qd[1]), 2.0 * qd[0], 0.0) * (g * s2);
        Some(ForwardDynamicsDerivatives {
            qdd,
            d_qdd_d_q: -(minv * d_tau_d_q),
            d_qdd_d_qd: -(minv * d_tau_d_qd),
            d_qdd_d_tau: minv,
        })
    }

    fn tip_kinematics(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> TipKinematics<2> {
        let planar = Scara::jacobian(self, q);
        let mut jacobian_linear = Jacobian3::<2>::zeros();
        jacobian_linear.fixed_rows_mut::<2>(0).copy_from(&planar);
        let mut jacobian_angular = Jacobian3::<2>::zeros();
        jacobian_angular.row_mut(2).fill(1.0);
        let jdq = Scara::jdot_qdot(self, q, qd);
        TipKinematics {
            pose: ArmDynamics::tip_pose(self, q),
            jacobian_linear,
            jacobian_angular,
            jdot_qdot_linear: Vector3::new(jdq.x, jdq.y, 0.0),
            jdot_qdot_angular: Vector3::zeros(),
        }
    }

    fn tip_pose(&self, q: &Vector2<f64>) -> Isometry3<f64> {
        let tip = Scara::forward_kinematics(self, q);
        Isometry3::from_parts(
            Translation3::new(tip.x, tip.y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[0] + q[1]),
        )
    }

    fn tip_position(&self, q: &Vector2<f64>) -> Vector3<f64> {
        let tip = Scara::forward_kinematics(self, q);
        Vector3::new(tip.x, tip.y, 0.0)
    }
}

#[cfg(test)]
mod tests;
