//! Live parameters: a scenario key (`law.kv`, `law.pd_optimal.horizon_s`,
//! `safety.damping_nm_s_rad`, …) read or changed on a running controller,
//! the new value checked exactly as the same value in a `--config` file
//! would be (parsed as TOML into the scenario, then [`Scenario::new`] for
//! the SCARA, [`ArmScenario::new`] for an arm: [`ArmParameters`]).
//!
//! Everything here allocates; it runs on the control thread, never in the
//! cycle. The loop only receives the checked law and safety settings
//! ([`LiveChange`]).

use super::core::{LiveChange, LoopSafety};
use crate::config::arm::{ArmConfig, ArmSafetyConfig, PerAxis};
use crate::config::{ArmScenario, Config, Scenario};
use pointwise_core::control::{ArmLawKind, MAX_TASK_DIMENSION};
use serde::{de::DeserializeOwned, Serialize};

/// The `[safety]` keys that may change while the controller runs; the
/// others (timeouts, recovery) shape the supervisor and the plant's
/// watchdog at start and are refused.
pub const LIVE_SAFETY_KEYS: [&str; 6] = [
    "safety.safe_action",
    "safety.damping_nm_s_rad",
    "safety.hold_frequency_rad_s",
    "safety.hold_damping_ratio",
    "safety.joint_position_limits_rad",
    "safety.joint_velocity_limit_rad_s",
];

/// Why a parameter request is refused (one line each).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ParameterError {
    /// The key names no value of the scenario.
    UnknownKey(String),
    /// The key exists but is fixed for the run.
    NotLive(String),
    /// The value is not TOML, or not of the key's type.
    BadValue {
        /// The key.
        key: String,
        /// Why.
        reason: String,
    },
    /// The value is out of range, as the config check says.
    Invalid(String),
}

impl std::fmt::Display for ParameterError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownKey(k) => write!(f, "unknown key {k:?}"),
            Self::NotLive(k) => write!(
                f,
                "{k} is fixed while the controller runs (live: law.*, {})",
                LIVE_SAFETY_KEYS.join(", ")
            ),
            Self::BadValue { key, reason } => write!(f, "{key}: {reason}"),
            Self::Invalid(m) => write!(f, "invalid value: {m}"),
        }
    }
}

impl std::error::Error for ParameterError {}

/// True when `key` may change while the controller runs.
pub fn is_live(key: &str) -> bool {
    key.starts_with("law.") || LIVE_SAFETY_KEYS.contains(&key)
}

fn as_table<T: Serialize>(config: &T) -> toml::Table {
    toml::Table::try_from(config).expect("a scenario serialises to a TOML table")
}

/// The value of `key` in `config` as TOML text (`[12.0, 12.0]`, `"rmac"`,
/// or a whole table for a table's key).
pub fn get(config: &Config, key: &str) -> Result<String, ParameterError> {
    get_in(config, key)
}

/// [`get`] in any scenario format.
fn get_in<T: Serialize>(config: &T, key: &str) -> Result<String, ParameterError> {
    let table = as_table(config);
    let mut at = &toml::Value::Table(table);
    for part in key.split('.') {
        at = at
            .get(part)
            .ok_or_else(|| ParameterError::UnknownKey(key.to_owned()))?;
    }
    Ok(match at {
        toml::Value::Table(t) => toml::to_string(t).unwrap_or_default(),
        v => v.to_string(),
    })
}

/// The TOML value of `text`: any TOML value, or a bare word such as `rmac`
/// taken as a string.
fn parse_value(key: &str, text: &str) -> Result<toml::Value, ParameterError> {
    let bad = |reason: String| ParameterError::BadValue {
        key: key.to_owned(),
        reason,
    };
    if text.contains('\n') {
        return Err(bad("a value is one line".into()));
    }
    match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut t) => Ok(t.remove("v").expect("parsed key")),
        Err(_)
            if !text.is_empty()
                && text
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') =>
        {
            Ok(toml::Value::String(text.to_owned()))
        }
        Err(_) => Err(bad(format!("{text:?} is not a TOML value"))),
    }
}

/// `config` with `key` set to the TOML value `text`, checked like a config
/// file: the key must exist (or be an optional key of an existing table),
/// be live, and the resulting scenario must validate.
pub fn set(config: &Config, key: &str, text: &str) -> Result<Config, ParameterError> {
    let candidate = set_in(config, key, text)?;
    Scenario::new(candidate.clone()).map_err(|e| ParameterError::Invalid(e.to_string()))?;
    Ok(candidate)
}

/// `config` with `key` set to `text`, in any scenario format: the key must
/// exist (or be an optional key of an existing table), the value be of its
/// type and the key live. Not yet checked as a scenario.
fn set_in<T: Serialize + DeserializeOwned>(
    config: &T,
    key: &str,
    text: &str,
) -> Result<T, ParameterError> {
    let mut root = toml::Value::Table(as_table(config));
    let parts: Vec<&str> = key.split('.').collect();
    let unknown = || ParameterError::UnknownKey(key.to_owned());
    if parts.iter().any(|p| p.is_empty()) {
        return Err(unknown());
    }
    let (leaf, tables) = parts.split_last().ok_or_else(unknown)?;
    let mut at = &mut root;
    for part in tables {
        at = at
            .get_mut(*part)
            .filter(|v| v.is_table())
            .ok_or_else(unknown)?;
    }
    let table = at.as_table_mut().ok_or_else(unknown)?;
    if table.get(*leaf).is_some_and(|v| v.is_table()) {
        return Err(ParameterError::BadValue {
            key: key.to_owned(),
            reason: "is a table: set one of its keys".into(),
        });
    }
    let existed = table.contains_key(*leaf);
    let value = parse_value(key, text)?;
    table.insert((*leaf).to_owned(), value);
    let candidate: T = root.try_into().map_err(|e: toml::de::Error| {
        let m = e.message().replace('\n', " ");
        if existed {
            ParameterError::BadValue {
                key: key.to_owned(),
                reason: m,
            }
        } else {
            unknown()
        }
    })?;
    if !is_live(key) {
        return Err(ParameterError::NotLive(key.to_owned()));
    }
    Ok(candidate)
}

/// The live parameters of an arm scenario's controller: the scenario it
/// runs and its configuration with every live value resolved (per-axis
/// values as arrays of the task's m or the arm's N, the safety limits and
/// safe action as the scenario resolved them), so that `get` shows what
/// runs. The live keys are the SCARA's: `law.*` and [`LIVE_SAFETY_KEYS`].
#[derive(Debug, Clone)]
pub struct ArmParameters {
    scenario: ArmScenario,
    live: ArmConfig,
}

/// The `[safety]` keys of [`LIVE_SAFETY_KEYS`] (without `safety.`).
fn live_safety_table(safety: &ArmSafetyConfig) -> toml::Table {
    let mut table = as_table(safety);
    table.retain(|k, _| LIVE_SAFETY_KEYS.contains(&format!("safety.{k}").as_str()));
    table
}

impl ArmParameters {
    /// The parameters of `scenario` as it starts.
    pub fn new(scenario: ArmScenario) -> Self {
        let mut live = scenario.config.clone();
        let m = scenario.task_dimension();
        let law = &scenario.law;
        let each = |v: &[f64; MAX_TASK_DIMENSION]| PerAxis::Each(v[..m].to_vec());
        live.law.kv_per_s = each(&law.kv_per_s);
        live.law.kp_per_s2 = each(&law.kp_per_s2);
        live.law.q_weights = each(&law.q_weights);
        let safety = &scenario.safety;
        live.safety.safe_action = Some(safety.common.safe_action);
        live.safety.damping_nm_s_rad = PerAxis::Each(safety.damping_nm_s_rad.clone());
        live.safety.joint_position_limits_rad = Some(safety.joint_position_limits_rad.clone());
        live.safety.joint_velocity_limit_rad_s =
            Some(PerAxis::Each(safety.joint_velocity_limit_rad_s.clone()));
        Self { scenario, live }
    }

    /// The value of `key` as TOML text (as [`get`]).
    pub fn get(&self, key: &str) -> Result<String, ParameterError> {
        get_in(&self.live, key)
    }

    /// Every live key with its value, as TOML: the `[law]` table and the
    /// live keys of `[safety]` (a file's tables, which `--config` reads).
    pub fn dump(&self) -> String {
        let mut table = toml::Table::new();
        table.insert("law".into(), toml::Value::Table(as_table(&self.live.law)));
        table.insert(
            "safety".into(),
            toml::Value::Table(live_safety_table(&self.live.safety)),
        );
        toml::to_string(&table).unwrap_or_default()
    }

    /// The parameters with `key` set to the TOML value `text`, checked as
    /// the scenario file would be: the key live and of its type, then the
    /// whole scenario validated again by [`ArmScenario::new`] (the URDF
    /// read again from where the running scenario found it).
    pub fn set(&self, key: &str, text: &str) -> Result<Self, ParameterError> {
        let mut candidate = set_in(&self.live, key, text)?;
        let as_written =
            std::mem::replace(&mut candidate.robot.urdf, self.scenario.urdf_path.clone());
        // The URDF's path is the resolved one: relative to nothing.
        let mut scenario = ArmScenario::new(candidate, std::path::Path::new(""))
            .map_err(|e| ParameterError::Invalid(e.to_string()))?;
        scenario.config.robot.urdf = as_written;
        Ok(Self::new(scenario))
    }

    /// The law's kind named `name` for a switch, or why not (one line).
    pub fn law_named(name: &str) -> Result<ArmLawKind, String> {
        let names: Vec<&str> = ArmLawKind::ALL.iter().map(|k| k.name()).collect();
        ArmLawKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| format!("unknown law {name:?} (an arm runs {})", names.join(", ")))
    }

    /// The name of the law the parameters run.
    pub fn law_name(&self) -> &'static str {
        self.scenario.law.kind.name()
    }

    /// What the loop applies to run these parameters.
    pub fn change(&self) -> LiveChange {
        LiveChange {
            law: self.scenario.law,
            safety: LoopSafety::arm(&self.scenario.safety),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::LawKind;

    #[test]
    fn a_live_key_is_set_and_read_back_as_toml() {
        let c = Config::default();
        let n = set(&c, "law.kv", "[50, 60.5]").unwrap();
        assert_eq!(n.law.kv, [50.0, 60.5]);
        assert_eq!(get(&n, "law.kv").unwrap(), "[50.0, 60.5]");
        let n = set(&n, "law.kind", "rmac").unwrap();
        assert_eq!(n.law.kind, LawKind::Rmac);
        let n = set(&n, "law.pd_optimal.horizon_s", "0.01").unwrap();
        assert_eq!(n.law.pd_optimal.horizon_s, 0.01);
        let n = set(&n, "safety.damping_nm_s_rad", "[1.0, 0.5]").unwrap();
        assert_eq!(n.safety.damping_nm_s_rad, [1.0, 0.5]);
        // An optional key that the default leaves out.
        let n = set(
            &n,
            "law.pd_optimal.torque_rate_limit_nm_s",
            "[900.0, 900.0]",
        )
        .unwrap();
        assert_eq!(
            n.law.pd_optimal.torque_rate_limit_nm_s,
            Some([900.0, 900.0])
        );
        assert!(get(&n, "law.qp").unwrap().contains("max_sweeps = 1000"));
    }

    #[test]
    fn refusals_name_the_key_and_the_reason_like_the_config_check() {
        let c = Config::default();
        let e = set(&c, "law.kv", "[nan, 1.0]").unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid value: law.kv[0]: NaN must be a finite number >= 0"
        );
        let e = set(&c, "law.kv", "[-1.0, 1.0]").unwrap_err();
        assert!(e.to_string().starts_with("invalid value: law.kv[0]"), "{e}");
        assert_eq!(
            set(&c, "law.kvv", "1").unwrap_err(),
            ParameterError::UnknownKey("law.kvv".into())
        );
        assert_eq!(
            set(&c, "nothing.here", "1").unwrap_err(),
            ParameterError::UnknownKey("nothing.here".into())
        );
        assert!(matches!(
            set(&c, "law.kv", "[1.0]").unwrap_err(),
            ParameterError::BadValue { .. }
        ));
        assert!(matches!(
            set(&c, "law.kv", "\"x\"").unwrap_err(),
            ParameterError::BadValue { .. }
        ));
        assert!(matches!(
            set(&c, "law.kind", "bogus").unwrap_err(),
            ParameterError::BadValue { .. }
        ));
        assert!(matches!(
            set(&c, "law.qp", "1").unwrap_err(),
            ParameterError::BadValue { .. }
        ));
        assert_eq!(
            set(&c, "timing.control_period_s", "0.002").unwrap_err(),
            ParameterError::NotLive("timing.control_period_s".into())
        );
        assert_eq!(
            set(&c, "safety.state_timeout_periods", "5").unwrap_err(),
            ParameterError::NotLive("safety.state_timeout_periods".into())
        );
        assert!(matches!(
            set(&c, "law.kv", "[1,\n2]").unwrap_err(),
            ParameterError::BadValue { .. }
        ));
        assert_eq!(
            get(&c, "law.nope").unwrap_err(),
            ParameterError::UnknownKey("law.nope".into())
        );
    }

    #[test]
    fn a_limit_that_excludes_the_start_is_refused() {
        let c = Config::default();
        let e = set(
            &c,
            "safety.joint_position_limits_rad",
            "[[-0.1, 0.1], [-3.0, 3.0]]",
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("safety.joint_position_limits_rad"),
            "{e}"
        );
    }

    fn ur5() -> ArmParameters {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/ur5.toml");
        ArmParameters::new(ArmScenario::load(&path).unwrap())
    }

    #[test]
    fn an_arm_s_live_keys_are_resolved_set_and_sent_padded() {
        let p = ur5();
        assert_eq!(p.get("law.kv_per_s").unwrap(), "[40.0, 40.0, 40.0]");
        assert_eq!(
            p.get("safety.damping_nm_s_rad").unwrap(),
            "[0.5, 0.5, 0.5, 0.5, 0.5, 0.5]"
        );
        assert_eq!(p.get("safety.safe_action").unwrap(), "\"hold\"");
        let dump: toml::Table = p.dump().parse().unwrap();
        assert_eq!(dump.len(), 2, "[law] and [safety]");
        assert_eq!(
            dump["safety"].as_table().unwrap().len(),
            LIVE_SAFETY_KEYS.len()
        );
        let n = p.set("law.horizon_s", "0.01").unwrap();
        let n = n.set("law.kind", "pointwise-optimal").unwrap();
        let n = n
            .set("safety.damping_nm_s_rad", "[1, 2, 3, 4, 5, 6]")
            .unwrap();
        assert_eq!(n.get("law.horizon_s").unwrap(), "0.01");
        assert_eq!(n.law_name(), "pointwise-optimal");
        let LiveChange { law, safety } = n.change();
        assert_eq!(law.pd_horizon_s, 0.01);
        assert_eq!(law.kind, ArmLawKind::PointwiseOptimal);
        assert_eq!(
            safety.damping_nm_s_rad,
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0, 0.0]
        );
        assert_eq!(safety.first::<6>().damping_nm_s_rad[5], 6.0);
        // The running parameters stay as they were.
        assert_eq!(p.get("law.horizon_s").unwrap(), "0.005");
    }

    #[test]
    fn an_arm_s_refusals_name_the_key_like_its_file_check() {
        let p = ur5();
        let e = |key: &str, value: &str| p.set(key, value).unwrap_err().to_string();
        assert_eq!(
            e("law.horizon_s", "0"),
            "invalid value: law.horizon_s: 0.0 must be a finite number > 0"
        );
        assert!(e("law.target_overdrive", "0.5").contains("law.target_overdrive"));
        assert!(e("law.q_weights", "[1.0, 1.0]").starts_with("invalid value: law.q_weights"));
        assert!(
            e("safety.joint_velocity_limit_rad_s", "-1").contains("joint_velocity_limit_rad_s[0]")
        );
        assert_eq!(e("law.kv", "1"), "unknown key \"law.kv\"");
        assert!(e("robot.name", "arm2").starts_with("robot.name is fixed"));
        assert!(e("safety.state_timeout_periods", "5").contains("fixed"));
        assert_eq!(ArmParameters::law_named("mpc"), Ok(ArmLawKind::Mpc));
        assert!(ArmParameters::law_named("bogus")
            .unwrap_err()
            .starts_with("unknown law"));
        assert_eq!(ArmParameters::law_named("rmac"), Ok(ArmLawKind::Rmac));
    }
}
