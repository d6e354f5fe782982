//! The safe action of either daemon as one small state machine, pure and
//! allocation-free: [`SafeResponse`] turns the configured [`SafeAction`] and
//! the latest reading into a bounded torque.
//!
//! * `zero-torque`: zero on every joint (the arm coasts; right only for an
//!   arm that gravity does not load, such as the paper's SCARA).
//! * `damping`: the brake `−D q̇`.
//! * `hold`: gravity compensation plus a damped joint-space hold toward the
//!   pose at which the safe action began (the *anchor*), as a computed
//!   torque on the model, `τ = M(q) (ω² (q₀ − q) − 2ζω q̇) + h(q, q̇)`: with an
//!   exact model every joint settles on its anchor like a critically damped
//!   spring of natural frequency ω, whatever its inertia. The anchor stays
//!   until the law commands again ([`SafeResponse::release`]); the next safe
//!   action holds the pose it begins at.
//!
//! Every torque passes the arm's bound, so a hold that would need more than
//! the actuators give saturates; a non-finite reading never reaches the
//! model (see [`SafeResponse::torque`]).

use super::safety::SafeAction;
use crate::arm::{ArmTorqueLimits, BoundedArmTorque};
use crate::model::chain::{JointVector, SerialChain};
use crate::settings::{positive, SettingsError};
use serde::{Deserialize, Serialize};

/// The stiffness of the `hold` safe action, as the dynamics of the joint
/// error it imposes: natural frequency ω and damping ratio ζ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoldGains {
    /// Natural frequency ω of the hold (rad/s).
    pub frequency_rad_s: f64,
    /// Damping ratio ζ of the hold (1 = critically damped).
    pub damping_ratio: f64,
}

impl Default for HoldGains {
    /// ω = 20 rad/s (a 0.1 s settling time), critically damped.
    fn default() -> Self {
        Self {
            frequency_rad_s: 20.0,
            damping_ratio: 1.0,
        }
    }
}

impl HoldGains {
    /// Checks ω > 0 and ζ > 0, both finite.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("hold_frequency_rad_s", self.frequency_rad_s)?;
        positive("hold_damping_ratio", self.damping_ratio)?;
        Ok(())
    }
}

/// What a daemon commands while it must keep an `N`-joint arm safe, and the
/// pose it holds. No allocation, no clock: the caller says when the law
/// commands again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeResponse<const N: usize> {
    action: SafeAction,
    damping_nm_s_rad: [f64; N],
    gains: HoldGains,
    model: SerialChain<N>,
    limits: ArmTorqueLimits<N>,
    anchor_rad: Option<JointVector<N>>,
}

impl<const N: usize> SafeResponse<N> {
    /// The safe action `action` of an arm whose dynamics `model` describes
    /// (gravity included; the hold's only use of it), under `limits`, with
    /// the brake `damping_nm_s_rad` and the hold `gains`.
    pub fn new(
        action: SafeAction,
        damping_nm_s_rad: [f64; N],
        gains: HoldGains,
        model: SerialChain<N>,
        limits: ArmTorqueLimits<N>,
    ) -> Self {
        Self {
            action,
            damping_nm_s_rad,
            gains,
            model,
            limits,
            anchor_rad: None,
        }
    }

    /// The configured action.
    pub fn action(&self) -> SafeAction {
        self.action
    }

    /// The pose being held (rad, m), once a hold has begun.
    pub fn anchor_rad(&self) -> Option<[f64; N]> {
        self.anchor_rad.map(Into::into)
    }

    /// The same response with another action, brake, gains and bound (a
    /// change through the control service); the anchor stays.
    pub fn reconfigured(
        self,
        action: SafeAction,
        damping_nm_s_rad: [f64; N],
        gains: HoldGains,
        limits: ArmTorqueLimits<N>,
    ) -> Self {
        Self {
            anchor_rad: self.anchor_rad,
            ..Self::new(action, damping_nm_s_rad, gains, self.model, limits)
        }
    }

    /// The law commands again: the next safe action holds the pose it
    /// begins at.
    pub fn release(&mut self) {
        self.anchor_rad = None;
    }

    /// The safe torque for a reading of positions `q_rad` and rates
    /// `qd_rad_s`, each `None` when it is unknown or not to be trusted (a
    /// non-finite reading counts as unknown). Finite and inside the bound.
    ///
    /// * `damping` brakes on the rates, zero without them.
    /// * `hold` anchors at the first known position. With a position it
    ///   commands the computed-torque hold (without the rate term when the
    ///   rates are unknown); without one it compensates gravity at the
    ///   anchor (the arm was last seen there), and commands zero before any
    ///   position was known.
    pub fn torque(
        &mut self,
        q_rad: Option<&[f64; N]>,
        qd_rad_s: Option<&[f64; N]>,
    ) -> BoundedArmTorque<N> {
        let known = |v: Option<&[f64; N]>| {
            v.filter(|v| v.iter().all(|x| x.is_finite()))
                .map(|v| JointVector::<N>::from(*v))
        };
        let (q, qd) = (known(q_rad), known(qd_rad_s));
        let wish = match self.action {
            SafeAction::ZeroTorque => return BoundedArmTorque::zero(),
            SafeAction::Damping => match qd {
                Some(qd) => JointVector::<N>::from_fn(|i, _| -self.damping_nm_s_rad[i] * qd[i]),
                None => return BoundedArmTorque::zero(),
            },
            SafeAction::Hold => match (q, self.anchor_rad) {
                (Some(q), anchor) => {
                    let anchor = *self.anchor_rad.get_or_insert(anchor.unwrap_or(q));
                    let qd = qd.unwrap_or_else(JointVector::<N>::zeros);
                    let HoldGains {
                        frequency_rad_s: w,
                        damping_ratio: z,
                    } = self.gains;
                    let qdd = (anchor - q) * (w * w) - qd * (2.0 * z * w);
                    self.model.inverse_dynamics(&q, &qd, &qdd)
                }
                (None, Some(anchor)) => self.model.gravity_torque(&anchor),
                (None, None) => return BoundedArmTorque::zero(),
            },
        };
        self.limits.bound(&wish).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ArmState;
    use crate::plant::arm::tests::{pendulum, pendulum_options};
    use crate::plant::ArmPlant;
    use proptest::prelude::*;

    fn response(action: SafeAction, max_nm: [f64; 2]) -> SafeResponse<2> {
        SafeResponse::new(
            action,
            [0.5, 0.2],
            HoldGains::default(),
            pendulum(),
            ArmTorqueLimits::new(max_nm).unwrap(),
        )
    }

    fn plant(q: [f64; 2], qd: [f64; 2]) -> ArmPlant<2> {
        let initial = ArmState {
            q: q.into(),
            qd: qd.into(),
        };
        ArmPlant::new(pendulum(), pendulum_options(), initial)
    }

    #[test]
    fn hold_stops_a_moving_arm_under_gravity_and_keeps_it_at_the_pose_it_began() {
        let mut safe = response(SafeAction::Hold, [40.0, 20.0]);
        let mut arm = plant([0.3, 0.8], [1.0, -1.5]);
        let start = arm.true_state().q;
        for _ in 0..2000 {
            let s = arm.true_state();
            let tau = safe.torque(Some(&s.q.into()), Some(&s.qd.into()));
            arm.step(&tau);
        }
        let end = arm.true_state();
        assert!((end.q - start).amax() < 1e-6, "{end:?} from {start:?}");
        assert!(end.qd.amax() < 1e-6, "{end:?}");
        // Zero torque lets the same arm fall.
        let mut free = plant([0.3, 0.8], [0.0, 0.0]);
        for _ in 0..200 {
            free.step(&BoundedArmTorque::zero());
        }
        assert!((free.true_state().q - start).amax() > 0.1);
    }

    #[test]
    fn hold_re_anchors_after_a_release_and_compensates_gravity_without_a_reading() {
        let mut safe = response(SafeAction::Hold, [40.0, 20.0]);
        let at_rest = [0.3, 0.8];
        let tau = safe.torque(Some(&at_rest), Some(&[0.0, 0.0]));
        let g = pendulum().gravity_torque(&at_rest.into());
        assert!(
            (tau.nm() - g).amax() < 1e-12,
            "at rest on its anchor: gravity alone"
        );
        assert_eq!(safe.anchor_rad(), Some(at_rest));
        // A reading lost: gravity at the anchor.
        let blind = safe.torque(Some(&[f64::NAN, 0.0]), None);
        assert!((blind.nm() - g).amax() < 1e-12);
        assert_eq!(
            safe.anchor_rad(),
            Some(at_rest),
            "a lost reading keeps the anchor"
        );
        safe.release();
        assert_eq!(safe.anchor_rad(), None);
        safe.torque(Some(&[0.1, 0.2]), None);
        assert_eq!(safe.anchor_rad(), Some([0.1, 0.2]));
        // Never anchored, never read: nothing to hold.
        let mut fresh = response(SafeAction::Hold, [40.0, 20.0]);
        assert_eq!(fresh.torque(None, None), BoundedArmTorque::zero());
    }

    #[test]
    fn damping_and_zero_torque_are_the_brake_and_nothing() {
        let mut brake = response(SafeAction::Damping, [4.0, 2.0]);
        assert_eq!(
            brake.torque(None, Some(&[2.0, -5.0])).to_array(),
            [-1.0, 1.0]
        );
        assert_eq!(
            brake.torque(Some(&[0.0, 0.0]), None),
            BoundedArmTorque::zero()
        );
        let mut off = response(SafeAction::ZeroTorque, [4.0, 2.0]);
        assert_eq!(
            off.torque(Some(&[1.0, 1.0]), Some(&[3.0, 3.0])),
            BoundedArmTorque::zero()
        );
        assert!(HoldGains::default().validate().is_ok());
        let bad = HoldGains {
            frequency_rad_s: f64::NAN,
            damping_ratio: 1.0,
        };
        assert_eq!(bad.validate().unwrap_err().field, "hold_frequency_rad_s");
    }

    fn any_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            6 => -10.0f64..10.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => -1e12f64..1e12,
        ]
    }

    proptest! {
        /// Whatever the readings, in whatever order, every safe torque of
        /// every action is finite and inside the bound.
        #[test]
        fn every_safe_torque_is_finite_and_inside_the_bound(
            readings in proptest::collection::vec(
                (proptest::array::uniform2(any_value()), proptest::array::uniform2(any_value()),
                 any::<bool>(), any::<bool>(), any::<bool>()),
                1..20),
            max in proptest::array::uniform2(0.0f64..50.0),
            action in prop_oneof![Just(SafeAction::ZeroTorque), Just(SafeAction::Damping), Just(SafeAction::Hold)],
        ) {
            let limits = ArmTorqueLimits::new(max).unwrap();
            let mut safe = response(action, max);
            for (q, qd, with_q, with_qd, release) in readings {
                if release {
                    safe.release();
                }
                let tau = safe.torque(with_q.then_some(&q), with_qd.then_some(&qd));
                prop_assert!(limits.contains(&tau.nm()), "{tau:?}");
            }
        }
    }
}
