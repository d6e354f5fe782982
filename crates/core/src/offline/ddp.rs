//! Box-constrained differential dynamic programming (iterative LQR, i.e. the
//! Gauss–Newton form: second derivatives of the dynamics left out) over the
//! whole run, for one smooth [`SampleCost`].
//!
//! Each iteration linearises the period map along the current torques,
//! sweeps backwards through the run solving at each step a two-variable box
//! QP for the torque correction (exactly, by its few candidate active sets)
//! and its feedback on the state, and rolls the corrected law forward with a
//! backtracking line search on the true cost. A Levenberg–Marquardt term on
//! the torque Hessian grows when a step fails and shrinks when it succeeds.

use super::cost::SampleCost;
use super::dynamics::{to_vector, StateJacobian, TorqueJacobian};
use super::OfflineProblem;
use crate::model::{Joint2, JointState2, Mat2};
use nalgebra::{Matrix4, SMatrix, Vector4};

type Matrix2x4 = SMatrix<f64, 2, 4>;

/// How one cost's iterations ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageStatus {
    /// The cost fell by less than the relative tolerance in an iteration
    /// (and, in the last stage, the projected gradient passed its test).
    Converged,
    /// The iteration cap was reached.
    IterationCap,
    /// No step along the torque correction lowered the cost, even with the
    /// largest regularisation: a (local) optimum to the solver's precision.
    NoProgress,
}

/// What one iteration did (for a progress line).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationReport {
    /// Iterations so far within this cost.
    pub iteration: u32,
    /// The mean cost after the iteration.
    pub cost: f64,
    /// The step length taken (0 when the step was refused).
    pub step: f64,
    /// The regularisation factor used.
    pub regularisation: f64,
}

/// The solver's knobs for one cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DdpSettings {
    pub max_iterations: u32,
    pub relative_tolerance: f64,
    /// Converged also needs the projected gradient at most this fraction
    /// of the largest gradient component (infinite: not checked).
    pub kkt_tolerance: f64,
}

/// Minimises the mean of `cost` over the samples, starting at (and
/// overwriting) `torques`. Returns the status and the iterations used.
pub(crate) fn minimise(
    problem: &OfflineProblem,
    cost: &SampleCost,
    settings: DdpSettings,
    torques: &mut [Joint2],
    on_iteration: &mut dyn FnMut(&IterationReport),
) -> (StageStatus, u32) {
    let n = torques.len();
    let mut map = problem.period_map();
    let mut states = problem.rollout_with(&mut map, torques);
    let mut value = problem.mean_cost(cost, &states);
    let mut a = vec![StateJacobian::zeros(); n];
    let mut b = vec![TorqueJacobian::zeros(); n];
    let mut feedforward = vec![Joint2::zeros(); n];
    let mut feedback = vec![Matrix2x4::zeros(); n];
    let mut trial = torques.to_vec();
    let mut trial_states = states.clone();
    let mut regularisation = 1e-6;
    const MAX_REGULARISATION: f64 = 1e8;
    const MIN_REGULARISATION: f64 = 1e-9;
    let lo = -problem.limits.max_nm();
    let hi = problem.limits.max_nm();
    let mut small_decrease = false;
    let mut gradient = vec![Joint2::zeros(); n];
    for iteration in 1..=settings.max_iterations {
        for k in 0..n {
            (a[k], b[k]) = map.linearise(&states[k], &torques[k]);
        }
        if small_decrease {
            if settings.kkt_tolerance.is_infinite() {
                return (StageStatus::Converged, iteration - 1);
            }
            adjoint_gradient(problem, cost, &states, (&a, &b), &mut gradient);
            let largest = gradient.iter().map(|g| g.amax()).fold(0.0, f64::max);
            if problem.projected_gradient_max(torques, &gradient)
                <= settings.kkt_tolerance * largest
            {
                return (StageStatus::Converged, iteration - 1);
            }
        }
        loop {
            let expected = backward_pass(
                problem,
                cost,
                &states,
                torques,
                (&a, &b),
                regularisation,
                (&mut feedforward, &mut feedback),
            );
            let mut accepted = None;
            let mut step = 1.0;
            while step >= 1.0 / 1024.0 {
                trial_states[0] = states[0];
                for k in 0..n {
                    let dx = to_vector(&trial_states[k]) - to_vector(&states[k]);
                    let u = torques[k] + feedforward[k] * step + feedback[k] * dx;
                    trial[k] = u.sup(&lo).inf(&hi);
                    trial_states[k + 1] = map.step(&trial_states[k], &trial[k]);
                }
                let trial_value = problem.mean_cost(cost, &trial_states);
                let predicted = -(step * expected.0 + step * step * expected.1);
                let actual = value - trial_value;
                if trial_value.is_finite() && actual > 0.0 && actual >= 1e-4 * predicted {
                    accepted = Some(trial_value);
                    break;
                }
                step /= 2.0;
            }
            match accepted {
                Some(new_value) => {
                    let decrease = value - new_value;
                    torques.copy_from_slice(&trial);
                    std::mem::swap(&mut states, &mut trial_states);
                    value = new_value;
                    // A full step says the model holds: trust it more; a
                    // short one says it does not: damp the next one more.
                    if step == 1.0 {
                        regularisation = (regularisation / 3.0).max(MIN_REGULARISATION);
                    } else if step < 0.25 {
                        regularisation *= 10.0;
                    }
                    on_iteration(&IterationReport {
                        iteration,
                        cost: value,
                        step,
                        regularisation,
                    });
                    small_decrease = decrease <= settings.relative_tolerance * value.abs();
                    break;
                }
                None => {
                    regularisation *= 10.0;
                    on_iteration(&IterationReport {
                        iteration,
                        cost: value,
                        step: 0.0,
                        regularisation,
                    });
                    if regularisation > MAX_REGULARISATION {
                        return (StageStatus::NoProgress, iteration);
                    }
                }
            }
        }
    }
    (StageStatus::IterationCap, settings.max_iterations)
}

/// The exact gradient of the mean cost with respect to every torque, by the
/// adjoint recursion over the linearisations (a, b) along `states`.
pub(crate) fn adjoint_gradient(
    problem: &OfflineProblem,
    cost: &SampleCost,
    states: &[JointState2],
    (a, b): (&[StateJacobian], &[TorqueJacobian]),
    gradient: &mut [Joint2],
) {
    let n = gradient.len();
    let mut adjoint = sample_derivatives(problem, cost, n, &states[n]).0;
    for k in (0..n).rev() {
        gradient[k] = b[k].transpose() * adjoint;
        adjoint = sample_derivatives(problem, cost, k, &states[k]).0 + a[k].transpose() * adjoint;
    }
}

/// The gradient and Gauss–Newton Hessian of one sample's cost with respect
/// to the state (only the angles enter, through the tip position).
pub(crate) fn sample_derivatives(
    problem: &OfflineProblem,
    cost: &SampleCost,
    k: usize,
    state: &JointState2,
) -> (Vector4<f64>, Matrix4<f64>) {
    let e_mm = problem.error_mm(k, state);
    let (_, grad_e, hess_e) = cost.evaluate(&e_mm);
    // e_mm = 1000 (x_d - x(q)): d e_mm / d q = -1000 J(q).
    let de_dq = -problem.model.jacobian(&state.q) * 1e3;
    let weight = 1.0 / problem.samples() as f64;
    let gq = de_dq.transpose() * grad_e * weight;
    let hq = de_dq.transpose() * hess_e * de_dq * weight;
    let mut g = Vector4::zeros();
    g.fixed_rows_mut::<2>(0).copy_from(&gq);
    let mut h = Matrix4::zeros();
    h.fixed_view_mut::<2, 2>(0, 0).copy_from(&hq);
    (g, h)
}

/// The backward sweep: fills the torque corrections and their state feedback
/// and returns the expected decrease model (linear, quadratic) coefficients.
fn backward_pass(
    problem: &OfflineProblem,
    cost: &SampleCost,
    states: &[JointState2],
    torques: &[Joint2],
    (a, b): (&[StateJacobian], &[TorqueJacobian]),
    regularisation: f64,
    (feedforward, feedback): (&mut [Joint2], &mut [Matrix2x4]),
) -> (f64, f64) {
    let n = torques.len();
    let max = problem.limits.max_nm();
    let (mut vx, mut vxx) = sample_derivatives(problem, cost, n, &states[n]);
    let mut expected = (0.0, 0.0);
    let mut largest_curvature: f64 = 0.0;
    for k in (0..n).rev() {
        let (lx, lxx) = sample_derivatives(problem, cost, k, &states[k]);
        let qx = lx + a[k].transpose() * vx;
        let qu = b[k].transpose() * vx;
        let vxx_a = vxx * a[k];
        let vxx_b = vxx * b[k];
        let qxx = lxx + a[k].transpose() * vxx_a;
        let mut quu = b[k].transpose() * vxx_b;
        let qux = b[k].transpose() * vxx_a;
        let curvature = quu.trace() / 2.0;
        largest_curvature = largest_curvature.max(curvature);
        let damping = regularisation * curvature + 1e-9 * largest_curvature + 1e-300;
        quu[(0, 0)] += damping;
        quu[(1, 1)] += damping;
        let u = torques[k];
        let (d, free) = box_qp_2(&quu, &qu, &(-max - u), &(max - u));
        let mut kk = Matrix2x4::zeros();
        match free {
            [true, true] => {
                let inv = quu.try_inverse().unwrap_or_else(Mat2::zeros);
                kk = -inv * qux;
            }
            [true, false] | [false, true] => {
                let i = if free[0] { 0 } else { 1 };
                let row = qux.row(i) * (-1.0 / quu[(i, i)]);
                kk.set_row(i, &row);
            }
            [false, false] => {}
        }
        feedforward[k] = d;
        feedback[k] = kk;
        expected.0 += d.dot(&qu);
        expected.1 += 0.5 * d.dot(&(quu * d));
        vx = qx + kk.transpose() * (quu * d) + kk.transpose() * qu + qux.transpose() * d;
        let v = qxx + kk.transpose() * quu * kk + kk.transpose() * qux + qux.transpose() * kk;
        vxx = (v + v.transpose()) * 0.5;
    }
    expected
}

/// Minimises 1/2 d'Hd + g'd over lo <= d <= hi (lo <= 0 <= hi, H positive
/// definite) exactly: the interior stationary point when it is inside, else
/// the best of the four edges' clipped one-dimensional minimisers. Returns d
/// and which components are free (strictly inside their bounds).
pub(crate) fn box_qp_2(h: &Mat2, g: &Joint2, lo: &Joint2, hi: &Joint2) -> (Joint2, [bool; 2]) {
    let objective = |d: &Joint2| 0.5 * d.dot(&(h * d)) + g.dot(d);
    if let Some(inv) = h.try_inverse() {
        let d = -inv * g;
        if (0..2).all(|i| d[i] > lo[i] && d[i] < hi[i]) {
            return (d, [true, true]);
        }
    }
    let mut best = Joint2::zeros();
    let mut best_value = f64::INFINITY;
    let mut best_free = [false, false];
    for fixed in 0..2 {
        let other = 1 - fixed;
        for bound in [lo[fixed], hi[fixed]] {
            let mut d = Joint2::zeros();
            d[fixed] = bound;
            let x = if h[(other, other)] > 0.0 {
                -(g[other] + h[(other, fixed)] * bound) / h[(other, other)]
            } else {
                0.0
            };
            d[other] = x.clamp(lo[other], hi[other]);
            let v = objective(&d);
            if v < best_value {
                best_value = v;
                best = d;
                best_free = [false, false];
                best_free[other] = d[other] > lo[other] && d[other] < hi[other];
            }
        }
    }
    (best, best_free)
}
