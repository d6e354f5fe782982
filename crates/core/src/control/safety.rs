//! The controller's input checks and safe action, pure and allocation-free: a
//! joint state is fed to the law only if it is fresh, in sequence, finite and
//! inside the joint limits; otherwise the safe action ([`super::hold`]) is
//! commanded.

use super::hold::HoldGains;
use crate::model::JointState2;
use crate::settings::{at_least_one, non_negative_each, positive_each, SettingsError};
use serde::{Deserialize, Serialize};

/// What a daemon commands when it must keep the arm safe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SafeAction {
    /// Zero torque: the arm coasts.
    #[default]
    ZeroTorque,
    /// Damping brake tau = −D qd, clipped to the torque bound.
    Damping,
    /// Gravity compensation and a damped joint-space hold of the pose at
    /// which the safe action began ([`super::hold`]): an arm under gravity
    /// stays where it was.
    Hold,
}

impl SafeAction {
    /// The name in TOML and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::ZeroTorque => "zero-torque",
            Self::Damping => "damping",
            Self::Hold => "hold",
        }
    }
}

/// How a watchdog fault is left.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FaultRecovery {
    /// Leave the fault as soon as fresh, valid input resumes.
    #[default]
    OnFreshInput,
    /// Stay in the safe action until an explicit reset (a restart of the daemon).
    ExplicitReset,
}

/// Watchdogs, input checks and safe actions (issue: faults and bad input).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Plant watchdog: no fresh torque command for this many control periods
    /// starts the safe action (default 3).
    pub command_timeout_periods: u32,
    /// Controller: a joint state older than this many control periods (by its
    /// publish time) is stale and never fed to the law (default 3).
    pub state_timeout_periods: u32,
    /// Safe action of both daemons.
    pub safe_action: SafeAction,
    /// Damping of the damping brake per joint (N·m·s/rad).
    #[serde(deserialize_with = "crate::settings::exact::array")]
    pub damping_nm_s_rad: [f64; 2],
    /// Natural frequency of the `hold` safe action (rad/s).
    pub hold_frequency_rad_s: f64,
    /// Damping ratio of the `hold` safe action (1 = critically damped).
    pub hold_damping_ratio: f64,
    /// How a watchdog fault is left.
    pub recovery: FaultRecovery,
    /// Joint angle limits, lower and upper per joint (rad); a state outside is refused.
    #[serde(deserialize_with = "crate::settings::exact::array_of_arrays")]
    pub joint_position_limits_rad: [[f64; 2]; 2],
    /// Joint speed limit per joint (rad/s); a state faster is refused.
    #[serde(deserialize_with = "crate::settings::exact::array")]
    pub joint_velocity_limit_rad_s: [f64; 2],
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            command_timeout_periods: 3,
            state_timeout_periods: 3,
            safe_action: SafeAction::ZeroTorque,
            damping_nm_s_rad: [0.5, 0.2],
            hold_frequency_rad_s: HoldGains::default().frequency_rad_s,
            hold_damping_ratio: HoldGains::default().damping_ratio,
            recovery: FaultRecovery::OnFreshInput,
            joint_position_limits_rad: [
                [-2.0 * std::f64::consts::PI, 2.0 * std::f64::consts::PI],
                [-3.1, 3.1],
            ],
            joint_velocity_limit_rad_s: [20.0, 20.0],
        }
    }
}

impl SafetyConfig {
    /// Checks the settings on their own: timeouts of at least one period,
    /// damping >= 0, speed limits > 0, and angle limits finite with lower <
    /// upper. Whether the start state lies inside the limits is the scenario's
    /// check.
    pub fn validate(&self) -> Result<(), SettingsError> {
        at_least_one("command_timeout_periods", self.command_timeout_periods)?;
        at_least_one("state_timeout_periods", self.state_timeout_periods)?;
        non_negative_each("damping_nm_s_rad", &self.damping_nm_s_rad)?;
        self.hold_gains().validate()?;
        positive_each(
            "joint_velocity_limit_rad_s",
            &self.joint_velocity_limit_rad_s,
        )?;
        for (i, [lo, hi]) in self.joint_position_limits_rad.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(SettingsError::new(
                    format!("joint_position_limits_rad[{i}]"),
                    format!("[{lo}, {hi}] must be finite with lower < upper"),
                ));
            }
        }
        Ok(())
    }

    /// The gains of the `hold` safe action.
    pub fn hold_gains(&self) -> HoldGains {
        HoldGains {
            frequency_rad_s: self.hold_frequency_rad_s,
            damping_ratio: self.hold_damping_ratio,
        }
    }
}

/// Why a joint state was not fed to the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StateFault {
    /// A position or rate is NaN or infinite.
    NonFinite,
    /// Joint `joint` (0-based) is outside its angle limits (rad).
    PositionLimit {
        /// Joint index.
        joint: usize,
        /// The angle (rad).
        q_rad: f64,
    },
    /// Joint `joint` (0-based) is faster than its limit (rad/s).
    VelocityLimit {
        /// Joint index.
        joint: usize,
        /// The rate (rad/s).
        qd_rad_s: f64,
    },
    /// The state is older than the configured age (ns).
    Stale {
        /// Age at the check (ns).
        age_ns: u64,
    },
    /// The state's publish time lies ahead of the checking clock by more than
    /// the configured age: a broken timestamp, never fresh (ns).
    FromTheFuture {
        /// How far ahead (ns).
        ahead_ns: u64,
    },
    /// The driver flagged its own reading as faulty (`FAULT_SENSOR`), even if
    /// the numbers look finite.
    SensorFault,
    /// The sequence went backwards (not a restart at 0).
    OutOfSequence {
        /// Last sequence received.
        last: u64,
        /// This state's sequence.
        got: u64,
    },
    /// The sequence jumped forward by more than the allowed gap.
    SequenceJump {
        /// Last sequence received.
        last: u64,
        /// This state's sequence.
        got: u64,
    },
}

/// What the sequence and age check says about an arriving state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Admission {
    /// The next state (possibly after a small gap): feed it to the law.
    Fresh,
    /// The sequence restarted at 0: a new plant session; reset the law, then feed it.
    Restart,
    /// Already seen (a re-send): ignore it.
    Duplicate,
    /// Not usable: command the safe action.
    Fault(StateFault),
}

/// Sequence and age gate. Recovery rule: after a jump or a backwards step, the
/// state that follows the refused one by exactly one is accepted again, so two
/// consecutive states confirm a new numbering.
///
/// A jump is judged against the time that passed: with a control period, the
/// gap allowed between two states grows by one per period elapsed on the
/// checking clock since the last state arrived, so a controller that stalled
/// (and finds the plant further on) does not blame the plant for its own
/// pause. A state stamped ahead of the checking clock by more than the
/// allowed age is refused as [`StateFault::FromTheFuture`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateGate {
    last_received: Option<u64>,
    last_received_ns: u64,
    max_age_ns: u64,
    max_gap: u64,
    period_ns: Option<u64>,
}

impl StateGate {
    /// A gate refusing states older than `max_age_ns` or more than `max_gap`
    /// ahead, with no clock of its own (the gap does not grow with time: for
    /// lockstep, where the plant waits for every answer).
    pub fn new(max_age_ns: u64, max_gap: u64) -> Self {
        Self {
            last_received: None,
            last_received_ns: 0,
            max_age_ns,
            max_gap: max_gap.max(1),
            period_ns: None,
        }
    }

    /// The same gate, allowing one more state of gap per `period_ns` elapsed
    /// since the last state arrived.
    pub fn with_period(mut self, period_ns: u64) -> Self {
        self.period_ns = Some(period_ns.max(1));
        self
    }

    /// The realtime gate of a scenario's safety settings: age and gap of
    /// `state_timeout_periods` control periods, the gap growing with time.
    pub fn from_config(safety: &SafetyConfig, control_period_s: f64) -> Self {
        let periods = u64::from(safety.state_timeout_periods);
        let period_ns = (control_period_s * 1e9).round() as u64;
        Self::new(
            (periods as f64 * control_period_s * 1e9).round() as u64,
            periods,
        )
        .with_period(period_ns)
    }

    /// Judges a state with sequence `seq` published at `publish_ns`, checked at `now_ns`.
    pub fn admit(&mut self, seq: u64, publish_ns: u64, now_ns: u64) -> Admission {
        let previous = self.last_received;
        if previous == Some(seq) {
            return Admission::Duplicate;
        }
        let elapsed_ns = now_ns.saturating_sub(self.last_received_ns);
        self.last_received = Some(seq);
        self.last_received_ns = now_ns;
        let age_ns = now_ns.saturating_sub(publish_ns);
        if age_ns > self.max_age_ns {
            return Admission::Fault(StateFault::Stale { age_ns });
        }
        let ahead_ns = publish_ns.saturating_sub(now_ns);
        if ahead_ns > self.max_age_ns {
            return Admission::Fault(StateFault::FromTheFuture { ahead_ns });
        }
        let allowed_gap = match (previous, self.period_ns) {
            (Some(_), Some(p)) => self.max_gap.saturating_add(elapsed_ns / p),
            _ => self.max_gap,
        };
        match previous {
            None => Admission::Fresh,
            Some(_) if seq == 0 => Admission::Restart,
            Some(last) if seq < last => {
                Admission::Fault(StateFault::OutOfSequence { last, got: seq })
            }
            Some(last) if seq - last > allowed_gap => {
                Admission::Fault(StateFault::SequenceJump { last, got: seq })
            }
            Some(_) => Admission::Fresh,
        }
    }

    /// Forgets the last sequence (a new session).
    pub fn reset(&mut self) {
        self.last_received = None;
    }
}

/// Joint angle and rate limits a state of an `N`-joint arm must respect
/// (the SCARA's, `N = 2`, come from [`SafetyConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateLimits<const N: usize = 2> {
    /// Lower and upper angle per joint (rad).
    pub position_rad: [[f64; 2]; N],
    /// Largest |rate| per joint (rad/s).
    pub velocity_rad_s: [f64; N],
}

impl<const N: usize> StateLimits<N> {
    /// Checks joint values of an `N`-joint arm: finite, inside the angle
    /// limits, under the rate limits (joint by joint, angle first).
    pub fn check_joints(&self, q_rad: &[f64; N], qd_rad_s: &[f64; N]) -> Result<(), StateFault> {
        if !q_rad.iter().chain(qd_rad_s.iter()).all(|v| v.is_finite()) {
            return Err(StateFault::NonFinite);
        }
        for joint in 0..N {
            let [lo, hi] = self.position_rad[joint];
            let q_rad = q_rad[joint];
            if !(lo..=hi).contains(&q_rad) {
                return Err(StateFault::PositionLimit { joint, q_rad });
            }
            let qd_rad_s = qd_rad_s[joint];
            if qd_rad_s.abs() > self.velocity_rad_s[joint] {
                return Err(StateFault::VelocityLimit { joint, qd_rad_s });
            }
        }
        Ok(())
    }
}

impl StateLimits {
    /// The limits of a scenario's safety settings.
    pub fn from_config(safety: &SafetyConfig) -> Self {
        Self {
            position_rad: safety.joint_position_limits_rad,
            velocity_rad_s: safety.joint_velocity_limit_rad_s,
        }
    }

    /// Checks values: finite, inside the angle limits, under the rate limits.
    pub fn check(&self, state: &JointState2) -> Result<(), StateFault> {
        self.check_joints(&state.q.into(), &state.qd.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Joint2;
    use proptest::prelude::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn gate_accepts_in_order_ignores_resends_and_refuses_old_or_backwards_states() {
        let mut g = StateGate::new(3 * MS, 3);
        assert_eq!(g.admit(0, 0, 10), Admission::Fresh);
        assert_eq!(g.admit(0, 0, 20), Admission::Duplicate);
        assert_eq!(g.admit(1, MS, MS + 10), Admission::Fresh);
        assert_eq!(
            g.admit(3, 3 * MS, 3 * MS + 10),
            Admission::Fresh,
            "a gap of 2 is fine"
        );
        assert_eq!(
            g.admit(2, 4 * MS, 4 * MS + 10),
            Admission::Fault(StateFault::OutOfSequence { last: 3, got: 2 })
        );
        assert_eq!(
            g.admit(3, 5 * MS, 5 * MS + 1),
            Admission::Fresh,
            "recovers after +1"
        );
        assert!(matches!(
            g.admit(4, 5 * MS, 9 * MS),
            Admission::Fault(StateFault::Stale { .. })
        ));
        assert_eq!(g.admit(0, 10 * MS, 10 * MS), Admission::Restart);
    }

    #[test]
    fn a_jump_is_judged_against_the_time_that_passed() {
        let mut g = StateGate::new(3 * MS, 3).with_period(MS);
        assert_eq!(g.admit(10, 0, 0), Admission::Fresh);
        // The checker stalled for 50 ms: the plant moved on by 50 states.
        assert_eq!(g.admit(60, 50 * MS, 50 * MS + 10), Admission::Fresh);
        // Without that much time passing, the same jump is refused.
        assert_eq!(
            g.admit(110, 51 * MS, 51 * MS),
            Admission::Fault(StateFault::SequenceJump { last: 60, got: 110 })
        );
        // A lockstep gate has no clock: the gap stays fixed.
        let mut l = StateGate::new(u64::MAX, 3);
        l.admit(10, 0, 0);
        assert!(matches!(
            l.admit(60, 0, 50 * MS),
            Admission::Fault(StateFault::SequenceJump { .. })
        ));
    }

    #[test]
    fn a_state_stamped_in_the_future_is_never_fresh() {
        let mut g = StateGate::new(3 * MS, 3);
        assert_eq!(
            g.admit(0, u64::MAX, 10 * MS),
            Admission::Fault(StateFault::FromTheFuture {
                ahead_ns: u64::MAX - 10 * MS
            })
        );
        assert_eq!(
            g.admit(1, 10 * MS + MS, 10 * MS),
            Admission::Fresh,
            "within the age: clock jitter"
        );
    }

    #[test]
    fn a_jump_is_refused_and_the_next_consecutive_state_accepted() {
        let mut g = StateGate::new(3 * MS, 3);
        g.admit(10, 0, 0);
        assert_eq!(
            g.admit(1000, 0, 0),
            Admission::Fault(StateFault::SequenceJump {
                last: 10,
                got: 1000
            })
        );
        assert_eq!(g.admit(1001, 0, 0), Admission::Fresh);
    }

    #[test]
    fn limits_refuse_non_finite_and_out_of_range_states() {
        let l = StateLimits {
            position_rad: [[-3.0, 3.0], [-3.0, 3.0]],
            velocity_rad_s: [10.0, 10.0],
        };
        let ok = JointState2 {
            q: Joint2::new(0.1, 1.0),
            qd: Joint2::new(1.0, -1.0),
        };
        assert_eq!(l.check(&ok), Ok(()));
        let mut s = ok;
        s.qd[1] = f64::NAN;
        assert_eq!(l.check(&s), Err(StateFault::NonFinite));
        s = ok;
        s.q[0] = 3.5;
        assert_eq!(
            l.check(&s),
            Err(StateFault::PositionLimit {
                joint: 0,
                q_rad: 3.5
            })
        );
        s = ok;
        s.qd[1] = -11.0;
        assert_eq!(
            l.check(&s),
            Err(StateFault::VelocityLimit {
                joint: 1,
                qd_rad_s: -11.0
            })
        );
    }

    proptest! {
        /// A state the limits admit is finite and under the rate limits.
        #[test]
        fn admitted_rates_are_finite_and_inside_the_limits(
            qd in proptest::array::uniform7(prop_oneof![-1e6..1e6f64, Just(f64::NAN), Just(f64::NEG_INFINITY)]),
        ) {
            let limits = StateLimits::<7> { position_rad: [[-1.0, 1.0]; 7], velocity_rad_s: [1.0; 7] };
            if limits.check_joints(&[0.0; 7], &qd).is_ok() {
                prop_assert!(qd.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
            }
        }
    }
}
