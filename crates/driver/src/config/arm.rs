//! Arm scenarios: a TOML file for any serial arm described by a URDF (the
//! SCARA scenario format stays as it is). A file is an arm scenario when its
//! `[robot]` table has a `urdf` key. Unknown keys are errors; every value is
//! checked by [`ArmScenario::new`], and an error names its field.
//!
//! The joint count N is known only once the URDF is read, while the core's
//! [`ArmPlant<N>`] and [`ArmController<N>`] are const-generic: [`dispatch`]
//! calls a [`WithJointCount`] visitor with the scenario's N, for each N in
//! [`SUPPORTED_JOINT_COUNTS`], so that callers (sim, compare, later the
//! daemons) are written once, generic over N.

use super::{
    ConfigError, FaultRecovery, IpcConfig, RealtimeConfig, SafeAction, SafetyConfig, TimingConfig,
    TrackingSettings,
};
use crate::urdf::{read_arm, Arm, STANDARD_GRAVITY_M_S2};
use nalgebra::{UnitQuaternion, Vector3};
use pointwise_core::arm::{ArmMpcSettings, ArmState, ArmTorqueLimits, NullSpacePosture};
use pointwise_core::control::arm::{start_state, tip_orientation, MAX_JOINT_SEGMENTS};
use pointwise_core::control::hold::SafeResponse;
use pointwise_core::control::{
    ArmController, ArmLawChoice, ArmLawKind, ArmMpcChoice, ArmPath, ArmTaskKind, Joints,
    SupportedJoints, MAX_TASK_DIMENSION, SUPPORTED_JOINT_COUNTS,
};
use pointwise_core::identification::{ArmIdentificationSettings, RlsPayload};
use pointwise_core::law::{check_horizons, PdTarget, SingularityDamping};
use pointwise_core::model::chain::{ChainError, JointVector, LinkInertia, SerialChain};
use pointwise_core::path::{Circle3, JointTrajectory, Line3};
use pointwise_core::plant::{ArmPlant, ArmPlantEffects, ArmPlantOptions};
use pointwise_core::qp::{BoxQpSettings, HildrethSettings};
use pointwise_core::settings::{
    non_negative, non_negative_each, positive, positive_each, SettingsError,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use super::arm_model::{check_scale, resolve_payload};
pub use super::arm_model::{ArmModelConfig, ArmModelError, PayloadConfig, TipPayload};
use super::scenario::{MAX_STEPS, MAX_TORQUE_NM};
use super::StartMotion;

/// One value for every joint or axis, or one per joint or axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PerAxis {
    /// The same value everywhere.
    Same(f64),
    /// One value each.
    Each(Vec<f64>),
}

impl PerAxis {
    /// The `count` values, or an error naming `field` when a list has
    /// another length.
    pub fn resolve(&self, field: &str, count: usize) -> Result<Vec<f64>, SettingsError> {
        match self {
            Self::Same(v) => Ok(vec![*v; count]),
            Self::Each(values) if values.len() == count => Ok(values.clone()),
            Self::Each(values) => Err(SettingsError::new(
                field,
                format!(
                    "has {} values; expected {count} (or one number for all)",
                    values.len()
                ),
            )),
        }
    }
}

/// A whole arm scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// The robot: name, URDF, tip frame, gravity.
    pub robot: ArmRobotConfig,
    /// Torque bound (default: the URDF's effort limits).
    #[serde(default)]
    pub limits: ArmLimitsConfig,
    /// What is tracked.
    pub task: ArmTaskConfig,
    /// The desired motion.
    pub path: ArmPathConfig,
    /// The control law.
    #[serde(default)]
    pub law: ArmLawConfig,
    /// Null-space posture term of a redundant arm (none when absent).
    #[serde(default)]
    pub posture: Option<ArmPostureConfig>,
    /// The arm's state at t = 0.
    pub start: ArmStartConfig,
    /// Rates and integration step.
    #[serde(default)]
    pub timing: TimingConfig,
    /// Non-ideal plant effects per joint (all off by default).
    #[serde(default)]
    pub plant: ArmPlantConfig,
    /// The controller's model error.
    #[serde(default)]
    pub controller_model: ArmModelConfig,
    /// When a run counts as having lost its path.
    #[serde(default)]
    pub tracking: TrackingSettings,
    /// Online identification of the payload on the tip (off by default).
    #[serde(default)]
    pub identification: ArmIdentificationSettings,
    /// Shared-memory transport of the daemons (as the SCARA scenario's).
    #[serde(default)]
    pub ipc: IpcConfig,
    /// Real-time settings of the daemons (as the SCARA scenario's).
    #[serde(default)]
    pub realtime: RealtimeConfig,
    /// Timeouts, safe action, recovery, damping brake and state limits of
    /// the daemons, per joint.
    #[serde(default)]
    pub safety: ArmSafetyConfig,
}

/// The `[safety]` table of an arm scenario: the SCARA's keys, per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmSafetyConfig {
    /// Plant watchdog: no fresh torque command for this many control
    /// periods starts the safe action.
    pub command_timeout_periods: u32,
    /// Controller: a joint state older than this many control periods is
    /// stale and never fed to the law.
    pub state_timeout_periods: u32,
    /// Safe action of both daemons. Default: `hold` when gravity loads a
    /// joint of the arm ([`Arm::gravity_loads_a_joint`]), else `zero-torque`.
    pub safe_action: Option<SafeAction>,
    /// How a fault is left.
    pub recovery: FaultRecovery,
    /// Damping of the damping brake (N·m·s/rad, N·s/m), one value or one per joint.
    pub damping_nm_s_rad: PerAxis,
    /// Natural frequency of the `hold` safe action (rad/s).
    pub hold_frequency_rad_s: f64,
    /// Damping ratio of the `hold` safe action (1 = critically damped).
    pub hold_damping_ratio: f64,
    /// Lower and upper position per joint (rad, m); a state outside is
    /// refused. Default: the URDF's position limits (none for a joint
    /// without them).
    pub joint_position_limits_rad: Option<Vec<[f64; 2]>>,
    /// Largest |rate| per joint (rad/s, m/s), one value or one per joint; a
    /// faster state is refused. Default: the URDF's velocity limits.
    pub joint_velocity_limit_rad_s: Option<PerAxis>,
}

impl Default for ArmSafetyConfig {
    fn default() -> Self {
        let scara = SafetyConfig::default();
        Self {
            command_timeout_periods: scara.command_timeout_periods,
            state_timeout_periods: scara.state_timeout_periods,
            safe_action: None,
            recovery: scara.recovery,
            damping_nm_s_rad: PerAxis::Same(0.5),
            hold_frequency_rad_s: scara.hold_frequency_rad_s,
            hold_damping_ratio: scara.hold_damping_ratio,
            joint_position_limits_rad: None,
            joint_velocity_limit_rad_s: None,
        }
    }
}

/// The arm's safety settings resolved for its N joints.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSafety {
    /// Timeouts, safe action and recovery (its per-joint arrays, written for
    /// the SCARA's two joints, are not used for an arm).
    pub common: SafetyConfig,
    /// Damping of the damping brake per joint (N·m·s/rad, N·s/m).
    pub damping_nm_s_rad: Vec<f64>,
    /// Lower and upper position per joint (rad, m).
    pub joint_position_limits_rad: Vec<[f64; 2]>,
    /// Largest |rate| per joint (rad/s, m/s).
    pub joint_velocity_limit_rad_s: Vec<f64>,
}

impl ArmSafety {
    /// The damping per joint as an array of `N` (N = the arm's joint count).
    pub fn damping<const N: usize>(&self) -> [f64; N] {
        std::array::from_fn(|i| self.damping_nm_s_rad[i])
    }

    /// The safe action of `N` joints on `model` (the arm's dynamics, for
    /// the hold) under `limits`.
    pub fn response<const N: usize>(
        &self,
        model: SerialChain<N>,
        limits: ArmTorqueLimits<N>,
    ) -> SafeResponse<N> {
        SafeResponse::new(
            self.common.safe_action,
            self.damping::<N>(),
            self.common.hold_gains(),
            model,
            limits,
        )
    }

    /// The state limits as arrays of `N` (N = the arm's joint count).
    pub fn state_limits<const N: usize>(&self) -> pointwise_core::control::safety::StateLimits<N> {
        pointwise_core::control::safety::StateLimits {
            position_rad: std::array::from_fn(|i| self.joint_position_limits_rad[i]),
            velocity_rad_s: std::array::from_fn(|i| self.joint_velocity_limit_rad_s[i]),
        }
    }
}

impl ArmSafetyConfig {
    /// Checks every value (naming its field) and resolves the per-joint
    /// values for `arm` in `gravity_m_s2`, the URDF's limits where none are
    /// given and the safe action by the gravity load where none is named.
    pub fn resolve(
        &self,
        arm: &Arm,
        gravity_m_s2: &Vector3<f64>,
    ) -> Result<ArmSafety, SettingsError> {
        let n = arm.joints.len();
        for (field, v) in [
            ("command_timeout_periods", self.command_timeout_periods),
            ("state_timeout_periods", self.state_timeout_periods),
        ] {
            if v < 1 {
                return Err(invalid(field, format!("{v} must be at least 1")));
            }
        }
        let damping = self.damping_nm_s_rad.resolve("damping_nm_s_rad", n)?;
        for (i, d) in damping.iter().enumerate() {
            if !(d.is_finite() && *d >= 0.0) {
                return Err(invalid(
                    format!("damping_nm_s_rad[{i}]"),
                    format!("{d:?} must be a finite number >= 0"),
                ));
            }
        }
        let position = match &self.joint_position_limits_rad {
            Some(p) if p.len() != n => {
                return Err(invalid(
                    "joint_position_limits_rad",
                    format!("has {} pairs; the arm has {n} joints", p.len()),
                ))
            }
            Some(p) => p.clone(),
            None => arm
                .joints
                .iter()
                .map(|j| {
                    j.limits
                        .position
                        .map_or([f64::MIN, f64::MAX], |(lo, hi)| [lo, hi])
                })
                .collect(),
        };
        for (i, [lo, hi]) in position.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(invalid(
                    format!("joint_position_limits_rad[{i}]"),
                    format!("[{lo}, {hi}] must be finite with lower < upper"),
                ));
            }
        }
        let velocity = match &self.joint_velocity_limit_rad_s {
            Some(v) => v.resolve("joint_velocity_limit_rad_s", n)?,
            None => arm
                .joints
                .iter()
                .map(|j| j.limits.velocity.filter(|v| *v > 0.0).unwrap_or(f64::MAX))
                .collect(),
        };
        for (i, v) in velocity.iter().enumerate() {
            if !(v.is_finite() && *v > 0.0) {
                return Err(invalid(
                    format!("joint_velocity_limit_rad_s[{i}]"),
                    format!("{v:?} must be a finite number > 0"),
                ));
            }
        }
        let safe_action = self
            .safe_action
            .unwrap_or(if arm.gravity_loads_a_joint(gravity_m_s2) {
                SafeAction::Hold
            } else {
                SafeAction::ZeroTorque
            });
        let common = SafetyConfig {
            command_timeout_periods: self.command_timeout_periods,
            state_timeout_periods: self.state_timeout_periods,
            safe_action,
            recovery: self.recovery,
            hold_frequency_rad_s: self.hold_frequency_rad_s,
            hold_damping_ratio: self.hold_damping_ratio,
            ..SafetyConfig::default()
        };
        common.hold_gains().validate()?;
        Ok(ArmSafety {
            common,
            damping_nm_s_rad: damping,
            joint_position_limits_rad: position,
            joint_velocity_limit_rad_s: velocity,
        })
    }
}

/// The `[robot]` table of an arm scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmRobotConfig {
    /// Robot name (services live under `pointwise/<name>/`).
    pub name: String,
    /// The URDF file, relative to the scenario file's directory.
    pub urdf: PathBuf,
    /// The tip link (default: the URDF's only leaf).
    #[serde(default)]
    pub tip: Option<String>,
    /// Gravity in the base frame (m/s²); default (0, 0, −9.81).
    #[serde(default = "standard_gravity")]
    pub gravity_m_s2: [f64; 3],
}

fn standard_gravity() -> [f64; 3] {
    STANDARD_GRAVITY_M_S2
}

/// The `[limits]` table of an arm scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ArmLimitsConfig {
    /// Torque bound per joint (N·m, N); default: each joint's URDF effort.
    pub torque_max_nm: Option<PerAxis>,
}

/// Which task the law tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ArmTaskName {
    /// The joints follow a joint path (dimension N).
    Joint,
    /// The tip's x-y follows a path (dimension 2).
    PlanarTip,
    /// The tip position follows a 3-D path (dimension 3).
    TipPosition,
    /// The tip pose: a 3-D path and a held orientation (dimension 6).
    Pose,
}

impl ArmTaskName {
    /// The name in scenario files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Self::Joint => "joint",
            Self::PlanarTip => "planar-tip",
            Self::TipPosition => "tip-position",
            Self::Pose => "pose",
        }
    }
}

/// The `[task]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmTaskConfig {
    /// `joint`, `planar-tip`, `tip-position` or `pose`.
    pub kind: ArmTaskName,
    /// Pose task: the orientation to hold, as a rotation vector in the base
    /// frame (rad); default: the tip's orientation at the start posture.
    #[serde(default)]
    pub orientation_rotation_vector_rad: Option<[f64; 3]>,
}

/// The `[path]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")]
pub enum ArmPathConfig {
    /// A tip circle in any plane, at constant speed, counter-clockwise
    /// about `normal`.
    Circle {
        /// Centre (m); default: where the circle starts at the tip of the
        /// start posture.
        #[serde(default)]
        center_m: Option<[f64; 3]>,
        /// Radius (m).
        radius_m: f64,
        /// Tip speed (m/s).
        speed_m_s: f64,
        /// Laps.
        laps: f64,
        /// Normal of the circle's plane.
        normal: [f64; 3],
        /// Direction from the centre to the start point (projected into the plane).
        start_direction: [f64; 3],
    },
    /// A straight tip line with a minimum-jerk time law, rest to rest.
    Line {
        /// Start (m); default: the tip of the start posture.
        #[serde(default)]
        start_m: Option<[f64; 3]>,
        /// End (m).
        end_m: [f64; 3],
        /// Travel time (s).
        duration_s: f64,
    },
    /// A joint quintic, rest to rest from the start posture.
    JointQuintic {
        /// End posture (rad, m).
        end_rad: Vec<f64>,
        /// Travel time (s).
        duration_s: f64,
    },
    /// A multi-segment joint trajectory from the start posture through the
    /// waypoints (quintic segments, at rest at both ends).
    JointTrajectory {
        /// Waypoints after the start (rad, m), at most 8.
        waypoints_rad: Vec<Vec<f64>>,
        /// Duration of each segment (s).
        durations_s: Vec<f64>,
    },
}

/// The `[law]` table of an arm scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmLawConfig {
    /// `rmac`, `pointwise-optimal`, `pd-optimal` (default) or `mpc`.
    pub kind: ArmLawKind,
    /// Reference velocity gains of RMAC and pointwise optimal (1/s).
    pub kv_per_s: PerAxis,
    /// Reference position gains of RMAC and pointwise optimal (1/s²).
    pub kp_per_s2: PerAxis,
    /// Objective weights of the QP laws (> 0).
    pub q_weights: PerAxis,
    /// PD-optimal's target: `horizon`, `literal` or `feasible-horizon`.
    pub target: PdTarget,
    /// PD-optimal's horizon (s); the shortest of `feasible-horizon`.
    pub horizon_s: f64,
    /// `feasible-horizon`: the longest horizon (s, >= `horizon_s`).
    pub max_horizon_s: f64,
    /// `feasible-horizon`: how far beyond the bound the target torque may
    /// reach (factor >= 1).
    pub target_overdrive: f64,
    /// `feasible-horizon`: time constant at which the horizon shortens
    /// again (s).
    pub horizon_release_s: f64,
    /// PD-optimal's optional joint rate limit one period ahead (rad/s, m/s;
    /// per joint or one for all): 2N more rows in its QP.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_velocity_limit_rad_s: Option<PerAxis>,
    /// PD-optimal's optional torque rate limit (N·m/s, N/s; per joint or one
    /// for all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_rate_limit_nm_s: Option<PerAxis>,
    /// PD-optimal's ridge relative to the Hessian's trace.
    pub pd_ridge_relative: f64,
    /// Pointwise optimal's ridge relative to the Hessian's trace.
    pub pointwise_ridge_relative: f64,
    /// Pointwise optimal's null-space weight (redundant arms).
    pub null_space_weight: f64,
    /// Inverse-Jacobian damping near singularities.
    pub damping: SingularityDamping,
    /// Hildreth solver settings.
    pub qp: HildrethSettings,
    /// The model-predictive law (`[law.mpc]`).
    pub mpc: ArmMpcConfig,
}

/// The `[law.mpc]` table of an arm scenario: the model-predictive law's
/// weights and solver (it shares `q_weights` and `damping` with the other
/// laws; the control period and the joints' rate limits come from
/// `[timing]` and `[safety]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmMpcConfig {
    /// Weight of the task rate error against the position error (s, >= 0).
    pub velocity_weight_s: f64,
    /// Torque-rate penalty, torques in units of their bound (s, >= 0).
    pub torque_rate_weight_s: f64,
    /// Joint-rate damping of a redundant arm (mm²·s²/rad², >= 0).
    pub null_damping_s2: f64,
    /// Weight toward the `[posture]`, when one is given (mm²/rad², >= 0).
    pub posture_weight: f64,
    /// DDP iterations per control cycle (1 to 10).
    pub iterations: u32,
    /// Each interval's box QP (`[law.mpc.qp]`).
    pub qp: BoxQpSettings,
}

impl Default for ArmMpcConfig {
    fn default() -> Self {
        let d = ArmMpcChoice::default();
        Self {
            velocity_weight_s: d.velocity_weight_s,
            torque_rate_weight_s: d.torque_rate_weight_s,
            null_damping_s2: d.null_damping_s2,
            posture_weight: d.posture_weight,
            iterations: d.iterations,
            qp: d.qp,
        }
    }
}

impl ArmMpcConfig {
    /// The law's choice, checked (fields named without the `mpc.` prefix);
    /// the period and rate limits at their defaults.
    fn choice(&self) -> Result<ArmMpcChoice, SettingsError> {
        let settings = ArmMpcSettings::<1> {
            velocity_weight_s: self.velocity_weight_s,
            torque_rate_weight_s: self.torque_rate_weight_s,
            null_damping_s2: self.null_damping_s2,
            posture_weight: self.posture_weight,
            iterations: self.iterations,
            qp: self.qp,
            ..ArmMpcSettings::default()
        };
        settings.validate()?;
        Ok(ArmMpcChoice {
            velocity_weight_s: self.velocity_weight_s,
            torque_rate_weight_s: self.torque_rate_weight_s,
            null_damping_s2: self.null_damping_s2,
            posture_weight: self.posture_weight,
            iterations: self.iterations,
            qp: self.qp,
            ..ArmMpcChoice::default()
        })
    }
}

impl Default for ArmLawConfig {
    fn default() -> Self {
        let d = ArmLawChoice::default();
        Self {
            kind: d.kind,
            kv_per_s: PerAxis::Same(d.kv_per_s[0]),
            kp_per_s2: PerAxis::Same(d.kp_per_s2[0]),
            q_weights: PerAxis::Same(d.q_weights[0]),
            target: d.pd_target,
            horizon_s: d.pd_horizon_s,
            max_horizon_s: d.pd_max_horizon_s,
            target_overdrive: d.pd_target_overdrive,
            horizon_release_s: d.pd_horizon_release_s,
            joint_velocity_limit_rad_s: None,
            torque_rate_limit_nm_s: None,
            pd_ridge_relative: d.pd_ridge_relative,
            pointwise_ridge_relative: d.pointwise_ridge_relative,
            null_space_weight: d.null_space_weight,
            damping: d.damping,
            qp: d.qp,
            mpc: ArmMpcConfig::default(),
        }
    }
}

impl ArmLawConfig {
    /// The law for `n` joints, a task of dimension `m` (values beyond m are
    /// not used) and the control period `control_period_s`.
    fn choice(
        &self,
        n: usize,
        m: usize,
        control_period_s: f64,
    ) -> Result<ArmLawChoice, SettingsError> {
        let axes = |field: &str, v: &PerAxis| -> Result<[f64; MAX_TASK_DIMENSION], SettingsError> {
            let values = v.resolve(field, m)?;
            let mut out = [0.0; MAX_TASK_DIMENSION];
            out[..m].copy_from_slice(&values);
            Ok(out)
        };
        // Every value is checked, whichever law runs (a comparison runs them all).
        let kv = axes("kv_per_s", &self.kv_per_s)?;
        let kp = axes("kp_per_s2", &self.kp_per_s2)?;
        let q = axes("q_weights", &self.q_weights)?;
        non_negative_each("kv_per_s", &kv[..m])?;
        non_negative_each("kp_per_s2", &kp[..m])?;
        positive_each("q_weights", &q[..m])?;
        positive("horizon_s", self.horizon_s)?;
        non_negative("pd_ridge_relative", self.pd_ridge_relative)?;
        non_negative("pointwise_ridge_relative", self.pointwise_ridge_relative)?;
        positive("null_space_weight", self.null_space_weight)?;
        check_horizons(
            self.horizon_s,
            self.max_horizon_s,
            self.horizon_release_s,
            self.target_overdrive,
        )?;
        let per_joint = |field: &str,
                         v: &Option<PerAxis>|
         -> Result<Option<[f64; MAX_TASK_DIMENSION]>, SettingsError> {
            let Some(v) = v else {
                return Ok(None);
            };
            let values = v.resolve(field, n)?;
            positive_each(field, &values)?;
            let mut out = [0.0; MAX_TASK_DIMENSION];
            out[..n].copy_from_slice(&values);
            Ok(Some(out))
        };
        let joint_velocity_limit = per_joint(
            "joint_velocity_limit_rad_s",
            &self.joint_velocity_limit_rad_s,
        )?;
        let torque_rate_limit = per_joint("torque_rate_limit_nm_s", &self.torque_rate_limit_nm_s)?;
        self.damping.validate().map_err(|e| e.within("damping"))?;
        self.qp
            .validate()
            .map_err(|e| SettingsError::from(e).within("qp"))?;
        let mpc = self.mpc.choice().map_err(|e| e.within("mpc"))?;
        Ok(ArmLawChoice {
            kind: self.kind,
            kv_per_s: axes("kv_per_s", &self.kv_per_s)?,
            kp_per_s2: axes("kp_per_s2", &self.kp_per_s2)?,
            q_weights: axes("q_weights", &self.q_weights)?,
            damping: self.damping,
            pd_target: self.target,
            pd_horizon_s: self.horizon_s,
            pd_max_horizon_s: self.max_horizon_s,
            pd_target_overdrive: self.target_overdrive,
            pd_horizon_release_s: self.horizon_release_s,
            pd_joint_velocity_limit_rad_s: joint_velocity_limit,
            pd_torque_rate_limit_nm_s: torque_rate_limit,
            control_period_s,
            pd_ridge_relative: self.pd_ridge_relative,
            pointwise_ridge_relative: self.pointwise_ridge_relative,
            null_space_weight: self.null_space_weight,
            qp: self.qp,
            mpc,
        })
    }
}

/// The `[posture]` table: joint damping toward a posture in the null space
/// of a redundant arm (N > task dimension; ignored otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmPostureConfig {
    /// The posture (rad, m); default: the start posture.
    #[serde(default)]
    pub posture_rad: Option<Vec<f64>>,
    /// Stiffness toward it (1/s²).
    pub stiffness_1_s2: f64,
    /// Joint damping (1/s).
    pub damping_1_s: f64,
}

/// The `[start]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmStartConfig {
    /// Joint positions at t = 0 (rad, m). With `tip_offset_m`, the posture
    /// the path is placed from and the inverse kinematics' initial guess.
    pub q_rad: Vec<f64>,
    /// Joint rates at t = 0 (rad/s, m/s); default 0.
    #[serde(default = "zero")]
    pub qd_rad_s: PerAxis,
    /// Tip tasks: the start tip's offset from the path's start point (base
    /// frame, m; x and y for `planar-tip`, x, y and z otherwise). The path
    /// stays where `q_rad` places it; the start posture is found by inverse
    /// kinematics from `q_rad`. Default none: the posture `q_rad`.
    #[serde(default)]
    pub tip_offset_m: Option<Vec<f64>>,
    /// `at-rest` (rates zero) or `with-path` (the rates that give the task
    /// the path's start rate, J# ẋ_d(0)); default none: the rates `qd_rad_s`
    /// (which must then be zero).
    #[serde(default)]
    pub motion: Option<StartMotion>,
}

fn zero() -> PerAxis {
    PerAxis::Same(0.0)
}

/// The `[plant]` table of an arm scenario: effects per joint (or one value
/// for all), all off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmPlantConfig {
    /// Viscous friction (N·m·s/rad).
    pub viscous_friction_nm_s_rad: PerAxis,
    /// Coulomb friction (N·m).
    pub coulomb_friction_nm: PerAxis,
    /// Encoder resolution (rad); 0 = continuous.
    pub encoder_resolution_rad: PerAxis,
    /// Position noise standard deviation (rad).
    pub position_noise_rad: PerAxis,
    /// Velocity noise standard deviation (rad/s).
    pub velocity_noise_rad_s: PerAxis,
    /// Seed of the sensor noise.
    pub noise_seed: u64,
    /// A body the true arm carries at its tip frame, which the controller's
    /// model does not know (unless `[controller_model] payload` gives it):
    /// mass, centre of mass and inertia in the tip frame
    /// ([`PayloadConfig`]); default none.
    pub payload: Option<PayloadConfig>,
}

impl Default for ArmPlantConfig {
    fn default() -> Self {
        Self {
            viscous_friction_nm_s_rad: zero(),
            coulomb_friction_nm: zero(),
            encoder_resolution_rad: zero(),
            position_noise_rad: zero(),
            velocity_noise_rad_s: zero(),
            noise_seed: 0,
            payload: None,
        }
    }
}

/// True when the TOML `text` is an arm scenario (its `[robot]` table has a
/// `urdf` key).
pub fn is_arm_text(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| t.get("robot")?.as_table()?.get("urdf").cloned())
        .is_some()
}

/// True when the file at `path` reads as an arm scenario.
pub fn is_arm_file(path: &Path) -> bool {
    std::fs::read_to_string(path).is_ok_and(|text| is_arm_text(&text))
}

impl ArmConfig {
    /// Reads and parses an arm scenario file (unknown keys are errors).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text).map_err(|message| ConfigError::Parse {
            path: path.to_path_buf(),
            message,
        })
    }

    /// Parses TOML text; the error is one line naming the line and key.
    pub fn parse(text: &str) -> Result<Self, String> {
        super::parse_toml(text)
    }
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> SettingsError {
    SettingsError::new(field, message)
}

fn finite_each(field: &str, values: &[f64]) -> Result<(), SettingsError> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(
                format!("{field}[{i}]"),
                format!("{v:?} must be a finite number"),
            ));
        }
    }
    Ok(())
}

fn vector(field: &str, v: &[f64; 3]) -> Result<Vector3<f64>, SettingsError> {
    finite_each(field, v)?;
    Ok(Vector3::from(*v))
}

/// A validated arm scenario: the URDF arm and every value checked, ready to
/// build the plant and controller for its joint count.
#[derive(Debug, Clone)]
pub struct ArmScenario {
    /// The configuration it was built from.
    pub config: ArmConfig,
    /// The URDF file read (resolved against the scenario's directory).
    pub urdf_path: PathBuf,
    /// The arm the URDF describes.
    pub arm: Arm,
    /// Torque bound per joint (N·m, N).
    pub torque_max_nm: Vec<f64>,
    /// Joint positions at t = 0 (rad, m).
    pub start_q: Vec<f64>,
    /// Joint rates at t = 0 (rad/s, m/s).
    pub start_qd: Vec<f64>,
    /// The law for the task's dimension.
    pub law: ArmLawChoice,
    /// Control period T (s).
    pub control_period_s: f64,
    /// Plant RK4 steps per control period.
    pub substeps: u32,
    /// Number of control steps N (the run samples k = 0..=N).
    pub steps: u64,
    /// The daemons' safety settings per joint.
    pub safety: ArmSafety,
    /// The plant's effects, one value per joint.
    pub plant_effects: ArmPlantEffectsPerJoint,
    /// The controller's model error per link and its payload.
    pub model_error: ArmModelError,
    joint_count: usize,
}

/// The `[plant]` table resolved to one value per joint (the units of
/// [`ArmPlantConfig`]), as `plant-sim` applies it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmPlantEffectsPerJoint {
    /// Viscous friction per joint (N·m·s/rad, N·s/m).
    pub viscous_friction_nm_s_rad: Vec<f64>,
    /// Coulomb friction per joint (N·m, N).
    pub coulomb_friction_nm: Vec<f64>,
    /// Encoder resolution per joint (rad, m); 0: continuous.
    pub encoder_resolution_rad: Vec<f64>,
    /// Standard deviation of the position noise per joint (rad, m).
    pub position_noise_rad: Vec<f64>,
    /// Standard deviation of the rate noise per joint (rad/s, m/s).
    pub velocity_noise_rad_s: Vec<f64>,
    /// Seed of the noise.
    pub noise_seed: u64,
    /// The body the true arm carries at its tip (zero mass: none).
    pub payload: TipPayload,
    /// Whether a payload was given (a zero one is not merged: the chain
    /// stays bit for bit the URDF's).
    #[serde(skip)]
    pub has_payload: bool,
}

impl ArmScenario {
    /// Reads, parses and validates the arm scenario at `path`; the URDF is
    /// found relative to the file's directory. In a build without the
    /// crate's `urdf` feature: [`ConfigError::UrdfFeatureMissing`].
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        if !cfg!(feature = "urdf") {
            return Err(ConfigError::UrdfFeatureMissing {
                path: path.to_path_buf(),
            });
        }
        let config = ArmConfig::load(path)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Ok(Self::new(config, dir)?)
    }

    /// Validates `config` (its URDF relative to `base_dir`) and resolves it.
    pub fn new(config: ArmConfig, base_dir: &Path) -> Result<Self, SettingsError> {
        super::RobotConfig {
            name: config.robot.name.clone(),
        }
        .validate()
        .map_err(|e| e.within("robot"))?;
        let urdf_path = base_dir.join(&config.robot.urdf);
        let arm = read_arm(&urdf_path, config.robot.tip.as_deref())
            .map_err(|e| invalid("robot.urdf", e.to_string()))?;
        let n = arm.joints.len();
        if !SUPPORTED_JOINT_COUNTS.contains(&n) {
            return Err(invalid(
                "robot.urdf",
                format!(
                    "{} has {n} moving joints up to its tip; arm scenarios run {SUPPORTED_JOINT_COUNTS:?} joints",
                    urdf_path.display()
                ),
            ));
        }
        vector("robot.gravity_m_s2", &config.robot.gravity_m_s2)?;
        let torque_max_nm = match &config.limits.torque_max_nm {
            Some(v) => v.resolve("limits.torque_max_nm", n)?,
            None => arm
                .joints
                .iter()
                .enumerate()
                .map(|(i, j)| {
                    j.limits.effort.filter(|e| *e > 0.0).ok_or_else(|| {
                        invalid(
                            "limits.torque_max_nm",
                            format!(
                                "the URDF gives joint {} ({}) no effort limit; give the bound here",
                                i + 1,
                                j.name
                            ),
                        )
                    })
                })
                .collect::<Result<_, _>>()?,
        };
        for (i, &t) in torque_max_nm.iter().enumerate() {
            if !(t.is_finite() && t > 0.0 && t <= MAX_TORQUE_NM) {
                return Err(invalid(
                    format!("limits.torque_max_nm[{i}]"),
                    format!("{t:?} N·m must be a finite number > 0 and <= {MAX_TORQUE_NM:?}"),
                ));
            }
        }
        let start = &config.start;
        if start.q_rad.len() != n {
            return Err(invalid(
                "start.q_rad",
                format!("has {} values; the arm has {n} joints", start.q_rad.len()),
            ));
        }
        finite_each("start.q_rad", &start.q_rad)?;
        for (i, (q, j)) in start.q_rad.iter().zip(&arm.joints).enumerate() {
            if let Some((lo, hi)) = j.limits.position {
                if !(lo..=hi).contains(q) {
                    return Err(invalid(
                        format!("start.q_rad[{i}]"),
                        format!(
                            "{q:?} is outside joint {} ({})'s URDF limits [{lo}, {hi}]",
                            i + 1,
                            j.name
                        ),
                    ));
                }
            }
        }
        let start_qd = start.qd_rad_s.resolve("start.qd_rad_s", n)?;
        finite_each("start.qd_rad_s", &start_qd)?;
        if start.motion.is_some() && start_qd.iter().any(|v| *v != 0.0) {
            return Err(invalid(
                "start.motion",
                "sets the start rates itself: leave start.qd_rad_s out (or 0)",
            ));
        }
        if let Some(offset) = &start.tip_offset_m {
            let dims = match config.task.kind {
                ArmTaskName::Joint => {
                    return Err(invalid(
                        "start.tip_offset_m",
                        "the joint task has no tip target to offset; give start.q_rad",
                    ))
                }
                ArmTaskName::PlanarTip => 2,
                ArmTaskName::TipPosition | ArmTaskName::Pose => 3,
            };
            if offset.len() != dims {
                return Err(invalid(
                    "start.tip_offset_m",
                    format!(
                        "has {} values; the {} task takes {dims} (m, base frame)",
                        offset.len(),
                        if dims == 2 {
                            "planar-tip"
                        } else {
                            "tip-position or pose"
                        }
                    ),
                ));
            }
            finite_each("start.tip_offset_m", offset)?;
        }
        let m = match config.task.kind {
            ArmTaskName::Joint => n,
            ArmTaskName::PlanarTip => 2,
            ArmTaskName::TipPosition => 3,
            ArmTaskName::Pose => 6,
        };
        let mut law = config
            .law
            .choice(n, m, config.timing.control_period_s)
            .map_err(|e| e.within("law"))?;
        let substeps = config.timing.validate().map_err(|e| e.within("timing"))?;
        let model_error = config.controller_model.resolve(n)?;
        let p = &config.plant;
        let plant_payload = resolve_payload(p.payload.as_ref(), "plant.payload")?;
        let plant_effects = ArmPlantEffectsPerJoint {
            viscous_friction_nm_s_rad: p
                .viscous_friction_nm_s_rad
                .resolve("plant.viscous_friction_nm_s_rad", n)?,
            coulomb_friction_nm: p
                .coulomb_friction_nm
                .resolve("plant.coulomb_friction_nm", n)?,
            encoder_resolution_rad: p
                .encoder_resolution_rad
                .resolve("plant.encoder_resolution_rad", n)?,
            position_noise_rad: p
                .position_noise_rad
                .resolve("plant.position_noise_rad", n)?,
            velocity_noise_rad_s: p
                .velocity_noise_rad_s
                .resolve("plant.velocity_noise_rad_s", n)?,
            noise_seed: p.noise_seed,
            payload: plant_payload.unwrap_or_default(),
            has_payload: plant_payload.is_some(),
        };
        config
            .tracking
            .validate()
            .map_err(|e| e.within("tracking"))?;
        config
            .identification
            .validate()
            .map_err(|e| e.within("identification"))?;
        let control_period_s = config.timing.control_period_s;
        config.ipc.validate().map_err(|e| e.within("ipc"))?;
        config
            .realtime
            .validate(control_period_s)
            .map_err(|e| e.within("realtime"))?;
        let safety = config
            .safety
            .resolve(&arm, &Vector3::from(config.robot.gravity_m_s2))
            .map_err(|e| e.within("safety"))?;
        // The MPC plans in control periods and keeps the joints within the
        // rates the safety layer allows.
        law.mpc.control_period_s = control_period_s;
        for (limit, v) in law
            .mpc
            .rate_limit_rad_s
            .iter_mut()
            .zip(&safety.joint_velocity_limit_rad_s)
        {
            *limit = *v;
        }
        let start_q = start.q_rad.clone();
        let mut scenario = Self {
            config,
            urdf_path,
            arm,
            torque_max_nm,
            start_q,
            start_qd,
            law,
            control_period_s,
            substeps,
            steps: 0,
            safety,
            plant_effects,
            model_error,
            joint_count: n,
        };
        // The start state: inverse kinematics for a tip offset, the path's
        // rates for `with-path` (it needs the chain and the path).
        let (start_q, start_qd) = dispatch(&scenario, StartState)??;
        scenario.start_q = start_q;
        scenario.start_qd = start_qd;
        // Everything that needs the chain (the path's placement, the
        // controller's checks, the plant's effects) by building them once.
        let duration_s = dispatch(&scenario, Check)??;
        let (duration_s, field) = match scenario.config.timing.duration_s {
            Some(d) => (positive("timing.duration_s", d)?, "timing.duration_s"),
            None => (duration_s, "path"),
        };
        let steps = (duration_s / control_period_s + 1e-9).floor();
        if !(steps >= 1.0 && steps <= MAX_STEPS as f64) {
            return Err(invalid(
                field,
                format!("a run of {duration_s:?} s gives {steps:?} control steps; a run has 1 to {MAX_STEPS}"),
            ));
        }
        scenario.steps = steps as u64;
        // A path the arm certainly cannot follow, at its first such step.
        dispatch(&scenario, Reach)??;
        Ok(scenario)
    }

    /// The arm's joint count N.
    pub fn joint_count(&self) -> usize {
        self.joint_count
    }

    /// The task dimension m.
    pub fn task_dimension(&self) -> usize {
        match self.config.task.kind {
            ArmTaskName::Joint => self.joint_count,
            ArmTaskName::PlanarTip => 2,
            ArmTaskName::TipPosition => 3,
            ArmTaskName::Pose => 6,
        }
    }

    /// Control time t_k = k T (s).
    pub fn time_of_step(&self, k: u64) -> f64 {
        k as f64 * self.control_period_s
    }

    fn check_joints<const N: usize>(&self) -> Result<(), SettingsError> {
        if N == self.joint_count {
            Ok(())
        } else {
            Err(invalid(
                "robot.urdf",
                format!("the arm has {} joints, not {N}", self.joint_count),
            ))
        }
    }

    /// The true arm as a chain of `N` joints.
    pub fn true_chain<const N: usize>(&self) -> Result<SerialChain<N>, SettingsError> {
        self.check_joints::<N>()?;
        self.arm
            .chain::<N>(Vector3::from(self.config.robot.gravity_m_s2))
            .map_err(|e| invalid("robot.urdf", e.to_string()))
    }

    /// The controller's model: the true arm (the URDF's; not the plant's
    /// payload) with `[controller_model]`'s error applied
    /// ([`ArmModelError::apply`]).
    pub fn controller_chain<const N: usize>(&self) -> Result<SerialChain<N>, SettingsError> {
        self.model_error
            .apply(&self.true_chain::<N>()?)
            .map_err(|e| self.model_chain_error("controller_model", e))
    }

    /// The arm the plant simulates: the URDF's, carrying `[plant] payload`.
    pub fn plant_chain<const N: usize>(&self) -> Result<SerialChain<N>, SettingsError> {
        let chain = self.true_chain::<N>()?;
        if !self.plant_effects.has_payload {
            return Ok(chain);
        }
        chain
            .with_tip_payload(&self.plant_effects.payload.inertia())
            .map_err(|e| self.model_chain_error("plant.payload", e))
    }

    /// A chain error of a model built under `field`, its link named.
    fn model_chain_error(&self, field: &str, e: ChainError) -> SettingsError {
        let link = self
            .arm
            .joints
            .get(e.link())
            .map_or(self.arm.tip_link.as_str(), |j| j.link.as_str());
        invalid(field, format!("link {link:?}: {}", e.problem()))
    }

    /// The posture the path is placed from: `[start] q_rad` (the start
    /// posture itself unless `tip_offset_m` moves the tip away from it).
    fn placement_posture<const N: usize>(&self) -> Result<JointVector<N>, SettingsError> {
        self.check_joints::<N>()?;
        Ok(JointVector::<N>::from_fn(|i, _| self.config.start.q_rad[i]))
    }

    /// The torque bound of `N` joints.
    pub fn limits<const N: usize>(&self) -> Result<ArmTorqueLimits<N>, SettingsError> {
        self.check_joints::<N>()?;
        ArmTorqueLimits::new(std::array::from_fn(|i| self.torque_max_nm[i]))
            .map_err(|e| invalid(format!("limits.torque_max_nm[{}]", e.joint), e.to_string()))
    }

    /// The state at t = 0.
    pub fn initial_state<const N: usize>(&self) -> Result<ArmState<N>, SettingsError> {
        self.check_joints::<N>()?;
        Ok(ArmState {
            q: JointVector::<N>::from_fn(|i, _| self.start_q[i]),
            qd: JointVector::<N>::from_fn(|i, _| self.start_qd[i]),
        })
    }

    /// The desired motion, placed against the posture `[start] q_rad` of
    /// the true arm (a `tip_offset_m` moves the arm's start, not the path).
    pub fn path<const N: usize>(&self) -> Result<ArmPath<N>, SettingsError> {
        let chain = self.true_chain::<N>()?;
        let placement = self.placement_posture::<N>()?;
        let tip = chain.tip_position(&placement);
        let bad = |e: pointwise_core::path::SpacePathError| invalid("path", e.to_string());
        let joint_path = |waypoints: &[Vec<f64>], durations: &[f64], field: &str| {
            let mut points = vec![placement];
            for (k, w) in waypoints.iter().enumerate() {
                if w.len() != N {
                    return Err(invalid(
                        format!("path.{field}[{k}]"),
                        format!("has {} values; the arm has {N} joints", w.len()),
                    ));
                }
                finite_each(&format!("path.{field}[{k}]"), w)?;
                points.push(JointVector::<N>::from_fn(|i, _| w[i]));
            }
            JointTrajectory::<N, MAX_JOINT_SEGMENTS>::through(&points, durations)
                .map(ArmPath::Joint)
                .map_err(|e| invalid("path", e.to_string()))
        };
        match &self.config.path {
            ArmPathConfig::Circle {
                center_m,
                radius_m,
                speed_m_s,
                laps,
                normal,
                start_direction,
            } => {
                let n = vector("path.normal", normal)?;
                let d = vector("path.start_direction", start_direction)?;
                positive("path.radius_m", *radius_m)?;
                positive("path.speed_m_s", *speed_m_s)?;
                positive("path.laps", *laps)?;
                let center = match center_m {
                    Some(c) => vector("path.center_m", c)?,
                    None => {
                        let unit_n = n
                            .try_normalize(1e-12)
                            .ok_or_else(|| invalid("path.normal", "must not be the zero vector"))?;
                        let u = (d - unit_n * unit_n.dot(&d))
                            .try_normalize(1e-12)
                            .ok_or_else(|| {
                                invalid(
                                    "path.start_direction",
                                    "must not be parallel to path.normal",
                                )
                            })?;
                        tip - u * *radius_m
                    }
                };
                Circle3::new(center, *radius_m, *speed_m_s, *laps, n, d)
                    .map(ArmPath::Circle)
                    .map_err(bad)
            }
            ArmPathConfig::Line {
                start_m,
                end_m,
                duration_s,
            } => {
                let from = match start_m {
                    Some(s) => vector("path.start_m", s)?,
                    None => tip,
                };
                let to = vector("path.end_m", end_m)?;
                positive("path.duration_s", *duration_s)?;
                Line3::new(from, to, *duration_s)
                    .map(ArmPath::Line)
                    .map_err(bad)
            }
            ArmPathConfig::JointQuintic {
                end_rad,
                duration_s,
            } => {
                positive("path.duration_s", *duration_s)?;
                joint_path(std::slice::from_ref(end_rad), &[*duration_s], "end_rad")
            }
            ArmPathConfig::JointTrajectory {
                waypoints_rad,
                durations_s,
            } => {
                if waypoints_rad.len() != durations_s.len()
                    || waypoints_rad.is_empty()
                    || waypoints_rad.len() > MAX_JOINT_SEGMENTS
                {
                    return Err(invalid(
                        "path.waypoints_rad",
                        format!(
                            "{} waypoints and {} durations: give 1 to {MAX_JOINT_SEGMENTS} waypoints, one duration each",
                            waypoints_rad.len(),
                            durations_s.len()
                        ),
                    ));
                }
                for (k, d) in durations_s.iter().enumerate() {
                    positive(&format!("path.durations_s[{k}]"), *d)?;
                }
                joint_path(waypoints_rad, durations_s, "waypoints_rad")
            }
        }
    }

    /// The task, with the pose task's orientation resolved.
    pub fn task<const N: usize>(&self) -> Result<ArmTaskKind, SettingsError> {
        Ok(match self.config.task.kind {
            ArmTaskName::Joint => ArmTaskKind::Joint,
            ArmTaskName::PlanarTip => ArmTaskKind::PlanarTip,
            ArmTaskName::TipPosition => ArmTaskKind::TipPosition,
            ArmTaskName::Pose => ArmTaskKind::Pose {
                orientation: match self.config.task.orientation_rotation_vector_rad {
                    Some(v) => UnitQuaternion::from_scaled_axis(vector(
                        "task.orientation_rotation_vector_rad",
                        &v,
                    )?),
                    None => {
                        tip_orientation(&self.true_chain::<N>()?, &self.placement_posture::<N>()?)
                    }
                },
            },
        })
    }

    /// The null-space posture term, if the scenario has one.
    pub fn posture<const N: usize>(&self) -> Result<Option<NullSpacePosture<N>>, SettingsError> {
        let Some(p) = &self.config.posture else {
            return Ok(None);
        };
        let posture = match &p.posture_rad {
            Some(v) if v.len() != N => {
                return Err(invalid(
                    "posture.posture_rad",
                    format!("has {} values; the arm has {N} joints", v.len()),
                ))
            }
            Some(v) => JointVector::<N>::from_fn(|i, _| v[i]),
            None => self.initial_state::<N>()?.q,
        };
        let posture = NullSpacePosture {
            posture,
            stiffness_1_s2: p.stiffness_1_s2,
            damping_1_s: p.damping_1_s,
        };
        posture.validate().map_err(|e| e.within("posture"))?;
        Ok(Some(posture))
    }

    /// A fresh controller for `N` joints (identifying its payload when
    /// `[identification]` asks for it).
    pub fn make_controller<const N: usize>(&self) -> Result<ArmController<N>, SettingsError>
    where
        Joints<N>: SupportedJoints<N>,
    {
        Ok(ArmController::new(
            self.controller_chain::<N>()?,
            self.path::<N>()?,
            self.task::<N>()?,
            &self.law,
            self.posture::<N>()?,
            self.limits::<N>()?,
            self.config.tracking,
        )?
        .with_identification(self.identification::<N>()?)
        .with_run_end(self.time_of_step(self.steps)))
    }

    /// When `[identification]` asks for it, a fresh estimate of the tip
    /// payload: on the controller's links (`[controller_model]`'s scales),
    /// starting at `[controller_model] payload` (none when absent).
    pub fn identification<const N: usize>(&self) -> Result<Option<RlsPayload<N>>, SettingsError> {
        if self.config.identification.method == super::IdentificationMethod::Off {
            return Ok(None);
        }
        let base = self
            .model_error
            .apply_to_links(&self.true_chain::<N>()?)
            .map_err(|e| self.model_chain_error("controller_model", e))?;
        let prior = if self.model_error.has_payload {
            self.model_error.payload.inertia()
        } else {
            LinkInertia::ZERO
        };
        self.config
            .identification
            .build(&base, &prior, &self.limits::<N>()?, self.control_period_s)
            .map_err(|e| self.model_chain_error("controller_model.payload", e))
    }

    /// A fresh plant for `N` joints at the initial state.
    pub fn make_plant<const N: usize>(&self) -> Result<ArmPlant<N>, SettingsError> {
        self.check_joints::<N>()?;
        let e = &self.plant_effects;
        let each = |v: &[f64]| -> [f64; N] { std::array::from_fn(|i| v[i]) };
        let options = ArmPlantOptions {
            step_s: self.control_period_s / self.substeps as f64,
            substeps: self.substeps,
            effects: ArmPlantEffects {
                viscous_friction_nm_s_rad: each(&e.viscous_friction_nm_s_rad),
                coulomb_friction_nm: each(&e.coulomb_friction_nm),
                encoder_resolution_rad: each(&e.encoder_resolution_rad),
                position_noise_rad: each(&e.position_noise_rad),
                velocity_noise_rad_s: each(&e.velocity_noise_rad_s),
                noise_seed: e.noise_seed,
            },
        };
        options.validate().map_err(|e| e.within("plant"))?;
        Ok(ArmPlant::new(
            self.plant_chain::<N>()?,
            options,
            self.initial_state::<N>()?,
        )
        .with_end_stops(self.end_stops_rad::<N>()))
    }

    /// The arm's end stops per joint (rad, m): the URDF's position limits,
    /// none (infinite) for a joint without them. The simulated plant stops
    /// its joints there; the safety layer's position limits may be tighter.
    pub fn end_stops_rad<const N: usize>(&self) -> [[f64; 2]; N] {
        std::array::from_fn(|i| {
            self.arm.joints[i]
                .limits
                .position
                .map_or([f64::NEG_INFINITY, f64::INFINITY], |(lo, hi)| [lo, hi])
        })
    }

    /// The same scenario with another law kind and model mass scale (for a
    /// comparison), checked again.
    pub fn with_law_and_mass_scale(
        &self,
        kind: ArmLawKind,
        mass_scale: f64,
    ) -> Result<Self, SettingsError> {
        let mut config = self.config.clone();
        config.law.kind = kind;
        config.controller_model.mass_scale = mass_scale;
        let mut copy = self.clone();
        copy.config = config;
        copy.law.kind = kind;
        check_scale("controller_model.mass_scale", mass_scale)?;
        copy.model_error.mass_scale = mass_scale;
        dispatch(&copy, Check)??;
        Ok(copy)
    }
}

/// Code generic over the joint count, run by [`dispatch`] with the
/// scenario's N.
pub trait WithJointCount {
    /// What the visitor returns.
    type Output;
    /// Runs with `N` = the scenario's joint count.
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>;
}

/// Calls `visitor` with the scenario's joint count as the const N (each of
/// [`SUPPORTED_JOINT_COUNTS`]); an error only for a count outside them,
/// which [`ArmScenario::new`] has already refused.
pub fn dispatch<V: WithJointCount>(
    scenario: &ArmScenario,
    visitor: V,
) -> Result<V::Output, SettingsError> {
    match scenario.joint_count {
        2 => Ok(visitor.run::<2>(scenario)),
        3 => Ok(visitor.run::<3>(scenario)),
        6 => Ok(visitor.run::<6>(scenario)),
        7 => Ok(visitor.run::<7>(scenario)),
        n => Err(invalid(
            "robot.urdf",
            format!("arm scenarios run {SUPPORTED_JOINT_COUNTS:?} joints, not {n}"),
        )),
    }
}

/// Refuses a path that leaves the arm's reach or its joint limits
/// ([`super::reach`]), sampled at every control step of the run.
struct Reach;

impl WithJointCount for Reach {
    type Output = Result<(), SettingsError>;
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        super::reach::check_reach(scenario, &scenario.path::<N>()?)
    }
}

/// The start posture and rates (rad, m; rad/s, m/s) of `[start]`: `q_rad`
/// itself, or the posture inverse kinematics finds for `tip_offset_m`
/// (inside the URDF's and the safety layer's position limits); the rates
/// `qd_rad_s`, zero, or the path's (`motion`), inside the velocity limits.
struct StartState;

impl WithJointCount for StartState {
    type Output = Result<(Vec<f64>, Vec<f64>), SettingsError>;
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        let start = &scenario.config.start;
        if start.tip_offset_m.is_none() && start.motion.is_none() {
            return Ok((start.q_rad.clone(), scenario.start_qd.clone()));
        }
        let offset = start.tip_offset_m.as_ref().map(|o| match o.as_slice() {
            &[x, y] => Vector3::new(x, y, 0.0),
            o => Vector3::new(o[0], o[1], o[2]),
        });
        let end_stops = scenario.end_stops_rad::<N>();
        let limits: [[f64; 2]; N] = std::array::from_fn(|i| {
            let [lo, hi] = scenario.safety.joint_position_limits_rad[i];
            [lo.max(end_stops[i][0]), hi.min(end_stops[i][1])]
        });
        let field = if offset.is_some() {
            "start.tip_offset_m"
        } else {
            "start.motion"
        };
        let state = start_state(
            &scenario.true_chain::<N>()?,
            &scenario.path::<N>()?,
            scenario.task::<N>()?,
            &scenario.placement_posture::<N>()?,
            offset,
            start.motion == Some(StartMotion::WithPath),
            &limits,
            &scenario.law.damping,
        )
        .map_err(|e| invalid(field, e.to_string()))?;
        for (i, (qd, limit)) in state
            .qd
            .iter()
            .zip(&scenario.safety.joint_velocity_limit_rad_s)
            .enumerate()
        {
            if qd.is_nan() || qd.abs() > *limit {
                return Err(invalid(
                    "start.motion",
                    format!(
                        "with-path needs joint {} at {qd:.4} rad/s, beyond its velocity limit {limit}",
                        i + 1
                    ),
                ));
            }
        }
        let qd = match start.motion {
            None => scenario.start_qd.clone(),
            Some(_) => state.qd.iter().copied().collect(),
        };
        Ok((state.q.iter().copied().collect(), qd))
    }
}

/// Builds the controller and the plant once (every check that needs the
/// chain) and returns the path's duration (s).
struct Check;

impl WithJointCount for Check {
    type Output = Result<f64, SettingsError>;
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        scenario.make_plant::<N>()?;
        scenario.make_controller::<N>()?;
        Ok(scenario.path::<N>()?.duration_s())
    }
}
