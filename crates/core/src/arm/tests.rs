//! The arm laws: the bridge between the SCARA's closed form and
//! `scara_chain` (the same torques), the bound under random states, gains and model errors,
//! gravity compensation, the null-space term, and settings validation.

use super::*;
use crate::model::chain::{ChainJoint, JointKind, LinkInertia};
use crate::model::{scara_chain, JointState2, Scara, ScaraParams, Task2};
use crate::path::{JointSample, PathSample, PointSample, PoseSample};
use crate::qp::QpStatus;
use crate::rng::SplitMix64;
use nalgebra::{Isometry3, Matrix3, SMatrix, Unit, UnitQuaternion, Vector3};
use proptest::prelude::*;

#[test]
fn the_smallest_eigenvalue_matches_nalgebras_eigen_decomposition() {
    let mut rng = SplitMix64::new(11);
    for _ in 0..500 {
        let a = SMatrix::<f64, 6, 4>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
        let b = SMatrix::<f64, 3, 3>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
        let (s6, s3) = (a * a.transpose(), b * b.transpose());
        let want6 = s6.symmetric_eigenvalues().min();
        let want3 = s3.symmetric_eigenvalues().min();
        assert!((smallest_eigenvalue(&s6) - want6).abs() < 1e-13, "{s6}");
        assert!((smallest_eigenvalue(&s3) - want3).abs() < 1e-13, "{s3}");
    }
    assert_eq!(smallest_eigenvalue(&SMatrix::<f64, 2, 2>::zeros()), 0.0);
}

/// The paper's three laws on the SCARA's closed form (what the paper's
/// experiment runs) and on `scara_chain`, fed the same states.
struct Bridge {
    scara: Scara,
    chain: SerialChain<2>,
    rmac: [ArmRmac<2, 2>; 2],
    pointwise: [ArmPointwiseOptimal<2, 2, 4>; 2],
    pd: [ArmPdOptimal<2, 2, 4, 12>; 2],
}

impl Bridge {
    fn new(kv: f64, kp: f64, tau_max: [f64; 2]) -> Self {
        let params = ScaraParams::default();
        let limits = ArmTorqueLimits::new(tau_max).unwrap();
        Self {
            scara: Scara::new(params).unwrap(),
            chain: scara_chain(&params).unwrap(),
            rmac: std::array::from_fn(|_| {
                ArmRmac::new(ArmRmacSettings::uniform(kv, kp), limits, None)
            }),
            pointwise: std::array::from_fn(|_| {
                ArmPointwiseOptimal::new(ArmPointwiseOptimalSettings::uniform(kv, kp), limits, None)
            }),
            pd: std::array::from_fn(|_| {
                ArmPdOptimal::new(ArmPdOptimalSettings::default(), limits, None)
            }),
        }
    }

    /// The largest torque difference (N·m) of the three pairs at one state,
    /// the PD-optimal gains' largest relative difference, and how many of
    /// the three QP-or-not steps were compared (a QP that stopped early, as
    /// infeasible or at its sweep cap, returns its last iterate, which
    /// depends on the sweep at which it stopped: only the bound is checked
    /// there).
    fn compare(&mut self, state: &JointState2, desired: &PathSample) -> (f64, f64, usize) {
        let arm_state = ArmState {
            q: state.q,
            qd: state.qd,
        };
        let closed = PlanarTipTask.linearise(&self.scara, &arm_state, desired);
        let chained = PlanarTipTask.linearise(&self.chain, &arm_state, desired);
        let mut worst = 0.0_f64;
        let mut compared = 0;
        let limits = *self.rmac[0].limits();
        // Torque difference relative to 1 + |τ|∞ (N·m).
        let mut check = |closed: ArmLawOutput<2, 2>, chained: ArmLawOutput<2, 2>| {
            assert!(limits.contains(&closed.torque.nm()));
            assert!(limits.contains(&chained.torque.nm()));
            let (a, b) = (closed.diagnostics, chained.diagnostics);
            let solved = matches!(a.qp_status, None | Some(QpStatus::Solved));
            if !solved {
                return;
            }
            compared += 1;
            let (ta, tb) = (closed.torque.nm(), chained.torque.nm());
            worst = worst.max((ta - tb).amax() / (1.0 + ta.amax()));
            assert_eq!(b.qp_status, a.qp_status);
            assert!(
                at_bound_agrees(a.torque_at_bound, b.torque_at_bound, &tb, &limits),
                "at {state:?}"
            );
            assert!((a.jacobian_damping - b.jacobian_damping).abs() < 1e-9);
            assert_eq!(a.fallback, b.fallback);
        };
        let [r0, r1] = &mut self.rmac;
        check(
            ArmLaw::<2, 2, Scara>::step(r0, &self.scara, &arm_state, &closed),
            r1.step(&self.chain, &arm_state, &chained),
        );
        let [p0, p1] = &mut self.pointwise;
        check(
            ArmLaw::<2, 2, Scara>::step(p0, &self.scara, &arm_state, &closed),
            p1.step(&self.chain, &arm_state, &chained),
        );
        let [d0, d1] = &mut self.pd;
        let closed_pd = ArmLaw::<2, 2, Scara>::step(d0, &self.scara, &arm_state, &closed);
        let chained_pd = d1.step(&self.chain, &arm_state, &chained);
        let gains_of = |o: &ArmLawOutput<2, 2>| [o.kv[0], o.kv[1], o.kp[0], o.kp[1]];
        let (ga, gb) = (gains_of(&closed_pd), gains_of(&chained_pd));
        let gain_scale = 1.0 + ga.iter().fold(0.0_f64, |a, g| a.max(g.abs()));
        let gains = if closed_pd.diagnostics.qp_status == Some(QpStatus::Solved) {
            (0..4)
                .map(|i| (ga[i] - gb[i]).abs() / gain_scale)
                .fold(0.0, f64::max)
        } else {
            0.0
        };
        check(closed_pd, chained_pd);
        (worst, gains, compared)
    }
}

/// True when two at-bound masks agree on every joint whose torque `tau` is
/// not within the QP's tolerance band (1e-7 relative) of its bound: a
/// torque the QP puts on the bound lands there only to its tolerance, on
/// either side of the mask's 1e-9 threshold, by rounding.
fn at_bound_agrees<const N: usize>(
    a: u32,
    b: u32,
    tau: &JointVector<N>,
    limits: &ArmTorqueLimits<N>,
) -> bool {
    let max = limits.max_nm();
    (0..N).all(|i| {
        let on_the_edge = (tau[i].abs() - max[i]).abs() <= 1e-7 * (1.0 + max[i]);
        on_the_edge || (a >> i) & 1 == (b >> i) & 1
    })
}

/// A state of the SCARA on the elbow branch (a few near the stretched arm,
/// where the Jacobian is damped) and a desired motion near its tip.
fn random_scara_case(rng: &mut SplitMix64, scara: &Scara, i: usize) -> (JointState2, PathSample) {
    let q2 = if i % 10 == 0 {
        rng.uniform(-0.02, 0.02)
    } else {
        rng.uniform(0.05, 3.0)
    };
    let q = Joint2::new(rng.uniform(-3.0, 3.0), q2);
    let qd = Joint2::new(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0));
    let tip = scara.forward_kinematics(&q);
    let offset = 0.05 * rng.unit();
    let desired = PathSample {
        position: tip + Task2::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)) * offset,
        velocity: Task2::new(rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)),
        acceleration: Task2::new(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0)),
    };
    (JointState2 { q, qd }, desired)
}

use crate::model::Joint2;

/// The paper's laws on the SCARA's closed form through [`ArmDynamics`]
/// (what the paper's experiment runs) and on the SCARA as a chain give the
/// same torques to 3e-9 (1 + |τ|∞) N·m (the QPs are solved to their
/// tolerance, so model terms that differ by rounding move the answer more
/// than rounding; the largest seen over the 72 000 steps is 1.5e-9), at the paper's
/// bound and gains (1, 1), (12, 36), (54, 300), and at a bound so loose that
/// it never binds, wherever the QP ends solved (the fast path included).
/// Within 0.02 rad of the stretched arm (one state in ten), where the
/// Jacobian is damped and the QPs are ill-conditioned, rounding is
/// amplified: there the test allows 1e-8.
#[test]
fn the_laws_on_the_scara_chain_reproduce_the_laws_on_its_closed_form() {
    let mut rng = SplitMix64::new(0x5CA7A);
    let (mut regular, mut singular, mut worst_gains) = (0.0_f64, 0.0_f64, 0.0_f64);
    let (mut compared, mut steps) = (0, 0);
    for (kv, kp) in [(1.0, 1.0), (12.0, 36.0), (54.0, 300.0)] {
        for tau_max in [[4.0, 2.0], [1e6, 1e6]] {
            let mut bridge = Bridge::new(kv, kp, tau_max);
            for i in 0..4000 {
                let (state, desired) = random_scara_case(&mut rng, &bridge.scara, i);
                let (torque, gains, n) = bridge.compare(&state, &desired);
                let near_singular = state.q[1].abs() < 0.02;
                let allowed = if near_singular { 1e-8 } else { 3e-9 };
                assert!(
                    torque < allowed,
                    "kv {kv} kp {kp} bound {tau_max:?}: \
                     torque differs by {torque:e} \
                     (relative to 1 + |τ|) at {state:?} {desired:?}"
                );
                if near_singular {
                    singular = singular.max(torque);
                } else {
                    regular = regular.max(torque);
                }
                worst_gains = worst_gains.max(gains);
                compared += n;
                steps += 3;
            }
        }
    }
    assert!(
        worst_gains < 1e-6,
        "PD-optimal gains differ by {worst_gains:e}"
    );
    assert!(
        compared * 10 > steps * 9,
        "only {compared} of {steps} steps ended solved"
    );
    eprintln!(
        "bridge: {compared} of {steps} steps compared; largest torque difference / (1 + |τ|): \
         {regular:e} (regular), {singular:e} (near the stretched arm); gains {worst_gains:e}"
    );
}

/// A random serial chain of `N` joints in gravity: random joint placements
/// and axes (one prismatic joint in three), masses 0.5 to 3 kg, centres of
/// mass within 0.1 m of the joint and principal moments 0.01 to 0.02 kg·m².
fn random_chain<const N: usize>(rng: &mut SplitMix64) -> SerialChain<N> {
    let vector = |rng: &mut SplitMix64, r: f64| {
        Vector3::new(rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-r, r))
    };
    let joints = std::array::from_fn(|i| {
        let axis = Unit::new_normalize(vector(rng, 1.0) + Vector3::new(0.0, 0.0, 0.1));
        ChainJoint {
            kind: if i % 3 == 2 {
                JointKind::Prismatic
            } else {
                JointKind::Revolute
            },
            origin: Isometry3::from_parts(
                vector(rng, 0.2).into(),
                UnitQuaternion::from_scaled_axis(vector(rng, 1.5)),
            ),
            axis,
        }
    });
    let links = std::array::from_fn(|_| LinkInertia {
        mass_kg: rng.uniform(0.5, 3.0),
        com_m: vector(rng, 0.1),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(
            rng.uniform(0.01, 0.02),
            rng.uniform(0.01, 0.02),
            rng.uniform(0.01, 0.02),
        )),
    });
    let tip = Isometry3::translation(0.0, 0.0, 0.1);
    SerialChain::new(joints, links, tip, Vector3::new(0.0, 0.0, -9.81)).unwrap()
}

fn random_state<const N: usize>(rng: &mut SplitMix64) -> ArmState<N> {
    ArmState {
        q: JointVector::<N>::from_fn(|_, _| rng.uniform(-3.0, 3.0)),
        qd: JointVector::<N>::from_fn(|_, _| rng.uniform(-4.0, 4.0)),
    }
}

fn random_point(rng: &mut SplitMix64, near: Vector3<f64>) -> PointSample {
    let mut v = |r: f64| Vector3::new(rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-r, r));
    PointSample {
        position: near + v(0.2),
        velocity: v(1.0),
        acceleration: v(5.0),
    }
}

fn random_pose(rng: &mut SplitMix64, near: &Isometry3<f64>) -> PoseSample {
    let point = random_point(rng, near.translation.vector);
    let mut v = |r: f64| Vector3::new(rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-r, r));
    PoseSample {
        point,
        orientation: UnitQuaternion::from_scaled_axis(v(1.0)) * near.rotation,
        angular_velocity: v(2.0),
        angular_acceleration: v(10.0),
    }
}

/// Steps `law` along a short closed loop: the law uses `model`, the arm
/// `truth` (semi-implicit Euler at 1 ms, so that the states stay those the
/// dynamics reach); every torque must be finite and within `limits`.
fn closed_loop_is_bounded<const N: usize, const M: usize, T: ArmTask<N, M>>(
    law: &mut impl ArmLaw<N, M>,
    task: &T,
    truth: &SerialChain<N>,
    model: &SerialChain<N>,
    limits: &ArmTorqueLimits<N>,
    start: ArmState<N>,
    desired: &T::Desired,
) -> Result<(), TestCaseError> {
    let mut state = start;
    for _ in 0..20 {
        let out = control_step(law, model, task, &state, desired);
        let tau = out.torque.nm();
        prop_assert!(limits.contains(&tau), "torque {tau} outside {limits:?}");
        prop_assert!(out.kv.iter().chain(out.kp.iter()).all(|k| k.is_finite()));
        let Some(qdd) = truth.forward_dynamics(&state.q, &state.qd, &tau) else {
            break;
        };
        state.qd += qdd * 1e-3;
        state.q += state.qd * 1e-3;
        if !state
            .q
            .iter()
            .chain(state.qd.iter())
            .all(|v| v.is_finite() && v.abs() < 1e3)
        {
            break;
        }
    }
    Ok(())
}

/// The three laws for one task of a 7-joint arm, with or without posture.
macro_rules! check_all_laws {
    ($m:literal, $g:literal, $r:literal, $task:expr, $desired:expr,
     $truth:expr, $model:expr, $limits:expr, $start:expr, $gains:expr, $posture:expr) => {{
        let (kv, kp) = $gains;
        let mut rmac = ArmRmac::<7, $m>::new(ArmRmacSettings::uniform(kv, kp), $limits, $posture);
        closed_loop_is_bounded(
            &mut rmac, &$task, $truth, $model, &$limits, $start, $desired,
        )?;
        let mut po = ArmPointwiseOptimal::<7, $m, 14>::new(
            ArmPointwiseOptimalSettings::uniform(kv, kp),
            $limits,
            $posture,
        );
        closed_loop_is_bounded(&mut po, &$task, $truth, $model, &$limits, $start, $desired)?;
        let mut pd =
            ArmPdOptimal::<7, $m, $g, $r>::new(ArmPdOptimalSettings::default(), $limits, $posture);
        closed_loop_is_bounded(&mut pd, &$task, $truth, $model, &$limits, $start, $desired)?;
        // With the feasible-horizon target and both rate rows.
        let rows = ArmPdOptimalSettings {
            target: crate::law::PdTarget::FeasibleHorizon,
            joint_velocity_limit_rad_s: Some([2.0; 7]),
            torque_rate_limit_nm_s: Some([5000.0; 7]),
            ..ArmPdOptimalSettings::default()
        };
        let mut pd = ArmPdOptimal::<7, $m, $g, $r>::new(rows, $limits, $posture);
        closed_loop_is_bounded(&mut pd, &$task, $truth, $model, &$limits, $start, $desired)?;
    }};
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Random 7-joint arms, states, gains, bounds and model errors (the
    /// controller's masses scaled 0.3 to 1.5): every law on every task,
    /// with and without the posture term, commands only bounded, finite
    /// torques.
    #[test]
    fn every_arm_law_keeps_every_torque_in_its_bound(
        seed in any::<u64>(),
        kv in 0.0..200.0f64,
        kp in 0.0..5000.0f64,
        mass_error in 0.3..1.5f64,
        stiffness in 0.0..100.0f64,
    ) {
        let mut rng = SplitMix64::new(seed);
        let truth = random_chain::<7>(&mut rng);
        let model = truth.with_masses_scaled(mass_error);
        let limits = ArmTorqueLimits::new(std::array::from_fn(|_| rng.uniform(0.0, 50.0))).unwrap();
        let start = random_state::<7>(&mut rng);
        let posture = NullSpacePosture {
            posture: random_state::<7>(&mut rng).q,
            stiffness_1_s2: stiffness,
            damping_1_s: 2.0 * stiffness.sqrt(),
        };
        let joint_goal = JointSample {
            position: random_state::<7>(&mut rng).q,
            velocity: random_state::<7>(&mut rng).qd,
            acceleration: random_state::<7>(&mut rng).qd * 5.0,
        };
        let pose = truth.tip_pose(&start.q);
        let point = random_point(&mut rng, pose.translation.vector);
        let pose_goal = random_pose(&mut rng, &pose);
        for with_posture in [None, Some(posture)] {
            check_all_laws!(7, 14, 42, JointSpaceTask, &joint_goal, &truth, &model, limits,
                start, (kv, kp), with_posture);
            check_all_laws!(3, 6, 34, TipPositionTask, &point, &truth, &model, limits,
                start, (kv, kp), with_posture);
            check_all_laws!(6, 12, 40, TipPoseTask, &pose_goal, &truth, &model, limits,
                start, (kv, kp), with_posture);
        }
    }

    /// A state with a NaN or an infinity gets zero torque, reported as such.
    #[test]
    fn a_non_finite_state_gets_zero_torque(seed in any::<u64>(), joint in 0..7usize, inf in any::<bool>()) {
        let mut rng = SplitMix64::new(seed);
        let chain = random_chain::<7>(&mut rng);
        let limits = ArmTorqueLimits::new([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]).unwrap();
        let mut state = random_state::<7>(&mut rng);
        state.q[joint] = if inf { f64::INFINITY } else { f64::NAN };
        let point = random_point(&mut rng, Vector3::new(0.4, 0.0, 0.4));
        let outputs = [
            control_step(&mut ArmRmac::<7, 3>::new(ArmRmacSettings::uniform(10.0, 100.0), limits, None),
                &chain, &TipPositionTask, &state, &point),
            control_step(&mut ArmPointwiseOptimal::<7, 3, 14>::new(
                ArmPointwiseOptimalSettings::uniform(10.0, 100.0), limits, None),
                &chain, &TipPositionTask, &state, &point),
            control_step(&mut ArmPdOptimal::<7, 3, 6, 34>::new(
                ArmPdOptimalSettings::default(), limits, None),
                &chain, &TipPositionTask, &state, &point),
        ];
        for out in outputs {
            prop_assert_eq!(out.torque, BoundedArmTorque::zero());
            prop_assert_eq!(out.diagnostics.fallback, Fallback::ZeroTorque);
        }
    }
}

/// A random 7-joint arm at rest at a random posture, the model's gravity
/// torque there, and the desired point at its tip, at rest too.
fn at_rest_on_the_path(
    rng: &mut SplitMix64,
) -> (SerialChain<7>, ArmState<7>, JointVector<7>, PointSample) {
    let chain = random_chain::<7>(rng);
    let q = random_state::<7>(rng).q;
    let state = ArmState {
        q,
        qd: JointVector::<7>::zeros(),
    };
    let here = PointSample {
        position: chain.tip_position(&q),
        velocity: Vector3::zeros(),
        acceleration: Vector3::zeros(),
    };
    (chain, state, chain.gravity_torque(&q), here)
}

/// At rest on the desired point with no error, every law commands the
/// model's gravity torque: gravity is compensated through the bias.
#[test]
fn at_rest_on_the_path_every_law_holds_the_arm_against_gravity() {
    let mut rng = SplitMix64::new(3);
    for _ in 0..50 {
        let (chain, state, gravity, here) = at_rest_on_the_path(&mut rng);
        let limits = ArmTorqueLimits::new([1e6; 7]).unwrap();
        let torques = [
            control_step(
                &mut ArmRmac::<7, 3>::new(ArmRmacSettings::uniform(10.0, 100.0), limits, None),
                &chain,
                &TipPositionTask,
                &state,
                &here,
            ),
            control_step(
                &mut ArmPointwiseOptimal::<7, 3, 14>::new(
                    ArmPointwiseOptimalSettings::uniform(10.0, 100.0),
                    limits,
                    None,
                ),
                &chain,
                &TipPositionTask,
                &state,
                &here,
            ),
            control_step(
                &mut ArmPdOptimal::<7, 3, 6, 34>::new(
                    ArmPdOptimalSettings::default(),
                    limits,
                    None,
                ),
                &chain,
                &TipPositionTask,
                &state,
                &here,
            ),
        ];
        for (law, out) in torques.iter().enumerate() {
            let diff = (out.torque.nm() - gravity).amax();
            assert!(
                diff < 1e-6 * (1.0 + gravity.amax()),
                "law {law}: {} vs gravity {gravity} ({diff:e})",
                out.torque.nm()
            );
        }
        assert!(gravity.amax() > 0.1, "gravity loads the arm");
    }
}

/// On a redundant arm the posture term moves the joints but not the task:
/// RMAC's torque gives the same task acceleration with and without it
/// (exact inverse, no bound), and pointwise optimal then equals RMAC.
#[test]
fn the_null_space_term_moves_the_joints_but_not_the_task() {
    let mut rng = SplitMix64::new(17);
    let limits = ArmTorqueLimits::new([1e9; 7]).unwrap();
    let mut checked = 0;
    for _ in 0..200 {
        let chain = random_chain::<7>(&mut rng);
        let state = random_state::<7>(&mut rng);
        let tip = chain.tip_position(&state.q);
        let desired = random_point(&mut rng, tip);
        let task = TipPositionTask.linearise(&chain, &state, &desired);
        let posture = NullSpacePosture {
            posture: random_state::<7>(&mut rng).q,
            stiffness_1_s2: 25.0,
            damping_1_s: 10.0,
        };
        let settings = ArmRmacSettings::uniform(12.0, 36.0);
        let plain = ArmRmac::<7, 3>::new(settings, limits, None).step(&chain, &state, &task);
        let with =
            ArmRmac::<7, 3>::new(settings, limits, Some(posture)).step(&chain, &state, &task);
        if with.diagnostics.jacobian_damping > 0.0 {
            continue;
        }
        checked += 1;
        let task_acceleration = |tau: &JointVector<7>| {
            let qdd = chain.forward_dynamics(&state.q, &state.qd, tau).unwrap();
            task.jacobian * qdd + task.jdot_qdot
        };
        let (a_plain, a_with) = (
            task_acceleration(&plain.torque.nm()),
            task_acceleration(&with.torque.nm()),
        );
        let reference = task.desired_acceleration + task.edot * 12.0 + task.e * 36.0;
        assert!((a_plain - reference).amax() < 1e-7 * (1.0 + reference.amax()));
        assert!((a_with - reference).amax() < 1e-7 * (1.0 + reference.amax()));
        let moved = (with.torque.nm() - plain.torque.nm()).amax();
        assert!(moved > 1e-6, "the posture term changed nothing");
        // Unbounded, pointwise optimal's optimum is RMAC's torque.
        let mut po = ArmPointwiseOptimal::<7, 3, 14>::new(
            ArmPointwiseOptimalSettings::uniform(12.0, 36.0),
            limits,
            Some(posture),
        );
        let po_tau = po.step(&chain, &state, &task).torque.nm();
        let diff = (po_tau - with.torque.nm()).amax();
        assert!(
            diff < 1e-6 * (1.0 + with.torque.nm().amax()),
            "pointwise optimal {po_tau} vs RMAC {} ({diff:e}, relative {:e})",
            with.torque.nm(),
            diff / with.torque.nm().amax()
        );
    }
    assert!(
        checked > 150,
        "only {checked} states away from singularities"
    );
}

#[test]
fn bad_arm_settings_are_refused_naming_the_field() {
    let mut rmac = ArmRmacSettings::<3>::uniform(1.0, 1.0);
    rmac.kv[1] = -1.0;
    assert_eq!(rmac.validate().unwrap_err().field, "kv[1]");
    let mut po = ArmPointwiseOptimalSettings::<3>::uniform(1.0, 1.0);
    po.q_weights[2] = 0.0;
    assert_eq!(po.validate().unwrap_err().field, "q_weights[2]");
    po.q_weights[2] = 1.0;
    po.null_space_weight = f64::NAN;
    assert_eq!(po.validate().unwrap_err().field, "null_space_weight");
    po.null_space_weight = 1.0;
    po.qp.max_sweeps = 0;
    assert_eq!(po.validate().unwrap_err().field, "qp.max_sweeps");
    let mut pd = ArmPdOptimalSettings::<7, 6>::default();
    assert!(pd.validate().is_ok());
    pd.target = crate::law::PdTarget::FeasibleHorizon;
    assert!(pd.validate().is_ok());
    pd.max_horizon_s = 0.001;
    assert_eq!(pd.validate().unwrap_err().field, "max_horizon_s");
    pd.max_horizon_s = 0.2;
    pd.target_overdrive = 0.9;
    assert_eq!(pd.validate().unwrap_err().field, "target_overdrive");
    pd.target_overdrive = 1.25;
    pd.joint_velocity_limit_rad_s = Some([1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0]);
    assert_eq!(
        pd.validate().unwrap_err().field,
        "joint_velocity_limit_rad_s[2]"
    );
    pd.joint_velocity_limit_rad_s = None;
    pd.torque_rate_limit_nm_s = Some([f64::NAN; 7]);
    assert_eq!(
        pd.validate().unwrap_err().field,
        "torque_rate_limit_nm_s[0]"
    );
    pd.torque_rate_limit_nm_s = None;
    pd.target = crate::law::PdTarget::Literal;
    pd.horizon_s = 0.0;
    assert_eq!(pd.validate().unwrap_err().field, "horizon_s");
    let posture = NullSpacePosture::<7> {
        posture: JointVector::<7>::from_element(f64::NAN),
        stiffness_1_s2: 1.0,
        damping_1_s: 1.0,
    };
    assert_eq!(posture.validate().unwrap_err().field, "posture");
}

/// Steps the structured PD-optimal law and its dense reference along the
/// same closed loop (driven by the structured law's torques, warm starts
/// carried in both) from 40 random arms and states: the QP statuses agree
/// on all but a few borderline steps and, where both solved, the torques
/// agree to 1e-6 of the bound. With `rows`, the law runs the
/// `feasible-horizon` target with velocity and torque-rate rows that bind.
fn structured_matches_dense<const M: usize, const G: usize, const R: usize, T: ArmTask<7, M>>(
    seed: u64,
    task: &T,
    desired: impl Fn(&mut SplitMix64, &SerialChain<7>, &ArmState<7>) -> T::Desired,
    posture: bool,
    rows: bool,
) {
    let mut rng = SplitMix64::new(seed);
    let (mut steps, mut constrained, mut differing, mut solved) = (0, 0, 0, 0);
    let mut binding = 0_usize;
    for _ in 0..40 {
        let chain = random_chain::<7>(&mut rng);
        let limits =
            ArmTorqueLimits::new(std::array::from_fn(|_| rng.uniform(20.0, 200.0))).unwrap();
        let mut state = random_state::<7>(&mut rng);
        state.qd *= 0.3;
        let posture = posture.then(|| NullSpacePosture {
            posture: random_state::<7>(&mut rng).q,
            stiffness_1_s2: 25.0,
            damping_1_s: 10.0,
        });
        let goal = desired(&mut rng, &chain, &state);
        let mut settings = ArmPdOptimalSettings::<7, M>::default();
        if rows {
            settings.target = crate::law::PdTarget::FeasibleHorizon;
            settings.joint_velocity_limit_rad_s = Some(std::array::from_fn(|i| {
                state.qd[i].abs() + rng.uniform(0.05, 1.0)
            }));
            settings.torque_rate_limit_nm_s = Some(std::array::from_fn(|i| {
                limits.max_nm()[i] * rng.uniform(5.0, 60.0)
            }));
        }
        let mut fast = ArmPdOptimal::<7, M, G, R>::new(settings, limits, posture);
        let mut slow = ArmPdOptimal::<7, M, G, R>::dense_reference(settings, limits, posture);
        let mut previous: Option<JointVector<7>> = None;
        for _ in 0..25 {
            let got = control_step(&mut fast, &chain, task, &state, &goal);
            let mut solved_here = false;
            let want = control_step(&mut slow, &chain, task, &state, &goal);
            steps += 1;
            if got.diagnostics.qp_iterations > 0 {
                constrained += 1;
            }
            if got.diagnostics.qp_status != want.diagnostics.qp_status {
                differing += 1;
                // Out of step: restart both from the same (cold) state.
                ArmLaw::<7, M>::reset(&mut fast);
                ArmLaw::<7, M>::reset(&mut slow);
                previous = None;
            } else if got.diagnostics.qp_status == Some(QpStatus::Solved) {
                solved_here = true;
                // (An infeasible or capped solve returns the iterate it
                // stopped at, which depends on that sweep: not compared.)
                solved += 1;
                let diff = (got.torque.nm() - want.torque.nm()).amax();
                let bound = limits.max_nm().amax();
                assert!(
                    diff <= 1e-6 * bound,
                    "M={M}: torques differ by {diff:e} N·m"
                );
                assert!(at_bound_agrees(
                    got.diagnostics.torque_at_bound,
                    want.diagnostics.torque_at_bound,
                    &want.torque.nm(),
                    &limits
                ));
            }
            let Some(qdd) = chain.forward_dynamics(&state.q, &state.qd, &got.torque.nm()) else {
                break;
            };
            if let (true, Some(vmax), Some(rate)) = (
                solved_here,
                settings.joint_velocity_limit_rad_s,
                settings.torque_rate_limit_nm_s,
            ) {
                // A solved step keeps both limits (to the solver's tolerance).
                let next = state.qd + qdd * 1e-3;
                let mut binds = false;
                for i in 0..7 {
                    let slack = settings.qp.tolerance * (1.0 + 3.0 * vmax[i]);
                    assert!(
                        next[i].abs() <= vmax[i] + slack + 1e-9,
                        "M={M}: rate {i}: {} > {}",
                        next[i].abs(),
                        vmax[i]
                    );
                    binds |= next[i].abs() >= 0.99 * vmax[i];
                    if let Some(p) = previous {
                        let change = (got.torque.nm()[i] - p[i]).abs();
                        let step = rate[i] * 1e-3;
                        // The solver's row tolerance, tol (1 + |c|), |c| <= 3 τ_max.
                        let slack = settings.qp.tolerance * (1.0 + 3.0 * limits.max_nm()[i]);
                        assert!(
                            change <= step + slack,
                            "M={M}: torque rate {i}: {change} > {step}"
                        );
                        binds |= change >= 0.99 * step;
                    }
                }
                binding += usize::from(binds);
            }
            if previous.is_some() || got.diagnostics.qp_status == want.diagnostics.qp_status {
                previous = Some(got.torque.nm());
            }
            state.qd += qdd * 1e-3;
            state.q += state.qd * 1e-3;
        }
    }
    assert!(
        differing * 50 <= steps,
        "M={M}: {differing} of {steps} statuses differ"
    );
    assert!(
        constrained * 10 >= steps,
        "M={M}: only {constrained} of {steps} steps swept"
    );
    // Binding rate rows (with k >= 0) leave many steps infeasible.
    let share = if rows { 10 } else { 5 };
    assert!(
        solved * share >= steps,
        "M={M}: only {solved} of {steps} steps solved"
    );
    eprintln!(
        "M={M}: {solved} solved, {constrained} swept, {differing} differing, \
         {binding} at a rate limit of {steps}"
    );
    assert!(
        !rows || binding * 20 >= steps,
        "M={M}: the rate rows rarely bind"
    );
}

#[test]
fn the_structured_pd_optimal_qp_gives_the_dense_solvers_torques() {
    for posture in [false, true] {
        structured_matches_dense::<3, 6, 34, _>(
            21,
            &TipPositionTask,
            |rng, chain, s| random_point(rng, chain.tip_position(&s.q)),
            posture,
            false,
        );
        // A pose close to the tip's (a random one is mostly out of reach of
        // a random chain's torques: the solves end at their sweep cap).
        structured_matches_dense::<6, 12, 40, _>(
            22,
            &TipPoseTask,
            |rng, chain, s| {
                let here = chain.tip_pose(&s.q);
                let mut v = |r: f64| {
                    Vector3::new(rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-r, r))
                };
                PoseSample {
                    point: PointSample {
                        position: here.translation.vector + v(0.02),
                        velocity: v(0.1),
                        acceleration: v(0.5),
                    },
                    orientation: UnitQuaternion::from_scaled_axis(v(0.05)) * here.rotation,
                    angular_velocity: v(0.2),
                    angular_acceleration: v(1.0),
                }
            },
            posture,
            false,
        );
    }
    structured_matches_dense::<7, 14, 42, _>(
        23,
        &JointSpaceTask,
        |rng, _, s| JointSample {
            position: s.q + random_state::<7>(rng).q * 0.02,
            velocity: random_state::<7>(rng).qd * 0.05,
            acceleration: random_state::<7>(rng).qd * 0.2,
        },
        false,
        false,
    );
}

#[test]
fn the_structured_pd_optimal_qp_with_velocity_and_rate_rows_gives_the_dense_torques() {
    for posture in [false, true] {
        structured_matches_dense::<3, 6, 34, _>(
            24,
            &TipPositionTask,
            |rng, chain, s| random_point(rng, chain.tip_position(&s.q)),
            posture,
            true,
        );
    }
    structured_matches_dense::<7, 14, 42, _>(
        25,
        &JointSpaceTask,
        |rng, _, s| JointSample {
            position: s.q + random_state::<7>(rng).q * 0.02,
            velocity: random_state::<7>(rng).qd * 0.05,
            acceleration: random_state::<7>(rng).qd * 0.2,
        },
        false,
        true,
    );
}

/// The rate limits of the MPC tests (rad/s, m/s).
const MPC_RATE_LIMITS: [f64; 7] = [2.0, 2.0, 2.0, 2.0, 2.5, 2.5, 2.5];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// The MPC on random 7-joint arms, states, bounds and model errors, on
    /// the joint, tip-position and pose tasks with and without a posture:
    /// every torque finite and within the bound; a non-finite state gets
    /// zero torque and the fallback flag.
    #[test]
    fn the_mpc_keeps_every_torque_in_its_bound(
        seed in any::<u64>(),
        mass_error in 0.3..1.5f64,
        joint in 0..7usize,
    ) {
        let mut rng = SplitMix64::new(seed);
        let truth = random_chain::<7>(&mut rng);
        let model = truth.with_masses_scaled(mass_error);
        let limits = ArmTorqueLimits::new(std::array::from_fn(|_| rng.uniform(0.0, 50.0))).unwrap();
        let start = random_state::<7>(&mut rng);
        let posture = NullSpacePosture {
            posture: random_state::<7>(&mut rng).q,
            stiffness_1_s2: 25.0,
            damping_1_s: 10.0,
        };
        let joint_goal = JointSample {
            position: random_state::<7>(&mut rng).q,
            velocity: random_state::<7>(&mut rng).qd,
            acceleration: random_state::<7>(&mut rng).qd * 5.0,
        };
        let pose = truth.tip_pose(&start.q);
        let point = random_point(&mut rng, pose.translation.vector);
        let pose_goal = random_pose(&mut rng, &pose);
        for with_posture in [None, Some(posture)] {
            let mut law = ArmMpc::<7, 7, 14>::new(ArmMpcSettings::default(), limits, MPC_RATE_LIMITS, with_posture);
            closed_loop_is_bounded(&mut law, &JointSpaceTask, &truth, &model, &limits, start, &joint_goal)?;
            let mut law = ArmMpc::<7, 3, 14>::new(ArmMpcSettings::default(), limits, MPC_RATE_LIMITS, with_posture);
            closed_loop_is_bounded(&mut law, &TipPositionTask, &truth, &model, &limits, start, &point)?;
            let mut law = ArmMpc::<7, 6, 14>::new(ArmMpcSettings::default(), limits, MPC_RATE_LIMITS, with_posture);
            closed_loop_is_bounded(&mut law, &TipPoseTask, &truth, &model, &limits, start, &pose_goal)?;
        }
        let null_space = ArmMpcSettings { null_space_damping_s2: 0.1, ..ArmMpcSettings::default() };
        let mut law = ArmMpc::<7, 3, 14>::new(null_space, limits, MPC_RATE_LIMITS, Some(posture));
        closed_loop_is_bounded(&mut law, &TipPositionTask, &truth, &model, &limits, start, &point)?;
        let about_rest = ArmMpcSettings {
            null_damping_reference: JointDampingReference::Rest,
            ..ArmMpcSettings::default()
        };
        let mut law = ArmMpc::<7, 6, 14>::new(about_rest, limits, MPC_RATE_LIMITS, Some(posture));
        closed_loop_is_bounded(&mut law, &TipPoseTask, &truth, &model, &limits, start, &pose_goal)?;
        let iterating = ArmMpcSettings { iterations: 3, converged_decrease: 0.0, ..ArmMpcSettings::default() };
        let mut law = ArmMpc::<7, 3, 14>::new(iterating, limits, MPC_RATE_LIMITS, Some(posture));
        closed_loop_is_bounded(&mut law, &TipPositionTask, &truth, &model, &limits, start, &point)?;
        let mut bad = start;
        bad.qd[joint] = f64::NAN;
        let mut law = ArmMpc::<7, 3, 14>::new(ArmMpcSettings::default(), limits, MPC_RATE_LIMITS, None);
        let out = control_step(&mut law, &model, &TipPositionTask, &bad, &point);
        prop_assert!(limits.contains(&out.torque.nm()));
        prop_assert!(out.diagnostics.fallback != Fallback::None);
        // The next cycle starts cold, and a finite state gets a finite plan again.
        let out = control_step(&mut law, &model, &TipPositionTask, &start, &point);
        prop_assert!(limits.contains(&out.torque.nm()));
    }
}

/// On a small arm off its path, the iteration's plan predicts a lower cost
/// than the plan it started from (the cold start, then the shifted plan),
/// cycle after cycle.
#[test]
fn the_mpc_plan_improves_on_the_plan_it_starts_from() {
    let mut rng = SplitMix64::new(5);
    let mut strict = 0;
    for _ in 0..5 {
        let chain = random_chain::<3>(&mut rng);
        let limits = ArmTorqueLimits::new([30.0; 3]).unwrap();
        let mut law = ArmMpc::<3, 3, 6>::new(ArmMpcSettings::default(), limits, [10.0; 3], None);
        let mut state = ArmState {
            q: random_state::<3>(&mut rng).q,
            qd: JointVector::<3>::zeros(),
        };
        let centre = chain.tip_position(&state.q) + Vector3::new(0.02, -0.01, 0.01);
        let path = |t: f64| PointSample {
            position: centre + Vector3::new(0.05 * (3.0 * t).sin(), 0.0, 0.05 * (3.0 * t).cos()),
            velocity: Vector3::new(0.15 * (3.0 * t).cos(), 0.0, -0.15 * (3.0 * t).sin()),
            acceleration: Vector3::new(-0.45 * (3.0 * t).sin(), 0.0, -0.45 * (3.0 * t).cos()),
        };
        for k in 0..10 {
            let t = k as f64 * 1e-3;
            let preview = TaskPreview {
                task: &TipPositionTask,
                sample: |ahead: f64| path(t + ahead),
                remaining_s: f64::INFINITY,
            };
            let task = TipPositionTask.linearise(&chain, &state, &path(t));
            let out = law.step_with_preview(&chain, &state, &task, &preview);
            let (nominal, kept) = law.predicted_costs();
            assert!(
                nominal.is_finite() && kept <= nominal,
                "{kept} vs {nominal}"
            );
            if kept < nominal * (1.0 - 1e-6) {
                strict += 1;
            }
            assert_eq!(out.diagnostics.fallback, Fallback::None);
            let qdd = chain
                .forward_dynamics(&state.q, &state.qd, &out.torque.nm())
                .unwrap();
            state.qd += qdd * 1e-3;
            state.q += state.qd * 1e-3;
        }
    }
    assert!(strict >= 25, "only {strict} of 50 cycles improved the plan");
}

/// The rate guard: random 7-joint arms moving at 98 % of their rate
/// limits toward a goal that runs away faster, under a torque box too wide
/// to matter. The MPC's torque keeps every joint's rate one period ahead
/// (by the exact model, q̇ + T q̈) within (1 − rate_margin) of its limit,
/// and it is the guard that holds them: it acts in most cases, and the
/// same law without rate limits lets the rates past them.
#[test]
fn the_mpcs_rate_guard_keeps_every_rate_one_period_ahead_within_its_margin() {
    let mut rng = SplitMix64::new(11);
    let settings = ArmMpcSettings::<7>::default();
    let limits = ArmTorqueLimits::new([1e4; 7]).unwrap();
    let rate_limit = [1.0, 1.5, 0.5, 1.0, 2.0, 1.0, 0.8];
    let (mut guarded, mut crossed_unguarded) = (0, 0);
    for _ in 0..20 {
        let chain = random_chain::<7>(&mut rng);
        let mut state = random_state::<7>(&mut rng);
        state.qd = JointVector::<7>::from_fn(|i, _| {
            0.98 * rate_limit[i]
                * if rng.uniform(-1.0, 1.0) < 0.0 {
                    -1.0
                } else {
                    1.0
                }
        });
        let goal = JointSample {
            position: state.q + state.qd * 0.05,
            velocity: state.qd * 3.0,
            acceleration: JointVector::<7>::zeros(),
        };
        let next_rates = |torque: &JointVector<7>| {
            let qdd = chain.forward_dynamics(&state.q, &state.qd, torque).unwrap();
            state.qd + qdd * settings.control_period_s
        };
        let mut law = ArmMpc::<7, 7, 14>::new(settings, limits, rate_limit, None);
        let out = control_step(&mut law, &chain, &JointSpaceTask, &state, &goal);
        let next = next_rates(&out.torque.nm());
        for i in 0..7 {
            let margin = (1.0 - settings.rate_margin) * rate_limit[i];
            assert!(
                next[i].abs() <= margin * (1.0 + 1e-9) + 1e-12,
                "joint {i}: {} rad/s one period ahead, margin {margin} ({:?}, torque {})",
                next[i],
                out.diagnostics,
                out.torque.nm()
            );
        }
        if out.diagnostics.qp_active_rows > 0 {
            guarded += 1;
        }
        let mut unguarded = ArmMpc::<7, 7, 14>::new(settings, limits, [f64::INFINITY; 7], None);
        let free = next_rates(
            &control_step(&mut unguarded, &chain, &JointSpaceTask, &state, &goal)
                .torque
                .nm(),
        );
        if (0..7).any(|i| free[i].abs() > rate_limit[i]) {
            crossed_unguarded += 1;
        }
    }
    assert!(guarded >= 15, "the guard acted in {guarded} of 20 cases");
    assert!(
        crossed_unguarded >= 15,
        "without limits the law crossed one in {crossed_unguarded} of 20 cases"
    );
}

/// At rest on the desired point, the MPC holds the arm against gravity.
#[test]
fn at_rest_on_the_path_the_mpc_holds_the_arm_against_gravity() {
    let mut rng = SplitMix64::new(3);
    for _ in 0..10 {
        let (chain, state, gravity, here) = at_rest_on_the_path(&mut rng);
        let limits = ArmTorqueLimits::new([1e3; 7]).unwrap();
        let mut law = ArmMpc::<7, 3, 14>::new(ArmMpcSettings::default(), limits, [10.0; 7], None);
        for _ in 0..3 {
            let out = control_step(&mut law, &chain, &TipPositionTask, &state, &here);
            let diff = (out.torque.nm() - gravity).amax();
            assert!(
                diff < 1e-6 * (1.0 + gravity.amax()),
                "{} vs gravity {gravity} ({diff:e})",
                out.torque.nm()
            );
        }
    }
}

#[test]
fn bad_mpc_settings_are_refused_naming_the_field() {
    let ok = ArmMpcSettings::<3>::default();
    assert!(ok.validate().is_ok());
    let field = |s: ArmMpcSettings<3>| s.validate().unwrap_err().field;
    assert_eq!(
        field(ArmMpcSettings {
            q_weights: [1.0, 0.0, 1.0],
            ..ok
        }),
        "q_weights[1]"
    );
    assert_eq!(
        field(ArmMpcSettings {
            velocity_weight_s: -1.0,
            ..ok
        }),
        "velocity_weight_s"
    );
    assert_eq!(
        field(ArmMpcSettings {
            rate_margin: 1.0,
            ..ok
        }),
        "rate_margin"
    );
    assert_eq!(
        field(ArmMpcSettings {
            iterations: 0,
            ..ok
        }),
        "iterations"
    );
    assert_eq!(
        field(ArmMpcSettings {
            iterations: 11,
            ..ok
        }),
        "iterations"
    );
    assert_eq!(
        field(ArmMpcSettings {
            control_period_s: 0.0,
            ..ok
        }),
        "control_period_s"
    );
    for bad in [-1.0, f64::NAN] {
        assert_eq!(
            field(ArmMpcSettings {
                converged_decrease: bad,
                ..ok
            }),
            "converged_decrease"
        );
    }
}

/// More iterations a cycle: an unreachable `converged_decrease` stops every
/// cycle after its first, the same torques bit for bit as one iteration;
/// with none (0) each cycle runs all three and its plan ends at a predicted
/// cost no higher than one iteration's, from the same nominal.
#[test]
fn the_mpcs_iterations_stop_once_an_iteration_lowers_the_cost_by_little() {
    let mut rng = SplitMix64::new(21);
    let limits = ArmTorqueLimits::new([1e3; 7]).unwrap();
    let one = ArmMpcSettings::<7>::default();
    let every = |decrease: f64| ArmMpcSettings {
        iterations: 3,
        converged_decrease: decrease,
        ..one
    };
    let mut further = 0;
    for _ in 0..5 {
        let chain = random_chain::<7>(&mut rng);
        let start = random_state::<7>(&mut rng);
        let goal = JointSample {
            position: start.q + JointVector::<7>::repeat(0.05),
            velocity: JointVector::<7>::repeat(0.5),
            acceleration: JointVector::<7>::zeros(),
        };
        let mut single = ArmMpc::<7, 7, 14>::new(one, limits, [10.0; 7], None);
        let mut stopped = ArmMpc::<7, 7, 14>::new(every(f64::INFINITY), limits, [10.0; 7], None);
        let mut full = ArmMpc::<7, 7, 14>::new(every(0.0), limits, [10.0; 7], None);
        for cycle in 0..3 {
            let state = ArmState {
                q: start.q + start.qd * (cycle as f64 * 1e-3),
                qd: start.qd,
            };
            let a = control_step(&mut single, &chain, &JointSpaceTask, &state, &goal);
            let b = control_step(&mut stopped, &chain, &JointSpaceTask, &state, &goal);
            assert_eq!(a.torque.nm(), b.torque.nm(), "cycle {cycle}");
            assert_eq!(single.plan_nm(), stopped.plan_nm(), "cycle {cycle}");
            if cycle == 0 {
                control_step(&mut full, &chain, &JointSpaceTask, &state, &goal);
                let (nominal_1, end_1) = single.predicted_costs();
                let (nominal_3, end_3) = full.predicted_costs();
                assert_eq!(nominal_1, nominal_3);
                assert!(end_3 <= end_1, "three iterations {end_3} > one {end_1}");
                if end_3 < end_1 {
                    further += 1;
                }
            }
        }
    }
    assert!(
        further >= 3,
        "more iterations lowered the cost in {further} of 5"
    );
}

/// `linearise_without_jdot` (what the MPC's plan cost evaluates) is
/// `linearise` bit for bit with J̇q̇ zero, for every tip task on the chain
/// (its own pass without J̇q̇) and on the SCARA's closed form (the default).
#[test]
fn the_linearisation_without_jdot_is_the_full_one_with_jdot_zero() {
    fn agrees<const N: usize, const M: usize>(
        full: TaskLinearisation<N, M>,
        cheap: TaskLinearisation<N, M>,
    ) {
        assert_eq!(cheap.e, full.e);
        assert_eq!(cheap.edot, full.edot);
        assert_eq!(cheap.desired_acceleration, full.desired_acceleration);
        assert_eq!(cheap.jacobian, full.jacobian);
        assert_eq!(cheap.jdot_qdot, SVector::<f64, M>::zeros());
    }
    let mut rng = SplitMix64::new(23);
    let scara = Scara::new(ScaraParams::default()).unwrap();
    for _ in 0..50 {
        let chain = random_chain::<7>(&mut rng);
        let state = random_state::<7>(&mut rng);
        let near = chain.tip_pose(&state.q);
        let point = random_point(&mut rng, near.translation.vector);
        assert_ne!(
            TipPositionTask.linearise(&chain, &state, &point).jdot_qdot,
            SVector::<f64, 3>::zeros(),
            "a moving arm has a J̇q̇ to drop"
        );
        agrees(
            TipPositionTask.linearise(&chain, &state, &point),
            TipPositionTask.linearise_without_jdot(&chain, &state, &point),
        );
        let pose = random_pose(&mut rng, &near);
        agrees(
            TipPoseTask.linearise(&chain, &state, &pose),
            TipPoseTask.linearise_without_jdot(&chain, &state, &pose),
        );
        let planar = PathSample::from(point);
        agrees(
            PlanarTipTask.linearise(&chain, &state, &planar),
            PlanarTipTask.linearise_without_jdot(&chain, &state, &planar),
        );
        let two = random_state::<2>(&mut rng);
        let at_rest = ArmState {
            q: two.q,
            qd: JointVector::<2>::zeros(),
        };
        let moving = PlanarTipTask.linearise_without_jdot(&scara, &two, &planar);
        let full = PlanarTipTask.linearise(&scara, &two, &planar);
        agrees(full, moving);
        assert_eq!(
            moving.jacobian,
            PlanarTipTask.linearise(&scara, &at_rest, &planar).jacobian
        );
    }
}
