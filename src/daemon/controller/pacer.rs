//! The two pacers of the controller's loop: lockstep answers every state as
//! it arrives; realtime runs on absolute deadlines a little ahead of the
//! plant's state stream.

use super::*;

/// What a pacer hands the loop for one cycle.
pub(super) enum Tick {
    /// A state to answer, judged, with the cycle's wake-up lateness (ns).
    State(JointState, Decision, i64),
    /// A realtime deadline passed without a state (wake-up lateness, ns).
    Missing(i64),
    /// Nothing this time (a stop request or a wait that ended empty).
    Idle,
}

/// Lockstep: every state is answered as it arrives; the plant waits for it.
pub(super) struct LockstepPacer;

impl LockstepPacer {
    pub(super) fn tick<const N: usize, C: ControlCore<N>>(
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
pub(super) struct RealtimePacer {
    timer: Option<DeadlineTimer>,
    period_ns: u64,
    lead_ns: u64,
    spin_ns: u64,
    /// The deadline of the cycle in progress (ns).
    deadline_ns: u64,
}

impl RealtimePacer {
    pub(super) fn new(control_period_s: f64, spin_finish_s: f64) -> Self {
        let period_ns = (control_period_s * 1e9).round() as u64;
        Self {
            timer: None,
            period_ns,
            lead_ns: period_ns / 5,
            spin_ns: (spin_finish_s * 1e9).round() as u64,
            deadline_ns: 0,
        }
    }

    pub(super) fn tick<const N: usize, C: ControlCore<N>>(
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
    pub(super) fn cycle_done(
        &mut self,
        answered: Option<&JointState>,
        report: &mut ControllerReport,
    ) {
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
pub(super) enum Pacer {
    Lockstep(LockstepPacer),
    Realtime(RealtimePacer),
}

impl Pacer {
    pub(super) fn tick<const N: usize, C: ControlCore<N>>(
        &mut self,
        lp: &mut Loop<N, C>,
    ) -> Result<Tick, DaemonError> {
        match self {
            Self::Lockstep(p) => p.tick(lp),
            Self::Realtime(p) => p.tick(lp),
        }
    }

    pub(super) fn cycle_done(
        &mut self,
        answered: Option<&JointState>,
        report: &mut ControllerReport,
    ) {
        if let Self::Realtime(p) = self {
            p.cycle_done(answered, report);
        }
    }

    /// Deadlines the realtime timer skipped (0 in lockstep).
    pub(super) fn missed(&self) -> u64 {
        match self {
            Self::Realtime(RealtimePacer { timer: Some(t), .. }) => t.missed(),
            _ => 0,
        }
    }
}
