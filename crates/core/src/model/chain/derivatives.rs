//! Exact first derivatives of the chain's inverse and forward dynamics with
//! respect to the joint positions, rates and torques, for the offline bound's
//! DDP and a model-predictive law.
//!
//! Method: forward-mode differentiation by hand of the recursive
//! Newton–Euler algorithm. Beside every quantity of the recursion (a link's
//! spatial velocity and acceleration on the way out, the spatial force it
//! passes to its parent on the way back) runs its derivative along every
//! joint direction at once, as a 3-by-N matrix with one column per joint:
//! the chain rule applied to each line of [`SerialChain::inverse_dynamics`],
//! plus, at link j, the derivative of link j's own pose with respect to q_j
//! (a revolute joint turns its frame about its axis a, so ∂Rᵀx/∂q_j =
//! −a × Rᵀx; a prismatic joint slides its origin along R a). No finite
//! differences and no truncation: the results are the derivatives of the
//! same floating-point recursion, exact up to rounding. Cost: O(N²) (each of
//! the N links carries N columns); the link poses are computed once per call.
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

use super::{JointMatrix, JointVector, LinkInertia, LinkPoses, SerialChain};
use nalgebra::{Cholesky, SMatrix, Vector3};

/// Derivatives of one 3-vector of the recursion along every joint
/// direction: column j is ∂x/∂(joint j's variable).
type Tangents<const N: usize> = SMatrix<f64, 3, N>;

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

impl LinkInertia {
    /// [`LinkInertia::momentum`] of every column of the velocity tangents
    /// `(w, v)`: the momentum is linear in the velocity, so the tangents'
    /// momenta are the momentum's tangents.
    fn momentum_tangents<const N: usize>(
        &self,
        w: &Tangents<N>,
        v: &Tangents<N>,
    ) -> (Tangents<N>, Tangents<N>) {
        let c = self.com_m.cross_matrix();
        // m (v + w × c) = m (v − [c]× w); I w + c × linear.
        let linear = (v - c * w) * self.mass_kg;
        let angular = self.inertia_kg_m2 * w + c * linear;
        (angular, linear)
    }
}

/// A link's motion `(w, v)` or `(ẇ, v̇)` and its tangents along q and q̇.
#[derive(Clone, Copy)]
struct MotionTangents<const N: usize> {
    value: (Vector3<f64>, Vector3<f64>),
    d_q: (Tangents<N>, Tangents<N>),
    d_qd: (Tangents<N>, Tangents<N>),
}

impl<const N: usize> MotionTangents<N> {
    fn zero() -> Self {
        let zero = Tangents::<N>::zeros();
        Self {
            value: (Vector3::zeros(), Vector3::zeros()),
            d_q: (zero, zero),
            d_qd: (zero, zero),
        }
    }
}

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

    /// [`SerialChain::newton_euler`] with the tangents of every quantity
    /// along every q_j and q̇_j carried beside it.
    fn newton_euler_derivatives(
        &self,
        poses: &LinkPoses<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base_acceleration: Vector3<f64>,
    ) -> InverseDynamicsDerivatives<N> {
        let zero = Tangents::<N>::zeros();
        let mut velocity = [MotionTangents::<N>::zero(); N];
        let mut acceleration = [MotionTangents::<N>::zero(); N];
        // The parent's motion (the base: at rest, accelerating upwards).
        let mut parent_velocity = MotionTangents::<N>::zero();
        let mut parent_acceleration = MotionTangents::<N>::zero();
        parent_acceleration.value.1 = base_acceleration;
        for i in 0..N {
            let (r, p) = (&poses.rotation[i], &poses.position[i]);
            let rt = r.transpose();
            let axis = self.joints[i].axis.into_inner();
            let prismatic = self.joints[i].kind == super::JointKind::Prismatic;
            // The parent's motion seen from this link's frame, and its
            // tangents: rᵀ (v + w × p) = rᵀ (v − [p]× w).
            let px = p.cross_matrix();
            let seen = |m: &MotionTangents<N>| {
                let (w, v) = &m.value;
                let moved = |(tw, tv): &(Tangents<N>, Tangents<N>)| (rt * tw, rt * (tv - px * tw));
                let mut out = MotionTangents {
                    value: (rt * w, rt * (v + w.cross(p))),
                    d_q: moved(&m.d_q),
                    d_qd: moved(&m.d_qd),
                };
                // Joint i's own pose along q_i.
                let (w_in, v_in) = out.value;
                let (dw, dv) = (&mut out.d_q.0, &mut out.d_q.1);
                if prismatic {
                    // ∂p/∂q_i = r a: rᵀ (w × r a) = (rᵀ w) × a.
                    let mut column = dv.column_mut(i);
                    column += w_in.cross(&axis);
                } else {
                    // ∂rᵀ/∂q_i x = −a × (rᵀ x).
                    let mut column = dw.column_mut(i);
                    column -= axis.cross(&w_in);
                    let mut column = dv.column_mut(i);
                    column -= axis.cross(&v_in);
                }
                out
            };
            let mut vel = seen(&parent_velocity);
            let mut acc = seen(&parent_acceleration);
            let (s_w, s_v) = self.subspace(i);
            let (jw, jv) = (s_w * qd[i], s_v * qd[i]);
            // v = X v_parent + S q̇_i.
            vel.value.0 += jw;
            vel.value.1 += jv;
            add_to_column(&mut vel.d_qd.0, i, &s_w);
            add_to_column(&mut vel.d_qd.1, i, &s_v);
            let (w, v) = vel.value;
            // a = X a_parent + S q̈_i + v × (S q̇_i); the tangent of w × jw is
            // δw × jw + w × δjw = −[jw]× δw + w × S δq̇_i.
            acc.value.0 += s_w * qdd[i] + w.cross(&jw);
            acc.value.1 += s_v * qdd[i] + w.cross(&jv) + v.cross(&jw);
            let (jwx, jvx) = (jw.cross_matrix(), jv.cross_matrix());
            for (d_acc, d_vel) in [(&mut acc.d_q, &vel.d_q), (&mut acc.d_qd, &vel.d_qd)] {
                d_acc.0 -= jwx * d_vel.0;
                d_acc.1 -= jvx * d_vel.0 + jwx * d_vel.1;
            }
            add_to_column(&mut acc.d_qd.0, i, &w.cross(&s_w));
            add_to_column(&mut acc.d_qd.1, i, &(w.cross(&s_v) + v.cross(&s_w)));
            velocity[i] = vel;
            acceleration[i] = acc;
            parent_velocity = vel;
            parent_acceleration = acc;
        }

        let mut out = InverseDynamicsDerivatives {
            tau: JointVector::<N>::zeros(),
            d_tau_d_q: JointMatrix::<N>::zeros(),
            d_tau_d_qd: JointMatrix::<N>::zeros(),
        };
        // The force the child exerts through its joint, in the child's
        // frame, and its tangents along q and q̇.
        let (mut n_child, mut f_child) = (Vector3::zeros(), Vector3::zeros());
        let mut child_d_q = (zero, zero);
        let mut child_d_qd = (zero, zero);
        for i in (0..N).rev() {
            let (vel, acc) = (&velocity[i], &acceleration[i]);
            let (w, v) = &vel.value;
            let link = &self.links[i];
            let (ia_n, ia_f) = link.momentum(&acc.value.0, &acc.value.1);
            let (h_n, h_f) = link.momentum(w, v);
            // f = I a + v ×* (I v), plus what the child needs.
            let mut n = ia_n + w.cross(&h_n) + v.cross(&h_f) + n_child;
            let mut f = ia_f + w.cross(&h_f) + f_child;
            // Its tangents: δ(w × h) = −[h]× δw + [w]× δh.
            let (wx, vx) = (w.cross_matrix(), v.cross_matrix());
            let (h_nx, h_fx) = (h_n.cross_matrix(), h_f.cross_matrix());
            let force_tangents =
                |d_vel: &(Tangents<N>, Tangents<N>),
                 d_acc: &(Tangents<N>, Tangents<N>),
                 child: &(Tangents<N>, Tangents<N>)| {
                    let (ia_n, ia_f) = link.momentum_tangents(&d_acc.0, &d_acc.1);
                    let (h_n, h_f) = link.momentum_tangents(&d_vel.0, &d_vel.1);
                    let n = ia_n - h_nx * d_vel.0 + wx * h_n - h_fx * d_vel.1 + vx * h_f + child.0;
                    let f = ia_f - h_fx * d_vel.0 + wx * h_f + child.1;
                    (n, f)
                };
            let mut d_q = force_tangents(&vel.d_q, &acc.d_q, &child_d_q);
            let d_qd = force_tangents(&vel.d_qd, &acc.d_qd, &child_d_qd);
            let (s_w, s_v) = self.subspace(i);
            out.tau[i] = s_w.dot(&n) + s_v.dot(&f);
            out.d_tau_d_q
                .set_row(i, &(s_w.transpose() * d_q.0 + s_v.transpose() * d_q.1));
            out.d_tau_d_qd
                .set_row(i, &(s_w.transpose() * d_qd.0 + s_v.transpose() * d_qd.1));
            // Joint i's own pose along q_i, in this frame: a revolute joint
            // turns the force, δ(r x) = r (a × x); a prismatic one moves the
            // point the moment is taken about, δp × (r f) = r (a × f).
            let axis = self.joints[i].axis.into_inner();
            if self.joints[i].kind == super::JointKind::Prismatic {
                add_to_column(&mut d_q.0, i, &axis.cross(&f));
            } else {
                add_to_column(&mut d_q.0, i, &axis.cross(&n));
                add_to_column(&mut d_q.1, i, &axis.cross(&f));
            }
            // Into the parent's frame.
            let (r, p) = (&poses.rotation[i], &poses.position[i]);
            let px = p.cross_matrix();
            f = r * f;
            n = r * n + p.cross(&f);
            (n_child, f_child) = (n, f);
            let into_parent = |(tn, tf): (Tangents<N>, Tangents<N>)| {
                let tf = r * tf;
                (r * tn + px * tf, tf)
            };
            child_d_q = into_parent(d_q);
            child_d_qd = into_parent(d_qd);
        }
        out
    }
}

/// `m.column(j) += x`.
fn add_to_column<const N: usize>(m: &mut Tangents<N>, j: usize, x: &Vector3<f64>) {
    let mut column = m.column_mut(j);
    column += x;
}
