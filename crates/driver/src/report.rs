//! What a plant process reports when it stops (`--report FILE`, JSON), which
//! `pointwise launch` merges into the run summary, and the JSON file helpers
//! both daemons' reports use.

use crate::rt::Percentiles;
use serde::{Deserialize, Serialize};

/// The plant daemon's (or a driver's) statistics. Missing keys read as their
/// defaults, so a foreign plant may write a subset.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlantReport {
    /// Clock mode (`realtime` or `lockstep`).
    pub clock: String,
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
    /// Why the plant stopped (`end-of-path`, `signal`).
    pub stop_reason: String,
}

/// Reads a report a daemon wrote; a missing or unreadable one (a daemon that
/// was killed before it could write) reads as the default, all zeros.
pub fn read_report<T: serde::de::DeserializeOwned + Default>(path: &std::path::Path) -> T {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

/// A report that could not be written.
#[derive(Debug)]
pub struct ReportWriteError {
    /// The report file.
    pub path: std::path::PathBuf,
    /// Why, on one line.
    pub message: String,
}

impl std::fmt::Display for ReportWriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot write {}: {}", self.path.display(), self.message)
    }
}

impl std::error::Error for ReportWriteError {}

/// Writes a report as pretty JSON.
pub fn write_report<T: Serialize>(
    path: &std::path::Path,
    report: &T,
) -> Result<(), ReportWriteError> {
    let fail = |message: String| ReportWriteError {
        path: path.to_path_buf(),
        message,
    };
    let json = serde_json::to_string_pretty(report).map_err(|e| fail(e.to_string()))?;
    std::fs::write(path, json + "\n").map_err(|e| fail(e.to_string()))
}
