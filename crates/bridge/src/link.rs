//! The Zenoh session of a bridge or a remote tool: peer mode, the endpoints
//! given on the command line (or in a Zenoh configuration file), multicast
//! scouting off whenever endpoints are given, and the rule that the control
//! service goes on the network only behind access control or TLS.

use std::fmt;
use std::path::PathBuf;
use std::time::Duration;
use zenoh::{Config, Session, Wait};

/// Where a session listens and whom it connects to.
#[derive(Debug, Clone, Default)]
pub struct LinkOptions {
    /// A Zenoh configuration file (JSON5) to start from (access control,
    /// TLS certificates, ...); the options below are applied on top.
    pub zenoh_config: Option<PathBuf>,
    /// Endpoints to listen on (`tcp/ADDR:PORT` or `tls/ADDR:PORT`).
    pub listen: Vec<String>,
    /// Endpoints to connect to (`tcp/ADDR:PORT` or `tls/ADDR:PORT`).
    pub connect: Vec<String>,
}

/// A link that cannot be set up.
#[derive(Debug)]
pub enum LinkError {
    /// The Zenoh configuration file could not be read or is not valid.
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// Zenoh's reason.
        reason: String,
    },
    /// An endpoint is not `tcp/HOST:PORT` or `tls/HOST:PORT`.
    Endpoint {
        /// The endpoint as given.
        endpoint: String,
    },
    /// Neither an endpoint nor a configuration file was given.
    NoEndpoint,
    /// Zenoh refused a setting.
    Setting {
        /// The setting's key.
        key: &'static str,
        /// Zenoh's reason.
        reason: String,
    },
    /// The session did not open (e.g. the listen address is in use).
    Open(String),
    /// `--allow-control` without access control or TLS.
    ControlUnprotected,
    /// Declaring a publisher, subscriber or queryable failed.
    Declare {
        /// The key expression.
        key: String,
        /// Zenoh's reason.
        reason: String,
    },
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ConfigFile { path, reason } => {
                write!(f, "cannot use Zenoh config {}: {reason}", path.display())
            }
            Self::Endpoint { endpoint } => write!(
                f,
                "endpoint {endpoint:?} must be tcp/HOST:PORT or tls/HOST:PORT"
            ),
            Self::NoEndpoint => write!(
                f,
                "give --listen tcp/ADDR:PORT, --connect tcp/ADDR:PORT or --zenoh-config FILE"
            ),
            Self::Setting { key, reason } => write!(f, "Zenoh setting {key}: {reason}"),
            Self::Open(reason) => write!(f, "cannot open the Zenoh session: {reason}"),
            Self::ControlUnprotected => write!(
                f,
                "--allow-control needs Zenoh access control (access_control.enabled = true) or TLS on every endpoint (tls/...) in --zenoh-config; refusing to expose the control service unprotected"
            ),
            Self::Declare { key, reason } => write!(f, "cannot declare {key}: {reason}"),
        }
    }
}

impl std::error::Error for LinkError {}

/// Checks one endpoint: `tcp/` or `tls/`, then `HOST:PORT` with a port.
pub fn check_endpoint(endpoint: &str) -> Result<(), LinkError> {
    let rest = endpoint
        .strip_prefix("tcp/")
        .or_else(|| endpoint.strip_prefix("tls/"));
    let ok = rest.is_some_and(|r| {
        // Drop Zenoh's `?metadata` / `#config` suffixes before the check.
        let addr = r.split(['?', '#']).next().unwrap_or_default();
        addr.rsplit_once(':')
            .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok())
    });
    if ok {
        Ok(())
    } else {
        Err(LinkError::Endpoint {
            endpoint: endpoint.to_owned(),
        })
    }
}

fn set(config: &mut Config, key: &'static str, json5: &str) -> Result<(), LinkError> {
    config
        .insert_json5(key, json5)
        .map_err(|e| LinkError::Setting {
            key,
            reason: e.to_string(),
        })
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

/// The session's configuration: the file's (or Zenoh's defaults), then
/// peer mode, the endpoints given (replacing the file's when given), and
/// multicast scouting off when any endpoint is known. A peer keeps retrying
/// a `connect` endpoint it cannot reach or loses (every 0.2 s at first, at
/// most every 1 s) and `open` does not wait for it.
pub fn zenoh_config(options: &LinkOptions) -> Result<Config, LinkError> {
    for e in options.listen.iter().chain(&options.connect) {
        check_endpoint(e)?;
    }
    let mut config = match &options.zenoh_config {
        Some(path) => Config::from_file(path).map_err(|e| LinkError::ConfigFile {
            path: path.clone(),
            reason: e.to_string(),
        })?,
        None => {
            if options.listen.is_empty() && options.connect.is_empty() {
                return Err(LinkError::NoEndpoint);
            }
            Config::default()
        }
    };
    set(&mut config, "mode", "\"peer\"")?;
    if options.zenoh_config.is_none() || !options.listen.is_empty() {
        set(&mut config, "listen/endpoints", &json_list(&options.listen))?;
    }
    if options.zenoh_config.is_none() || !options.connect.is_empty() {
        set(
            &mut config,
            "connect/endpoints",
            &json_list(&options.connect),
        )?;
    }
    if !endpoints(&config, "listen/endpoints").is_empty()
        || !endpoints(&config, "connect/endpoints").is_empty()
    {
        set(&mut config, "scouting/multicast/enabled", "false")?;
    }
    // Connect in the background and keep retrying (peers do with Zenoh's
    // default connect timeout, "forever", and no exit on failure); do not
    // hold `open` until the first connection: every tool waits for the
    // samples it needs anyway.
    set(&mut config, "connect/exit_on_failure", "false")?;
    set(
        &mut config,
        "open/return_conditions/connect_scouted",
        "false",
    )?;
    set(
        &mut config,
        "connect/retry",
        "{ period_init_ms: 200, period_max_ms: 1000, period_increase_factor: 2 }",
    )?;
    Ok(config)
}

/// The endpoints under `key` (a list, or a per-mode map whose `peer` list
/// counts), as strings.
fn endpoints(config: &Config, key: &str) -> Vec<String> {
    let Ok(json) = config.get_json(key) else {
        return Vec::new();
    };
    let value: serde_json::Value = serde_json::from_str(&json).unwrap_or_default();
    let list = match &value {
        serde_json::Value::Object(m) => m.get("peer").cloned().unwrap_or_default(),
        v => v.clone(),
    };
    list.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|e| e.as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

/// `Ok` when the configuration protects what it would expose: access
/// control enabled, or every listen and connect endpoint TLS (at least one).
pub fn check_control_protected(config: &Config) -> Result<(), LinkError> {
    let acl = config
        .get_json("access_control/enabled")
        .is_ok_and(|v| v.trim() == "true");
    let all: Vec<String> = endpoints(config, "listen/endpoints")
        .into_iter()
        .chain(endpoints(config, "connect/endpoints"))
        .collect();
    let tls = !all.is_empty() && all.iter().all(|e| e.starts_with("tls/"));
    if acl || tls {
        Ok(())
    } else {
        Err(LinkError::ControlUnprotected)
    }
}

/// Opens the session.
pub fn open(config: Config) -> Result<Session, LinkError> {
    zenoh::open(config)
        .wait()
        .map_err(|e| LinkError::Open(e.to_string().replace('\n', " ")))
}

/// How long a remote tool waits for replies of the control queryable.
pub const CONTROL_REPLY_TIMEOUT: Duration = Duration::from_secs(2);

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(listen: &[&str], connect: &[&str]) -> LinkOptions {
        LinkOptions {
            zenoh_config: None,
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: connect.iter().map(|s| s.to_string()).collect(),
        }
    }

    #[test]
    fn endpoints_must_be_tcp_or_tls_with_a_port() {
        for good in ["tcp/127.0.0.1:7447", "tls/[::1]:7447", "tcp/robot-3.lan:1"] {
            assert!(check_endpoint(good).is_ok(), "{good}");
        }
        for bad in [
            "127.0.0.1:7447",
            "udp/1.2.3.4:5",
            "tcp/1.2.3.4",
            "tcp/:80",
            "tcp/h:99999",
        ] {
            assert!(check_endpoint(bad).is_err(), "{bad}");
        }
        assert!(matches!(
            zenoh_config(&opts(&[], &[])),
            Err(LinkError::NoEndpoint)
        ));
    }

    #[test]
    fn explicit_endpoints_turn_multicast_scouting_off() {
        let c = zenoh_config(&opts(&["tcp/127.0.0.1:17447"], &[])).unwrap();
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(endpoints(&c, "listen/endpoints"), ["tcp/127.0.0.1:17447"]);
    }

    #[test]
    fn control_needs_access_control_or_tls_everywhere() {
        let plain = zenoh_config(&opts(&["tcp/127.0.0.1:17448"], &[])).unwrap();
        assert!(matches!(
            check_control_protected(&plain),
            Err(LinkError::ControlUnprotected)
        ));
        let mixed = zenoh_config(&opts(&["tls/127.0.0.1:17449"], &["tcp/127.0.0.1:1"])).unwrap();
        assert!(check_control_protected(&mixed).is_err());
        let tls = zenoh_config(&opts(&["tls/127.0.0.1:17449"], &[])).unwrap();
        assert!(check_control_protected(&tls).is_ok());
        let mut acl = plain.clone();
        acl.insert_json5("access_control/enabled", "true").unwrap();
        assert!(check_control_protected(&acl).is_ok());
    }
}
