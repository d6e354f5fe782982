//! Scenario configuration: TOML files in `config/`, parsed with serde (unknown
//! keys rejected) and validated once, before anything starts, into a
//! [`Scenario`] of ready-to-run parts. Every error is one line naming the field.

pub mod arm;
mod arm_model;
mod reach;
mod scenario;

pub use arm::{dispatch, ArmConfig, ArmScenario, WithJointCount};
pub use scenario::{Scenario, ScenarioError};

pub use pointwise_core::identification::{IdentificationMethod, IdentificationSettings};
pub use pointwise_core::law::LawSettings;
use pointwise_core::model::{Elbow, ScaraParams};
pub use pointwise_core::plant::PlantEffects;
use pointwise_core::settings::{non_negative, positive, SettingsError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The whole configuration of a run: arm, controller, path, law, timing, plant, IPC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Robot identity (service namespace).
    pub robot: RobotConfig,
    /// The true arm, integrated by the plant.
    pub arm: ScaraParams,
    /// The controller's model of the arm.
    pub controller_model: ModelConfig,
    /// Actuator and joint limits.
    pub limits: LimitsConfig,
    /// The desired tip path.
    pub path: PathConfig,
    /// Where and how the arm starts, relative to the path's start.
    pub start: StartConfig,
    /// When a run counts as having lost the path.
    pub tracking: TrackingSettings,
    /// The control law.
    pub law: LawSettings,
    /// Online identification of the controller model's masses (off by default).
    pub identification: IdentificationSettings,
    /// Rates and integration step.
    pub timing: TimingConfig,
    /// Non-ideal plant effects (all off in the paper scenario).
    pub plant: PlantEffects,
    /// Shared-memory transport.
    pub ipc: IpcConfig,
    /// Real-time settings of the daemons.
    pub realtime: RealtimeConfig,
    /// Watchdogs, input checks and safe actions of both daemons.
    pub safety: SafetyConfig,
}

/// Longest robot name (characters): it is part of every service name.
pub const MAX_ROBOT_NAME: usize = 64;

/// Robot identity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Robot name: services live under `pointwise/<name>/` (ASCII letters, digits, `-`, `_`).
    pub name: String,
}

impl RobotConfig {
    /// Checks the name: 1 to [`MAX_ROBOT_NAME`] ASCII letters, digits, `-` or
    /// `_`. The error quotes at most the name's first 40 characters.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let name = &self.name;
        let ok = (1..=MAX_ROBOT_NAME).contains(&name.len())
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !ok {
            let shown: String = name.chars().take(40).collect();
            let more = if name.chars().count() > 40 { "…" } else { "" };
            return Err(SettingsError::new(
                "name",
                format!(
                    "{shown:?}{more} ({} characters) must be 1 to {MAX_ROBOT_NAME} ASCII letters, digits, '-' or '_'",
                    name.chars().count()
                ),
            ));
        }
        Ok(())
    }
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            name: "scara".into(),
        }
    }
}

/// The controller's model: the true arm with every mass scaled by `mass_scale`,
/// unless a parameter is set on its own here.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Factor on every mass of the true arm (dimensionless, > 0).
    pub mass_scale: f64,
    /// Link 1 mass override (kg).
    pub m1_kg: Option<f64>,
    /// Link 2 mass override (kg).
    pub m2_kg: Option<f64>,
    /// Payload override (kg).
    pub mt_kg: Option<f64>,
    /// Link 1 length override (m).
    pub l1_m: Option<f64>,
    /// Link 2 length override (m).
    pub l2_m: Option<f64>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            mass_scale: 1.0,
            m1_kg: None,
            m2_kg: None,
            mt_kg: None,
            l1_m: None,
            l2_m: None,
        }
    }
}

/// Actuator and joint limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Torque bound per joint (N·m, >= 0): the paper's (4, 2).
    #[serde(deserialize_with = "pointwise_core::settings::exact::array")]
    pub torque_max_nm: [f64; 2],
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            torque_max_nm: [4.0, 2.0],
        }
    }
}

/// Which path, and its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")]
pub enum PathConfig {
    /// A circle at constant tip speed, counter-clockwise.
    Circle {
        /// Centre (m).
        #[serde(deserialize_with = "pointwise_core::settings::exact::array")]
        center_m: [f64; 2],
        /// Radius (m).
        radius_m: f64,
        /// Tip speed (m/s).
        speed_m_s: f64,
        /// Angle of the start point about the centre (rad).
        #[serde(default)]
        start_angle_rad: f64,
        /// Number of laps.
        laps: f64,
        /// Elbow branch of the start configuration.
        #[serde(default)]
        elbow: Elbow,
    },
    /// A straight line with a quintic time law, rest to rest.
    Line {
        /// Start point (m).
        #[serde(deserialize_with = "pointwise_core::settings::exact::array")]
        start_m: [f64; 2],
        /// End point (m).
        #[serde(deserialize_with = "pointwise_core::settings::exact::array")]
        end_m: [f64; 2],
        /// Travel time (s).
        duration_s: f64,
        /// Elbow branch of the start configuration.
        #[serde(default)]
        elbow: Elbow,
    },
}

impl Default for PathConfig {
    fn default() -> Self {
        Self::Circle {
            center_m: [0.45, 0.13],
            radius_m: 0.03,
            speed_m_s: 0.1902,
            start_angle_rad: 0.0,
            laps: 2.0,
            elbow: Elbow::Positive,
        }
    }
}

/// How the arm moves at t = 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum StartMotion {
    /// Joint rates zero (the paper's start: the path's start velocity is an
    /// initial velocity error).
    #[default]
    AtRest,
    /// Joint rates that give the tip the path's start velocity, J(q0)^-1 xdot_d(0).
    WithPath,
}

/// The initial state of the arm (the `[start]` table), used by `sim`,
/// `launch`, `plant-sim` and every simulator that reads the resolved
/// scenario's `initial_state`. The default is the paper's start: at rest on
/// the path's start point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct StartConfig {
    /// Offset of the tip from the path's start point, x and y in the base
    /// frame (m); default (0, 0).
    #[serde(deserialize_with = "pointwise_core::settings::exact::array")]
    pub tip_offset_m: [f64; 2],
    /// At rest (default) or moving with the path.
    pub motion: StartMotion,
}

/// Rates and integration step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingConfig {
    /// Control period T (s); default 1 ms.
    pub control_period_s: f64,
    /// Plant RK4 step (s); must divide the control period; default 0.1 ms.
    pub plant_step_s: f64,
    /// Run length (s); default: the path's duration.
    pub duration_s: Option<f64>,
}

impl TimingConfig {
    /// Checks the period and the plant step, and returns the number of plant
    /// steps per control period: the step must divide the period a whole
    /// number of times (at most 1e6). The duration is checked against the
    /// path by the scenario.
    pub fn validate(&self) -> Result<u32, SettingsError> {
        let control_period_s = positive("control_period_s", self.control_period_s)?;
        let plant_step_s = positive("plant_step_s", self.plant_step_s)?;
        let ratio = control_period_s / plant_step_s;
        let substeps = ratio.round();
        if !(substeps >= 1.0 && (ratio - substeps).abs() <= 1e-9 * ratio && substeps <= 1e6) {
            return Err(SettingsError::new(
                "plant_step_s",
                format!(
                    "{plant_step_s:?} s must divide timing.control_period_s = {control_period_s:?} s a whole number of times"
                ),
            ));
        }
        Ok(substeps as u32)
    }
}

impl Default for TimingConfig {
    fn default() -> Self {
        Self {
            control_period_s: 0.001,
            plant_step_s: 0.0001,
            duration_s: None,
        }
    }
}

/// Who paces the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Each process keeps its own rate on the wall clock.
    #[default]
    Realtime,
    /// The plant waits for the answer to each state: deterministic, as fast as the CPU allows.
    Lockstep,
}

impl ClockMode {
    /// The name used in config files and reports (`realtime`, `lockstep`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Realtime => "realtime",
            Self::Lockstep => "lockstep",
        }
    }
}

impl std::fmt::Display for ClockMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

pub use crate::ipc::WaitMode;
pub use pointwise_core::control::safety::{FaultRecovery, SafeAction, SafetyConfig};
pub use pointwise_core::control::tracking::TrackingSettings;

/// Shared-memory transport settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// Prefix before `pointwise/<robot>/...` (tests use a unique one).
    pub prefix: String,
    /// Clock mode.
    pub clock: ClockMode,
    /// Wait mode.
    pub wait: WaitMode,
}

impl IpcConfig {
    /// Checks the prefix: ASCII letters, digits, `-`, `_`, `/` and `.` only.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if !self
            .prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_/.".contains(c))
        {
            return Err(SettingsError::new(
                "prefix",
                "may hold only ASCII letters, digits, '-', '_', '/' and '.'",
            ));
        }
        Ok(())
    }
}

/// Real-time settings of the daemons; each falls back with one warning if refused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// CPU core of the controller (None: not pinned).
    pub controller_core: Option<usize>,
    /// CPU core of the plant (None: not pinned).
    pub plant_core: Option<usize>,
    /// SCHED_FIFO priority 1..=99; 0 keeps the normal scheduler.
    pub fifo_priority: u8,
    /// Lock all memory (mlockall) to avoid page faults.
    pub lock_memory: bool,
    /// Spin this long before each deadline instead of sleeping (s); 0 = sleep
    /// only. Default 200 us: on the 2-core VM this was measured on, a sleeping
    /// thread wakes 50-150 us late, and the spin must cover that.
    pub spin_finish_s: f64,
}

impl RealtimeConfig {
    /// Checks the FIFO priority (0 or 1..=99) and that the spin before each
    /// deadline is >= 0 and shorter than the control period (s).
    pub fn validate(&self, control_period_s: f64) -> Result<(), SettingsError> {
        if self.fifo_priority > 99 {
            return Err(SettingsError::new(
                "fifo_priority",
                format!("{} must be 0 (off) or 1..=99", self.fifo_priority),
            ));
        }
        let spin = non_negative("spin_finish_s", self.spin_finish_s)?;
        if spin >= control_period_s {
            return Err(SettingsError::new(
                "spin_finish_s",
                format!("{spin} s must be shorter than the control period {control_period_s} s"),
            ));
        }
        Ok(())
    }
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            controller_core: Some(1),
            plant_core: Some(0),
            fifo_priority: 80,
            lock_memory: true,
            spin_finish_s: 200e-6,
        }
    }
}

/// A configuration that could not be read or is invalid.
#[derive(Debug)]
pub enum ConfigError {
    /// The file could not be read.
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML is malformed or has an unknown key.
    Parse {
        /// The file.
        path: PathBuf,
        /// Parser message, on one line.
        message: String,
    },
    /// A value is out of range.
    Invalid(ScenarioError),
    /// An arm scenario (`[robot] urdf = ...`) given to a build of
    /// pointwise-driver without its `urdf` feature, which reads no URDF.
    UrdfFeatureMissing {
        /// The scenario file.
        path: PathBuf,
    },
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Read { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            Self::Parse { path, message } => write!(f, "{}: {message}", path.display()),
            Self::Invalid(e) => write!(f, "invalid config: {e}"),
            Self::UrdfFeatureMissing { path } => write!(
                f,
                "{}: an arm scenario ([robot] urdf = ...), and this build of pointwise-driver lacks its `urdf` feature, which reads URDF files (depend on it with features = [\"urdf\"])",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ConfigError {}

impl From<ScenarioError> for ConfigError {
    fn from(e: ScenarioError) -> Self {
        Self::Invalid(e)
    }
}

impl Config {
    /// Reads and parses a TOML file (unknown keys are errors). Values are checked
    /// later by [`Scenario::new`].
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        if arm::is_arm_text(&text) {
            return Err(ConfigError::Parse {
                path: path.to_path_buf(),
                message: "an arm scenario ([robot] urdf = ...): this command runs the SCARA scenario format only; `pointwise sim` and `pointwise compare` run arm scenarios".into(),
            });
        }
        Self::parse(&text).map_err(|message| ConfigError::Parse {
            path: path.to_path_buf(),
            message,
        })
    }

    /// Parses TOML text; the error is the parser's message flattened to one line.
    pub fn parse(text: &str) -> Result<Self, String> {
        parse_toml(text)
    }
}

/// Parses TOML text into `T`; the error is the parser's message flattened to
/// one line, naming the line and quoting it.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, String> {
    {
        toml::from_str(text).map_err(|e| {
            let msg = e.message().to_string();
            match e.span() {
                Some(span) => {
                    let start = span.start.min(text.len());
                    let line = text[..start].matches('\n').count() + 1;
                    // Quote the line (cut short), so the error names the key.
                    let source = text.lines().nth(line - 1).unwrap_or("").trim();
                    let mut quoted: String = source.chars().take(60).collect();
                    if source.chars().count() > 60 {
                        quoted.push('…');
                    }
                    if quoted.is_empty() {
                        format!("line {line}: {msg}")
                    } else {
                        format!("line {line} ({quoted}): {msg}")
                    }
                }
                None => msg,
            }
        })
    }
}

/// A scenario of either format, as a daemon takes it from its `--config`
/// (boxed: both are large and loaded once).
#[derive(Debug, Clone)]
pub enum AnyScenario {
    /// The SCARA format (the paper's arm).
    Scara(Box<Scenario>),
    /// An arm scenario: any URDF arm.
    Arm(Box<ArmScenario>),
}

impl AnyScenario {
    /// Loads `path` — an arm scenario when its `[robot]` table names a URDF
    /// ([`arm::is_arm_file`]), else the SCARA format — or the built-in paper
    /// scenario when `None`, with `clock` (when given) in place of its
    /// `ipc.clock`; checked like any scenario. An arm scenario needs the
    /// crate's `urdf` feature ([`ConfigError::UrdfFeatureMissing`] without).
    pub fn load(path: Option<&Path>, clock: Option<ClockMode>) -> Result<Self, ConfigError> {
        if let Some(path) = path.filter(|p| arm::is_arm_file(p)) {
            let mut arm = ArmScenario::load(path)?;
            if let Some(c) = clock {
                arm.config.ipc.clock = c;
            }
            return Ok(Self::Arm(Box::new(arm)));
        }
        let mut config = match path {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        };
        if let Some(c) = clock {
            config.ipc.clock = c;
        }
        Scenario::new(config)
            .map(|s| Self::Scara(Box::new(s)))
            .map_err(ConfigError::Invalid)
    }

    /// A scenario from TOML `text` of either format, checked as
    /// [`load`](Self::load) checks a file (an arm's URDF found relative to
    /// `base_dir`): for a run's configuration kept beside its data, such as
    /// a recording's metadata. The error is one line.
    pub fn parse(text: &str, base_dir: &Path) -> Result<Self, String> {
        if arm::is_arm_text(text) {
            if !cfg!(feature = "urdf") {
                return Err("an arm scenario, and this build reads no URDF".into());
            }
            let config = ArmConfig::parse(text)?;
            return ArmScenario::new(config, base_dir)
                .map(|a| Self::Arm(Box::new(a)))
                .map_err(|e| e.to_string());
        }
        Scenario::new(Config::parse(text)?)
            .map(|s| Self::Scara(Box::new(s)))
            .map_err(|e| e.to_string())
    }

    /// The torque bound of every joint (N·m, N).
    pub fn torque_max_nm(&self) -> Vec<f64> {
        match self {
            Self::Scara(s) => s.config.limits.torque_max_nm.to_vec(),
            Self::Arm(a) => a.torque_max_nm.clone(),
        }
    }

    /// The name of the law the scenario starts with (`pd-optimal`, ...).
    pub fn law_name(&self) -> &'static str {
        match self {
            Self::Scara(s) => s.config.law.kind.name(),
            Self::Arm(a) => a.config.law.kind.name(),
        }
    }

    /// The task's name: `joint`, `planar-tip` (the SCARA's),
    /// `tip-position` or `pose`.
    pub fn task_name(&self) -> &'static str {
        match self {
            Self::Scara(_) => "planar-tip",
            Self::Arm(a) => a.config.task.kind.name(),
        }
    }
}

#[cfg(test)]
mod tests;
