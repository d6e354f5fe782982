//! The simulated arm of any serial chain of `N` joints: the N-joint twin of
//! [`Plant`](super::Plant). The true chain (gravity included) integrated by
//! RK4 at a fine step under a zero-order-held torque that its type keeps
//! inside the actuator limits ([`BoundedArmTorque`]), with viscous and
//! Coulomb friction, encoder quantisation and seeded sensor noise per joint.
//!
//! On the SCARA chain ([`scara_chain`](crate::model::scara_chain)) with the
//! same effects it integrates the same sequence of steps as `Plant` and
//! reproduces it to about 1e-12 (the chain's recursive dynamics round
//! differently from the closed form; `tests` below checks it).
//!
//! End stops ([`ArmPlant::with_end_stops`], the URDF's position limits in a
//! scenario's plant): after every RK4 step a joint past a stop is put on it
//! and its rate into the stop removed by an inelastic impulse on that joint
//! (the rate away from it is kept), so no torque or fault can drive a joint
//! through its limits. Without them (the SCARA's `Plant`) joints are free.

use crate::arm::{ArmState, BoundedArmTorque};
use crate::model::chain::{JointMatrix, JointVector, SerialChain};
use crate::model::ArmDynamics;
use crate::rng::SplitMix64;
use crate::settings::{non_negative_each, positive, SettingsError};

/// Non-ideal hardware effects of the simulated arm, per joint; all zero
/// (off) by default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPlantEffects<const N: usize> {
    /// Viscous friction per joint (N·m·s/rad, N·s/m).
    pub viscous_friction_nm_s_rad: [f64; N],
    /// Coulomb friction per joint (N·m, N).
    pub coulomb_friction_nm: [f64; N],
    /// Encoder resolution per joint (rad, m); 0 = continuous.
    pub encoder_resolution_rad: [f64; N],
    /// Standard deviation of the position noise per joint (rad, m).
    pub position_noise_rad: [f64; N],
    /// Standard deviation of the velocity noise per joint (rad/s, m/s).
    pub velocity_noise_rad_s: [f64; N],
    /// Seed of the sensor noise.
    pub noise_seed: u64,
}

impl<const N: usize> Default for ArmPlantEffects<N> {
    fn default() -> Self {
        Self {
            viscous_friction_nm_s_rad: [0.0; N],
            coulomb_friction_nm: [0.0; N],
            encoder_resolution_rad: [0.0; N],
            position_noise_rad: [0.0; N],
            velocity_noise_rad_s: [0.0; N],
            noise_seed: 0,
        }
    }
}

impl<const N: usize> ArmPlantEffects<N> {
    /// Checks that every coefficient, resolution and noise level is finite
    /// and >= 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative_each("viscous_friction_nm_s_rad", &self.viscous_friction_nm_s_rad)?;
        non_negative_each("coulomb_friction_nm", &self.coulomb_friction_nm)?;
        non_negative_each("encoder_resolution_rad", &self.encoder_resolution_rad)?;
        non_negative_each("position_noise_rad", &self.position_noise_rad)?;
        non_negative_each("velocity_noise_rad_s", &self.velocity_noise_rad_s)
    }
}

impl From<super::PlantEffects> for ArmPlantEffects<2> {
    /// The SCARA plant's effects: the same on both joints.
    fn from(e: super::PlantEffects) -> Self {
        Self {
            viscous_friction_nm_s_rad: e.viscous_friction_nm_s_rad,
            coulomb_friction_nm: e.coulomb_friction_nm,
            encoder_resolution_rad: [e.encoder_resolution_rad; 2],
            position_noise_rad: [e.position_noise_rad; 2],
            velocity_noise_rad_s: [e.velocity_noise_rad_s; 2],
            noise_seed: e.noise_seed,
        }
    }
}

/// How the N-joint plant integrates, and the hardware effects it adds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPlantOptions<const N: usize> {
    /// RK4 step (s).
    pub step_s: f64,
    /// RK4 steps per control period.
    pub substeps: u32,
    /// Friction and sensor effects.
    pub effects: ArmPlantEffects<N>,
}

impl<const N: usize> ArmPlantOptions<N> {
    /// Checks the step is > 0, at least one substep and the effects.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("step_s", self.step_s)?;
        if self.substeps == 0 {
            return Err(SettingsError::new("substeps", "must be at least 1"));
        }
        self.effects.validate()
    }
}

/// The simulated N-joint arm and its clock. Pure, deterministic and
/// allocation-free.
#[derive(Debug, Clone)]
pub struct ArmPlant<const N: usize, D = SerialChain<N>> {
    chain: D,
    options: ArmPlantOptions<N>,
    /// Lower and upper end stop per joint (rad, m); infinite: none.
    end_stops: [[f64; 2]; N],
    /// Some joint sat on an end stop during the last control period.
    at_end_stop: bool,
    state: ArmState<N>,
    periods: u64,
    rng: SplitMix64,
}

impl<const N: usize, D: ArmDynamics<N>> ArmPlant<N, D> {
    /// A plant of the true model `chain` (any [`ArmDynamics`]: a serial
    /// chain, or the SCARA's closed form) at `initial` state, time 0.
    pub fn new(chain: D, options: ArmPlantOptions<N>, initial: ArmState<N>) -> Self {
        Self {
            chain,
            options,
            end_stops: [[f64::NEG_INFINITY, f64::INFINITY]; N],
            at_end_stop: false,
            state: initial,
            periods: 0,
            rng: SplitMix64::new(options.effects.noise_seed),
        }
    }

    /// The same plant with end stops at `[lower, upper]` per joint (rad,
    /// m; an infinite bound is no stop): see the module's documentation.
    pub fn with_end_stops(mut self, end_stops: [[f64; 2]; N]) -> Self {
        self.end_stops = end_stops;
        self
    }

    /// True when some joint sat on an end stop during the last control
    /// period (a driver reports it as `JOINT_LIMIT`).
    pub fn at_end_stop(&self) -> bool {
        self.at_end_stop
    }

    /// The true model the plant integrates.
    pub fn chain(&self) -> &D {
        &self.chain
    }

    /// How it integrates, and its hardware effects.
    pub fn options(&self) -> &ArmPlantOptions<N> {
        &self.options
    }

    /// The true state (no sensor effects).
    pub fn true_state(&self) -> ArmState<N> {
        self.state
    }

    /// Resets the true state (e.g. a hardware stand-in re-homed).
    pub fn set_state(&mut self, state: ArmState<N>) {
        self.state = state;
    }

    /// Control periods integrated so far.
    pub fn periods(&self) -> u64 {
        self.periods
    }

    /// What the sensors report: the true state quantised per joint and with
    /// noise. The noise draws one Gaussian per joint for the positions when
    /// any joint has position noise, then one per joint for the rates when
    /// any has rate noise (as [`Plant`](super::Plant) does).
    pub fn measure(&mut self) -> ArmState<N> {
        let e = self.options.effects;
        let mut m = self.state;
        for i in 0..N {
            let r = e.encoder_resolution_rad[i];
            if r > 0.0 {
                m.q[i] = (m.q[i] / r).round() * r;
            }
        }
        if e.position_noise_rad.iter().any(|&s| s > 0.0) {
            for i in 0..N {
                m.q[i] += self.rng.gaussian() * e.position_noise_rad[i];
            }
        }
        if e.velocity_noise_rad_s.iter().any(|&s| s > 0.0) {
            for i in 0..N {
                m.qd[i] += self.rng.gaussian() * e.velocity_noise_rad_s[i];
            }
        }
        m
    }

    /// Integrates one control period under the held `command` (N·m, N),
    /// which its type keeps inside the drives' bound.
    pub fn step(&mut self, command: &BoundedArmTorque<N>) {
        let tau = command.nm();
        let dt = self.options.step_s;
        self.at_end_stop = false;
        for _ in 0..self.options.substeps {
            self.state = self.rk4(&self.state, &tau, dt);
            self.stop_at_the_ends();
        }
        self.periods += 1;
    }

    /// The inelastic end stops: a joint past one is put on it, and a rate
    /// into it is removed by an impulse on that joint alone, Δq̇ = −M⁻¹ eᵢ
    /// q̇ᵢ / (M⁻¹)ᵢᵢ: the arm's other joints feel the blow as a real arm's
    /// would, and kinetic energy only ever drops (zeroing q̇ᵢ alone could
    /// add energy through the coupling of the mass matrix).
    fn stop_at_the_ends(&mut self) {
        let mut inverse_mass = None;
        for i in 0..N {
            let [lo, hi] = self.end_stops[i];
            let q = self.state.q[i];
            let into_stop = if q < lo {
                self.state.q[i] = lo;
                self.state.qd[i] < 0.0
            } else if q > hi {
                self.state.q[i] = hi;
                self.state.qd[i] > 0.0
            } else {
                continue;
            };
            self.at_end_stop = true;
            if !into_stop {
                continue;
            }
            let m_inv = inverse_mass.get_or_insert_with(|| {
                self.chain
                    .mass_matrix(&self.state.q)
                    .try_inverse()
                    .unwrap_or_else(JointMatrix::<N>::identity)
            });
            let column = m_inv.column(i) * (self.state.qd[i] / m_inv[(i, i)]);
            self.state.qd -= column;
            // Exactly at rest against the stop, whatever the rounding.
            self.state.qd[i] = 0.0;
        }
    }

    /// The state's rate under `tau` with friction. A state whose mass matrix
    /// is not positive definite (only a non-finite one) gets non-finite
    /// accelerations, which the controller's bound turns into zero torque.
    fn derivative(&self, s: &ArmState<N>, tau: &JointVector<N>) -> ArmState<N> {
        let e = &self.options.effects;
        let mut applied = *tau;
        for i in 0..N {
            applied[i] -= e.viscous_friction_nm_s_rad[i] * s.qd[i];
            if e.coulomb_friction_nm[i] > 0.0 && s.qd[i] != 0.0 {
                applied[i] -= e.coulomb_friction_nm[i] * s.qd[i].signum();
            }
        }
        let qdd = self
            .chain
            .forward_dynamics(&s.q, &s.qd, &applied)
            .unwrap_or_else(|| JointVector::<N>::repeat(f64::NAN));
        ArmState { q: s.qd, qd: qdd }
    }

    fn rk4(&self, s: &ArmState<N>, tau: &JointVector<N>, dt: f64) -> ArmState<N> {
        let (q, qd) = super::rk4_step((s.q, s.qd), dt, |&(q, qd)| {
            let d = self.derivative(&ArmState { q, qd }, tau);
            (d.q, d.qd)
        });
        ArmState { q, qd }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::arm::ArmTorqueLimits;
    use crate::model::{scara_chain, Joint2, Scara, ScaraParams};
    use crate::plant::{PlantEffects, PlantOptions};

    /// A double pendulum: the SCARA chain with gravity in its plane (−y),
    /// which loads both joints.
    pub(crate) fn pendulum() -> SerialChain<2> {
        let base = scara_chain(&ScaraParams::PAPER).unwrap();
        SerialChain::new(
            *base.joints(),
            *base.links(),
            nalgebra::Isometry3::translation(ScaraParams::PAPER.l2_m, 0.0, 0.0),
            nalgebra::Vector3::new(0.0, -9.81, 0.0),
        )
        .unwrap()
    }

    /// RK4 at 0.1 ms, ten steps per 1 ms period, no effects.
    pub(crate) fn pendulum_options() -> ArmPlantOptions<2> {
        ArmPlantOptions {
            step_s: 1e-4,
            substeps: 10,
            effects: ArmPlantEffects::default(),
        }
    }

    fn at_rest() -> ArmState<2> {
        ArmState {
            q: JointVector::<2>::zeros(),
            qd: JointVector::<2>::zeros(),
        }
    }

    /// The SCARA's plant over its closed form and over its chain.
    fn scara_pair(effects: PlantEffects) -> (ArmPlant<2, Scara>, ArmPlant<2>) {
        let start = ArmState {
            q: Joint2::new(0.2, 1.5),
            qd: Joint2::new(1.0, -1.0),
        };
        let options = PlantOptions {
            step_s: 1e-4,
            substeps: 10,
            effects,
        };
        let plant = ArmPlant::new(
            Scara::new(ScaraParams::PAPER).unwrap(),
            options.into(),
            start,
        );
        let arm = ArmPlant::new(
            scara_chain(&ScaraParams::PAPER).unwrap(),
            options.into(),
            start,
        );
        (plant, arm)
    }

    #[test]
    fn on_the_scara_chain_it_reproduces_the_scara_plant() {
        let effects = PlantEffects {
            viscous_friction_nm_s_rad: [0.05, 0.02],
            coulomb_friction_nm: [0.01, 0.005],
            encoder_resolution_rad: 1e-5,
            position_noise_rad: 1e-4,
            velocity_noise_rad_s: 1e-3,
            noise_seed: 11,
        };
        let (mut plant, mut arm) = scara_pair(effects);
        let limits = ArmTorqueLimits::new([4.0, 2.0]).unwrap();
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let (a, b) = (plant.measure(), arm.measure());
            worst = worst.max((a.q - b.q).amax()).max((a.qd - b.qd).amax());
            // A torque that changes and saturates now and then.
            let t = k as f64 * 1e-3;
            let wish = Joint2::new(5.0 * (3.0 * t).sin(), -2.5 * (5.0 * t).cos());
            plant.step(&limits.bound(&wish).0);
            arm.step(&limits.bound(&wish).0);
        }
        let (a, b) = (plant.true_state(), arm.true_state());
        worst = worst.max((a.q - b.q).amax()).max((a.qd - b.qd).amax());
        assert_eq!((plant.periods(), arm.periods()), (2000, 2000));
        assert!(worst < 1e-12, "largest difference {worst:e}");
    }

    #[test]
    fn gravity_pulls_an_unpowered_arm_down_and_friction_dissipates() {
        let (chain, options, rest) = (pendulum(), pendulum_options(), at_rest());
        let mut free = ArmPlant::new(chain, options, rest);
        free.step(&BoundedArmTorque::zero());
        assert!(free.true_state().qd[0] < 0.0, "falls toward −y");
        let mut damped_options = options;
        damped_options.effects.viscous_friction_nm_s_rad = [0.5, 0.5];
        let mut damped = ArmPlant::new(chain, damped_options, rest);
        for _ in 0..2000 {
            damped.step(&BoundedArmTorque::zero());
        }
        // Settles hanging down (q1 ≈ −π/2), every rate near zero.
        let s = damped.true_state();
        assert!((s.q[0] + std::f64::consts::FRAC_PI_2).abs() < 0.3, "{s:?}");
    }

    #[test]
    fn an_end_stop_holds_a_falling_joint_at_its_limit() {
        let (chain, options, rest) = (pendulum(), pendulum_options(), at_rest());
        // Joint 1 may only swing down to -0.5 rad; joint 2 is free (and
        // damped, so that the arm comes to rest).
        let inf = f64::INFINITY;
        let mut damped = options;
        damped.effects.viscous_friction_nm_s_rad = [0.0, 0.5];
        let mut arm = ArmPlant::new(chain, damped, rest).with_end_stops([[-0.5, 0.5], [-inf, inf]]);
        let mut stopped = false;
        for _ in 0..5000 {
            arm.step(&BoundedArmTorque::zero());
            let s = arm.true_state();
            assert!(s.q[0] >= -0.5 && s.q[0] <= 0.5, "{s:?}");
            stopped |= arm.at_end_stop();
        }
        assert!(stopped, "the pendulum reached its stop");
        let s = arm.true_state();
        // On the stop, link 2 hanging straight down, nearly at rest.
        let hanging = (s.q[0] + s.q[1] + std::f64::consts::FRAC_PI_2).abs();
        assert!(
            s.q[0] == -0.5 && s.qd[0] == 0.0 && s.qd.amax() < 1e-2 && hanging < 1e-2,
            "resting on the stop: {s:?}"
        );
        // Without stops the same arm swings through.
        let mut free = ArmPlant::new(chain, options, rest);
        let lowest = (0..2000)
            .map(|_| {
                free.step(&BoundedArmTorque::zero());
                free.true_state().q[0]
            })
            .fold(f64::INFINITY, f64::min);
        assert!(lowest < -1.0 && !free.at_end_stop(), "{lowest}");
    }

    #[test]
    fn a_non_finite_state_stays_non_finite_without_a_panic() {
        let (_, mut arm) = scara_pair(PlantEffects::default());
        arm.set_state(ArmState {
            q: JointVector::<2>::new(f64::NAN, 0.0),
            qd: JointVector::<2>::zeros(),
        });
        arm.step(&BoundedArmTorque::zero());
        assert!(arm.true_state().q[0].is_nan());
        assert!(ArmPlantOptions::<2> {
            step_s: 0.0,
            substeps: 1,
            effects: ArmPlantEffects::default()
        }
        .validate()
        .is_err());
        let mut bad = ArmPlantEffects::<3>::default();
        bad.position_noise_rad[2] = -1.0;
        assert_eq!(bad.validate().unwrap_err().field, "position_noise_rad[2]");
    }
}
