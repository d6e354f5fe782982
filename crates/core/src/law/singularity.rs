//! The damping of the inverse Jacobian near a singular configuration, which
//! every law's task linearisation uses.

use crate::settings::{positive, SettingsError};
use serde::{Deserialize, Serialize};

/// Damped least-squares inverse of the Jacobian near singular configurations
/// (Nakamura–Hanafusa style): `J# = J' (J J' + lambda² I)^-1`, with
/// `lambda² = max_damping_m² (1 − (sigma_min / threshold_m)²)` when the smallest
/// singular value `sigma_min` of J falls below `threshold_m`, and 0 otherwise, so
/// the exact inverse is used away from the singularity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SingularityDamping {
    /// Smallest singular value of J below which damping starts (m/rad).
    pub threshold_m: f64,
    /// Damping reached at the singularity itself (m/rad).
    pub max_damping_m: f64,
}

impl Default for SingularityDamping {
    fn default() -> Self {
        Self {
            threshold_m: 0.01,
            max_damping_m: 0.01,
        }
    }
}

impl SingularityDamping {
    /// Checks that both values are finite and positive.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("threshold_m", self.threshold_m)?;
        positive("max_damping_m", self.max_damping_m).map(|_| ())
    }
}
