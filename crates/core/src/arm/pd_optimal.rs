//! The paper's pointwise PD-optimal control for any serial arm: the 2M
//! gains (kv and kp per task axis) are re-optimised every cycle.
//!
//! With `Es = [diag(ė)/h diag(e)/h²]` (M × 2M) in the dimensionless gains
//! `ks = (h kv, h² kp)`, the reference `a(ks) = ẍ_d + Es ks` gives the torque
//! `τ(ks) = M^ J# Es ks + τ(ẍ_d) = G ks + r` (r includes the bias with
//! gravity and, for a redundant arm, the null-space term). The QP is
//! `min ||Es ks − t||²_Q + ε ||ks||²` subject to `G ks <= τ_max − r`,
//! `−G ks <= τ_max + r`, `−ks <= 0` (2N + 2M rows, the paper's eq. 22
//! order), with the horizon target `t = (2/h) ė + (1/h²) e` or the literal
//! `t = 0`, and `ε = ridge_relative · trace + 1e-12`: the same choices as
//! the SCARA law ([`PdOptimal`](crate::law::PdOptimal)), whose
//! `feasible-horizon` target and velocity and torque-rate rows are not
//! generalised here.
//!
//! The QP is solved by Hildreth's method specialised to its structure
//! (`gain_qp`: a block-diagonal `W`, ± pairs of torque rows, unit gain
//! rows), which takes the same iterates as the dense
//! [`Hildreth`] at a fraction of the cost; the dense path is kept
//! ([`ArmPdOptimal::dense_reference`]) as the reference the structured one
//! is tested and benchmarked against.

use super::gain_qp::{GainProblem, GainQp};
use super::{
    after_bound, check_each, ArmDiagnostics, ArmLaw, ArmLawOutput, ArmLinearisation, ArmState,
    ArmTorqueLimits, NullSpacePosture, TaskLinearisation,
};
use crate::law::{Fallback, PdTarget, SingularityDamping};
use crate::model::chain::SerialChain;
use crate::qp::{Hildreth, HildrethSettings, QpProblem};
use crate::settings::{non_negative, positive, SettingsError};
use nalgebra::{SMatrix, SVector};

/// Settings of the N-joint PD-optimal law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPdOptimalSettings<const M: usize> {
    /// Diagonal of the objective weight Q (dimensionless, > 0).
    pub q_weights: [f64; M],
    /// `horizon` (default) or `literal`; `feasible-horizon` is refused.
    pub target: PdTarget,
    /// Horizon h of the target and of the gain scaling (s); default 5 ms.
    pub horizon_s: f64,
    /// Ridge relative to the trace of the scaled Hessian (dimensionless,
    /// >= 0); default 1e-4.
    pub ridge_relative: f64,
    /// Inverse-Jacobian damping near singularities.
    pub damping: SingularityDamping,
    /// Hildreth solver settings.
    pub qp: HildrethSettings,
}

impl<const M: usize> Default for ArmPdOptimalSettings<M> {
    fn default() -> Self {
        Self {
            q_weights: [1.0; M],
            target: PdTarget::Horizon,
            horizon_s: 0.005,
            ridge_relative: 1e-4,
            damping: SingularityDamping::default(),
            qp: HildrethSettings::default(),
        }
    }
}

impl<const M: usize> ArmPdOptimalSettings<M> {
    /// Checks weights > 0, a horizon > 0, a ridge >= 0, a target this law
    /// has, the damping and the solver.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_each("q_weights", &self.q_weights, true)?;
        positive("horizon_s", self.horizon_s)?;
        non_negative("ridge_relative", self.ridge_relative)?;
        if self.target == PdTarget::FeasibleHorizon {
            return Err(SettingsError::new(
                "target",
                "feasible-horizon is only implemented by the two-joint SCARA law; use horizon or literal",
            ));
        }
        self.damping.validate().map_err(|e| e.within("damping"))?;
        self.qp
            .validate()
            .map_err(|e| SettingsError::from(e).within("qp"))
    }
}

/// The N-joint PD-optimal law with its solver: `N` joints, a task of
/// dimension `M`, `G = 2 M` gains and `R = 2 N + 2 M` rows (both checked
/// when the law is built, e.g. `ArmPdOptimal<7, 3, 6, 20>` for the Panda's
/// tip position).
#[derive(Debug, Clone)]
pub struct ArmPdOptimal<const N: usize, const M: usize, const G: usize, const R: usize> {
    settings: ArmPdOptimalSettings<M>,
    limits: ArmTorqueLimits<N>,
    posture: Option<NullSpacePosture<N>>,
    /// The structured solver (the law's default).
    structured: GainQp<N, M, G, R>,
    /// The dense solver, used instead when built by `dense_reference`.
    dense: Option<Hildreth<G, R>>,
}

impl<const N: usize, const M: usize, const G: usize, const R: usize> ArmPdOptimal<N, M, G, R> {
    /// Fails to compile unless `G = 2 M` and `R = 2 N + 2 M`.
    const SHAPE: () = assert!(
        G == 2 * M && R == 2 * N + 2 * M,
        "ArmPdOptimal<N, M, G, R> needs G = 2 M and R = 2 N + 2 M"
    );

    /// A law with these settings, this torque bound and, for a redundant
    /// arm, an optional null-space posture term.
    pub fn new(
        settings: ArmPdOptimalSettings<M>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self {
        let () = Self::SHAPE;
        Self {
            settings,
            limits,
            posture,
            structured: GainQp::new(settings.qp),
            dense: None,
        }
    }

    /// The same law solving its QP with the generic dense [`Hildreth`]
    /// (the QP of the paper's eq. 22 written out as a dense problem): the
    /// reference the default structured solver is tested and benchmarked
    /// against. Slower; the gains agree to the solver's tolerance.
    pub fn dense_reference(
        settings: ArmPdOptimalSettings<M>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self {
        Self {
            dense: Some(Hildreth::new(settings.qp)),
            ..Self::new(settings, limits, posture)
        }
    }

    /// The QP of one step in its structured form (the torque map inside),
    /// and the feed-forward torque `r`.
    fn structured_problem(
        &self,
        lin: &ArmLinearisation<N, M>,
    ) -> (GainProblem<N, M, G>, SVector<f64, N>) {
        let s = &self.settings;
        let task = &lin.task;
        let h = s.horizon_s;
        let target = match s.target {
            PdTarget::Horizon | PdTarget::FeasibleHorizon => {
                task.edot * (2.0 / h) + task.e / (h * h)
            }
            PdTarget::Literal => SVector::<f64, M>::zeros(),
        };
        let mut problem = GainProblem::<N, M, G>::zeroed();
        let mut trace = 0.0;
        for i in 0..M {
            let (ev, ep, q) = (task.edot[i] / h, task.e[i] / (h * h), s.q_weights[i]);
            problem.w_vv[i] = ev * q * ev;
            problem.w_vp[i] = ev * q * ep;
            problem.w_pp[i] = ep * q * ep;
            trace += problem.w_vv[i] + problem.w_pp[i];
            problem.b[i] = ev * q * target[i];
            problem.b[M + i] = ep * q * target[i];
        }
        let ridge = s.ridge_relative * trace + 1e-12;
        problem.w_vv.add_scalar_mut(ridge);
        problem.w_pp.add_scalar_mut(ridge);
        let mass_inverse = lin.mass * lin.jacobian_inverse;
        for i in 0..M {
            let (ev, ep) = (task.edot[i] / h, task.e[i] / (h * h));
            for k in 0..N {
                problem.torque_map[(k, i)] = mass_inverse[(k, i)] * ev;
                problem.torque_map[(k, M + i)] = mass_inverse[(k, i)] * ep;
            }
        }
        let r = lin.torque_for(&task.desired_acceleration);
        let tmax = self.limits.max_nm();
        for k in 0..N {
            problem.upper[k] = tmax[k] - r[k];
            problem.lower[k] = tmax[k] + r[k];
        }
        (problem, r)
    }

    /// The dense QP of one step and its torque map `τ(ks) = G ks + r`,
    /// from the linearisation `lin` (the reference path).
    fn dense_problem(
        s: &ArmPdOptimalSettings<M>,
        limits: &ArmTorqueLimits<N>,
        lin: &ArmLinearisation<N, M>,
    ) -> (QpProblem<G, R>, SMatrix<f64, N, G>, SVector<f64, N>) {
        let task = &lin.task;
        let h = s.horizon_s;
        let mut es = SMatrix::<f64, M, G>::zeros();
        for i in 0..M {
            es[(i, i)] = task.edot[i] / h;
            es[(i, M + i)] = task.e[i] / (h * h);
        }
        let target = match s.target {
            PdTarget::Horizon | PdTarget::FeasibleHorizon => {
                task.edot * (2.0 / h) + task.e / (h * h)
            }
            PdTarget::Literal => SVector::<f64, M>::zeros(),
        };
        let q = SMatrix::<f64, M, M>::from_diagonal(&SVector::from(s.q_weights));
        let mut w = es.transpose() * q * es;
        w += SMatrix::<f64, G, G>::identity() * (s.ridge_relative * w.trace() + 1e-12);
        let b = es.transpose() * q * target;
        let r = lin.torque_for(&task.desired_acceleration);
        let g = lin.mass * (lin.jacobian_inverse * es);
        let tmax = limits.max_nm();
        let mut a = SMatrix::<f64, R, G>::zeros();
        let mut c = SVector::<f64, R>::zeros();
        for i in 0..N {
            for j in 0..G {
                a[(i, j)] = g[(i, j)];
                a[(N + i, j)] = -g[(i, j)];
            }
            c[i] = tmax[i] - r[i];
            c[N + i] = tmax[i] + r[i];
        }
        for j in 0..G {
            a[(2 * N + j, j)] = -1.0;
        }
        let problem = QpProblem {
            w,
            b,
            a,
            c,
            rows: 2 * N + G,
        };
        (problem, g, r)
    }
}

impl<const N: usize, const M: usize, const G: usize, const R: usize> ArmLaw<N, M>
    for ArmPdOptimal<N, M, G, R>
{
    fn step(
        &mut self,
        chain: &SerialChain<N>,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) -> ArmLawOutput<N, M> {
        let s = &self.settings;
        let lin = ArmLinearisation::new(chain, state, task, &s.damping, self.posture.as_ref());
        let mut ks = SVector::<f64, G>::zeros();
        let (report, g, r) = match self.dense.as_mut() {
            None => {
                let (problem, r) = self.structured_problem(&lin);
                let report = self.structured.solve(&problem, &mut ks);
                (report, problem.torque_map, r)
            }
            Some(dense) => {
                let (problem, g, r) = Self::dense_problem(&self.settings, &self.limits, &lin);
                (dense.solve(&problem, &mut ks), g, r)
            }
        };
        let fallback = crate::law::qp_fallback(report.status);
        if fallback == Fallback::Saturated {
            // The QP could not be set up: zero gains, the feed-forward alone.
            ks = SVector::zeros();
        }
        // k >= 0 holds to the solver's tolerance; make it exact.
        ks.iter_mut().for_each(|v| *v = v.max(0.0));
        let (torque, torque_at_bound, finite) = self.limits.bound(&(g * ks + r));
        let h = s.horizon_s;
        ArmLawOutput {
            torque,
            kv: SVector::from_fn(|i, _| ks[i] / h),
            kp: SVector::from_fn(|i, _| ks[M + i] / (h * h)),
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
        self.structured.reset();
        if let Some(dense) = self.dense.as_mut() {
            dense.reset();
        }
    }
}
