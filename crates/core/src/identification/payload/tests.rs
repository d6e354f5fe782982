//! The payload estimator: its momentum terms against the chain's mass
//! matrix and bias (random 7-joint arms), its convergence on exact data of
//! the chain's own dynamics, its projection and its handling of noisy,
//! random and non-finite input.

use super::*;
use crate::model::chain::tests::random_arm;
use crate::plant::{ArmPlant, ArmPlantEffects, ArmPlantOptions};
use crate::rng::SplitMix64;

const PERIOD_S: f64 = 0.001;

/// A payload that fits the default ball (radius 0.2 m).
fn payload() -> LinkInertia {
    LinkInertia {
        mass_kg: 2.0,
        com_m: Vector3::new(0.03, -0.02, 0.06),
        inertia_kg_m2: Matrix3::new(
            0.004, 0.0005, 0.0, 0.0005, 0.003, 0.0002, 0.0, 0.0002, 0.002,
        ),
    }
}

fn random_state<const N: usize>(rng: &mut SplitMix64) -> ArmState<N> {
    ArmState {
        q: JointVector::<N>::from_fn(|_, _| rng.uniform(-1.5, 1.5)),
        qd: JointVector::<N>::from_fn(|_, _| rng.uniform(-2.0, 2.0)),
    }
}

fn relative(a: &JointVector<7>, b: &JointVector<7>) -> f64 {
    (a - b).norm() / b.norm().max(1.0)
}

#[test]
fn the_momentum_terms_are_the_chains_momentum_and_its_rate_without_acceleration() {
    let mut rng = SplitMix64::new(0x1d);
    for _ in 0..20 {
        let base = random_arm(&mut rng);
        let carried = base.with_tip_payload(&payload()).unwrap();
        let pi = parameters_of(&payload());
        let state = random_state::<7>(&mut rng);
        let terms = MomentumTerms::at(&base, &state);
        // p = M q̇, of the links alone and with the payload.
        let p0 = base.mass_matrix(&state.q) * state.qd;
        assert!(relative(&terms.momentum, &p0) < 1e-12);
        let p = terms.momentum + terms.momentum_rows * pi;
        assert!(relative(&p, &(carried.mass_matrix(&state.q) * state.qd)) < 1e-12);
        // r = ṗ − τ = Ṁ q̇ − h(q, q̇), Ṁ q̇ by central differences along q̇.
        let eps = 1e-6;
        let m_dot = (carried.mass_matrix(&(state.q + state.qd * eps))
            - carried.mass_matrix(&(state.q - state.qd * eps)))
            / (2.0 * eps);
        let expected = m_dot * state.qd - carried.bias(&state.q, &state.qd);
        let r = terms.rest + terms.rest_rows * pi;
        assert!(
            relative(&r, &expected) < 1e-7,
            "{}",
            relative(&r, &expected)
        );
    }
}

/// Runs the estimator on `truth` (the base arm carrying `payload()`) under
/// a joint PD towards multi-sine references plus the true gravity torque,
/// for `steps` periods, with `effects`.
fn identify(base: &SerialChain<7>, effects: ArmPlantEffects<7>, steps: u64) -> RlsPayload<7> {
    let truth = base.with_tip_payload(&payload()).unwrap();
    let limits = ArmTorqueLimits::new([500.0; 7]).unwrap();
    let settings = ArmIdentificationSettings {
        method: IdentificationMethod::Rls,
        ..ArmIdentificationSettings::default()
    };
    let mut id = settings
        .build(base, &LinkInertia::ZERO, &limits, PERIOD_S)
        .unwrap()
        .unwrap();
    let start = ArmState {
        q: JointVector::<7>::zeros(),
        qd: JointVector::<7>::zeros(),
    };
    let options = ArmPlantOptions {
        step_s: PERIOD_S / 10.0,
        substeps: 10,
        effects,
    };
    let mut plant = ArmPlant::new(truth, options, start);
    for k in 0..steps {
        let t = k as f64 * PERIOD_S;
        let state = plant.measure();
        id.observe(t, &state);
        let s = plant.true_state();
        let reference =
            JointVector::<7>::from_fn(|i, _| 0.6 * ((1.3 + 0.7 * i as f64) * t + i as f64).sin());
        let wish = truth.gravity_torque(&s.q) + (reference - s.q) * 200.0 - s.qd * 20.0;
        let (tau, _, _) = limits.bound(&wish);
        id.commanded(t, &state, &tau.nm());
        plant.step(&tau);
        assert!(id.payload().is_body());
    }
    id
}

#[test]
fn on_exact_data_the_estimate_converges_to_the_payload() {
    let mut rng = SplitMix64::new(0x2e);
    let base = random_arm(&mut rng);
    let id = identify(&base, ArmPlantEffects::default(), 3000);
    let found = id.payload();
    let truth = payload();
    assert!(id.updates() > 20_000);
    assert!((found.mass_kg - truth.mass_kg).abs() < 1e-3, "{found:?}");
    assert!((found.com_m - truth.com_m).norm() < 1e-3, "{found:?}");
    let inertia_error = (found.inertia_kg_m2 - truth.inertia_kg_m2).abs().max();
    assert!(inertia_error < 1e-3, "{found:?}");
    assert!(id.mass_std_kg() < 0.05, "{}", id.mass_std_kg());
}

#[test]
fn with_sensor_noise_the_mass_stays_near_and_the_payload_a_body() {
    let mut rng = SplitMix64::new(0x2e);
    let base = random_arm(&mut rng);
    let effects = ArmPlantEffects {
        position_noise_rad: [1e-5; 7],
        velocity_noise_rad_s: [1e-3; 7],
        noise_seed: 3,
        ..ArmPlantEffects::default()
    };
    let id = identify(&base, effects, 2000);
    assert!(
        (id.payload().mass_kg - 2.0).abs() < 0.1,
        "{:?}",
        id.payload()
    );
}

#[test]
fn the_projection_keeps_bodies_in_the_ball_and_makes_a_body_of_anything() {
    let radius = 0.2;
    let body = payload();
    let back = project(&parameters_of(&body), radius);
    assert!((back.mass_kg - body.mass_kg).abs() < 1e-12);
    assert!((back.com_m - body.com_m).norm() < 1e-12);
    assert!((back.inertia_kg_m2 - body.inertia_kg_m2).abs().max() < 1e-12);
    let mut rng = SplitMix64::new(0x3f);
    for _ in 0..2000 {
        let pi = PayloadParameters::from_fn(|i, _| match i {
            0 => rng.uniform(-1.0, 5.0),
            1..=3 => rng.uniform(-2.0, 2.0),
            _ => rng.uniform(-1.0, 1.0),
        });
        let p = project(&pi, radius);
        assert!(p.is_finite() && p.is_body(), "{pi:?} gave {p:?}");
        assert!(p.com_m.norm() <= radius * (1.0 + 1e-12));
        assert!(p.mass_kg >= 0.0);
        let moments = p.inertia_kg_m2.symmetric_eigenvalues();
        assert!(moments
            .iter()
            .all(|m| *m <= 2.0 * p.mass_kg * radius * radius + 1e-12));
    }
    let mut nan = parameters_of(&body);
    nan[4] = f64::NAN;
    assert_eq!(project(&nan, radius), LinkInertia::ZERO);
}

#[test]
fn random_and_non_finite_input_leaves_a_body_and_skips_the_bad_samples() {
    let mut rng = SplitMix64::new(0x40);
    let base = random_arm(&mut rng);
    let limits = ArmTorqueLimits::new([80.0; 7]).unwrap();
    let settings = ArmIdentificationSettings {
        method: IdentificationMethod::Rls,
        ..ArmIdentificationSettings::default()
    };
    let mut id = settings
        .build(&base, &payload(), &limits, PERIOD_S)
        .unwrap()
        .unwrap();
    assert_eq!(id.payload(), &payload());
    for k in 0..500 {
        let t = k as f64 * PERIOD_S;
        let state = random_state::<7>(&mut rng);
        id.observe(t, &state);
        let tau = JointVector::<7>::from_fn(|_, _| rng.uniform(-80.0, 80.0));
        id.commanded(t, &state, &tau);
        assert!(id.payload().is_body(), "{:?}", id.payload());
        assert!(id.payload().com_m.norm() <= settings.payload_radius_m * (1.0 + 1e-12));
    }
    assert!(id.updates() > 0);
    let (before, updates) = (id.clone(), id.updates());
    let mut bad = random_state::<7>(&mut rng);
    bad.qd[3] = f64::NAN;
    id.observe(0.5, &bad);
    id.commanded(0.5, &bad, &JointVector::<7>::zeros());
    let good = random_state::<7>(&mut rng);
    id.observe(0.501, &good);
    id.commanded(0.501, &good, &JointVector::from_element(f64::INFINITY));
    id.observe(0.502, &good);
    assert_eq!(id.updates(), updates);
    assert_eq!(id.payload(), before.payload());
    assert_eq!(id.parameters(), before.parameters());
}

#[test]
fn settings_name_the_field_they_refuse() {
    let bad = |f: fn(&mut ArmIdentificationSettings)| {
        let mut s = ArmIdentificationSettings::default();
        f(&mut s);
        s.validate().unwrap_err().field
    };
    assert_eq!(bad(|s| s.payload_radius_m = 0.0), "payload_radius_m");
    assert_eq!(
        bad(|s| s.filter_time_constant_s = f64::NAN),
        "filter_time_constant_s"
    );
    assert_eq!(bad(|s| s.prior_std_relative = -1.0), "prior_std_relative");
    assert!(ArmIdentificationSettings::default().validate().is_ok());
}
