//! The `[law]` table of a scenario: which law runs and the settings of all
//! four, each checking itself, and the one place that turns them into the
//! controller's choice of law.

use super::{
    check_weights, LawKind, MpcSettings, PdOptimalSettings, PointwiseOptimalSettings,
    SingularityDamping,
};
use crate::arm::ArmPointwiseOptimalSettings;
use crate::control::{ArmLawChoice, ArmLawKind, ArmMpcChoice, MAX_TASK_DIMENSION};
use crate::qp::HildrethSettings;
use crate::settings::{non_negative_each, SettingsError};
use serde::{Deserialize, Serialize};

/// The control law and its settings. The fixed gains, the objective weights,
/// the solver and the singularity damping are shared by the laws that use
/// them; `pd_optimal` and `pointwise_optimal` hold what is each law's own.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LawSettings {
    /// Which law runs.
    pub kind: LawKind,
    /// Fixed velocity gains per axis for RMAC and pointwise optimal (1/s, >= 0).
    #[serde(deserialize_with = "crate::settings::exact::array")]
    pub kv: [f64; 2],
    /// Fixed position gains per axis for RMAC and pointwise optimal (1/s², >= 0).
    #[serde(deserialize_with = "crate::settings::exact::array")]
    pub kp: [f64; 2],
    /// Diagonal of the objective weight Q of both QP laws (dimensionless, > 0).
    #[serde(deserialize_with = "crate::settings::exact::array")]
    pub q_weights: [f64; 2],
    /// PD-optimal's own settings (`[law.pd_optimal]`).
    pub pd_optimal: PdOptimalSettings,
    /// Pointwise optimal's own settings (`[law.pointwise_optimal]`).
    pub pointwise_optimal: PointwiseOptimalSettings,
    /// The model-predictive law's settings (`[law.mpc]`).
    pub mpc: MpcSettings,
    /// Hildreth solver settings of both QP laws (`[law.qp]`).
    pub qp: HildrethSettings,
    /// Inverse-Jacobian damping near singularities (`[law.singularity]`).
    pub singularity: SingularityDamping,
}

impl Default for LawSettings {
    fn default() -> Self {
        Self {
            kind: LawKind::PdOptimal,
            kv: [12.0, 12.0],
            kp: [36.0, 36.0],
            q_weights: [1.0, 1.0],
            pd_optimal: PdOptimalSettings::default(),
            pointwise_optimal: PointwiseOptimalSettings::default(),
            mpc: MpcSettings::default(),
            qp: HildrethSettings::default(),
            singularity: SingularityDamping::default(),
        }
    }
}

impl LawSettings {
    /// Checks every field of every law; the error names the field within this
    /// table (`q_weights`, `pd_optimal.horizon_s`, `qp.max_sweeps`, …).
    pub fn validate(&self) -> Result<(), SettingsError> {
        if !check_weights(&self.q_weights) {
            return Err(SettingsError::new(
                "q_weights",
                "each weight must be a finite number > 0",
            ));
        }
        non_negative_each("kv", &self.kv)?;
        non_negative_each("kp", &self.kp)?;
        self.pd_optimal
            .validate()
            .map_err(|e| e.within("pd_optimal"))?;
        self.pointwise_optimal
            .validate()
            .map_err(|e| e.within("pointwise_optimal"))?;
        self.mpc.validate().map_err(|e| e.within("mpc"))?;
        self.qp
            .validate()
            .map_err(|e| SettingsError::from(e).within("qp"))?;
        self.singularity
            .validate()
            .map_err(|e| e.within("singularity"))
    }

    /// The same law and settings as the one controller core takes them
    /// (the SCARA's controller is [`ArmController<2, Scara>`](crate::control::ArmController)),
    /// for a loop of period `control_period_s` (s): the shared gains,
    /// weights, solver and damping with each law's own table. The MPC
    /// weighs the task's axes by `q_weights`, as every arm's does.
    pub fn choice(&self, control_period_s: f64) -> ArmLawChoice {
        let axes = |v: [f64; 2], rest: f64| {
            let mut a = [rest; MAX_TASK_DIMENSION];
            a[..2].copy_from_slice(&v);
            a
        };
        let pd = &self.pd_optimal;
        let mpc = self.mpc.arm_weights(control_period_s);
        ArmLawChoice {
            kind: match self.kind {
                LawKind::Rmac => ArmLawKind::Rmac,
                LawKind::PointwiseOptimal => ArmLawKind::PointwiseOptimal,
                LawKind::PdOptimal => ArmLawKind::PdOptimal,
                LawKind::Mpc => ArmLawKind::Mpc,
            },
            kv_per_s: axes(self.kv, 0.0),
            kp_per_s2: axes(self.kp, 0.0),
            q_weights: axes(self.q_weights, 1.0),
            damping: self.singularity,
            pd_target: pd.target,
            pd_horizon_s: pd.horizon_s,
            pd_max_horizon_s: pd.max_horizon_s,
            pd_target_overdrive: pd.target_overdrive,
            pd_horizon_release_s: pd.horizon_release_s,
            pd_joint_velocity_limit_rad_s: pd.joint_velocity_limit_rad_s.map(|v| axes(v, 0.0)),
            pd_torque_rate_limit_nm_s: pd.torque_rate_limit_nm_s.map(|v| axes(v, 0.0)),
            control_period_s,
            pd_ridge_relative: pd.ridge_relative,
            pointwise_ridge_relative: self.pointwise_optimal.ridge_relative,
            null_space_weight: ArmPointwiseOptimalSettings::<2>::uniform(0.0, 0.0)
                .null_space_weight,
            qp: self.qp,
            mpc: ArmMpcChoice {
                weights: mpc,
                control_period_s,
                // The SCARA's laws keep no joint rate limit.
                rate_limit_rad_s: [f64::INFINITY; MAX_TASK_DIMENSION],
            },
        }
    }
}
