//! The estimator against the simulated arm (exact plant, with and without
//! sensor noise), its projection on arbitrary inputs, its settings.

use super::*;
use crate::control::{tracking::TrackingSettings, ArmController, ArmPath, ArmTaskKind};
use crate::law::{LawKind, LawSettings};
use crate::model::Task2;
use crate::path::{AnyPath, Circle};
use crate::plant::{ArmPlant, PlantEffects, PlantOptions};
use proptest::prelude::*;

const PERIOD_S: f64 = 0.001;

fn limits() -> TorqueLimits {
    TorqueLimits::new([4.0, 2.0]).unwrap()
}

fn rls() -> IdentificationSettings {
    IdentificationSettings {
        method: IdentificationMethod::Rls,
        ..IdentificationSettings::default()
    }
}

fn plant(effects: PlantEffects) -> ArmPlant<2, Scara> {
    ArmPlant::new(
        Scara::new(ScaraParams::PAPER).unwrap(),
        PlantOptions {
            step_s: PERIOD_S / 10.0,
            substeps: 10,
            effects,
        }
        .into(),
        JointState2 {
            q: Joint2::new(0.1, 1.2),
            qd: Joint2::zeros(),
        }
        .into(),
    )
}

fn noisy() -> PlantEffects {
    PlantEffects {
        position_noise_rad: 1e-5,
        velocity_noise_rad_s: 1e-3,
        noise_seed: 7,
        ..PlantEffects::default()
    }
}

/// Runs the estimator for `steps` periods on the arm driven by smooth
/// multi-sine torques inside the bound (open loop, so nothing but the
/// estimator is under test) and returns the masses it ends with.
fn identify_open_loop(
    settings: IdentificationSettings,
    start_scale: f64,
    effects: PlantEffects,
    steps: u64,
) -> [f64; 3] {
    let prior = Scara::new(ScaraParams::PAPER.with_masses_scaled(start_scale)).unwrap();
    let mut id = settings.build(&prior, &limits(), PERIOD_S).unwrap();
    let mut arm = plant(effects);
    for k in 0..steps {
        let t = k as f64 * PERIOD_S;
        let state: JointState2 = arm.measure().into();
        id.observe(t, &state);
        // Damping on the true rates keeps the arm in a bounded swing.
        let qd = arm.true_state().qd;
        let wish = Joint2::new(
            2.0 * (7.0 * t).sin() + 1.0 * (17.0 * t).sin() - 0.8 * qd[0],
            0.8 * (11.0 * t).sin() + 0.5 * (23.0 * t).cos() - 0.3 * qd[1],
        );
        let (tau, _, _) = limits().bound(&wish);
        id.commanded(t, &state, &tau.nm());
        arm.step(&tau.into());
    }
    id.masses_kg()
}

fn relative_errors(masses: [f64; 3]) -> [f64; 3] {
    let truth = [
        ScaraParams::PAPER.m1_kg,
        ScaraParams::PAPER.m2_kg,
        ScaraParams::PAPER.mt_kg,
    ];
    [0, 1, 2].map(|i| (masses[i] - truth[i]).abs() / truth[i])
}

/// With the default settings the prior, which never fades, pulls a little
/// (the prior is off by x0.3 here); with a weak prior the equations alone
/// give the masses to the discretisation's accuracy.
#[test]
fn converges_to_the_true_masses_on_the_exact_plant() {
    let weak_prior = IdentificationSettings {
        prior_std_relative: 100.0,
        ..rls()
    };
    for scale in [0.3, 1.5] {
        let errors = relative_errors(identify_open_loop(
            rls(),
            scale,
            PlantEffects::default(),
            2000,
        ));
        assert!(
            errors.iter().all(|e| *e < 2e-3),
            "from x{scale}: relative errors {errors:?}"
        );
        let errors = relative_errors(identify_open_loop(
            weak_prior,
            scale,
            PlantEffects::default(),
            2000,
        ));
        assert!(
            errors.iter().all(|e| *e < 2e-5),
            "weak prior, from x{scale}: relative errors {errors:?}"
        );
    }
}

#[test]
fn converges_near_the_true_masses_with_sensor_noise() {
    for scale in [0.3, 1.5] {
        let errors = relative_errors(identify_open_loop(rls(), scale, noisy(), 3000));
        assert!(
            errors.iter().all(|e| *e < 0.03),
            "from x{scale}: relative errors {errors:?}"
        );
    }
}

#[test]
fn a_wrong_prior_stays_put_without_equations() {
    let prior = Scara::new(ScaraParams::PAPER.with_masses_scaled(0.3)).unwrap();
    let mut id = rls().build(&prior, &limits(), PERIOD_S).unwrap();
    let state = JointState2 {
        q: Joint2::new(0.1, 1.2),
        qd: Joint2::zeros(),
    };
    // Samples further apart than the largest gap make no equation.
    for k in 0..20 {
        let t = k as f64 * 10.0 * PERIOD_S;
        id.observe(t, &state);
        id.commanded(t, &state, &Joint2::new(4.0, 2.0));
    }
    assert_eq!(id.updates(), 0);
    let p = ScaraParams::PAPER.with_masses_scaled(0.3);
    assert_eq!(id.masses_kg(), [p.m1_kg, p.m2_kg, p.mt_kg]);
}

#[test]
fn a_broken_chain_makes_no_equation_across_the_break() {
    let prior = Scara::new(ScaraParams::PAPER).unwrap();
    let mut id = rls().build(&prior, &limits(), PERIOD_S).unwrap();
    let s = JointState2::default();
    id.observe(0.0, &s);
    id.commanded(0.0, &s, &Joint2::new(1.0, 1.0));
    id.break_chain();
    id.observe(PERIOD_S, &s);
    assert_eq!(id.updates(), 0);
    id.commanded(PERIOD_S, &s, &Joint2::new(1.0, 1.0));
    id.observe(2.0 * PERIOD_S, &s);
    assert_eq!(id.updates(), 2, "one equation per joint");
}

/// The whole loop: the model-predictive law on the paper's circle with a
/// controller model whose masses are off by x0.3 or x1.5 identifies them
/// and tracks as with the exact model.
#[test]
fn mpc_with_identification_finds_the_masses_in_closed_loop() {
    let path =
        AnyPath::Circle(Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap());
    let truth = Scara::new(ScaraParams::PAPER).unwrap();
    let q0 = truth
        .inverse_kinematics(&Task2::new(0.48, 0.13), crate::model::Elbow::Positive)
        .unwrap();
    for scale in [0.3, 1.5] {
        let model = Scara::new(ScaraParams::PAPER.with_masses_scaled(scale)).unwrap();
        let settings = LawSettings {
            kind: LawKind::Mpc,
            ..LawSettings::default()
        };
        let mut controller = ArmController::new(
            model,
            ArmPath::Planar(path),
            ArmTaskKind::PlanarTip,
            &settings.choice(PERIOD_S),
            None,
            limits().into(),
            TrackingSettings::default(),
        )
        .unwrap()
        .with_identification(rls().build(&model, &limits(), PERIOD_S));
        let mut arm = ArmPlant::new(
            truth,
            PlantOptions {
                step_s: PERIOD_S / 10.0,
                substeps: 10,
                effects: PlantEffects::default(),
            }
            .into(),
            crate::arm::ArmState {
                q: q0,
                qd: Joint2::zeros(),
            },
        );
        let mut late_error_m: f64 = 0.0;
        for k in 0..1000u64 {
            let step = controller.step(k as f64 * PERIOD_S, &arm.measure());
            if k >= 500 {
                late_error_m = late_error_m.max(step.error_m[0].hypot(step.error_m[1]));
            }
            arm.step(&step.tau);
        }
        let errors = relative_errors(controller.identification().unwrap().masses_kg());
        assert!(
            errors.iter().all(|e| *e < 0.02),
            "x{scale}: relative errors {errors:?}"
        );
        // After the start-up transient the path is held to a micrometre.
        assert!(late_error_m < 1e-6, "x{scale}: late error {late_error_m} m");
    }
}

#[test]
fn off_builds_no_estimator() {
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    assert!(IdentificationSettings::default()
        .build(&model, &limits(), PERIOD_S)
        .is_none());
}

#[test]
fn settings_name_the_bad_field() {
    let bad = [
        (
            IdentificationSettings {
                filter_time_constant_s: 0.0,
                ..rls()
            },
            "filter_time_constant_s",
        ),
        (
            IdentificationSettings {
                forgetting_time_constant_s: f64::NAN,
                ..rls()
            },
            "forgetting_time_constant_s",
        ),
        (
            IdentificationSettings {
                prior_std_relative: -1.0,
                ..rls()
            },
            "prior_std_relative",
        ),
        (
            IdentificationSettings {
                residual_std_relative: f64::INFINITY,
                ..rls()
            },
            "residual_std_relative",
        ),
    ];
    for (settings, field) in bad {
        assert_eq!(settings.validate().unwrap_err().field, field);
    }
    assert!(rls().validate().is_ok());
}

fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -1e3..1e3f64,
        1 => prop::num::f64::ANY,
        1 => Just(0.0),
    ]
}

fn assert_valid(id: &RlsInertia, q2: f64) -> Result<(), TestCaseError> {
    let [m1, m2, mt] = id.masses_kg();
    prop_assert!(
        id.model().params().validate().is_ok(),
        "{:?}",
        id.masses_kg()
    );
    prop_assert!(m1 >= LINK_MASS_RANGE_KG.0 && m2 >= LINK_MASS_RANGE_KG.0 && mt >= 0.0);
    for q in [0.0, q2, std::f64::consts::PI] {
        let m = id.model().mass_matrix(&Joint2::new(0.0, q));
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        prop_assert!(m[(0, 0)] > 0.0 && det > 0.0, "M({q}) = {m:?}");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Whatever it is fed (any states, torques and times, NaN and
    /// infinities included), the model the estimator hands the law is a
    /// valid arm with a positive-definite mass matrix.
    #[test]
    fn the_model_is_always_valid(
        samples in prop::collection::vec(
            (any_value(), any_value(), any_value(), any_value(), any_value(), any_value(), 0.0..0.005f64),
            1..60,
        ),
        scale in 0.01..100.0f64,
        q2 in -3.2..3.2f64,
        t1 in 0.0..10.0f64, t2 in 0.0..10.0f64,
    ) {
        let prior = Scara::new(ScaraParams::PAPER.with_masses_scaled(scale)).unwrap();
        let limits = TorqueLimits::new([t1, t2]).unwrap();
        let mut id = rls().build(&prior, &limits, PERIOD_S).unwrap();
        let mut t = 0.0;
        for (q1, q2s, w1, w2, tau1, tau2, dt) in samples {
            t += dt;
            let state = JointState2 { q: Joint2::new(q1, q2s), qd: Joint2::new(w1, w2) };
            id.observe(t, &state);
            assert_valid(&id, q2)?;
            id.commanded(t, &state, &Joint2::new(tau1, tau2));
        }
        prop_assert!(id.masses_std_kg().iter().all(|s| s.is_finite()));
    }
}
