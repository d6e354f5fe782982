//! Exact first derivatives of the chain's inverse and forward dynamics with
//! respect to the joint positions, rates and torques, for the offline bound's
//! DDP and a model-predictive law.
//!
//! Method: the recursive Newton–Euler algorithm written in the base frame
//! (spatial vectors `(angular, linear)` about the base origin) and
//! differentiated by hand, after Carpentier and Mansard 2018, *Analytical
//! derivatives of rigid body dynamics algorithms*. In the base frame joint
//! j's motion subspace S_j depends on the joints before it, and moving q_j
//! carries everything beyond joint j along rigidly: the derivative by q_j
//! of what links ≥ j owe to their geometry alone is a spatial cross
//! product with S_j (∂S_k/∂q_j = S_j × S_k for k ≥ j, ∂I_i/∂q_j =
//! S_j ×* I_i − I_i S_j ×: a revolute joint turns about its axis, a
//! prismatic one slides along it). With v_i = Σ_{k≤i} S_k q̇_k,
//! a_i = a_0 + Σ_{k≤i} S_k q̈_k + Ψ̇_k q̇_k (Ψ̇_k = v_{k−1} × S_k, a_0 the
//! base's acceleration −g) and the force link i needs,
//! f_i = I_i a_i + v_i ×* I_i v_i, the chain rule gives for i ≥ j
//!
//! * ∂f_i/∂q_j = S_j ×* f_i + I_i Ψ̈_j + B_i Ψ̇_j, with
//!   Ψ̈_j = a_{j−1} × S_j + v_{j−1} × Ψ̇_j;
//! * ∂f_i/∂q̇_j = 2 I_i Ψ̇_j + B_i S_j,
//!
//! where B_i u = v_i ×* I_i u − I_i (v_i × u) + u ×* I_i v_i (for i < j,
//! link i does not depend on joint j at all). All of these are in one
//! frame, so the links beyond joint l just add up: F_l = Σ_{i≥l} f_i,
//! Y_l = Σ_{i≥l} I_i, B̄_l = Σ_{i≥l} B_i, where B̄_l needs no 6 × 6 matrix:
//! its part v_i ×* I_i − I_i v_i × is symmetric with a zero linear-linear
//! block (a symmetric 3 × 3 and a 3-vector summed over the links), the rest
//! is the cross product with the summed momentum Σ I_i v_i. Then
//! τ_l = S_lᵀ F_l; its derivative by q_j for l ≥ j has the term
//! (S_j × S_l)ᵀ F_l, which cancels S_lᵀ (S_j ×* F_l), and
//!
//! * ∂τ_l/∂q_j = S_lᵀ (S_j ×* F_j + Y_j Ψ̈_j + B̄_j Ψ̇_j) for l ≤ j, and
//!   S_lᵀ (Y_l Ψ̈_j + B̄_l Ψ̇_j) for l > j;
//! * ∂τ_l/∂q̇_j = S_lᵀ (2 Y_m Ψ̇_j + B̄_m S_j), m = max(l, j).
//!
//! One outward pass computes S_j, Ψ̇_j, Ψ̈_j and each link's terms; one inward
//! pass sums them and fills column j above the diagonal from one vector
//! per joint and row l below it from the two rows S_lᵀ Y_l and S_lᵀ B̄_l:
//! O(N²), a few 6-vector dot products per entry, and no transform of a
//! derivative from frame to frame. No finite differences and no
//! truncation: the results are the derivatives of the same dynamics, exact
//! up to rounding.
//!
//! Forward dynamics q̈ = M(q)⁻¹ (τ − h(q, q̇)) is differentiated through the
//! identity ID(q, q̇, FD(q, q̇, τ)) = τ: at q̈ = FD(q, q̇, τ),
//! ∂q̈/∂q = −M⁻¹ ∂ID/∂q, ∂q̈/∂q̇ = −M⁻¹ ∂ID/∂q̇ and ∂q̈/∂τ = M⁻¹
//! (the route of Carpentier and Mansard 2018, §IV). q̈ and M come from
//! [`SerialChain::forward_dynamics`]'s own algorithms (link frames, bias
//! and the composite-rigid-body mass matrix), so q̈ is bit for bit its.
//!
//! Units: an entry (i, j) has the unit of the numerator's joint i over the
//! denominator's joint j, e.g. ∂τ_i/∂q_j in N·m/rad between two revolute
//! joints, N/m between two prismatic ones, N·m/m or N/rad across.

use super::{
    cross_force, cross_motion, spatial, JointKind, JointMatrix, JointVector, LinkPoses,
    SerialChain, SpatialInertia,
};
use nalgebra::{Cholesky, Matrix3, Vector3, Vector6};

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

/// What the links beyond a joint add up to, in the base frame: their
/// spatial inertia Y, their momentum Σ I_i v_i and force Σ f_i, and
/// Σ v_i ×* I_i − I_i v_i ×, a symmetric 6 × 6 matrix of the form
/// `[[t, k×], [−k×, 0]]` kept as its blocks `t` (symmetric) and `k`.
#[derive(Clone, Copy)]
struct Beyond {
    inertia: SpatialInertia,
    momentum: Vector6<f64>,
    force: Vector6<f64>,
    t: Matrix3<f64>,
    k: Vector3<f64>,
}

impl Beyond {
    const ZERO: Self = Self {
        inertia: SpatialInertia::ZERO,
        momentum: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        force: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        t: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        k: Vector3::new(0.0, 0.0, 0.0),
    };

    /// One link of inertia `inertia` (base frame) moving with spatial
    /// velocity `v` and acceleration `a`. With I = `[[j, h×], [−h×, m]]` and
    /// v = (w, u): v ×* I − I v × has t = w× j − j w× − u× h× − h× u× and
    /// k = w × h + m u.
    fn link(inertia: SpatialInertia, v: &Vector6<f64>, a: &Vector6<f64>) -> Self {
        let (w, u) = halves(v);
        let momentum = inertia_times(&inertia, v);
        let force = inertia_times(&inertia, a) + cross_force(v, &momentum);
        let h = inertia.first_moment;
        let wj = w.cross_matrix() * inertia.about_origin;
        let hu = h * u.transpose();
        let t = wj + wj.transpose() - hu - hu.transpose()
            + Matrix3::from_diagonal_element(2.0 * u.dot(&h));
        Self {
            inertia,
            momentum,
            force,
            t,
            k: w.cross(&h) + u * inertia.mass_kg,
        }
    }

    fn add(&mut self, other: &Self) {
        self.inertia.add(&other.inertia);
        self.momentum += other.momentum;
        self.force += other.force;
        self.t += other.t;
        self.k += other.k;
    }

    /// B̄ x = Σ v_i ×* I_i x − I_i (v_i × x) + x ×* I_i v_i.
    fn b_times(&self, x: &Vector6<f64>) -> Vector6<f64> {
        let (alpha, beta) = halves(x);
        let (n, f) = halves(&self.momentum);
        spatial(
            &(self.t * alpha + alpha.cross(&n) + (self.k - f).cross(&beta)),
            &(-(self.k + f).cross(&alpha)),
        )
    }

    /// B̄ᵀ x.
    fn b_transposed_times(&self, x: &Vector6<f64>) -> Vector6<f64> {
        let (alpha, beta) = halves(x);
        let (n, f) = halves(&self.momentum);
        spatial(
            &(self.t * alpha + n.cross(&alpha) + (self.k + f).cross(&beta)),
            &(f - self.k).cross(&alpha),
        )
    }
}

/// The angular and linear halves of a spatial vector.
fn halves(x: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(x[0], x[1], x[2]),
        Vector3::new(x[3], x[4], x[5]),
    )
}

/// The spatial momentum of a body of inertia `inertia` at velocity `x`.
fn inertia_times(inertia: &SpatialInertia, x: &Vector6<f64>) -> Vector6<f64> {
    let (w, v) = halves(x);
    let (angular, linear) = inertia.momentum(&w, &v);
    spatial(&angular, &linear)
}

impl<const N: usize> SerialChain<N> {
    /// The inverse dynamics with gravity, τ = ID(q, q̇, q̈), and its exact
    /// partial derivatives ∂τ/∂q and ∂τ/∂q̇ (the Newton–Euler recursion in
    /// the base frame, differentiated; see the module's documentation).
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

    /// [`SerialChain::newton_euler`] with the derivatives of the torques by
    /// every q_j and q̇_j, in the base frame (see the module's documentation).
    fn newton_euler_derivatives(
        &self,
        poses: &LinkPoses<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base_acceleration: Vector3<f64>,
    ) -> InverseDynamicsDerivatives<N> {
        // Outward, in the base frame: each joint's motion subspace S_j, its
        // rate Ψ̇_j = v_{j−1} × S_j and Ψ̈_j = a_{j−1} × S_j + v_{j−1} × Ψ̇_j,
        // and each link's own terms.
        let mut s = [Vector6::zeros(); N];
        let mut psi_d = [Vector6::zeros(); N];
        let mut psi_dd = [Vector6::zeros(); N];
        let mut links = [Beyond::ZERO; N];
        let (mut rotation, mut origin) = (Matrix3::identity(), Vector3::zeros());
        let mut v = Vector6::zeros();
        let mut a = spatial(&Vector3::zeros(), &base_acceleration);
        for i in 0..N {
            origin += rotation * poses.position[i];
            rotation *= poses.rotation[i];
            let axis = rotation * self.joints[i].axis.into_inner();
            s[i] = match self.joints[i].kind {
                JointKind::Revolute => spatial(&axis, &origin.cross(&axis)),
                JointKind::Prismatic => spatial(&Vector3::zeros(), &axis),
            };
            psi_d[i] = cross_motion(&v, &s[i]);
            psi_dd[i] = cross_motion(&a, &s[i]) + cross_motion(&v, &psi_d[i]);
            v += s[i] * qd[i];
            a += s[i] * qdd[i] + psi_d[i] * qd[i];
            let inertia = SpatialInertia::of(&self.links[i]).moved(&rotation, &origin);
            links[i] = Beyond::link(inertia, &v, &a);
        }

        // Inward: the links beyond joint l summed, then column l on and
        // above the diagonal and row l below it.
        let mut out = InverseDynamicsDerivatives {
            tau: JointVector::<N>::zeros(),
            d_tau_d_q: JointMatrix::<N>::zeros(),
            d_tau_d_qd: JointMatrix::<N>::zeros(),
        };
        let mut beyond = Beyond::ZERO;
        for l in (0..N).rev() {
            beyond.add(&links[l]);
            let y = &beyond.inertia;
            out.tau[l] = s[l].dot(&beyond.force);
            let by_q = cross_force(&s[l], &beyond.force)
                + inertia_times(y, &psi_dd[l])
                + beyond.b_times(&psi_d[l]);
            let by_qd = inertia_times(y, &(psi_d[l] * 2.0)) + beyond.b_times(&s[l]);
            for (r, s_r) in s.iter().enumerate().take(l + 1) {
                out.d_tau_d_q[(r, l)] = s_r.dot(&by_q);
                out.d_tau_d_qd[(r, l)] = s_r.dot(&by_qd);
            }
            // Y and B̄ are those of link l's joint: S_lᵀ Y_l = (Y_l S_l)ᵀ.
            let ys = inertia_times(y, &s[l]);
            let bs = beyond.b_transposed_times(&s[l]);
            for j in 0..l {
                out.d_tau_d_q[(l, j)] = ys.dot(&psi_dd[j]) + bs.dot(&psi_d[j]);
                out.d_tau_d_qd[(l, j)] = 2.0 * ys.dot(&psi_d[j]) + bs.dot(&s[j]);
            }
        }
        out
    }
}
