//! Hildreth's method specialised to the structure of the N-joint PD-optimal
//! QP, so that its set-up and sweeps cost O(N·M) per row instead of the
//! dense solver's O((2N + 2M)²·2M) set-up.
//!
//! The QP ([`ArmPdOptimal`](super::ArmPdOptimal)) is, in the 2M gains
//! `k = (h kv, h² kp)`:
//!
//! ```text
//! minimise 1/2 kᵀ W k − bᵀ k
//! subject to  g_i k <= u_i,  −g_i k <= l_i   (i < N, the torque rows)
//!             −k_j <= 0                      (j < 2M)
//!             v_i k <= p_i,  −v_i k <= o_i   (i < N, the velocity rows; optional)
//! ```
//!
//! The velocity rows (a joint rate one period ahead within its limit) are
//! a second block of ± pairs and are solved the same way; without them the
//! solver does exactly what it did before they existed.
//!
//! Three facts make it cheap. `W = Esᵀ Q Es + ε I` with a diagonal `Q` and
//! `Es = [diag(ė)/h diag(e)/h²]` couples only the pair `(kv_i, kp_i)` of
//! each task axis, so `W` is block diagonal with M 2 × 2 blocks and `W⁻¹` is
//! written down in closed form. The torque rows come in ± pairs of the same
//! row `g_i`, so `W⁻¹ g_iᵀ` serves both. And the rows `−k_j <= 0` are unit
//! vectors, whose `W⁻¹`-products have two entries.
//!
//! The iteration is the dense solver's ([`Hildreth`](crate::qp::Hildreth)),
//! row for row in the same order (2N + 2M rows, the paper's eq. 22), on the
//! same dual `1/2 βᵀ P β + βᵀ d` over `β >= 0` with `P = A W⁻¹ Aᵀ`: only
//! `P` is never formed. Instead the solver keeps `z = W⁻¹ Aᵀ β`, so that
//! `(P β)_i = a_i z` and the primal point is `x_u − z`. In exact arithmetic
//! its iterates, its stopping test, its infeasibility certificate (with
//! `||L⁻¹ Aᵀ y||² = (Aᵀ y)ᵀ W⁻¹ (Aᵀ y)`), its warm start and its statuses
//! are those of the dense solver; in floating point they agree to rounding,
//! which the tests check against the dense solver on random instances of
//! every size the arms use.

use crate::qp::{HildrethSettings, QpReport, QpStatus};
use nalgebra::{SMatrix, SVector};

/// Rows whose pivot is not above this fraction of the largest are skipped
/// (as in the dense solver).
const PIVOT_FLOOR: f64 = 1e-30;
/// Infeasibility ratio of the Farkas test (as in the dense solver).
const INFEASIBILITY_RATIO: f64 = 1e6;
/// The Farkas test runs every this many sweeps (as in the dense solver).
const CERTIFICATE_INTERVAL: u32 = 4;
/// Relative padding of `||G y||` in the certificate test.
const ROUNDING_PAD: f64 = 1e-14;
/// Relative rounding allowance of the row checks.
const FEASIBILITY_ROUNDING: f64 = 1e-12;
/// A Cholesky pivot at or below this fraction of `max W_jj` means `W` is
/// numerically singular (as in the dense solver).
const SINGULAR_PIVOT: f64 = f64::EPSILON;

/// One PD-optimal gain QP in its structured form: `M` task axes
/// (`G = 2 M` gains, `kv` first, then `kp`), `N` two-sided torque rows and,
/// when `velocity_rows` is set, `N` two-sided joint-velocity rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GainProblem<const N: usize, const M: usize, const G: usize> {
    /// `W[i, i]` of each axis (the kv-kv entry, ridge included).
    pub w_vv: SVector<f64, M>,
    /// `W[i, M + i]` of each axis (the kv-kp coupling).
    pub w_vp: SVector<f64, M>,
    /// `W[M + i, M + i]` of each axis (the kp-kp entry, ridge included).
    pub w_pp: SVector<f64, M>,
    /// Linear term `b` (objective `−bᵀ k`).
    pub b: SVector<f64, G>,
    /// The torque map `τ = torque_map k + r` (N·m per unit gain).
    pub torque_map: SMatrix<f64, N, G>,
    /// Right-hand side of the upper torque rows, `τ_max − r` (N·m).
    pub upper: SVector<f64, N>,
    /// Right-hand side of the lower torque rows, `τ_max + r` (N·m).
    pub lower: SVector<f64, N>,
    /// Whether the velocity rows are part of the problem.
    pub velocity_rows: bool,
    /// The velocity map `q̇_next = velocity_map k + q̇_r` (rad/s per unit gain).
    pub velocity_map: SMatrix<f64, N, G>,
    /// Right-hand side of the upper velocity rows, `v_max − q̇_r` (rad/s).
    pub velocity_upper: SVector<f64, N>,
    /// Right-hand side of the lower velocity rows, `v_max + q̇_r` (rad/s).
    pub velocity_lower: SVector<f64, N>,
}

impl<const N: usize, const M: usize, const G: usize> GainProblem<N, M, G> {
    /// A problem with every weight, row and bound zero, to be filled in.
    pub fn zeroed() -> Self {
        Self {
            w_vv: SVector::zeros(),
            w_vp: SVector::zeros(),
            w_pp: SVector::zeros(),
            b: SVector::zeros(),
            torque_map: SMatrix::zeros(),
            upper: SVector::zeros(),
            lower: SVector::zeros(),
            velocity_rows: false,
            velocity_map: SMatrix::zeros(),
            velocity_upper: SVector::zeros(),
            velocity_lower: SVector::zeros(),
        }
    }

    /// Rows in use: `2 N + G`, plus `2 N` with the velocity rows.
    pub fn rows(&self) -> usize {
        2 * N + G + if self.velocity_rows { 2 * N } else { 0 }
    }

    /// Axis of gain `j` and the index of its partner in the same 2 × 2 block.
    fn partner(j: usize) -> usize {
        if j < M {
            j + M
        } else {
            j - M
        }
    }
}

/// Which row index `i` is, in the dense solver's order: the upper torque
/// rows, the lower ones, the gains' sign rows, then the upper and the lower
/// velocity rows.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Row {
    /// Joint `t`'s torque row, `sign` +1 (upper) or −1 (lower).
    Torque(usize, f64),
    /// Gain `j >= 0`.
    Sign(usize),
    /// Joint `t`'s velocity row, `sign` +1 (upper) or −1 (lower).
    Velocity(usize, f64),
}

impl Row {
    fn of<const N: usize, const G: usize>(i: usize) -> Self {
        if i < N {
            Self::Torque(i, 1.0)
        } else if i < 2 * N {
            Self::Torque(i - N, -1.0)
        } else if i < 2 * N + G {
            Self::Sign(i - 2 * N)
        } else if i < 3 * N + G {
            Self::Velocity(i - 2 * N - G, 1.0)
        } else {
            Self::Velocity(i - 3 * N - G, -1.0)
        }
    }
}

/// The structured solver's scratch space and warm start: room for
/// `R = 4 N + G` multipliers (of which [`GainProblem::rows`] are used), in
/// the dense solver's row order.
#[derive(Debug, Clone)]
pub(crate) struct GainQp<const N: usize, const M: usize, const G: usize, const R: usize> {
    settings: HildrethSettings,
    beta: SVector<f64, R>,
    beta_prev: SVector<f64, R>,
    step: SVector<f64, R>,
    step_prev: SVector<f64, R>,
    direction: SVector<f64, R>,
    step_change: f64,
    /// True when the last solve was `Solved` (the only warm start kept).
    warm: bool,
    /// `W⁻¹` per block: (vv, vp, pp) entries.
    inv_vv: SVector<f64, M>,
    inv_vp: SVector<f64, M>,
    inv_pp: SVector<f64, M>,
    /// Column i: `W⁻¹ g_iᵀ` (the lower row's is its negative).
    h_torque: SMatrix<f64, G, N>,
    /// Column i: `W⁻¹ v_iᵀ` (the lower row's is its negative).
    h_velocity: SMatrix<f64, G, N>,
    /// Rows of the problem being solved.
    rows: usize,
    /// `z = W⁻¹ Aᵀ β`.
    z: SVector<f64, G>,
    /// `d = c − A x_u`.
    d: SVector<f64, R>,
    /// `P_ii`.
    pivot: SVector<f64, R>,
    /// `sqrt(P_ii)`.
    row_norm: SVector<f64, R>,
    /// Violation allowed per row before the multiplier terms.
    allowance: SVector<f64, R>,
}

/// What the set-up hands to the sweeps.
#[derive(Debug, Clone, Copy)]
struct Dual {
    floor: f64,
    max_violation_distance: f64,
}

impl<const N: usize, const M: usize, const G: usize, const R: usize> GainQp<N, M, G, R> {
    /// A solver with these settings (checked by the law's settings).
    pub fn new(settings: HildrethSettings) -> Self {
        Self {
            settings,
            beta: SVector::zeros(),
            beta_prev: SVector::zeros(),
            step: SVector::zeros(),
            step_prev: SVector::zeros(),
            direction: SVector::zeros(),
            step_change: 0.0,
            warm: false,
            inv_vv: SVector::zeros(),
            inv_vp: SVector::zeros(),
            inv_pp: SVector::zeros(),
            h_torque: SMatrix::zeros(),
            h_velocity: SMatrix::zeros(),
            rows: 2 * N + G,
            z: SVector::zeros(),
            d: SVector::zeros(),
            pivot: SVector::zeros(),
            row_norm: SVector::zeros(),
            allowance: SVector::zeros(),
        }
    }

    /// Forgets the warm start.
    pub fn reset(&mut self) {
        self.beta.fill(0.0);
        self.warm = false;
    }

    /// `W⁻¹ v` with the stored block inverse.
    fn apply_inverse(&self, v: &SVector<f64, G>) -> SVector<f64, G> {
        let mut out = SVector::<f64, G>::zeros();
        for i in 0..M {
            let (a, b) = (v[i], v[M + i]);
            out[i] = self.inv_vv[i] * a + self.inv_vp[i] * b;
            out[M + i] = self.inv_vp[i] * a + self.inv_pp[i] * b;
        }
        out
    }

    /// `W⁻¹` entry `(j, j)` and `(partner, j)` for the unit row of gain `j`.
    fn inverse_column(&self, j: usize) -> (f64, f64) {
        if j < M {
            (self.inv_vv[j], self.inv_vp[j])
        } else {
            (self.inv_pp[j - M], self.inv_vp[j - M])
        }
    }

    /// `Aᵀ y` for multipliers (or a certificate candidate) `y`.
    fn rows_transposed(
        &self,
        problem: &GainProblem<N, M, G>,
        y: &SVector<f64, R>,
    ) -> SVector<f64, G> {
        let mut net = SVector::<f64, N>::zeros();
        for i in 0..N {
            net[i] = y[i] - y[N + i];
        }
        let mut out = problem.torque_map.tr_mul(&net);
        for j in 0..G {
            out[j] -= y[2 * N + j];
        }
        if problem.velocity_rows {
            for i in 0..N {
                net[i] = y[2 * N + G + i] - y[3 * N + G + i];
            }
            out += problem.velocity_map.tr_mul(&net);
        }
        out
    }

    /// `a_i z` for row `i`.
    fn row_times(
        &self,
        problem: &GainProblem<N, M, G>,
        i: usize,
        z: &SVector<f64, G>,
    ) -> (f64, f64) {
        let (map, t, sign) = match Row::of::<N, G>(i) {
            Row::Sign(j) => return (-z[j], z[j].abs()),
            Row::Torque(t, sign) => (&problem.torque_map, t, sign),
            Row::Velocity(t, sign) => (&problem.velocity_map, t, sign),
        };
        let mut sum = 0.0;
        let mut magnitude = 0.0;
        for j in 0..G {
            let term = map[(t, j)] * z[j];
            sum += term;
            magnitude += term.abs();
        }
        (sign * sum, magnitude)
    }

    /// Solves `problem` into `x` (the gains), with the dense solver's
    /// statuses and output conventions: `x` is always finite.
    pub fn solve(&mut self, problem: &GainProblem<N, M, G>, x: &mut SVector<f64, G>) -> QpReport {
        self.rows = problem.rows();
        if !finite(problem) {
            return self.fail(QpStatus::NonFinite, 0, x);
        }
        if !self.invert_hessian(problem) {
            return self.fail(QpStatus::NotPositiveDefinite, 0, x);
        }
        let x_u = self.apply_inverse(&problem.b);
        if !x_u.iter().all(|v| v.is_finite()) {
            return self.fail(QpStatus::NonFinite, 0, x);
        }
        self.slacks_at(problem, &x_u);
        if !self.d.iter().all(|v| v.is_finite()) {
            return self.fail(QpStatus::NonFinite, 0, x);
        }
        if (0..self.rows).all(|i| self.d[i] >= -self.allowance[i]) {
            x.copy_from(&x_u);
            self.beta.fill(0.0);
            self.warm = true;
            return QpReport {
                status: QpStatus::Solved,
                sweeps: 0,
                active_rows: 0,
            };
        }
        let Some(dual) = self.set_up_dual(problem) else {
            return self.fail(QpStatus::NonFinite, 0, x);
        };
        if !(self.settings.warm_start && self.warm) {
            self.beta.fill(0.0);
        }
        self.warm = false;
        self.refresh_z(problem);
        let (status, sweeps) = self.run_sweeps(problem, &dual);
        if status == QpStatus::NonFinite {
            return self.fail(status, sweeps, x);
        }
        self.recover_primal(problem, status, sweeps, &x_u, &dual, x)
    }

    /// The block inverse of `W`, after the dense solver's Cholesky test:
    /// every pivot positive and above `SINGULAR_PIVOT · max W_jj`.
    fn invert_hessian(&mut self, problem: &GainProblem<N, M, G>) -> bool {
        let mut max_diag = 0.0_f64;
        let mut min_pivot = f64::INFINITY;
        for i in 0..M {
            let (vv, vp, pp) = (problem.w_vv[i], problem.w_vp[i], problem.w_pp[i]);
            let second = pp - vp * vp / vv;
            if !(vv > 0.0 && second > 0.0) {
                return false;
            }
            max_diag = max_diag.max(vv).max(pp);
            min_pivot = min_pivot.min(vv).min(second);
            let det = vv * second;
            self.inv_vv[i] = pp / det;
            self.inv_vp[i] = -vp / det;
            self.inv_pp[i] = vv / det;
        }
        min_pivot > SINGULAR_PIVOT * max_diag
    }

    /// `d = c − A x_u` and each row's allowance
    /// `tol (1 + |c_i|) + 1e-12 (|c_i| + Σ_j |a_ij x_u,j|)`.
    fn slacks_at(&mut self, problem: &GainProblem<N, M, G>, x_u: &SVector<f64, G>) {
        let tol = self.settings.tolerance;
        for t in 0..N {
            let (ax, magnitude) = self.row_times(problem, t, x_u);
            for (row, c, ax) in [(t, problem.upper[t], ax), (N + t, problem.lower[t], -ax)] {
                self.d[row] = c - ax;
                self.allowance[row] =
                    tol * (1.0 + c.abs()) + FEASIBILITY_ROUNDING * (c.abs() + magnitude);
            }
        }
        for j in 0..G {
            self.d[2 * N + j] = x_u[j];
            self.allowance[2 * N + j] = tol + FEASIBILITY_ROUNDING * x_u[j].abs();
        }
        if problem.velocity_rows {
            for t in 0..N {
                let (upper, lower) = (2 * N + G + t, 3 * N + G + t);
                let (ax, magnitude) = self.row_times(problem, upper, x_u);
                let rows = [
                    (upper, problem.velocity_upper[t], ax),
                    (lower, problem.velocity_lower[t], -ax),
                ];
                for (row, c, ax) in rows {
                    self.d[row] = c - ax;
                    self.allowance[row] =
                        tol * (1.0 + c.abs()) + FEASIBILITY_ROUNDING * (c.abs() + magnitude);
                }
            }
        }
    }

    /// `W⁻¹ g_iᵀ`, the pivots `P_ii`, the floor, the row norms and the scale
    /// of the certificate test. `None` when a value overflowed.
    fn set_up_dual(&mut self, problem: &GainProblem<N, M, G>) -> Option<Dual> {
        for t in 0..N {
            let row: SVector<f64, G> = problem.torque_map.row(t).transpose();
            let h = self.apply_inverse(&row);
            let p = row.dot(&h);
            self.h_torque.set_column(t, &h);
            self.pivot[t] = p;
            self.pivot[N + t] = p;
        }
        for j in 0..G {
            self.pivot[2 * N + j] = self.inverse_column(j).0;
        }
        if problem.velocity_rows {
            for t in 0..N {
                let row: SVector<f64, G> = problem.velocity_map.row(t).transpose();
                let h = self.apply_inverse(&row);
                let p = row.dot(&h);
                self.h_velocity.set_column(t, &h);
                self.pivot[2 * N + G + t] = p;
                self.pivot[3 * N + G + t] = p;
            }
        }
        if !self
            .h_torque
            .iter()
            .chain(self.h_velocity.iter())
            .chain(self.pivot.iter())
            .all(|v| v.is_finite())
        {
            return None;
        }
        let floor = PIVOT_FLOOR * self.pivot.max();
        let mut max_violation_distance = 0.0_f64;
        for i in 0..self.rows {
            self.row_norm[i] = self.pivot[i].sqrt();
            if self.pivot[i] > floor && self.d[i] < 0.0 {
                max_violation_distance = max_violation_distance.max(-self.d[i] / self.row_norm[i]);
            }
        }
        Some(Dual {
            floor,
            max_violation_distance,
        })
    }

    /// `z = W⁻¹ Aᵀ β` from scratch.
    fn refresh_z(&mut self, problem: &GainProblem<N, M, G>) {
        let at_beta = self.rows_transposed(problem, &self.beta);
        self.z = self.apply_inverse(&at_beta);
    }

    /// Adds `delta` times row `i`'s `W⁻¹ a_iᵀ` to `z`.
    fn move_z(&mut self, i: usize, delta: f64) {
        match Row::of::<N, G>(i) {
            Row::Torque(t, sign) => {
                let column = self.h_torque.column(t);
                self.z.axpy(sign * delta, &column, 1.0);
            }
            Row::Velocity(t, sign) => {
                let column = self.h_velocity.column(t);
                self.z.axpy(sign * delta, &column, 1.0);
            }
            Row::Sign(j) => {
                let (own, other) = self.inverse_column(j);
                self.z[j] -= delta * own;
                self.z[GainProblem::<N, M, G>::partner(j)] -= delta * other;
            }
        }
    }

    /// The dense solver's loop: sweeps until converged with every row
    /// holding, a certificate, an overflow or the sweep cap.
    fn run_sweeps(&mut self, problem: &GainProblem<N, M, G>, dual: &Dual) -> (QpStatus, u32) {
        let tol = self.settings.tolerance;
        let mut sweeps = 0_u32;
        self.step.fill(0.0);
        self.step_change = 0.0;
        while sweeps < self.settings.max_sweeps {
            sweeps += 1;
            let Some(max_delta) = self.sweep(problem, dual) else {
                return (QpStatus::NonFinite, sweeps);
            };
            if max_delta <= tol {
                self.refresh_z(problem);
                if self.rows_hold(problem, dual.floor, false) {
                    return (QpStatus::Solved, sweeps);
                }
            }
            if dual.max_violation_distance > 0.0 && self.certificate_found(problem, dual, sweeps) {
                return (QpStatus::Infeasible, sweeps);
            }
        }
        (QpStatus::IterationCap, sweeps)
    }

    /// One projected Gauss-Seidel sweep over the rows in order; the largest
    /// change of a multiplier, or `None` on overflow.
    fn sweep(&mut self, problem: &GainProblem<N, M, G>, dual: &Dual) -> Option<f64> {
        self.beta_prev.copy_from(&self.beta);
        let mut max_delta = 0.0_f64;
        for i in 0..self.rows {
            let p_ii = self.pivot[i];
            let old = self.beta[i];
            if p_ii <= dual.floor {
                if old != 0.0 {
                    self.move_z(i, -old);
                    self.beta[i] = 0.0;
                }
                continue;
            }
            let (az, _) = self.row_times(problem, i, &self.z);
            let s = self.d[i] + az - p_ii * old;
            let candidate = -s / p_ii;
            if !candidate.is_finite() {
                return None;
            }
            let new = if candidate > 0.0 { candidate } else { 0.0 };
            let delta = new - old;
            max_delta = max_delta.max(delta.abs());
            if delta != 0.0 {
                self.move_z(i, delta);
                self.beta[i] = new;
            }
        }
        Some(max_delta)
    }

    /// True when every used row (`skipped = false`) or every skipped row
    /// holds at the current `z`: slack `d_i + a_i z` at least
    /// `−(allowance_i + 1e-12 Σ_j |a_ij z_j|)`.
    fn rows_hold(&self, problem: &GainProblem<N, M, G>, floor: f64, skipped: bool) -> bool {
        (0..self.rows)
            .filter(|&i| (self.pivot[i] > floor) != skipped)
            .all(|i| {
                let (az, magnitude) = self.row_times(problem, i, &self.z);
                self.d[i] + az >= -(self.allowance[i] + FEASIBILITY_ROUNDING * magnitude)
            })
    }

    /// The dense solver's certificate schedule: the last step of the
    /// multipliers and its Aitken extrapolation, tested every
    /// `CERTIFICATE_INTERVAL` sweeps.
    fn certificate_found(
        &mut self,
        problem: &GainProblem<N, M, G>,
        dual: &Dual,
        sweeps: u32,
    ) -> bool {
        self.step_prev.copy_from(&self.step);
        self.step.copy_from(&self.beta);
        self.step -= &self.beta_prev;
        self.direction.copy_from(&self.step);
        self.direction -= &self.step_prev;
        let step_change = self.direction.norm();
        let ratio = step_change / self.step_change;
        self.step_change = step_change;
        if sweeps % CERTIFICATE_INTERVAL != 0 {
            return false;
        }
        if self.farkas_bound_exceeds(problem, &self.step, dual) {
            return true;
        }
        if sweeps >= 3 && ratio > 0.0 && ratio < 1.0 {
            let extrapolated = self.direction * (ratio / (1.0 - ratio)) + self.step;
            return self.farkas_bound_exceeds(problem, &extrapolated, dual);
        }
        false
    }

    /// Farkas test on `y = max(candidate, 0)`: `d'y < 0` and
    /// `−d'y > 1e6 · max_violation_distance · (||L⁻¹Aᵀy|| + pad)`.
    fn farkas_bound_exceeds(
        &self,
        problem: &GainProblem<N, M, G>,
        candidate: &SVector<f64, R>,
        dual: &Dual,
    ) -> bool {
        let y = candidate.map(|v| v.max(0.0));
        let dy = self.d.dot(&y);
        if dy >= 0.0 {
            return false;
        }
        let pad = self.row_norm.dot(&y);
        let at_y = self.rows_transposed(problem, &y);
        let norm = at_y.dot(&self.apply_inverse(&at_y)).max(0.0).sqrt();
        -dy > INFEASIBILITY_RATIO * dual.max_violation_distance * (norm + ROUNDING_PAD * pad)
    }

    /// `x = x_u − z`, the active rows, the skipped rows' check and the warm
    /// start, as in the dense solver.
    fn recover_primal(
        &mut self,
        problem: &GainProblem<N, M, G>,
        mut status: QpStatus,
        sweeps: u32,
        x_u: &SVector<f64, G>,
        dual: &Dual,
        x: &mut SVector<f64, G>,
    ) -> QpReport {
        self.refresh_z(problem);
        *x = x_u - self.z;
        if !x.iter().all(|v| v.is_finite()) {
            if status == QpStatus::Solved {
                return self.fail(QpStatus::NonFinite, sweeps, x);
            }
            x.copy_from(x_u);
        }
        let mut active_rows = 0_u32;
        for i in 0..self.rows.min(32) {
            if self.beta[i] > 0.0 {
                active_rows |= 1 << i;
            }
        }
        if status == QpStatus::Solved && !self.rows_hold(problem, dual.floor, true) {
            status = QpStatus::Infeasible;
        }
        if status == QpStatus::Solved {
            self.warm = true;
        } else {
            self.reset();
        }
        QpReport {
            status,
            sweeps,
            active_rows,
        }
    }

    /// A solve without a usable primal point: zero output, cold restart.
    fn fail(&mut self, status: QpStatus, sweeps: u32, x: &mut SVector<f64, G>) -> QpReport {
        x.fill(0.0);
        self.reset();
        QpReport {
            status,
            sweeps,
            active_rows: 0,
        }
    }
}

/// True when every entry of the problem is finite.
fn finite<const N: usize, const M: usize, const G: usize>(problem: &GainProblem<N, M, G>) -> bool {
    let GainProblem {
        w_vv,
        w_vp,
        w_pp,
        b,
        torque_map,
        upper,
        lower,
        velocity_rows,
        velocity_map,
        velocity_upper,
        velocity_lower,
    } = problem;
    let velocity = || {
        velocity_map
            .iter()
            .chain(velocity_upper.iter())
            .chain(velocity_lower.iter())
            .all(|v| v.is_finite())
    };
    w_vv.iter()
        .chain(w_vp.iter())
        .chain(w_pp.iter())
        .chain(b.iter())
        .chain(torque_map.iter())
        .chain(upper.iter())
        .chain(lower.iter())
        .all(|v| v.is_finite())
        && (!velocity_rows || velocity())
}

#[cfg(test)]
mod tests {
    //! The structured solver against the dense [`Hildreth`] on the same
    //! QPs, random instances of every size the arm laws use.

    use super::*;
    use crate::qp::{Hildreth, QpProblem};
    use crate::rng::SplitMix64;

    /// The dense form of `problem`, rows in the paper's eq. 22 order.
    fn dense<const N: usize, const M: usize, const G: usize, const R: usize>(
        problem: &GainProblem<N, M, G>,
    ) -> QpProblem<G, R> {
        let mut w = SMatrix::<f64, G, G>::zeros();
        for i in 0..M {
            w[(i, i)] = problem.w_vv[i];
            w[(i, M + i)] = problem.w_vp[i];
            w[(M + i, i)] = problem.w_vp[i];
            w[(M + i, M + i)] = problem.w_pp[i];
        }
        let mut a = SMatrix::<f64, R, G>::zeros();
        let mut c = SVector::<f64, R>::zeros();
        for k in 0..N {
            for j in 0..G {
                a[(k, j)] = problem.torque_map[(k, j)];
                a[(N + k, j)] = -problem.torque_map[(k, j)];
            }
            c[k] = problem.upper[k];
            c[N + k] = problem.lower[k];
        }
        for j in 0..G {
            a[(2 * N + j, j)] = -1.0;
        }
        if problem.velocity_rows {
            for k in 0..N {
                for j in 0..G {
                    a[(2 * N + G + k, j)] = problem.velocity_map[(k, j)];
                    a[(3 * N + G + k, j)] = -problem.velocity_map[(k, j)];
                }
                c[2 * N + G + k] = problem.velocity_upper[k];
                c[3 * N + G + k] = problem.velocity_lower[k];
            }
        }
        QpProblem {
            w,
            b: problem.b,
            a,
            c,
            rows: problem.rows(),
        }
    }

    /// A random PD-optimal-like QP: task errors and rates, weights, a torque
    /// map, a feed-forward torque that sometimes exceeds the bound.
    fn random_problem<const N: usize, const M: usize, const G: usize>(
        rng: &mut SplitMix64,
        velocity_rows: bool,
    ) -> GainProblem<N, M, G> {
        let h = 0.005;
        let scale = 10f64.powf(rng.uniform(-4.0, 0.0));
        let mut problem = GainProblem::<N, M, G>::zeroed();
        let mut trace = 0.0;
        for i in 0..M {
            let e = scale * rng.uniform(-1.0, 1.0);
            let edot = scale * rng.uniform(-20.0, 20.0);
            let (ev, ep, q) = (edot / h, e / (h * h), rng.uniform(0.1, 10.0));
            let target = 2.0 * edot / h + e / (h * h);
            problem.w_vv[i] = ev * q * ev;
            problem.w_vp[i] = ev * q * ep;
            problem.w_pp[i] = ep * q * ep;
            trace += problem.w_vv[i] + problem.w_pp[i];
            problem.b[i] = ev * q * target;
            problem.b[M + i] = ep * q * target;
            for k in 0..N {
                let inverse = rng.uniform(-3.0, 3.0);
                problem.torque_map[(k, i)] = inverse * ev;
                problem.torque_map[(k, M + i)] = inverse * ep;
            }
        }
        let ridge = 1e-4 * trace + 1e-12;
        problem.w_vv.add_scalar_mut(ridge);
        problem.w_pp.add_scalar_mut(ridge);
        for k in 0..N {
            let tmax = rng.uniform(1.0, 90.0);
            let r = tmax * rng.uniform(-1.1, 1.1);
            problem.upper[k] = tmax - r;
            problem.lower[k] = tmax + r;
        }
        if velocity_rows {
            problem.velocity_rows = true;
            for k in 0..N {
                let period_per_mass = 1e-3 * rng.uniform(0.05, 2.0);
                for j in 0..G {
                    problem.velocity_map[(k, j)] =
                        problem.torque_map[(k, j)] * period_per_mass * rng.uniform(0.5, 1.5);
                }
                let vmax = rng.uniform(0.5, 3.0);
                let v = vmax * rng.uniform(-1.05, 1.05);
                problem.velocity_upper[k] = vmax - v;
                problem.velocity_lower[k] = vmax + v;
            }
        }
        problem
    }

    /// `count` random problems (and a warm-started sequence of each) solved
    /// by both solvers: same status on all but a few borderline cases, and
    /// where both are `Solved` the same gains to 1e-6 of their size.
    fn agree<const N: usize, const M: usize, const G: usize, const R: usize>(
        seed: u64,
        velocity_rows: bool,
    ) {
        let mut rng = SplitMix64::new(seed);
        let settings = HildrethSettings::default();
        let mut structured = GainQp::<N, M, G, R>::new(settings);
        let mut reference = Hildreth::<G, R>::new(settings);
        let (mut solved, mut constrained, mut differing_status) = (0, 0, 0);
        let count = 2000;
        for _ in 0..count {
            let problem = random_problem::<N, M, G>(&mut rng, velocity_rows);
            let mut x = SVector::<f64, G>::zeros();
            let mut want = SVector::<f64, G>::zeros();
            let got = structured.solve(&problem, &mut x);
            let expected = reference.solve(&dense::<N, M, G, R>(&problem), &mut want);
            assert!(x.iter().all(|v| v.is_finite()));
            if got.status != expected.status {
                differing_status += 1;
                continue;
            }
            if got.status == QpStatus::Solved {
                solved += 1;
                if got.sweeps > 0 {
                    constrained += 1;
                }
                let size = 1.0 + want.amax();
                assert!(
                    (x - want).amax() <= 1e-6 * size,
                    "N={N} M={M}: {x} vs {want} ({got:?} vs {expected:?})"
                );
            }
        }
        assert!(
            differing_status * 100 <= count,
            "N={N} M={M}: {differing_status} of {count} statuses differ"
        );
        // The instances exercise the sweeps, not only the fast path.
        assert!(
            solved > count / 4 && constrained > count / 10,
            "{solved} {constrained}"
        );
    }

    #[test]
    fn the_structured_solver_matches_the_dense_one_at_every_arm_size() {
        for velocity_rows in [false, true] {
            let seed = u64::from(velocity_rows) * 10;
            agree::<2, 2, 4, 12>(seed + 1, velocity_rows);
            agree::<7, 3, 6, 34>(seed + 2, velocity_rows);
            agree::<7, 6, 12, 40>(seed + 3, velocity_rows);
            agree::<7, 7, 14, 42>(seed + 4, velocity_rows);
        }
    }

    #[test]
    fn non_finite_or_singular_problems_fail_with_zero_gains() {
        let mut rng = SplitMix64::new(9);
        let mut solver = GainQp::<7, 3, 6, 34>::new(HildrethSettings::default());
        let mut problem = random_problem::<7, 3, 6>(&mut rng, false);
        problem.upper[2] = f64::NAN;
        let mut x = SVector::<f64, 6>::repeat(1.0);
        assert_eq!(solver.solve(&problem, &mut x).status, QpStatus::NonFinite);
        assert_eq!(x, SVector::<f64, 6>::zeros());
        let mut problem = random_problem::<7, 3, 6>(&mut rng, true);
        problem.velocity_upper[4] = f64::INFINITY;
        x.fill(1.0);
        assert_eq!(solver.solve(&problem, &mut x).status, QpStatus::NonFinite);
        let mut problem = random_problem::<7, 3, 6>(&mut rng, false);
        problem.w_vv[1] = -1.0;
        x.fill(1.0);
        assert_eq!(
            solver.solve(&problem, &mut x).status,
            QpStatus::NotPositiveDefinite
        );
        assert_eq!(x, SVector::<f64, 6>::zeros());
    }
}
