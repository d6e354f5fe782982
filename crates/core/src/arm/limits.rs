//! The torque bound of an `N`-joint arm, the last line of defence before a
//! torque leaves an arm law: the N-joint twin of
//! [`TorqueLimits`](crate::law::TorqueLimits) and
//! [`BoundedTorque`](crate::law::BoundedTorque).

use crate::model::chain::JointVector;

/// Elementwise actuator limits `|tau_i| <= max_nm[i]` of an `N`-joint arm
/// (N·m for revolute joints, N for prismatic ones).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmTorqueLimits<const N: usize> {
    max_nm: JointVector<N>,
}

/// A joint torque of an `N`-joint arm (N·m, N) that is finite and inside a
/// torque bound. Only [`ArmTorqueLimits::bound`] makes one (and
/// [`BoundedArmTorque::zero`], inside every bound), so whatever takes one
/// needs no check of its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundedArmTorque<const N: usize>(JointVector<N>);

impl<const N: usize> BoundedArmTorque<N> {
    /// Zero torque on every joint, inside every bound.
    pub fn zero() -> Self {
        Self(JointVector::<N>::zeros())
    }

    /// The torque per joint (N·m, N).
    pub fn nm(&self) -> JointVector<N> {
        self.0
    }

    /// The torque per joint as an array (N·m, N).
    pub fn to_array(&self) -> [f64; N] {
        self.0.into()
    }
}

impl From<crate::law::BoundedTorque> for BoundedArmTorque<2> {
    /// The same two torques: finite and inside the bound that made them.
    fn from(tau: crate::law::BoundedTorque) -> Self {
        Self(tau.nm())
    }
}

impl From<crate::law::TorqueLimits> for ArmTorqueLimits<2> {
    /// The same bound on the SCARA's two joints (already checked finite and
    /// >= 0).
    fn from(limits: crate::law::TorqueLimits) -> Self {
        Self {
            max_nm: limits.max_nm(),
        }
    }
}

impl<const N: usize> Default for BoundedArmTorque<N> {
    fn default() -> Self {
        Self::zero()
    }
}

/// A torque bound that is not a finite non-negative number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmTorqueLimitsError {
    /// Joint index (0-based).
    pub joint: usize,
    /// The bound given (N·m or N).
    pub value: f64,
}

impl std::fmt::Display for ArmTorqueLimitsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "torque bound of joint {} = {} N·m must be a finite number >= 0",
            self.joint + 1,
            self.value
        )
    }
}

impl std::error::Error for ArmTorqueLimitsError {}

impl<const N: usize> ArmTorqueLimits<N> {
    /// Builds the bound; every entry must be finite and >= 0 (N·m, N).
    pub fn new(max_nm: [f64; N]) -> Result<Self, ArmTorqueLimitsError> {
        for (joint, &value) in max_nm.iter().enumerate() {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ArmTorqueLimitsError { joint, value });
            }
        }
        Ok(Self {
            max_nm: JointVector::<N>::from(max_nm),
        })
    }

    /// The bound per joint (N·m, N).
    pub fn max_nm(&self) -> JointVector<N> {
        self.max_nm
    }

    /// The limit check that makes a [`BoundedArmTorque`]: `tau` clipped into
    /// the bound, or zero on every joint when any component is not finite.
    /// Returns (bounded torque, bit mask of joints at their bound, was finite).
    pub fn bound(&self, tau: &JointVector<N>) -> (BoundedArmTorque<N>, u32, bool) {
        if !tau.iter().all(|v| v.is_finite()) {
            return (BoundedArmTorque::zero(), 0, false);
        }
        let mut out = *tau;
        let mut at_bound = 0;
        for i in 0..N {
            let m = self.max_nm[i];
            out[i] = out[i].clamp(-m, m);
            if i < 32 && out[i].abs() >= m * (1.0 - 1e-9) {
                at_bound |= 1 << i;
            }
        }
        (BoundedArmTorque(out), at_bound, true)
    }

    /// True when `tau` is finite and inside the bound.
    pub fn contains(&self, tau: &JointVector<N>) -> bool {
        (0..N).all(|i| tau[i].is_finite() && tau[i].abs() <= self.max_nm[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_clips_flags_the_joints_at_their_bound_and_zeroes_non_finite_torques() {
        let limits = ArmTorqueLimits::new([87.0, 87.0, 12.0]).unwrap();
        let (tau, at_bound, finite) = limits.bound(&JointVector::<3>::new(100.0, -1.0, -12.0));
        assert_eq!(tau.to_array(), [87.0, -1.0, -12.0]);
        assert_eq!((at_bound, finite), (0b101, true));
        let (tau, at_bound, finite) = limits.bound(&JointVector::<3>::new(1.0, f64::NAN, 0.0));
        assert_eq!(
            (tau, at_bound, finite),
            (BoundedArmTorque::zero(), 0, false)
        );
        assert!(limits.contains(&limits.bound(&JointVector::<3>::repeat(-1e300)).0.nm()));
        assert_eq!(
            ArmTorqueLimits::<2>::new([1.0, -0.5]),
            Err(ArmTorqueLimitsError {
                joint: 1,
                value: -0.5
            })
        );
        assert!(ArmTorqueLimits::<2>::new([f64::NAN, 1.0]).is_err());
    }
}
