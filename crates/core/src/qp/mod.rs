//! Small dense convex quadratic programs: general linear rows solved by
//! Hildreth's method (below), and box constraints solved by a projected
//! Newton method ([`ProjectedNewton`], documented in its module).
//!
//! # Problem
//!
//! ```text
//! minimise    1/2 x' W x - b' x
//! subject to  a_i' x <= c_i      for every used row i < rows
//! ```
//!
//! with `W` symmetric positive definite (`N x N`) and at most `M` constraint
//! rows. Only the first `rows` rows of `A` and `c` take part in a solve; the
//! other rows are never read, so they may hold anything (NaN included).
//!
//! # Method
//!
//! The solver works on the Lagrangian dual, following Hildreth's procedure
//! (C. Hildreth, "A quadratic programming procedure", *Naval Research
//! Logistics Quarterly* 4, 1957) and the duality treatment of quadratic
//! programs in D. G. Luenberger, *Optimization by Vector Space Methods*
//! (Wiley, 1969). For multipliers `beta >= 0` the Lagrangian is minimised by
//! `x(beta) = W^-1 (b - A' beta)`, and the multipliers solve
//!
//! ```text
//! minimise 1/2 beta' P beta + beta' d   over beta >= 0,
//! P = A W^-1 A',   d = c - A W^-1 b.
//! ```
//!
//! This bound-constrained problem is solved by projected Gauss-Seidel
//! (cyclic coordinate descent). One sweep visits the rows in order and sets
//! `beta_i = max(0, -(d_i + sum_{j != i} P_ij beta_j) / P_ii)`, using values
//! already updated in the same sweep.
//!
//! `W = L L'` is factored once per solve (Cholesky). `P = G' G` is built from
//! `G = L^-1 A'`, so it is exactly symmetric and positive semidefinite.
//! Because `x` is recovered from the multipliers, stationarity
//! `W x - b + A' beta = 0` holds to rounding at every iterate. The sweeps are
//! what bring feasibility and complementary slackness.
//!
//! # Stopping
//!
//! A solve ends as [`QpStatus::Solved`] once no multiplier moved by more than
//! [`HildrethSettings::tolerance`] during a sweep *and* every used row holds
//! to within `tolerance * (1 + |c_i|)`, plus a rounding allowance of `1e-12`
//! times the magnitudes summed to form the slack. A small step on its own is
//! not enough: with an infeasible or badly scaled problem the multipliers can
//! creep by less than the tolerance per sweep while rows are still violated.
//! When `max_sweeps` runs out first, the outcome is [`QpStatus::IterationCap`].
//!
//! Gauss-Seidel converges linearly, and it can be slow when `W` is
//! ill-conditioned, when the solution is a vertex where nearly parallel rows
//! meet (in the `W^-1` metric), or when more than `N` rows are active there
//! (a degenerate vertex). Expect hundreds to thousands of sweeps in such
//! cases. Warm starting helps considerably.
//!
//! # Special cases
//!
//! * **Unconstrained fast path.** If `x_u = W^-1 b` already passes the row
//!   test above, it is returned with zero sweeps, status `Solved` and all
//!   multipliers zero.
//! * **Degenerate rows.** A row whose pivot `P_ii` is not above `1e-30` times
//!   the largest pivot (an all-zero row of `A`, for instance) is skipped, and
//!   its multiplier stays zero. Such a row reads `0 <= c_i`. If it fails the
//!   row test, the outcome is [`QpStatus::Infeasible`], and the answer for the
//!   other rows is still returned.
//! * **Infeasibility.** When the primal problem is infeasible the dual is
//!   unbounded and the multipliers drift off to infinity, in the end along a
//!   fixed direction. Every 4 sweeps the solver tests two candidates `y >= 0`
//!   as Farkas certificates: the positive part of the last change of the
//!   multipliers, and an Aitken-style geometric extrapolation of it that
//!   removes one decaying transient. For any `y >= 0` and any feasible `x`,
//!   `(A'y)'(x - x_u) <= d'y`. So if `d'y < 0`, every feasible point lies at
//!   least `|d'y| / ||G y||` from `x_u` in the `W`-norm. The problem is
//!   declared [`QpStatus::Infeasible`] when that bound is more than `1e6`
//!   times the distance from `x_u` to the farthest single violated
//!   hyperplane. The test is conservative: it fires only when there is no
//!   feasible point within that radius. It does not depend on how `W`, the
//!   rows or `x` are scaled. To keep rounding from faking a null direction,
//!   `||G y||` is padded by `1e-14 * sum_i ||g_i|| y_i`. An infeasible problem
//!   whose iterates have not settled into a direction within `max_sweeps`
//!   ends as [`QpStatus::IterationCap`].
//!
//! # Failures
//!
//! Every outcome is a [`QpStatus`]. The output `x` is always finite:
//!
//! * `NonFinite` / `NotPositiveDefinite`: the zero vector.
//! * `IterationCap` / `Infeasible`: `W^-1 (b - A' beta)` for the last
//!   iterate, or the unconstrained minimiser if that is not finite. It may
//!   violate rows, so the caller is expected to clip it.
//!
//! Any outcome other than `Solved` clears the stored multipliers, so the next
//! solve starts cold.
//!
//! # Real-time properties
//!
//! Everything is fixed-size: `nalgebra` stack matrices, plus the scratch
//! space kept inside [`Hildreth`]. [`Hildreth::solve`] performs no heap
//! allocation. Its running time is bounded by `O(N^2 M + N M^2)` set-up plus
//! at most `max_sweeps` sweeps of `O(rows^2)` work each.

mod box_qp;
mod hildreth;

pub use box_qp::{BoxQp, BoxQpReport, BoxQpSettings, BoxQpStatus, ProjectedNewton};

pub use hildreth::{Hildreth, HildrethSettings, QpProblem, QpReport, QpSettingsError, QpStatus};
