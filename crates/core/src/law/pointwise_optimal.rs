//! The `[law.pointwise_optimal]` table of the SCARA's scenario: Spong's
//! pointwise optimal control (1986), which runs as
//! [`ArmPointwiseOptimal`](crate::arm::ArmPointwiseOptimal) on the SCARA's
//! closed form (two joints, the tip's x-y; the law and its QP are described
//! there).

use crate::law::SingularityDamping;
use crate::qp::HildrethSettings;
use crate::settings::{non_negative, SettingsError};
use serde::{Deserialize, Serialize};

/// Settings of the pointwise optimal law. As the `[law.pointwise_optimal]`
/// table it holds the law's own key; the fields shared with the other laws
/// (gains, weights, damping, solver) are filled in by
/// [`LawSettings::build`](super::LawSettings::build).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PointwiseOptimalSettings {
    /// Velocity gains of the reference per axis (1/s).
    #[serde(skip)]
    pub kv: [f64; 2],
    /// Position gains of the reference per axis (1/s²).
    #[serde(skip)]
    pub kp: [f64; 2],
    /// Diagonal of the objective weight Q (dimensionless, > 0).
    #[serde(skip)]
    pub q_weights: [f64; 2],
    /// Ridge added to the Hessian, relative to its trace, so that the QP stays
    /// strictly convex where J loses rank (dimensionless, >= 0); default 1e-9
    /// (it only guards rank loss).
    pub ridge_relative: f64,
    /// Inverse-Jacobian damping near singularities.
    #[serde(skip)]
    pub damping: SingularityDamping,
    /// Hildreth solver settings.
    #[serde(skip)]
    pub qp: HildrethSettings,
}

impl Default for PointwiseOptimalSettings {
    fn default() -> Self {
        Self {
            kv: [12.0, 12.0],
            kp: [36.0, 36.0],
            q_weights: [1.0, 1.0],
            ridge_relative: 1e-9,
            damping: SingularityDamping::default(),
            qp: HildrethSettings::default(),
        }
    }
}

impl PointwiseOptimalSettings {
    /// Checks the law's own key: a ridge >= 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative("ridge_relative", self.ridge_relative).map(|_| ())
    }
}
