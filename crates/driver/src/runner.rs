//! The driver runner: one loop that turns any [`Hardware`] (realtime) or
//! [`Simulator`] (realtime or lockstep) into a pointwise plant process (IPC,
//! clocks, timing, watchdog, torque bound, report).

use std::fmt;
use std::time::Duration;

use super::hardware::{Hardware, HardwareError, HardwareState, Simulator};
use super::watchdog::{CommandWatchdog, Verdict};
use crate::config::{ClockMode, SafetyConfig, Scenario, WaitMode};
use crate::ipc::{
    monotonic_ns, status, CycleError, IpcError, JointState, PlantPorts, ServiceNames, SetupError,
    TorqueCommand, MAX_JOINTS,
};
use crate::plant_control::{lifecycle_code, PlantAck, PlantControl, PlantControlLoopSide};
use crate::report::{PlantReport, StopReason};
use crate::rt::{apply_realtime, DeadlineTimer, LatencyHistogram};
use crate::signals::stop_requested;
use pointwise_core::arm::{ArmTorqueLimits, BoundedArmTorque};
use pointwise_core::control::hold::SafeResponse;
use pointwise_core::control::lifecycle::Lifecycle;
use std::sync::atomic::Ordering;

/// How often an unanswered state is re-sent while the plant waits without a
/// deadline (before the first answer, and in lockstep), and how often a
/// blocking wait re-checks for a stop request.
pub const RESEND_INTERVAL: Duration = Duration::from_millis(50);

/// How long the runner waits for the answer to the scenario's last state
/// before it stops.
pub const FINAL_ANSWER_WAIT: Duration = Duration::from_millis(200);

/// Everything the runner of an `N`-joint arm needs beyond the hardware.
#[derive(Debug, Clone)]
pub struct RunnerConfig<const N: usize> {
    /// Service names of the robot.
    pub names: ServiceNames,
    /// iceoryx2 node name.
    pub node_name: String,
    /// How waits for a command are done.
    pub wait: WaitMode,
    /// Control period T (s).
    pub control_period_s: f64,
    /// Publish states k = 0..=N and stop; `None` runs until a signal.
    pub steps: Option<u64>,
    /// The actuator bound every written torque is clipped to (N·m).
    pub limits: ArmTorqueLimits<N>,
    /// Watchdog timeout and recovery rule (its safe action and per-joint
    /// arrays are the SCARA's; the runner commands `safe_response`).
    pub safety: SafetyConfig,
    /// What the runner commands while the watchdog is tripped or the
    /// lifecycle holds the arm: zero torque, the damping brake, or the hold
    /// of the pose where the safe action began on the arm's own model
    /// (gravity compensated).
    pub safe_response: SafeResponse<N>,
    /// CPU core to pin the loop to.
    pub core: Option<usize>,
    /// SCHED_FIFO priority (0 = normal scheduler).
    pub fifo_priority: u8,
    /// mlockall before the loop.
    pub lock_memory: bool,
    /// Busy-wait this long before each deadline (s).
    pub spin_finish_s: f64,
}

impl RunnerConfig<2> {
    /// The plant's settings of a validated SCARA scenario (node `pointwise-plant`).
    pub fn from_scenario(scenario: &Scenario) -> Self {
        let cfg = &scenario.config;
        Self {
            names: ServiceNames::new(&cfg.ipc.prefix, &cfg.robot.name),
            node_name: "pointwise-plant".into(),
            wait: cfg.ipc.wait,
            control_period_s: scenario.control_period_s,
            steps: Some(scenario.steps),
            limits: scenario.arm_limits(),
            safety: cfg.safety,
            safe_response: scenario.safe_response(scenario.true_chain()),
            core: cfg.realtime.plant_core,
            fifo_priority: cfg.realtime.fifo_priority,
            lock_memory: cfg.realtime.lock_memory,
            spin_finish_s: cfg.realtime.spin_finish_s,
        }
    }
}

impl<const N: usize> RunnerConfig<N> {
    /// The plant's settings of a validated arm scenario of `N` joints (node
    /// `pointwise-plant`); `None` when the arm has another joint count.
    pub fn from_arm_scenario(scenario: &crate::config::ArmScenario) -> Option<Self> {
        let cfg = &scenario.config;
        Some(Self {
            names: ServiceNames::new(&cfg.ipc.prefix, &cfg.robot.name),
            node_name: "pointwise-plant".into(),
            wait: cfg.ipc.wait,
            control_period_s: scenario.control_period_s,
            steps: Some(scenario.steps),
            limits: scenario.limits::<N>().ok()?,
            safety: scenario.safety.common,
            safe_response: scenario.safety.response(
                scenario.true_chain::<N>().ok()?,
                scenario.limits::<N>().ok()?,
            ),
            core: cfg.realtime.plant_core,
            fifo_priority: cfg.realtime.fifo_priority,
            lock_memory: cfg.realtime.lock_memory,
            spin_finish_s: cfg.realtime.spin_finish_s,
        })
    }
}

/// Why a driver run failed.
#[derive(Debug)]
#[non_exhaustive]
pub enum DriverError {
    /// Shared-memory transport failure.
    Ipc(IpcError),
    /// The hardware reported an error; the runner wrote zero torque (if it
    /// could) and disabled it before returning.
    Hardware(HardwareError),
    /// The control period is not a finite number > 0 (s).
    InvalidPeriod(f64),
    /// The arm's joint count is 0 or above [`MAX_JOINTS`] (count).
    JointCount(usize),
}

impl fmt::Display for DriverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Hardware(e) => write!(f, "{e}"),
            Self::InvalidPeriod(p) => {
                write!(f, "control period {p} s must be a finite number > 0")
            }
            Self::JointCount(n) => {
                write!(
                    f,
                    "an arm of {n} joints: the wire carries 1 to {MAX_JOINTS}"
                )
            }
        }
    }
}

impl std::error::Error for DriverError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Ipc(e) => Some(e),
            Self::Hardware(e) => Some(e),
            _ => None,
        }
    }
}

impl From<IpcError> for DriverError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

impl From<SetupError> for DriverError {
    fn from(e: SetupError) -> Self {
        Self::Ipc(e.into())
    }
}

impl From<CycleError> for DriverError {
    fn from(e: CycleError) -> Self {
        Self::Ipc(e.into())
    }
}

impl From<HardwareError> for DriverError {
    fn from(e: HardwareError) -> Self {
        Self::Hardware(e)
    }
}

/// How a period passes on the runner's hardware: a real arm moves by itself,
/// a simulator is advanced by one period.
type EndPeriod<H> = fn(&mut H, f64) -> Result<(), HardwareError>;

struct Runner<'h, const N: usize, H: Hardware<N>> {
    hw: &'h mut H,
    end_period: EndPeriod<H>,
    clock: ClockMode,
    ports: PlantPorts,
    cfg: RunnerConfig<N>,
    report: PlantReport,
    rtt: LatencyHistogram,
    trip_latency: LatencyHistogram,
    watchdog: CommandWatchdog,
    /// The newest accepted command (None until the first arrives).
    held: Option<TorqueCommand>,
    /// Its torque, bounded once on arrival.
    held_tau: BoundedArmTorque<N>,
    /// The last state read from the hardware.
    reading: HardwareState<N>,
    last_published: Option<JointState>,
    /// CLOCK_MONOTONIC when the last fresh command arrived (ns).
    last_fresh_ns: u64,
    /// Sticky: some command had to be clipped.
    saturated: bool,
    /// Whether commands are applied (the plant control service changes it).
    lifecycle: Lifecycle,
    /// The loop's end of the plant control thread: mailbox and figures.
    control: PlantControlLoopSide,
    /// Periods with the safe action written (watchdog or lifecycle).
    safe_periods: u64,
    /// The safe action and the pose it holds.
    safe: SafeResponse<N>,
    /// The hardware's own brakes hold the arm (see [`Hardware::set_brakes`]).
    braked: bool,
    /// Time (ns) and periods at the last rate measurement.
    rate_mark: (u64, u64),
}

impl<const N: usize, H: Hardware<N>> Runner<'_, N, H> {
    /// Between periods: applies a lifecycle transition asked through the
    /// plant control service, without blocking or allocation.
    fn poll_control(&mut self) {
        while let Some(t) = self.control.mailbox.next() {
            let outcome = self.lifecycle.after(t);
            if let Ok(after) = outcome {
                self.lifecycle = after;
                self.control
                    .status
                    .lifecycle
                    .store(lifecycle_code(after), Ordering::Relaxed);
            }
            self.control.mailbox.ack(PlantAck {
                outcome,
                effective_after_state: self.last_published.map_or(u64::MAX, |s| s.sequence),
            });
        }
    }

    /// Stores this period's figures for the plant control service.
    fn record_status(&mut self) {
        let o = Ordering::Relaxed;
        let st = &self.control.status;
        st.periods.store(self.report.periods, o);
        st.late_commands.store(self.report.late_commands, o);
        st.watchdog_trips.store(self.report.watchdog_trips, o);
        st.safe_periods.store(self.safe_periods, o);
        st.last_command_ns.store(self.last_fresh_ns, o);
        if let Some(s) = &self.last_published {
            st.status_flags.store(s.status_flags, o);
            st.last_state_sequence.store(s.sequence, o);
        }
        let now = monotonic_ns();
        let (at, periods) = self.rate_mark;
        if now >= at + 1_000_000_000 {
            let hz = (self.report.periods - periods) as f64 / ((now - at) as f64 * 1e-9);
            st.rate_hz_bits.store(hz.to_bits(), o);
            self.rate_mark = (now, self.report.periods);
        }
    }

    fn latest_sequence(&self) -> u64 {
        self.last_published.map_or(0, |s| s.sequence)
    }

    fn read_and_publish(&mut self, k: u64) -> Result<(), DriverError> {
        self.reading = self.hw.read_state()?;
        let r = &self.reading;
        let mut msg = JointState::new(k, r.time_ns, r.q_rad, r.qd_rad_s);
        msg.status_flags = self.hw.status_flags();
        if !r.is_finite() {
            msg.status_flags |= status::FAULT_SENSOR;
        }
        if self.clock == ClockMode::Lockstep {
            msg.status_flags |= status::LOCKSTEP;
        }
        if self.saturated {
            msg.status_flags |= status::SATURATED_COMMAND;
        }
        if self.watchdog.is_tripped() {
            msg.status_flags |= status::FAULT_WATCHDOG;
        }
        if !self.lifecycle.is_active() {
            msg.status_flags |= status::HELD;
        }
        if self.braked {
            msg.status_flags |= status::BRAKED;
        }
        if self.held.is_some() && !self.answers_last() {
            msg.status_flags |= status::STALE_COMMAND;
        }
        msg.publish_time_ns = monotonic_ns();
        self.ports.publish_state(&msg)?;
        self.report.states_published += 1;
        self.last_published = Some(msg);
        Ok(())
    }

    /// Publishes the last state again with a new publish time, so that a
    /// controller that attached after it was first sent receives it.
    fn republish(&mut self) -> Result<(), DriverError> {
        if let Some(mut msg) = self.last_published {
            msg.publish_time_ns = monotonic_ns();
            self.ports.publish_state(&msg)?;
            self.last_published = Some(msg);
        }
        Ok(())
    }

    /// The plant side's one limit check: the bounded, finite torque of a
    /// received command; counts a clipped one.
    fn bounded(&mut self, cmd: &TorqueCommand) -> BoundedArmTorque<N> {
        // The port refused any command for another joint count.
        let tau = cmd.torques::<N>().into();
        if !self.cfg.limits.contains(&tau) {
            self.report.out_of_bounds_commands += 1;
            self.saturated = true;
        }
        self.cfg.limits.bound(&tau).0
    }

    /// Takes in one command. A command answering a state not yet published
    /// (a previous plant instance's) is dropped. One that answers the latest
    /// state is applied at once when the watchdog allows.
    fn accept(&mut self, cmd: TorqueCommand, arrival_ns: u64) -> Result<(), DriverError> {
        let Some(last) = self.last_published else {
            self.report.unmatched_commands += 1;
            return Ok(());
        };
        if cmd.state_sequence > last.sequence {
            self.report.unmatched_commands += 1;
            return Ok(());
        }
        if cmd.state_sequence == last.sequence && cmd.state_publish_time_ns == last.publish_time_ns
        {
            self.rtt
                .record(arrival_ns.saturating_sub(last.publish_time_ns) as i64);
        }
        if self.watchdog.is_fresh(last.sequence, cmd.state_sequence) {
            self.last_fresh_ns = arrival_ns;
        }
        let tau = self.bounded(&cmd);
        self.held = Some(cmd);
        self.held_tau = tau;
        if cmd.state_sequence == last.sequence && self.lifecycle.is_active() {
            match self.watchdog.check(last.sequence, Some(cmd.state_sequence)) {
                Verdict::Command => {
                    self.release_safe_action()?;
                    self.hw.write_torque(tau)?;
                }
                Verdict::Recovered => {
                    self.report.watchdog_recoveries += 1;
                    self.release_safe_action()?;
                    self.hw.write_torque(tau)?;
                }
                Verdict::Tripped | Verdict::SafeAction => {}
            }
        }
        Ok(())
    }

    /// Commands apply again: brakes released, and the next safe action
    /// holds the pose it begins at.
    fn release_safe_action(&mut self) -> Result<(), DriverError> {
        if self.braked {
            self.braked = self.hw.set_brakes(false)?;
        }
        self.safe.release();
        Ok(())
    }

    fn answers_last(&self) -> bool {
        match (&self.held, &self.last_published) {
            (Some(c), Some(s)) => c.state_sequence == s.sequence,
            _ => false,
        }
    }

    /// Drains every queued command without blocking.
    fn take_queued(&mut self) -> Result<(), DriverError> {
        while let Some(c) = self.ports.latest_torque()? {
            self.accept(c, monotonic_ns())?;
        }
        Ok(())
    }

    /// Waits for the command answering the last state until `until_ns`
    /// (`None`: without a deadline, re-sending the state every
    /// [`RESEND_INTERVAL`]). False when it did not come (or a stop request).
    fn wait_answer(&mut self, until_ns: Option<u64>) -> Result<bool, DriverError> {
        let resend_ns = RESEND_INTERVAL.as_nanos() as u64;
        let mut resend_at = monotonic_ns() + resend_ns;
        loop {
            if self.answers_last() {
                return Ok(true);
            }
            if stop_requested() {
                return Ok(false);
            }
            self.poll_control();
            let now = monotonic_ns();
            if until_ns.is_some_and(|u| now >= u) {
                return Ok(false);
            }
            let left = until_ns.map_or(RESEND_INTERVAL, |u| {
                Duration::from_nanos(u - now).min(RESEND_INTERVAL)
            });
            // None after a signal too: the loop checks the stop flag.
            let got = self.ports.next_torque(self.cfg.wait, left)?;
            if let Some(c) = got {
                self.accept(c, monotonic_ns())?;
            } else if until_ns.is_none() && monotonic_ns() >= resend_at {
                self.republish()?;
                resend_at = monotonic_ns() + resend_ns;
            }
        }
    }

    /// The period boundary: the watchdog decides between the held command
    /// and the safe action, the torque is written, and a simulator advances.
    fn step_period(&mut self) -> Result<(), DriverError> {
        let latest = self.latest_sequence();
        let verdict = self
            .watchdog
            .check(latest, self.held.map(|c| c.state_sequence));
        if verdict.is_safe_action() {
            self.report.watchdog_periods += 1;
        }
        // Inactive or stopped through the control service: the safe action
        // whatever the controller commands.
        let tau = if verdict.is_safe_action() || !self.lifecycle.is_active() {
            self.safe_periods += 1;
            if !self.braked {
                self.braked = self.hw.set_brakes(true)?;
            }
            if self.braked {
                BoundedArmTorque::zero()
            } else {
                let r = &self.reading;
                self.safe.torque(Some(&r.q_rad), Some(&r.qd_rad_s))
            }
        } else {
            if verdict == Verdict::Recovered {
                self.report.watchdog_recoveries += 1;
            }
            self.release_safe_action()?;
            self.held_tau
        };
        self.hw.write_torque(tau)?;
        if verdict == Verdict::Tripped {
            self.report.watchdog_trips += 1;
            let since = self.last_fresh_ns;
            self.trip_latency
                .record(monotonic_ns().saturating_sub(since) as i64);
        }
        match self.held {
            None => self.report.periods_without_command += 1,
            Some(_) if !self.answers_last() => self.report.late_commands += 1,
            Some(_) => {}
        }
        (self.end_period)(self.hw, self.cfg.control_period_s)?;
        self.report.periods += 1;
        self.record_status();
        Ok(())
    }

    /// The loop: each period the pacer lets the period end, the watchdog
    /// decides and the torque is written (`step_period`), the arm is read
    /// and its state published, and the answer is awaited as the pacer says.
    fn run(&mut self) -> Result<StopReason, DriverError> {
        let period_ns = (self.cfg.control_period_s * 1e9).round() as u64;
        let spin_ns = (self.cfg.spin_finish_s * 1e9).round() as u64;
        let mut pacer = PlantPacer::new(self.clock, period_ns, spin_ns);
        let last = self.cfg.steps;
        let mut k = 0u64;
        let reason = loop {
            self.poll_control();
            self.control
                .status
                .missed_deadlines
                .store(pacer.missed(), Ordering::Relaxed);
            if k > 0 {
                if pacer.is_realtime() {
                    // Take whatever arrived late in the last period.
                    self.take_queued()?;
                }
                pacer.wait_for_period_end();
                self.step_period()?;
            }
            if stop_requested() {
                break StopReason::Signal;
            }
            self.read_and_publish(k)?;
            let is_last = last.is_some_and(|n| k >= n);
            let answered = self.wait_answer(pacer.answer_deadline(k, is_last))?;
            pacer.answer_taken(k);
            if !answered && stop_requested() {
                break StopReason::Signal;
            }
            if is_last {
                break StopReason::EndOfPath;
            }
            k += 1;
        };
        self.report.missed_deadlines = pacer.missed();
        Ok(reason)
    }
}

/// How a plant's periods are paced, one policy per clock (as the controller
/// has its lockstep and realtime pacers).
enum PlantPacer {
    /// Every state waits for its answer; no clock.
    Lockstep,
    /// Absolute deadlines every period, started once state 0 is answered.
    Realtime {
        timer: DeadlineTimer,
        period_ns: u64,
        spin_ns: u64,
    },
}

impl PlantPacer {
    fn new(clock: ClockMode, period_ns: u64, spin_ns: u64) -> Self {
        match clock {
            ClockMode::Lockstep => Self::Lockstep,
            ClockMode::Realtime => Self::Realtime {
                timer: DeadlineTimer::new(monotonic_ns(), period_ns, spin_ns),
                period_ns,
                spin_ns,
            },
        }
    }

    fn is_realtime(&self) -> bool {
        matches!(self, Self::Realtime { .. })
    }

    /// Realtime: sleeps (then spins) until the period's deadline.
    fn wait_for_period_end(&mut self) {
        if let Self::Realtime { timer, .. } = self {
            timer.wait();
        }
    }

    /// Until when the answer to state `k` is awaited (CLOCK_MONOTONIC ns);
    /// `None`: without a deadline, re-sending the state. The last state's
    /// answer gets [`FINAL_ANSWER_WAIT`]; state 0 in realtime waits for a
    /// controller to attach; every other realtime state waits until the
    /// spin before the next deadline.
    fn answer_deadline(&self, k: u64, is_last: bool) -> Option<u64> {
        match self {
            Self::Realtime { .. } if k == 0 => None,
            _ if is_last => Some(monotonic_ns() + FINAL_ANSWER_WAIT.as_nanos() as u64),
            Self::Lockstep => None,
            Self::Realtime { timer, spin_ns, .. } => {
                Some(timer.next_deadline_ns().saturating_sub(*spin_ns))
            }
        }
    }

    /// After waiting for the answer to state `k`: the realtime clock starts
    /// with the answer to state 0 (the drive is enabled once a controller
    /// answers).
    fn answer_taken(&mut self, k: u64) {
        if let Self::Realtime {
            timer,
            period_ns,
            spin_ns,
        } = self
        {
            if k == 0 {
                *timer = DeadlineTimer::new(monotonic_ns() + *period_ns, *period_ns, *spin_ns);
            }
        }
    }

    /// Deadlines the realtime clock skipped (0 in lockstep).
    fn missed(&self) -> u64 {
        match self {
            Self::Realtime { timer, .. } => timer.missed(),
            Self::Lockstep => 0,
        }
    }
}

/// Runs the real arm `hardware` as the plant of `config.names.robot`, on the
/// realtime clock, until the last step
/// (`config.steps`) or a stop request (SIGINT/SIGTERM with
/// [`install_signal_handlers`](crate::signals::install_signal_handlers), or
/// [`request_stop`](crate::signals::request_stop)).
///
/// Setup (ports, real-time settings, `enable`) may allocate and log; the loop
/// does neither, apart from iceoryx2's own per-sample allocation. On the way
/// out (normal or error) the runner writes zero torque and calls `disable`.
///
/// The realtime clock: state 0 is published and re-sent every [`RESEND_INTERVAL`]
///   until a controller answers; the periodic clock starts then. At each
///   deadline the watchdog picks the command or the safe action, the torque
///   is written, a simulator advances one period, and the next state is read
///   and published.
pub fn run<const N: usize, H: Hardware<N>>(
    hardware: &mut H,
    config: &RunnerConfig<N>,
) -> Result<PlantReport, DriverError> {
    run_with(hardware, |_, _| Ok(()), ClockMode::Realtime, config)
}

/// Runs the simulated arm `simulator` as the plant of `config.names.robot` on
/// either clock, as [`run`] does a real arm; after each period's torque is
/// written, the simulator advances one period.
///
/// * realtime: as [`run`].
/// * lockstep: each state waits for its answer (re-sent every
///   [`RESEND_INTERVAL`]) before the simulator advances. Simulated time
///   stands still while waiting, so the watchdog, which counts plant periods,
///   never fires in lockstep: no period passes without an answer.
pub fn run_simulator<const N: usize, S: Simulator<N>>(
    simulator: &mut S,
    clock: ClockMode,
    config: &RunnerConfig<N>,
) -> Result<PlantReport, DriverError> {
    run_with(simulator, S::advance, clock, config)
}

fn run_with<const N: usize, H: Hardware<N>>(
    hardware: &mut H,
    end_period: EndPeriod<H>,
    clock: ClockMode,
    config: &RunnerConfig<N>,
) -> Result<PlantReport, DriverError> {
    let p = config.control_period_s;
    if !(p.is_finite() && p > 0.0) {
        return Err(DriverError::InvalidPeriod(p));
    }
    if !(1..=MAX_JOINTS).contains(&N) {
        return Err(DriverError::JointCount(N));
    }
    let ports = PlantPorts::open(&config.names, &config.node_name, N)?;
    // Its thread starts before the loop's real-time settings (normal
    // scheduling, any core).
    let (plant_control, control) = PlantControl::start(&config.names, &config.node_name, clock)?;
    let grant = apply_realtime(config.core, config.fifo_priority, config.lock_memory);
    for w in &grant.warnings {
        tracing::warn!("{w}");
    }
    hardware.enable()?;
    let mut runner = Runner {
        hw: hardware,
        end_period,
        clock,
        ports,
        report: PlantReport {
            clock,
            sched_fifo: grant.sched_fifo,
            pinned_core: grant.pinned_core,
            ..PlantReport::default()
        },
        rtt: LatencyHistogram::new(),
        trip_latency: LatencyHistogram::new(),
        watchdog: CommandWatchdog::new(
            config.safety.command_timeout_periods,
            config.safety.recovery,
        ),
        held: None,
        held_tau: BoundedArmTorque::zero(),
        reading: HardwareState::default(),
        last_published: None,
        last_fresh_ns: monotonic_ns(),
        saturated: false,
        lifecycle: Lifecycle::Active,
        control,
        safe_periods: 0,
        safe: config.safe_response,
        braked: false,
        rate_mark: (monotonic_ns(), 0),
        cfg: config.clone(),
    };
    tracing::info!(
        robot = %config.names.robot,
        clock = %runner.report.clock,
        steps = ?config.steps,
        "plant publishing on {}",
        config.names.joint_state
    );
    let result = runner.run();
    // Leave the arm without torque whatever happened, then power down.
    let zero = runner.hw.write_torque(BoundedArmTorque::zero());
    let disabled = runner.hw.disable();
    drop(plant_control);
    let reason = result?;
    zero?;
    disabled?;
    let mut report = runner.report;
    report.stop_reason = Some(reason);
    report.refused_messages = runner.ports.refused_messages();
    report.loop_rtt_ns = runner.rtt.percentiles();
    report.watchdog_time_to_safe_ns = runner.trip_latency.percentiles();
    report.watchdog_tripped_at_end = runner.watchdog.is_tripped();
    tracing::info!(
        periods = report.periods,
        late = report.late_commands,
        out_of_bounds = report.out_of_bounds_commands,
        watchdog_trips = report.watchdog_trips,
        reason = %reason,
        "plant stopped"
    );
    Ok(report)
}
