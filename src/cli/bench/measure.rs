//! Latency benchmark harness: how late, how often, and why, in one run.
//!
//! Every figure is measured side by side in the same run:
//! * the transport floor: a raw iceoryx2 ping-pong with the real message types
//!   (JointState out, TorqueCommand back) between this process and an echo
//!   child, busy-poll and event-driven, each pinned to its own core;
//! * the full loop: this process plays the plant (the real model, integrated
//!   every period) against the real `pointwise controller` running the real law;
//!   round trip from publishing state k to receiving the torque answering k;
//! * wake-up lateness of an absolute-deadline loop, sleep-only against
//!   sleep-then-spin, with and without SCHED_FIFO;
//! * each law's compute time per cycle, in-process, on the paper scenario;
//! * what stalls a pinned SCHED_FIFO thread on this machine, and who
//!   (scheduler, interrupts, hypervisor): [`super::stalls`].

use pointwise::config::{
    ArmConfig, ArmScenario, ClockMode, Config, IpcConfig, RealtimeConfig, Scenario, TimingConfig,
    WaitMode,
};
use pointwise::daemon::stop_requested;
use pointwise::ipc::{
    monotonic_ns, ControllerPorts, IpcError, JointState, PlantPorts, ServiceNames, SetupError,
    TorqueCommand, JOINTS,
};
use pointwise::law::{BoundedTorque, LawKind};
use pointwise::plant::ArmPlant;
use pointwise::rt::{apply_realtime, DeadlineTimer, LatencySamples, Percentiles};
use pointwise::settings::SettingsError;
use pointwise_core::arm::{ArmTorqueLimits, BoundedArmTorque};
use pointwise_core::model::{ArmDynamics, Scara, SerialChain};
use serde::Serialize;
use std::time::Duration;

/// One round-trip series: its percentiles and its raw samples (ns).
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Percentiles of the samples.
    pub percentiles: Percentiles,
    /// The samples (ns), in order.
    pub samples: Vec<i64>,
    /// Requests that got no answer within a period.
    pub lost: u64,
}

impl Series {
    fn from(samples: LatencySamples, lost: u64) -> Self {
        Self {
            percentiles: samples.percentiles(),
            samples: samples.values().to_vec(),
            lost,
        }
    }
}

/// Which role's busy or event waiting a ping-pong uses.
fn wait_for_answer(
    ports: &mut PlantPorts,
    seq: u64,
    mode: WaitMode,
    until_ns: u64,
) -> Result<Option<(u64, TorqueCommand)>, IpcError> {
    loop {
        let now = monotonic_ns();
        if now >= until_ns {
            return Ok(None);
        }
        let got = ports.next_torque(mode, Duration::from_nanos(until_ns - now))?;
        if let Some(c) = got {
            if c.state_sequence == seq {
                return Ok(Some((monotonic_ns(), c)));
            }
        }
    }
}

/// The plant side of a [`ping`]: what the bench process integrates and
/// publishes for an arm of `N` joints, whichever model it is.
pub trait LoopPlant<const N: usize> {
    /// A torque command that has passed the scenario's limit check (N·m, N).
    type Command: Copy;
    /// The command held until the first answer: zero torque.
    fn zero_command(&self) -> Self::Command;
    /// What the sensors report: joint positions (rad, m) and rates (rad/s, m/s).
    fn measure(&mut self) -> ([f64; N], [f64; N]);
    /// Integrates one control period under the held `command`.
    fn step(&mut self, command: &Self::Command);
    /// A received torque (N·m, N) bounded by the scenario's limits (zero when
    /// not finite): a message on the wire is anybody's.
    fn bound(&self, torque_nm: [f64; N]) -> Self::Command;
    /// Control time of step k (s), the state's plant time.
    fn time_of_step_s(&self, k: u64) -> f64;
}

/// The raw floor's plant side: the SCARA's two joints at rest at 0, time 0,
/// nothing integrated, nothing bounded (the echo answers zero torque).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoPlant;

impl LoopPlant<JOINTS> for NoPlant {
    type Command = ();
    fn zero_command(&self) {}
    fn measure(&mut self) -> ([f64; JOINTS], [f64; JOINTS]) {
        ([0.0; JOINTS], [0.0; JOINTS])
    }
    fn step(&mut self, _command: &()) {}
    fn bound(&self, _torque_nm: [f64; JOINTS]) {}
    fn time_of_step_s(&self, _k: u64) -> f64 {
        0.0
    }
}

/// A scenario's full-loop plant side: the core's `ArmPlant<N, D>` of the
/// scenario's true arm (a URDF arm's chain; the SCARA's closed form,
/// [`ArmLoop::scara`]) under the scenario's torque limits.
pub struct ArmLoop<const N: usize, D = SerialChain<N>> {
    plant: ArmPlant<N, D>,
    limits: ArmTorqueLimits<N>,
    control_period_s: f64,
}

impl ArmLoop<2, Scara> {
    /// The SCARA scenario's plant at its initial state.
    pub fn scara(scenario: &Scenario) -> Self {
        Self {
            plant: scenario.make_plant(),
            limits: scenario.arm_limits(),
            control_period_s: scenario.control_period_s,
        }
    }
}

impl<const N: usize> ArmLoop<N> {
    /// The plant of `scenario` at its initial state; an error when the arm
    /// has not `N` joints.
    pub fn new(scenario: &ArmScenario) -> Result<Self, SettingsError> {
        Ok(Self {
            plant: scenario.make_plant::<N>()?,
            limits: scenario.limits::<N>()?,
            control_period_s: scenario.control_period_s,
        })
    }
}

impl<const N: usize, D: ArmDynamics<N>> LoopPlant<N> for ArmLoop<N, D> {
    type Command = BoundedArmTorque<N>;
    fn zero_command(&self) -> BoundedArmTorque<N> {
        BoundedArmTorque::zero()
    }
    fn measure(&mut self) -> ([f64; N], [f64; N]) {
        let m = self.plant.measure();
        (m.q.into(), m.qd.into())
    }
    fn step(&mut self, command: &BoundedArmTorque<N>) {
        self.plant.step(command);
    }
    fn bound(&self, torque_nm: [f64; N]) -> BoundedArmTorque<N> {
        self.limits.bound(&torque_nm.into()).0
    }
    /// t_k = k T, computed as every process computes it.
    fn time_of_step_s(&self, k: u64) -> f64 {
        k as f64 * self.control_period_s
    }
}

/// Pings `count` states of `plant` (`N` joints) at `period_ns` (sleep, then
/// spin the last `spin_ns`) and records the round trips; integrates the
/// plant under each bounded answer before the next state (the full loop;
/// [`NoPlant`] for the raw floor).
pub fn ping<const N: usize, P: LoopPlant<N>>(
    names: &ServiceNames,
    mode: WaitMode,
    period_ns: u64,
    spin_ns: u64,
    count: u64,
    plant: &mut P,
) -> Result<Series, IpcError> {
    let mut ports = PlantPorts::open(names, "pointwise-bench-ping", N)?;
    let mut samples = LatencySamples::with_capacity(count as usize);
    let mut lost = 0;
    // Wait until the peer answers, re-sending state 0 meanwhile.
    let warm_deadline = monotonic_ns() + 10_000_000_000;
    let mut answered = false;
    while !answered && monotonic_ns() < warm_deadline && !stop_requested() {
        let (q, qd) = plant.measure();
        let mut s = JointState::new(0, 0, q, qd);
        s.publish_time_ns = monotonic_ns();
        ports.publish_state(&s)?;
        answered = wait_for_answer(&mut ports, 0, mode, monotonic_ns() + 50_000_000)?.is_some();
    }
    if !answered {
        return Err(SetupError::PeerMissing {
            service: names.torque_cmd.as_str().into(),
        }
        .into());
    }
    let spin_ns = spin_ns.min(period_ns / 2);
    let mut timer = DeadlineTimer::new(monotonic_ns() + period_ns, period_ns, spin_ns);
    let mut held = plant.zero_command();
    for seq in 1..=count {
        if stop_requested() {
            break;
        }
        timer.wait();
        plant.step(&held);
        let (q, qd) = plant.measure();
        let mut s = JointState::new(seq, (plant.time_of_step_s(seq) * 1e9) as u64, q, qd);
        s.publish_time_ns = monotonic_ns();
        ports.publish_state(&s)?;
        let until = timer.next_deadline_ns().saturating_sub(spin_ns);
        match wait_for_answer(&mut ports, seq, mode, until)? {
            Some((at, c)) => {
                samples.record(at.saturating_sub(s.publish_time_ns) as i64);
                held = plant.bound(c.torques::<N>());
            }
            None => lost += 1,
        }
    }
    Ok(Series::from(samples, lost))
}

/// The echo side of the raw ping-pong: answers every state with a torque
/// command at once, no law, until a signal.
pub fn echo(names: &ServiceNames, mode: WaitMode) -> Result<u64, IpcError> {
    let mut ports = ControllerPorts::open(names, "pointwise-bench-echo", JOINTS)?;
    let mut answered = 0;
    let mut seq = 0;
    while !stop_requested() {
        let got = ports.next_state(mode, Duration::from_millis(50))?;
        if let Some(s) = got {
            seq += 1;
            let mut c = TorqueCommand::scara(seq, 0, &s, BoundedTorque::ZERO);
            c.publish_time_ns = monotonic_ns();
            ports.publish_torque(&c)?;
            answered += 1;
        }
    }
    Ok(answered)
}

/// How a deadline loop waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WakeStrategy {
    /// clock_nanosleep to the deadline.
    SleepOnly,
    /// clock_nanosleep to shortly before the deadline, then spin.
    SleepThenSpin,
}

/// How one deadline loop woke up (ns).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct WakeFigures {
    /// Actual wake-up minus its absolute deadline.
    pub lateness: Percentiles,
    /// |time between consecutive wake-ups − the period|; a skipped deadline
    /// shows as a whole period.
    pub period_error: Percentiles,
}

/// Wake-up lateness and period error of `count` absolute deadlines at
/// `period_ns` on this thread; sleep-then-spin spins the last `spin_ns` (at
/// most half a period).
pub fn wakeup_lateness(
    period_ns: u64,
    spin_ns: u64,
    count: u64,
    strategy: WakeStrategy,
) -> WakeFigures {
    let spin = match strategy {
        WakeStrategy::SleepOnly => 0,
        WakeStrategy::SleepThenSpin => spin_ns.min(period_ns / 2),
    };
    let mut timer = DeadlineTimer::new(monotonic_ns() + period_ns, period_ns, spin);
    let mut lateness = LatencySamples::with_capacity(count as usize);
    let mut period_error = LatencySamples::with_capacity(count as usize);
    let mut previous_wake: Option<i64> = None;
    for _ in 0..count {
        if stop_requested() {
            break;
        }
        let (deadline, late) = timer.wait();
        lateness.record(late);
        let wake = deadline as i64 + late;
        if let Some(p) = previous_wake {
            period_error.record((wake - p - period_ns as i64).abs());
        }
        previous_wake = Some(wake);
    }
    WakeFigures {
        lateness: lateness.percentiles(),
        period_error: period_error.percentiles(),
    }
}

/// Each law's compute time per cycle (ns) on `config`'s scenario, in-process:
/// `ScaraController::step` timed on the states of an offline run, `repeats` runs.
pub fn law_compute(
    config: &Config,
    repeats: u32,
) -> Result<Vec<(LawKind, Percentiles)>, pointwise::config::ScenarioError> {
    let mut out = Vec::new();
    for law in [
        LawKind::Rmac,
        LawKind::PointwiseOptimal,
        LawKind::PdOptimal,
        LawKind::Mpc,
    ] {
        let mut c = config.clone();
        c.law.kind = law;
        let scenario = Scenario::new(c)?;
        let mut samples =
            LatencySamples::with_capacity(((scenario.steps + 1) * u64::from(repeats)) as usize);
        for _ in 0..repeats {
            let mut controller = scenario.make_controller();
            let mut plant = scenario.make_plant();
            for k in 0..=scenario.steps {
                let state = plant.measure();
                let t0 = monotonic_ns();
                let step = std::hint::black_box(controller.step(scenario.time_of_step(k), &state));
                samples.record((monotonic_ns() - t0) as i64);
                plant.step(&step.tau);
            }
        }
        out.push((law, samples.percentiles()));
    }
    Ok(out)
}

/// Applies the bench process's real-time settings (core, SCHED_FIFO) and says
/// what was granted.
pub fn pin_self(core: usize, fifo_priority: u8) -> pointwise::rt::RealtimeGrant {
    apply_realtime(Some(core), fifo_priority, true)
}

/// The full-loop scenario: `base` (the paper scenario by default) at
/// `rate_hz` for `duration_s`, real time, on `prefix`.
pub fn loop_config(
    base: &Config,
    prefix: &str,
    rate_hz: f64,
    duration_s: f64,
    wait: WaitMode,
) -> Config {
    let mut c = base.clone();
    loop_tables(
        (&mut c.ipc, &mut c.timing, &mut c.realtime),
        prefix,
        rate_hz,
        duration_s,
        wait,
    );
    c
}

/// The full-loop arm scenario: `base` at `rate_hz` for `duration_s`, real
/// time, on `prefix`, as [`loop_config`] makes the SCARA's.
pub fn arm_loop_config(
    base: &ArmConfig,
    prefix: &str,
    rate_hz: f64,
    duration_s: f64,
    wait: WaitMode,
) -> ArmConfig {
    let mut c = base.clone();
    loop_tables(
        (&mut c.ipc, &mut c.timing, &mut c.realtime),
        prefix,
        rate_hz,
        duration_s,
        wait,
    );
    c
}

/// The tables both scenario formats share, set for a full loop: the
/// services under `prefix`, the real-time clock, `wait`, a control period
/// of 1/`rate_hz` (s) with ten plant steps in it, a run of `duration_s` (s),
/// and the controller's spin capped at half a period.
fn loop_tables(
    (ipc, timing, realtime): (&mut IpcConfig, &mut TimingConfig, &mut RealtimeConfig),
    prefix: &str,
    rate_hz: f64,
    duration_s: f64,
    wait: WaitMode,
) {
    ipc.prefix = prefix.to_string();
    ipc.clock = ClockMode::Realtime;
    ipc.wait = wait;
    timing.control_period_s = 1.0 / rate_hz;
    timing.plant_step_s = timing.control_period_s / 10.0;
    timing.duration_s = Some(duration_s);
    realtime.spin_finish_s = realtime.spin_finish_s.min(0.5 / rate_hz);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wake_figures_cover_every_deadline() {
        let w = wakeup_lateness(500_000, 100_000, 20, WakeStrategy::SleepThenSpin);
        assert_eq!(w.lateness.count, 20);
        assert_eq!(w.period_error.count, 19, "one interval fewer than wake-ups");
        assert!(w.lateness.p50 >= 0.0 && w.period_error.p50 >= 0.0);
    }

    #[test]
    fn the_panda_loop_runs_at_the_loop_rate_and_bounds_what_it_receives() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        let base = ArmConfig::load(&dir.join("panda.toml")).unwrap();
        let config = arm_loop_config(&base, "unit-n7/", 2000.0, 0.25, WaitMode::BusyPoll);
        assert_eq!(config.ipc.prefix, "unit-n7/");
        assert_eq!(config.ipc.clock, ClockMode::Realtime);
        assert_eq!(config.ipc.wait, WaitMode::BusyPoll);
        assert!(config.realtime.spin_finish_s <= 0.5 / 2000.0);
        let scenario = ArmScenario::new(config, &dir).unwrap();
        assert_eq!(scenario.steps, 500, "0.25 s at 2 kHz");
        assert_eq!(scenario.substeps, 10);
        assert!(
            ArmLoop::<6>::new(&scenario).is_err(),
            "the Panda has 7 joints"
        );

        let mut plant = ArmLoop::<7>::new(&scenario).unwrap();
        let (q0, qd0) = plant.measure();
        assert_eq!(q0.to_vec(), base.start.q_rad);
        assert_eq!(qd0, [0.0; 7]);
        assert_eq!(plant.time_of_step_s(500), 0.25);
        // Clipped into (87, 87, 87, 87, 12, 12, 12) N·m; a NaN anywhere is zero.
        let tau = plant.bound([1e3, -1e3, 5.0, 0.0, 20.0, -20.0, 1.0]);
        assert_eq!(tau.to_array(), [87.0, -87.0, 5.0, 0.0, 12.0, -12.0, 1.0]);
        let mut nan = [0.0; 7];
        nan[3] = f64::NAN;
        assert_eq!(plant.bound(nan).to_array(), [0.0; 7]);
        // Unheld, the arm falls under gravity within one period.
        plant.step(&plant.zero_command());
        let (q1, qd1) = plant.measure();
        assert_ne!(q1, q0);
        assert!(qd1.iter().any(|v| v.abs() > 0.0));
    }

    #[test]
    fn law_compute_measures_every_law() {
        let mut c = Config::default();
        c.timing.duration_s = Some(0.05);
        let r = law_compute(&c, 1).unwrap();
        assert_eq!(r.len(), 4);
        assert!(r.iter().all(|(_, p)| p.count == 51 && p.p50 > 0.0));
    }
}
