//! The controller daemon: reads the newest joint state, checks it, runs the
//! law, publishes the torque (loaned, written in place, sent) and telemetry.
//!
//! Each cycle reads as read → decide → law → bound → publish: a pacer
//! ([`LockstepPacer`] or [`RealtimePacer`]) hands over the next state, the
//! pure [`StateSupervisor`] decides whether the law may run on it, the core's
//! control core ([`ControlCore`]) runs the law and bounds the torque, and one function
//! publishes it.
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
//! [`BoundedArmTorque`]: the core's cycle or the safe action has bounded it.
//!
//! The loop is generic over the joint count N and over the control core
//! ([`ControlCore`]): the SCARA's `Controller` (N = 2, [`run`]) or any
//! URDF arm's `ArmController<N>` ([`run_arm`], N dispatched from the
//! scenario). The ports refuse states of another joint count.
//!
//! Nothing is logged and nothing is allocated by this code inside a cycle;
//! statistics go to preallocated storage and a once-per-second summary is
//! logged between cycles. (iceoryx2 0.10's `loan_uninit` itself makes one small
//! heap allocation per published sample; see the book's "Processes and
//! layers", docs/src/concepts/architecture.md.)

use super::control::{
    mailbox, ControlMailbox, ControlThread, CycleFigures, Live, LoopAck, LoopCommand, LoopStatus,
};
use super::core::{ArmCore, ControlCore, LoopSafety, ScaraCore};
use super::parameters::ArmParameters;
use super::report::{ControllerReport, StopReason};
use super::{stop_requested, DaemonError};
use crate::config::{
    dispatch, AnyScenario, ArmScenario, ClockMode, IpcConfig, RealtimeConfig, SafetyConfig,
    Scenario, WaitMode, WithJointCount,
};
use crate::control::hold::SafeResponse;
use crate::control::lifecycle::{Lifecycle, PathClock, Transition};
use crate::control::safety::{StateFault, StateGate};
use crate::control::supervisor::{Decision, FaultClass, LatchedFaults, StateSupervisor};
use crate::control::tracking::TrackingSettings;
use crate::ipc::{
    fault, messages::padded, mode, monotonic_ns, status, ControllerPorts, JointState, ServiceNames,
    Telemetry, TorqueCommand, JOINTS,
};
use crate::rt::{apply_realtime, DeadlineTimer, LatencyHistogram};
use pointwise_core::arm::{ArmTorqueLimits, BoundedArmTorque};
use pointwise_core::control::{Joints, SupportedJoints};
use pointwise_core::model::SerialChain;
use std::sync::Arc;
use std::time::Duration;

/// How long a blocking wait sleeps before re-checking for a stop request
/// and for a command of the control service.
const STOP_POLL: Duration = Duration::from_millis(5);
/// One second (ns): the period of the summary and of "waiting for plant".
const SECOND_NS: u64 = 1_000_000_000;

/// Joints of the arm the controller daemon runs (the SCARA's): its state
/// checks, safe action and wire arrays are written for this many.
pub const ARM_JOINTS: usize = JOINTS;

/// Options of one controller run beyond the scenario.
#[derive(Debug, Clone, Default)]
pub struct ControllerOptions {
    /// Node name (defaults to `pointwise-controller`).
    pub node_name: Option<String>,
    /// Keep running after the path's last state instead of stopping.
    pub hold: bool,
    /// Start inactive: the safe action answers every state until the
    /// control service's `activate`.
    pub inactive: bool,
}

/// Telemetry fault bit of a kind of refused state.
fn class_bit(class: FaultClass) -> u32 {
    match class {
        FaultClass::BadState => fault::BAD_STATE,
        FaultClass::Stale => fault::STALE_STATE,
        FaultClass::OutOfSequence => fault::OUT_OF_SEQUENCE,
    }
}

/// Telemetry bits of the latched faults (with `LATCHED`), 0 when none.
fn latched_bits(latched: LatchedFaults) -> u32 {
    if latched.is_empty() {
        return 0;
    }
    [
        FaultClass::BadState,
        FaultClass::Stale,
        FaultClass::OutOfSequence,
    ]
    .into_iter()
    .filter(|c| latched.contains(*c))
    .fold(fault::LATCHED, |bits, c| bits | class_bit(c))
}

/// The last state the supervisor admitted: its sequence and reading.
#[derive(Debug, Clone, Copy)]
struct Admitted<const N: usize> {
    sequence: u64,
    q_rad: [f64; N],
    qd_rad_s: [f64; N],
}

impl<const N: usize> Admitted<N> {
    fn of(state: &JointState) -> Self {
        Self {
            sequence: state.sequence,
            q_rad: state.positions::<N>(),
            qd_rad_s: state.velocities::<N>(),
        }
    }
}

/// What a pacer hands the loop for one cycle.
enum Tick {
    /// A state to answer, judged, with the cycle's wake-up lateness (ns).
    State(JointState, Decision, i64),
    /// A realtime deadline passed without a state (wake-up lateness, ns).
    Missing(i64),
    /// Nothing this time (a stop request or a wait that ended empty).
    Idle,
}

/// Lockstep: every state is answered as it arrives; the plant waits for it.
struct LockstepPacer;

impl LockstepPacer {
    fn tick<const N: usize, C: ControlCore<N>>(
        &mut self,
        lp: &mut Loop<N, C>,
    ) -> Result<Tick, DaemonError> {
        Ok(match lp.next_state(None)? {
            Some((s, decision)) => Tick::State(s, decision, 0),
            None => Tick::Idle,
        })
    }
}

/// Realtime: a fixed-rate loop on absolute deadlines, aligned a little ahead
/// of the plant's state stream. Each cycle wakes (sleep, then an optional
/// spin), waits briefly for the state of this period, and counts an overrun
/// when the cycle ended past its deadline. The first state is answered as
/// soon as it arrives; the deadlines start from it.
struct RealtimePacer {
    timer: Option<DeadlineTimer>,
    period_ns: u64,
    lead_ns: u64,
    spin_ns: u64,
    /// The deadline of the cycle in progress (ns).
    deadline_ns: u64,
}

impl RealtimePacer {
    fn new(control_period_s: f64, spin_finish_s: f64) -> Self {
        let period_ns = (control_period_s * 1e9).round() as u64;
        Self {
            timer: None,
            period_ns,
            lead_ns: period_ns / 5,
            spin_ns: (spin_finish_s * 1e9).round() as u64,
            deadline_ns: 0,
        }
    }

    fn tick<const N: usize, C: ControlCore<N>>(
        &mut self,
        lp: &mut Loop<N, C>,
    ) -> Result<Tick, DaemonError> {
        let Some(timer) = self.timer.as_mut() else {
            return Ok(match lp.next_state(None)? {
                Some((s, decision)) => Tick::State(s, decision, 0),
                None => Tick::Idle,
            });
        };
        let (deadline, late) = timer.wait();
        self.deadline_ns = deadline;
        lp.lateness.record(late);
        Ok(
            match lp.next_state(Some(deadline + self.lead_ns + self.period_ns / 2))? {
                Some((s, decision)) => Tick::State(s, decision, late),
                None => Tick::Missing(late),
            },
        )
    }

    /// After a cycle: start the deadlines at the first state, keep waking
    /// `lead` ahead of the plant's states (if this one was already waiting
    /// when we woke, or came much later than expected, the plant's phase
    /// moved: restart, skipped period), and count an overrun.
    fn cycle_done(&mut self, answered: Option<&JointState>, report: &mut ControllerReport) {
        let next_wake = |s: &JointState| s.publish_time_ns + self.period_ns - self.lead_ns;
        match (self.timer.as_mut(), answered) {
            (None, Some(s)) => {
                self.timer = Some(DeadlineTimer::new(
                    next_wake(s).max(monotonic_ns()),
                    self.period_ns,
                    self.spin_ns,
                ));
                return;
            }
            (None, None) => return,
            (Some(t), Some(s)) => {
                let expected = self.deadline_ns + self.lead_ns;
                if s.publish_time_ns < self.deadline_ns
                    || s.publish_time_ns > expected + self.lead_ns
                {
                    t.realign(next_wake(s));
                }
            }
            (Some(_), None) => {}
        }
        if monotonic_ns() > self.deadline_ns + self.period_ns {
            report.overruns += 1;
        }
    }
}

/// Who paces the loop: one pacer per clock.
enum Pacer {
    Lockstep(LockstepPacer),
    Realtime(RealtimePacer),
}

impl Pacer {
    fn tick<const N: usize, C: ControlCore<N>>(
        &mut self,
        lp: &mut Loop<N, C>,
    ) -> Result<Tick, DaemonError> {
        match self {
            Self::Lockstep(p) => p.tick(lp),
            Self::Realtime(p) => p.tick(lp),
        }
    }

    fn cycle_done(&mut self, answered: Option<&JointState>, report: &mut ControllerReport) {
        if let Self::Realtime(p) = self {
            p.cycle_done(answered, report);
        }
    }

    /// Deadlines the realtime timer skipped (0 in lockstep).
    fn missed(&self) -> u64 {
        match self {
            Self::Realtime(RealtimePacer { timer: Some(t), .. }) => t.missed(),
            _ => 0,
        }
    }
}

/// What the loop needs of a scenario, for either kind (SCARA or arm).
struct LoopSetup<const N: usize> {
    /// Transport settings.
    ipc: IpcConfig,
    /// Real-time settings.
    realtime: RealtimeConfig,
    /// Robot name.
    robot: String,
    /// Name of the law (log, status).
    law_name: &'static str,
    /// Control period T (s).
    control_period_s: f64,
    /// Control steps (the run samples k = 0..=steps).
    steps: u64,
    /// Timeouts, safe action and recovery.
    common_safety: SafetyConfig,
    /// The loop's safety settings for N joints.
    safety: LoopSafety<N>,
    /// The torque bound per joint.
    arm_limits: ArmTorqueLimits<N>,
    /// The controller's model of the arm, which the `hold` safe action
    /// compensates gravity with.
    model: SerialChain<N>,
    /// When tracking counts as lost (for the warning).
    tracking: TrackingSettings,
    /// The live configuration for the control service.
    live: Live,
}

struct Loop<const N: usize, C: ControlCore<N>> {
    ports: ControllerPorts,
    controller: C,
    /// Control period T (s).
    control_period_s: f64,
    /// Control steps of the run.
    steps: u64,
    /// How waits for a state are done.
    wait: WaitMode,
    /// The clock mode.
    clock: ClockMode,
    /// When tracking counts as lost.
    tracking: TrackingSettings,
    safety: LoopSafety<N>,
    /// The bound per joint, for the safe action and every command.
    arm_limits: ArmTorqueLimits<N>,
    /// The safe action and the pose it holds.
    safe: SafeResponse<N>,
    /// The path's clock: what the law is asked at each state.
    path_clock: PathClock,
    supervisor: StateSupervisor<N>,
    report: ControllerReport,
    lateness: LatencyHistogram,
    compute: LatencyHistogram,
    sequence: u64,
    telemetry: Telemetry,
    /// The last state received (answered by the law or by the safe action).
    last: Option<JointState>,
    /// The last state the supervisor admitted: what the safe action may
    /// use when a state is refused.
    last_admitted: Option<Admitted<N>>,
    /// Overruns already flagged in telemetry (`fault::OVERRUN`).
    overruns_flagged: u64,
    /// Whether the law may command the arm (the control service changes it).
    lifecycle: Lifecycle,
    /// The loop's end of the control thread's mailbox.
    mailbox: ControlMailbox,
    /// Figures for the control thread's status answers.
    status: Arc<LoopStatus>,
    /// A change came through the control service since the last telemetry.
    reconfigured: bool,
    /// Time (ns) and cycle count at the last rate measurement.
    rate_mark: (u64, u64),
    /// Name of the joint-state service listened on (for the log).
    state_service: String,
}

impl<const N: usize, C: ControlCore<N>> Loop<N, C> {
    /// Path time (s) of state `k`: t_k = k T less the time the path was
    /// paused ([`PathClock`]).
    fn time_of_step(&self, k: u64) -> f64 {
        self.path_clock.path_step(k) as f64 * self.control_period_s
    }

    /// What the safe action answering `state` may use of it: its own
    /// reading when it was admitted, or refused only for being outside the
    /// joint limits (a real arm beyond them is what must be braked; its
    /// rates clamped to the rate limits unless a recent admitted state
    /// gives them); otherwise the last admitted state's while it is recent
    /// (within the state timeout), and nothing after that.
    fn safe_reading(
        &self,
        state: &JointState,
        fault: Option<&StateFault>,
    ) -> (Option<[f64; N]>, Option<[f64; N]>) {
        let recent = u64::from(self.safety.state_timeout_periods);
        let admitted = self
            .last_admitted
            .filter(|a| state.sequence.abs_diff(a.sequence) <= recent);
        match fault {
            None => (Some(state.positions::<N>()), Some(state.velocities::<N>())),
            Some(StateFault::PositionLimit { .. } | StateFault::VelocityLimit { .. }) => {
                let limit = self.safety.limits.velocity_rad_s;
                let own = state.velocities::<N>();
                let qd = admitted.map_or_else(
                    || std::array::from_fn(|i| own[i].clamp(-limit[i], limit[i])),
                    |a| a.qd_rad_s,
                );
                (Some(state.positions::<N>()), Some(qd))
            }
            Some(_) => (admitted.map(|a| a.q_rad), admitted.map(|a| a.qd_rad_s)),
        }
    }

    /// The one way a torque leaves the controller. Its type says it passed
    /// the limit check (the core's cycle or the safe action made it).
    fn publish_command(
        &mut self,
        answering: &JointState,
        tau: BoundedArmTorque<N>,
        flags: u32,
    ) -> Result<BoundedArmTorque<N>, DaemonError> {
        self.sequence += 1;
        let mut cmd = TorqueCommand::new(self.sequence, flags, answering, tau);
        cmd.publish_time_ns = monotonic_ns();
        self.ports.publish_torque(&cmd)?;
        Ok(tau)
    }

    /// Mode and telemetry bits saying why the safe action holds the arm
    /// (inactive or stopped); 0 while active.
    fn hold_bits(&self) -> (u32, u32) {
        match self.lifecycle {
            Lifecycle::Active => (0, 0),
            Lifecycle::Inactive => (mode::INACTIVE, fault::INACTIVE),
            Lifecycle::Stopped => (mode::OPERATOR_STOP, fault::OPERATOR_STOP),
        }
    }

    /// Between two cycles: applies what the control thread asked, without
    /// blocking and without allocation (a law is rebuilt inline).
    fn poll_control(&mut self) {
        while let Some(command) = self.mailbox.next() {
            let started = monotonic_ns();
            let outcome = match command {
                LoopCommand::Transition(t) => self.lifecycle.after(t).inspect(|&after| {
                    if t == Transition::Activate {
                        // The explicit reset: a latched fault opens, the law
                        // starts from a clean warm start.
                        self.supervisor.clear_latch();
                        self.controller.reset();
                    }
                    let last = self.last.map(|s| s.sequence);
                    self.path_clock.lifecycle_changed(after, last);
                    self.lifecycle = after;
                    self.status.set_lifecycle(after);
                }),
                LoopCommand::Apply(change) => {
                    if let Some(safety) = self.controller.apply(&change) {
                        self.safety = safety;
                        self.supervisor.set_joint_limits(safety.limits);
                        self.safe = self.safe.reconfigured(
                            safety.safe_action,
                            safety.damping_nm_s_rad,
                            safety.hold_gains,
                            self.arm_limits,
                        );
                    }
                    Ok(self.lifecycle)
                }
            };
            if outcome.is_ok() {
                self.reconfigured = true;
            }
            self.mailbox.ack(LoopAck {
                outcome,
                effective_after_state: self.last.map_or(u64::MAX, |s| s.sequence),
            });
            if outcome.is_ok() {
                let r = &mut self.report;
                r.control_changes += 1;
                r.control_apply_max_ns = r
                    .control_apply_max_ns
                    .max(monotonic_ns().saturating_sub(started));
            }
        }
    }

    fn publish_telemetry(&mut self, lateness_ns: i64) {
        let hold = self.hold_bits().1;
        let t = &mut self.telemetry;
        t.fault_flags |= hold;
        if std::mem::take(&mut self.reconfigured) {
            t.fault_flags |= fault::RECONFIGURED;
        }
        t.sequence = self.sequence;
        t.wakeup_lateness_ns = lateness_ns;
        t.overruns = self.report.overruns;
        t.stale_states = self.report.stale_states;
        t.cycles = self.report.cycles;
        // OVERRUN: a cycle since the last record ran past its deadline.
        if self.report.overruns > self.overruns_flagged {
            t.fault_flags |= fault::OVERRUN;
            self.overruns_flagged = self.report.overruns;
        }
        t.publish_time_ns = monotonic_ns();
        if self.ports.publish_telemetry(t).is_err() {
            self.report.telemetry_errors += 1;
        }
        let r = &self.report;
        self.status.record(&CycleFigures {
            lifecycle: None,
            fault_flags: self.telemetry.fault_flags,
            plant_status_flags: self.last.map_or(0, |s| s.status_flags),
            cycles: r.cycles,
            overruns: r.overruns,
            stale_states: r.stale_states,
            state_faults: r.state_faults,
            safe_commands: r.safe_commands,
            last_state: self.last.map(|s| (s.sequence, s.publish_time_ns)),
        });
    }

    /// One cycle on a judged state: read → decide (done) → law → bound →
    /// publish. No allocation, no logging.
    fn answer(
        &mut self,
        state: &JointState,
        decision: Decision,
        lateness_ns: i64,
    ) -> Result<(), DaemonError> {
        let started = monotonic_ns();
        let q_rad = state.positions::<N>();
        let qd_rad_s = state.velocities::<N>();
        let plant_fault = if state.status_flags & status::FAULT_MASK != 0 {
            fault::PLANT_FAULT
        } else {
            0
        };
        self.last = Some(*state);
        self.report.last_state_sequence = Some(state.sequence);
        let (Decision::Control { restart } | Decision::SafeAction { restart, .. }) = decision;
        if restart {
            // A new plant session: its path starts again (the law's carried
            // state is reset before it runs).
            self.report.plant_restarts += 1;
            self.path_clock = PathClock::new(self.lifecycle);
        }
        match decision {
            Decision::Control { .. } if !self.lifecycle.is_active() => {
                // Inactive or stopped: the state is good, the safe action
                // answers it on its own reading.
                self.last_admitted = Some(Admitted::of(state));
                let (hold_mode, hold_fault) = self.hold_bits();
                self.command_safe(
                    state,
                    None,
                    mode::SAFE_STOP | hold_mode,
                    fault::SAFE_STOP | hold_fault | plant_fault,
                )?;
                self.controller.reset();
            }
            Decision::Control { restart } => {
                if restart {
                    self.controller.reset();
                }
                let t_s = self.time_of_step(state.sequence);
                let step = self
                    .controller
                    .cycle(t_s, &q_rad, &qd_rad_s, &mut self.telemetry);
                let mut flags = mode::ACTIVE;
                if step.saturated {
                    flags |= mode::SATURATED;
                }
                if step.fallback {
                    flags |= mode::FALLBACK;
                }
                let tau = self.publish_command(state, step.tau, flags)?;
                self.safe.release();
                self.last_admitted = Some(Admitted::of(state));
                let t = &mut self.telemetry;
                t.state_sequence = state.sequence;
                t.tau_nm = padded(tau.to_array());
                t.fault_flags = plant_fault;
                if step.fallback {
                    t.fault_flags |= fault::QP_FAILED;
                }
                if step.tracking_lost {
                    t.fault_flags |= fault::TRACKING_LOST;
                }
            }
            Decision::SafeAction { fault, .. } => {
                match &fault {
                    Some(f) => self.count_refusal(f),
                    // Latched, but this state itself passed every check.
                    None => self.last_admitted = Some(Admitted::of(state)),
                }
                let bits = fault.map_or(0, |f| class_bit(f.class()))
                    | latched_bits(self.supervisor.latched())
                    | fault::SAFE_STOP
                    | plant_fault;
                self.command_safe(
                    state,
                    fault.as_ref(),
                    mode::SAFE_STOP | mode::FAULT | self.hold_bits().0,
                    bits,
                )?;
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

    fn count_refusal(&mut self, f: &StateFault) {
        self.report.state_faults += 1;
        if f.class() == FaultClass::OutOfSequence {
            self.report.out_of_sequence_states += 1;
        }
    }

    /// Commands the safe action answering `state` (refused for `fault`,
    /// if it was), with `mode_flags` on the command and telemetry fault
    /// `bits`.
    fn command_safe(
        &mut self,
        state: &JointState,
        fault: Option<&StateFault>,
        mode_flags: u32,
        bits: u32,
    ) -> Result<(), DaemonError> {
        let (q, qd) = self.safe_reading(state, fault);
        let tau = self.safe.torque(q.as_ref(), qd.as_ref());
        let tau = self.publish_command(state, tau, mode_flags)?;
        self.report.safe_commands += 1;
        // Telemetry describes the measured state of this cycle too: where the
        // tip is and where it should be, not the last controlled cycle's.
        let t_s = self.time_of_step(state.sequence);
        self.controller.observe(
            t_s,
            &state.positions::<N>(),
            &state.velocities::<N>(),
            &mut self.telemetry,
        );
        let t = &mut self.telemetry;
        t.state_sequence = state.sequence;
        t.tau_nm = padded(tau.to_array());
        t.fault_flags = bits;
        Ok(())
    }

    /// A realtime deadline passed without a fresh state.
    fn on_missing_state(&mut self, lateness_ns: i64) -> Result<(), DaemonError> {
        self.report.stale_states += 1;
        if self.supervisor.missed_period() {
            if let Some(last) = self.last {
                let bits =
                    fault::NO_STATE | fault::SAFE_STOP | latched_bits(self.supervisor.latched());
                let flags = mode::SAFE_STOP | mode::FAULT | self.hold_bits().0;
                // No reading this period: the safe action holds on what it
                // knew (the hold: gravity at its anchor).
                let tau = self.safe.torque(None, None);
                self.publish_command(&last, tau, flags)?;
                self.report.safe_commands += 1;
                let t = &mut self.telemetry;
                t.tau_nm = padded(tau.to_array());
                t.fault_flags = bits;
                self.controller.reset();
                self.publish_telemetry(lateness_ns);
            }
        }
        Ok(())
    }

    fn finished(&self, hold: bool) -> bool {
        !hold && self.last.is_some_and(|s| s.sequence >= self.steps)
    }

    /// Waits for the next state that is not a re-send, until `until_ns` (or
    /// forever when None), and has the supervisor judge it.
    fn next_state(
        &mut self,
        until_ns: Option<u64>,
    ) -> Result<Option<(JointState, Decision)>, DaemonError> {
        let mut waiting_log_at = monotonic_ns() + SECOND_NS;
        let mut waited_s = 0u64;
        loop {
            if stop_requested() {
                return Ok(None);
            }
            self.poll_control();
            let now = monotonic_ns();
            if now >= waiting_log_at {
                // Only an unbounded wait gets here: lockstep, or before the
                // first state.
                waited_s += 1;
                waiting_log_at += SECOND_NS;
                self.status.set_rate(0.0);
                self.rate_mark = (now, self.report.cycles);
                tracing::info!(
                    waited_s,
                    "waiting for plant: no joint state on {} for {waited_s} s",
                    self.state_service
                );
            }
            if until_ns.is_some_and(|u| now >= u) {
                return Ok(None);
            }
            let left = until_ns.map_or(STOP_POLL, |u| Duration::from_nanos(u - now).min(STOP_POLL));
            // None after a signal too: the loop checks the stop flag.
            let got = self.ports.next_state(self.wait, left)?;
            match got {
                Some(s) => {
                    let decision = self.supervisor.decide_joints(
                        s.sequence,
                        s.publish_time_ns,
                        monotonic_ns(),
                        &s.positions::<N>(),
                        &s.velocities::<N>(),
                        s.status_flags & status::FAULT_SENSOR != 0,
                    );
                    if let Some(decision) = decision {
                        return Ok(Some((s, decision)));
                    }
                }
                None if self.wait == WaitMode::BusyPoll => std::hint::spin_loop(),
                None => {}
            }
        }
    }

    /// Publishes the safe action answering the last state, on shutdown:
    /// on the last admitted reading, so that a hold begins where the arm
    /// was (the plant's watchdog takes over from there).
    fn command_stop(&mut self) {
        if let Some(last) = self.last {
            let admitted = self.last_admitted;
            let tau = self.safe.torque(
                admitted.as_ref().map(|a| &a.q_rad),
                admitted.as_ref().map(|a| &a.qd_rad_s),
            );
            let _ = self.publish_command(&last, tau, mode::SAFE_STOP);
        }
    }

    /// The once-per-second summary, logged between cycles, and the rate
    /// achieved over it for the status; the first one after the path was
    /// lost also warns once (`warned`).
    fn log_last_second(
        &mut self,
        logged: &mut (u64, u64, u64, u64),
        last_seen: &mut Option<u64>,
        warned: &mut bool,
    ) {
        if let (false, Some(t)) = (*warned, self.controller.tracking_lost_at_s()) {
            let tracking = &self.tracking;
            tracing::warn!(
                "controller: tracking lost at t = {t:.3} s: the path error stayed above {} mm for {} s",
                tracking.lost_error_m * 1e3,
                tracking.lost_after_s
            );
            *warned = true;
        }
        let now = monotonic_ns();
        let (at, cycles) = self.rate_mark;
        let elapsed_s = now.saturating_sub(at) as f64 * 1e-9;
        if elapsed_s > 0.0 {
            self.status
                .set_rate((self.report.cycles - cycles) as f64 / elapsed_s);
        }
        self.rate_mark = (now, self.report.cycles);
        let newest = self.last.map(|s| s.sequence);
        // Realtime after the first state: no new state in a whole second
        // (an unbounded wait, in lockstep or before the first state, says
        // so itself in `next_state`).
        let realtime = self.clock == ClockMode::Realtime;
        if realtime && newest.is_some() && newest == *last_seen {
            tracing::info!(
                "waiting for plant: no new joint state on {} in the last second",
                self.state_service
            );
        }
        *last_seen = newest;
        let r = &self.report;
        tracing::info!(
            cycles = r.cycles - logged.0,
            overruns = r.overruns - logged.1,
            stale = r.stale_states - logged.2,
            safe = r.safe_commands - logged.3,
            last_state = r.last_state_sequence.unwrap_or(0),
            "controller: last second"
        );
        *logged = (r.cycles, r.overruns, r.stale_states, r.safe_commands);
    }
}

/// Runs the controller daemon on a SCARA scenario until the path's end, a
/// signal, or an error.
pub fn run(
    scenario: &Scenario,
    options: &ControllerOptions,
) -> Result<ControllerReport, DaemonError> {
    let cfg = &scenario.config;
    let arm_limits = scenario.arm_limits();
    let setup = LoopSetup::<ARM_JOINTS> {
        ipc: cfg.ipc.clone(),
        realtime: cfg.realtime,
        robot: cfg.robot.name.clone(),
        law_name: cfg.law.kind.name(),
        control_period_s: scenario.control_period_s,
        steps: scenario.steps,
        common_safety: cfg.safety,
        safety: LoopSafety::scara(&cfg.safety),
        arm_limits,
        model: scenario.controller_chain(),
        tracking: cfg.tracking,
        live: Live::Scara(cfg.clone()),
    };
    let core = ScaraCore {
        // A held controller has no last step: its plans run past the path's end.
        controller: scenario
            .make_controller()
            .with_run_end_s((!options.hold).then(|| scenario.time_of_step(scenario.steps))),
        torque_limits: scenario.limits,
        arm_limits,
        control_period_s: scenario.control_period_s,
    };
    run_loop(setup, core, options)
}

/// Runs the controller daemon on an arm scenario (any URDF arm, its joint
/// count dispatched) until the path's end, a signal, or an error.
pub fn run_arm(
    scenario: &ArmScenario,
    options: &ControllerOptions,
) -> Result<ControllerReport, DaemonError> {
    dispatch(scenario, ArmRun(options)).map_err(|e| DaemonError::Scenario(e.to_string()))?
}

/// Runs the controller daemon on a scenario of either format until its end
/// (signal handlers installed first), then writes its report to `report`
/// (JSON) when given: the one entry point of `pointwise controller` and of
/// the lean `pointwise-controller` binary.
pub fn serve(
    scenario: &AnyScenario,
    options: &ControllerOptions,
    report: Option<&std::path::Path>,
) -> Result<(), Box<dyn std::error::Error>> {
    super::install_signal_handlers();
    let done = match scenario {
        AnyScenario::Arm(arm) => run_arm(arm, options)?,
        AnyScenario::Scara(scara) => run(scara, options)?,
    };
    if let Some(path) = report {
        super::report::write_report(path, &done)?;
    }
    Ok(())
}

struct ArmRun<'a>(&'a ControllerOptions);

impl WithJointCount for ArmRun<'_> {
    type Output = Result<ControllerReport, DaemonError>;
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        let bad = |e: pointwise_core::settings::SettingsError| DaemonError::Scenario(e.to_string());
        let cfg = &scenario.config;
        let safety = &scenario.safety;
        let setup = LoopSetup::<N> {
            ipc: cfg.ipc.clone(),
            realtime: cfg.realtime,
            robot: cfg.robot.name.clone(),
            law_name: cfg.law.kind.name(),
            control_period_s: scenario.control_period_s,
            steps: scenario.steps,
            common_safety: safety.common,
            safety: LoopSafety::arm(safety),
            arm_limits: scenario.limits::<N>().map_err(bad)?,
            model: scenario.controller_chain::<N>().map_err(bad)?,
            tracking: cfg.tracking,
            live: Live::Arm(ArmParameters::new(scenario.clone())),
        };
        let core = ArmCore {
            controller: scenario.make_controller::<N>().map_err(bad)?,
        };
        run_loop(setup, core, self.0)
    }
}

/// The loop for `N` joints around the control core `core`.
fn run_loop<const N: usize, C: ControlCore<N>>(
    setup: LoopSetup<N>,
    core: C,
    options: &ControllerOptions,
) -> Result<ControllerReport, DaemonError> {
    let names = ServiceNames::new(&setup.ipc.prefix, &setup.robot);
    let node_name = options
        .node_name
        .as_deref()
        .unwrap_or("pointwise-controller");
    let ports = ControllerPorts::open(&names, node_name, N)?;
    let start = if options.inactive {
        Lifecycle::Inactive
    } else {
        Lifecycle::Active
    };
    let status = Arc::new(LoopStatus::new(start));
    let (link, loop_side) = mailbox();
    let control = ControlThread::start(
        &names,
        node_name,
        setup.ipc.clock,
        setup.live,
        setup.law_name,
        status.clone(),
        link,
    )?;
    let grant = apply_realtime(
        setup.realtime.controller_core,
        setup.realtime.fifo_priority,
        setup.realtime.lock_memory,
    );
    for w in &grant.warnings {
        tracing::warn!("{w}");
    }
    let clock = setup.ipc.clock;
    // Lockstep time is not wall-clock time: only realtime checks a state's age.
    let (gate, mut pacer) = match clock {
        ClockMode::Realtime => (
            StateGate::from_config(&setup.common_safety, setup.control_period_s),
            Pacer::Realtime(RealtimePacer::new(
                setup.control_period_s,
                setup.realtime.spin_finish_s,
            )),
        ),
        ClockMode::Lockstep => (
            StateGate::new(
                u64::MAX,
                u64::from(setup.common_safety.state_timeout_periods),
            ),
            Pacer::Lockstep(LockstepPacer),
        ),
    };
    let mut lp = Loop {
        ports,
        controller: core,
        control_period_s: setup.control_period_s,
        steps: setup.steps,
        wait: setup.ipc.wait,
        clock,
        tracking: setup.tracking,
        safety: setup.safety,
        arm_limits: setup.arm_limits,
        safe: SafeResponse::new(
            setup.safety.safe_action,
            setup.safety.damping_nm_s_rad,
            setup.safety.hold_gains,
            setup.model,
            setup.arm_limits,
        ),
        path_clock: PathClock::new(start),
        supervisor: StateSupervisor::with_limits(
            gate,
            setup.safety.limits,
            setup.common_safety.recovery,
            setup.common_safety.state_timeout_periods,
        ),
        report: ControllerReport {
            clock,
            sched_fifo: grant.sched_fifo,
            pinned_core: grant.pinned_core,
            memory_locked: grant.memory_locked,
            ..ControllerReport::default()
        },
        lateness: LatencyHistogram::new(),
        compute: LatencyHistogram::new(),
        sequence: 0,
        telemetry: Telemetry::default(),
        last: None,
        last_admitted: None,
        overruns_flagged: 0,
        lifecycle: start,
        mailbox: loop_side,
        status: status.clone(),
        reconfigured: false,
        rate_mark: (monotonic_ns(), 0),
        state_service: names.joint_state.clone(),
    };
    tracing::info!(
        robot = %setup.robot,
        joints = N,
        law = setup.law_name,
        clock = %lp.report.clock,
        lifecycle = start.name(),
        "controller attached to {}",
        names.torque_cmd
    );

    let mut log_at = monotonic_ns() + SECOND_NS;
    let mut logged = (0u64, 0u64, 0u64, 0u64);
    let mut tracking_warned = false;
    let mut last_seen = None;
    let stop_reason = loop {
        if stop_requested() {
            break StopReason::Signal;
        }
        if lp.finished(options.hold) {
            break StopReason::EndOfPath;
        }
        match pacer.tick(&mut lp)? {
            Tick::State(state, decision, late) => {
                lp.answer(&state, decision, late)?;
                pacer.cycle_done(Some(&state), &mut lp.report);
            }
            Tick::Missing(late) => {
                lp.on_missing_state(late)?;
                pacer.cycle_done(None, &mut lp.report);
            }
            Tick::Idle => {}
        }
        lp.poll_control();
        let now = monotonic_ns();
        if now >= log_at {
            log_at = now + SECOND_NS;
            lp.log_last_second(&mut logged, &mut last_seen, &mut tracking_warned);
        }
    };
    if stop_reason == StopReason::Signal {
        lp.command_stop();
    }
    lp.report.control_log = control.finish();
    lp.report.overruns += pacer.missed();
    lp.report.stop_reason = Some(stop_reason);
    lp.report.refused_messages = lp.ports.refused_messages();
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
