//! Small dense convex quadratic programs solved by Hildreth's method.
//!
//! # Problem
//!
//! ```text
//! minimise    1/2 x' W x - b' x
//! subject to  a_i' x <= c_i      for every used row i (i < rows)
//! ```
//!
//! with `W` symmetric positive definite (`N x N`) and at most `M` constraint
//! rows. Only the first `rows` rows of `A` and `c` take part in a solve; the
//! remaining rows are never read, so they may hold anything (including NaN).
//!
//! # Method
//!
//! The solver works on the Lagrangian dual, as in Hildreth's procedure
//! (C. Hildreth, "A quadratic programming procedure", *Naval Research
//! Logistics Quarterly* 4, 1957) and its presentation through duality in
//! D. G. Luenberger, *Optimization by Vector Space Methods* (Wiley, 1969).
//! For multipliers `beta >= 0` the primal minimiser of the Lagrangian is
//! `x(beta) = W^-1 (b - A' beta)`, and the multipliers solve
//!
//! ```text
//! minimise 1/2 beta' P beta + beta' d   over beta >= 0,
//! P = A W^-1 A',   d = c - A W^-1 b.
//! ```
//!
//! That bound-constrained problem is solved by projected Gauss-Seidel
//! (cyclic coordinate descent): each sweep visits the rows in order and sets
//! `beta_i = max(0, -(d_i + sum_{j != i} P_ij beta_j) / P_ii)`, using the
//! values already updated in the same sweep. A solve stops as
//! [`QpStatus::Solved`] once no multiplier moved by more than
//! [`HildrethSettings::tolerance`] during a sweep. Because `x` is recovered
//! from the multipliers, stationarity `W x - b + A' beta = 0` holds to
//! rounding at every iterate; feasibility and complementary slackness are what
//! the sweeps drive to convergence.
//!
//! Numerically, `W = L L'` is factored once per solve (Cholesky), and
//! `P = G' G` is formed from `G = L^-1 A'`, so it is exactly symmetric and
//! positive semidefinite.
//!
//! # Special cases
//!
//! * **Unconstrained fast path.** If `x_u = W^-1 b` already satisfies every
//!   used row within `tolerance * (1 + |c_i|)`, it is returned with zero
//!   sweeps, status `Solved` and all multipliers zero.
//! * **Degenerate rows.** A row whose pivot `P_ii` is not above `1e-30` times
//!   the largest pivot (for instance an all-zero row of `A`) is skipped and its
//!   multiplier stays zero. Such a row reads `0 <= c_i`; if it is violated by
//!   more than the tolerance, the outcome is [`QpStatus::Infeasible`] (the
//!   other rows are still solved and their answer returned).
//! * **Infeasibility.** An infeasible primal makes the dual unbounded and the
//!   multipliers drift off to infinity, typically along a fixed direction.
//!   After each sweep the solver tests the positive part `y` of the last
//!   change of the multipliers as a Farkas certificate. For any `y >= 0` and
//!   any feasible `x`, `(A'y)'(x - x_u) <= d'y`, hence if `d'y < 0`
//!   every feasible point lies at least `|d'y| / ||G y||` away from `x_u` in
//!   the `W`-norm. When that bound exceeds `1e8` times the distance from `x_u`
//!   to the farthest single violated constraint hyperplane, the problem is
//!   declared [`QpStatus::Infeasible`]. The test is therefore conservative:
//!   it can only fire when no feasible point exists within that (huge) radius.
//!   `||G y||` is padded by `1e-14 * sum_i ||g_i|| y_i` so that rounding error
//!   cannot fake a null direction. Divergence the test does not catch ends as
//!   [`QpStatus::IterationCap`].
//!
//! # Failures
//!
//! Every outcome is a [`QpStatus`]. On `NonFinite` / `NotPositiveDefinite`
//! the output is the zero vector. On `IterationCap` / `Infeasible` it is
//! `W^-1 (b - A' beta)` for the last iterate when finite, else the
//! unconstrained minimiser; the caller is expected to clip it. The output is
//! always finite. Any outcome other than `Solved` clears the stored
//! multipliers, so the next solve starts cold.
//!
//! # Real-time properties
//!
//! Everything is fixed-size (`nalgebra` stack matrices and the scratch space
//! held in [`Hildreth`]); [`Hildreth::solve`] performs no heap allocation and
//! its running time is bounded by `max_sweeps` sweeps of `O(rows^2)` work
//! plus `O(N^2 M + N M^2)` set-up.

mod hildreth;

pub use hildreth::{Hildreth, HildrethSettings, QpProblem, QpReport, QpSettingsError, QpStatus};
