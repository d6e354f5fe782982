//! Property tests of the cycle with a law changed while it runs.

use super::*;
use crate::arm::ArmState;
use crate::law::{LawKind, LawSettings, TorqueLimits};
use crate::model::{Joint2, ScaraParams, Task2};
use crate::path::{AnyPath, Circle};
use proptest::prelude::*;

/// The SCARA's controller of `model` on the paper's circle with `settings`.
fn scara_controller(model: Scara, settings: &LawSettings, limits: TorqueLimits) -> ScaraController {
    let path =
        AnyPath::Circle(Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap());
    ArmController::new(
        model,
        ArmPath::Planar(path),
        ArmTaskKind::PlanarTip,
        &settings.choice(0.001),
        None,
        limits.into(),
        tracking::TrackingSettings::default(),
    )
    .unwrap()
}

fn law_kind() -> impl Strategy<Value = LawKind> {
    prop_oneof![
        Just(LawKind::Rmac),
        Just(LawKind::PointwiseOptimal),
        Just(LawKind::PdOptimal),
        Just(LawKind::Mpc),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// The safety property across live changes: whatever law, gains and
    /// horizon are switched in between two cycles, on whatever state, every
    /// torque the controller hands out is finite and within its bound.
    #[test]
    fn a_law_switched_between_cycles_keeps_every_torque_bounded(
        changes in prop::collection::vec(
            (law_kind(), 0.0..500.0f64, 0.0..50_000.0f64, 0.001..0.05f64, 1usize..4),
            1..6,
        ),
        q1 in -3.5..3.5f64, q2 in -3.2..3.2f64,
        w1 in -20.0..20.0f64, w2 in -20.0..20.0f64,
        t1 in 0.1..10.0f64, t2 in 0.1..10.0f64,
    ) {
        let limits = TorqueLimits::new([t1, t2]).unwrap();
        let model = Scara::new(ScaraParams::PAPER).unwrap();
        let mut controller = scara_controller(model, &LawSettings::default(), limits);
        let mut state = ArmState { q: Joint2::new(q1, q2), qd: Joint2::new(w1, w2) };
        let mut k = 0u64;
        for (kind, kv, kp, horizon_s, cycles) in changes {
            let mut settings = LawSettings { kind, kv: [kv; 2], kp: [kp; 2], ..LawSettings::default() };
            settings.pd_optimal.horizon_s = horizon_s;
            prop_assert!(settings.validate().is_ok());
            prop_assert!(controller.set_law(&settings.choice(0.001)).is_ok());
            prop_assert_eq!(controller.law_kind().name(), kind.name());
            for _ in 0..cycles {
                let step = controller.step(k as f64 * 0.001, &state);
                let tau = step.tau.nm();
                prop_assert!(tau.iter().all(|v| v.is_finite()), "{:?}", step);
                prop_assert!(tau[0].abs() <= t1 && tau[1].abs() <= t2, "{:?}", step);
                state.q += state.qd * 0.001;
                k += 1;
            }
        }
    }

    /// With the model's masses identified online, on whatever states, model
    /// error and bound (the estimate moving all the while), every torque is
    /// finite and within its bound, and the model stays a valid arm.
    #[test]
    fn identification_keeps_every_torque_bounded(
        kind in law_kind(),
        scale in 0.05..20.0f64,
        states in prop::collection::vec(
            (-3.5..3.5f64, -3.2..3.2f64, -20.0..20.0f64, -20.0..20.0f64),
            1..40,
        ),
        t1 in 0.1..10.0f64, t2 in 0.1..10.0f64,
    ) {
        use crate::identification::{IdentificationMethod, IdentificationSettings};
        let limits = TorqueLimits::new([t1, t2]).unwrap();
        let model = Scara::new(ScaraParams::PAPER.with_masses_scaled(scale)).unwrap();
        let identification = IdentificationSettings {
            method: IdentificationMethod::Rls,
            ..IdentificationSettings::default()
        }
        .build(&model, &limits, 0.001);
        let settings = LawSettings { kind, ..LawSettings::default() };
        let mut controller =
            scara_controller(model, &settings, limits).with_identification(identification);
        for (k, (q1, q2, w1, w2)) in states.into_iter().enumerate() {
            let state = ArmState { q: Joint2::new(q1, q2), qd: Joint2::new(w1, w2) };
            let step = controller.step(k as f64 * 0.001, &state);
            let tau = step.tau.nm();
            prop_assert!(tau.iter().all(|v| v.is_finite()), "{:?}", step);
            prop_assert!(tau[0].abs() <= t1 && tau[1].abs() <= t2, "{:?}", step);
            let id = controller.identification().unwrap();
            prop_assert!(id.model().params().validate().is_ok());
        }
    }
}
