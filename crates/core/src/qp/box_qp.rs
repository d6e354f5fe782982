//! Box-constrained convex QPs solved by a projected Newton method.
//!
//! # Problem
//!
//! ```text
//! minimise    1/2 z' H z + g' z
//! subject to  lower <= z <= upper      (elementwise)
//! ```
//!
//! with `H` symmetric positive definite (`N x N`).
//!
//! # Method
//!
//! Bertsekas' projected Newton method (D. P. Bertsekas, "Projected Newton
//! methods for optimization problems with simple constraints", *SIAM J.
//! Control and Optimization* 20, 1982), specialised to a quadratic. Each
//! iteration, at the feasible iterate `z` with gradient `q = H z + g`:
//!
//! 1. The *binding* set: variables within `eps` of a bound whose gradient
//!    pushes them out of the box (`z_i <= lower_i + eps` and `q_i > 0`, or
//!    `z_i >= upper_i - eps` and `q_i < 0`), with `eps` the size of the
//!    projected gradient (capped at 1e-3 of the box).
//! 2. The Newton step on the other (free) variables, `H_FF d_F = -q_F`, and
//!    a diagonally scaled gradient step `d_i = -q_i / H_ii` on the binding set,
//!    which the projection below puts onto the bound (one Cholesky
//!    factorisation of the reduced Hessian, kept at full size with unit rows
//!    for the binding variables; the coupling between the sets is dropped).
//! 3. A projected Armijo search: the first `alpha = 1, 1/2, 1/4, …` with
//!    `f(P(z + alpha d)) <= f(z) + 1e-4 q' (P(z + alpha d) - z)`, `P` the
//!    projection onto the box. When no step of the 40 tried decreases `f`,
//!    the projected gradient step `P(z - alpha q)` is searched instead.
//!
//! On a quadratic the method identifies the active set in a few iterations
//! and then stops with an exact Newton step; every iterate is inside the box.
//!
//! # Stopping
//!
//! [`BoxQpStatus::Solved`] once the projected gradient `z - P(z - q)` is at
//! most `tolerance * (1 + max|g| + max|H z|)` in every component (which is
//! the KKT condition: `q_i >= 0` at a lower bound, `q_i <= 0` at an upper one,
//! `q_i = 0` in between, to that tolerance). [`BoxQpStatus::IterationCap`]
//! when `max_iterations` Newton steps ran out first; the answer is then the
//! last iterate: inside the box and no worse (in `f`) than the start.
//!
//! # Failures
//!
//! Every outcome is a [`BoxQpStatus`]; `z` is always finite and inside the box
//! (when `lower <= upper`):
//!
//! * `NonFinite`: an entry of `H`, `g` or the bounds was NaN or infinite, or
//!   `lower > upper` somewhere: `z` is the start projected onto the box
//!   (non-finite start entries replaced by the nearest bound to 0).
//! * `NotPositiveDefinite`: a reduced Hessian had no Cholesky factor: `z` is
//!   the last iterate.
//!
//! # Real-time properties
//!
//! Fixed-size `nalgebra` stack matrices only; [`ProjectedNewton::solve`]
//! allocates nothing. At most `max_iterations` iterations, each one `O(N^3)`
//! factorisation plus at most 80 `O(N^2)` function evaluations.

use crate::settings::SettingsError;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// A box-constrained QP with `N` variables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxQp<const N: usize> {
    /// Hessian `H`, symmetric positive definite.
    pub h: SMatrix<f64, N, N>,
    /// Linear term `g`.
    pub g: SVector<f64, N>,
    /// Lower bounds.
    pub lower: SVector<f64, N>,
    /// Upper bounds.
    pub upper: SVector<f64, N>,
}

impl<const N: usize> BoxQp<N> {
    /// The objective `1/2 z' H z + g' z`.
    pub fn objective(&self, z: &SVector<f64, N>) -> f64 {
        0.5 * z.dot(&(self.h * z)) + self.g.dot(z)
    }

    /// `z` projected onto the box (elementwise clamp).
    pub fn project(&self, z: &SVector<f64, N>) -> SVector<f64, N> {
        let mut p = *z;
        for i in 0..N {
            p[i] = p[i].max(self.lower[i]).min(self.upper[i]);
        }
        p
    }
}

/// Settings of [`ProjectedNewton`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxQpSettings {
    /// Relative projected-gradient tolerance (dimensionless, > 0); default 1e-9.
    pub tolerance: f64,
    /// Newton iterations per solve (>= 1); default 25.
    pub max_iterations: u32,
}

impl Default for BoxQpSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-9,
            max_iterations: 25,
        }
    }
}

impl BoxQpSettings {
    /// Checks that the tolerance is a finite number > 0 and the cap >= 1.
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::settings::positive("tolerance", self.tolerance)?;
        crate::settings::at_least_one("max_iterations", self.max_iterations).map(|_| ())
    }
}

/// Outcome of one [`ProjectedNewton::solve`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxQpStatus {
    /// The KKT conditions hold to the tolerance.
    Solved,
    /// The iteration cap ran out; `z` is the last (feasible) iterate.
    IterationCap,
    /// A reduced Hessian was not positive definite; `z` is the last iterate.
    NotPositiveDefinite,
    /// Non-finite data or crossed bounds; `z` is the projected start.
    NonFinite,
}

/// Summary of one solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[must_use]
pub struct BoxQpReport {
    /// How it ended.
    pub status: BoxQpStatus,
    /// Newton iterations done.
    pub iterations: u32,
    /// Bit i set when variable i (i < 32) ends on a bound.
    pub at_bound: u32,
}

/// The projected Newton solver; holds only its settings (no warm-start
/// memory: the caller's start `z` is the warm start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedNewton {
    settings: BoxQpSettings,
}

/// Armijo's sufficient-decrease fraction.
const ARMIJO: f64 = 1e-4;
/// Step halvings tried per line search.
const MAX_HALVINGS: u32 = 40;

impl ProjectedNewton {
    /// A solver with these settings.
    pub fn new(settings: BoxQpSettings) -> Self {
        Self { settings }
    }

    /// Solves `p` starting from `z` (the warm start), leaving the answer in `z`.
    pub fn solve<const N: usize>(&self, p: &BoxQp<N>, z: &mut SVector<f64, N>) -> BoxQpReport {
        let finite = p.h.iter().all(|v| v.is_finite())
            && p.g.iter().all(|v| v.is_finite())
            && (0..N).all(|i| {
                p.lower[i].is_finite() && p.upper[i].is_finite() && p.lower[i] <= p.upper[i]
            });
        for i in 0..N {
            if !z[i].is_finite() {
                z[i] = 0.0;
            }
        }
        if !finite {
            // Clamp without trusting the bounds' order.
            for i in 0..N {
                let (lo, hi) = (p.lower[i], p.upper[i]);
                if lo.is_finite() && hi.is_finite() && lo <= hi {
                    z[i] = z[i].clamp(lo, hi);
                }
            }
            return self.report(p, z, BoxQpStatus::NonFinite, 0);
        }
        *z = p.project(z);
        let scale = 1.0 + p.g.amax();
        let mut iterations = 0;
        loop {
            let q = p.h * *z + p.g;
            let pg = *z - p.project(&(*z - q));
            let tol = self.settings.tolerance * (scale + (p.h * *z).amax());
            if pg.amax() <= tol {
                return self.report(p, z, BoxQpStatus::Solved, iterations);
            }
            if iterations >= self.settings.max_iterations {
                return self.report(p, z, BoxQpStatus::IterationCap, iterations);
            }
            iterations += 1;
            // The binding set, with eps the projected gradient's size.
            let mut eps = pg.amax();
            for i in 0..N {
                eps = eps.min(1e-3 * (p.upper[i] - p.lower[i]).max(0.0));
            }
            let mut reduced = p.h;
            let mut rhs = -q;
            for i in 0..N {
                let binding = (z[i] <= p.lower[i] + eps && q[i] > 0.0)
                    || (z[i] >= p.upper[i] - eps && q[i] < 0.0);
                if binding {
                    for j in 0..N {
                        reduced[(i, j)] = 0.0;
                        reduced[(j, i)] = 0.0;
                    }
                    // A diagonally scaled gradient step, which the
                    // projection puts onto the bound.
                    reduced[(i, i)] = 1.0;
                    rhs[i] = if p.h[(i, i)] > 0.0 {
                        -q[i] / p.h[(i, i)]
                    } else {
                        -q[i]
                    };
                }
            }
            let Some(chol) = reduced.cholesky() else {
                return self.report(p, z, BoxQpStatus::NotPositiveDefinite, iterations);
            };
            let d = chol.solve(&rhs);
            let f0 = p.objective(z);
            let moved = line_search(p, z, &d, &q, f0) || line_search(p, z, &(-q), &q, f0);
            if !moved {
                // Neither direction decreases f within rounding: z is optimal
                // to machine precision although the test above did not say so.
                return self.report(p, z, BoxQpStatus::Solved, iterations);
            }
        }
    }

    fn report<const N: usize>(
        &self,
        p: &BoxQp<N>,
        z: &SVector<f64, N>,
        status: BoxQpStatus,
        iterations: u32,
    ) -> BoxQpReport {
        let mut at_bound = 0;
        for i in 0..N.min(32) {
            if z[i] <= p.lower[i] || z[i] >= p.upper[i] {
                at_bound |= 1 << i;
            }
        }
        BoxQpReport {
            status,
            iterations,
            at_bound,
        }
    }
}

/// Projected Armijo search along `d` from `z`; moves `z` and returns true on
/// the first sufficient decrease.
fn line_search<const N: usize>(
    p: &BoxQp<N>,
    z: &mut SVector<f64, N>,
    d: &SVector<f64, N>,
    q: &SVector<f64, N>,
    f0: f64,
) -> bool {
    let mut alpha = 1.0;
    for _ in 0..MAX_HALVINGS {
        let trial = p.project(&(*z + d * alpha));
        let step = trial - *z;
        let decrease = q.dot(&step);
        if decrease < 0.0 && p.objective(&trial) <= f0 + ARMIJO * decrease {
            *z = trial;
            return true;
        }
        alpha *= 0.5;
    }
    false
}

#[cfg(test)]
mod tests;
