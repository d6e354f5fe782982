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
//! paper's SCARA (which runs this law on its closed form, two joints and
//! the tip's x-y). The `feasible-horizon` target picks h per cycle (the shortest on a 5 % grid
//! from `horizon_s` to `max_horizon_s` whose target torque is within
//! `target_overdrive` times the bound, released slowly), and two optional
//! row sets keep each joint's rate one period ahead,
//! `q̇ + T q̈(ẍ_d + Es ks)`, within `joint_velocity_limit_rad_s` (2N more
//! rows) and the torque change per period within `torque_rate_limit_nm_s`.
//! The torque-rate rows have the torque rows' normals, so they are not
//! added as rows: each torque row's right-hand side becomes the tighter of
//! the two (the same feasible set as the SCARA's separate rows).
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
use crate::law::{Fallback, SingularityDamping};
use crate::model::ArmDynamics;
use crate::qp::{Hildreth, HildrethSettings, QpProblem};
use crate::settings::{non_negative, positive, SettingsError};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// The acceleration the PD-optimal objective aims for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PdTarget {
    /// `ẍ_d + (2/h) ė + (1/h²) e`: critically damped over the horizon h.
    #[default]
    Horizon,
    /// The paper read literally, `ẍ_d`: the optimum is k = 0 (no feedback).
    Literal,
    /// The horizon target with the horizon chosen per cycle: the shortest h
    /// from `horizon_s` up to `max_horizon_s` whose target acceleration the
    /// controller's model can produce within the torque bound (on a geometric
    /// grid, 5 % per step); `max_horizon_s` when none can. With a small error
    /// it is the `horizon` target; when the bound binds, the target slows
    /// down to what the bound allows instead of winding up.
    FeasibleHorizon,
}

/// Checks the horizons of PD-optimal's targets: `horizon_s`,
/// `max_horizon_s` and `horizon_release_s` finite and > 0,
/// `max_horizon_s >= horizon_s`, and `target_overdrive` finite and >= 1.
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

/// Factor between neighbouring horizons the `feasible-horizon` target tries.
const HORIZON_GROWTH: f64 = 1.0 / 0.95;

/// The `feasible-horizon` target's horizon: the shortest h on the grid
/// `horizon_s · 1.0526^i` (up to `max_horizon_s`) for which `fits(h)` (the
/// target torque within the overdriven bound; the longest when none fits),
/// but never shorter than the previous cycle's horizon times `1 − decay`
/// (`decay = T / horizon_release_s`, at most 1), clamped to
/// `[horizon_s, max_horizon_s]`.
fn feasible_horizon_on_grid(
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

/// Settings of the N-joint PD-optimal law for `N` joints and a task of
/// dimension `M`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPdOptimalSettings<const N: usize, const M: usize> {
    /// Diagonal of the objective weight Q (dimensionless, > 0).
    pub q_weights: [f64; M],
    /// `horizon` (default), `literal` or `feasible-horizon`.
    pub target: PdTarget,
    /// Horizon h of the target and of the gain scaling (s); default 5 ms.
    /// The shortest horizon of the `feasible-horizon` target.
    pub horizon_s: f64,
    /// Longest horizon of the `feasible-horizon` target (s, >= `horizon_s`);
    /// default 0.2 s.
    pub max_horizon_s: f64,
    /// `feasible-horizon`: how far beyond the bound the target torque may
    /// reach (factor on the bound, >= 1; default 1.25).
    pub target_overdrive: f64,
    /// `feasible-horizon`: time constant at which the horizon may shorten
    /// again (s, > 0; default 0.05 s).
    pub horizon_release_s: f64,
    /// Ridge relative to the trace of the scaled Hessian (dimensionless,
    /// >= 0); default 1e-4.
    pub ridge_relative: f64,
    /// Control period T of the velocity and torque-rate rows and of the
    /// horizon's release (s, > 0); default 1 ms.
    pub control_period_s: f64,
    /// Optional joint rate limit one period ahead (rad/s, m/s per joint, > 0).
    pub joint_velocity_limit_rad_s: Option<[f64; N]>,
    /// Optional torque rate limit (N·m/s, N/s per joint, > 0).
    pub torque_rate_limit_nm_s: Option<[f64; N]>,
    /// Inverse-Jacobian damping near singularities.
    pub damping: SingularityDamping,
    /// Hildreth solver settings.
    pub qp: HildrethSettings,
}

impl<const N: usize, const M: usize> Default for ArmPdOptimalSettings<N, M> {
    fn default() -> Self {
        Self {
            q_weights: [1.0; M],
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

impl<const N: usize, const M: usize> ArmPdOptimalSettings<N, M> {
    /// Checks weights > 0, horizons > 0 with `max_horizon_s >= horizon_s`,
    /// an overdrive >= 1, a ridge >= 0, a period > 0, rate limits > 0, the
    /// damping and the solver.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_each("q_weights", &self.q_weights, true)?;
        check_horizons(
            self.horizon_s,
            self.max_horizon_s,
            self.horizon_release_s,
            self.target_overdrive,
        )?;
        non_negative("ridge_relative", self.ridge_relative)?;
        positive("control_period_s", self.control_period_s)?;
        if let Some(v) = &self.joint_velocity_limit_rad_s {
            check_each("joint_velocity_limit_rad_s", v, true)?;
        }
        if let Some(v) = &self.torque_rate_limit_nm_s {
            check_each("torque_rate_limit_nm_s", v, true)?;
        }
        self.damping.validate().map_err(|e| e.within("damping"))?;
        self.qp
            .validate()
            .map_err(|e| SettingsError::from(e).within("qp"))
    }
}

/// The N-joint PD-optimal law with its solver: `N` joints, a task of
/// dimension `M`, `G = 2 M` gains and room for `R = 4 N + 2 M` rows (2N
/// torque, 2M sign and the optional 2N velocity rows; both checked when the
/// law is built, e.g. `ArmPdOptimal<7, 3, 6, 34>` for the Panda's tip
/// position).
#[derive(Debug, Clone)]
pub struct ArmPdOptimal<const N: usize, const M: usize, const G: usize, const R: usize> {
    settings: ArmPdOptimalSettings<N, M>,
    limits: ArmTorqueLimits<N>,
    posture: Option<NullSpacePosture<N>>,
    /// The structured solver (the law's default).
    structured: GainQp<N, M, G, R>,
    /// The dense solver, used instead when built by `dense_reference`.
    dense: Option<Hildreth<G, R>>,
    /// The torque of the previous step, for the torque-rate rows.
    previous_torque: Option<SVector<f64, N>>,
    /// The horizon of the previous step (s), for `feasible-horizon`.
    previous_horizon_s: Option<f64>,
}

/// One step's PD-optimal problem ([`ArmPdOptimal::problem_at`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPdProblem<const N: usize, const G: usize, const R: usize> {
    /// The QP in scaled gains `ks = (h kv, h² kp)`: rows 2N torque (upper
    /// then lower, each the tighter of the bound and the rate limit), 2M
    /// sign, then the 2N velocity rows when limited.
    pub qp: QpProblem<G, R>,
    /// `G`: the torque per unit of scaled gain, `τ(ks) = G ks + r`.
    pub torque_gain: SMatrix<f64, N, G>,
    /// `r`: the torque with zero gains, the feed-forward (N·m, N).
    pub torque_offset: SVector<f64, N>,
    /// The horizon h of the target and the gain scaling (s).
    pub horizon_s: f64,
}

/// One step's QP data common to both solver paths: the horizon, the target,
/// the feed-forward torque and the right-hand sides of the torque rows
/// (the tighter of the bound and the rate limit).
struct StepFrame<const N: usize, const M: usize> {
    horizon_s: f64,
    target: SVector<f64, M>,
    feed_forward: SVector<f64, N>,
    upper: SVector<f64, N>,
    lower: SVector<f64, N>,
}

impl<const N: usize, const M: usize, const G: usize, const R: usize> ArmPdOptimal<N, M, G, R> {
    /// Fails to compile unless `G = 2 M` and `R = 4 N + 2 M`.
    const SHAPE: () = assert!(
        G == 2 * M && R == 4 * N + 2 * M,
        "ArmPdOptimal<N, M, G, R> needs G = 2 M and R = 4 N + 2 M"
    );

    /// A law with these settings, this torque bound and, for a redundant
    /// arm, an optional null-space posture term.
    pub fn new(
        settings: ArmPdOptimalSettings<N, M>,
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
            previous_torque: None,
            previous_horizon_s: None,
        }
    }

    /// The same law solving its QP with the generic dense [`Hildreth`]
    /// (the QP of the paper's eq. 22 written out as a dense problem): the
    /// reference the default structured solver is tested and benchmarked
    /// against. Slower; the gains agree to the solver's tolerance.
    pub fn dense_reference(
        settings: ArmPdOptimalSettings<N, M>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self {
        Self {
            dense: Some(Hildreth::new(settings.qp)),
            ..Self::new(settings, limits, posture)
        }
    }

    /// The problem the next step solves at `state` with the controller's
    /// `model` and the `task` linearised there, its QP written out densely.
    /// Pure: calling it changes nothing (the torque-rate limit and the
    /// `feasible-horizon` target depend on the previous step), so the same
    /// problems can be handed to another solver.
    pub fn problem_at<D: ArmDynamics<N> + ?Sized>(
        &self,
        model: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) -> ArmPdProblem<N, G, R> {
        let s = &self.settings;
        let lin = ArmLinearisation::new(model, state, task, &s.damping, self.posture.as_ref());
        let frame = self.frame(&lin);
        let (qp, torque_gain) = self.dense_problem(&lin, state, &frame);
        ArmPdProblem {
            qp,
            torque_gain,
            torque_offset: frame.feed_forward,
            horizon_s: frame.horizon_s,
        }
    }

    /// The horizon, target, feed-forward torque and torque-row bounds of
    /// one step at the linearisation `lin`.
    fn frame(&self, lin: &ArmLinearisation<N, M>) -> StepFrame<N, M> {
        let s = &self.settings;
        let task = &lin.task;
        let r = lin.torque_for(&task.desired_acceleration);
        let h = match s.target {
            PdTarget::FeasibleHorizon => self.feasible_horizon(lin, &r),
            PdTarget::Horizon | PdTarget::Literal => s.horizon_s,
        };
        let target = match s.target {
            PdTarget::Horizon | PdTarget::FeasibleHorizon => {
                task.edot * (2.0 / h) + task.e / (h * h)
            }
            PdTarget::Literal => SVector::<f64, M>::zeros(),
        };
        let tmax = self.limits.max_nm();
        let mut upper = SVector::<f64, N>::from_fn(|k, _| tmax[k] - r[k]);
        let mut lower = SVector::<f64, N>::from_fn(|k, _| tmax[k] + r[k]);
        if let (Some(rate), Some(previous)) = (s.torque_rate_limit_nm_s, self.previous_torque) {
            for k in 0..N {
                let step = rate[k] * s.control_period_s;
                upper[k] = upper[k].min(previous[k] + step - r[k]);
                lower[k] = lower[k].min(step - previous[k] + r[k]);
            }
        }
        StepFrame {
            horizon_s: h,
            target,
            feed_forward: r,
            upper,
            lower,
        }
    }

    /// The `feasible-horizon` target's horizon: the shortest h on the grid `horizon_s · 1.0526^i` (up to
    /// `max_horizon_s`) whose target torque
    /// `r + M^ J# ((2/h) ė + (1/h²) e)` is within `target_overdrive` times
    /// the bound on every joint (the longest when none is), but never
    /// shorter than the previous step's horizon times
    /// `1 − T / horizon_release_s`: a horizon that had to grow because the
    /// bound binds is released slowly, so that an approach planned over a
    /// long horizon is not stiffened halfway into an overshoot (which is how
    /// the 5 ms horizon loses the SCARA's faster circle).
    fn feasible_horizon(&self, lin: &ArmLinearisation<N, M>, r: &SVector<f64, N>) -> f64 {
        let s = &self.settings;
        let mass_inverse = lin.mass * lin.jacobian_inverse;
        let per_rate = mass_inverse * (lin.task.edot * 2.0);
        let per_rate2 = mass_inverse * lin.task.e;
        let tmax = self.limits.max_nm();
        let f = s.target_overdrive;
        let decay = (s.control_period_s / s.horizon_release_s).min(1.0);
        let fits = |h: f64| {
            let sigma = 1.0 / h;
            (0..N).all(|k| {
                let tau = r[k] + per_rate[k] * sigma + per_rate2[k] * (sigma * sigma);
                tau.abs() <= f * tmax[k]
            })
        };
        feasible_horizon_on_grid(
            s.horizon_s,
            s.max_horizon_s,
            decay,
            self.previous_horizon_s,
            fits,
        )
    }

    /// `Es`, the task acceleration per unit of scaled gain at horizon `h`.
    fn gain_map(task: &TaskLinearisation<N, M>, h: f64) -> SMatrix<f64, M, G> {
        let mut es = SMatrix::<f64, M, G>::zeros();
        for i in 0..M {
            es[(i, i)] = task.edot[i] / h;
            es[(i, M + i)] = task.e[i] / (h * h);
        }
        es
    }

    /// The velocity rows' map and offset, `q̇_next = V ks + q̇_r`, with
    /// `V = T J# Es` and `q̇_r = q̇ + T q̈(ẍ_d)`; `None` without a limit.
    #[allow(clippy::type_complexity)]
    fn velocity_rows(
        &self,
        lin: &ArmLinearisation<N, M>,
        state: &ArmState<N>,
        es: &SMatrix<f64, M, G>,
    ) -> Option<(SMatrix<f64, N, G>, SVector<f64, N>, SVector<f64, N>)> {
        let s = &self.settings;
        let vmax = s.joint_velocity_limit_rad_s?;
        let t = s.control_period_s;
        let map = lin.jacobian_inverse * es * t;
        let offset = state.qd + lin.joint_acceleration_for(&lin.task.desired_acceleration) * t;
        let upper = SVector::<f64, N>::from_fn(|k, _| vmax[k] - offset[k]);
        let lower = SVector::<f64, N>::from_fn(|k, _| vmax[k] + offset[k]);
        Some((map, upper, lower))
    }

    /// The QP of one step in its structured form (the torque map inside).
    fn structured_problem(
        &self,
        lin: &ArmLinearisation<N, M>,
        state: &ArmState<N>,
        frame: &StepFrame<N, M>,
    ) -> GainProblem<N, M, G> {
        let s = &self.settings;
        let task = &lin.task;
        let (h, target) = (frame.horizon_s, &frame.target);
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
        problem.upper = frame.upper;
        problem.lower = frame.lower;
        if s.joint_velocity_limit_rad_s.is_some() {
            let es = Self::gain_map(task, h);
            if let Some((map, upper, lower)) = self.velocity_rows(lin, state, &es) {
                problem.velocity_rows = true;
                problem.velocity_map = map;
                problem.velocity_upper = upper;
                problem.velocity_lower = lower;
            }
        }
        problem
    }

    /// The dense QP of one step and its torque map `τ(ks) = G ks + r`
    /// (the reference path), rows in the structured solver's order.
    fn dense_problem(
        &self,
        lin: &ArmLinearisation<N, M>,
        state: &ArmState<N>,
        frame: &StepFrame<N, M>,
    ) -> (QpProblem<G, R>, SMatrix<f64, N, G>) {
        let s = &self.settings;
        let es = Self::gain_map(&lin.task, frame.horizon_s);
        let q = SMatrix::<f64, M, M>::from_diagonal(&SVector::from(s.q_weights));
        let mut w = es.transpose() * q * es;
        w += SMatrix::<f64, G, G>::identity() * (s.ridge_relative * w.trace() + 1e-12);
        let b = es.transpose() * q * frame.target;
        let g = lin.mass * (lin.jacobian_inverse * es);
        let mut a = SMatrix::<f64, R, G>::zeros();
        let mut c = SVector::<f64, R>::zeros();
        for i in 0..N {
            for j in 0..G {
                a[(i, j)] = g[(i, j)];
                a[(N + i, j)] = -g[(i, j)];
            }
            c[i] = frame.upper[i];
            c[N + i] = frame.lower[i];
        }
        for j in 0..G {
            a[(2 * N + j, j)] = -1.0;
        }
        let mut rows = 2 * N + G;
        if let Some((map, upper, lower)) = self.velocity_rows(lin, state, &es) {
            for i in 0..N {
                for j in 0..G {
                    a[(rows + i, j)] = map[(i, j)];
                    a[(rows + N + i, j)] = -map[(i, j)];
                }
                c[rows + i] = upper[i];
                c[rows + N + i] = lower[i];
            }
            rows += 2 * N;
        }
        (QpProblem { w, b, a, c, rows }, g)
    }
}

impl<
        const N: usize,
        const M: usize,
        const G: usize,
        const R: usize,
        D: ArmDynamics<N> + ?Sized,
    > ArmLaw<N, M, D> for ArmPdOptimal<N, M, G, R>
{
    fn step(
        &mut self,
        model: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) -> ArmLawOutput<N, M> {
        let s = self.settings;
        let lin = ArmLinearisation::new(model, state, task, &s.damping, self.posture.as_ref());
        let frame = self.frame(&lin);
        let r = frame.feed_forward;
        let mut ks = SVector::<f64, G>::zeros();
        // The reference path moves its solver out while the problem borrows
        // the law (a move, not an allocation).
        let (report, g) = if let Some(mut dense) = self.dense.take() {
            let (problem, g) = self.dense_problem(&lin, state, &frame);
            let report = dense.solve(&problem, &mut ks);
            self.dense = Some(dense);
            (report, g)
        } else {
            let problem = self.structured_problem(&lin, state, &frame);
            let report = self.structured.solve(&problem, &mut ks);
            (report, problem.torque_map)
        };
        let fallback = crate::law::qp_fallback(report.status);
        if fallback == Fallback::Saturated {
            // The QP could not be set up: zero gains, the feed-forward alone.
            ks = SVector::zeros();
        }
        // k >= 0 holds to the solver's tolerance; make it exact.
        ks.iter_mut().for_each(|v| *v = v.max(0.0));
        let (torque, torque_at_bound, finite) = self.limits.bound(&(g * ks + r));
        self.previous_torque = Some(torque.nm());
        self.previous_horizon_s = Some(frame.horizon_s);
        let h = frame.horizon_s;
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
        self.previous_torque = None;
        self.previous_horizon_s = None;
        self.structured.reset();
        if let Some(dense) = self.dense.as_mut() {
            dense.reset();
        }
    }
}
