//! The offline closed-loop check of the N-joint laws: the Franka Panda
//! (`config/robots/panda/panda.urdf`, 7 joints, gravity) tracking the
//! paper's circle placed in its workspace (10 cm radius at 0.5 m/s, two
//! laps, in a plane tilted 30° from the vertical) under its published torque
//! limits (87, 87, 87, 87, 12, 12, 12) N·m, with the 3-D tip-position task
//! and the 6-D pose task (orientation held), both with joint damping toward
//! the start posture in the null space. Every torque of every step is
//! checked against the limits; the figures are printed
//! (`cargo test --release --test panda_circle -- --nocapture`).

mod arm_loop;

use arm_loop::*;
use pointwise_core::arm::{
    ArmLaw, ArmPdOptimal, ArmPdOptimalSettings, ArmPointwiseOptimal, ArmPointwiseOptimalSettings,
    ArmRmac, ArmRmacSettings, ArmState, ArmTorqueLimits, NullSpacePosture, TipPoseTask,
    TipPositionTask,
};
use pointwise_core::model::chain::{JointVector, SerialChain};
use pointwise_core::path::{PoseSample, SpacePath};

/// Two laps of the 0.5 m/s circle (s).
const LAPS: f64 = 2.0;
/// Reference gains of RMAC and pointwise optimal: critically damped at
/// 20 rad/s (kv 1/s, kp 1/s²).
const GAINS: (f64, f64) = (40.0, 400.0);

fn posture() -> NullSpacePosture<7> {
    NullSpacePosture {
        posture: JointVector::<7>::from(PANDA_READY_RAD),
        stiffness_1_s2: 25.0,
        damping_1_s: 10.0,
    }
}

fn at_ready() -> ArmState<7> {
    ArmState {
        q: JointVector::<7>::from(PANDA_READY_RAD),
        qd: JointVector::<7>::zeros(),
    }
}

/// Runs one law on the position task and returns the figures (mm).
fn position_run(
    law: &mut impl ArmLaw<7, 3>,
    truth: &SerialChain<7>,
    model: &SerialChain<7>,
) -> LoopFigures<7> {
    let circle = panda_circle(truth, LAPS);
    let limits = ArmTorqueLimits::new(PANDA_LIMITS_NM).unwrap();
    run(
        law,
        &TipPositionTask,
        truth,
        model,
        &limits,
        at_ready(),
        circle.duration_s(),
        circle.duration_s() / LAPS,
        |t| circle.sample(t),
        tip_error(truth, &circle),
    )
}

/// Runs one law on the pose task (orientation of the ready posture held).
fn pose_run(law: &mut impl ArmLaw<7, 6>, truth: &SerialChain<7>) -> LoopFigures<7> {
    let circle = panda_circle(truth, LAPS);
    let limits = ArmTorqueLimits::new(PANDA_LIMITS_NM).unwrap();
    let orientation = truth.tip_pose(&at_ready().q).rotation;
    let orientation_error =
        |s: &ArmState<7>| (orientation * truth.tip_pose(&s.q).rotation.inverse()).angle();
    // The task error: the larger of the position error (m) and the
    // orientation error (rad), reported as mm or mrad.
    let position_error = tip_error(truth, &circle);
    run(
        law,
        &TipPoseTask,
        truth,
        truth,
        &limits,
        at_ready(),
        circle.duration_s(),
        circle.duration_s() / LAPS,
        |t| PoseSample::fixed_orientation(circle.sample(t), orientation),
        |s, t| position_error(s, t).max(orientation_error(s)),
    )
}

fn report(name: &str, f: &LoopFigures<7>) {
    eprintln!(
        "{name:<40} max {:7.3}  mean {:7.4}  second lap max {:7.4}  (mm or mrad)  peak |τ|/τmax {:.3}  steps {}",
        f.max_error * 1e3,
        f.mean_error * 1e3,
        f.settled_max_error * 1e3,
        f.max_torque_ratio,
        f.steps
    );
}

fn limits() -> ArmTorqueLimits<7> {
    ArmTorqueLimits::new(PANDA_LIMITS_NM).unwrap()
}

#[test]
fn every_law_tracks_the_circle_with_the_panda_within_its_torque_limits() {
    let panda = panda();
    let (kv, kp) = GAINS;
    for (label, model) in [
        ("exact model", panda),
        ("masses x0.7", panda.with_masses_scaled(0.7)),
    ] {
        let rmac = position_run(
            &mut ArmRmac::new(ArmRmacSettings::uniform(kv, kp), limits(), Some(posture())),
            &panda,
            &model,
        );
        let po = position_run(
            &mut ArmPointwiseOptimal::<7, 3, 14>::new(
                ArmPointwiseOptimalSettings::uniform(kv, kp),
                limits(),
                Some(posture()),
            ),
            &panda,
            &model,
        );
        let pd = position_run(
            &mut ArmPdOptimal::<7, 3, 6, 34>::new(
                ArmPdOptimalSettings::default(),
                limits(),
                Some(posture()),
            ),
            &panda,
            &model,
        );
        for (law, f) in [
            ("rmac", &rmac),
            ("pointwise-optimal", &po),
            ("pd-optimal", &pd),
        ] {
            report(&format!("position, {label}, {law}"), f);
            assert_eq!(f.steps, 2514);
            assert!(f.max_torque_ratio <= 1.0);
            // Tracking, not drifting: with the exact model the second lap
            // stays within a few mm. (With a model error the fixed-gain laws
            // keep a steady error; the figures are printed, not asserted.)
            assert!(
                label != "exact model" || f.settled_max_error < 5e-3,
                "{law} with the {label}: {:.3} mm on the second lap",
                f.settled_max_error * 1e3
            );
        }
        // PD-optimal's per-cycle gains absorb the model error.
        assert!(
            pd.settled_max_error < 1e-3,
            "pd-optimal with the {label}: {:.3} mm on the second lap",
            pd.settled_max_error * 1e3
        );
    }
}

#[test]
fn every_law_tracks_the_circle_and_holds_the_hand_orientation() {
    let panda = panda();
    let (kv, kp) = GAINS;
    let rmac = pose_run(
        &mut ArmRmac::new(ArmRmacSettings::uniform(kv, kp), limits(), Some(posture())),
        &panda,
    );
    let po = pose_run(
        &mut ArmPointwiseOptimal::<7, 6, 14>::new(
            ArmPointwiseOptimalSettings::uniform(kv, kp),
            limits(),
            Some(posture()),
        ),
        &panda,
    );
    let pd = pose_run(
        &mut ArmPdOptimal::<7, 6, 12, 40>::new(
            ArmPdOptimalSettings::default(),
            limits(),
            Some(posture()),
        ),
        &panda,
    );
    for (law, f) in [
        ("rmac", &rmac),
        ("pointwise-optimal", &po),
        ("pd-optimal", &pd),
    ] {
        report(&format!("pose, exact model, {law}"), f);
        assert!(f.max_torque_ratio <= 1.0);
        assert!(
            f.settled_max_error < 5e-3,
            "{law}: {:.3} mm or mrad on the second lap",
            f.settled_max_error * 1e3
        );
    }
}
