//! The `[law.mpc]` table of the SCARA's scenario: the model-predictive
//! law, which runs as [`ArmMpc`](crate::arm::ArmMpc) on the SCARA's closed
//! form (two joints, the tip's x-y; its plan, prediction, cost and
//! iteration are described there).

use crate::control::ArmMpcWeights;
use crate::qp::BoxQpSettings;
use crate::settings::{non_negative, SettingsError};
use serde::{Deserialize, Serialize};

/// Settings of the model-predictive law (`[law.mpc]`). The control period
/// and the singularity damping come from the scenario
/// ([`LawSettings::choice`](super::LawSettings::choice)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcSettings {
    /// Weight of the tip velocity error against the position error (s, >= 0):
    /// the cost counts `|e|² + velocity_weight_s² |ė|²`; default 0.01 s.
    pub velocity_weight_s: f64,
    /// Weight of the integral of the squared torque rate, torques in units of
    /// their bound (m²·s², >= 0); default 1e-13 (the arm law's default
    /// torque-rate weight, 1e-4 s, at 1 kHz).
    pub rate_weight_m2_s2: f64,
    /// The box-QP solver (`[law.mpc.qp]`).
    pub qp: BoxQpSettings,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self {
            velocity_weight_s: 0.01,
            rate_weight_m2_s2: 1e-13,
            qp: BoxQpSettings::default(),
        }
    }
}

impl MpcSettings {
    /// Checks the weights (finite, >= 0) and the solver settings.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative("velocity_weight_s", self.velocity_weight_s)?;
        non_negative("rate_weight_m2_s2", self.rate_weight_m2_s2)?;
        self.qp.validate().map_err(|e| e.within("qp"))
    }

    /// The arm law's weights of these settings for a loop of period
    /// `control_period_s` (s): the same velocity weight, and the
    /// torque-rate weight in the arm law's units (its cost counts the tip
    /// error in mm² per control period where this table's counts m² per
    /// second, so the weight scales by 1e6 / T).
    pub(crate) fn arm_weights(&self, control_period_s: f64) -> ArmMpcWeights {
        ArmMpcWeights {
            velocity_weight_s: self.velocity_weight_s,
            torque_rate_weight_s: self.rate_weight_m2_s2 * 1e6 / control_period_s,
            qp: self.qp,
            ..ArmMpcWeights::default()
        }
    }
}
