//! The smooth per-sample costs the solver minimises, as functions of the tip
//! error e (mm) of one sample, with their gradient and (convex) Hessian in e.

use nalgebra::{SMatrix, SVector};

/// A smooth per-sample cost of the tip error; the objective is its mean over
/// the samples k = 0..=N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SampleCost {
    /// sqrt(|e|² + ε²) with e in mm and ε = `smoothing_mm`: the path error
    /// (mm), smoothed near zero; at most ε above it.
    SmoothedError {
        /// ε (mm), > 0.
        smoothing_mm: f64,
    },
    /// (|e|² / s²)^p with s = `scale_mm` and p = `power`: its mean to the
    /// power 1/(2p), times s, is the 2p-norm mean of the path error, which
    /// tends to the max error as p grows.
    PowerError {
        /// p, >= 1.
        power: u32,
        /// s (mm), > 0: a figure near the max error keeps the values near 1.
        scale_mm: f64,
    },
}

impl SampleCost {
    /// The cost of the error `e_mm` (mm; the tip's x-y, or x-y-z), its
    /// gradient (per mm) and a positive semi-definite Hessian (per mm²;
    /// exact, since both costs are convex in e).
    pub fn evaluate<const D: usize>(
        &self,
        e_mm: &SVector<f64, D>,
    ) -> (f64, SVector<f64, D>, SMatrix<f64, D, D>) {
        match *self {
            Self::SmoothedError { smoothing_mm } => {
                let v = (e_mm.norm_squared() + smoothing_mm * smoothing_mm).sqrt();
                let grad = e_mm / v;
                let hess = (SMatrix::<f64, D, D>::identity() - grad * grad.transpose()) / v;
                (v, grad, hess)
            }
            Self::PowerError { power, scale_mm } => {
                let p = power as i32;
                let u = e_mm.norm_squared() / (scale_mm * scale_mm);
                let value = u.powi(p);
                // phi(u) = u^p; d/de = phi'(u) 2 e / s²;
                // d²/de² = phi'(u) 2 I / s² + phi''(u) 4 e e' / s⁴.
                let s2 = scale_mm * scale_mm;
                let d1 = f64::from(power) * u.powi(p - 1);
                let d2 = if power >= 2 {
                    f64::from(power) * f64::from(power - 1) * u.powi(p - 2)
                } else {
                    0.0
                };
                let grad = e_mm * (2.0 * d1 / s2);
                let hess = SMatrix::<f64, D, D>::identity() * (2.0 * d1 / s2)
                    + e_mm * e_mm.transpose() * (4.0 * d2 / (s2 * s2));
                (value, grad, hess)
            }
        }
    }

    /// The figure (mm) that the mean `mean_cost` of this cost over the
    /// samples stands for: the smoothed mean error, or the 2p-norm mean.
    pub fn figure_mm(&self, mean_cost: f64) -> f64 {
        match *self {
            Self::SmoothedError { .. } => mean_cost,
            Self::PowerError { power, scale_mm } => {
                scale_mm * mean_cost.powf(1.0 / (2.0 * f64::from(power)))
            }
        }
    }
}
