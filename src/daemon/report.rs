//! The controller daemon's report (`--report FILE`, JSON), which `pointwise
//! launch` merges into the run summary beside the plant's.

use crate::config::ClockMode;
use crate::rt::Percentiles;
use crate::sim::LawSpan;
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

impl ControllerReport {
    /// Every law the run used, in order: `starting` from step 0, then each
    /// law a switch (`law.kind` in the control log, by `switch` or `param
    /// set`) put in place, from the step after the state it took effect
    /// after. A switch to the law already running starts nothing.
    /// `control_period_s`: T (s), for each entry's time.
    pub fn laws(&self, starting: &str, control_period_s: f64) -> Vec<LawSpan> {
        let mut laws = vec![LawSpan::starting(starting)];
        for change in &self.control_log {
            if change.key.as_deref() != Some("law.kind") {
                continue;
            }
            // The log holds TOML values: a law is a quoted string.
            let law = change.new.trim_matches('"');
            if laws.last().is_some_and(|l| l.law == law) {
                continue;
            }
            let from_step = change.effective_after_state.map_or(0, |s| s + 1);
            laws.push(LawSpan {
                law: law.to_string(),
                from_step,
                from_s: from_step as f64 * control_period_s,
            });
        }
        laws
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::control::ControlChange;

    fn change(request: &str, key: &str, old: &str, new: &str, after: Option<u64>) -> ControlChange {
        ControlChange {
            request: request.into(),
            key: Some(key.into()),
            old: old.into(),
            new: new.into(),
            effective_after_state: after,
            applied_ns: 0,
        }
    }

    #[test]
    fn the_laws_of_a_run_are_read_off_its_control_log() {
        let report = ControllerReport {
            control_log: vec![
                change("param set", "law.kv", "[1.0, 1.0]", "[2.0, 2.0]", Some(10)),
                change("switch", "law.kind", "\"rmac\"", "\"mpc\"", Some(1999)),
                change("switch", "law.kind", "\"mpc\"", "\"mpc\"", Some(2100)),
                change(
                    "switch",
                    "law.kind",
                    "\"mpc\"",
                    "\"pd-optimal\"",
                    Some(2344),
                ),
            ],
            ..ControllerReport::default()
        };
        let laws = report.laws("rmac", 0.001);
        let got: Vec<(&str, u64)> = laws.iter().map(|l| (l.law.as_str(), l.from_step)).collect();
        assert_eq!(got, [("rmac", 0), ("mpc", 2000), ("pd-optimal", 2345)]);
        assert_eq!(laws[2].from_s, 2345.0 * 0.001);
        assert_eq!(
            crate::sim::laws_text(&laws),
            ", laws: rmac (from 0 s), mpc (from 2 s), pd-optimal (from 2.345 s)"
        );
        // A switch before the first state runs from step 0; no switch, one law.
        let early = ControllerReport {
            control_log: vec![change("switch", "law.kind", "\"rmac\"", "\"mpc\"", None)],
            ..ControllerReport::default()
        };
        assert_eq!(early.laws("rmac", 0.001)[1].from_step, 0);
        let none = ControllerReport::default().laws("rmac", 0.001);
        assert_eq!(none, [LawSpan::starting("rmac")]);
        assert_eq!(crate::sim::laws_text(&none), "");
    }
}
