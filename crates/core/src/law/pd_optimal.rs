//! The paper's pointwise PD-optimal control (Hyun, Suh, Suh, Lim, Kim 1988).
//!
//! The feedback gains k = (kv1, kv2, kp1, kp2) are re-optimised every cycle. With
//! `E = [diag(edot) diag(e)]`, the reference `a(k) = xdd_d + E k` gives a torque
//! affine in k, `tau(k) = M^ J# (a(k) − Jdot qd) + c^ = G k + r`. The QP is
//! `min || E k − t ||²_Q` subject to `|G k + r| <= tau_max` and `k >= 0`, where
//! the target t is the horizon target `(2/h) edot + (1/h²) e` (the acceleration
//! that removes the error critically damped over the horizon h) or, read
//! literally, 0 — which makes k = 0 the optimum and switches feedback off.
//!
//! The objective only sees the 2-vector E k, so its 4x4 Hessian has rank <= 2.
//! The law solves in dimensionless gains ks = (h kv1, h kv2, h² kp1, h² kp2)
//! with a ridge `eps = ridge_relative · trace(Ws) + 1e-12`; as eps → 0 this picks
//! the minimum-norm optimal gains. Optional extra rows keep each joint velocity
//! predicted one period ahead within a limit, and the torque change per period
//! within a rate limit.

use super::{
    qp_fallback, ControlLaw, Fallback, LawDiagnostics, LawOutput, SingularityDamping, TaskSpace,
    TorqueLimits,
};
use crate::model::{Joint2, JointState2, Scara};
use crate::path::PathSample;
use crate::qp::{Hildreth, HildrethSettings, QpProblem};
use crate::settings::{non_negative, positive, positive_each, SettingsError};
use nalgebra::{Matrix2, SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Number of decision variables (kv1, kv2, kp1, kp2).
pub const GAINS: usize = 4;
/// Largest number of constraint rows: 4 torque, 4 sign, 4 velocity, 4 rate.
pub const MAX_ROWS: usize = 16;

/// The QP PD-optimal solves each cycle, in scaled gains.
pub type PdQp = QpProblem<GAINS, MAX_ROWS>;

/// The acceleration the PD-optimal objective aims for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PdTarget {
    /// `xdd_d + (2/h) edot + (1/h²) e`: critically damped over the horizon h.
    #[default]
    Horizon,
    /// The paper read literally, `xdd_d`: the optimum is k = 0 (no feedback).
    Literal,
    /// The horizon target with the horizon chosen per cycle: the shortest h
    /// from `horizon_s` up to `max_horizon_s` whose target acceleration the
    /// controller's model can produce within the torque bound (on a geometric
    /// grid, 5 % per step); `max_horizon_s` when none can. With a small error
    /// it is the `horizon` target; when the bound binds, the target slows
    /// down to what the bound allows instead of winding up.
    FeasibleHorizon,
}

/// Settings of the PD-optimal law. As the `[law.pd_optimal]` table it holds
/// the law's own keys; the fields shared with the other laws (weights,
/// period, damping, solver) are not read from that table but filled in by
/// [`LawSettings::build`](super::LawSettings::build).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PdOptimalSettings {
    /// Diagonal of the objective weight Q (dimensionless, > 0).
    #[serde(skip)]
    pub q_weights: [f64; 2],
    /// Which target acceleration: `horizon` (default) or `literal`.
    pub target: PdTarget,
    /// Horizon h of the target and of the gain scaling (s); default 5 ms.
    /// The shortest horizon of the `feasible-horizon` target.
    pub horizon_s: f64,
    /// Longest horizon of the `feasible-horizon` target (s, >= `horizon_s`);
    /// default 0.2 s. Not used by the other targets.
    pub max_horizon_s: f64,
    /// `feasible-horizon`: how far beyond the bound the target torque may
    /// reach (dimensionless factor on the bound, >= 1; default 1.25), the
    /// QP's bound rows cutting the rest.
    pub target_overdrive: f64,
    /// `feasible-horizon`: time constant at which the horizon may shorten
    /// again (s, > 0; default 0.05 s): each period it may drop by at most
    /// the factor `1 − T / horizon_release_s`, while it may grow at once.
    pub horizon_release_s: f64,
    /// Ridge relative to the trace of the scaled Hessian (dimensionless); default 1e-4.
    pub ridge_relative: f64,
    /// Control period, used to predict the joint velocity and the torque rate (s).
    #[serde(skip)]
    pub control_period_s: f64,
    /// Optional joint speed limit one period ahead (rad/s per joint).
    #[serde(deserialize_with = "crate::settings::exact::option_array")]
    pub joint_velocity_limit_rad_s: Option<[f64; 2]>,
    /// Optional torque rate limit (N·m/s per joint).
    #[serde(deserialize_with = "crate::settings::exact::option_array")]
    pub torque_rate_limit_nm_s: Option<[f64; 2]>,
    /// Inverse-Jacobian damping near singularities.
    #[serde(skip)]
    pub damping: SingularityDamping,
    /// Hildreth solver settings.
    #[serde(skip)]
    pub qp: HildrethSettings,
}

impl Default for PdOptimalSettings {
    fn default() -> Self {
        Self {
            q_weights: [1.0, 1.0],
            target: PdTarget::Horizon,
            horizon_s: 0.005,
            max_horizon_s: 0.2,
            target_overdrive: 1.25,
            horizon_release_s: 0.05,
            ridge_relative: 1e-4,
            control_period_s: 0.001,
            joint_velocity_limit_rad_s: None,
            torque_rate_limit_nm_s: None,
            damping: SingularityDamping::default(),
            qp: HildrethSettings::default(),
        }
    }
}

impl PdOptimalSettings {
    /// Checks the law's own keys: a horizon > 0, a ridge >= 0, and optional
    /// velocity and rate limits > 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_horizons(
            self.horizon_s,
            self.max_horizon_s,
            self.horizon_release_s,
            self.target_overdrive,
        )?;
        non_negative("ridge_relative", self.ridge_relative)?;
        if let Some(v) = &self.joint_velocity_limit_rad_s {
            positive_each("joint_velocity_limit_rad_s", v)?;
        }
        if let Some(v) = &self.torque_rate_limit_nm_s {
            positive_each("torque_rate_limit_nm_s", v)?;
        }
        Ok(())
    }
}

/// Checks the horizons of PD-optimal's targets (the SCARA's law and the
/// arm law alike): `horizon_s`, `max_horizon_s` and `horizon_release_s`
/// finite and > 0, `max_horizon_s >= horizon_s`, and `target_overdrive`
/// finite and >= 1.
pub fn check_horizons(
    horizon_s: f64,
    max_horizon_s: f64,
    horizon_release_s: f64,
    target_overdrive: f64,
) -> Result<(), SettingsError> {
    positive("horizon_s", horizon_s)?;
    positive("max_horizon_s", max_horizon_s)?;
    positive("horizon_release_s", horizon_release_s)?;
    if !(target_overdrive.is_finite() && target_overdrive >= 1.0) {
        return Err(SettingsError::new(
            "target_overdrive",
            format!("{target_overdrive:?} must be a finite number >= 1"),
        ));
    }
    if max_horizon_s < horizon_s {
        return Err(SettingsError::new(
            "max_horizon_s",
            format!("{max_horizon_s:?} s must be >= horizon_s = {horizon_s:?} s"),
        ));
    }
    Ok(())
}

/// The `feasible-horizon` target's horizon, for any arm: the shortest h on
/// the grid `horizon_s · 1.0526^i` (up to `max_horizon_s`) for which
/// `fits(h)` (the target torque within the overdriven bound; the longest
/// when none fits), but never shorter than the previous cycle's horizon
/// times `1 − decay` (`decay = T / horizon_release_s`, at most 1), clamped
/// to `[horizon_s, max_horizon_s]`.
pub(crate) fn feasible_horizon_on_grid(
    horizon_s: f64,
    max_horizon_s: f64,
    decay: f64,
    previous_horizon_s: Option<f64>,
    fits: impl Fn(f64) -> bool,
) -> f64 {
    let mut h = horizon_s;
    while h < max_horizon_s && !fits(h) {
        h *= HORIZON_GROWTH;
    }
    let counted_down = previous_horizon_s.map_or(horizon_s, |p| p * (1.0 - decay));
    h.max(counted_down).clamp(horizon_s, max_horizon_s)
}

/// One cycle's QP with the torque map that turns its answer into a torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdProblem {
    /// The QP in scaled gains ks = (h kv1, h kv2, h² kp1, h² kp2), rows in the
    /// order of the paper's eq. 22, then the velocity and the rate rows.
    pub qp: PdQp,
    /// `G`: the torque per unit of scaled gain, `tau(ks) = G ks + r`
    /// (N·m per unit of ks).
    pub torque_gain: SMatrix<f64, 2, GAINS>,
    /// `r`: the torque with zero gains, i.e. the feed-forward (N·m).
    pub torque_offset: Joint2,
    /// Damping of the inverse Jacobian near a singularity (m); 0 away from it.
    pub jacobian_damping_m: f64,
    /// The horizon h of this cycle's target and gain scaling (s).
    pub horizon_s: f64,
}

/// Factor between neighbouring horizons the `feasible-horizon` target tries.
pub(crate) const HORIZON_GROWTH: f64 = 1.0 / 0.95;

/// The PD-optimal law with its solver and the previous torque (for the rate rows).
#[derive(Debug, Clone)]
pub struct PdOptimal {
    settings: PdOptimalSettings,
    limits: TorqueLimits,
    solver: Hildreth<GAINS, MAX_ROWS>,
    previous_tau: Option<Joint2>,
    /// The horizon of the previous cycle (s), for `feasible-horizon`.
    previous_horizon_s: Option<f64>,
}

impl PdOptimal {
    /// A law with these settings and this torque bound.
    pub fn new(settings: PdOptimalSettings, limits: TorqueLimits) -> Self {
        Self {
            settings,
            limits,
            solver: Hildreth::new(settings.qp),
            previous_tau: None,
            previous_horizon_s: None,
        }
    }

    /// The problem the next [`ControlLaw::step`] solves for this `state` and
    /// `desired` motion with the controller's `model` (the rate rows also
    /// depend on the torque of the previous step). Pure and allocation-free:
    /// calling it changes nothing, so the same problems can be handed to
    /// another solver.
    pub fn build_problem(
        &self,
        model: &Scara,
        state: &JointState2,
        desired: &PathSample,
    ) -> PdProblem {
        let s = &self.settings;
        let ts = TaskSpace::new(model, state, desired, &s.damping);
        let r = ts.torque_for(&desired.acceleration);
        let h = match s.target {
            PdTarget::FeasibleHorizon => self.feasible_horizon(&ts, &r),
            PdTarget::Horizon | PdTarget::Literal => s.horizon_s,
        };
        // E in scaled gains: E k = Es ks.
        let es = SMatrix::<f64, 2, GAINS>::new(
            ts.edot[0] / h,
            0.0,
            ts.e[0] / (h * h),
            0.0,
            0.0,
            ts.edot[1] / h,
            0.0,
            ts.e[1] / (h * h),
        );
        let target = match s.target {
            PdTarget::Horizon | PdTarget::FeasibleHorizon => ts.edot * (2.0 / h) + ts.e / (h * h),
            PdTarget::Literal => Joint2::zeros(),
        };
        let q = Matrix2::from_diagonal(&Joint2::from(s.q_weights));
        let mut w = es.transpose() * q * es;
        w += SMatrix::<f64, GAINS, GAINS>::identity() * (s.ridge_relative * w.trace() + 1e-12);
        let b = es.transpose() * q * target;

        // tau(ks) = G ks + r.
        let m_jinv = ts.mass * ts.jacobian_inverse;
        let g = m_jinv * es;
        let tmax = self.limits.max_nm();

        let mut a = SMatrix::<f64, MAX_ROWS, GAINS>::zeros();
        let mut c = SVector::<f64, MAX_ROWS>::zeros();
        let mut rows = 0;
        let mut push = |a_row: &[f64; GAINS], bound: f64| {
            for (j, v) in a_row.iter().enumerate() {
                a[(rows, j)] = *v;
            }
            c[rows] = bound;
            rows += 1;
        };
        let row_of = |m: &SMatrix<f64, 2, GAINS>, i: usize, sign: f64| {
            [
                sign * m[(i, 0)],
                sign * m[(i, 1)],
                sign * m[(i, 2)],
                sign * m[(i, 3)],
            ]
        };
        // Eq. 22 order: G ks <= tmax − r; −G ks <= tmax + r; −ks <= 0.
        for i in 0..2 {
            push(&row_of(&g, i, 1.0), tmax[i] - r[i]);
        }
        for i in 0..2 {
            push(&row_of(&g, i, -1.0), tmax[i] + r[i]);
        }
        for j in 0..GAINS {
            let mut e_j = [0.0; GAINS];
            e_j[j] = -1.0;
            push(&e_j, 0.0);
        }
        if let Some(vmax) = s.joint_velocity_limit_rad_s {
            // qd_next = qd + T J# (xdd_d + Es ks − Jdot qd).
            let t = s.control_period_s;
            let vel_g = ts.jacobian_inverse * es * t;
            let vel_r = state.qd + ts.jacobian_inverse * (desired.acceleration - ts.jdot_qdot) * t;
            for i in 0..2 {
                push(&row_of(&vel_g, i, 1.0), vmax[i] - vel_r[i]);
                push(&row_of(&vel_g, i, -1.0), vmax[i] + vel_r[i]);
            }
        }
        if let (Some(rate), Some(prev)) = (s.torque_rate_limit_nm_s, self.previous_tau) {
            let t = s.control_period_s;
            for i in 0..2 {
                let step = rate[i] * t;
                push(&row_of(&g, i, 1.0), prev[i] + step - r[i]);
                push(&row_of(&g, i, -1.0), -(prev[i] - step) + r[i]);
            }
        }

        PdProblem {
            qp: QpProblem { w, b, a, c, rows },
            torque_gain: g,
            torque_offset: r,
            jacobian_damping_m: ts.damping_m,
            horizon_s: h,
        }
    }

    /// The `feasible-horizon` target's horizon: the shortest h on the grid
    /// `horizon_s · 1.0526^i` (up to `max_horizon_s`) whose target torque
    /// `r + M^ J# ((2/h) edot + (1/h²) e)` is within `target_overdrive` times
    /// the bound (the longest when none is, also when the feed-forward `r`
    /// alone is not), but never shorter than the previous cycle's horizon
    /// times `1 − T / horizon_release_s`: a horizon that had to grow
    /// because the bound binds is released slowly, so that an approach
    /// planned over a long horizon is not stiffened halfway into an
    /// overshoot (which is how the 5 ms horizon loses a faster circle).
    fn feasible_horizon(&self, ts: &TaskSpace, r: &Joint2) -> f64 {
        let s = &self.settings;
        let m_jinv = ts.mass * ts.jacobian_inverse;
        let per_rate = m_jinv * (ts.edot * 2.0);
        let per_rate2 = m_jinv * ts.e;
        let tmax = self.limits.max_nm();
        let f = s.target_overdrive;
        let decay = (s.control_period_s / s.horizon_release_s).min(1.0);
        let fits = |h: f64| {
            let sigma = 1.0 / h;
            let tau = r + per_rate * sigma + per_rate2 * (sigma * sigma);
            (0..2).all(|i| tau[i].abs() <= f * tmax[i])
        };
        feasible_horizon_on_grid(
            s.horizon_s,
            s.max_horizon_s,
            decay,
            self.previous_horizon_s,
            fits,
        )
    }
}

impl ControlLaw for PdOptimal {
    fn step(&mut self, model: &Scara, state: &JointState2, desired: &PathSample) -> LawOutput {
        let problem = self.build_problem(model, state, desired);
        let mut ks = SVector::<f64, GAINS>::zeros();
        let report = self.solver.solve(&problem.qp, &mut ks);
        let fallback = qp_fallback(report.status);
        if fallback == Fallback::Saturated {
            // The QP could not be set up: zero gains, the feed-forward alone.
            ks = SVector::zeros();
        }
        // k >= 0 holds to the solver's tolerance; make it exact.
        ks.iter_mut().for_each(|v| *v = v.max(0.0));
        let tau = problem.torque_gain * ks + problem.torque_offset;
        let (tau, torque_at_bound, finite) = self.limits.clamp(&tau);
        let fallback = if finite {
            fallback
        } else {
            Fallback::ZeroTorque
        };
        self.previous_tau = Some(tau);
        self.previous_horizon_s = Some(problem.horizon_s);
        let h = problem.horizon_s;
        let scale = [h, h, h * h, h * h];
        let mut gains = [0.0; GAINS];
        for j in 0..GAINS {
            gains[j] = ks[j] / scale[j];
        }
        LawOutput {
            tau,
            diagnostics: LawDiagnostics {
                gains,
                qp_iterations: report.sweeps,
                qp_status: Some(report.status),
                qp_active_rows: report.active_rows,
                torque_at_bound,
                fallback,
                jacobian_damping_m: problem.jacobian_damping_m,
            },
        }
    }

    fn reset(&mut self) {
        self.solver.reset();
        self.previous_tau = None;
        self.previous_horizon_s = None;
    }
}
