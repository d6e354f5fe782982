//! What a plant process reports when it stops (`--report FILE`, JSON), which
//! `pointwise launch` merges into the run summary, why a daemon's loop
//! stopped, and the JSON file helpers both daemons' reports use.

use crate::config::ClockMode;
use crate::rt::Percentiles;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a daemon's loop stopped, as its report names it (`stop_reason`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// The scenario's last step was run (`end-of-path`).
    EndOfPath,
    /// A stop was requested: SIGINT/SIGTERM or
    /// [`request_stop`](crate::signals::request_stop) (`signal`).
    Signal,
}

impl StopReason {
    /// The name reports and logs use (`end-of-path`, `signal`), as serde writes it.
    pub fn name(self) -> &'static str {
        match self {
            Self::EndOfPath => "end-of-path",
            Self::Signal => "signal",
        }
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The plant daemon's (or a driver's) statistics. Missing keys read as their
/// defaults, so a foreign plant may write a subset.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlantReport {
    /// Clock mode (`realtime` or `lockstep`; a report without it reads as realtime).
    pub clock: ClockMode,
    /// Control periods integrated.
    pub periods: u64,
    /// Distinct states published (re-sends of an unanswered state not counted).
    pub states_published: u64,
    /// Periods integrated with an older command than the one answering the last state (realtime).
    pub late_commands: u64,
    /// Periods integrated before any command arrived (zero torque held).
    pub periods_without_command: u64,
    /// Commands received outside the torque bound or non-finite, clipped
    /// (non-finite: zeroed) before they reached the drive.
    pub out_of_bounds_commands: u64,
    /// Commands dropped because they answer a state this plant never published
    /// (e.g. queued for a previous plant instance).
    pub unmatched_commands: u64,
    /// Torque commands refused by the message checks: a foreign layout
    /// version, another joint count, or a non-zero entry past the count.
    pub refused_messages: u64,
    /// Times the command watchdog fired (no fresh command for
    /// `safety.command_timeout_periods` periods).
    pub watchdog_trips: u64,
    /// Control periods run with the safe action instead of a command.
    pub watchdog_periods: u64,
    /// Times the watchdog fault was left because fresh commands resumed.
    pub watchdog_recoveries: u64,
    /// Per trip: from the arrival of the last fresh command to the safe torque
    /// being written (ns).
    pub watchdog_time_to_safe_ns: Percentiles,
    /// Whether the safe action was still in force when the plant stopped.
    pub watchdog_tripped_at_end: bool,
    /// Round trip from publishing state k to receiving the torque answering k (ns).
    pub loop_rtt_ns: Percentiles,
    /// Plant deadlines missed (realtime).
    pub missed_deadlines: u64,
    /// Whether SCHED_FIFO was granted.
    pub sched_fifo: bool,
    /// Core the loop was pinned to.
    pub pinned_core: Option<usize>,
    /// Why the plant stopped (`end-of-path`, `signal`); `null` or missing
    /// when the plant did not say.
    pub stop_reason: Option<StopReason>,
}

/// Why a daemon's report could not be read. A daemon writes its report when
/// its loop has ended, so a missing one means it never got there.
#[derive(Debug)]
pub enum ReportReadError {
    /// There is no report file: the daemon stopped before writing one
    /// (killed, crashed, or failed before its loop ended).
    Missing {
        /// The report file.
        path: PathBuf,
    },
    /// The file is there but could not be read.
    Unreadable {
        /// The report file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a report of the expected shape: not JSON (e.g. cut
    /// short), a value of the wrong type, an unknown clock or stop reason.
    Malformed {
        /// The report file.
        path: PathBuf,
        /// What the JSON parser found, on one line.
        message: String,
    },
}

impl ReportReadError {
    /// The report file.
    pub fn path(&self) -> &Path {
        match self {
            Self::Missing { path }
            | Self::Unreadable { path, .. }
            | Self::Malformed { path, .. } => path,
        }
    }
}

impl fmt::Display for ReportReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Missing { path } => write!(
                f,
                "no report at {}: the daemon stopped before writing one",
                path.display()
            ),
            Self::Unreadable { path, source } => {
                write!(f, "cannot read the report {}: {source}", path.display())
            }
            Self::Malformed { path, message } => {
                write!(f, "{} is not a valid report: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for ReportReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Unreadable { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Reads a report a daemon wrote (a [`PlantReport`] or the controller's).
/// A missing or malformed file is an error that says which, never a report
/// of zeros.
pub fn read_report<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ReportReadError> {
    let text = std::fs::read_to_string(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => ReportReadError::Missing {
            path: path.to_path_buf(),
        },
        _ => ReportReadError::Unreadable {
            path: path.to_path_buf(),
            source,
        },
    })?;
    serde_json::from_str(&text).map_err(|e| ReportReadError::Malformed {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// A report that could not be written.
#[derive(Debug)]
pub struct ReportWriteError {
    /// The report file.
    pub path: PathBuf,
    /// Why, on one line.
    pub message: String,
    /// The filesystem was full (ENOSPC) or the quota used up (EDQUOT).
    pub disk_full: bool,
}

impl fmt::Display for ReportWriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.disk_full {
            // The form of every other writer's full disk.
            write!(f, "disk full: {} not written", self.path.display())
        } else {
            write!(f, "cannot write {}: {}", self.path.display(), self.message)
        }
    }
}

impl std::error::Error for ReportWriteError {}

/// Writes a report as pretty JSON.
pub fn write_report<T: Serialize>(path: &Path, report: &T) -> Result<(), ReportWriteError> {
    let fail = |message: String, disk_full: bool| ReportWriteError {
        path: path.to_path_buf(),
        message,
        disk_full,
    };
    let json = serde_json::to_string_pretty(report).map_err(|e| fail(e.to_string(), false))?;
    std::fs::write(path, json + "\n").map_err(|e| {
        let full = matches!(e.raw_os_error(), Some(libc::ENOSPC) | Some(libc::EDQUOT));
        fail(e.to_string(), full)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pointwise-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn stop_reasons_serialise_as_their_names() {
        for r in [StopReason::EndOfPath, StopReason::Signal] {
            let json = serde_json::to_string(&r).unwrap();
            assert_eq!(json, format!("\"{}\"", r.name()));
            assert_eq!(serde_json::from_str::<StopReason>(&json).unwrap(), r);
        }
    }

    #[test]
    fn a_report_round_trips_with_the_same_json_keys_and_strings() {
        let path = scratch("round-trip.json");
        let report = PlantReport {
            clock: ClockMode::Lockstep,
            periods: 1982,
            stop_reason: Some(StopReason::EndOfPath),
            ..PlantReport::default()
        };
        write_report(&path, &report).unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(v["clock"], "lockstep");
        assert_eq!(v["stop_reason"], "end-of-path");
        assert_eq!(read_report::<PlantReport>(&path).unwrap(), report);
    }

    #[test]
    fn the_python_kit_s_report_parses() {
        // As examples/python/pointwise_driver/runner.py `Report.to_json` writes it.
        let path = scratch("python.json");
        std::fs::write(
            &path,
            r#"{"clock": "realtime", "periods": 3000, "states_published": 3000,
                "late_commands": 2, "periods_without_command": 0, "out_of_bounds_commands": 0,
                "unmatched_commands": 0, "watchdog_trips": 0, "watchdog_periods": 0,
                "watchdog_recoveries": 0, "missed_deadlines": 1, "sched_fifo": false,
                "pinned_core": null, "stop_reason": "signal", "watchdog_tripped_at_end": false,
                "loop_rtt_ns": {"p50": 1.0, "p90": 2.0, "p99": 3.0, "p999": 4.0, "max": 5.0, "count": 3000},
                "watchdog_time_to_safe_ns": {"p50": 0.0, "p90": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "count": 0}}"#,
        )
        .unwrap();
        let r: PlantReport = read_report(&path).unwrap();
        assert_eq!(r.clock, ClockMode::Realtime);
        assert_eq!(r.stop_reason, Some(StopReason::Signal));
        assert_eq!(
            (r.periods, r.late_commands, r.missed_deadlines),
            (3000, 2, 1)
        );
        // A report that does not say why it stopped reads as "not said".
        std::fs::write(&path, r#"{"clock": "lockstep", "stop_reason": null}"#).unwrap();
        let r: PlantReport = read_report(&path).unwrap();
        assert_eq!((r.clock, r.stop_reason), (ClockMode::Lockstep, None));
    }

    #[test]
    fn a_missing_or_malformed_report_is_an_error_naming_the_file() {
        let missing = scratch("never-written.json");
        let _ = std::fs::remove_file(&missing);
        let err = read_report::<PlantReport>(&missing).unwrap_err();
        assert!(matches!(err, ReportReadError::Missing { .. }), "{err:?}");
        assert_eq!(err.path(), missing);
        assert!(
            err.to_string().contains("stopped before writing one"),
            "{err}"
        );

        let cut = scratch("cut.json");
        std::fs::write(&cut, "{\"clock\": \"lockstep\", \"periods\": 12").unwrap();
        let err = read_report::<PlantReport>(&cut).unwrap_err();
        assert!(matches!(err, ReportReadError::Malformed { .. }), "{err:?}");
        assert!(
            err.to_string().starts_with(&cut.display().to_string()),
            "{err}"
        );
        assert_eq!(err.to_string().lines().count(), 1);

        let odd = scratch("odd.json");
        std::fs::write(&odd, r#"{"stop_reason": "tired"}"#).unwrap();
        let err = read_report::<PlantReport>(&odd).unwrap_err();
        assert!(err.to_string().contains("tired"), "{err}");
    }
}
