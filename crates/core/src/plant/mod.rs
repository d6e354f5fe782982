//! The simulated arm, any arm: the true model (a chain, or the SCARA's
//! closed form: `ArmPlant<2, Scara>`) integrated with
//! RK4 at a fine step under a zero-order-held torque that its type keeps
//! inside the actuator limits ([`BoundedArmTorque`](crate::arm::BoundedArmTorque):
//! whoever hands the plant a torque has bounded it), with optional friction,
//! encoder quantisation and seeded sensor noise.
//!
//! Used in-process by the offline simulator and wrapped by the `plant-sim` daemon,
//! so both integrate the same floating-point sequence.

pub(crate) mod arm;

pub use arm::{ArmPlant, ArmPlantEffects, ArmPlantOptions};

use crate::settings::{non_negative, non_negative_each, SettingsError};
use serde::{Deserialize, Serialize};

/// How the SCARA's plant integrates, and the hardware effects it adds (the
/// same on both joints): the SCARA scenario's terms for
/// [`ArmPlantOptions<2>`], which it converts into.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantOptions {
    /// RK4 step (s).
    pub step_s: f64,
    /// RK4 steps per control period.
    pub substeps: u32,
    /// Friction and sensor effects.
    pub effects: PlantEffects,
}

impl From<PlantOptions> for ArmPlantOptions<2> {
    fn from(o: PlantOptions) -> Self {
        Self {
            step_s: o.step_s,
            substeps: o.substeps,
            effects: o.effects.into(),
        }
    }
}

/// Non-ideal hardware effects of the simulated arm (the `[plant]` table of a
/// scenario); all zero, i.e. off, by default and in the paper's scenario.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantEffects {
    /// Viscous friction per joint (N·m·s/rad).
    #[serde(deserialize_with = "crate::settings::exact::array")]
    pub viscous_friction_nm_s_rad: [f64; 2],
    /// Coulomb friction per joint (N·m).
    #[serde(deserialize_with = "crate::settings::exact::array")]
    pub coulomb_friction_nm: [f64; 2],
    /// Encoder resolution (rad); 0 = continuous.
    pub encoder_resolution_rad: f64,
    /// Standard deviation of position noise (rad).
    pub position_noise_rad: f64,
    /// Standard deviation of velocity noise (rad/s).
    pub velocity_noise_rad_s: f64,
    /// Seed of the sensor noise.
    pub noise_seed: u64,
}

impl PlantEffects {
    /// Checks that every friction coefficient, the encoder resolution and the
    /// noise levels are finite and >= 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative_each("viscous_friction_nm_s_rad", &self.viscous_friction_nm_s_rad)?;
        non_negative_each("coulomb_friction_nm", &self.coulomb_friction_nm)?;
        non_negative("encoder_resolution_rad", self.encoder_resolution_rad)?;
        non_negative("position_noise_rad", self.position_noise_rad)?;
        non_negative("velocity_noise_rad_s", self.velocity_noise_rad_s)?;
        Ok(())
    }
}

/// A state (q, q̇) of N joints, or its time derivative (q̇, q̈).
type StatePair<const N: usize> = (nalgebra::SVector<f64, N>, nalgebra::SVector<f64, N>);

/// One classical Runge–Kutta step of length `dt` (s) from `s` under the
/// derivative `f`; the SCARA plant and the N-joint plant share it.
fn rk4_step<const N: usize>(
    s: StatePair<N>,
    dt: f64,
    f: impl Fn(&StatePair<N>) -> StatePair<N>,
) -> StatePair<N> {
    let add = |a: &StatePair<N>, k: &StatePair<N>, h: f64| (a.0 + k.0 * h, a.1 + k.1 * h);
    let k1 = f(&s);
    let k2 = f(&add(&s, &k1, dt / 2.0));
    let k3 = f(&add(&s, &k2, dt / 2.0));
    let k4 = f(&add(&s, &k3, dt));
    (
        s.0 + (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (dt / 6.0),
        s.1 + (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (dt / 6.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::{ArmState, BoundedArmTorque};
    use crate::model::{Joint2, Scara, ScaraParams};

    fn options() -> PlantOptions {
        PlantOptions {
            step_s: 1e-4,
            substeps: 10,
            effects: PlantEffects {
                noise_seed: 7,
                ..PlantEffects::default()
            },
        }
    }

    fn plant(o: PlantOptions) -> ArmPlant<2, Scara> {
        let start = ArmState {
            q: Joint2::new(0.2, 1.5),
            qd: Joint2::new(1.0, -1.0),
        };
        ArmPlant::new(Scara::new(ScaraParams::PAPER).unwrap(), o.into(), start)
    }

    #[test]
    fn each_step_integrates_one_control_period_under_the_held_torque() {
        let mut coasting = plant(options());
        let mut pushed = plant(options());
        let limits = crate::arm::ArmTorqueLimits::new([4.0, 2.0]).unwrap();
        let (tau, _, _) = limits.bound(&Joint2::new(4.0, 0.0));
        for _ in 0..3 {
            coasting.step(&BoundedArmTorque::zero());
            pushed.step(&tau);
        }
        assert_eq!(coasting.periods(), 3);
        assert_ne!(coasting.true_state(), pushed.true_state());
        assert!(pushed.true_state().qd[0] > coasting.true_state().qd[0]);
    }

    #[test]
    fn viscous_friction_dissipates_energy() {
        let mut o = options();
        o.effects.viscous_friction_nm_s_rad = [0.5, 0.5];
        let mut p = plant(o);
        let m = Scara::new(ScaraParams::PAPER).unwrap();
        let e0 = m.kinetic_energy(&p.true_state().q, &p.true_state().qd);
        for _ in 0..300 {
            p.step(&BoundedArmTorque::zero());
        }
        let s = p.true_state();
        assert!(m.kinetic_energy(&s.q, &s.qd) < 0.9 * e0);
    }

    #[test]
    fn sensor_effects_are_seeded_and_bounded() {
        let mut o = options();
        o.effects.encoder_resolution_rad = 1e-3;
        let mut p = plant(o);
        let q = p.measure().q;
        assert!((q[0] / 1e-3 - (q[0] / 1e-3).round()).abs() < 1e-9);
        assert!((q - p.true_state().q).amax() <= 0.5e-3 + 1e-15);
        o.effects.position_noise_rad = 1e-3;
        let (mut a, mut b) = (plant(o), plant(o));
        let (ma, mb) = (a.measure(), b.measure());
        assert_eq!(ma, mb);
        assert_ne!(ma.q, a.measure().q);
    }
}
