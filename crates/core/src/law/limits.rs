//! The torque bound, the last line of defence before a torque leaves a law.

use crate::model::Joint2;

/// Elementwise actuator limits `|tau_i| <= max_nm[i]` (N·m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLimits {
    max_nm: Joint2,
}

/// A joint torque (N·m) that is finite and inside a torque bound. Only
/// [`TorqueLimits::bound`] makes one (and [`BoundedTorque::ZERO`], inside every
/// bound), so a function that takes a `BoundedTorque` needs no check of its
/// own: the controller's cycle bounds once before the torque leaves the core,
/// the plant side bounds once what it receives from the wire.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoundedTorque(Joint2);

impl BoundedTorque {
    /// Zero torque on every joint, inside every bound.
    pub const ZERO: Self = Self(Joint2::new(0.0, 0.0));

    /// The torque per joint (N·m).
    pub fn nm(&self) -> Joint2 {
        self.0
    }

    /// The torque per joint (N·m) as an array, as the wire carries it.
    pub fn to_array(&self) -> [f64; 2] {
        self.0.into()
    }
}

impl From<crate::arm::BoundedArmTorque<2>> for BoundedTorque {
    /// The same two torques: finite and inside the bound that made them.
    fn from(tau: crate::arm::BoundedArmTorque<2>) -> Self {
        Self(tau.nm())
    }
}

impl From<BoundedTorque> for [f64; 2] {
    fn from(tau: BoundedTorque) -> Self {
        tau.to_array()
    }
}

/// A torque bound that is not a finite non-negative number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLimitsError {
    /// Joint index (0-based).
    pub joint: usize,
    /// The bound given (N·m).
    pub value: f64,
}

impl std::fmt::Display for TorqueLimitsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "torque bound of joint {} = {} N·m must be a finite number >= 0",
            self.joint + 1,
            self.value
        )
    }
}

impl std::error::Error for TorqueLimitsError {}

impl TorqueLimits {
    /// Builds the bound; every entry must be finite and >= 0.
    pub fn new(max_nm: [f64; 2]) -> Result<Self, TorqueLimitsError> {
        for (joint, &value) in max_nm.iter().enumerate() {
            if !(value.is_finite() && value >= 0.0) {
                return Err(TorqueLimitsError { joint, value });
            }
        }
        Ok(Self {
            max_nm: Joint2::from(max_nm),
        })
    }

    /// The bound per joint (N·m).
    pub fn max_nm(&self) -> Joint2 {
        self.max_nm
    }

    /// Clips `tau` into the bound. A non-finite torque is replaced by zero on all
    /// joints (the safe command), reported by the `false` in the result.
    /// Returns (clipped torque, bit mask of joints at their bound, was finite).
    pub fn clamp(&self, tau: &Joint2) -> (Joint2, u32, bool) {
        if !tau.iter().all(|v| v.is_finite()) {
            return (Joint2::zeros(), 0, false);
        }
        let mut out = *tau;
        let mut at_bound = 0;
        for i in 0..2 {
            let m = self.max_nm[i];
            out[i] = out[i].clamp(-m, m);
            if out[i].abs() >= m * (1.0 - 1e-9) {
                at_bound |= 1 << i;
            }
        }
        (out, at_bound, true)
    }

    /// The limit check that makes a [`BoundedTorque`]: `tau` clipped into the
    /// bound, or zero on every joint when any component is not finite.
    /// Returns (bounded torque, bit mask of joints at their bound, was finite).
    pub fn bound(&self, tau: &Joint2) -> (BoundedTorque, u32, bool) {
        let (nm, at_bound, finite) = self.clamp(tau);
        (BoundedTorque(nm), at_bound, finite)
    }

    /// True when `tau` is finite and inside the bound.
    pub fn contains(&self, tau: &Joint2) -> bool {
        (0..2).all(|i| tau[i].is_finite() && tau[i].abs() <= self.max_nm[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_clips_flags_the_joints_at_their_bound_and_zeroes_non_finite_torques() {
        let limits = TorqueLimits::new([4.0, 2.0]).unwrap();
        let (tau, at_bound, finite) = limits.bound(&Joint2::new(9.0, -1.0));
        assert_eq!(
            (tau.nm(), at_bound, finite),
            (Joint2::new(4.0, -1.0), 0b01, true)
        );
        let (tau, at_bound, finite) = limits.bound(&Joint2::new(1.0, f64::NAN));
        assert_eq!((tau, at_bound, finite), (BoundedTorque::ZERO, 0, false));
        assert!(limits.contains(&limits.bound(&Joint2::new(-1e300, 1e300)).0.nm()));
        assert!(TorqueLimits::new([0.0, 0.0])
            .unwrap()
            .contains(&BoundedTorque::ZERO.nm()));
    }
}
