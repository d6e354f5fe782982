//! Box-constrained DDP (iterative LQR in Gauss–Newton form: the dynamics'
//! second derivatives left out) over states and torques of any dimension,
//! for the bound of any arm ([`super::arm`]), on dense matrices of run-time
//! size.
//!
//! Each iteration linearises every period along the current torques, sweeps
//! back through the run solving at each step a box QP in the torque
//! correction (projected Newton) with its feedback on the state, then rolls
//! the corrected law forward with a backtracking line search on the true
//! cost. A Levenberg–Marquardt term on the torque Hessian grows when no
//! step lowers the cost and shrinks after one that does.
//!
//! A problem says what one period does ([`DenseProblem::step`]), its exact
//! linearisation, and the cost of a sample with its gradient and
//! Gauss–Newton Hessian in the state; the solver does the rest. Offline
//! only: it allocates.

use super::cost::SampleCost;
use nalgebra::{DMatrix, DVector};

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

/// A run as the dense solver sees it.
pub(crate) trait DenseProblem {
    /// Control steps N (samples N + 1).
    fn steps(&self) -> usize;
    /// The torque bound per joint (N·m, N): |τ_i| <= max_i.
    fn torque_max(&self) -> &DVector<f64>;
    /// The state at t_0.
    fn initial(&self) -> DVector<f64>;
    /// The state one period after `x` under the held torque `u`.
    fn step(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64>;
    /// d next = A d x + B d u at (`x`, `u`).
    fn linearise(&self, x: &DVector<f64>, u: &DVector<f64>) -> (DMatrix<f64>, DMatrix<f64>);
    /// Sample k's share of the mean cost (weighted by 1/(N + 1)) in state
    /// `x`, its gradient and a positive semi-definite Hessian in the state.
    fn sample(
        &self,
        cost: &SampleCost,
        k: usize,
        x: &DVector<f64>,
    ) -> (f64, DVector<f64>, DMatrix<f64>);

    /// The states at t_0 … t_N under `torques`.
    fn rollout(&self, torques: &[DVector<f64>]) -> Vec<DVector<f64>> {
        let mut states = Vec::with_capacity(torques.len() + 1);
        states.push(self.initial());
        for u in torques {
            let next = self.step(states.last().expect("never empty"), u);
            states.push(next);
        }
        states
    }

    /// Sample k's share of the mean cost alone (what [`Self::sample`]
    /// returns first; a problem may compute it without the derivatives).
    fn sample_value(&self, cost: &SampleCost, k: usize, x: &DVector<f64>) -> f64 {
        self.sample(cost, k, x).0
    }

    /// The mean cost of the samples of `states`.
    fn mean_cost(&self, cost: &SampleCost, states: &[DVector<f64>]) -> f64 {
        states
            .iter()
            .enumerate()
            .map(|(k, x)| self.sample_value(cost, k, x))
            .sum()
    }
}

/// Minimises the mean of `cost` from (and into) `torques`.
pub(crate) fn minimise(
    problem: &(impl DenseProblem + Sync),
    cost: &SampleCost,
    settings: DdpSettings,
    torques: &mut [DVector<f64>],
    on_iteration: &mut dyn FnMut(&IterationReport),
) -> (StageStatus, u32) {
    let n = torques.len();
    let max = problem.torque_max().clone();
    let mut states = problem.rollout(torques);
    let mut value = problem.mean_cost(cost, &states);
    let mut lin: Vec<(DMatrix<f64>, DMatrix<f64>)> = Vec::with_capacity(n);
    let mut gains: Vec<(DVector<f64>, DMatrix<f64>)> = Vec::with_capacity(n);
    let mut regularisation = 1e-6;
    const MAX_REGULARISATION: f64 = 1e8;
    const MIN_REGULARISATION: f64 = 1e-9;
    let mut small_decrease = false;
    for iteration in 1..=settings.max_iterations {
        linearise_all(problem, &states, torques, &mut lin);
        if small_decrease {
            if settings.kkt_tolerance.is_infinite() {
                return (StageStatus::Converged, iteration - 1);
            }
            let gradient = adjoint_gradient(problem, cost, &states, &lin);
            let largest = gradient.iter().map(|g| g.amax()).fold(0.0, f64::max);
            if projected_gradient_max(&max, torques, &gradient) <= settings.kkt_tolerance * largest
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
                &lin,
                regularisation,
                &mut gains,
            );
            let mut accepted = None;
            let mut step = 1.0;
            while step >= 1.0 / 1024.0 {
                let mut trial_states = Vec::with_capacity(n + 1);
                let mut trial = Vec::with_capacity(n);
                trial_states.push(states[0].clone());
                for k in 0..n {
                    let dx = &trial_states[k] - &states[k];
                    let (ff, fb) = &gains[k];
                    let u = &torques[k] + ff * step + fb * dx;
                    let u = u.zip_map(&max, |v, m| v.clamp(-m, m));
                    let next = problem.step(&trial_states[k], &u);
                    trial.push(u);
                    trial_states.push(next);
                }
                let trial_value = problem.mean_cost(cost, &trial_states);
                let predicted = -(step * expected.0 + step * step * expected.1);
                let actual = value - trial_value;
                if trial_value.is_finite() && actual > 0.0 && actual >= 1e-4 * predicted {
                    accepted = Some((trial_value, trial, trial_states));
                    break;
                }
                step /= 2.0;
            }
            match accepted {
                Some((new_value, trial, trial_states)) => {
                    let decrease = value - new_value;
                    torques.clone_from_slice(&trial);
                    states = trial_states;
                    value = new_value;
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

/// The linearisation of every period along (`states`, `torques`) into
/// `lin`, split over the machine's cores (each period's is independent; the
/// result does not depend on the split).
pub(crate) fn linearise_all<P: DenseProblem + Sync>(
    problem: &P,
    states: &[DVector<f64>],
    torques: &[DVector<f64>],
    lin: &mut Vec<(DMatrix<f64>, DMatrix<f64>)>,
) {
    let n = torques.len();
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .clamp(1, 8);
    let chunk = n.div_ceil(threads).max(1);
    lin.clear();
    std::thread::scope(|scope| {
        let parts: Vec<_> = (0..n)
            .step_by(chunk)
            .map(|from| {
                let to = (from + chunk).min(n);
                scope.spawn(move || {
                    (from..to)
                        .map(|k| problem.linearise(&states[k], &torques[k]))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for part in parts {
            lin.extend(part.join().expect("a linearisation thread panicked"));
        }
    });
}

/// The exact gradient of the mean cost with respect to every torque, by the
/// adjoint recursion over the linearisations along `states`.
pub(crate) fn adjoint_gradient(
    problem: &impl DenseProblem,
    cost: &SampleCost,
    states: &[DVector<f64>],
    lin: &[(DMatrix<f64>, DMatrix<f64>)],
) -> Vec<DVector<f64>> {
    let n = lin.len();
    let mut gradient = vec![DVector::zeros(0); n];
    let mut adjoint = problem.sample(cost, n, &states[n]).1;
    for k in (0..n).rev() {
        let (a, b) = &lin[k];
        gradient[k] = b.transpose() * &adjoint;
        adjoint = problem.sample(cost, k, &states[k]).1 + a.transpose() * &adjoint;
    }
    gradient
}

/// The largest |component| of the projected gradient (the components that
/// push a torque out of its bound dropped).
pub(crate) fn projected_gradient_max(
    max: &DVector<f64>,
    torques: &[DVector<f64>],
    gradient: &[DVector<f64>],
) -> f64 {
    let mut worst: f64 = 0.0;
    for (tau, g) in torques.iter().zip(gradient) {
        for i in 0..tau.len() {
            let pg = if tau[i] >= max[i] * (1.0 - 1e-12) {
                g[i].max(0.0)
            } else if tau[i] <= -max[i] * (1.0 - 1e-12) {
                g[i].min(0.0)
            } else {
                g[i]
            };
            worst = worst.max(pg.abs());
        }
    }
    worst
}

/// The backward sweep: fills `gains` with (feedforward, feedback) per step
/// and returns the expected decrease model's (linear, quadratic) terms.
fn backward_pass(
    problem: &impl DenseProblem,
    cost: &SampleCost,
    states: &[DVector<f64>],
    torques: &[DVector<f64>],
    lin: &[(DMatrix<f64>, DMatrix<f64>)],
    regularisation: f64,
    gains: &mut Vec<(DVector<f64>, DMatrix<f64>)>,
) -> (f64, f64) {
    let n = torques.len();
    let max = problem.torque_max();
    let (_, mut vx, mut vxx) = problem.sample(cost, n, &states[n]);
    let mut expected = (0.0, 0.0);
    let mut largest_curvature: f64 = 0.0;
    gains.clear();
    gains.resize(n, (DVector::zeros(0), DMatrix::zeros(0, 0)));
    for k in (0..n).rev() {
        let (a, b) = &lin[k];
        let (_, lx, lxx) = problem.sample(cost, k, &states[k]);
        let qx = lx + a.transpose() * &vx;
        let qu = b.transpose() * &vx;
        let vxx_a = &vxx * a;
        let vxx_b = &vxx * b;
        let qxx = lxx + a.transpose() * &vxx_a;
        let mut quu = b.transpose() * &vxx_b;
        let qux = b.transpose() * &vxx_a;
        let m = quu.nrows();
        let curvature = quu.trace() / m as f64;
        largest_curvature = largest_curvature.max(curvature);
        let damping = regularisation * curvature + 1e-9 * largest_curvature + 1e-300;
        for i in 0..m {
            quu[(i, i)] += damping;
        }
        let u = &torques[k];
        let lo = -max - u;
        let hi = max - u;
        let (d, free) = box_qp(&quu, &qu, &lo, &hi);
        let mut kk = DMatrix::zeros(m, qux.ncols());
        let free_idx: Vec<usize> = (0..m).filter(|&i| free[i]).collect();
        if !free_idx.is_empty() {
            let hff = quu.select_rows(&free_idx).select_columns(&free_idx);
            if let Some(chol) = hff.cholesky() {
                let kf = -chol.solve(&qux.select_rows(&free_idx));
                for (r, &i) in free_idx.iter().enumerate() {
                    kk.set_row(i, &kf.row(r));
                }
            }
        }
        expected.0 += d.dot(&qu);
        expected.1 += 0.5 * d.dot(&(&quu * &d));
        let quu_d = &quu * &d;
        vx = qx + kk.transpose() * &quu_d + kk.transpose() * &qu + qux.transpose() * &d;
        let v = qxx + kk.transpose() * &quu * &kk + kk.transpose() * &qux + qux.transpose() * &kk;
        vxx = (&v + v.transpose()) * 0.5;
        gains[k] = (d, kk);
    }
    expected
}

/// Minimises 1/2 d'Hd + g'd over lo <= d <= hi (lo <= 0 <= hi, H positive
/// definite) by projected Newton steps on the free set with a projected
/// line search. Returns d and which components are strictly inside their
/// bounds.
pub(crate) fn box_qp(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &DVector<f64>,
    hi: &DVector<f64>,
) -> (DVector<f64>, Vec<bool>) {
    let m = g.len();
    let objective = |d: &DVector<f64>| 0.5 * d.dot(&(h * d)) + g.dot(d);
    let clamp =
        |d: DVector<f64>| DVector::from_iterator(m, (0..m).map(|i| d[i].clamp(lo[i], hi[i])));
    let mut d = clamp(DVector::zeros(m));
    let mut value = objective(&d);
    for _ in 0..100 {
        let grad = h * &d + g;
        let free: Vec<usize> = (0..m)
            .filter(|&i| !((d[i] <= lo[i] && grad[i] > 0.0) || (d[i] >= hi[i] && grad[i] < 0.0)))
            .collect();
        if free.is_empty() {
            break;
        }
        let hff = h.select_rows(&free).select_columns(&free);
        let Some(chol) = hff.cholesky() else { break };
        let sf = -chol.solve(&grad.select_rows(&free));
        let mut search = DVector::zeros(m);
        for (r, &i) in free.iter().enumerate() {
            search[i] = sf[r];
        }
        let mut t = 1.0;
        let mut improved = false;
        while t > 1e-12 {
            let candidate = clamp(&d + &search * t);
            let v = objective(&candidate);
            if v <= value + 1e-4 * grad.dot(&(&candidate - &d)) {
                improved = v < value;
                d = candidate;
                value = v;
                break;
            }
            t *= 0.5;
        }
        if !improved || t < 1.0 && search.amax() * t < 1e-14 {
            break;
        }
    }
    let free = (0..m).map(|i| d[i] > lo[i] && d[i] < hi[i]).collect();
    (d, free)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_box_qp_finds_the_kkt_point_of_every_active_set() {
        let h = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let bound = DVector::from_element(3, 1.0);
        // Inside: the unconstrained minimiser.
        let g = DVector::from_row_slice(&[0.3, -0.2, 0.1]);
        let (d, free) = box_qp(&h, &g, &-&bound, &bound);
        let inside = -h.clone().cholesky().unwrap().solve(&g);
        assert!((&d - &inside).amax() < 1e-12);
        assert_eq!(free, vec![true; 3]);
        // Pushed out: box KKT conditions at the answer.
        for g in [
            DVector::from_row_slice(&[-20.0, 1.0, 0.0]),
            DVector::from_row_slice(&[30.0, -30.0, 5.0]),
            DVector::from_row_slice(&[-9.0, -9.0, -9.0]),
        ] {
            let (d, free) = box_qp(&h, &g, &-&bound, &bound);
            let grad = &h * &d + &g;
            for i in 0..3 {
                assert!(d[i].abs() <= 1.0);
                if free[i] {
                    assert!(grad[i].abs() < 1e-9, "free {i}: {grad}");
                } else if d[i] >= 1.0 {
                    assert!(grad[i] <= 1e-9, "upper {i}: {grad}");
                } else {
                    assert!(grad[i] >= -1e-9, "lower {i}: {grad}");
                }
            }
        }
    }
}
