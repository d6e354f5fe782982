//! Hildreth's dual coordinate-ascent solver (see the parent module docs).

use core::fmt;

use nalgebra::{Cholesky, Const, SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Default sweep-to-sweep multiplier change at which a solve counts as converged.
const DEFAULT_TOLERANCE: f64 = 1e-7;
/// Default bound on the number of Gauss-Seidel sweeps per solve.
const DEFAULT_MAX_SWEEPS: u32 = 1000;
/// A row is skipped when its pivot `P_ii` is not above this fraction of the
/// largest pivot (a row norm, in the `W^-1` metric, below `1e-15` of the largest).
const PIVOT_FLOOR: f64 = 1e-30;
/// Infeasibility is declared when the Farkas bound puts every feasible point
/// more than this many times farther from the unconstrained minimiser than the
/// farthest single violated hyperplane.
const INFEASIBILITY_RATIO: f64 = 1e6;
/// The Farkas test runs every this many sweeps (one test costs about as much
/// as a sweep).
const CERTIFICATE_INTERVAL: u32 = 4;
/// Relative padding of `||G y||` covering rounding in the certificate test.
const ROUNDING_PAD: f64 = 1e-14;
/// Relative rounding allowance in the row checks: slacks are trusted only to
/// this fraction of the magnitudes that were summed to form them.
const FEASIBILITY_ROUNDING: f64 = 1e-12;
/// Cholesky pivots `L_jj^2` at or below this fraction of `max_j W_jj` mean `W`
/// is numerically singular.
const SINGULAR_PIVOT: f64 = f64::EPSILON;

/// Settings of the Hildreth solver. All quantities are dimensionless numbers
/// (the solver does not know physical units). As the `[law.qp]` table of a
/// scenario, unknown keys are refused and omitted ones take these defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HildrethSettings {
    /// Convergence threshold. A solve is `Solved` once no multiplier changed by
    /// more than this (absolute) amount during one sweep *and* every used row
    /// holds to within `tolerance * (1 + |c_i|)` plus a rounding allowance of
    /// `1e-12` times the magnitudes summed to form the row's slack (the same
    /// test decides whether the unconstrained minimiser is accepted). Must be
    /// finite and greater than zero. Default `1e-7`.
    pub tolerance: f64,
    /// Maximum number of Gauss-Seidel sweeps per solve; the solve ends as
    /// `IterationCap` when they are used up. Must be at least 1. Default `1000`.
    pub max_sweeps: u32,
    /// Start from the multipliers of the previous successful solve when it used
    /// the same number of rows. Default `true`.
    pub warm_start: bool,
}

impl Default for HildrethSettings {
    fn default() -> Self {
        Self {
            tolerance: DEFAULT_TOLERANCE,
            max_sweeps: DEFAULT_MAX_SWEEPS,
            warm_start: true,
        }
    }
}

impl HildrethSettings {
    /// Checks that `tolerance` is finite and positive and `max_sweeps >= 1`.
    pub fn validate(&self) -> Result<(), QpSettingsError> {
        let tolerance_ok = self.tolerance.is_finite() && self.tolerance > 0.0;
        if !tolerance_ok {
            return Err(QpSettingsError::InvalidTolerance {
                value: self.tolerance,
            });
        }
        if self.max_sweeps < 1 {
            return Err(QpSettingsError::ZeroMaxSweeps);
        }
        Ok(())
    }
}

/// Why a [`HildrethSettings`] value was rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum QpSettingsError {
    /// `tolerance` was not a finite number greater than zero.
    InvalidTolerance {
        /// The rejected value.
        value: f64,
    },
    /// `max_sweeps` was zero.
    ZeroMaxSweeps,
}

impl fmt::Display for QpSettingsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidTolerance { value } => {
                write!(f, "QP tolerance must be finite and > 0, got {value}")
            }
            Self::ZeroMaxSweeps => f.write_str("QP max_sweeps must be at least 1, got 0"),
        }
    }
}

impl std::error::Error for QpSettingsError {}

impl From<QpSettingsError> for crate::settings::SettingsError {
    fn from(e: QpSettingsError) -> Self {
        match e {
            QpSettingsError::InvalidTolerance { value } => {
                Self::new("tolerance", format!("{value} must be a finite number > 0"))
            }
            QpSettingsError::ZeroMaxSweeps => Self::new("max_sweeps", "0 must be at least 1"),
        }
    }
}

/// Outcome of one [`Hildreth::solve`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Converged (or the unconstrained minimiser was feasible); the output is
    /// the solution to within the tolerance.
    Solved,
    /// `max_sweeps` sweeps ran without convergence; the output is the last
    /// iterate's primal point and may violate rows slightly.
    IterationCap,
    /// The constraints admit no (reasonably near) feasible point; the output
    /// is the last iterate's primal point, which violates some rows.
    Infeasible,
    /// `W` is not positive definite, or numerically singular (a Cholesky
    /// pivot `L_jj^2` at or below machine epsilon times the largest diagonal
    /// entry of `W`); the output is zero.
    NotPositiveDefinite,
    /// A used entry of `W`, `b`, `A` or `c` was NaN or infinite, or an
    /// intermediate value overflowed; the output is zero.
    NonFinite,
}

/// Summary of one [`Hildreth::solve`].
#[must_use]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QpReport {
    /// How the solve ended.
    pub status: QpStatus,
    /// Gauss-Seidel sweeps performed (0 on the unconstrained fast path and on
    /// failures detected before iterating).
    pub sweeps: u32,
    /// Bit `i` is set when row `i` ended with a positive multiplier (is
    /// active). Rows from 32 on are not represented. For `IterationCap` and
    /// `Infeasible` it describes the last iterate; for `NonFinite` and
    /// `NotPositiveDefinite` it is 0.
    pub active_rows: u32,
}

/// One quadratic program `min 1/2 x'Wx - b'x  s.t.  A x <= c` (first `rows`
/// rows only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpProblem<const N: usize, const M: usize> {
    /// Symmetric positive definite Hessian. Only its lower triangle
    /// (diagonal included) is used by the factorisation; all entries must be
    /// finite.
    pub w: SMatrix<f64, N, N>,
    /// Linear term, entering the objective as `-b'x`.
    pub b: SVector<f64, N>,
    /// Constraint matrix, one row per constraint; rows from `rows` on are ignored.
    pub a: SMatrix<f64, M, N>,
    /// Constraint right-hand sides; entries from `rows` on are ignored.
    pub c: SVector<f64, M>,
    /// Number of leading rows of `a` / `c` in use. Values above `M` are treated as `M`.
    pub rows: usize,
}

/// Hildreth QP solver with fixed capacity: `N` variables, up to `M` rows.
/// It keeps the multipliers of the last successful solve for warm starts and
/// all scratch space, so solving never allocates.
#[derive(Debug, Clone)]
pub struct Hildreth<const N: usize, const M: usize> {
    settings: HildrethSettings,
    /// Multipliers; entries from the last solve's `rows` on are always zero.
    beta: SVector<f64, M>,
    /// Multipliers before the current sweep.
    beta_prev: SVector<f64, M>,
    /// Change of the multipliers over the last sweep.
    step: SVector<f64, M>,
    /// Change of the multipliers over the sweep before.
    step_prev: SVector<f64, M>,
    /// Extrapolated limit direction of `step` (certificate candidate).
    direction: SVector<f64, M>,
    /// `||step - step_prev||` after the last sweep (0 before the first).
    step_change: f64,
    /// Row count of the last successful solve (`None`: no warm start available).
    warm_rows: Option<usize>,
    /// `G = L^-1 A'` (unused columns zero).
    g: SMatrix<f64, N, M>,
    /// `H = W^-1 A'` (unused columns zero).
    h: SMatrix<f64, N, M>,
    /// `P = G'G = A W^-1 A'`.
    p: SMatrix<f64, M, M>,
    /// `d = c - A W^-1 b` (unused entries zero).
    d: SVector<f64, M>,
    /// `||g_i|| = sqrt(P_ii)` per row (W^-1-norm of the row).
    row_norm: SVector<f64, M>,
    /// Violation allowed per row before the multiplier terms (see `rows_hold`).
    allowance: SVector<f64, M>,
}

impl<const N: usize, const M: usize> Default for Hildreth<N, M> {
    /// A solver with [`HildrethSettings::default`].
    fn default() -> Self {
        Self::new(HildrethSettings::default())
    }
}

impl<const N: usize, const M: usize> Hildreth<N, M> {
    /// Creates a solver. The settings are not checked here (use
    /// [`HildrethSettings::validate`] or [`Hildreth::try_new`]); with invalid
    /// settings solves still terminate and return finite output, but a
    /// non-positive or NaN tolerance can never converge and `max_sweeps = 0`
    /// always ends in `IterationCap` unless the fast path applies.
    pub fn new(settings: HildrethSettings) -> Self {
        Self {
            settings,
            beta: SVector::zeros(),
            beta_prev: SVector::zeros(),
            step: SVector::zeros(),
            step_prev: SVector::zeros(),
            direction: SVector::zeros(),
            step_change: 0.0,
            warm_rows: None,
            g: SMatrix::zeros(),
            h: SMatrix::zeros(),
            p: SMatrix::zeros(),
            d: SVector::zeros(),
            allowance: SVector::zeros(),
            row_norm: SVector::zeros(),
        }
    }

    /// Creates a solver after validating the settings.
    pub fn try_new(settings: HildrethSettings) -> Result<Self, QpSettingsError> {
        settings.validate()?;
        Ok(Self::new(settings))
    }

    /// The settings in use.
    pub fn settings(&self) -> &HildrethSettings {
        &self.settings
    }

    /// Multipliers of the last solve (one per row, `>= 0`). All zero after
    /// [`Hildreth::reset`], after the fast path, and after any outcome other
    /// than `Solved`.
    pub fn multipliers(&self) -> &SVector<f64, M> {
        &self.beta
    }

    /// Forgets the stored multipliers, so the next solve starts cold.
    pub fn reset(&mut self) {
        self.beta.fill(0.0);
        self.warm_rows = None;
    }

    /// Solves `problem` and writes the primal answer into `x`.
    ///
    /// Starts from the stored multipliers when `warm_start` is set and the
    /// previous solve was `Solved` with the same `rows`; otherwise from zero.
    /// `x` is always finite: the solution when `Solved`, the last iterate's
    /// primal point (or the unconstrained minimiser) on `IterationCap` /
    /// `Infeasible`, and zero on `NonFinite` / `NotPositiveDefinite`. Performs
    /// no heap allocation; the work is bounded by `max_sweeps`.
    ///
    /// The phases, in order: check the data and factor `W`; the unconstrained
    /// minimiser (returned at once if it holds every row); the dual set-up;
    /// the starting multipliers; the Gauss-Seidel sweeps, with the
    /// infeasibility certificate tested along the way; primal recovery.
    pub fn solve(&mut self, problem: &QpProblem<N, M>, x: &mut SVector<f64, N>) -> QpReport {
        let rows = problem.rows.min(M);
        if !used_data_is_finite(problem, rows) {
            return self.fail(QpStatus::NonFinite, 0, x);
        }
        let Some(chol) = factor_hessian(&problem.w) else {
            return self.fail(QpStatus::NotPositiveDefinite, 0, x);
        };
        let x_u = match self.unconstrained_minimiser(problem, rows, &chol) {
            Ok(x_u) => x_u,
            Err(status) => return self.fail(status, 0, x),
        };
        if self.unconstrained_holds(rows) {
            return self.accept_unconstrained(&x_u, rows, x);
        }
        let dual = match self.set_up_dual(problem, rows, chol.l_dirty()) {
            Ok(dual) => dual,
            Err(status) => return self.fail(status, 0, x),
        };
        self.start_multipliers(rows);
        let (status, sweeps) = self.run_sweeps(&dual);
        if status == QpStatus::NonFinite {
            return self.fail(status, sweeps, x);
        }
        self.recover_primal(status, sweeps, &x_u, &dual, x)
    }

    /// The unconstrained minimiser `x_u = W^-1 b`. Also fills the dual's
    /// linear term `d = c - A x_u` and each used row's allowance
    /// `tol * (1 + |c_i|) + 1e-12 * (|c_i| + sum_j |a_ij x_u,j|)` (see
    /// `rows_hold`). Fails with `NonFinite` when `x_u` or `d` overflowed.
    fn unconstrained_minimiser(
        &mut self,
        problem: &QpProblem<N, M>,
        rows: usize,
        chol: &Cholesky<f64, Const<N>>,
    ) -> Result<SVector<f64, N>, QpStatus> {
        let tol = self.settings.tolerance;
        let mut x_u = problem.b;
        chol.solve_mut(&mut x_u);
        if !all_finite(x_u.as_slice()) {
            return Err(QpStatus::NonFinite);
        }
        self.d.fill(0.0);
        for i in 0..rows {
            let mut ax = 0.0;
            let mut magnitude = problem.c[i].abs();
            for j in 0..N {
                let term = problem.a[(i, j)] * x_u[j];
                ax += term;
                magnitude += term.abs();
            }
            self.d[i] = problem.c[i] - ax;
            self.allowance[i] = tol * (1.0 + problem.c[i].abs()) + FEASIBILITY_ROUNDING * magnitude;
        }
        if !all_finite(self.d.as_slice()) {
            return Err(QpStatus::NonFinite);
        }
        Ok(x_u)
    }

    /// True when `x_u` holds every used row to within its allowance
    /// (slack `d_i >= -allowance_i`).
    fn unconstrained_holds(&self, rows: usize) -> bool {
        (0..rows).all(|i| self.d[i] >= -self.allowance[i])
    }

    /// The fast path: `x_u` is the answer, with zero sweeps and all
    /// multipliers zero (which a later solve with as many rows may warm start
    /// from).
    fn accept_unconstrained(
        &mut self,
        x_u: &SVector<f64, N>,
        rows: usize,
        x: &mut SVector<f64, N>,
    ) -> QpReport {
        x.copy_from(x_u);
        self.beta.fill(0.0);
        self.warm_rows = Some(rows);
        QpReport {
            status: QpStatus::Solved,
            sweeps: 0,
            active_rows: 0,
        }
    }

    /// Dual set-up: `G = L^-1 A'`, `H = W^-1 A' = L'^-1 G` and `P = G'G`
    /// (columns and rows past `rows` zero), then the pivot floor, the row
    /// norms `sqrt(P_ii)` and the scale of the certificate test. `l` is the
    /// Cholesky factor of `W`. Fails when a triangular solve breaks down
    /// (`NotPositiveDefinite`) or a value overflowed (`NonFinite`).
    fn set_up_dual(
        &mut self,
        problem: &QpProblem<N, M>,
        rows: usize,
        l: &SMatrix<f64, N, N>,
    ) -> Result<Dual, QpStatus> {
        for i in 0..M {
            for j in 0..N {
                self.g[(j, i)] = if i < rows { problem.a[(i, j)] } else { 0.0 };
            }
        }
        if !l.solve_lower_triangular_mut(&mut self.g) {
            return Err(QpStatus::NotPositiveDefinite);
        }
        self.h.copy_from(&self.g);
        if !l.tr_solve_lower_triangular_mut(&mut self.h) {
            return Err(QpStatus::NotPositiveDefinite);
        }
        self.g.tr_mul_to(&self.g, &mut self.p);
        if !all_finite(self.g.as_slice())
            || !all_finite(self.h.as_slice())
            || !all_finite(self.p.as_slice())
        {
            return Err(QpStatus::NonFinite);
        }

        let mut max_pivot = 0.0_f64;
        for i in 0..rows {
            max_pivot = max_pivot.max(self.p[(i, i)]);
        }
        let floor = PIVOT_FLOOR * max_pivot;
        let mut max_violation_distance = 0.0_f64;
        self.row_norm.fill(0.0);
        for i in 0..rows {
            let p_ii = self.p[(i, i)];
            self.row_norm[i] = p_ii.sqrt();
            if p_ii > floor && self.d[i] < 0.0 {
                max_violation_distance = max_violation_distance.max(-self.d[i] / self.row_norm[i]);
            }
        }
        Ok(Dual {
            rows,
            floor,
            max_violation_distance,
        })
    }

    /// Starting multipliers: the stored ones (rows from `rows` on zeroed) when
    /// a warm start applies, otherwise zero. The stored warm start is then
    /// used up; only a `Solved` outcome records a new one.
    fn start_multipliers(&mut self, rows: usize) {
        let warm = self.settings.warm_start && self.warm_rows == Some(rows);
        if warm {
            for i in rows..M {
                self.beta[i] = 0.0;
            }
        } else {
            self.beta.fill(0.0);
        }
        self.warm_rows = None;
    }

    /// The Gauss-Seidel sweeps, until the multipliers settle with every row
    /// holding (`Solved`), a certificate proves the problem infeasible
    /// (`Infeasible`), a multiplier overflows (`NonFinite`) or `max_sweeps`
    /// run out (`IterationCap`). Returns that outcome and the sweeps done.
    fn run_sweeps(&mut self, dual: &Dual) -> (QpStatus, u32) {
        let tol = self.settings.tolerance;
        let mut sweeps = 0_u32;
        self.step.fill(0.0);
        self.step_change = 0.0;
        while sweeps < self.settings.max_sweeps {
            sweeps += 1;
            let Some(max_delta) = self.sweep(dual) else {
                return (QpStatus::NonFinite, sweeps);
            };
            if max_delta <= tol && self.rows_hold(dual.rows, dual.floor, false) {
                return (QpStatus::Solved, sweeps);
            }
            // With no usable row violated at x_u there is nothing to certify.
            if dual.max_violation_distance > 0.0 && self.certificate_found(dual, sweeps) {
                return (QpStatus::Infeasible, sweeps);
            }
        }
        (QpStatus::IterationCap, sweeps)
    }

    /// One projected Gauss-Seidel sweep: visits the used rows in order and
    /// sets `beta_i = max(0, -(d_i + sum_{j != i} P_ij beta_j) / P_ii)` from
    /// the values already updated; skipped rows (pivot at or below the floor)
    /// stay at zero. Keeps the multipliers from before in `beta_prev`.
    /// Returns the largest change of a multiplier, or `None` when a
    /// candidate overflowed.
    fn sweep(&mut self, dual: &Dual) -> Option<f64> {
        let rows = dual.rows;
        self.beta_prev.copy_from(&self.beta);
        let mut max_delta = 0.0_f64;
        // Column-major storage: column i of P is p[i * M..i * M + rows].
        let p = self.p.as_slice();
        let beta = &mut self.beta.as_mut_slice()[..rows];
        for i in 0..rows {
            let column = &p[i * M..i * M + rows];
            let p_ii = column[i];
            let usable = p_ii > dual.floor;
            if !usable {
                beta[i] = 0.0;
                continue;
            }
            let s =
                self.d[i] + dot(&column[..i], &beta[..i]) + dot(&column[i + 1..], &beta[i + 1..]);
            let candidate = -s / p_ii;
            if !candidate.is_finite() {
                return None;
            }
            let new = if candidate > 0.0 { candidate } else { 0.0 };
            max_delta = max_delta.max((new - beta[i]).abs());
            beta[i] = new;
        }
        Some(max_delta)
    }

    /// The infeasibility certificate, run after each sweep that did not
    /// converge. It tracks the last change of the multipliers (`step`) and how
    /// fast that change is itself changing; every `CERTIFICATE_INTERVAL`
    /// sweeps it tests `step` as a Farkas certificate and, failing that, its
    /// geometric (Aitken-style) extrapolation, which removes one decaying
    /// transient mode. True when either proves the problem infeasible.
    fn certificate_found(&mut self, dual: &Dual, sweeps: u32) -> bool {
        self.step_prev.copy_from(&self.step);
        self.step.copy_from(&self.beta);
        self.step -= &self.beta_prev;
        self.direction.copy_from(&self.step);
        self.direction -= &self.step_prev;
        let step_change = self.direction.norm();
        let ratio = step_change / self.step_change;
        self.step_change = step_change;
        let due = sweeps % CERTIFICATE_INTERVAL == 0;
        if !due {
            return false;
        }
        if self.farkas_bound_exceeds(&self.step, dual) {
            return true;
        }
        if sweeps >= 3 && ratio > 0.0 && ratio < 1.0 {
            self.direction *= ratio / (1.0 - ratio);
            self.direction += &self.step;
            return self.farkas_bound_exceeds(&self.direction, dual);
        }
        false
    }

    /// Primal recovery after the sweeps: `x = x_u - H beta` for the last
    /// multipliers (`x_u` instead when that is not finite and the solve did
    /// not converge), the active rows, the check that skipped rows hold (a
    /// violated one makes a converged solve `Infeasible`), and the warm start
    /// for the next solve (kept only when `Solved`).
    fn recover_primal(
        &mut self,
        mut status: QpStatus,
        sweeps: u32,
        x_u: &SVector<f64, N>,
        dual: &Dual,
        x: &mut SVector<f64, N>,
    ) -> QpReport {
        self.primal_into(x_u, x);
        if !all_finite(x.as_slice()) {
            if status == QpStatus::Solved {
                return self.fail(QpStatus::NonFinite, sweeps, x);
            }
            x.copy_from(x_u);
        }
        let active_rows = self.active_mask(dual.rows);

        // Skipped rows read `0 <= c_i` (to rounding); no multiplier can fix them.
        if status == QpStatus::Solved && !self.rows_hold(dual.rows, dual.floor, true) {
            status = QpStatus::Infeasible;
        }
        if status == QpStatus::Solved {
            self.warm_rows = Some(dual.rows);
        } else {
            self.reset();
        }
        QpReport {
            status,
            sweeps,
            active_rows,
        }
    }

    /// Primal point of the current multipliers, `x = x_u - H beta`.
    fn primal_into(&self, x_u: &SVector<f64, N>, x: &mut SVector<f64, N>) {
        x.copy_from(x_u);
        x.gemv(-1.0, &self.h, &self.beta, 1.0);
    }

    /// True when every used row holds at the current multipliers, checking
    /// either the rows that take part in the sweeps or the skipped ones.
    ///
    /// The slack is `c_i - a_i x = d_i + (P beta)_i`; row `i` holds when it is
    /// at least `-(tol * (1 + |c_i|) + 1e-12 * m_i)`, where `m_i` sums the
    /// magnitudes of the terms forming the slack (`|c_i|`, `|a_ij x_u,j|`,
    /// `|P_ij beta_j|`), so rounding in a badly scaled problem cannot block
    /// convergence.
    fn rows_hold(&self, rows: usize, floor: f64, skipped: bool) -> bool {
        (0..rows)
            .filter(|&i| (self.p[(i, i)] > floor) != skipped)
            .all(|i| {
                let column = self.p.column(i);
                let mut slack = self.d[i];
                let mut magnitude = 0.0;
                for j in 0..rows {
                    let term = column[j] * self.beta[j];
                    slack += term;
                    magnitude += term.abs();
                }
                slack >= -(self.allowance[i] + FEASIBILITY_ROUNDING * magnitude)
            })
    }

    /// Farkas test on the positive part `y = max(candidate, 0)` of a
    /// certificate candidate: true when every feasible point would lie more
    /// than `INFEASIBILITY_RATIO` times `dual.max_violation_distance` from
    /// `x_u` in the `W`-norm.
    fn farkas_bound_exceeds(&self, candidate: &SVector<f64, M>, dual: &Dual) -> bool {
        let mut dy = 0.0;
        let mut pad = 0.0;
        let mut gy = SVector::<f64, N>::zeros();
        for i in 0..dual.rows {
            let y_i = candidate[i];
            if y_i > 0.0 {
                dy += self.d[i] * y_i;
                pad += self.row_norm[i] * y_i;
                gy.axpy(y_i, &self.g.column(i), 1.0);
            }
        }
        let separating = dy < 0.0;
        if !separating {
            return false;
        }
        let denominator = gy.norm() + ROUNDING_PAD * pad;
        -dy > INFEASIBILITY_RATIO * dual.max_violation_distance * denominator
    }

    /// Bit mask of rows with a positive multiplier (rows below 32 only).
    fn active_mask(&self, rows: usize) -> u32 {
        let mut mask = 0_u32;
        for i in 0..rows.min(32) {
            if self.beta[i] > 0.0 {
                mask |= 1 << i;
            }
        }
        mask
    }

    /// Ends a solve that produced no usable primal point: zero output, cold restart.
    fn fail(&mut self, status: QpStatus, sweeps: u32, x: &mut SVector<f64, N>) -> QpReport {
        x.fill(0.0);
        self.reset();
        QpReport {
            status,
            sweeps,
            active_rows: 0,
        }
    }
}

/// What the dual set-up hands on to the sweeps and to primal recovery.
#[derive(Debug, Clone, Copy)]
struct Dual {
    /// Rows in use.
    rows: usize,
    /// Pivot floor: rows with `P_ii` at or below it are skipped.
    floor: f64,
    /// `W`-norm distance from `x_u` to the farthest single violated
    /// hyperplane among the usable rows (the scale of the certificate test;
    /// 0 when none is violated).
    max_violation_distance: f64,
}

/// Factors `W = L L'`; `None` when `W` is not positive definite or is
/// numerically singular (a pivot `L_jj^2` at or below `SINGULAR_PIVOT` times
/// the largest diagonal entry of `W`).
fn factor_hessian<const N: usize>(w: &SMatrix<f64, N, N>) -> Option<Cholesky<f64, Const<N>>> {
    let chol = Cholesky::new(*w)?;
    let l = chol.l_dirty();
    let mut max_w_diag = 0.0_f64;
    let mut min_pivot = f64::INFINITY;
    for j in 0..N {
        max_w_diag = max_w_diag.max(w[(j, j)]);
        min_pivot = min_pivot.min(l[(j, j)] * l[(j, j)]);
    }
    let well_conditioned = min_pivot > SINGULAR_PIVOT * max_w_diag;
    well_conditioned.then_some(chol)
}

/// True when every entry of `W`, `b` and the used rows of `A` and `c` is finite.
fn used_data_is_finite<const N: usize, const M: usize>(
    problem: &QpProblem<N, M>,
    rows: usize,
) -> bool {
    if !all_finite(problem.w.as_slice()) || !all_finite(problem.b.as_slice()) {
        return false;
    }
    for i in 0..rows {
        if !problem.c[i].is_finite() {
            return false;
        }
        for j in 0..N {
            if !problem.a[(i, j)].is_finite() {
                return false;
            }
        }
    }
    true
}

/// Dot product of two equally long slices.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// True when no value is NaN or infinite.
fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests;
