//! One cycle of the controller's loop: judge the state, answer it with the
//! law or the safe action, publish the bounded torque and the telemetry,
//! and serve the control service's mailbox between cycles.

use super::*;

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
    pub(super) fn poll_control(&mut self) {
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
    pub(super) fn answer(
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
    pub(super) fn on_missing_state(&mut self, lateness_ns: i64) -> Result<(), DaemonError> {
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

    pub(super) fn finished(&self, hold: bool) -> bool {
        !hold && self.last.is_some_and(|s| s.sequence >= self.steps)
    }

    /// Waits for the next state that is not a re-send, until `until_ns` (or
    /// forever when None), and has the supervisor judge it.
    pub(super) fn next_state(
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
    pub(super) fn command_stop(&mut self) {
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
    pub(super) fn log_last_second(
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
