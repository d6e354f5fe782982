//! The `[law.pointwise_optimal]` table of the SCARA's scenario: Spong's
//! pointwise optimal control (1986), which runs as
//! [`ArmPointwiseOptimal`](crate::arm::ArmPointwiseOptimal) on the SCARA's
//! closed form (two joints, the tip's x-y; the law and its QP are described
//! there).

use crate::settings::{non_negative, SettingsError};
use serde::{Deserialize, Serialize};

/// The `[law.pointwise_optimal]` table: the pointwise optimal law's own
/// key. The keys it shares with the other laws (gains, weights, damping,
/// solver) come from [`LawSettings`](super::LawSettings)
/// ([`LawSettings::choice`](super::LawSettings::choice)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PointwiseOptimalSettings {
    /// Ridge added to the Hessian, relative to its trace, so that the QP stays
    /// strictly convex where J loses rank (dimensionless, >= 0); default 1e-9
    /// (it only guards rank loss).
    pub ridge_relative: f64,
}

impl Default for PointwiseOptimalSettings {
    fn default() -> Self {
        Self {
            ridge_relative: 1e-9,
        }
    }
}

impl PointwiseOptimalSettings {
    /// Checks the law's own key: a ridge >= 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative("ridge_relative", self.ridge_relative).map(|_| ())
    }
}
