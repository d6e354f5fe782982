//! What the exact derivatives of forward dynamics cost next to forward
//! dynamics itself, on the Franka Panda (N = 7, `config/robots/panda`):
//! `SerialChain::forward_dynamics`, `forward_dynamics_derivatives` (q̈ with
//! ∂q̈/∂q, ∂q̈/∂q̇ and M⁻¹) and `inverse_dynamics_derivatives` (∂τ/∂q, ∂τ/∂q̇)
//! on 1000 random states about the ready posture with random torques within
//! the Panda's limits.
//!
//! `cargo bench --bench dynamics_derivatives` first times the three calls
//! interleaved state by state (so that they share the machine's load),
//! `PASSES` times over (default 20; `POINTWISE_BENCH_PASSES`), and prints
//! their medians and the ratio of the derivatives to forward dynamics; then
//! criterion's own figures for each call over the same states.

#[path = "../tests/arm_loop/mod.rs"]
mod arm_loop;

use arm_loop::{panda, PANDA_LIMITS_NM, PANDA_READY_RAD};
use criterion::{criterion_group, Criterion};
use pointwise_core::model::chain::{JointVector, SerialChain};
use pointwise_core::rng::SplitMix64;
use std::hint::black_box;
use std::time::{Duration, Instant};

type State = (JointVector<7>, JointVector<7>, JointVector<7>);

/// 1000 states: each joint within ±0.8 rad of the ready posture, rates
/// within ±1.5 rad/s, torques uniform within the Panda's limits.
fn states() -> Vec<State> {
    let mut rng = SplitMix64::new(0xDE5);
    let ready = JointVector::<7>::from(PANDA_READY_RAD);
    (0..1000)
        .map(|_| {
            let q = ready + JointVector::<7>::from_fn(|_, _| rng.uniform(-0.8, 0.8));
            let qd = JointVector::<7>::from_fn(|_, _| rng.uniform(-1.5, 1.5));
            let tau = JointVector::<7>::from_fn(|i, _| {
                rng.uniform(-PANDA_LIMITS_NM[i], PANDA_LIMITS_NM[i])
            });
            (q, qd, tau)
        })
        .collect()
}

/// Median of `times` (µs).
fn median_us(times: &mut [Duration]) -> f64 {
    times.sort_unstable();
    times[times.len() / 2].as_secs_f64() * 1e6
}

/// The interleaved timing and its medians.
fn report(chain: &SerialChain<7>, states: &[State]) {
    let passes: usize = std::env::var("POINTWISE_BENCH_PASSES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let mut fd = Vec::with_capacity(states.len() * passes);
    let mut fd_derivatives = Vec::with_capacity(states.len() * passes);
    let mut id_derivatives = Vec::with_capacity(states.len() * passes);
    for _ in 0..passes {
        for (q, qd, tau) in states {
            let began = Instant::now();
            black_box(chain.forward_dynamics(black_box(q), black_box(qd), black_box(tau)));
            fd.push(began.elapsed());
            let began = Instant::now();
            let d = chain.forward_dynamics_derivatives(black_box(q), black_box(qd), black_box(tau));
            fd_derivatives.push(began.elapsed());
            let qdd = d.expect("the Panda's mass matrix is positive definite").qdd;
            let began = Instant::now();
            black_box(chain.inverse_dynamics_derivatives(
                black_box(q),
                black_box(qd),
                black_box(&qdd),
            ));
            id_derivatives.push(began.elapsed());
        }
    }
    let base = median_us(&mut fd);
    println!(
        "Panda (N = 7), {} states x {passes} passes, interleaved; median per call:",
        states.len()
    );
    println!("  forward_dynamics               {base:8.3} µs");
    for (name, times) in [
        ("forward_dynamics_derivatives", &mut fd_derivatives),
        ("inverse_dynamics_derivatives", &mut id_derivatives),
    ] {
        let m = median_us(times);
        println!(
            "  {name:<30} {m:8.3} µs  ({:.1}x forward_dynamics)",
            m / base
        );
    }
}

fn bench(c: &mut Criterion) {
    let chain = panda();
    let states = states();
    report(&chain, &states);
    let mut g = c.benchmark_group("panda_dynamics");
    g.bench_function("forward_dynamics_1000_states", |b| {
        b.iter(|| {
            for (q, qd, tau) in &states {
                black_box(chain.forward_dynamics(black_box(q), black_box(qd), black_box(tau)));
            }
        })
    });
    g.bench_function("forward_dynamics_derivatives_1000_states", |b| {
        b.iter(|| {
            for (q, qd, tau) in &states {
                black_box(chain.forward_dynamics_derivatives(
                    black_box(q),
                    black_box(qd),
                    black_box(tau),
                ));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
