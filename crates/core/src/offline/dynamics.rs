//! One control period of the simulated arm and its exact linearisation.
//!
//! The values come from the real [`Plant`] (the same RK4 code as every
//! simulation); the derivatives are the tangent of that RK4 scheme,
//! propagated through every stage of every substep with the analytic
//! Jacobian of the SCARA's forward dynamics.

use crate::law::TorqueLimits;
use crate::model::{Joint2, JointState2, Mat2, Scara};
use crate::plant::{Plant, PlantOptions};
use nalgebra::{Matrix4, SMatrix, Vector4};

/// d(next state)/d(state) of one control period; the state is ordered
/// (q1, q2, qd1, qd2) in (rad, rad, rad/s, rad/s).
pub type StateJacobian = Matrix4<f64>;
/// d(next state)/d(torque) of one control period (rad/N·m, rad/(s·N·m)).
pub type TorqueJacobian = SMatrix<f64, 4, 2>;
/// Tangent of the state with respect to (state, torque): 4 × 6.
type Tangent = SMatrix<f64, 4, 6>;

/// The arm over one control period: the plant that integrates it and what the
/// linearisation needs to know of its model.
#[derive(Debug, Clone)]
pub struct PeriodMap {
    plant: Plant,
    model: Scara,
    options: PlantOptions,
    limits: TorqueLimits,
    /// (m2/2 + mt) l1 l2 (kg·m²): dM/dq2 = -g sin q2 [[2, 1], [1, 0]].
    coupling: f64,
}

impl PeriodMap {
    /// The period map of the arm `model` integrated as `options` say, with
    /// torques inside `limits`.
    pub fn new(model: Scara, options: PlantOptions, limits: TorqueLimits) -> Self {
        let p = model.params();
        Self {
            plant: Plant::new(model, options, JointState2::default()),
            model,
            options,
            limits,
            coupling: (p.m2_kg / 2.0 + p.mt_kg) * p.l1_m * p.l2_m,
        }
    }

    /// The state one control period after `state` under the held torque `tau`
    /// (N·m; clipped into the bound first, as every command is).
    pub fn step(&mut self, state: &JointState2, tau: &Joint2) -> JointState2 {
        let (bounded, _, _) = self.limits.bound(tau);
        self.plant.set_state(*state);
        self.plant.step(&bounded);
        self.plant.true_state()
    }

    /// The Jacobians (A, B) of [`PeriodMap::step`] at (`state`, `tau`):
    /// d next = A d state + B d tau. Coulomb friction contributes nothing (its
    /// derivative is zero wherever it is defined).
    pub fn linearise(&self, state: &JointState2, tau: &Joint2) -> (StateJacobian, TorqueJacobian) {
        let (tau, _, _) = self.limits.clamp(tau);
        let dt = self.options.step_s;
        let mut s = *state;
        let mut d = Tangent::zeros();
        d.fixed_view_mut::<4, 4>(0, 0).fill_with_identity();
        for _ in 0..self.options.substeps {
            let add = |a: &JointState2, k: &JointState2, h: f64| JointState2 {
                q: a.q + k.q * h,
                qd: a.qd + k.qd * h,
            };
            let (k1, f1) = self.derivative(&s, &tau);
            let d1 = f1 * d + torque_columns(&self.mass_inverse(&s.q));
            let s2 = add(&s, &k1, dt / 2.0);
            let (k2, f2) = self.derivative(&s2, &tau);
            let d2 = f2 * (d + d1 * (dt / 2.0)) + torque_columns(&self.mass_inverse(&s2.q));
            let s3 = add(&s, &k2, dt / 2.0);
            let (k3, f3) = self.derivative(&s3, &tau);
            let d3 = f3 * (d + d2 * (dt / 2.0)) + torque_columns(&self.mass_inverse(&s3.q));
            let s4 = add(&s, &k3, dt);
            let (k4, f4) = self.derivative(&s4, &tau);
            let d4 = f4 * (d + d3 * dt) + torque_columns(&self.mass_inverse(&s4.q));
            d += (d1 + d2 * 2.0 + d3 * 2.0 + d4) * (dt / 6.0);
            s = JointState2 {
                q: s.q + (k1.q + k2.q * 2.0 + k3.q * 2.0 + k4.q) * (dt / 6.0),
                qd: s.qd + (k1.qd + k2.qd * 2.0 + k3.qd * 2.0 + k4.qd) * (dt / 6.0),
            };
        }
        (
            d.fixed_view::<4, 4>(0, 0).into_owned(),
            d.fixed_view::<4, 2>(0, 4).into_owned(),
        )
    }

    fn mass_inverse(&self, q: &Joint2) -> Mat2 {
        // M is symmetric positive definite for valid parameters.
        self.model
            .mass_matrix(q)
            .try_inverse()
            .unwrap_or_else(Mat2::zeros)
    }

    /// The state derivative (the plant's) and its Jacobian with respect to the
    /// state (4 × 4).
    fn derivative(&self, s: &JointState2, tau: &Joint2) -> (JointState2, StateJacobian) {
        let e = &self.options.effects;
        let mut applied = *tau;
        for i in 0..2 {
            applied[i] -= e.viscous_friction_nm_s_rad[i] * s.qd[i];
            if e.coulomb_friction_nm[i] > 0.0 && s.qd[i] != 0.0 {
                applied[i] -= e.coulomb_friction_nm[i] * s.qd[i].signum();
            }
        }
        let qdd = self.model.forward_dynamics(&s.q, &s.qd, &applied);
        let m_inv = self.mass_inverse(&s.q);
        let (s2, c2) = s.q[1].sin_cos();
        let g = self.coupling;
        let (w1, w2) = (s.qd[0], s.qd[1]);
        // d(applied - M qdd)/dq2 with qdd held: -dc/dq2 - dM/dq2 qdd.
        let dc_dq2 = Joint2::new(-g * c2 * (2.0 * w1 * w2 + w2 * w2), g * c2 * w1 * w1);
        let dm_dq2 = Mat2::new(2.0, 1.0, 1.0, 0.0) * (-g * s2);
        let dqdd_dq2 = m_inv * (-dc_dq2 - dm_dq2 * qdd);
        let dc_dqd = Mat2::new(
            -2.0 * g * s2 * w2,
            -2.0 * g * s2 * (w1 + w2),
            2.0 * g * s2 * w1,
            0.0,
        );
        let viscous = Mat2::from_diagonal(&Joint2::from(e.viscous_friction_nm_s_rad));
        let dqdd_dqd = m_inv * (-dc_dqd - viscous);
        let mut f = StateJacobian::zeros();
        f[(0, 2)] = 1.0;
        f[(1, 3)] = 1.0;
        f[(2, 1)] = dqdd_dq2[0];
        f[(3, 1)] = dqdd_dq2[1];
        f.fixed_view_mut::<2, 2>(2, 2).copy_from(&dqdd_dqd);
        (JointState2 { q: s.qd, qd: qdd }, f)
    }
}

/// The torque columns of a stage's tangent: d f / d tau = [0; M^-1].
fn torque_columns(m_inv: &Mat2) -> Tangent {
    let mut t = Tangent::zeros();
    t.fixed_view_mut::<2, 2>(2, 4).copy_from(m_inv);
    t
}

/// The state as a 4-vector (q1, q2, qd1, qd2).
pub fn to_vector(s: &JointState2) -> Vector4<f64> {
    Vector4::new(s.q[0], s.q[1], s.qd[0], s.qd[1])
}

/// The state of a 4-vector (q1, q2, qd1, qd2).
#[cfg(test)]
pub fn from_vector(v: &Vector4<f64>) -> JointState2 {
    JointState2 {
        q: Joint2::new(v[0], v[1]),
        qd: Joint2::new(v[2], v[3]),
    }
}
