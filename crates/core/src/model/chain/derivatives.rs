//! Exact first derivatives of the chain's inverse and forward dynamics with
//! respect to the joint positions, rates and torques, for the offline bound's
//! DDP and a model-predictive law.
//!
//! Method: forward-mode differentiation by hand of the recursive
//! Newton–Euler algorithm. Beside every quantity of the recursion (a link's
//! spatial velocity and acceleration on the way out, the spatial force it
//! passes to its parent on the way back) runs its derivative along every
//! joint variable q_j and q̇_j: the chain rule applied to each line of
//! [`SerialChain::inverse_dynamics`], plus, at link j, the derivative of
//! link j's own pose with respect to q_j (a revolute joint turns its frame
//! about its axis a, so ∂Rᵀx/∂q_j = −a × Rᵀx; a prismatic joint slides its
//! origin along R a). No finite differences and no truncation: the results
//! are the derivatives of the same floating-point recursion, exact up to
//! rounding. Cost: O(N²); link i's motion depends on joints 0..=i only, so
//! the outward pass carries i + 1 derivatives at link i, and on the way back
//! a link adds its own terms to those i + 1 and only carries the others to
//! its parent. The link poses are computed once per call.
//!
//! Forward dynamics q̈ = M(q)⁻¹ (τ − h(q, q̇)) is differentiated through the
//! identity ID(q, q̇, FD(q, q̇, τ)) = τ: at q̈ = FD(q, q̇, τ),
//! ∂q̈/∂q = −M⁻¹ ∂ID/∂q, ∂q̈/∂q̇ = −M⁻¹ ∂ID/∂q̇ and ∂q̈/∂τ = M⁻¹
//! (the route of Carpentier and Mansard 2018, *Analytical derivatives of
//! rigid body dynamics algorithms*, §IV, with the inverse-dynamics
//! derivatives obtained by forward mode instead of their recursions).
//!
//! Units: an entry (i, j) has the unit of the numerator's joint i over the
//! denominator's joint j, e.g. ∂τ_i/∂q_j in N·m/rad between two revolute
//! joints, N/m between two prismatic ones, N·m/m or N/rad across.

use super::{JointKind, JointMatrix, JointVector, LinkPoses, SerialChain};
use nalgebra::{Cholesky, Matrix3, Vector3};

/// The inverse dynamics τ = ID(q, q̇, q̈) (gravity included) and its partial
/// derivatives at one state; ∂τ/∂q̈ is the mass matrix
/// ([`SerialChain::mass_matrix`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseDynamicsDerivatives<const N: usize> {
    /// τ = ID(q, q̇, q̈) (N·m for revolute joints, N for prismatic ones).
    pub tau: JointVector<N>,
    /// ∂τ/∂q: entry (i, j) is ∂τ_i/∂q_j (N·m/rad, N/m; N·m/m or N/rad across).
    pub d_tau_d_q: JointMatrix<N>,
    /// ∂τ/∂q̇: entry (i, j) is ∂τ_i/∂q̇_j (N·m·s/rad, N·s/m; mixed across).
    pub d_tau_d_qd: JointMatrix<N>,
}

/// Forward dynamics q̈ = FD(q, q̇, τ) (gravity included) and its partial
/// derivatives at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForwardDynamicsDerivatives<const N: usize> {
    /// q̈ = FD(q, q̇, τ) (rad/s², m/s²), bit for bit what
    /// [`SerialChain::forward_dynamics`] returns.
    pub qdd: JointVector<N>,
    /// ∂q̈/∂q: entry (i, j) is ∂q̈_i/∂q_j (1/s² between like joints; m/(rad·s²)
    /// or rad/(m·s²) across).
    pub d_qdd_d_q: JointMatrix<N>,
    /// ∂q̈/∂q̇: entry (i, j) is ∂q̈_i/∂q̇_j (1/s between like joints; mixed across).
    pub d_qdd_d_qd: JointMatrix<N>,
    /// ∂q̈/∂τ = M(q)⁻¹, symmetric (1/(kg·m²) between revolute joints, 1/kg
    /// between prismatic ones; 1/(kg·m) across).
    pub d_qdd_d_tau: JointMatrix<N>,
}

/// The derivatives of one link's velocity `(w, v)` (rad/s, m/s) and
/// acceleration `(ẇ, v̇)` (rad/s², m/s²), in its own frame, by one joint
/// variable.
#[derive(Debug, Clone, Copy)]
struct MotionTangent {
    w: Vector3<f64>,
    v: Vector3<f64>,
    dw: Vector3<f64>,
    dv: Vector3<f64>,
}

impl MotionTangent {
    const ZERO: Self = Self {
        w: Vector3::new(0.0, 0.0, 0.0),
        v: Vector3::new(0.0, 0.0, 0.0),
        dw: Vector3::new(0.0, 0.0, 0.0),
        dv: Vector3::new(0.0, 0.0, 0.0),
    };

    /// This tangent of a parent's motion seen from the child's frame, which
    /// has rotation `r` (transposed: `rt`) and origin `p` in the parent's:
    /// `rᵀ w`, `rᵀ (v + w × p)`.
    fn seen_from(&self, rt: &Matrix3<f64>, p: &Vector3<f64>) -> Self {
        Self {
            w: rt * self.w,
            v: rt * (self.v + self.w.cross(p)),
            dw: rt * self.dw,
            dv: rt * (self.dv + self.dw.cross(p)),
        }
    }
}

/// The derivative of a spatial force `(n, f)` (N·m about the frame's
/// origin, N) by one joint variable.
type ForceTangent = (Vector3<f64>, Vector3<f64>);

impl<const N: usize> SerialChain<N> {
    /// The inverse dynamics with gravity, τ = ID(q, q̇, q̈), and its exact
    /// partial derivatives ∂τ/∂q and ∂τ/∂q̇ (forward-mode differentiation of
    /// the Newton–Euler recursion; see the module's documentation).
    pub fn inverse_dynamics_derivatives(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
    ) -> InverseDynamicsDerivatives<N> {
        self.newton_euler_derivatives(&self.link_poses(q), qd, qdd, -self.gravity_m_s2)
    }

    /// Forward dynamics with gravity, q̈ = FD(q, q̇, τ), and its exact partial
    /// derivatives ∂q̈/∂q, ∂q̈/∂q̇ and ∂q̈/∂τ = M⁻¹, from the inverse
    /// dynamics' derivatives at q̈ (see the module's documentation); `None`
    /// when the mass matrix is not positive definite, as
    /// [`SerialChain::forward_dynamics`]. The link poses are computed once.
    pub fn forward_dynamics_derivatives(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tau: &JointVector<N>,
    ) -> Option<ForwardDynamicsDerivatives<N>> {
        let poses = self.link_poses(q);
        let base_acceleration = -self.gravity_m_s2;
        let zero = JointVector::<N>::zeros();
        let bias = self.newton_euler(&poses, qd, &zero, base_acceleration);
        let cholesky = Cholesky::new(self.mass_matrix_of(&poses))?;
        let qdd = cholesky.solve(&(tau - bias));
        let inverse = cholesky.inverse();
        // Exactly symmetric, as M⁻¹ is.
        let minv = (inverse + inverse.transpose()) * 0.5;
        let id = self.newton_euler_derivatives(&poses, qd, &qdd, base_acceleration);
        Some(ForwardDynamicsDerivatives {
            qdd,
            d_qdd_d_q: -(minv * id.d_tau_d_q),
            d_qdd_d_qd: -(minv * id.d_tau_d_qd),
            d_qdd_d_tau: minv,
        })
    }

    /// [`SerialChain::newton_euler`] with the derivatives of every quantity
    /// by every q_k and q̇_k carried beside it.
    fn newton_euler_derivatives(
        &self,
        poses: &LinkPoses<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base_acceleration: Vector3<f64>,
    ) -> InverseDynamicsDerivatives<N> {
        // The links' motion, and its derivatives [link][k] by q_k and q̇_k
        // (zero for k > link).
        let motion = self.link_motion(poses, qd, qdd, base_acceleration);
        let mut by_q = [[MotionTangent::ZERO; N]; N];
        let mut by_qd = [[MotionTangent::ZERO; N]; N];
        for i in 0..N {
            let (r, p) = (&poses.rotation[i], &poses.position[i]);
            let rt = r.transpose();
            let (w, v) = motion.velocity[i];
            let (s_w, s_v) = self.subspace(i);
            let (jw, jv) = (s_w * qd[i], s_v * qd[i]);
            // The parent's motion in this frame (before joint i adds its own).
            let (parent_w, parent_v) = if i == 0 {
                (Vector3::zeros(), Vector3::zeros())
            } else {
                motion.velocity[i - 1]
            };
            let (parent_dw, parent_dv) = if i == 0 {
                (Vector3::zeros(), base_acceleration)
            } else {
                motion.acceleration[i - 1]
            };
            let w_in = rt * parent_w;
            let v_in = rt * (parent_v + parent_w.cross(p));
            let dw_in = rt * parent_dw;
            let dv_in = rt * (parent_dv + parent_dw.cross(p));
            let axis = self.joints[i].axis.into_inner();
            for k in 0..=i {
                let parent = |by: &[[MotionTangent; N]; N]| {
                    if k < i {
                        by[i - 1][k].seen_from(&rt, p)
                    } else {
                        MotionTangent::ZERO
                    }
                };
                let (mut dq, mut dqd) = (parent(&by_q), parent(&by_qd));
                if k == i {
                    // Joint i's own pose by q_i.
                    match self.joints[i].kind {
                        JointKind::Revolute => {
                            // ∂rᵀ/∂q_i x = −a × (rᵀ x).
                            dq.w -= axis.cross(&w_in);
                            dq.v -= axis.cross(&v_in);
                            dq.dw -= axis.cross(&dw_in);
                            dq.dv -= axis.cross(&dv_in);
                        }
                        JointKind::Prismatic => {
                            // ∂p/∂q_i = r a: rᵀ (w × r a) = (rᵀ w) × a.
                            dq.v += w_in.cross(&axis);
                            dq.dv += dw_in.cross(&axis);
                        }
                    }
                    // v = X v_parent + S q̇_i.
                    dqd.w += s_w;
                    dqd.v += s_v;
                    // a = X a_parent + S q̈_i + v × (S q̇_i): its q̇_i term.
                    dqd.dw += w.cross(&s_w);
                    dqd.dv += w.cross(&s_v) + v.cross(&s_w);
                }
                // The rest of the derivative of v × (S q̇_i).
                for t in [&mut dq, &mut dqd] {
                    t.dw += t.w.cross(&jw);
                    t.dv += t.w.cross(&jv) + t.v.cross(&jw);
                }
                by_q[i][k] = dq;
                by_qd[i][k] = dqd;
            }
        }

        let mut out = InverseDynamicsDerivatives {
            tau: JointVector::<N>::zeros(),
            d_tau_d_q: JointMatrix::<N>::zeros(),
            d_tau_d_qd: JointMatrix::<N>::zeros(),
        };
        // The force the child exerts through its joint, in the child's
        // frame, and its derivatives by each q_k and q̇_k.
        let (mut n_child, mut f_child) = (Vector3::zeros(), Vector3::zeros());
        let zero: ForceTangent = (Vector3::zeros(), Vector3::zeros());
        let mut child_by_q = [zero; N];
        let mut child_by_qd = [zero; N];
        for i in (0..N).rev() {
            let (w, v) = &motion.velocity[i];
            let (dw, dv) = &motion.acceleration[i];
            let link = &self.links[i];
            let (ia_n, ia_f) = link.momentum(dw, dv);
            let (h_n, h_f) = link.momentum(w, v);
            // f = I a + v ×* (I v), plus what the child needs.
            let n = ia_n + w.cross(&h_n) + v.cross(&h_f) + n_child;
            let f = ia_f + w.cross(&h_f) + f_child;
            let (s_w, s_v) = self.subspace(i);
            out.tau[i] = s_w.dot(&n) + s_v.dot(&f);
            let (r, p) = (&poses.rotation[i], &poses.position[i]);
            let axis = self.joints[i].axis.into_inner();
            let prismatic = self.joints[i].kind == JointKind::Prismatic;
            for k in 0..N {
                for (by, child, d_tau, is_q) in [
                    (&by_q, &mut child_by_q, &mut out.d_tau_d_q, true),
                    (&by_qd, &mut child_by_qd, &mut out.d_tau_d_qd, false),
                ] {
                    let (mut tn, mut tf) = child[k];
                    if k <= i {
                        // This link's own terms (its motion depends on q_k).
                        let t = &by[i][k];
                        let (tia_n, tia_f) = link.momentum(&t.dw, &t.dv);
                        let (th_n, th_f) = link.momentum(&t.w, &t.v);
                        tn += tia_n
                            + t.w.cross(&h_n)
                            + w.cross(&th_n)
                            + t.v.cross(&h_f)
                            + v.cross(&th_f);
                        tf += tia_f + t.w.cross(&h_f) + w.cross(&th_f);
                    }
                    d_tau[(i, k)] = s_w.dot(&tn) + s_v.dot(&tf);
                    if is_q && k == i {
                        // Joint i's own pose by q_i, in this frame: a revolute
                        // joint turns the force, δ(r x) = r (a × x); a
                        // prismatic one moves the point the moment is taken
                        // about, δp × (r f) = r (a × f).
                        if prismatic {
                            tn += axis.cross(&f);
                        } else {
                            tn += axis.cross(&n);
                            tf += axis.cross(&f);
                        }
                    }
                    // Into the parent's frame.
                    let tf = r * tf;
                    child[k] = (r * tn + p.cross(&tf), tf);
                }
            }
            f_child = r * f;
            n_child = r * n + p.cross(&f_child);
        }
        out
    }
}
