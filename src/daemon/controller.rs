//! The controller daemon: reads the newest joint state, runs the law, publishes
//! the torque (loaned, written in place, sent) and telemetry.
//!
//! * `lockstep`: answers every state as it arrives; the plant waits for it.
//! * `realtime`: a fixed-rate loop on absolute deadlines, aligned a little
//!   ahead of the plant's state stream: each cycle wakes (sleep, then an
//!   optional spin), waits briefly for the state of this period, answers it at
//!   once, and counts a stale state when none came and an overrun when the
//!   cycle ended past its deadline.
//!
//! Nothing is logged and nothing is allocated inside a cycle; statistics go to
//! preallocated storage and a once-per-second summary is logged between cycles.

use super::report::ControllerReport;
use super::wire::{fill_telemetry, joint_state};
use super::{stop_requested, DaemonError};
use crate::config::{ClockMode, Scenario, WaitMode};
use crate::control::Controller;
use crate::ipc::{
    mode, monotonic_ns, ControllerPorts, JointState, ServiceNames, Telemetry, TorqueCommand,
};
use crate::rt::{apply_realtime, DeadlineTimer, LatencySamples};
use std::time::Duration;

/// How long a blocking wait sleeps before re-checking for a stop request.
const STOP_POLL: Duration = Duration::from_millis(50);
/// Most latency samples kept per statistic (about 17 minutes at 1 kHz).
const MAX_SAMPLES: usize = 1 << 20;

/// Options of one controller run beyond the scenario.
#[derive(Debug, Clone, Default)]
pub struct ControllerOptions {
    /// Node name (defaults to `pointwise-controller`).
    pub node_name: Option<String>,
    /// Keep running after the path's last state instead of stopping.
    pub hold: bool,
}

struct Loop {
    ports: ControllerPorts,
    controller: Controller,
    scenario: Scenario,
    report: ControllerReport,
    lateness: LatencySamples,
    compute: LatencySamples,
    sequence: u64,
    telemetry: Telemetry,
    last: Option<JointState>,
}

impl Loop {
    /// Answers one state: law, torque, telemetry. No allocation, no logging.
    fn answer(&mut self, state: &JointState, lateness_ns: i64) -> Result<(), DaemonError> {
        let started = monotonic_ns();
        if let Some(last) = &self.last {
            if state.sequence < last.sequence {
                // The plant restarted its scenario: forget the warm start.
                self.report.plant_restarts += 1;
                self.controller.reset();
            }
        }
        let measured = joint_state(state);
        let step = self
            .controller
            .step(self.scenario.time_of_step(state.sequence), &measured);
        let mut flags = mode::ACTIVE;
        if step.diagnostics.torque_at_bound != 0 {
            flags |= mode::SATURATED;
        }
        if step.diagnostics.fallback != crate::law::Fallback::None {
            flags |= mode::FALLBACK;
        }
        self.sequence += 1;
        let mut cmd = TorqueCommand::new(self.sequence, flags, state, step.tau.into());
        cmd.publish_time_ns = monotonic_ns();
        self.ports.publish_torque(&cmd)?;
        let done = monotonic_ns();
        let compute_ns = done.saturating_sub(started);
        self.compute.record(compute_ns as i64);
        self.report.cycles += 1;
        self.report.last_state_sequence = Some(state.sequence);
        self.last = Some(*state);

        let t = &mut self.telemetry;
        t.sequence = self.sequence;
        t.state_sequence = state.sequence;
        fill_telemetry(t, &step, &measured);
        t.compute_ns = compute_ns;
        t.wakeup_lateness_ns = lateness_ns;
        t.overruns = self.report.overruns;
        t.stale_states = self.report.stale_states;
        t.cycles = self.report.cycles;
        if self.ports.publish_telemetry(t).is_err() {
            self.report.telemetry_errors += 1;
        }
        Ok(())
    }

    /// True when `state` is newer than the last one answered (or a restart).
    fn is_fresh(&mut self, state: &JointState) -> bool {
        match &self.last {
            None => true,
            Some(last) if state.sequence > last.sequence => true,
            Some(last) if state.sequence == 0 && last.sequence > 0 => true,
            Some(last) if state.sequence < last.sequence => {
                self.report.out_of_sequence_states += 1;
                false
            }
            Some(_) => false,
        }
    }

    fn finished(&self, hold: bool) -> bool {
        !hold && self.last.is_some_and(|s| s.sequence >= self.scenario.steps)
    }

    /// Waits for the next fresh state until `until_ns` (or forever when None).
    fn next_fresh_state(
        &mut self,
        until_ns: Option<u64>,
    ) -> Result<Option<JointState>, DaemonError> {
        loop {
            if stop_requested() {
                return Ok(None);
            }
            let now = monotonic_ns();
            if until_ns.is_some_and(|u| now >= u) {
                return Ok(None);
            }
            let got = match self.scenario.config.ipc.wait {
                WaitMode::BusyPoll => self.ports.latest_state()?,
                WaitMode::Event => {
                    let left = until_ns
                        .map_or(STOP_POLL, |u| Duration::from_nanos(u - now).min(STOP_POLL));
                    match self.ports.wait_state(left) {
                        // A signal woke the wait: the loop checks the stop flag.
                        Err(crate::ipc::IpcError::Interrupted { .. }) => None,
                        other => other?,
                    }
                }
            };
            match got {
                Some(s) if self.is_fresh(&s) => return Ok(Some(s)),
                Some(_) => {}
                None if self.scenario.config.ipc.wait == WaitMode::BusyPoll => {
                    std::hint::spin_loop()
                }
                None => {}
            }
        }
    }

    /// Publishes a zero torque answering the last state, marked SAFE_STOP.
    fn command_safe_stop(&mut self) {
        if let Some(last) = self.last {
            self.sequence += 1;
            let mut cmd = TorqueCommand::new(self.sequence, mode::SAFE_STOP, &last, [0.0; 2]);
            cmd.publish_time_ns = monotonic_ns();
            let _ = self.ports.publish_torque(&cmd);
        }
    }
}

/// Runs the controller daemon until the path's end, a signal, or an error.
pub fn run(
    scenario: &Scenario,
    options: &ControllerOptions,
) -> Result<ControllerReport, DaemonError> {
    let cfg = &scenario.config;
    let names = ServiceNames::new(&cfg.ipc.prefix, &cfg.robot.name);
    let node_name = options
        .node_name
        .as_deref()
        .unwrap_or("pointwise-controller");
    let ports = ControllerPorts::open(&names, node_name)?;
    let grant = apply_realtime(
        cfg.realtime.controller_core,
        cfg.realtime.fifo_priority,
        cfg.realtime.lock_memory,
    );
    for w in &grant.warnings {
        tracing::warn!("{w}");
    }
    let clock = cfg.ipc.clock;
    let capacity = (scenario.steps as usize + 2).min(MAX_SAMPLES);
    let mut lp = Loop {
        ports,
        controller: Controller::new(scenario),
        scenario: scenario.clone(),
        report: ControllerReport {
            clock: match clock {
                ClockMode::Realtime => "realtime".into(),
                ClockMode::Lockstep => "lockstep".into(),
            },
            sched_fifo: grant.sched_fifo,
            pinned_core: grant.pinned_core,
            memory_locked: grant.memory_locked,
            ..ControllerReport::default()
        },
        lateness: LatencySamples::with_capacity(capacity),
        compute: LatencySamples::with_capacity(capacity),
        sequence: 0,
        telemetry: Telemetry::default(),
        last: None,
    };
    tracing::info!(
        robot = %cfg.robot.name,
        law = scenario.config.law.kind.name(),
        clock = %lp.report.clock,
        "controller attached to {}",
        names.torque_cmd
    );

    // Both modes start by answering the first state as soon as it arrives.
    let mut log_at = monotonic_ns() + 1_000_000_000;
    let mut logged = (0u64, 0u64, 0u64);
    let mut timer: Option<DeadlineTimer> = None;
    let period_ns = (scenario.control_period_s * 1e9).round() as u64;
    let lead_ns = period_ns / 5;
    let spin_ns = (cfg.realtime.spin_finish_s * 1e9).round() as u64;
    let stop_reason = loop {
        if stop_requested() {
            break "signal";
        }
        if lp.finished(options.hold) {
            break "end-of-path";
        }
        match (clock, timer.as_mut()) {
            (ClockMode::Lockstep, _) | (ClockMode::Realtime, None) => {
                if let Some(s) = lp.next_fresh_state(None)? {
                    lp.answer(&s, 0)?;
                    if clock == ClockMode::Realtime {
                        // Wake `lead` ahead of each expected state.
                        let first = s.publish_time_ns + period_ns - lead_ns;
                        timer = Some(DeadlineTimer::new(
                            first.max(monotonic_ns()),
                            period_ns,
                            spin_ns,
                        ));
                    }
                }
            }
            (ClockMode::Realtime, Some(t)) => {
                let (deadline, late) = t.wait();
                lp.lateness.record(late);
                match lp.next_fresh_state(Some(deadline + lead_ns + period_ns / 2))? {
                    Some(s) => {
                        lp.answer(&s, late)?;
                        // Keep waking `lead` ahead of the plant's states: if this one
                        // was already waiting when we woke, or came much later than
                        // expected, the plant's phase moved (restart, skipped period).
                        let expected = deadline + lead_ns;
                        if s.publish_time_ns < deadline || s.publish_time_ns > expected + lead_ns {
                            t.realign(s.publish_time_ns + period_ns - lead_ns);
                        }
                    }
                    None => lp.report.stale_states += 1,
                }
                if monotonic_ns() > deadline + period_ns {
                    lp.report.overruns += 1;
                }
            }
        }
        let now = monotonic_ns();
        if now >= log_at {
            log_at = now + 1_000_000_000;
            let r = &lp.report;
            tracing::info!(
                cycles = r.cycles - logged.0,
                overruns = r.overruns - logged.1,
                stale = r.stale_states - logged.2,
                last_state = r.last_state_sequence.unwrap_or(0),
                "controller: last second"
            );
            logged = (r.cycles, r.overruns, r.stale_states);
        }
    };
    if stop_reason == "signal" {
        lp.command_safe_stop();
    }
    if let Some(t) = &timer {
        lp.report.overruns += t.missed();
    }
    lp.report.stop_reason = stop_reason.into();
    lp.report.wakeup_lateness_ns = lp.lateness.percentiles();
    lp.report.compute_ns = lp.compute.percentiles();
    tracing::info!(
        cycles = lp.report.cycles,
        overruns = lp.report.overruns,
        stale = lp.report.stale_states,
        reason = stop_reason,
        "controller stopped"
    );
    Ok(lp.report)
}
