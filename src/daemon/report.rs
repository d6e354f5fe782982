//! The controller daemon's report (`--report FILE`, JSON), which `pointwise
//! launch` merges into the run summary beside the plant's.

use crate::config::ClockMode;
use crate::rt::Percentiles;
use serde::{Deserialize, Serialize};

pub use pointwise_driver::report::{
    read_report, write_report, PlantReport, ReportReadError, ReportWriteError, StopReason,
};

/// The controller daemon's loop statistics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerReport {
    /// Clock mode (`realtime` or `lockstep`).
    pub clock: ClockMode,
    /// Control cycles run (torques published).
    pub cycles: u64,
    /// Cycles that ended past their deadline (realtime only).
    pub overruns: u64,
    /// Deadlines at which no newer state had arrived.
    pub stale_states: u64,
    /// States refused for their sequence (backwards, or a jump too far ahead).
    pub out_of_sequence_states: u64,
    /// Plant restarts seen (sequence went back to 0).
    pub plant_restarts: u64,
    /// Wake-up lateness against the absolute deadlines (ns; realtime only).
    pub wakeup_lateness_ns: Percentiles,
    /// Time from taking the state to publishing the torque (ns).
    pub compute_ns: Percentiles,
    /// States refused by the input checks (stale, out of sequence, non-finite, outside limits).
    pub state_faults: u64,
    /// Safe-action commands published (refused states and missing-state timeouts).
    pub safe_commands: u64,
    /// Telemetry records that could not be published.
    pub telemetry_errors: u64,
    /// Joint states refused by the message checks: a foreign layout
    /// version, another joint count, or a non-zero entry past the count.
    #[serde(default)]
    pub refused_messages: u64,
    /// Sequence of the last state answered.
    pub last_state_sequence: Option<u64>,
    /// Whether SCHED_FIFO was granted.
    pub sched_fifo: bool,
    /// Core the loop was pinned to.
    pub pinned_core: Option<usize>,
    /// Whether mlockall succeeded.
    pub memory_locked: bool,
    /// Changes the control service applied between cycles (lifecycle
    /// transitions, parameters, law switches).
    #[serde(default)]
    pub control_changes: u64,
    /// Longest time the loop spent applying one change between two cycles
    /// (ns): taking it from the mailbox, rebuilding the law, answering.
    #[serde(default)]
    pub control_apply_max_ns: u64,
    /// Every change made through the control service, in order, with the
    /// old and new value and the state after which it took effect.
    #[serde(default)]
    pub control_log: Vec<super::control::ControlChange>,
    /// Why the loop stopped (`end-of-path`, `signal`); `None` until it has.
    pub stop_reason: Option<StopReason>,
}
