//! Spong's pointwise optimal control for any serial arm: the torque inside
//! the box whose predicted task acceleration is closest to the fixed-gain
//! reference, with a null-space term for a redundant arm.

use super::rmac::reference_acceleration;
use super::{
    after_bound, check_each, ArmDiagnostics, ArmLaw, ArmLawOutput, ArmLinearisation, ArmState,
    ArmTorqueLimits, NullSpacePosture, TaskLinearisation,
};
use crate::law::{Fallback, SingularityDamping};
use crate::model::chain::{JointMatrix, JointVector};
use crate::model::ArmDynamics;
use crate::qp::{Hildreth, HildrethSettings, QpProblem};
use crate::settings::{non_negative, positive, SettingsError};
use nalgebra::{Cholesky, SMatrix, SVector};

/// Settings of the N-joint pointwise optimal law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPointwiseOptimalSettings<const M: usize> {
    /// Velocity gains of the reference per task axis (1/s, >= 0).
    pub kv: [f64; M],
    /// Position gains of the reference per task axis (1/s², >= 0).
    pub kp: [f64; M],
    /// Diagonal of the objective weight Q (dimensionless, > 0).
    pub q_weights: [f64; M],
    /// Ridge relative to the Hessian's trace (dimensionless, >= 0; default
    /// 1e-9, as the SCARA law): keeps the QP strictly convex where J loses
    /// rank. Centred on zero torque when N equals the task dimension (the
    /// SCARA law's QP exactly), on RMAC's torque τ(a) for a redundant arm,
    /// so that there it never pulls against gravity.
    pub ridge_relative: f64,
    /// Weight w₀ of the null-space objective of a redundant arm, relative to
    /// the task objective ((m/s²)² per (rad/s²)², > 0; default 1e-2). Not
    /// used when N equals the task dimension.
    pub null_space_weight: f64,
    /// Inverse-Jacobian damping near singularities.
    pub damping: SingularityDamping,
    /// Hildreth solver settings.
    pub qp: HildrethSettings,
}

impl<const M: usize> ArmPointwiseOptimalSettings<M> {
    /// The same reference gains `kv` (1/s) and `kp` (1/s²) on every axis,
    /// Q = I and the other defaults.
    pub fn uniform(kv: f64, kp: f64) -> Self {
        Self {
            kv: [kv; M],
            kp: [kp; M],
            q_weights: [1.0; M],
            ridge_relative: 1e-9,
            null_space_weight: 1e-2,
            damping: SingularityDamping::default(),
            qp: HildrethSettings::default(),
        }
    }

    /// Checks gains >= 0, weights > 0, ridge >= 0, damping and solver.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_each("kv", &self.kv, false)?;
        check_each("kp", &self.kp, false)?;
        check_each("q_weights", &self.q_weights, true)?;
        non_negative("ridge_relative", self.ridge_relative)?;
        positive("null_space_weight", self.null_space_weight)?;
        self.damping.validate().map_err(|e| e.within("damping"))?;
        self.qp
            .validate()
            .map_err(|e| SettingsError::from(e).within("qp"))
    }
}

/// The N-joint pointwise optimal law with its QP solver: `N` torques, `R`
/// rows, where `R` must be `2 N` (checked when the law is built).
#[derive(Debug, Clone)]
pub struct ArmPointwiseOptimal<const N: usize, const M: usize, const R: usize> {
    settings: ArmPointwiseOptimalSettings<M>,
    limits: ArmTorqueLimits<N>,
    posture: Option<NullSpacePosture<N>>,
    solver: Hildreth<N, R>,
}

impl<const N: usize, const M: usize, const R: usize> ArmPointwiseOptimal<N, M, R> {
    /// Fails to compile when the row capacity is not `2 N`.
    const SHAPE: () = assert!(R == 2 * N, "ArmPointwiseOptimal<N, M, R> needs R = 2 N");

    /// A law with these settings, this torque bound and, for a redundant
    /// arm, an optional null-space posture term.
    pub fn new(
        settings: ArmPointwiseOptimalSettings<M>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self {
        let () = Self::SHAPE;
        Self {
            settings,
            limits,
            posture,
            solver: Hildreth::new(settings.qp),
        }
    }
}

impl<const N: usize, const M: usize, const R: usize, D: ArmDynamics<N> + ?Sized> ArmLaw<N, M, D>
    for ArmPointwiseOptimal<N, M, R>
{
    fn step(
        &mut self,
        model: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) -> ArmLawOutput<N, M> {
        let s = &self.settings;
        let lin = ArmLinearisation::new(model, state, task, &s.damping, self.posture.as_ref());
        let (kv, kp) = (SVector::from(s.kv), SVector::from(s.kp));
        let a = reference_acceleration(task, &kv, &kp);
        // Predicted task acceleration D τ + (J̇q̇ − D h^), D = J M^⁻¹.
        let m_inv = Cholesky::new(lin.mass)
            .map(|c| c.inverse())
            .unwrap_or_else(JointMatrix::<N>::zeros);
        let d = task.jacobian * m_inv;
        let y = a - task.jdot_qdot + d * lin.bias;
        let q = SMatrix::<f64, M, M>::from_diagonal(&SVector::from(s.q_weights));
        let mut w = d.transpose() * q * d;
        let mut b = d.transpose() * q * y;
        if let Some(projector) = lin.projector {
            // w₀ ||P (M^⁻¹ (τ − h^) − q̈₀)||² = w₀ ||B τ − z||², B = P M^⁻¹,
            // z = P M^⁻¹ h^ + P q̈₀.
            let big_b = projector * m_inv;
            let z = projector * (m_inv * lin.bias) + lin.null_acceleration;
            w += big_b.transpose() * big_b * s.null_space_weight;
            b += big_b.transpose() * z * s.null_space_weight;
        }
        // For a redundant arm the ridge pulls toward RMAC's torque τ(a),
        // the unconstrained optimum, so that it biases nothing while the
        // bound does not bind (toward zero torque it would pull against
        // gravity in the null space). For N = M it pulls toward zero, as the
        // SCARA law's does: the same QP, where it only guards a singular J.
        let unconstrained = lin.torque_for(&a);
        let ridge = s.ridge_relative * w.trace() + 1e-12;
        w += JointMatrix::<N>::identity() * ridge;
        if N > M {
            b += unconstrained * ridge;
        }
        let tmax = self.limits.max_nm();
        let mut rows_a = SMatrix::<f64, R, N>::zeros();
        let mut rows_c = SVector::<f64, R>::zeros();
        for i in 0..N {
            rows_a[(i, i)] = 1.0;
            rows_a[(N + i, i)] = -1.0;
            rows_c[i] = tmax[i];
            rows_c[N + i] = tmax[i];
        }
        let problem = QpProblem::<N, R> {
            w,
            b,
            a: rows_a,
            c: rows_c,
            rows: 2 * N,
        };
        let mut x = JointVector::<N>::zeros();
        let report = self.solver.solve(&problem, &mut x);
        let fallback = crate::law::qp_fallback(report.status);
        let candidate = if fallback == Fallback::Saturated {
            // The QP could not be set up: saturate the unconstrained answer (RMAC).
            unconstrained
        } else {
            x
        };
        let (torque, torque_at_bound, finite) = self.limits.bound(&candidate);
        ArmLawOutput {
            torque,
            kv,
            kp,
            diagnostics: ArmDiagnostics {
                qp_iterations: report.sweeps,
                qp_status: Some(report.status),
                qp_active_rows: report.active_rows,
                torque_at_bound,
                fallback: after_bound(fallback, finite),
                jacobian_damping: lin.damping,
            },
        }
    }

    fn reset(&mut self) {
        self.solver.reset();
    }
}
