//! The controller's state supervisor: pure decision logic with no clock of
//! its own (the caller passes the time), the controller-side twin of the
//! plant's command watchdog. For every arriving joint state it decides
//! whether the law may run on it or the safe action must answer it, and why;
//! for every period without a state it says when the safe action is due; and
//! it keeps the latch of `explicit-reset` recovery.

use super::safety::{Admission, FaultRecovery, SafetyConfig, StateFault, StateGate, StateLimits};
use crate::model::JointState2;

/// The kinds of refused state, as the latch remembers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultClass {
    /// Non-finite, or outside the joint angle or speed limits.
    BadState,
    /// Older than the state timeout.
    Stale,
    /// Backwards or jumped sequence number.
    OutOfSequence,
}

impl StateFault {
    /// Which kind of refusal this is.
    pub fn class(&self) -> FaultClass {
        match self {
            Self::NonFinite | Self::PositionLimit { .. } | Self::VelocityLimit { .. } => {
                FaultClass::BadState
            }
            Self::SensorFault => FaultClass::BadState,
            Self::Stale { .. } | Self::FromTheFuture { .. } => FaultClass::Stale,
            Self::OutOfSequence { .. } | Self::SequenceJump { .. } => FaultClass::OutOfSequence,
        }
    }
}

/// The fault classes seen since the latch closed; empty while not latched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LatchedFaults(u8);

impl LatchedFaults {
    /// True when no fault is latched.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// True when `class` is among the latched faults.
    pub fn contains(self, class: FaultClass) -> bool {
        self.0 & Self::bit(class) != 0
    }

    fn insert(&mut self, class: FaultClass) {
        self.0 |= Self::bit(class);
    }

    fn bit(class: FaultClass) -> u8 {
        match class {
            FaultClass::BadState => 1,
            FaultClass::Stale => 2,
            FaultClass::OutOfSequence => 4,
        }
    }
}

/// What to do with one arriving state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Run the law on it. `restart`: the plant began a new session (sequence
    /// back at 0), so the law's carried state must be reset first.
    Control {
        /// A new plant session.
        restart: bool,
    },
    /// Answer it with the safe action: the state was refused (`fault`), or
    /// a fault is latched (`fault` may then be `None`).
    SafeAction {
        /// Why this state was refused, if it was.
        fault: Option<StateFault>,
        /// A new plant session (counted even when the state is refused).
        restart: bool,
    },
}

/// The supervisor of one controller run of an `N`-joint arm (the SCARA's
/// by default).
#[derive(Debug, Clone)]
pub struct StateSupervisor<const N: usize = 2> {
    gate: StateGate,
    limits: StateLimits<N>,
    recovery: FaultRecovery,
    latched: LatchedFaults,
    missing_periods: u32,
    missing_limit: u32,
}

impl StateSupervisor {
    /// A supervisor judging sequence and age with `gate` and values with the
    /// `safety` settings' joint limits and recovery rule; the safe action is
    /// due after `safety.state_timeout_periods` periods without a state.
    pub fn new(gate: StateGate, safety: &SafetyConfig) -> Self {
        Self::with_limits(
            gate,
            StateLimits::from_config(safety),
            safety.recovery,
            safety.state_timeout_periods,
        )
    }

    /// Judges the state `measured` with sequence `seq`, published at
    /// `publish_ns` and checked at `now_ns` (ns, one clock); `sensor_fault`
    /// when the driver flagged the reading itself as faulty. `None` for a
    /// re-send of a state already judged: ignore it.
    ///
    /// Order: sequence and age first, then the driver's own fault flag, then
    /// the values against the joint limits.
    pub fn decide(
        &mut self,
        seq: u64,
        publish_ns: u64,
        now_ns: u64,
        measured: &JointState2,
        sensor_fault: bool,
    ) -> Option<Decision> {
        let (q, qd) = (measured.q.into(), measured.qd.into());
        self.decide_joints(seq, publish_ns, now_ns, &q, &qd, sensor_fault)
    }

    /// Judges the values of later states with the joint limits of `safety`
    /// (changed while running); sequence, age and recovery rule stay.
    pub fn set_limits(&mut self, safety: &SafetyConfig) {
        self.limits = StateLimits::from_config(safety);
    }
}

impl<const N: usize> StateSupervisor<N> {
    /// A supervisor of an `N`-joint arm judging sequence and age with
    /// `gate`, values with `limits`, leaving faults as `recovery` says; the
    /// safe action is due after `state_timeout_periods` periods without a
    /// state.
    pub fn with_limits(
        gate: StateGate,
        limits: StateLimits<N>,
        recovery: FaultRecovery,
        state_timeout_periods: u32,
    ) -> Self {
        Self {
            gate,
            limits,
            recovery,
            latched: LatchedFaults::default(),
            missing_periods: 0,
            missing_limit: state_timeout_periods.max(1),
        }
    }

    /// Judges the values of later states with `limits` (changed while
    /// running); sequence, age, latch and recovery rule stay.
    pub fn set_joint_limits(&mut self, limits: StateLimits<N>) {
        self.limits = limits;
    }

    /// [`decide`](StateSupervisor::decide) on the joint positions `q_rad`
    /// and rates `qd_rad_s` of an `N`-joint arm.
    pub fn decide_joints(
        &mut self,
        seq: u64,
        publish_ns: u64,
        now_ns: u64,
        q_rad: &[f64; N],
        qd_rad_s: &[f64; N],
        sensor_fault: bool,
    ) -> Option<Decision> {
        let values = |limits: &StateLimits<N>| {
            if sensor_fault {
                Some(StateFault::SensorFault)
            } else {
                limits.check_joints(q_rad, qd_rad_s).err()
            }
        };
        let (fault, restart) = match self.gate.admit(seq, publish_ns, now_ns) {
            Admission::Duplicate => return None,
            Admission::Fault(f) => (Some(f), false),
            Admission::Restart => (values(&self.limits), true),
            Admission::Fresh => (values(&self.limits), false),
        };
        self.missing_periods = 0;
        if let Some(f) = &fault {
            if self.recovery == FaultRecovery::ExplicitReset {
                self.latched.insert(f.class());
            }
        }
        Some(match (fault, self.latched.is_empty()) {
            (None, true) => Decision::Control { restart },
            (fault, _) => Decision::SafeAction { fault, restart },
        })
    }

    /// A period passed without a state: true once the safe action is due
    /// (`state_timeout_periods` periods in a row), and every period after.
    pub fn missed_period(&mut self) -> bool {
        self.missing_periods = self.missing_periods.saturating_add(1);
        self.missing_periods >= self.missing_limit
    }

    /// The latched faults (`explicit-reset` recovery); empty otherwise.
    pub fn latched(&self) -> LatchedFaults {
        self.latched
    }

    /// Opens the latch: the explicit reset of `explicit-reset` recovery (an
    /// operator's `activate`). The next valid state is controlled again.
    pub fn clear_latch(&mut self) {
        self.latched = LatchedFaults::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Joint2;

    const MS: u64 = 1_000_000;

    fn at_rest() -> JointState2 {
        JointState2 {
            q: Joint2::new(0.1, 1.0),
            qd: Joint2::zeros(),
        }
    }

    fn supervisor(recovery: FaultRecovery) -> StateSupervisor {
        let safety = SafetyConfig {
            recovery,
            ..SafetyConfig::default()
        };
        StateSupervisor::new(StateGate::new(3 * MS, 3), &safety)
    }

    #[test]
    fn fresh_states_are_controlled_resends_ignored_and_bad_ones_refused() {
        let mut s = supervisor(FaultRecovery::OnFreshInput);
        let ok = at_rest();
        assert_eq!(
            s.decide(0, 0, 1, &ok, false),
            Some(Decision::Control { restart: false })
        );
        assert_eq!(s.decide(0, 0, 2, &ok, false), None, "a re-send");
        let mut bad = ok;
        bad.qd[0] = 25.0;
        assert_eq!(
            s.decide(1, MS, MS + 1, &bad, false),
            Some(Decision::SafeAction {
                fault: Some(StateFault::VelocityLimit {
                    joint: 0,
                    qd_rad_s: 25.0
                }),
                restart: false
            })
        );
        assert_eq!(
            s.decide(2, 2 * MS, 2 * MS + 1, &ok, false),
            Some(Decision::Control { restart: false })
        );
        assert!(s.latched().is_empty());
        assert_eq!(
            s.decide(0, 3 * MS, 3 * MS + 1, &ok, false),
            Some(Decision::Control { restart: true })
        );
    }

    #[test]
    fn a_reading_the_driver_flagged_is_refused_even_when_finite() {
        let mut s = supervisor(FaultRecovery::OnFreshInput);
        assert_eq!(
            s.decide(0, 0, 1, &at_rest(), true),
            Some(Decision::SafeAction {
                fault: Some(StateFault::SensorFault),
                restart: false
            })
        );
        assert_eq!(StateFault::SensorFault.class(), FaultClass::BadState);
        assert_eq!(
            s.decide(1, MS, MS, &at_rest(), false),
            Some(Decision::Control { restart: false })
        );
    }

    #[test]
    fn explicit_reset_latches_every_fault_class_until_restart_of_the_daemon() {
        let mut s = supervisor(FaultRecovery::ExplicitReset);
        let ok = at_rest();
        assert_eq!(
            s.decide(0, 0, 1, &ok, false),
            Some(Decision::Control { restart: false })
        );
        assert!(matches!(
            s.decide(1, 0, 10 * MS, &ok, false),
            Some(Decision::SafeAction {
                fault: Some(StateFault::Stale { .. }),
                ..
            })
        ));
        assert_eq!(
            s.decide(2, 10 * MS, 10 * MS, &ok, false),
            Some(Decision::SafeAction {
                fault: None,
                restart: false
            }),
            "latched: a good state is still answered safely"
        );
        assert!(s.latched().contains(FaultClass::Stale));
        assert!(!s.latched().contains(FaultClass::BadState));
        let mut bad = ok;
        bad.q[1] = f64::NAN;
        s.decide(3, 11 * MS, 11 * MS, &bad, false);
        assert!(s.latched().contains(FaultClass::BadState));
    }

    #[test]
    fn clear_latch_is_the_explicit_reset_and_new_limits_judge_later_states() {
        let mut s = supervisor(FaultRecovery::ExplicitReset);
        let ok = at_rest();
        s.decide(0, 0, 1, &ok, false);
        let mut fast = ok;
        fast.qd[0] = 25.0;
        assert!(matches!(
            s.decide(1, MS, MS, &fast, false),
            Some(Decision::SafeAction { fault: Some(_), .. })
        ));
        assert!(!s.latched().is_empty());
        s.clear_latch();
        assert!(s.latched().is_empty());
        assert_eq!(
            s.decide(2, 2 * MS, 2 * MS, &ok, false),
            Some(Decision::Control { restart: false })
        );
        s.set_limits(&SafetyConfig {
            joint_velocity_limit_rad_s: [30.0, 30.0],
            ..SafetyConfig::default()
        });
        assert_eq!(
            s.decide(3, 3 * MS, 3 * MS, &fast, false),
            Some(Decision::Control { restart: false })
        );
    }

    #[test]
    fn the_safe_action_is_due_after_the_timeout_in_periods_and_a_state_resets_the_count() {
        let mut s = supervisor(FaultRecovery::OnFreshInput);
        assert!(!s.missed_period());
        assert!(!s.missed_period());
        assert!(s.missed_period(), "third period without a state");
        assert!(s.missed_period(), "and every period after");
        s.decide(0, 0, 0, &at_rest(), false);
        assert!(!s.missed_period());
    }
}
