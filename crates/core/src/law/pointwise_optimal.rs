//! Spong's pointwise optimal control (1986): the torque inside the box
//! |tau| <= tau_max whose predicted tip acceleration is closest to the fixed-gain
//! PD reference, `min || a − (J M^-1 (tau − c^) + Jdot qd) ||²_Q`.

use super::rmac::reference_acceleration;
use super::{
    gains, qp_fallback, ControlLaw, Fallback, LawDiagnostics, LawOutput, SingularityDamping,
    TaskSpace, TorqueLimits,
};
use crate::model::{Joint2, JointState2, Mat2, Scara};
use crate::path::PathSample;
use crate::qp::{Hildreth, HildrethSettings, QpProblem};
use crate::settings::{non_negative, SettingsError};
use nalgebra::{Matrix2, SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Settings of the pointwise optimal law. As the `[law.pointwise_optimal]`
/// table it holds the law's own key; the fields shared with the other laws
/// (gains, weights, damping, solver) are filled in by
/// [`LawSettings::build`](super::LawSettings::build).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PointwiseOptimalSettings {
    /// Velocity gains of the reference per axis (1/s).
    #[serde(skip)]
    pub kv: [f64; 2],
    /// Position gains of the reference per axis (1/s²).
    #[serde(skip)]
    pub kp: [f64; 2],
    /// Diagonal of the objective weight Q (dimensionless, > 0).
    #[serde(skip)]
    pub q_weights: [f64; 2],
    /// Ridge added to the Hessian, relative to its trace, so that the QP stays
    /// strictly convex where J loses rank (dimensionless, >= 0); default 1e-9
    /// (it only guards rank loss).
    pub ridge_relative: f64,
    /// Inverse-Jacobian damping near singularities.
    #[serde(skip)]
    pub damping: SingularityDamping,
    /// Hildreth solver settings.
    #[serde(skip)]
    pub qp: HildrethSettings,
}

impl Default for PointwiseOptimalSettings {
    fn default() -> Self {
        Self {
            kv: [12.0, 12.0],
            kp: [36.0, 36.0],
            q_weights: [1.0, 1.0],
            ridge_relative: 1e-9,
            damping: SingularityDamping::default(),
            qp: HildrethSettings::default(),
        }
    }
}

impl PointwiseOptimalSettings {
    /// Checks the law's own key: a ridge >= 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative("ridge_relative", self.ridge_relative).map(|_| ())
    }
}

/// The pointwise optimal law, holding its QP solver (warm-started each cycle).
#[derive(Debug, Clone)]
pub struct PointwiseOptimal {
    settings: PointwiseOptimalSettings,
    limits: TorqueLimits,
    solver: Hildreth<2, 4>,
}

impl PointwiseOptimal {
    /// A law with these settings and this torque bound.
    pub fn new(settings: PointwiseOptimalSettings, limits: TorqueLimits) -> Self {
        Self {
            settings,
            limits,
            solver: Hildreth::new(settings.qp),
        }
    }
}

impl ControlLaw for PointwiseOptimal {
    fn step(&mut self, model: &Scara, state: &JointState2, desired: &PathSample) -> LawOutput {
        let s = &self.settings;
        let ts = TaskSpace::new(model, state, desired, &s.damping);
        let a = reference_acceleration(&ts, desired, &s.kv, &s.kp);
        // Predicted acceleration D tau + (Jdot qd − D c^), D = J M^-1.
        let m_inv = ts.mass.try_inverse().unwrap_or_else(Mat2::zeros);
        let d = ts.jacobian * m_inv;
        let y = a - ts.jdot_qdot + d * ts.bias;
        let q = Matrix2::from_diagonal(&Joint2::from(s.q_weights));
        let mut w = d.transpose() * q * d;
        w += Mat2::identity() * (s.ridge_relative * w.trace() + 1e-12);
        let b = d.transpose() * q * y;
        let tmax = self.limits.max_nm();
        let problem = QpProblem::<2, 4> {
            w,
            b,
            a: SMatrix::<f64, 4, 2>::new(1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0),
            c: SVector::<f64, 4>::new(tmax[0], tmax[1], tmax[0], tmax[1]),
            rows: 4,
        };
        let mut x = Joint2::zeros();
        let report = self.solver.solve(&problem, &mut x);
        let fallback = qp_fallback(report.status);
        let candidate = if fallback == Fallback::Saturated {
            // The QP could not be set up: saturate the unconstrained answer (RMAC).
            ts.torque_for(&a)
        } else {
            x
        };
        let (tau, torque_at_bound, finite) = self.limits.clamp(&candidate);
        let fallback = if finite {
            fallback
        } else {
            Fallback::ZeroTorque
        };
        LawOutput {
            tau,
            diagnostics: LawDiagnostics {
                gains: gains(&s.kv, &s.kp),
                qp_iterations: report.sweeps,
                qp_status: Some(report.status),
                qp_active_rows: report.active_rows,
                torque_at_bound,
                fallback,
                jacobian_damping_m: ts.damping_m,
            },
        }
    }

    fn reset(&mut self) {
        self.solver.reset();
    }
}
