//! The two models behind [`ArmDynamics`] agree, and the chain's one-pass
//! evaluations are bit for bit its separate ones.

use super::*;
use crate::model::chain::tests::random_arm;
use crate::model::{scara_chain, ScaraParams};
use crate::rng::SplitMix64;
use nalgebra::SMatrix;

/// Largest |a − b| over the entries, relative to max(1, |b|).
fn relative<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0, f64::max)
}

fn random_joints<const N: usize>(rng: &mut SplitMix64, size: f64) -> JointVector<N> {
    JointVector::<N>::from_fn(|_, _| rng.uniform(-size, size))
}

#[test]
fn the_scara_closed_form_matches_its_chain_through_the_trait() {
    let mut rng = SplitMix64::new(24);
    let mut worst = 0.0_f64;
    for params in [
        ScaraParams::PAPER,
        ScaraParams::PAPER.with_masses_scaled(1.7),
    ] {
        let closed = Scara::new(params).unwrap();
        let chain = scara_chain(&params).unwrap();
        for _ in 0..500 {
            let (q, qd, tau) = (
                random_joints::<2>(&mut rng, 3.0),
                random_joints::<2>(&mut rng, 4.0),
                random_joints::<2>(&mut rng, 20.0),
            );
            let (a, b) = (
                &closed as &dyn ArmDynamics<2>,
                &chain as &dyn ArmDynamics<2>,
            );
            worst = worst.max(relative(&a.mass_matrix(&q), &b.mass_matrix(&q)));
            worst = worst.max(relative(&a.bias(&q, &qd), &b.bias(&q, &qd)));
            let (fa, fb) = (
                a.forward_dynamics(&q, &qd, &tau).unwrap(),
                b.forward_dynamics(&q, &qd, &tau).unwrap(),
            );
            worst = worst.max(relative(&fa, &fb));
            let (da, db) = (
                a.forward_dynamics_derivatives(&q, &qd, &tau).unwrap(),
                b.forward_dynamics_derivatives(&q, &qd, &tau).unwrap(),
            );
            for (x, y) in [
                (da.d_qdd_d_q, db.d_qdd_d_q),
                (da.d_qdd_d_qd, db.d_qdd_d_qd),
                (da.d_qdd_d_tau, db.d_qdd_d_tau),
            ] {
                worst = worst.max(relative(&x, &y));
            }
            assert_eq!(da.qdd, fa, "the derivatives' q̈ is the forward dynamics'");
            let (ka, kb) = (a.tip_kinematics(&q, &qd), b.tip_kinematics(&q, &qd));
            worst = worst.max(relative(&ka.jacobian_linear, &kb.jacobian_linear));
            worst = worst.max(relative(&ka.jacobian_angular, &kb.jacobian_angular));
            worst = worst.max(relative(&ka.jdot_qdot_linear, &kb.jdot_qdot_linear));
            worst = worst.max(relative(&ka.jdot_qdot_angular, &kb.jdot_qdot_angular));
            worst = worst.max(relative(
                &ka.pose.translation.vector,
                &kb.pose.translation.vector,
            ));
            worst = worst.max(relative(
                ka.pose.rotation.to_rotation_matrix().matrix(),
                kb.pose.rotation.to_rotation_matrix().matrix(),
            ));
            assert_eq!(ka.pose, a.tip_pose(&q));
            assert_eq!(
                a.tip_position(&q),
                a.tip_pose(&q).translation.vector,
                "the closed form's tip position is its pose's, bit for bit"
            );
        }
    }
    assert!(worst < 1e-12, "closed form vs chain: {worst:e}");
}

#[test]
fn the_scara_closed_form_derivatives_match_central_differences() {
    let closed = Scara::new(ScaraParams::PAPER).unwrap();
    let mut rng = SplitMix64::new(25);
    for _ in 0..100 {
        let (q, qd, tau) = (
            random_joints::<2>(&mut rng, 3.0),
            random_joints::<2>(&mut rng, 4.0),
            random_joints::<2>(&mut rng, 20.0),
        );
        let d = ArmDynamics::forward_dynamics_derivatives(&closed, &q, &qd, &tau).unwrap();
        let h = 1e-6;
        for j in 0..2 {
            let e = JointVector::<2>::ith(j, h);
            let fd = |q: JointVector<2>, qd: JointVector<2>, tau: JointVector<2>| {
                ArmDynamics::forward_dynamics(&closed, &q, &qd, &tau).unwrap()
            };
            let by_q = (fd(q + e, qd, tau) - fd(q - e, qd, tau)) / (2.0 * h);
            let by_qd = (fd(q, qd + e, tau) - fd(q, qd - e, tau)) / (2.0 * h);
            let by_tau = (fd(q, qd, tau + e) - fd(q, qd, tau - e)) / (2.0 * h);
            for (numeric, exact) in [
                (by_q, d.d_qdd_d_q.column(j).into_owned()),
                (by_qd, d.d_qdd_d_qd.column(j).into_owned()),
                (by_tau, d.d_qdd_d_tau.column(j).into_owned()),
            ] {
                assert!(relative(&numeric, &exact) < 1e-6, "{numeric} vs {exact}");
            }
        }
    }
}

#[test]
fn the_chains_one_pass_terms_are_bit_for_bit_its_separate_ones() {
    let mut rng = SplitMix64::new(26);
    for _ in 0..50 {
        let chain = random_arm(&mut rng);
        let (q, qd) = (
            random_joints::<7>(&mut rng, 2.0),
            random_joints::<7>(&mut rng, 3.0),
        );
        let tip = chain.tip_kinematics(&q, &qd);
        let (linear, angular) = chain.tip_jacobian(&q);
        let (jdq_linear, jdq_angular) = chain.tip_jdot_qdot(&q, &qd);
        assert_eq!(tip.pose, chain.tip_pose(&q));
        assert_eq!(
            (tip.jacobian_linear, tip.jacobian_angular),
            (linear, angular)
        );
        assert_eq!(
            (tip.jdot_qdot_linear, tip.jdot_qdot_angular),
            (jdq_linear, jdq_angular)
        );
        let (mass, bias) = chain.mass_and_bias(&q, &qd);
        assert_eq!(mass, chain.mass_matrix(&q));
        assert_eq!(bias, chain.bias(&q, &qd));
    }
}
