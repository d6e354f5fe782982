//! The plant daemon: integrates the true arm (RK4 at the plant step) under the
//! newest torque command held constant (zero-order hold), saturates commands
//! at the actuator limits as a real drive does, and publishes the measured
//! joint state once per control period over iceoryx2.
//!
//! * `realtime`: state k is published at `start + k T` on the monotonic clock;
//!   at the next deadline the plant integrates one period with the newest
//!   command (the one answering k when it came in time) and publishes k + 1.
//! * `lockstep`: state k is published, the plant waits for the command that
//!   answers k, then integrates one period: the offline simulator's exact
//!   floating-point sequence, as fast as the CPU allows.

use pointwise::config::{ClockMode, Scenario, WaitMode};
use pointwise::daemon::{stop_requested, DaemonError, PlantReport};
use pointwise::ipc::{monotonic_ns, status, JointState, PlantPorts, ServiceNames, TorqueCommand};
use pointwise::model::Joint2;
use pointwise::rt::{apply_realtime, DeadlineTimer, LatencySamples};
use std::time::Duration;

/// How long a blocking wait sleeps before re-checking for a stop request.
const STOP_POLL: Duration = Duration::from_millis(50);
/// How long the plant waits for the answer to its last state before it stops.
const FINAL_ANSWER_WAIT: Duration = Duration::from_millis(200);

/// Options of one plant run beyond the scenario.
#[derive(Debug, Clone, Default)]
pub struct PlantRunOptions {
    /// Node name (defaults to `pointwise-plant`).
    pub node_name: Option<String>,
}

struct PlantLoop {
    ports: PlantPorts,
    plant: pointwise::plant::Plant,
    scenario: Scenario,
    report: PlantReport,
    rtt: LatencySamples,
    /// The command held by the drive (zero until the first arrives).
    held: Option<TorqueCommand>,
    last_published: Option<JointState>,
}

impl PlantLoop {
    fn publish(&mut self, k: u64) -> Result<(), DaemonError> {
        let measured = self.plant.measure();
        let mut msg = JointState::new(
            k,
            (self.scenario.time_of_step(k) * 1e9).round() as u64,
            measured.q.into(),
            measured.qd.into(),
        );
        if self.scenario.config.ipc.clock == ClockMode::Lockstep {
            msg.status_flags |= status::LOCKSTEP;
        }
        if self.report.out_of_bounds_commands > 0 {
            msg.status_flags |= status::SATURATED_COMMAND;
        }
        msg.publish_time_ns = monotonic_ns();
        self.ports.publish_state(&msg)?;
        self.report.states_published += 1;
        self.last_published = Some(msg);
        Ok(())
    }

    /// Takes in a command: records the round trip when it answers the last state.
    fn accept(&mut self, cmd: TorqueCommand, arrival_ns: u64) {
        if let Some(last) = &self.last_published {
            if cmd.state_sequence == last.sequence
                && cmd.state_publish_time_ns == last.publish_time_ns
            {
                self.rtt
                    .record(arrival_ns.saturating_sub(last.publish_time_ns) as i64);
            }
        }
        self.held = Some(cmd);
    }

    fn answers_last(&self) -> bool {
        match (&self.held, &self.last_published) {
            (Some(c), Some(s)) => c.state_sequence == s.sequence,
            _ => false,
        }
    }

    /// Publishes the last state again (new publish time), so that a controller
    /// that attached after it was first sent receives it.
    fn republish(&mut self) -> Result<(), DaemonError> {
        if let Some(mut msg) = self.last_published {
            msg.publish_time_ns = monotonic_ns();
            self.ports.publish_state(&msg)?;
            self.last_published = Some(msg);
        }
        Ok(())
    }

    /// Waits for the command answering the last state, until `until_ns`
    /// (None: forever, re-sending the state every [`STOP_POLL`] meanwhile).
    fn wait_answer(&mut self, until_ns: Option<u64>) -> Result<bool, DaemonError> {
        let mut resend_at = monotonic_ns() + STOP_POLL.as_nanos() as u64;
        loop {
            if self.answers_last() {
                return Ok(true);
            }
            if stop_requested() {
                return Ok(false);
            }
            let now = monotonic_ns();
            if until_ns.is_some_and(|u| now >= u) {
                return Ok(false);
            }
            let got = match self.scenario.config.ipc.wait {
                WaitMode::BusyPoll => {
                    let c = self.ports.latest_torque()?;
                    if c.is_none() {
                        std::hint::spin_loop();
                    }
                    c
                }
                WaitMode::Event => {
                    let left = until_ns
                        .map_or(STOP_POLL, |u| Duration::from_nanos(u - now).min(STOP_POLL));
                    match self.ports.wait_torque(left) {
                        // A signal woke the wait: the loop checks the stop flag.
                        Err(pointwise::ipc::IpcError::Interrupted { .. }) => None,
                        other => other?,
                    }
                }
            };
            if let Some(c) = got {
                self.accept(c, monotonic_ns());
            } else if until_ns.is_none() && monotonic_ns() >= resend_at {
                self.republish()?;
                resend_at = monotonic_ns() + STOP_POLL.as_nanos() as u64;
            }
        }
    }

    /// Integrates one period under the held command.
    fn integrate(&mut self) {
        let tau = match &self.held {
            Some(c) => Joint2::from(c.tau_nm),
            None => {
                self.report.periods_without_command += 1;
                Joint2::zeros()
            }
        };
        if self.held.is_some() && !self.answers_last() {
            self.report.late_commands += 1;
        }
        self.plant.step(&tau);
        self.report.periods += 1;
        self.report.out_of_bounds_commands = self.plant.out_of_bounds_commands();
    }
}

/// Runs the plant daemon through the scenario (k = 0..=N) or until a signal.
pub fn run(scenario: &Scenario, options: &PlantRunOptions) -> Result<PlantReport, DaemonError> {
    let cfg = &scenario.config;
    let names = ServiceNames::new(&cfg.ipc.prefix, &cfg.robot.name);
    let ports = PlantPorts::open(
        &names,
        options.node_name.as_deref().unwrap_or("pointwise-plant"),
    )?;
    let grant = apply_realtime(
        cfg.realtime.plant_core,
        cfg.realtime.fifo_priority,
        cfg.realtime.lock_memory,
    );
    for w in &grant.warnings {
        tracing::warn!("{w}");
    }
    let clock = cfg.ipc.clock;
    let mut lp = PlantLoop {
        ports,
        plant: scenario.make_plant(),
        scenario: scenario.clone(),
        report: PlantReport {
            clock: match clock {
                ClockMode::Realtime => "realtime".into(),
                ClockMode::Lockstep => "lockstep".into(),
            },
            sched_fifo: grant.sched_fifo,
            pinned_core: grant.pinned_core,
            ..PlantReport::default()
        },
        rtt: LatencySamples::with_capacity(scenario.steps as usize + 2),
        held: None,
        last_published: None,
    };
    tracing::info!(robot = %cfg.robot.name, clock = %lp.report.clock, steps = scenario.steps, "plant publishing on {}", names.joint_state);

    let period_ns = (scenario.control_period_s * 1e9).round() as u64;
    let spin_ns = (cfg.realtime.spin_finish_s * 1e9).round() as u64;
    let mut timer = DeadlineTimer::new(monotonic_ns(), period_ns, spin_ns);
    let mut stop_reason = "end-of-path";
    for k in 0..=scenario.steps {
        if k > 0 {
            if clock == ClockMode::Realtime {
                // Take whatever arrived late in the last period, then wait for the deadline.
                while let Some(c) = lp.ports.latest_torque()? {
                    lp.accept(c, monotonic_ns());
                }
                timer.wait();
            }
            lp.integrate();
        }
        if stop_requested() {
            stop_reason = "signal";
            break;
        }
        lp.publish(k)?;
        let answered = match clock {
            // The drive is enabled once a controller answers: the clock starts then.
            ClockMode::Realtime if k == 0 => {
                let answered = lp.wait_answer(None)?;
                timer = DeadlineTimer::new(monotonic_ns() + period_ns, period_ns, spin_ns);
                answered
            }
            ClockMode::Lockstep if k < scenario.steps => lp.wait_answer(None)?,
            ClockMode::Realtime if k < scenario.steps => {
                let until = timer.next_deadline_ns().saturating_sub(spin_ns);
                lp.wait_answer(Some(until))?
            }
            _ => lp.wait_answer(Some(monotonic_ns() + FINAL_ANSWER_WAIT.as_nanos() as u64))?,
        };
        if !answered && stop_requested() {
            stop_reason = "signal";
            break;
        }
    }
    lp.report.missed_deadlines = timer.missed();
    lp.report.stop_reason = stop_reason.into();
    lp.report.loop_rtt_ns = lp.rtt.percentiles();
    tracing::info!(
        periods = lp.report.periods,
        late = lp.report.late_commands,
        out_of_bounds = lp.report.out_of_bounds_commands,
        reason = stop_reason,
        "plant stopped"
    );
    Ok(lp.report)
}
