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
//! The loop is generic over the joint count N; its control core
//! ([`ControlCore`]) is the one controller core, `ArmController<N, D>`, on
//! the SCARA's closed form (N = 2, [`run`]) or any URDF arm's chain
//! ([`run_arm`], N dispatched from the scenario). The ports refuse states
//! of another joint count.
//!
//! Nothing is logged and nothing is allocated by this code inside a cycle;
//! statistics go to preallocated storage and a once-per-second summary is
//! logged between cycles. (iceoryx2 0.10's `loan_uninit` itself makes one small
//! heap allocation per published sample; see the book's "Processes and
//! layers", docs/src/concepts/architecture.md.)
//!
//! The files follow the seams: `pacer` (who paces a cycle), `cycle` (what a
//! cycle does: judge, answer, publish, the control service's mailbox), and
//! this one (the set-up from a scenario of either format and the run).

mod cycle;
mod pacer;

use pacer::{LockstepPacer, Pacer, RealtimePacer, Tick};

use super::control::{
    mailbox, ControlMailbox, ControlThread, CycleFigures, Live, LoopAck, LoopCommand, LoopStatus,
};
use super::core::{ArmCore, ControlCore, LoopSafety};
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
    // A held controller has no last step: its plans run past the path's end.
    let run_end_s = if options.hold {
        f64::INFINITY
    } else {
        scenario.time_of_step(scenario.steps)
    };
    let core = ArmCore {
        controller: scenario.make_controller().with_run_end(run_end_s),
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
