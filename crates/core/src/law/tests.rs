use super::*;
use crate::arm::{
    ArmDiagnostics, ArmLaw, ArmLawOutput, ArmPdOptimalSettings, ArmState, ArmTask, PlanarTipTask,
    TaskPreview,
};
use crate::model::{Joint2, JointState2, Mat2, Scara, ScaraParams, Task2};
use crate::path::{AnyPath, Path, PathSample};
use crate::qp::HildrethSettings;
use proptest::prelude::*;

/// One of the SCARA's laws as these tests step it: the arm law on the
/// closed form, tracking the tip's x-y, as the controller steps it.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
enum Law {
    Rmac(Rmac),
    PointwiseOptimal(PointwiseOptimal),
    PdOptimal(PdOptimal),
    Mpc(Mpc),
}

/// A law's step in the SCARA's terms: the torque (N·m), the gains (kv1,
/// kv2 in 1/s, kp1, kp2 in 1/s²) and the law's diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Out {
    tau: Joint2,
    gains: [f64; 4],
    diagnostics: ArmDiagnostics,
}

impl From<ArmLawOutput<2, 2>> for Out {
    fn from(out: ArmLawOutput<2, 2>) -> Self {
        Self {
            tau: out.torque.nm(),
            gains: [out.kv[0], out.kv[1], out.kp[0], out.kp[1]],
            diagnostics: out.diagnostics,
        }
    }
}

impl Law {
    fn arm(&mut self) -> &mut dyn ArmLaw<2, 2, Scara> {
        match self {
            Self::Rmac(l) => l,
            Self::PointwiseOptimal(l) => l,
            Self::PdOptimal(l) => l,
            Self::Mpc(l) => l,
        }
    }

    /// One step at `state` against `desired`, without the path ahead.
    fn step(&mut self, model: &Scara, state: &JointState2, desired: &PathSample) -> Out {
        let s = ArmState::from(*state);
        let task = PlanarTipTask.linearise(model, &s, desired);
        self.arm().step(model, &s, &task).into()
    }

    /// One step at `state` at time `t_s` on `path`, the path ahead in view
    /// until the run's end `until_s` (s).
    fn step_along(
        &mut self,
        model: &Scara,
        state: &JointState2,
        path: &AnyPath,
        t_s: f64,
        until_s: f64,
    ) -> Out {
        let s = ArmState::from(*state);
        let sample = |ahead_s: f64| path.sample(t_s + ahead_s);
        let task = PlanarTipTask.linearise(model, &s, &sample(0.0));
        let preview = TaskPreview {
            task: &PlanarTipTask,
            sample,
            remaining_s: until_s - t_s,
        };
        self.arm()
            .step_with_preview(model, &s, &task, &preview)
            .into()
    }

    fn reset(&mut self) {
        self.arm().reset();
    }
}

/// The arm law's settings of the SCARA's PD-optimal `settings` (the shared
/// keys at their defaults, 1 kHz), through the scenario's `[law]` table as
/// the controller takes it.
fn pd_arm(settings: PdOptimalSettings) -> ArmPdOptimalSettings<2, 2> {
    LawSettings {
        kind: LawKind::PdOptimal,
        pd_optimal: settings,
        ..LawSettings::default()
    }
    .choice(1e-3)
    .pd_optimal::<2, 2>()
    .unwrap()
}

fn limits(t: [f64; 2]) -> TorqueLimits {
    TorqueLimits::new(t).unwrap()
}

fn pd_settings() -> PdOptimalSettings {
    PdOptimalSettings {
        target: PdTarget::Horizon,
        horizon_s: 0.005,
        max_horizon_s: 0.2,
        target_overdrive: 1.25,
        horizon_release_s: 0.05,
        ridge_relative: 1e-4,
        joint_velocity_limit_rad_s: None,
        torque_rate_limit_nm_s: None,
    }
}

/// The paper's PD-optimal law on the SCARA with these settings and bound.
fn pd(settings: PdOptimalSettings, t: [f64; 2]) -> Law {
    Law::PdOptimal(PdOptimal::new(pd_arm(settings), limits(t).into(), None))
}

/// Spong's law on the SCARA with these reference gains and bound.
fn po(kv: f64, kp: f64, t: [f64; 2]) -> Law {
    let settings = LawSettings {
        kind: LawKind::PointwiseOptimal,
        kv: [kv; 2],
        kp: [kp; 2],
        pointwise_optimal: PointwiseOptimalSettings {
            ridge_relative: 1e-9,
        },
        ..LawSettings::default()
    }
    .choice(1e-3)
    .pointwise_optimal::<2>()
    .unwrap();
    Law::PointwiseOptimal(PointwiseOptimal::new(settings, limits(t).into(), None))
}

/// RMAC on the SCARA with these gains and bound.
fn rmac(kv: f64, kp: f64, t: [f64; 2]) -> Law {
    Law::Rmac(Rmac::new(
        crate::arm::ArmRmacSettings::uniform(kv, kp),
        limits(t).into(),
        None,
    ))
}

/// The model-predictive law on the SCARA as its scenario builds it.
fn mpc(t: [f64; 2]) -> Law {
    let settings = LawSettings {
        kind: LawKind::Mpc,
        ..LawSettings::default()
    }
    .choice(1e-3)
    .mpc::<2>()
    .unwrap();
    // The SCARA's laws keep no joint rate limit.
    Law::Mpc(Mpc::new(
        settings,
        limits(t).into(),
        [f64::INFINITY; 2],
        None,
    ))
}

/// The plan of an MPC law (N·m per interval).
fn plan_of(law: &Law) -> [Joint2; crate::arm::MPC_INTERVALS] {
    let Law::Mpc(law) = law else {
        panic!("not mpc: {law:?}");
    };
    law.plan_nm()
}

/// The problem PD-optimal's next step solves at `state` for `desired`.
fn pd_problem(
    law: &Law,
    model: &Scara,
    state: &JointState2,
    desired: &PathSample,
) -> crate::arm::ArmPdProblem<2, 4, 12> {
    let Law::PdOptimal(law) = law else {
        panic!("not PD-optimal: {law:?}");
    };
    let state = crate::arm::ArmState {
        q: state.q,
        qd: state.qd,
    };
    use crate::arm::ArmTask;
    let task = crate::arm::PlanarTipTask.linearise(model, &state, desired);
    law.problem_at(model, &state, &task)
}

fn all_laws(t: [f64; 2], kv: f64, kp: f64) -> [Law; 7] {
    let mut literal = pd_settings();
    literal.target = PdTarget::Literal;
    let mut feasible = pd_settings();
    feasible.target = PdTarget::FeasibleHorizon;
    let mut constrained = pd_settings();
    constrained.joint_velocity_limit_rad_s = Some([3.0, 3.0]);
    constrained.torque_rate_limit_nm_s = Some([500.0, 500.0]);
    [
        rmac(kv, kp, t),
        po(kv, kp, t),
        pd(pd_settings(), t),
        pd(constrained, t),
        pd(literal, t),
        pd(feasible, t),
        mpc(t),
    ]
}

fn paper_desired() -> PathSample {
    PathSample {
        position: Task2::new(0.48, 0.13),
        velocity: Task2::new(0.0, 0.1902),
        acceleration: Task2::new(-1.2058, 0.0),
    }
}

/// q2 values that include the stretched (0) and folded (±pi) singularities.
fn elbow_angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        -3.2..3.2f64,
        -1e-6..1e-6f64,
        (std::f64::consts::PI - 1e-6)..(std::f64::consts::PI + 1e-6),
        Just(0.0),
        Just(std::f64::consts::PI),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// The safety property: every law's torque is finite and within its bound,
    /// for any state, gains, model error, bound and desired motion, including
    /// at the singular configurations.
    #[test]
    fn every_law_is_bounded_and_finite(
        q1 in -7.0..7.0f64, q2 in elbow_angle(),
        w1 in -50.0..50.0f64, w2 in -50.0..50.0f64,
        xd in -1.0..1.0f64, yd in -1.0..1.0f64,
        vx in -5.0..5.0f64, vy in -5.0..5.0f64,
        ax in -100.0..100.0f64, ay in -100.0..100.0f64,
        kv in 0.0..500.0f64, kp in 0.0..50_000.0f64,
        scale in 0.1..3.0f64,
        t1 in 0.0..10.0f64, t2 in 0.0..10.0f64,
        steps in 1usize..4,
    ) {
        let model = Scara::new(ScaraParams::PAPER.with_masses_scaled(scale)).unwrap();
        let state = JointState2 { q: Joint2::new(q1, q2), qd: Joint2::new(w1, w2) };
        let desired = PathSample {
            position: Task2::new(xd, yd),
            velocity: Task2::new(vx, vy),
            acceleration: Task2::new(ax, ay),
        };
        for mut law in all_laws([t1, t2], kv, kp) {
            for _ in 0..steps {
                let out = law.step(&model, &state, &desired);
                prop_assert!(out.tau.iter().all(|v| v.is_finite()), "{:?}", out);
                prop_assert!(out.tau[0].abs() <= t1 && out.tau[1].abs() <= t2, "{:?}", out);
                prop_assert!(out.gains.iter().all(|g| *g >= 0.0 || g.is_nan()));
            }
        }
    }

    /// Non-finite inputs never leak into the torque.
    #[test]
    fn non_finite_state_gives_a_bounded_finite_torque(which in 0usize..4, bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)]) {
        let model = Scara::new(ScaraParams::PAPER).unwrap();
        let mut v = [0.2, 1.5, 0.1, -0.1];
        v[which] = bad;
        let state = JointState2 { q: Joint2::new(v[0], v[1]), qd: Joint2::new(v[2], v[3]) };
        for mut law in all_laws([4.0, 2.0], 12.0, 36.0) {
            let out = law.step(&model, &state, &paper_desired());
            prop_assert!(out.tau.iter().all(|x| x.is_finite()));
            prop_assert!(out.tau[0].abs() <= 4.0 && out.tau[1].abs() <= 2.0);
        }
    }
}

fn start_state(model: &Scara) -> JointState2 {
    JointState2 {
        q: model
            .inverse_kinematics(&Task2::new(0.475, 0.128), crate::model::Elbow::Positive)
            .unwrap(),
        qd: Joint2::new(0.1, -0.2),
    }
}

#[test]
fn literal_target_switches_feedback_off() {
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let mut s = pd_settings();
    s.target = PdTarget::Literal;
    let mut law = pd(s, [100.0, 100.0]);
    let out = law.step(&model, &start_state(&model), &paper_desired());
    assert!(out.gains.iter().all(|g| g.abs() < 1e-9), "{out:?}");
}

#[test]
fn unbounded_pd_optimal_realises_the_horizon_target() {
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let state = start_state(&model);
    let desired = paper_desired();
    let mut law = pd(pd_settings(), [1e6, 1e6]);
    let out = law.step(&model, &state, &desired);
    let ts = TaskSpace::new(&model, &state, &desired, &SingularityDamping::default());
    let g = out.gains;
    let fb = Task2::new(
        g[0] * ts.edot[0] + g[2] * ts.e[0],
        g[1] * ts.edot[1] + g[3] * ts.e[1],
    );
    let h = 0.005;
    let target = ts.edot * (2.0 / h) + ts.e / (h * h);
    assert!(
        (fb - target).norm() < 1e-3 * target.norm(),
        "fb {fb:?} target {target:?}"
    );
    assert_eq!(out.diagnostics.qp_status, Some(crate::qp::QpStatus::Solved));
}

#[test]
fn unbounded_pointwise_optimal_equals_rmac() {
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let state = start_state(&model);
    let big = [1e6, 1e6];
    let mut po = po(12.0, 36.0, big);
    let mut rmac = rmac(12.0, 36.0, big);
    let a = po.step(&model, &state, &paper_desired()).tau;
    let b = rmac.step(&model, &state, &paper_desired()).tau;
    assert!((a - b).norm() < 1e-6 * b.norm(), "{a:?} vs {b:?}");
}

#[test]
fn pointwise_optimal_beats_clipping_on_its_own_objective() {
    // With a tight bound, Spong's torque is the constrained optimum: its predicted
    // acceleration is at least as close to the reference as RMAC's clipped torque.
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let state = start_state(&model);
    let desired = paper_desired();
    let tight = [0.3, 5.0];
    let mut po = po(54.0, 300.0, tight);
    let mut rmac = rmac(54.0, 300.0, tight);
    let ts = TaskSpace::new(&model, &state, &desired, &SingularityDamping::default());
    let a_ref = desired.acceleration + ts.edot * 54.0 + ts.e * 300.0;
    let predicted = |tau: &Joint2| {
        ts.jacobian * model.forward_dynamics(&state.q, &state.qd, tau) + ts.jdot_qdot
    };
    let t_po = po.step(&model, &state, &desired).tau;
    let t_rmac = rmac.step(&model, &state, &desired).tau;
    let (d_po, d_rmac) = (
        (predicted(&t_po) - a_ref).norm(),
        (predicted(&t_rmac) - a_ref).norm(),
    );
    assert!(
        d_po < d_rmac * (1.0 - 1e-3),
        "pointwise {d_po} rmac {d_rmac}"
    );
}

#[test]
fn velocity_rows_keep_the_predicted_joint_speed_inside_the_limit() {
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let mut state = start_state(&model);
    state.qd = Joint2::new(0.95, -0.95);
    let mut s = pd_settings();
    s.joint_velocity_limit_rad_s = Some([1.0, 1.0]);
    // A large error asks for a large acceleration.
    let mut desired = paper_desired();
    desired.position += Task2::new(0.02, 0.02);
    let mut law = pd(s, [50.0, 50.0]);
    let out = law.step(&model, &state, &desired);
    assert_eq!(
        out.diagnostics.qp_status,
        Some(crate::qp::QpStatus::Solved),
        "{out:?}"
    );
    let qdd = model.forward_dynamics(&state.q, &state.qd, &out.tau);
    let next = state.qd + qdd * 0.001;
    assert!(next.amax() <= 1.0 + 1e-6, "{next:?}");
}

#[test]
fn infeasible_bounds_fall_back_inside_the_bound() {
    // A zero torque bound with a feed-forward that needs torque: no k >= 0 fits.
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let mut state = start_state(&model);
    state.qd = Joint2::new(3.0, 3.0);
    let mut law = pd(pd_settings(), [0.0, 0.0]);
    let out = law.step(&model, &state, &paper_desired());
    assert_eq!(out.tau, Joint2::zeros());
    assert_ne!(out.diagnostics.fallback, Fallback::None, "{out:?}");
}

#[test]
fn problem_at_is_the_problem_that_step_solves() {
    // Velocity and rate rows included; the rate limit tightens the torque
    // rows once there is a previous torque, so several cycles are compared.
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let mut s = pd_settings();
    s.joint_velocity_limit_rad_s = Some([3.0, 3.0]);
    s.torque_rate_limit_nm_s = Some([500.0, 500.0]);
    let bound = limits([4.0, 2.0]);
    // The dense solver path, so that a Hildreth of its own takes the same
    // iterates (warm-started across cycles as the law's is).
    let mut law = Law::PdOptimal(PdOptimal::dense_reference(pd_arm(s), bound.into(), None));
    let mut solver = crate::qp::Hildreth::<4, 12>::new(HildrethSettings::default());
    let mut state = start_state(&model);
    let desired = paper_desired();
    for k in 0..5 {
        let problem = pd_problem(&law, &model, &state, &desired);
        assert_eq!(pd_problem(&law, &model, &state, &desired), problem);
        assert_eq!(problem.qp.rows, 12);
        let mut ks = nalgebra::SVector::<f64, 4>::zeros();
        let report = solver.solve(&problem.qp, &mut ks);
        ks.iter_mut().for_each(|v| *v = v.max(0.0));
        let (tau, _, _) = bound.clamp(&(problem.torque_gain * ks + problem.torque_offset));
        let out = law.step(&model, &state, &desired);
        assert_eq!(out.diagnostics.qp_status, Some(report.status));
        assert_eq!(out.diagnostics.qp_iterations, report.sweeps);
        assert_eq!(out.diagnostics.qp_active_rows, report.active_rows);
        assert_eq!(out.tau, tau, "cycle {k}");
        state.qd += Joint2::new(0.05, -0.03);
    }
}

#[test]
fn feasible_horizon_lengthens_the_horizon_only_while_the_bound_binds() {
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let mut s = pd_settings();
    s.target = PdTarget::FeasibleHorizon;
    let law = pd(s, [4.0, 2.0]);
    // On the path with a tiny error, the 5 ms target fits: the horizon mode's problem.
    let desired = paper_desired();
    let q = model
        .inverse_kinematics(
            &Task2::new(0.48, 0.13 - 1e-6),
            crate::model::Elbow::Positive,
        )
        .unwrap();
    let qd = model.jacobian(&q).try_inverse().unwrap() * desired.velocity;
    let near = JointState2 { q, qd };
    let p = pd_problem(&law, &model, &near, &desired);
    let horizon = pd_problem(&pd(pd_settings(), [4.0, 2.0]), &model, &near, &desired);
    assert_eq!(p.horizon_s, 0.005);
    assert_eq!(p, horizon);
    // At rest on the start point (a 190 mm/s velocity error) it does not: the
    // horizon grows until the target torque is within 1.25 times the bound.
    let rest = JointState2 {
        q,
        qd: Joint2::zeros(),
    };
    let p = pd_problem(&law, &model, &rest, &desired);
    assert!(p.horizon_s > 0.02 && p.horizon_s < 0.2, "{}", p.horizon_s);
    let ts = TaskSpace::new(&model, &rest, &desired, &SingularityDamping::default());
    let target_torque =
        |h: f64| ts.torque_for(&(desired.acceleration + ts.edot * (2.0 / h) + ts.e / (h * h)));
    let fits = |tau: Joint2| tau[0].abs() <= 5.0 && tau[1].abs() <= 2.5;
    assert!(fits(target_torque(p.horizon_s)));
    assert!(!fits(target_torque(p.horizon_s * 0.95)));
}

#[test]
fn feasible_horizon_is_released_at_most_at_its_rate() {
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let mut s = pd_settings();
    s.target = PdTarget::FeasibleHorizon;
    let mut law = pd(s, [4.0, 2.0]);
    let desired = paper_desired();
    let q = model
        .inverse_kinematics(&desired.position, crate::model::Elbow::Positive)
        .unwrap();
    let long = pd_problem(
        &law,
        &model,
        &JointState2 {
            q,
            qd: Joint2::zeros(),
        },
        &desired,
    )
    .horizon_s;
    law.step(
        &model,
        &JointState2 {
            q,
            qd: Joint2::zeros(),
        },
        &desired,
    );
    // Then on the path exactly: the 5 ms target fits, but the horizon only
    // shortens by 2 % per period (T / horizon_release_s = 1 ms / 50 ms).
    let on = JointState2 {
        q,
        qd: model.jacobian(&q).try_inverse().unwrap() * desired.velocity,
    };
    let next = pd_problem(&law, &model, &on, &desired).horizon_s;
    assert!((next - long * 0.98).abs() < 1e-12, "{long} -> {next}");
    law.reset();
    assert_eq!(pd_problem(&law, &model, &on, &desired).horizon_s, 0.005);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// The model-predictive law with a preview of a real path, warm-started
    /// over several cycles from random states: every torque finite and in
    /// its bound, and a plan that is carried only while it is finite.
    #[test]
    fn mpc_along_a_path_is_bounded_and_finite(
        q1 in -7.0..7.0f64, q2 in elbow_angle(),
        w1 in -50.0..50.0f64, w2 in -50.0..50.0f64,
        t0 in -0.5..3.0f64,
        scale in 0.1..3.0f64,
        t1 in 0.0..10.0f64, t2 in 0.0..10.0f64,
        steps in 1usize..5,
    ) {
        use crate::path::Circle;
        let model = Scara::new(ScaraParams::PAPER.with_masses_scaled(scale)).unwrap();
        let path = AnyPath::Circle(Circle::new(Task2::new(0.45, 0.13), 0.03, 0.25, 0.0, 2.0).unwrap());
        let mut law = mpc([t1, t2]);
        let mut state = JointState2 { q: Joint2::new(q1, q2), qd: Joint2::new(w1, w2) };
        for k in 0..steps {
            let t = t0 + k as f64 * 1e-3;
            let out = law.step_along(&model, &state, &path, t, 1.5);
            prop_assert!(out.tau.iter().all(|v| v.is_finite()), "{:?}", out);
            prop_assert!(out.tau[0].abs() <= t1 && out.tau[1].abs() <= t2, "{:?}", out);
            state.qd += Joint2::new(0.01, -0.02);
        }
    }
}

#[test]
fn mpc_follows_the_path_ahead_and_warm_starts_from_its_plan() {
    use crate::path::Circle;
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let path =
        AnyPath::Circle(Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap());
    let desired = path.sample(0.0);
    let q = model
        .inverse_kinematics(&desired.position, crate::model::Elbow::Positive)
        .unwrap();
    // On the path and moving with it, against the same arm: the tip stays
    // on the path, and after the cold start's first plans settle the torque
    // is the path's inverse dynamics.
    let on = JointState2 {
        q,
        qd: model.jacobian(&q).try_inverse().unwrap() * desired.velocity,
    };
    let mut law = mpc([4.0, 2.0]);
    let options = crate::plant::PlantOptions {
        step_s: 1e-4,
        substeps: 10,
        effects: Default::default(),
    };
    let mut plant = crate::plant::ArmPlant::new(model, options.into(), on.into());
    let mut last = (Joint2::zeros(), Joint2::zeros());
    for k in 0..60 {
        let t = k as f64 * 1e-3;
        let state: JointState2 = plant.true_state().into();
        let d = path.sample(t);
        let out = law.step_along(&model, &state, &path, t, f64::INFINITY);
        assert_eq!(
            out.diagnostics.qp_status,
            Some(crate::qp::QpStatus::Solved),
            "k = {k}"
        );
        let error = (d.position - model.forward_kinematics(&state.q)).norm();
        assert!(error < 2e-6, "k = {k}: {error} m off the path");
        let ts = TaskSpace::new(&model, &state, &d, &SingularityDamping::default());
        last = (out.tau, ts.torque_for(&d.acceleration));
        plant.step(&limits([4.0, 2.0]).bound(&out.tau).0.into());
    }
    assert!((last.0 - last.1).amax() < 5e-3, "{} vs {}", last.0, last.1);
    // At rest on the start point: the first torque pushes the tip along the
    // path's velocity, joint 1 at its bound.
    let mut cold = mpc([4.0, 2.0]);
    let rest = JointState2 {
        q,
        qd: Joint2::zeros(),
    };
    let first = cold.step_along(&model, &rest, &path, 0.0, f64::INFINITY);
    assert_eq!(first.diagnostics.torque_at_bound & 1, 1, "{first:?}");
    let push = model.jacobian(&q) * model.forward_dynamics(&q, &Joint2::zeros(), &first.tau);
    assert!(push.dot(&desired.velocity) > 0.0);
    // The plan kept for the next cycle starts with the torque commanded.
    assert_eq!(plan_of(&cold)[0], first.tau);
    // A reset forgets the plan.
    cold.reset();
    let again = cold.step_along(&model, &rest, &path, 0.0, f64::INFINITY);
    assert_eq!(again, first);
}

#[test]
fn mpc_falls_back_to_its_shifted_plan_on_a_non_finite_state() {
    use crate::path::Circle;
    let model = Scara::new(ScaraParams::PAPER).unwrap();
    let path =
        AnyPath::Circle(Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap());
    let desired = path.sample(0.0);
    let q = model
        .inverse_kinematics(&desired.position, crate::model::Elbow::Positive)
        .unwrap();
    let mut law = mpc([4.0, 2.0]);
    let good = law.step_along(
        &model,
        &JointState2 {
            q,
            qd: Joint2::zeros(),
        },
        &path,
        0.0,
        f64::INFINITY,
    );
    // The next cycle's nominal plan: the kept plan moved on by one period
    // (its first intervals are one period long).
    let shifted = plan_of(&law)[1];
    let bad = JointState2 {
        q: Joint2::new(f64::NAN, q[1]),
        qd: Joint2::zeros(),
    };
    let out = law.step_along(&model, &bad, &path, 0.0, f64::INFINITY);
    assert_eq!(out.diagnostics.fallback, Fallback::ShiftedPlan);
    assert_eq!(out.tau, shifted);
    assert!(good.tau.iter().all(|v| v.is_finite()));
}

/// The SCARA's task linearisation written out from its closed form, apart
/// from the laws' own (the laws run the planar tip task over `Scara`): the
/// reference these tests check the laws against.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TaskSpace {
    /// Tip position x (m).
    tip: Task2,
    /// Tip velocity J qd (m/s).
    tip_velocity: Task2,
    /// Position error e = x_d − x (m).
    e: Task2,
    /// Velocity error edot = xdot_d − J qd (m/s).
    edot: Task2,
    /// Jacobian J (m/rad).
    jacobian: Mat2,
    /// Damped inverse Jacobian J# (rad/m).
    jacobian_inverse: Mat2,
    /// Damping used (m/rad); 0 away from singularities.
    damping_m: f64,
    /// Jdot qd (m/s²).
    jdot_qdot: Task2,
    /// Controller-model mass matrix M^ (kg·m²).
    mass: Mat2,
    /// Controller-model Coriolis/centripetal torque c^ (N·m).
    bias: Task2,
}

impl TaskSpace {
    /// Linearises `model` at `state` against the `desired` tip motion.
    fn new(
        model: &Scara,
        state: &JointState2,
        desired: &PathSample,
        damping: &SingularityDamping,
    ) -> Self {
        let j = model.jacobian(&state.q);
        let tip = model.forward_kinematics(&state.q);
        let tip_velocity = j * state.qd;
        let (jacobian_inverse, damping_m) = damped_inverse(&j, damping);
        Self {
            tip,
            tip_velocity,
            e: desired.position - tip,
            edot: desired.velocity - tip_velocity,
            jacobian: j,
            jacobian_inverse,
            damping_m,
            jdot_qdot: model.jdot_qdot(&state.q, &state.qd),
            mass: model.mass_matrix(&state.q),
            bias: model.bias(&state.q, &state.qd),
        }
    }

    /// The torque `M^ J# (a − Jdot qd) + c^` that realises tip acceleration `a`
    /// under the controller's model (N·m).
    fn torque_for(&self, a: &Task2) -> Task2 {
        self.mass * (self.jacobian_inverse * (a - self.jdot_qdot)) + self.bias
    }
}

/// Returns (J#, lambda) for a 2x2 Jacobian.
fn damped_inverse(j: &Mat2, damping: &SingularityDamping) -> (Mat2, f64) {
    let jjt = j * j.transpose();
    let tr = jjt.trace();
    let det = jjt.determinant();
    let disc = (tr * tr - 4.0 * det).max(0.0).sqrt();
    let sigma_min = ((tr - disc) / 2.0).max(0.0).sqrt();
    let ratio = sigma_min / damping.threshold_m;
    let lambda2 = if ratio < 1.0 {
        damping.max_damping_m * damping.max_damping_m * (1.0 - ratio * ratio)
    } else {
        0.0
    };
    if lambda2 == 0.0 {
        if let Some(inv) = j.try_inverse() {
            return (inv, 0.0);
        }
    }
    let reg = jjt + Mat2::identity() * lambda2.max(f64::MIN_POSITIVE);
    let inv = reg.try_inverse().unwrap_or_else(Mat2::zeros);
    (j.transpose() * inv, lambda2.sqrt())
}
