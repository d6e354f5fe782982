//! What the SCARA's closed form saves: each of the paper's three laws (the
//! N-joint laws of `pointwise_core::arm` at N = 2, with the planar tip
//! task's linearisation, as the paper's experiment runs them) timed over
//! two models on the same states, interleaved state by state so that both
//! see the same machine load —
//!
//! * `closed form`: the SCARA's closed-form model through `ArmDynamics`
//!   (the baseline; what the paper's scenario runs);
//! * `chain`: the SCARA as a serial chain (`scara_chain`), the recursive
//!   algorithms any URDF arm runs.
//!
//! (Until the paper's laws became these laws, this bench also timed the
//! SCARA's own two-joint laws; the figures of that comparison are in the
//! book's compute results.)
//!
//! The states are those the closed-form law visits on the paper's circle in
//! closed loop with the RK4 plant (0.1 ms, 1 kHz control), `PASSES` times
//! over (default 20; `POINTWISE_BENCH_PASSES`). Prints p50, p99 and max per
//! variant in µs, and p50 / p99 as ratios to the baseline.
//!
//! `cargo bench -p pointwise-core --bench one_path`

use pointwise_core::arm::{
    ArmLaw, ArmPdOptimal, ArmPdOptimalSettings, ArmPointwiseOptimal, ArmPointwiseOptimalSettings,
    ArmRmac, ArmRmacSettings, ArmState, ArmTask, ArmTorqueLimits, PlanarTipTask,
};
use pointwise_core::model::{
    scara_chain, ArmDynamics, Elbow, Scara, ScaraParams, SerialChain, Task2,
};
use pointwise_core::path::{Circle, Path};
use pointwise_core::plant::{ArmPlant, PlantEffects, PlantOptions};
use std::hint::black_box;
use std::time::{Duration, Instant};

const CONTROL_PERIOD_S: f64 = 1e-3;
const TAU_MAX_NM: [f64; 2] = [4.0, 2.0];

/// p50, p99 and max of `times` (µs).
fn percentiles_us(times: &mut [Duration]) -> (f64, f64, f64) {
    times.sort_unstable();
    let at = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    (us(at(0.5)), us(at(0.99)), us(times[times.len() - 1]))
}

/// The states `law` over the closed form visits on `circle` in closed loop.
fn visited_states(
    law: &mut impl ArmLaw<2, 2, Scara>,
    scara: &Scara,
    circle: &Circle,
) -> Vec<ArmState<2>> {
    let q = scara
        .inverse_kinematics(&circle.sample(0.0).position, Elbow::Positive)
        .expect("the circle's start is reachable");
    let start = pointwise_core::model::JointState2 {
        q,
        qd: Task2::zeros(),
    };
    let options = PlantOptions {
        step_s: 1e-4,
        substeps: 10,
        effects: PlantEffects::default(),
    };
    let mut plant = ArmPlant::new(*scara, options.into(), start.into());
    let steps = (circle.duration_s() / CONTROL_PERIOD_S).round() as usize;
    let mut visited = Vec::with_capacity(steps);
    for k in 0..steps {
        let state = plant.measure();
        let task =
            PlanarTipTask.linearise(scara, &state, &circle.sample(k as f64 * CONTROL_PERIOD_S));
        let out = law.step(scara, &state, &task);
        plant.step(&out.torque);
        visited.push(state);
    }
    visited
}

/// Times one arm-law step (task linearisation and law) over `model`.
fn time_arm<D: ArmDynamics<2> + ?Sized>(
    law: &mut impl ArmLaw<2, 2, D>,
    model: &D,
    state: &ArmState<2>,
    goal: &pointwise_core::path::PathSample,
) -> Duration {
    let began = Instant::now();
    let task = PlanarTipTask.linearise(model, state, goal);
    black_box(law.step(model, state, &task));
    began.elapsed()
}

/// Times `closed` (the law over `Scara`) and `chain_law` (the same law over
/// the chain) on every state, interleaved, and prints one row per model.
fn compare(
    name: &str,
    closed: &mut impl ArmLaw<2, 2, Scara>,
    chain_law: &mut impl ArmLaw<2, 2, SerialChain<2>>,
    scara: &Scara,
    chain: &SerialChain<2>,
    circle: &Circle,
    passes: usize,
) {
    let visited = visited_states(closed, scara, circle);
    let mut times: [Vec<Duration>; 2] =
        std::array::from_fn(|_| Vec::with_capacity(visited.len() * passes));
    for _ in 0..passes {
        ArmLaw::<2, 2, Scara>::reset(closed);
        ArmLaw::<2, 2, SerialChain<2>>::reset(chain_law);
        for (k, state) in visited.iter().enumerate() {
            let goal = circle.sample(k as f64 * CONTROL_PERIOD_S);
            times[0].push(time_arm(closed, scara, state, &goal));
            times[1].push(time_arm(chain_law, chain, state, &goal));
        }
    }
    let [base, on_chain] = times.each_mut().map(|t| percentiles_us(t));
    for (variant, (p50, p99, max)) in [("closed form", base), ("chain", on_chain)] {
        println!(
            "| {name} | {variant} | {p50:.3} | {p99:.3} | {max:.1} | {:.2} / {:.2} | {} |",
            p50 / base.0,
            p99 / base.1,
            visited.len() * passes
        );
    }
}

fn main() {
    let passes: usize = std::env::var("POINTWISE_BENCH_PASSES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let params = ScaraParams::default();
    let scara = Scara::new(params).unwrap();
    let chain = scara_chain(&params).unwrap();
    // The paper's circle: 3 cm radius about (0.45, 0.13) m at 0.1902 m/s, two laps.
    let circle = Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap();
    let arm_limits = ArmTorqueLimits::new(TAU_MAX_NM).unwrap();
    let (kv, kp) = (54.0, 300.0);
    println!("| law | model | p50 µs | p99 µs | max µs | p50 / p99 vs closed form | steps timed |");
    println!("|---|---|---:|---:|---:|---:|---:|");
    let rmac = || ArmRmac::new(ArmRmacSettings::uniform(kv, kp), arm_limits, None);
    compare(
        "rmac",
        &mut rmac(),
        &mut rmac(),
        &scara,
        &chain,
        &circle,
        passes,
    );
    let pointwise = || {
        ArmPointwiseOptimal::<2, 2, 4>::new(
            ArmPointwiseOptimalSettings::uniform(kv, kp),
            arm_limits,
            None,
        )
    };
    compare(
        "pointwise-optimal",
        &mut pointwise(),
        &mut pointwise(),
        &scara,
        &chain,
        &circle,
        passes,
    );
    let pd = || ArmPdOptimal::<2, 2, 4, 12>::new(ArmPdOptimalSettings::default(), arm_limits, None);
    compare(
        "pd-optimal",
        &mut pd(),
        &mut pd(),
        &scara,
        &chain,
        &circle,
        passes,
    );
}
