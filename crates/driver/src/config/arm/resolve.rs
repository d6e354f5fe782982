//! From the file to an [`ArmScenario`]: every value checked (an error
//! names its field) and resolved per joint, then everything that needs the
//! chain checked by building it once.

use super::*;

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

    /// Validates `config` (its URDF relative to `base_dir`) and resolves it,
    /// in the order of the steps below: the robot and its URDF, the bound,
    /// the start, the law, the plant and the other tables, then what needs
    /// the chain (the start posture, the controller and plant built once,
    /// the run's length and the path's reach).
    pub fn new(config: ArmConfig, base_dir: &Path) -> Result<Self, SettingsError> {
        let (urdf_path, arm) = read_robot(&config, base_dir)?;
        let n = arm.joints.len();
        let torque_max_nm = torque_bounds(&config, &arm)?;
        let start_qd = check_start(&config, &arm)?;
        let mut law = config
            .law
            .choice(
                n,
                task_dimension(config.task.kind, n),
                config.timing.control_period_s,
            )
            .map_err(|e| e.within("law"))?;
        let substeps = config.timing.validate().map_err(|e| e.within("timing"))?;
        let model_error = config.controller_model.resolve(n)?;
        let plant_effects = config.plant.resolve(n)?;
        check_daemon_tables(&config)?;
        let control_period_s = config.timing.control_period_s;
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
        let start_q = config.start.q_rad.clone();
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
        (scenario.start_q, scenario.start_qd) = dispatch(&scenario, StartState)??;
        // Everything that needs the chain (the path's placement, the
        // controller's checks, the plant's effects) by building them once.
        let path_duration_s = dispatch(&scenario, Check)??;
        scenario.steps = run_steps(
            scenario.config.timing.duration_s,
            path_duration_s,
            control_period_s,
        )?;
        // A path the arm certainly cannot follow, at its first such step.
        dispatch(&scenario, Reach)??;
        Ok(scenario)
    }
}

/// The `[robot]` table checked and its URDF read: the file's path and the
/// arm, refused unless its joint count is one the core is built for.
fn read_robot(config: &ArmConfig, base_dir: &Path) -> Result<(PathBuf, Arm), SettingsError> {
    crate::config::RobotConfig {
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
    Ok((urdf_path, arm))
}

/// The torque bound per joint (N·m, N): `[limits] torque_max_nm`, or each
/// joint's URDF effort limit; each finite, > 0 and at most
/// [`MAX_TORQUE_NM`].
fn torque_bounds(config: &ArmConfig, arm: &Arm) -> Result<Vec<f64>, SettingsError> {
    let n = arm.joints.len();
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
    Ok(torque_max_nm)
}

/// The `[start]` table checked against the arm (a posture per joint within
/// its URDF limits, finite rates, a tip offset the task can take); returns
/// the start rates per joint (rad/s, m/s).
fn check_start(config: &ArmConfig, arm: &Arm) -> Result<Vec<f64>, SettingsError> {
    let n = arm.joints.len();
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
    Ok(start_qd)
}

/// The task dimension m of `kind` on an arm of `n` joints.
pub(super) fn task_dimension(kind: ArmTaskName, n: usize) -> usize {
    match kind {
        ArmTaskName::Joint => n,
        ArmTaskName::PlanarTip => 2,
        ArmTaskName::TipPosition => 3,
        ArmTaskName::Pose => 6,
    }
}

/// The tables only the daemons and the verdict read: `[tracking]`,
/// `[identification]`, `[ipc]` and `[realtime]`.
fn check_daemon_tables(config: &ArmConfig) -> Result<(), SettingsError> {
    config
        .tracking
        .validate()
        .map_err(|e| e.within("tracking"))?;
    config
        .identification
        .validate()
        .map_err(|e| e.within("identification"))?;
    config.ipc.validate().map_err(|e| e.within("ipc"))?;
    config
        .realtime
        .validate(config.timing.control_period_s)
        .map_err(|e| e.within("realtime"))
}

/// The run's control steps: `timing.duration_s` if given, else the path's
/// `path_duration_s`, over the period; 1 to [`MAX_STEPS`].
fn run_steps(
    duration_s: Option<f64>,
    path_duration_s: f64,
    control_period_s: f64,
) -> Result<u64, SettingsError> {
    let (duration_s, field) = match duration_s {
        Some(d) => (positive("timing.duration_s", d)?, "timing.duration_s"),
        None => (path_duration_s, "path"),
    };
    let steps = (duration_s / control_period_s + 1e-9).floor();
    if !(steps >= 1.0 && steps <= MAX_STEPS as f64) {
        return Err(invalid(
            field,
            format!("a run of {duration_s:?} s gives {steps:?} control steps; a run has 1 to {MAX_STEPS}"),
        ));
    }
    Ok(steps as u64)
}

impl ArmPlantConfig {
    /// The `[plant]` table resolved to one value per joint of `n`.
    fn resolve(&self, n: usize) -> Result<ArmPlantEffectsPerJoint, SettingsError> {
        let payload = resolve_payload(self.payload.as_ref(), "plant.payload")?;
        Ok(ArmPlantEffectsPerJoint {
            viscous_friction_nm_s_rad: self
                .viscous_friction_nm_s_rad
                .resolve("plant.viscous_friction_nm_s_rad", n)?,
            coulomb_friction_nm: self
                .coulomb_friction_nm
                .resolve("plant.coulomb_friction_nm", n)?,
            encoder_resolution_rad: self
                .encoder_resolution_rad
                .resolve("plant.encoder_resolution_rad", n)?,
            position_noise_rad: self
                .position_noise_rad
                .resolve("plant.position_noise_rad", n)?,
            velocity_noise_rad_s: self
                .velocity_noise_rad_s
                .resolve("plant.velocity_noise_rad_s", n)?,
            noise_seed: self.noise_seed,
            payload: payload.unwrap_or_default(),
            has_payload: payload.is_some(),
        })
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
        self.mpc.validate().map_err(|e| e.within("mpc"))?;
        let mpc = ArmMpcChoice {
            weights: self.mpc,
            ..ArmMpcChoice::default()
        };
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

/// Refuses a path that leaves the arm's reach or its joint limits
/// ([`crate::config::reach`]), sampled at every control step of the run.
pub(super) struct Reach;

impl WithJointCount for Reach {
    type Output = Result<(), SettingsError>;
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        crate::config::reach::check_reach(scenario, &scenario.path::<N>()?)
    }
}

/// The start posture and rates (rad, m; rad/s, m/s) of `[start]`: `q_rad`
/// itself, or the posture inverse kinematics finds for `tip_offset_m`
/// (inside the URDF's and the safety layer's position limits); the rates
/// `qd_rad_s`, zero, or the path's (`motion`), inside the velocity limits.
pub(super) struct StartState;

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
pub(super) struct Check;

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
