//! The arm scenario file as serde reads it: every table and key, their
//! defaults, and nothing checked beyond their types.

use super::*;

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
/// weights and solver, the core's own settings type.
pub type ArmMpcConfig = ArmMpcWeights;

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
        crate::config::parse_toml(text)
    }
}
