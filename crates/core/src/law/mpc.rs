//! A model-predictive law: a receding-horizon plan of the torques over the
//! next 100 control periods, re-planned every cycle by one box-constrained QP.
//!
//! # The plan
//!
//! The horizon is cut into [`INTERVALS`] intervals of
//! [`INTERVAL_PERIODS`] control periods each (1, 1, 1, 2, 2, 3, 4, 6, 8,
//! 12, 20, 40: fine near now, coarse later; 100 periods, 100 ms at 1 kHz).
//! The torque is constant on each interval and inside the bound; the first
//! interval's torque is the one commanded.
//!
//! # One real-time iteration per cycle
//!
//! 1. **Shift.** The previous plan, moved on by one period, is this cycle's
//!    nominal plan (interval j takes the torque the previous plan had at the
//!    start of interval j one period later; the last one repeats). With no
//!    previous plan (the first cycle, after a reset or a fallback) every
//!    interval takes the feed-forward torque of the desired acceleration at
//!    the measured state, clipped.
//! 2. **Linearise.** The controller's own model is integrated along the
//!    nominal plan from the measured state (RK4, steps of at most four
//!    periods); at each interval's start the dynamics are linearised (finite
//!    differences in q and q̇, the exact M⁻¹ in τ) and discretised to
//!    second order in the interval's length.
//! 3. **Cost.** At the end of every interval inside the run (the first one
//!    always; nodes after the run's last step are not counted, so a run that
//!    ends with its path does not brake for the path's hold): the squared tip position error
//!    plus `velocity_weight_s²` times the squared tip velocity error against
//!    the path at that time (from the [`PathPreview`]), weighted by the
//!    interval's length; plus `rate_weight_m2_s2` times the integral of the
//!    squared torque rate (each joint's torque in units of its bound),
//!    counted from the torque commanded last cycle. The tip's position and
//!    velocity are linear in the torques through the sensitivities of step 2.
//! 4. **Solve.** The box QP in the torques (in units of the bound, so the box
//!    is [-1, 1]) by [`ProjectedNewton`], warm-started at the shifted plan,
//!    at most `qp.max_iterations` Newton steps.
//!
//! # Outcomes
//!
//! Solved: the answer is the new plan. Iteration cap: the last iterate (inside
//! the box, no worse than the shifted plan in the QP's cost), flagged
//! [`Fallback::ClippedIterate`]. Non-finite data or a Hessian without a
//! Cholesky factor: the shifted plan, clipped ([`Fallback::ShiftedPlan`]), and
//! the next cycle starts cold. The torque passes [`TorqueLimits::clamp`] here
//! and the controller's bound check after. Everything is fixed-size: no
//! allocation in [`ControlLaw::step`].

use super::{
    ControlLaw, Fallback, LawDiagnostics, LawOutput, SingularityDamping, TaskSpace, TorqueLimits,
};
use crate::model::{Joint2, JointState2, Mat2, Scara};
use crate::path::{PathPreview, PathSample};
use crate::qp::{BoxQp, BoxQpSettings, BoxQpStatus, ProjectedNewton, QpStatus};
use crate::settings::{non_negative, SettingsError};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Number of plan intervals.
pub const INTERVALS: usize = 12;
/// Length of each plan interval in control periods (100 in all).
pub const INTERVAL_PERIODS: [u32; INTERVALS] = [1, 1, 1, 2, 2, 3, 4, 6, 8, 12, 20, 40];
/// Decision variables: two torques per interval.
pub const VARIABLES: usize = 2 * INTERVALS;
/// Longest RK4 step of the prediction, in control periods.
const MAX_RK4_PERIODS: u32 = 4;

/// The QP the law solves each cycle: torques in units of the bound.
pub type MpcQp = BoxQp<VARIABLES>;

type State4 = SVector<f64, 4>;
type Sens = SMatrix<f64, 4, VARIABLES>;

/// Settings of the model-predictive law (`[law.mpc]`); the period and the
/// singularity damping are filled in by
/// [`LawSettings::build`](super::LawSettings::build).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcSettings {
    /// Weight of the tip velocity error against the position error (s, >= 0):
    /// the cost counts `|e|² + velocity_weight_s² |ė|²`; default 0.01 s.
    pub velocity_weight_s: f64,
    /// Weight of the integral of the squared torque rate, torques in units of
    /// their bound (m²·s², >= 0); default 1e-12.
    pub rate_weight_m2_s2: f64,
    /// The box-QP solver (`[law.mpc.qp]`).
    pub qp: BoxQpSettings,
    /// Control period (s).
    #[serde(skip)]
    pub control_period_s: f64,
    /// Inverse-Jacobian damping of the cold start's feed-forward.
    #[serde(skip)]
    pub damping: SingularityDamping,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self {
            velocity_weight_s: 0.01,
            rate_weight_m2_s2: 1e-12,
            qp: BoxQpSettings::default(),
            control_period_s: 0.001,
            damping: SingularityDamping::default(),
        }
    }
}

impl MpcSettings {
    /// Checks the weights (finite, >= 0) and the solver settings.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative("velocity_weight_s", self.velocity_weight_s)?;
        non_negative("rate_weight_m2_s2", self.rate_weight_m2_s2)?;
        self.qp.validate().map_err(|e| e.within("qp"))
    }
}

/// One cycle's QP and the plan it starts from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcProblem {
    /// The QP in torques per unit of bound, `z_j = tau_j / tau_max`.
    pub qp: MpcQp,
    /// The shifted plan (per unit of bound, clipped): the warm start and the fallback.
    pub start: SVector<f64, VARIABLES>,
}

/// The model-predictive law with its plan and solver.
#[derive(Debug, Clone)]
pub struct Mpc {
    settings: MpcSettings,
    limits: TorqueLimits,
    solver: ProjectedNewton,
    /// The last plan's torques per interval (N·m), finite and inside the bound.
    plan: Option<[Joint2; INTERVALS]>,
    /// The torque commanded last cycle (N·m).
    previous_tau: Option<Joint2>,
}

/// Start of each interval in control periods.
const fn interval_starts() -> [u32; INTERVALS + 1] {
    let mut s = [0; INTERVALS + 1];
    let mut j = 0;
    while j < INTERVALS {
        s[j + 1] = s[j] + INTERVAL_PERIODS[j];
        j += 1;
    }
    s
}
const STARTS: [u32; INTERVALS + 1] = interval_starts();

impl Mpc {
    /// A law with these settings and this torque bound.
    pub fn new(settings: MpcSettings, limits: TorqueLimits) -> Self {
        Self {
            settings,
            limits,
            solver: ProjectedNewton::new(settings.qp),
            plan: None,
            previous_tau: None,
        }
    }

    /// The shifted previous plan (N·m), or the clipped feed-forward when there is none.
    fn shifted_plan(
        &self,
        model: &Scara,
        state: &JointState2,
        desired: &PathSample,
    ) -> [Joint2; INTERVALS] {
        match &self.plan {
            Some(old) => {
                let mut new = [Joint2::zeros(); INTERVALS];
                for (j, tau) in new.iter_mut().enumerate() {
                    let t = STARTS[j] + 1;
                    let i = (0..INTERVALS)
                        .rfind(|&i| STARTS[i] <= t)
                        .unwrap_or(INTERVALS - 1);
                    *tau = old[i];
                }
                new
            }
            None => {
                let ts = TaskSpace::new(model, state, desired, &self.settings.damping);
                let (ff, _, _) = self.limits.clamp(&ts.torque_for(&desired.acceleration));
                [ff; INTERVALS]
            }
        }
    }

    /// The QP the next [`ControlLaw::step_with_preview`] solves. Pure and
    /// allocation-free (it reads the carried plan, changes nothing), so the
    /// same problems can be handed to another solver.
    pub fn build_problem(
        &self,
        model: &Scara,
        state: &JointState2,
        desired: &PathSample,
        preview: &PathPreview<'_>,
    ) -> MpcProblem {
        let s = &self.settings;
        let period = s.control_period_s;
        let tmax = self.limits.max_nm();
        let nominal = self.shifted_plan(model, state, desired);
        let mut start = SVector::<f64, VARIABLES>::zeros();
        for (j, tau) in nominal.iter().enumerate() {
            for i in 0..2 {
                start[2 * j + i] = if tmax[i] > 0.0 { tau[i] / tmax[i] } else { 0.0 };
            }
        }

        // Gauss-Newton cost in the torque change d = tau - nominal (N·m).
        let mut h = SMatrix::<f64, VARIABLES, VARIABLES>::zeros();
        let mut g = SVector::<f64, VARIABLES>::zeros();
        let mut x = State4::new(state.q[0], state.q[1], state.qd[0], state.qd[1]);
        let mut sens = Sens::zeros();
        let tv2 = s.velocity_weight_s * s.velocity_weight_s;
        for j in 0..INTERVALS {
            let dt = f64::from(INTERVAL_PERIODS[j]) * period;
            let used = 2 * (j + 1);
            {
                let (a, b) = discretised(model, &x, &nominal[j], dt);
                sens = a * sens;
                for r in 0..4 {
                    for c in 0..2 {
                        sens[(r, 2 * j + c)] += b[(r, c)];
                    }
                }
                x = integrate(model, &x, &nominal[j], INTERVAL_PERIODS[j], period);

                let ahead = f64::from(STARTS[j + 1]) * period;
                // Nothing after the run's end counts (the first node always).
                if j > 0 && !preview.within_run(ahead) {
                    continue;
                }
                let target = preview.ahead(ahead);
                let q = Joint2::new(x[0], x[1]);
                let qd = Joint2::new(x[2], x[3]);
                let jac = model.jacobian(&q);
                let dvel_dq = tip_velocity_q_derivative(model, &q, &qd);
                let r_pos = target.position - model.forward_kinematics(&q);
                let r_vel = target.velocity - jac * qd;
                let sq = sens.fixed_rows::<2>(0);
                let sqd = sens.fixed_rows::<2>(2);
                let c_pos: SMatrix<f64, 2, VARIABLES> = jac * sq;
                let c_vel: SMatrix<f64, 2, VARIABLES> = jac * sqd + dvel_dq * sq;
                // Only the first `used` columns are non-zero.
                for r in 0..used {
                    for c in r..used {
                        let v = (c_pos[(0, r)] * c_pos[(0, c)]
                            + c_pos[(1, r)] * c_pos[(1, c)]
                            + tv2
                                * (c_vel[(0, r)] * c_vel[(0, c)] + c_vel[(1, r)] * c_vel[(1, c)]))
                            * dt;
                        h[(r, c)] += v;
                    }
                    g[r] -= (c_pos[(0, r)] * r_pos[0]
                        + c_pos[(1, r)] * r_pos[1]
                        + tv2 * (c_vel[(0, r)] * r_vel[0] + c_vel[(1, r)] * r_vel[1]))
                        * dt;
                }
            }
        }
        for r in 0..VARIABLES {
            for c in 0..r {
                h[(r, c)] = h[(c, r)];
            }
        }
        // In torques per unit of bound: tau = D z, d = D (z - start).
        let mut dscale = SVector::<f64, VARIABLES>::zeros();
        for j in 0..INTERVALS {
            dscale[2 * j] = tmax[0];
            dscale[2 * j + 1] = tmax[1];
        }
        let mut hz = h;
        for r in 0..VARIABLES {
            for c in 0..VARIABLES {
                hz[(r, c)] *= dscale[r] * dscale[c];
            }
        }
        let mut gz = g.component_mul(&dscale) - hz * start;
        // Torque-rate penalty: rate_weight * sum_j |z_j - z_{j-1}|² / gap_j.
        let w = s.rate_weight_m2_s2;
        for j in 0..INTERVALS {
            let gap = if j == 0 {
                period
            } else {
                0.5 * f64::from(INTERVAL_PERIODS[j - 1] + INTERVAL_PERIODS[j]) * period
            };
            let c = w / gap;
            for i in 0..2 {
                let v = 2 * j + i;
                hz[(v, v)] += c;
                if j > 0 {
                    hz[(v - 2, v - 2)] += c;
                    hz[(v, v - 2)] -= c;
                    hz[(v - 2, v)] -= c;
                } else if let Some(prev) = self.previous_tau {
                    let z_prev = if tmax[i] > 0.0 {
                        prev[i] / tmax[i]
                    } else {
                        0.0
                    };
                    gz[v] -= c * z_prev;
                } else {
                    // No torque commanded yet: no anchor for the first rate.
                    hz[(v, v)] -= c;
                }
            }
        }
        // A positive scale does not move the minimiser; it keeps the
        // solver's tolerances meaningful, and a small ridge keeps H definite.
        let mean_diag = hz.trace() / VARIABLES as f64;
        let scale = if mean_diag.is_finite() && mean_diag > 0.0 {
            1.0 / mean_diag
        } else {
            1.0
        };
        hz *= scale;
        gz *= scale;
        for v in 0..VARIABLES {
            hz[(v, v)] += 1e-9;
        }
        MpcProblem {
            qp: BoxQp {
                h: hz,
                g: gz,
                lower: SVector::repeat(-1.0),
                upper: SVector::repeat(1.0),
            },
            start,
        }
    }

    fn solve_and_apply(&mut self, problem: &MpcProblem) -> LawOutput {
        let mut z = problem.start;
        let report = self.solver.solve(&problem.qp, &mut z);
        let (status, fallback) = match report.status {
            BoxQpStatus::Solved => (QpStatus::Solved, Fallback::None),
            BoxQpStatus::IterationCap => (QpStatus::IterationCap, Fallback::ClippedIterate),
            BoxQpStatus::NotPositiveDefinite => {
                (QpStatus::NotPositiveDefinite, Fallback::ShiftedPlan)
            }
            BoxQpStatus::NonFinite => (QpStatus::NonFinite, Fallback::ShiftedPlan),
        };
        if fallback == Fallback::ShiftedPlan {
            z = problem.qp.project(&problem.start);
        }
        let tmax = self.limits.max_nm();
        let mut plan = [Joint2::zeros(); INTERVALS];
        let mut finite = true;
        for (j, tau) in plan.iter_mut().enumerate() {
            let raw = Joint2::new(z[2 * j] * tmax[0], z[2 * j + 1] * tmax[1]);
            let (clipped, _, ok) = self.limits.clamp(&raw);
            finite &= ok;
            *tau = clipped;
        }
        let (tau, torque_at_bound, ok) = self.limits.clamp(&plan[0]);
        finite &= ok;
        // A fallback or a non-finite plan is not carried: the next cycle starts cold.
        self.plan = (finite && fallback != Fallback::ShiftedPlan).then_some(plan);
        self.previous_tau = Some(tau);
        LawOutput {
            tau,
            diagnostics: LawDiagnostics {
                gains: [0.0; 4],
                qp_iterations: report.iterations,
                qp_status: Some(status),
                qp_active_rows: report.at_bound,
                torque_at_bound,
                fallback: if ok { fallback } else { Fallback::ZeroTorque },
                jacobian_damping_m: 0.0,
            },
        }
    }
}

impl ControlLaw for Mpc {
    /// Without a preview of the path, the path ahead is extrapolated from
    /// `desired` with its acceleration held ([`PathPreview::Extrapolated`]).
    fn step(&mut self, model: &Scara, state: &JointState2, desired: &PathSample) -> LawOutput {
        self.step_with_preview(model, state, desired, &PathPreview::Extrapolated(*desired))
    }

    fn step_with_preview(
        &mut self,
        model: &Scara,
        state: &JointState2,
        desired: &PathSample,
        preview: &PathPreview<'_>,
    ) -> LawOutput {
        let problem = self.build_problem(model, state, desired, preview);
        self.solve_and_apply(&problem)
    }

    fn reset(&mut self) {
        self.plan = None;
        self.previous_tau = None;
    }
}

/// The state derivative (q̇, q̈) under the controller's model.
fn derivative(model: &Scara, x: &State4, tau: &Joint2) -> State4 {
    let q = Joint2::new(x[0], x[1]);
    let qd = Joint2::new(x[2], x[3]);
    let qdd = model.forward_dynamics(&q, &qd, tau);
    State4::new(x[2], x[3], qdd[0], qdd[1])
}

/// `periods` control periods of RK4 under the held `tau`, in steps of at
/// most [`MAX_RK4_PERIODS`] periods.
fn integrate(model: &Scara, x: &State4, tau: &Joint2, periods: u32, period_s: f64) -> State4 {
    let steps = periods.div_ceil(MAX_RK4_PERIODS);
    let dt = f64::from(periods) * period_s / f64::from(steps);
    let mut x = *x;
    for _ in 0..steps {
        x = rk4(model, &x, tau, dt);
    }
    x
}

/// One RK4 step of `dt` (s) under the held `tau`.
fn rk4(model: &Scara, x: &State4, tau: &Joint2, dt: f64) -> State4 {
    let k1 = derivative(model, x, tau);
    let k2 = derivative(model, &(x + k1 * (dt / 2.0)), tau);
    let k3 = derivative(model, &(x + k2 * (dt / 2.0)), tau);
    let k4 = derivative(model, &(x + k3 * dt), tau);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
}

/// The dynamics linearised at (x, tau) and discretised over `dt` to second
/// order: A = I + Ac dt + Ac² dt²/2, B = (I dt + Ac dt²/2) Bc.
fn discretised(
    model: &Scara,
    x: &State4,
    tau: &Joint2,
    dt: f64,
) -> (SMatrix<f64, 4, 4>, SMatrix<f64, 4, 2>) {
    let base = derivative(model, x, tau);
    let mut ac = SMatrix::<f64, 4, 4>::zeros();
    ac[(0, 2)] = 1.0;
    ac[(1, 3)] = 1.0;
    for k in 0..4 {
        let step = 1e-6 * (1.0 + x[k].abs());
        let mut xp = *x;
        xp[k] += step;
        let d = (derivative(model, &xp, tau) - base) / step;
        ac[(2, k)] = d[2];
        ac[(3, k)] = d[3];
    }
    let minv = model
        .mass_matrix(&Joint2::new(x[0], x[1]))
        .try_inverse()
        .unwrap_or_else(Mat2::zeros);
    let mut bc = SMatrix::<f64, 4, 2>::zeros();
    bc.fixed_view_mut::<2, 2>(2, 0).copy_from(&minv);
    let eye = SMatrix::<f64, 4, 4>::identity();
    let a = eye + ac * dt + ac * ac * (dt * dt / 2.0);
    let b = (eye * dt + ac * (dt * dt / 2.0)) * bc;
    (a, b)
}

/// d(J(q) q̇)/dq at fixed q̇ (1/s·m/rad).
fn tip_velocity_q_derivative(model: &Scara, q: &Joint2, qd: &Joint2) -> Mat2 {
    let p = model.params();
    let (l1, l2) = (p.l1_m, p.l2_m);
    let (s1, c1) = q[0].sin_cos();
    let (s12, c12) = (q[0] + q[1]).sin_cos();
    let (w1, w12) = (qd[0], qd[0] + qd[1]);
    Mat2::new(
        -l1 * c1 * w1 - l2 * c12 * w12,
        -l2 * c12 * w12,
        -l1 * s1 * w1 - l2 * s12 * w12,
        -l2 * s12 * w12,
    )
}
