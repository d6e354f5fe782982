//! The least-squares core both estimators share: regularised recursive
//! least squares over `P` parameters in information form (the information
//! matrix R and the information vector R θ), forgetting toward a prior.

use nalgebra::{SMatrix, SVector};

/// Recursive least squares in information form: the prior θ₀ with its
/// information R₀, equations φ θ = y added one at a time, old equations
/// fading toward the prior (so the estimate never forgets the prior
/// itself). Allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct InformationRls<const P: usize> {
    prior: SVector<f64, P>,
    prior_information: SMatrix<f64, P, P>,
    information: SMatrix<f64, P, P>,
    information_vector: SVector<f64, P>,
    updates: u64,
}

impl<const P: usize> InformationRls<P> {
    /// Starts at `prior` with information `prior_information` (the inverse
    /// of the prior's covariance).
    pub(crate) fn new(prior: SVector<f64, P>, prior_information: SMatrix<f64, P, P>) -> Self {
        Self {
            prior,
            prior_information,
            information: prior_information,
            information_vector: prior_information * prior,
            updates: 0,
        }
    }

    /// Fades every equation so far by `keep` (in [0, 1]; e.g. e^(−dt/τ)),
    /// moving that weight back to the prior.
    pub(crate) fn forget(&mut self, keep: f64) {
        self.information = self.information * keep + self.prior_information * (1.0 - keep);
        self.information_vector =
            self.information_vector * keep + self.prior_information * self.prior * (1.0 - keep);
    }

    /// Adds the equation `row θ = rhs` divided by its standard deviation
    /// `scale`; skipped (false) unless `scale` is finite and > 0 and the
    /// scaled equation finite.
    pub(crate) fn add(&mut self, row: &SMatrix<f64, 1, P>, rhs: f64, scale: f64) -> bool {
        let phi = row / scale;
        let y = rhs / scale;
        let usable =
            scale.is_finite() && scale > 0.0 && phi.iter().all(|v| v.is_finite()) && y.is_finite();
        if usable {
            self.information += phi.transpose() * phi;
            self.information_vector += phi.transpose() * y;
            self.updates += 1;
        }
        usable
    }

    /// The least-squares θ; when the information is not positive definite
    /// or the solution not finite, the estimator restarts from the prior
    /// and returns it.
    pub(crate) fn solve(&mut self) -> SVector<f64, P> {
        let solved = self
            .information
            .cholesky()
            .map(|c| c.solve(&self.information_vector))
            .filter(|theta| theta.iter().all(|v| v.is_finite()));
        match solved {
            Some(theta) => theta,
            None => {
                self.information = self.prior_information;
                self.information_vector = self.prior_information * self.prior;
                self.prior
            }
        }
    }

    /// The information matrix R (the inverse covariance of the estimate).
    pub(crate) fn information(&self) -> &SMatrix<f64, P, P> {
        &self.information
    }

    /// How many equations have been added.
    pub(crate) fn updates(&self) -> u64 {
        self.updates
    }
}
