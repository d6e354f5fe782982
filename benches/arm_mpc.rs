//! What one cycle of the N-joint model-predictive law (`ArmMpc`) costs at
//! N = 7, and where the time goes.
//!
//! 1. **Closed loop, as `pointwise sim` runs it**: `config/panda.toml` and
//!    `config/ur5.toml` with `--law mpc` (the scenario's own controller and
//!    RK4 plant, loaded from the files), `PASSES` runs each (default 3;
//!    `POINTWISE_BENCH_PASSES`); every controller step (task linearisation,
//!    path preview and the law) is timed. Prints p50, p99 and max per step
//!    (µs) and the run's max and mean tip error (mm).
//! 2. **The parts of a cycle** on the Panda: the law built directly
//!    (the scenario's model, bound, rate limits, posture and `[law.mpc]`
//!    settings) steps along the states the closed loop visited, with the
//!    path ahead, and reports through `ArmMpc::step_probed` when each phase
//!    ends: the roll-out with its tangents at the 19 nodes
//!    ("linearise"), the Riccati recursion with its box QPs ("backward"),
//!    the line search ("forward"). Prints each phase's p50, p99, max and
//!    its share of the mean cycle.
//! 3. **criterion**'s figure for the law's step along those states.
//!
//! `cargo bench --bench arm_mpc`

use criterion::Criterion;
use pointwise::config::ArmScenario;
use pointwise_core::arm::{
    ArmLaw, ArmMpc, ArmMpcSettings, ArmState, ArmTask, TaskPreview, TipPositionTask,
};
use pointwise_core::control::{ArmLawKind, ArmPath, Joints, SupportedJoints};
use pointwise_core::model::chain::SerialChain;
use pointwise_core::path::SpacePath;
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

/// p50, p99 and max of `times` (µs).
fn percentiles_us(times: &[Duration]) -> (f64, f64, f64) {
    let mut us: Vec<f64> = times.iter().map(|d| d.as_secs_f64() * 1e6).collect();
    us.sort_by(f64::total_cmp);
    let at = |p: f64| us[((us.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.99), us[us.len() - 1])
}

fn mean_us(times: &[Duration]) -> f64 {
    times.iter().map(Duration::as_secs_f64).sum::<f64>() * 1e6 / times.len() as f64
}

/// The scenario at `config/<name>.toml` with the MPC law.
fn scenario(name: &str) -> ArmScenario {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("config/{name}.toml"));
    ArmScenario::load(&file)
        .expect("the scenario loads")
        .with_law_and_mass_scale(ArmLawKind::Mpc, 1.0)
        .expect("the scenario takes the MPC")
}

/// One closed-loop run as `pointwise sim` steps it: the time of every
/// controller step, the visited states, and the max and mean tip error (m).
fn closed_loop<const N: usize>(
    scenario: &ArmScenario,
) -> (Vec<Duration>, Vec<ArmState<N>>, f64, f64)
where
    Joints<N>: SupportedJoints<N>,
{
    let mut controller = scenario.make_controller::<N>().expect("a controller");
    let mut plant = scenario.make_plant::<N>().expect("a plant");
    let steps = scenario.steps as usize;
    let mut times = Vec::with_capacity(steps + 1);
    let mut visited = Vec::with_capacity(steps + 1);
    let (mut max, mut sum) = (0.0f64, 0.0);
    for k in 0..=steps {
        let measured = plant.measure();
        visited.push(measured);
        let t = scenario.time_of_step(k as u64);
        let began = Instant::now();
        let step = controller.step(t, &measured);
        times.push(began.elapsed());
        let e = nalgebra::Vector3::from(step.error_m).norm();
        max = max.max(e);
        sum += e;
        if k < steps {
            plant.step(&step.tau);
        }
    }
    let mean = sum / (steps + 1) as f64;
    (times, visited, max, mean)
}

/// The Panda's MPC, built as the scenario's controller builds it.
fn panda_mpc(scenario: &ArmScenario) -> ArmMpc<7, 3, 14> {
    let m = &scenario.law.mpc;
    let settings = ArmMpcSettings::<3> {
        q_weights: std::array::from_fn(|i| scenario.law.q_weights[i]),
        control_period_s: m.control_period_s,
        damping: scenario.law.damping,
        ..m.weights.settings()
    };
    settings.validate().expect("valid settings");
    ArmMpc::new(
        settings,
        scenario.limits::<7>().expect("limits"),
        std::array::from_fn(|i| m.rate_limit_rad_s[i]),
        scenario.posture::<7>().expect("a posture"),
    )
}

/// Per-phase durations of one cycle: linearise, backward, forward.
type Phases = [Duration; 3];

/// Steps `law` along `visited` (from a reset), the path ahead from
/// `circle`; `each(law, k, state, task, preview)` runs the step.
fn along<P: SpacePath>(
    scenario: &ArmScenario,
    chain: &SerialChain<7>,
    circle: &P,
    visited: &[ArmState<7>],
    mut each: impl FnMut(
        usize,
        &ArmState<7>,
        &pointwise_core::arm::TaskLinearisation<7, 3>,
        &dyn pointwise_core::arm::ArmPreview<7, 3>,
    ),
) {
    let end = scenario.time_of_step(scenario.steps);
    for (k, state) in visited.iter().enumerate() {
        let t = scenario.time_of_step(k as u64);
        let linearised = TipPositionTask.linearise(chain, state, &circle.sample(t));
        let preview = TaskPreview {
            task: &TipPositionTask,
            sample: |ahead: f64| circle.sample(t + ahead),
            remaining_s: end - t,
        };
        each(k, state, &linearised, &preview);
    }
}

fn main() {
    let passes: usize = std::env::var("POINTWISE_BENCH_PASSES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);

    println!("## Closed loop as `pointwise sim --law mpc` steps it ({passes} runs each)\n");
    println!(
        "| scenario | p50 µs | p99 µs | max µs | mean µs | tip error max / mean mm | steps timed |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let panda = scenario("panda");
    let mut panda_visited = Vec::new();
    for name in ["panda", "ur5"] {
        let s = if name == "panda" {
            panda.clone()
        } else {
            scenario(name)
        };
        let mut times = Vec::new();
        let mut errors = (0.0, 0.0);
        for _ in 0..passes {
            let (t, visited, max, mean) = if name == "panda" {
                closed_loop::<7>(&s)
            } else {
                let (t, _, max, mean) = closed_loop::<6>(&s);
                (t, Vec::new(), max, mean)
            };
            times.extend(t);
            errors = (max, mean);
            if name == "panda" {
                panda_visited = visited;
            }
        }
        let (p50, p99, max) = percentiles_us(&times);
        println!(
            "| {name} | {p50:.1} | {p99:.1} | {max:.1} | {:.1} | {:.3} / {:.4} | {} |",
            mean_us(&times),
            errors.0 * 1e3,
            errors.1 * 1e3,
            times.len()
        );
    }

    // The parts of a cycle on the Panda.
    let chain = panda.controller_chain::<7>().expect("a chain");
    let ArmPath::Circle(circle) = panda.path::<7>().expect("a path") else {
        panic!("config/panda.toml tracks a circle");
    };
    let mut law = panda_mpc(&panda);
    let mut phases: Vec<Phases> = Vec::new();
    let mut totals = Vec::new();
    let mut tries: Vec<u32> = Vec::new();
    let mut qp_iterations: Vec<u32> = Vec::new();
    for _ in 0..passes {
        ArmLaw::<7, 3>::reset(&mut law);
        along(
            &panda,
            &chain,
            &circle,
            &panda_visited,
            |_, state, linearised, preview| {
                let mut split = [Duration::ZERO; 3];
                let mut trials = 0;
                let began = Instant::now();
                let mut mark = began;
                let out = law.step_probed(&chain, state, linearised, preview, &mut |phase| {
                    let now = Instant::now();
                    let i = match phase {
                        "linearise" => 0,
                        "backward" => 1,
                        _ => {
                            trials += 1;
                            2
                        }
                    };
                    split[i] += now - mark;
                    mark = now;
                });
                totals.push(began.elapsed());
                phases.push(split);
                tries.push(trials);
                qp_iterations.push(out.diagnostics.qp_iterations);
                black_box(out);
            },
        );
    }
    let mean_total = mean_us(&totals);
    println!(
        "\n## The Panda's cycle by phase (the law alone, along the visited states, {passes} passes)\n"
    );
    println!("| phase | p50 µs | p99 µs | max µs | mean µs | share of the mean |");
    println!("|---|---:|---:|---:|---:|---:|");
    for (i, name) in [
        "linearise (19 derivative nodes)",
        "backward (Riccati + box QPs)",
        "forward (line search)",
    ]
    .iter()
    .enumerate()
    {
        let times: Vec<Duration> = phases.iter().map(|p| p[i]).collect();
        let (p50, p99, max) = percentiles_us(&times);
        let mean = mean_us(&times);
        println!(
            "| {name} | {p50:.1} | {p99:.1} | {max:.1} | {mean:.1} | {:.0} % |",
            100.0 * mean / mean_total
        );
    }
    let (p50, p99, max) = percentiles_us(&totals);
    println!("| whole step | {p50:.1} | {p99:.1} | {max:.1} | {mean_total:.1} | 100 % |");
    for (what, counts) in [
        ("line-search steps tried", &mut tries),
        ("box-QP iterations (19 QPs)", &mut qp_iterations),
    ] {
        counts.sort_unstable();
        let at = |p: f64| counts[((counts.len() - 1) as f64 * p).round() as usize];
        let mean = counts.iter().map(|&c| c as f64).sum::<f64>() / counts.len() as f64;
        println!(
            "\n{what} per step: p50 {} p99 {} max {} mean {mean:.2}",
            at(0.5),
            at(0.99),
            counts[counts.len() - 1]
        );
    }

    // criterion's figure for the law's step along the visited states.
    let mut c = Criterion::default()
        .sample_size(20)
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    let mut law = panda_mpc(&panda);
    let mut k = 0;
    let end = panda.time_of_step(panda.steps);
    c.bench_function("arm_mpc/panda_step", |b| {
        b.iter(|| {
            if k == panda_visited.len() {
                k = 0;
                ArmLaw::<7, 3>::reset(&mut law);
            }
            let state = &panda_visited[k];
            let t = panda.time_of_step(k as u64);
            let linearised = TipPositionTask.linearise(&chain, state, &circle.sample(t));
            let preview = TaskPreview {
                task: &TipPositionTask,
                sample: |ahead: f64| circle.sample(t + ahead),
                remaining_s: end - t,
            };
            k += 1;
            black_box(law.step_with_preview(&chain, state, &linearised, &preview))
        })
    });
    c.final_summary();
}
