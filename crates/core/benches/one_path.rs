//! What the one path costs the paper's SCARA: each of its three laws timed
//! three ways on the same states, interleaved state by state so that all
//! three see the same machine load —
//!
//! * `closed-form law`: today's two-joint law of `pointwise_core::law` with
//!   the SCARA's closed-form model (the baseline);
//! * `one path, closed form`: the N-joint law of `pointwise_core::arm` at
//!   N = 2 over the same closed form through `ArmDynamics`, with the planar
//!   tip task's linearisation (as the arm controller runs it);
//! * `one path, chain`: the same N-joint law over the SCARA as a serial
//!   chain (`scara_chain`), the recursive algorithms.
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
use pointwise_core::law::{
    ControlLaw, PdOptimal, PdOptimalSettings, PointwiseOptimal, PointwiseOptimalSettings, Rmac,
    RmacSettings, SingularityDamping, TorqueLimits,
};
use pointwise_core::model::{
    scara_chain, ArmDynamics, Elbow, JointState2, Scara, ScaraParams, SerialChain, Task2,
};
use pointwise_core::path::{Circle, Path};
use pointwise_core::plant::{Plant, PlantEffects, PlantOptions};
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

/// The states the closed-form `law` visits on `circle` in closed loop.
fn visited_states(law: &mut dyn ControlLaw, scara: &Scara, circle: &Circle) -> Vec<JointState2> {
    let limits = TorqueLimits::new(TAU_MAX_NM).unwrap();
    let q = scara
        .inverse_kinematics(&circle.sample(0.0).position, Elbow::Positive)
        .expect("the circle's start is reachable");
    let start = JointState2 {
        q,
        qd: Task2::zeros(),
    };
    let options = PlantOptions {
        step_s: 1e-4,
        substeps: 10,
        effects: PlantEffects::default(),
    };
    let mut plant = Plant::new(*scara, options, start);
    let steps = (circle.duration_s() / CONTROL_PERIOD_S).round() as usize;
    let mut visited = Vec::with_capacity(steps);
    for k in 0..steps {
        let state = plant.measure();
        let out = law.step(scara, &state, &circle.sample(k as f64 * CONTROL_PERIOD_S));
        plant.step(&limits.bound(&out.tau).0);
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

/// Times `baseline` (closed-form law), `closed` (arm law over `Scara`) and
/// `chain_law` (arm law over the chain) on every state, interleaved, and
/// prints one row per variant.
#[allow(clippy::too_many_arguments)]
fn compare(
    name: &str,
    baseline: &mut dyn ControlLaw,
    closed: &mut impl ArmLaw<2, 2, Scara>,
    chain_law: &mut impl ArmLaw<2, 2, SerialChain<2>>,
    scara: &Scara,
    chain: &SerialChain<2>,
    circle: &Circle,
    passes: usize,
) {
    let visited = visited_states(baseline, scara, circle);
    let mut times: [Vec<Duration>; 3] =
        std::array::from_fn(|_| Vec::with_capacity(visited.len() * passes));
    for _ in 0..passes {
        baseline.reset();
        ArmLaw::<2, 2, Scara>::reset(closed);
        ArmLaw::<2, 2, SerialChain<2>>::reset(chain_law);
        for (k, s) in visited.iter().enumerate() {
            let goal = circle.sample(k as f64 * CONTROL_PERIOD_S);
            let began = Instant::now();
            black_box(baseline.step(scara, s, &goal));
            times[0].push(began.elapsed());
            let arm_state = ArmState { q: s.q, qd: s.qd };
            times[1].push(time_arm(closed, scara, &arm_state, &goal));
            times[2].push(time_arm(chain_law, chain, &arm_state, &goal));
        }
    }
    let [base, one_closed, one_chain] = times.each_mut().map(|t| percentiles_us(t));
    for (variant, (p50, p99, max)) in [
        ("closed-form law", base),
        ("one path, closed form", one_closed),
        ("one path, chain", one_chain),
    ] {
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
    let limits = TorqueLimits::new(TAU_MAX_NM).unwrap();
    let arm_limits = ArmTorqueLimits::new(TAU_MAX_NM).unwrap();
    let (kv, kp) = (54.0, 300.0);
    println!("| law | model path | p50 µs | p99 µs | max µs | p50 / p99 vs closed-form law | steps timed |");
    println!("|---|---|---:|---:|---:|---:|---:|");
    let rmac = || ArmRmac::new(ArmRmacSettings::uniform(kv, kp), arm_limits, None);
    compare(
        "rmac",
        &mut Rmac::new(
            RmacSettings {
                kv: [kv; 2],
                kp: [kp; 2],
                damping: SingularityDamping::default(),
            },
            limits,
        ),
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
        &mut PointwiseOptimal::new(
            PointwiseOptimalSettings {
                kv: [kv; 2],
                kp: [kp; 2],
                ..PointwiseOptimalSettings::default()
            },
            limits,
        ),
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
        &mut PdOptimal::new(PdOptimalSettings::default(), limits),
        &mut pd(),
        &mut pd(),
        &scara,
        &chain,
        &circle,
        passes,
    );
}
