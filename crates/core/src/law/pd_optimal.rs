//! The `[law.pd_optimal]` table of the SCARA's scenario: the keys of the
//! paper's pointwise PD-optimal control (Hyun, Suh, Suh, Lim, Kim 1988),
//! which runs as [`ArmPdOptimal`](crate::arm::ArmPdOptimal) on the SCARA's closed form (two joints,
//! the tip's x-y; the law and its QP are described there).

use crate::arm::{check_horizons, PdTarget};
use crate::settings::{non_negative, positive_each, SettingsError};
use serde::{Deserialize, Serialize};

/// The `[law.pd_optimal]` table: the PD-optimal law's own keys. The keys it
/// shares with the other laws (weights, damping, solver) and the control
/// period come from [`LawSettings`](super::LawSettings) and the scenario's
/// timing ([`LawSettings::choice`](super::LawSettings::choice)). The law
/// itself is [`ArmPdOptimal`](crate::arm::ArmPdOptimal).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PdOptimalSettings {
    /// Which target acceleration: `horizon` (default) or `literal`.
    pub target: PdTarget,
    /// Horizon h of the target and of the gain scaling (s); default 5 ms.
    /// The shortest horizon of the `feasible-horizon` target.
    pub horizon_s: f64,
    /// Longest horizon of the `feasible-horizon` target (s, >= `horizon_s`);
    /// default 0.2 s. Not used by the other targets.
    pub max_horizon_s: f64,
    /// `feasible-horizon`: how far beyond the bound the target torque may
    /// reach (dimensionless factor on the bound, >= 1; default 1.25), the
    /// QP's bound rows cutting the rest.
    pub target_overdrive: f64,
    /// `feasible-horizon`: time constant at which the horizon may shorten
    /// again (s, > 0; default 0.05 s): each period it may drop by at most
    /// the factor `1 − T / horizon_release_s`, while it may grow at once.
    pub horizon_release_s: f64,
    /// Ridge relative to the trace of the scaled Hessian (dimensionless); default 1e-4.
    pub ridge_relative: f64,
    /// Optional joint speed limit one period ahead (rad/s per joint).
    #[serde(deserialize_with = "crate::settings::exact::option_array")]
    pub joint_velocity_limit_rad_s: Option<[f64; 2]>,
    /// Optional torque rate limit (N·m/s per joint).
    #[serde(deserialize_with = "crate::settings::exact::option_array")]
    pub torque_rate_limit_nm_s: Option<[f64; 2]>,
}

impl Default for PdOptimalSettings {
    fn default() -> Self {
        Self {
            target: PdTarget::Horizon,
            horizon_s: 0.005,
            max_horizon_s: 0.2,
            target_overdrive: 1.25,
            horizon_release_s: 0.05,
            ridge_relative: 1e-4,
            joint_velocity_limit_rad_s: None,
            torque_rate_limit_nm_s: None,
        }
    }
}

impl PdOptimalSettings {
    /// Checks the law's own keys: a horizon > 0, a ridge >= 0, and optional
    /// velocity and rate limits > 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_horizons(
            self.horizon_s,
            self.max_horizon_s,
            self.horizon_release_s,
            self.target_overdrive,
        )?;
        non_negative("ridge_relative", self.ridge_relative)?;
        if let Some(v) = &self.joint_velocity_limit_rad_s {
            positive_each("joint_velocity_limit_rad_s", v)?;
        }
        if let Some(v) = &self.torque_rate_limit_nm_s {
            positive_each("torque_rate_limit_nm_s", v)?;
        }
        Ok(())
    }
}
