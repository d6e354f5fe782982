//! The controller daemon: reads the newest joint state, checks it, runs the
//! law, publishes the torque (loaned, written in place, sent) and telemetry.
//!
//! * `lockstep`: answers every state as it arrives; the plant waits for it.
//! * `realtime`: a fixed-rate loop on absolute deadlines, aligned a little
//!   ahead of the plant's state stream: each cycle wakes (sleep, then an
//!   optional spin), waits briefly for the state of this period, answers it at
//!   once, and counts a stale state when none came and an overrun when the
//!   cycle ended past its deadline.
//!
//! Safety: a state that is stale, out of sequence, non-finite or outside the
//! joint limits is never fed to the law; it is answered with the safe action
//! (zero torque or a damping brake) and a fault in telemetry. In realtime, when
//! no fresh state arrives for `safety.state_timeout_periods` deadlines, the
//! safe action is commanded every period until states resume. Recovery is
//! `on-fresh-input` (the next valid state is controlled again) or
//! `explicit-reset` (latched until the daemon restarts). Every torque passes one
//! function, `Loop::publish_command`, which takes only a
//! [`BoundedTorque`]: the core's cycle or the safe action has bounded it.
//!
//! Nothing is logged and nothing is allocated by this code inside a cycle;
//! statistics go to preallocated storage and a once-per-second summary is
//! logged between cycles. (iceoryx2 0.10's `loan_uninit` itself makes one small
//! heap allocation per published sample; see the README.)

use super::report::{ControllerReport, StopReason};
use super::wire::{fill_telemetry, joint_state};
use super::{stop_requested, DaemonError};
use crate::config::{ClockMode, FaultRecovery, SafetyConfig, Scenario, WaitMode};
use crate::control::safety::{safe_torque, Admission, StateFault, StateGate, StateLimits};
use crate::control::Controller;
use crate::ipc::{
    fault, mode, monotonic_ns, status, ControllerPorts, JointState, ServiceNames, Telemetry,
    TorqueCommand,
};
use crate::law::{BoundedTorque, TorqueLimits};
use crate::model::Joint2;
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

/// Telemetry fault bits of a refused state.
fn fault_bits(f: &StateFault) -> u32 {
    match f {
        StateFault::NonFinite
        | StateFault::PositionLimit { .. }
        | StateFault::VelocityLimit { .. } => fault::BAD_STATE,
        StateFault::Stale { .. } => fault::STALE_STATE,
        StateFault::OutOfSequence { .. } | StateFault::SequenceJump { .. } => {
            fault::OUT_OF_SEQUENCE
        }
    }
}

struct Loop {
    ports: ControllerPorts,
    controller: Controller,
    scenario: Scenario,
    safety: SafetyConfig,
    torque_limits: TorqueLimits,
    state_limits: StateLimits,
    gate: StateGate,
    report: ControllerReport,
    lateness: LatencySamples,
    compute: LatencySamples,
    sequence: u64,
    telemetry: Telemetry,
    /// The last state received (answered by the law or by the safe action).
    last: Option<JointState>,
    /// Latched fault bits (explicit-reset recovery); 0 when not latched.
    latched: u32,
    /// Consecutive realtime deadlines without a fresh state.
    missing: u32,
}

impl Loop {
    /// The one way a torque leaves the controller. Its type says it passed
    /// the limit check (the core's cycle or the safe action made it).
    fn publish_command(
        &mut self,
        answering: &JointState,
        tau: BoundedTorque,
        flags: u32,
    ) -> Result<BoundedTorque, DaemonError> {
        self.sequence += 1;
        let mut cmd = TorqueCommand::new(self.sequence, flags, answering, tau);
        cmd.publish_time_ns = monotonic_ns();
        self.ports.publish_torque(&cmd)?;
        Ok(tau)
    }

    fn publish_telemetry(&mut self, lateness_ns: i64) {
        let t = &mut self.telemetry;
        t.sequence = self.sequence;
        t.wakeup_lateness_ns = lateness_ns;
        t.overruns = self.report.overruns;
        t.stale_states = self.report.stale_states;
        t.cycles = self.report.cycles;
        t.publish_time_ns = monotonic_ns();
        if self.ports.publish_telemetry(t).is_err() {
            self.report.telemetry_errors += 1;
        }
    }

    /// Answers one admitted state: the law, or the safe action on a fault.
    /// No allocation, no logging.
    fn answer(
        &mut self,
        state: &JointState,
        admission: Admission,
        lateness_ns: i64,
    ) -> Result<(), DaemonError> {
        let started = monotonic_ns();
        self.missing = 0;
        let measured = joint_state(state);
        let fault = match admission {
            Admission::Fault(f) => Some(f),
            Admission::Restart => {
                self.report.plant_restarts += 1;
                self.controller.reset();
                self.state_limits.check(&measured).err()
            }
            Admission::Fresh | Admission::Duplicate => self.state_limits.check(&measured).err(),
        };
        let plant_fault = if state.status_flags & status::FAULT_MASK != 0 {
            fault::PLANT_FAULT
        } else {
            0
        };
        if let Some(f) = &fault {
            self.report.state_faults += 1;
            if matches!(
                f,
                StateFault::OutOfSequence { .. } | StateFault::SequenceJump { .. }
            ) {
                self.report.out_of_sequence_states += 1;
            }
            if self.safety.recovery == FaultRecovery::ExplicitReset {
                self.latched |= fault_bits(f) | fault::LATCHED;
            }
        }
        self.last = Some(*state);
        self.report.last_state_sequence = Some(state.sequence);
        match (fault, self.latched) {
            (None, 0) => {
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
                let tau = self.publish_command(state, step.tau, flags)?;
                let t = &mut self.telemetry;
                t.state_sequence = state.sequence;
                fill_telemetry(t, &step, &measured);
                t.tau_nm = tau.into();
                t.fault_flags = plant_fault;
            }
            (fault, latched) => {
                let bits =
                    fault.as_ref().map_or(0, fault_bits) | latched | fault::SAFE_STOP | plant_fault;
                self.command_safe(state, Some(&measured.qd), bits)?;
                // The next controlled cycle starts from a clean warm start.
                self.controller.reset();
            }
        }
        let compute_ns = monotonic_ns().saturating_sub(started);
        self.compute.record(compute_ns as i64);
        self.report.cycles += 1;
        self.telemetry.compute_ns = compute_ns;
        self.publish_telemetry(lateness_ns);
        Ok(())
    }

    /// Commands the safe action answering `state`, with telemetry fault `bits`.
    fn command_safe(
        &mut self,
        state: &JointState,
        qd: Option<&Joint2>,
        bits: u32,
    ) -> Result<(), DaemonError> {
        let qd = qd.filter(|v| v.iter().all(|x| x.is_finite()));
        let tau = safe_torque(
            self.safety.safe_action,
            qd,
            &self.safety.damping_nm_s_rad,
            &self.torque_limits,
        );
        let tau = self.publish_command(state, tau, mode::SAFE_STOP | mode::FAULT)?;
        self.report.safe_commands += 1;
        let t = &mut self.telemetry;
        t.state_sequence = state.sequence;
        t.time_s = self.scenario.time_of_step(state.sequence);
        t.q_rad = state.q_rad;
        t.qd_rad_s = state.qd_rad_s;
        t.tau_nm = tau.into();
        t.gains = [0.0; 4];
        t.qp_iterations = 0;
        t.qp_status = 0;
        t.active_bounds = 0;
        t.fallback = 0;
        t.fault_flags = bits;
        Ok(())
    }

    /// A realtime deadline passed without a fresh state.
    fn on_missing_state(&mut self, lateness_ns: i64) -> Result<(), DaemonError> {
        self.report.stale_states += 1;
        self.missing += 1;
        if self.missing >= self.safety.state_timeout_periods {
            if let Some(last) = self.last {
                self.command_safe(
                    &last,
                    None,
                    fault::NO_STATE | fault::SAFE_STOP | self.latched,
                )?;
                self.controller.reset();
                self.publish_telemetry(lateness_ns);
            }
        }
        Ok(())
    }

    fn finished(&self, hold: bool) -> bool {
        !hold && self.last.is_some_and(|s| s.sequence >= self.scenario.steps)
    }

    /// Waits for the next state that is not a re-send, until `until_ns` (or
    /// forever when None), and judges it.
    fn next_state(
        &mut self,
        until_ns: Option<u64>,
    ) -> Result<Option<(JointState, Admission)>, DaemonError> {
        loop {
            if stop_requested() {
                return Ok(None);
            }
            let now = monotonic_ns();
            if until_ns.is_some_and(|u| now >= u) {
                return Ok(None);
            }
            let left = until_ns.map_or(STOP_POLL, |u| Duration::from_nanos(u - now).min(STOP_POLL));
            // None after a signal too: the loop checks the stop flag.
            let got = self.ports.next_state(self.scenario.config.ipc.wait, left)?;
            match got {
                Some(s) => {
                    let admission = self
                        .gate
                        .admit(s.sequence, s.publish_time_ns, monotonic_ns());
                    if admission != Admission::Duplicate {
                        return Ok(Some((s, admission)));
                    }
                }
                None if self.scenario.config.ipc.wait == WaitMode::BusyPoll => {
                    std::hint::spin_loop()
                }
                None => {}
            }
        }
    }

    /// Publishes the safe action answering the last state, on shutdown.
    fn command_stop(&mut self) {
        if let Some(last) = self.last {
            let tau = safe_torque(
                self.safety.safe_action,
                None,
                &self.safety.damping_nm_s_rad,
                &self.torque_limits,
            );
            let _ = self.publish_command(&last, tau, mode::SAFE_STOP);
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
        controller: scenario.make_controller(),
        scenario: scenario.clone(),
        safety: cfg.safety,
        torque_limits: scenario.limits,
        state_limits: StateLimits::from_config(&cfg.safety),
        // Lockstep time is not wall-clock time: only realtime checks a state's age.
        gate: match clock {
            ClockMode::Realtime => StateGate::from_config(&cfg.safety, scenario.control_period_s),
            ClockMode::Lockstep => {
                StateGate::new(u64::MAX, u64::from(cfg.safety.state_timeout_periods))
            }
        },
        report: ControllerReport {
            clock,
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
        latched: 0,
        missing: 0,
    };
    tracing::info!(
        robot = %cfg.robot.name,
        law = scenario.config.law.kind.name(),
        clock = %lp.report.clock,
        "controller attached to {}",
        names.torque_cmd
    );

    let mut log_at = monotonic_ns() + 1_000_000_000;
    let mut logged = (0u64, 0u64, 0u64, 0u64);
    let mut timer: Option<DeadlineTimer> = None;
    let period_ns = (scenario.control_period_s * 1e9).round() as u64;
    let lead_ns = period_ns / 5;
    let spin_ns = (cfg.realtime.spin_finish_s * 1e9).round() as u64;
    let stop_reason = loop {
        if stop_requested() {
            break StopReason::Signal;
        }
        if lp.finished(options.hold) {
            break StopReason::EndOfPath;
        }
        match (clock, timer.as_mut()) {
            // Both modes start by answering the first state as soon as it arrives.
            (ClockMode::Lockstep, _) | (ClockMode::Realtime, None) => {
                if let Some((s, admission)) = lp.next_state(None)? {
                    lp.answer(&s, admission, 0)?;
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
                match lp.next_state(Some(deadline + lead_ns + period_ns / 2))? {
                    Some((s, admission)) => {
                        lp.answer(&s, admission, late)?;
                        // Keep waking `lead` ahead of the plant's states: if this one
                        // was already waiting when we woke, or came much later than
                        // expected, the plant's phase moved (restart, skipped period).
                        let expected = deadline + lead_ns;
                        if s.publish_time_ns < deadline || s.publish_time_ns > expected + lead_ns {
                            t.realign(s.publish_time_ns + period_ns - lead_ns);
                        }
                    }
                    None => lp.on_missing_state(late)?,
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
                safe = r.safe_commands - logged.3,
                last_state = r.last_state_sequence.unwrap_or(0),
                "controller: last second"
            );
            logged = (r.cycles, r.overruns, r.stale_states, r.safe_commands);
        }
    };
    if stop_reason == StopReason::Signal {
        lp.command_stop();
    }
    if let Some(t) = &timer {
        lp.report.overruns += t.missed();
    }
    lp.report.stop_reason = Some(stop_reason);
    lp.report.wakeup_lateness_ns = lp.lateness.percentiles();
    lp.report.compute_ns = lp.compute.percentiles();
    tracing::info!(
        cycles = lp.report.cycles,
        overruns = lp.report.overruns,
        stale = lp.report.stale_states,
        state_faults = lp.report.state_faults,
        safe_commands = lp.report.safe_commands,
        reason = %stop_reason,
        "controller stopped"
    );
    Ok(lp.report)
}
