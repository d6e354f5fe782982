//! What one control step of each N-joint law costs, at N = 2 (the paper's
//! SCARA as a chain, tracking the paper's circle) and N = 7 (the Franka
//! Panda from its URDF tracking a 10 cm circle at 0.5 m/s in 3-D, with the
//! tip-position task, the tip-pose task and a joint-space trajectory), next
//! to the paper's laws as the paper's scenario runs them (the same laws on
//! the SCARA's closed-form model, [`Scara`] as their model) measured in
//! the same run as the baseline. Each law first runs the closed loop once (RK4 plant at
//! 0.1 ms, controller at 1 kHz); then its step (task linearisation plus
//! law, as the controller would run it) is timed on every state that run
//! visited, `PASSES` times over (default 5; `POINTWISE_BENCH_PASSES`).
//! Prints p50, p99 and max in µs per law. The PD-optimal law is timed
//! twice on each state, interleaved: with its structured QP solver (the
//! law's default) and with the dense Hildreth solver it used before
//! ([`ArmPdOptimal::dense_reference`], row "dense QP"), whose p50 and p99
//! are the baseline of the ratio column on those rows (at N = 2 the
//! baseline is the law on the closed form).
//!
//! `cargo bench --bench n_joint_laws`

#[path = "../tests/arm_loop/mod.rs"]
mod arm_loop;

use arm_loop::*;
use pointwise_core::arm::{
    ArmLaw, ArmPdOptimal, ArmPdOptimalSettings, ArmPointwiseOptimal, ArmPointwiseOptimalSettings,
    ArmRmac, ArmRmacSettings, ArmState, ArmTask, ArmTorqueLimits, JointSpaceTask, NullSpacePosture,
    PlanarTipTask, TipPoseTask, TipPositionTask,
};
use pointwise_core::law::{LawSettings, PdOptimal, PointwiseOptimal, Rmac};
use pointwise_core::model::chain::{JointVector, SerialChain};
use pointwise_core::model::{scara_chain, Elbow, Scara, ScaraParams, Task2};
use pointwise_core::path::{Circle, JointPath, JointTrajectory, Path, PoseSample, SpacePath};
use std::time::{Duration, Instant};

fn print_row(
    n: usize,
    task: &str,
    law: &str,
    (times, sweeps): &(Vec<Duration>, Vec<u32>),
    baseline: Option<(f64, f64)>,
) {
    let (p50, p99, max) = percentiles_us(times);
    let ratio = baseline.map_or(String::new(), |(b50, b99)| {
        format!("{:.2} / {:.2}", p50 / b50, p99 / b99)
    });
    let mut sorted = sweeps.clone();
    sorted.sort_unstable();
    let at = |p: f64| sorted[((sorted.len() - 1) as f64 * p).round() as usize];
    println!(
        "| {n} | {task} | {law} | {p50:.2} | {p99:.2} | {max:.1} | {ratio} | {} / {} / {} | {} |",
        at(0.5),
        at(0.99),
        sorted[sorted.len() - 1],
        times.len()
    );
}

/// Runs `law` once in closed loop, then times it on the visited states.
#[allow(clippy::too_many_arguments)]
fn closed_loop_then_time<const N: usize, const M: usize, T: ArmTask<N, M>>(
    law: &mut impl ArmLaw<N, M>,
    task: &T,
    chain: &SerialChain<N>,
    limits: &ArmTorqueLimits<N>,
    start: ArmState<N>,
    duration_s: f64,
    desired: impl Fn(f64) -> T::Desired + Copy,
    error: impl Fn(&ArmState<N>, f64) -> f64,
    passes: usize,
) -> ((Vec<Duration>, Vec<u32>), Vec<ArmState<N>>) {
    let figures = run(
        law, task, chain, chain, limits, start, duration_s, 0.0, desired, error,
    );
    let times = replay_times(law, task, chain, &figures.visited, desired, passes);
    (times, figures.visited)
}

/// p50 and p99 of `times` (µs).
fn p50_p99(times: &[Duration]) -> (f64, f64) {
    let (p50, p99, _) = percentiles_us(times);
    (p50, p99)
}

/// Times `fast` and `slow` on every visited state, interleaved state by
/// state (so that both see the same machine load), `passes` times over.
#[allow(clippy::type_complexity)]
fn replay_pair<const N: usize, const M: usize, T: ArmTask<N, M>>(
    fast: &mut impl ArmLaw<N, M>,
    slow: &mut impl ArmLaw<N, M>,
    task: &T,
    model: &SerialChain<N>,
    visited: &[ArmState<N>],
    desired: impl Fn(f64) -> T::Desired,
    passes: usize,
) -> ((Vec<Duration>, Vec<u32>), (Vec<Duration>, Vec<u32>)) {
    let mut out = (
        (Vec::with_capacity(visited.len() * passes), Vec::new()),
        (Vec::with_capacity(visited.len() * passes), Vec::new()),
    );
    for _ in 0..passes {
        fast.reset();
        slow.reset();
        for (k, state) in visited.iter().enumerate() {
            let goal = desired(k as f64 * CONTROL_PERIOD_S);
            for (law, (times, sweeps)) in [
                (&mut *fast as &mut dyn ArmLaw<N, M>, &mut out.0),
                (&mut *slow as &mut dyn ArmLaw<N, M>, &mut out.1),
            ] {
                let began = Instant::now();
                let linearised = task.linearise(model, state, &goal);
                let step = law.step(model, state, &linearised);
                times.push(began.elapsed());
                sweeps.push(step.diagnostics.qp_iterations);
                std::hint::black_box(step);
            }
        }
    }
    out
}

fn main() {
    let passes: usize = std::env::var("POINTWISE_BENCH_PASSES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    println!(
        "| N | task | law | p50 µs | p99 µs | max µs | p50 / p99 vs baseline | QP sweeps p50 / p99 / max | steps timed |"
    );
    println!("|---|---|---|---:|---:|---:|---:|---:|---:|");

    // N = 2: the paper's scenario, with the laws on the closed form as the
    // baseline.
    let params = ScaraParams::default();
    let scara = Scara::new(params).unwrap();
    let chain2 = scara_chain(&params).unwrap();
    let circle = Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap();
    let q0 = scara
        .inverse_kinematics(&circle.sample(0.0).position, Elbow::Positive)
        .unwrap();
    let start2 = ArmState {
        q: q0,
        qd: JointVector::<2>::zeros(),
    };
    let limits2 = ArmTorqueLimits::new([4.0, 2.0]).unwrap();
    let planar_error = |s: &ArmState<2>, t: f64| {
        (chain2.tip_position(&s.q).xy() - circle.sample(t).position).norm()
    };
    let desired2 = |t: f64| circle.sample(t);
    let (kv, kp) = (54.0, 300.0);
    // The paper scenario's law choice with these reference gains.
    let paper = LawSettings {
        kv: [kv; 2],
        kp: [kp; 2],
        ..LawSettings::default()
    }
    .choice(CONTROL_PERIOD_S);
    let time_scara = |law: &mut dyn ArmLaw<2, 2, Scara>, visited: &[ArmState<2>]| {
        let mut times = Vec::with_capacity(visited.len() * passes);
        let mut sweeps = Vec::with_capacity(visited.len() * passes);
        for _ in 0..passes {
            law.reset();
            for (k, s) in visited.iter().enumerate() {
                let goal = circle.sample(k as f64 * CONTROL_PERIOD_S);
                let began = Instant::now();
                let task = PlanarTipTask.linearise(&scara, s, &goal);
                let out = law.step(&scara, s, &task);
                times.push(began.elapsed());
                sweeps.push(out.diagnostics.qp_iterations);
                std::hint::black_box(out);
            }
        }
        (times, sweeps)
    };
    let duration2 = circle.duration_s();

    let (times, visited) = closed_loop_then_time(
        &mut ArmRmac::new(ArmRmacSettings::uniform(kv, kp), limits2, None),
        &PlanarTipTask,
        &chain2,
        &limits2,
        start2,
        duration2,
        desired2,
        planar_error,
        passes,
    );
    let base = time_scara(
        &mut Rmac::new(paper.rmac().unwrap(), limits2, None),
        &visited,
    );
    print_row(2, "SCARA closed form", "rmac", &base, None);
    print_row(2, "planar tip", "rmac", &times, Some(p50_p99(&base.0)));

    let (times, visited) = closed_loop_then_time(
        &mut ArmPointwiseOptimal::<2, 2, 4>::new(
            ArmPointwiseOptimalSettings::uniform(kv, kp),
            limits2,
            None,
        ),
        &PlanarTipTask,
        &chain2,
        &limits2,
        start2,
        duration2,
        desired2,
        planar_error,
        passes,
    );
    let base = time_scara(
        &mut PointwiseOptimal::new(paper.pointwise_optimal().unwrap(), limits2, None),
        &visited,
    );
    print_row(2, "SCARA closed form", "pointwise-optimal", &base, None);
    print_row(
        2,
        "planar tip",
        "pointwise-optimal",
        &times,
        Some(p50_p99(&base.0)),
    );

    let (times, visited) = closed_loop_then_time(
        &mut ArmPdOptimal::<2, 2, 4, 12>::new(ArmPdOptimalSettings::default(), limits2, None),
        &PlanarTipTask,
        &chain2,
        &limits2,
        start2,
        duration2,
        desired2,
        planar_error,
        passes,
    );
    let base = time_scara(
        &mut PdOptimal::new(paper.pd_optimal().unwrap(), limits2, None),
        &visited,
    );
    print_row(2, "SCARA closed form", "pd-optimal", &base, None);
    print_row(
        2,
        "planar tip",
        "pd-optimal",
        &times,
        Some(p50_p99(&base.0)),
    );
    let (fast, dense) = replay_pair(
        &mut ArmPdOptimal::<2, 2, 4, 12>::new(ArmPdOptimalSettings::default(), limits2, None),
        &mut ArmPdOptimal::<2, 2, 4, 12>::dense_reference(
            ArmPdOptimalSettings::default(),
            limits2,
            None,
        ),
        &PlanarTipTask,
        &chain2,
        &visited,
        desired2,
        passes,
    );
    print_row(
        2,
        "planar tip",
        "pd-optimal, dense QP (before)",
        &dense,
        None,
    );
    print_row(
        2,
        "planar tip",
        "pd-optimal (interleaved)",
        &fast,
        Some(p50_p99(&dense.0)),
    );

    // N = 7: the Panda.
    let panda = panda();
    let limits7 = ArmTorqueLimits::new(PANDA_LIMITS_NM).unwrap();
    let ready = JointVector::<7>::from(PANDA_READY_RAD);
    let start7 = ArmState {
        q: ready,
        qd: JointVector::<7>::zeros(),
    };
    let posture = Some(NullSpacePosture {
        posture: ready,
        stiffness_1_s2: 25.0,
        damping_1_s: 10.0,
    });
    let circle3 = panda_circle(&panda, 2.0);
    let duration7 = circle3.duration_s();
    let (kv, kp) = (40.0, 400.0);
    let position = |t: f64| circle3.sample(t);
    let position_error = tip_error(&panda, &circle3);
    macro_rules! time7 {
        ($task:expr, $name:literal, $desired:expr, $error:expr, $po:ty, $pd:ty) => {{
            let (times, _) = closed_loop_then_time(
                &mut ArmRmac::new(ArmRmacSettings::uniform(kv, kp), limits7, posture),
                &$task,
                &panda,
                &limits7,
                start7,
                duration7,
                $desired,
                &$error,
                passes,
            );
            print_row(7, $name, "rmac", &times, None);
            let (times, _) = closed_loop_then_time(
                &mut <$po>::new(
                    ArmPointwiseOptimalSettings::uniform(kv, kp),
                    limits7,
                    posture,
                ),
                &$task,
                &panda,
                &limits7,
                start7,
                duration7,
                $desired,
                &$error,
                passes,
            );
            print_row(7, $name, "pointwise-optimal", &times, None);
            let mut law = <$pd>::new(ArmPdOptimalSettings::default(), limits7, posture);
            let figures = run(
                &mut law, &$task, &panda, &panda, &limits7, start7, duration7, 0.0, $desired,
                &$error,
            );
            let (fast, dense) = replay_pair(
                &mut law,
                &mut <$pd>::dense_reference(ArmPdOptimalSettings::default(), limits7, posture),
                &$task,
                &panda,
                &figures.visited,
                $desired,
                passes,
            );
            print_row(7, $name, "pd-optimal, dense QP (before)", &dense, None);
            print_row(7, $name, "pd-optimal", &fast, Some(p50_p99(&dense.0)));
        }};
    }
    time7!(
        TipPositionTask,
        "tip position (3)",
        position,
        position_error,
        ArmPointwiseOptimal<7, 3, 14>,
        ArmPdOptimal<7, 3, 6, 34>
    );
    let orientation = panda.tip_pose(&ready).rotation;
    let pose = |t: f64| PoseSample::fixed_orientation(circle3.sample(t), orientation);
    time7!(
        TipPoseTask,
        "tip pose (6)",
        pose,
        position_error,
        ArmPointwiseOptimal<7, 6, 14>,
        ArmPdOptimal<7, 6, 12, 40>
    );
    let mut bent = ready;
    bent[0] += 0.8;
    bent[3] += 0.6;
    bent[5] -= 0.5;
    let trajectory = JointTrajectory::<7, 4>::through(&[ready, bent, ready], &[1.2, 1.3]).unwrap();
    let joints = |t: f64| trajectory.sample(t);
    let joint_error = |s: &ArmState<7>, t: f64| (trajectory.sample(t).position - s.q).norm();
    time7!(
        JointSpaceTask,
        "joint trajectory (7)",
        joints,
        joint_error,
        ArmPointwiseOptimal<7, 7, 14>,
        ArmPdOptimal<7, 7, 14, 42>
    );
}
