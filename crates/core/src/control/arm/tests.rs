use super::*;
use crate::model::chain::{ChainJoint, JointKind, LinkInertia};
use crate::model::{scara_chain, ScaraParams};
use crate::plant::{ArmPlant, ArmPlantEffects, ArmPlantOptions};
use nalgebra::{Isometry3, Matrix3, Vector3};
use proptest::prelude::*;

/// A 7-joint arm of alternating vertical and horizontal axes (an
/// anthropomorphic arm like the Panda), 0.2 to 0.3 m links, in gravity.
fn seven_joint_arm() -> SerialChain<7> {
    let joints = std::array::from_fn(|i| ChainJoint {
        kind: JointKind::Revolute,
        origin: Isometry3::translation(0.0, 0.0, if i == 0 { 0.3 } else { 0.2 }),
        axis: if i % 2 == 0 {
            Vector3::z_axis()
        } else {
            Vector3::y_axis()
        },
    });
    let links = std::array::from_fn(|i| LinkInertia {
        mass_kg: 3.0 - 0.3 * i as f64,
        com_m: Vector3::new(0.0, 0.0, 0.1),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.02, 0.02, 0.01)),
    });
    SerialChain::new(
        joints,
        links,
        Isometry3::translation(0.0, 0.0, 0.1),
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap()
}

const READY: [f64; 7] = [0.0, 0.6, 0.0, -1.6, 0.0, 1.0, 0.0];
const LIMITS: [f64; 7] = [80.0, 80.0, 60.0, 60.0, 20.0, 20.0, 10.0];

fn ready() -> ArmState<7> {
    ArmState {
        q: JointVector::<7>::from(READY),
        qd: JointVector::<7>::zeros(),
    }
}

/// A 5 cm circle starting at the tip of the ready posture, in the x-z plane.
fn circle(chain: &SerialChain<7>) -> Circle3 {
    let tip = chain.tip_position(&ready().q);
    Circle3::new(
        tip - Vector3::new(0.05, 0.0, 0.0),
        0.05,
        0.25,
        1.0,
        Vector3::y(),
        Vector3::x(),
    )
    .unwrap()
}

fn choice(kind: ArmLawKind) -> ArmLawChoice {
    ArmLawChoice {
        kind,
        ..ArmLawChoice::default()
    }
}

fn posture() -> NullSpacePosture<7> {
    NullSpacePosture {
        posture: ready().q,
        stiffness_1_s2: 25.0,
        damping_1_s: 10.0,
    }
}

fn controller(kind: ArmLawKind, task: ArmTaskKind, model: SerialChain<7>) -> ArmController<7> {
    let truth = seven_joint_arm();
    ArmController::new(
        model,
        ArmPath::Circle(circle(&truth)),
        task,
        &choice(kind),
        Some(posture()),
        ArmTorqueLimits::new(LIMITS).unwrap(),
        TrackingSettings::default(),
    )
    .unwrap()
}

/// Runs a controller against an [`ArmPlant`] of the true arm for the
/// circle's lap; returns the largest tip error (m) and every step.
fn closed_loop(mut c: ArmController<7>) -> (f64, Vec<ArmControlStep<7>>) {
    let truth = seven_joint_arm();
    let options = ArmPlantOptions {
        step_s: 1e-4,
        substeps: 10,
        effects: ArmPlantEffects::default(),
    };
    let mut plant = ArmPlant::new(truth, options, ready());
    let steps = (circle(&truth).duration_s() / 1e-3).round() as usize;
    let mut worst: f64 = 0.0;
    let mut all = Vec::with_capacity(steps + 1);
    for k in 0..=steps {
        let measured = plant.measure();
        let step = c.step(k as f64 * 1e-3, &measured);
        let e = step.error_m;
        worst = worst.max((e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt());
        all.push(step);
        plant.step(&step.tau);
    }
    (worst, all)
}

#[test]
fn every_law_tracks_a_tip_circle_on_a_seven_joint_arm_in_its_bound() {
    let truth = seven_joint_arm();
    let limits = ArmTorqueLimits::new(LIMITS).unwrap();
    for kind in ArmLawKind::ALL {
        for task in [
            ArmTaskKind::TipPosition,
            ArmTaskKind::Pose {
                orientation: tip_orientation(&truth, &ready().q),
            },
        ] {
            let (worst, steps) = closed_loop(controller(kind, task, truth));
            assert!(worst < 5e-3, "{} {}: {worst} m", kind.name(), task.name());
            for s in &steps {
                assert!(limits.contains(&s.tau.nm()));
                assert_eq!(s.task_dimension as usize, task.dimension(7));
                assert!(s.task_error[task.dimension(7)..].iter().all(|&v| v == 0.0));
                assert!(!s.tracking_lost);
            }
            if kind == ArmLawKind::Rmac {
                assert!(steps.iter().all(|s| s.qp_status.is_none()));
            } else {
                assert!(steps.iter().all(|s| s.qp_status.is_some()));
            }
        }
    }
}

#[test]
fn the_same_inputs_give_the_same_steps() {
    let truth = seven_joint_arm();
    let (_, a) = closed_loop(controller(
        ArmLawKind::PdOptimal,
        ArmTaskKind::TipPosition,
        truth.with_masses_scaled(0.8),
    ));
    let (_, b) = closed_loop(controller(
        ArmLawKind::PdOptimal,
        ArmTaskKind::TipPosition,
        truth.with_masses_scaled(0.8),
    ));
    assert_eq!(a, b);
}

#[test]
fn a_joint_trajectory_is_tracked_and_the_desired_tip_follows_it() {
    let truth = seven_joint_arm();
    let end = JointVector::<7>::from([0.3, 0.4, -0.2, -1.2, 0.3, 0.8, 0.5]);
    let path = JointTrajectory::through(&[ready().q, end], &[1.0]).unwrap();
    let mut c = ArmController::new(
        truth,
        ArmPath::Joint(path),
        ArmTaskKind::Joint,
        &choice(ArmLawKind::PdOptimal),
        None,
        ArmTorqueLimits::new(LIMITS).unwrap(),
        TrackingSettings::default(),
    )
    .unwrap();
    let mut plant = ArmPlant::new(
        truth,
        ArmPlantOptions {
            step_s: 1e-4,
            substeps: 10,
            effects: ArmPlantEffects::default(),
        },
        ready(),
    );
    let mut last = None;
    for k in 0..=1200 {
        let step = c.step(k as f64 * 1e-3, &plant.measure());
        plant.step(&step.tau);
        last = Some(step);
    }
    let last = last.unwrap();
    assert_eq!(last.task_dimension, 7);
    assert!((plant.true_state().q - end).amax() < 1e-3);
    let tip_at_end: [f64; 3] = truth.tip_position(&end).into();
    assert_eq!(last.desired_tip_m, tip_at_end);
}

#[test]
fn on_the_scara_chain_the_planar_task_tracks_the_papers_circle() {
    let params = ScaraParams::PAPER;
    let chain = scara_chain(&params).unwrap();
    let center = Vector3::new(0.45, 0.13, 0.0);
    let path = Circle3::new(center, 0.03, 0.1902, 1.0, Vector3::z(), Vector3::x()).unwrap();
    let scara = crate::model::Scara::new(params).unwrap();
    let start_q = scara
        .inverse_kinematics(
            &nalgebra::Vector2::new(0.48, 0.13),
            crate::model::Elbow::Positive,
        )
        .unwrap();
    let start = ArmState {
        q: start_q,
        qd: JointVector::<2>::zeros(),
    };
    let mut c = ArmController::new(
        chain,
        ArmPath::Circle(path),
        ArmTaskKind::PlanarTip,
        &choice(ArmLawKind::PdOptimal),
        None,
        ArmTorqueLimits::new([4.0, 2.0]).unwrap(),
        TrackingSettings::default(),
    )
    .unwrap();
    let mut plant = ArmPlant::new(
        chain,
        ArmPlantOptions {
            step_s: 1e-4,
            substeps: 10,
            effects: ArmPlantEffects::default(),
        },
        start,
    );
    let steps = (path.duration_s() / 1e-3).round() as usize;
    let mut second_half: f64 = 0.0;
    for k in 0..=steps {
        let step = c.step(k as f64 * 1e-3, &plant.measure());
        if k > steps / 2 {
            second_half = second_half.max(step.error_m[0].hypot(step.error_m[1]));
        }
        plant.step(&step.tau);
    }
    assert!(second_half < 2e-3, "{second_half} m");
}

#[test]
fn bad_combinations_are_refused_naming_the_field() {
    let truth = seven_joint_arm();
    let limits = ArmTorqueLimits::new(LIMITS).unwrap();
    let build = |path: ArmPath<7>, task: ArmTaskKind, law: ArmLawChoice| {
        ArmController::new(
            truth,
            path,
            task,
            &law,
            None,
            limits,
            TrackingSettings::default(),
        )
        .err()
        .map(|e| e.field)
    };
    let tip_path = ArmPath::Circle(circle(&truth));
    let joint_path =
        ArmPath::Joint(JointTrajectory::through(&[ready().q, ready().q], &[1.0]).unwrap());
    let pd = choice(ArmLawKind::PdOptimal);
    assert_eq!(
        build(joint_path, ArmTaskKind::TipPosition, pd).as_deref(),
        Some("path.kind")
    );
    assert_eq!(
        build(tip_path, ArmTaskKind::Joint, pd).as_deref(),
        Some("path.kind")
    );
    let mut bad = choice(ArmLawKind::Rmac);
    bad.kv_per_s[1] = -1.0;
    assert_eq!(
        build(tip_path, ArmTaskKind::TipPosition, bad).as_deref(),
        Some("law.kv[1]")
    );
    // Axes beyond the task's are not used, so not checked.
    bad.kv_per_s = [40.0; MAX_TASK_DIMENSION];
    bad.kv_per_s[5] = f64::NAN;
    assert_eq!(build(tip_path, ArmTaskKind::TipPosition, bad), None);
    let mut bad = pd;
    bad.pd_horizon_s = 0.0;
    assert_eq!(
        build(tip_path, ArmTaskKind::TipPosition, bad).as_deref(),
        Some("law.horizon_s")
    );
    // Two joints cannot hold a 3-D point or a pose.
    let scara = scara_chain(&ScaraParams::PAPER).unwrap();
    let refused = ArmController::new(
        scara,
        ArmPath::Circle(circle(&truth)),
        ArmTaskKind::TipPosition,
        &pd,
        None,
        ArmTorqueLimits::new([4.0, 2.0]).unwrap(),
        TrackingSettings::default(),
    )
    .unwrap_err();
    assert_eq!(refused.field, "task.kind");
}

fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -10.0..10.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-1e300),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Any measured state, NaN and infinities included, at any time: every
    /// law on every task of the 7-joint arm commands a finite torque inside
    /// the bound, and the step's gains are finite.
    #[test]
    fn any_state_gives_a_torque_inside_the_bound(
        q in proptest::array::uniform7(any_value()),
        qd in proptest::array::uniform7(any_value()),
        t in prop_oneof![0.0..3.0f64, Just(f64::NAN)],
        scale in 0.3..2.0f64,
    ) {
        let truth = seven_joint_arm();
        let limits = ArmTorqueLimits::new(LIMITS).unwrap();
        let state = ArmState { q: JointVector::<7>::from(q), qd: JointVector::<7>::from(qd) };
        for kind in ArmLawKind::ALL {
            for task in [
                ArmTaskKind::TipPosition,
                ArmTaskKind::Pose { orientation: tip_orientation(&truth, &ready().q) },
            ] {
                let mut c = controller(kind, task, truth.with_masses_scaled(scale));
                let step = c.step(t, &state);
                prop_assert!(limits.contains(&step.tau.nm()), "{kind:?} {state:?} -> {:?}", step.tau);
                prop_assert!(step.kv_per_s.iter().chain(&step.kp_per_s2).all(|g| g.is_finite()));
            }
        }
    }

    /// The same on the two-joint SCARA chain with the planar task.
    #[test]
    fn any_scara_state_gives_a_torque_inside_the_bound(
        q in proptest::array::uniform2(any_value()),
        qd in proptest::array::uniform2(any_value()),
    ) {
        let chain = scara_chain(&ScaraParams::PAPER).unwrap();
        let path = Circle3::new(Vector3::new(0.45, 0.13, 0.0), 0.03, 0.19, 2.0, Vector3::z(), Vector3::x()).unwrap();
        let limits = ArmTorqueLimits::new([4.0, 2.0]).unwrap();
        for kind in ArmLawKind::ALL {
            let mut c = ArmController::new(
                chain, ArmPath::Circle(path), ArmTaskKind::PlanarTip, &choice(kind), None, limits,
                TrackingSettings::default(),
            ).unwrap();
            let step = c.step(0.5, &ArmState { q: JointVector::<2>::from(q), qd: JointVector::<2>::from(qd) });
            prop_assert!(limits.contains(&step.tau.nm()));
        }
    }
}

/// A law switched between two cycles runs exactly as a controller built
/// with that law from that cycle on (same torque, bit for bit: no bump
/// beyond what the new law commands), for a switch to RMAC and one back to
/// PD-optimal with changed weights; a refused law changes nothing.
#[test]
fn a_law_set_between_two_cycles_runs_as_a_fresh_controller_of_that_law() {
    let truth = seven_joint_arm();
    let options = ArmPlantOptions {
        step_s: 1e-4,
        substeps: 10,
        effects: ArmPlantEffects::default(),
    };
    let mut plant = ArmPlant::new(truth, options, ready());
    let task = ArmTaskKind::TipPosition;
    let mut running = controller(ArmLawKind::PdOptimal, task, truth);
    let mut bad = choice(ArmLawKind::Rmac);
    bad.kv_per_s[1] = f64::NAN;
    let untouched = running.clone();
    let e = running.set_law(&bad).unwrap_err();
    assert!(e.to_string().starts_with("law."), "{e}");
    assert_eq!(running.law_kind(), ArmLawKind::PdOptimal);
    let weighted = ArmLawChoice {
        q_weights: [2.0; MAX_TASK_DIMENSION],
        ..choice(ArmLawKind::PdOptimal)
    };
    let switches = [(200, choice(ArmLawKind::Rmac)), (400, weighted)];
    let mut fresh: Option<ArmController<7>> = None;
    let mut reference = untouched;
    for k in 0..600u32 {
        let t_s = f64::from(k) * 1e-3;
        if let Some((_, law)) = switches.iter().find(|(at, _)| *at == k) {
            running.set_law(law).unwrap();
            assert_eq!(running.law_kind(), law.kind);
            let mut c = ArmController::new(
                truth,
                ArmPath::Circle(circle(&truth)),
                task,
                law,
                Some(posture()),
                ArmTorqueLimits::new(LIMITS).unwrap(),
                TrackingSettings::default(),
            )
            .unwrap();
            // The fresh one has its own tracking monitor; only the law
            // is compared.
            c.reset();
            fresh = Some(c);
        }
        let measured = plant.measure();
        let step = running.step(t_s, &measured);
        let expected = match fresh.as_mut() {
            Some(c) => c.step(t_s, &measured),
            None => reference.step(t_s, &measured),
        };
        assert_eq!(step.tau, expected.tau, "step {k}");
        assert_eq!(step.qp_status.is_none(), (200..400).contains(&k));
        plant.step(&step.tau);
    }
}
