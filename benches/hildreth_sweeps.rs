//! How many sweeps Hildreth's method needs, and how often its Farkas test
//! recognises an infeasible problem, on seeded random problem families.
//!
//! `cargo bench --bench hildreth_sweeps` prints the figures; it asserts
//! nothing (the unit tests in `src/qp/hildreth/tests.rs` hold the properties
//! that always hold). Run without `--bench` (as `cargo test --benches` does)
//! it makes a quick pass over a tenth of the problems.
//!
//! The families are those of the unit tests, with the same seeds:
//! * product shape `[G; -G; -I] x <= [t - r; t + r; 0]` (N = 4, five rows of
//!   G, M = 14; the PD-optimal law's QP has this shape), feasible at `x = 0`,
//!   with `W = E'E + ridge * trace(E'E) * I`;
//! * infeasible pairs `a'x <= -s1`, `-a'x <= -s2` among four random rows
//!   (N = 3, M = 6);
//! * infeasible product shape: row 0 of G positive with `r_0 > t_0`, so
//!   `G_0 x <= t_0 - r_0 < 0` contradicts `x >= 0`.

use nalgebra::{SMatrix, SVector};
use pointwise::qp::{Hildreth, HildrethSettings, QpProblem, QpStatus};
use pointwise::rng::SplitMix64;

#[path = "../crates/core/src/qp/hildreth/families.rs"]
mod families;
use families::{infeasible_pair_problem, infeasible_product_problem, random_product_problem};

/// Outcome names in `QpStatus` discriminant order.
const STATUS_NAMES: [&str; 5] = [
    "Solved",
    "IterationCap",
    "Infeasible",
    "NotPositiveDefinite",
    "NonFinite",
];

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    let part = |count: usize| if quick { count / 10 } else { count };
    if quick {
        println!(
            "quick run (a tenth of the problems; `cargo bench --bench hildreth_sweeps` for all)"
        );
    }

    println!("\nSweeps on feasible product-shape problems (default settings except max_sweeps):");
    for moderate in [false, true] {
        sweep_statistics(1e-4, part(2000), 1000, moderate);
    }
    for ridge in [1e-4, 1e-3, 1e-2] {
        sweep_statistics(ridge, part(300), 100_000, false);
    }
    sweep_statistics(1e-4, part(300), 100_000, true);

    println!("\nFarkas detection on infeasible problems (default settings, 1000 sweeps):");
    for ridge in [1e-3, 1e-1] {
        detection_rates(ridge, part(150));
    }
}

/// Solves `count` random product-shape problems cold, then each again warm
/// with `b` scaled by 1.001, and prints the outcomes, the sweep percentiles
/// and how well the solved ones hold. `moderate`: `b = W x_t` with
/// `|x_t| <= 2` instead of `b` uniform in [-5, 5] (which puts `W^-1 b` far
/// out along weak directions of W).
fn sweep_statistics(ridge: f64, count: usize, max_sweeps: u32, moderate: bool) {
    let mut rng = SplitMix64::new(2024);
    let (mut cold, mut warm) = (Vec::new(), Vec::new());
    let mut statuses = [0u32; 5];
    let (mut max_violation, mut max_complementarity) = (0.0_f64, 0.0_f64);
    let settings = HildrethSettings {
        max_sweeps,
        ..HildrethSettings::default()
    };
    for _ in 0..count {
        let mut p = random_product_problem::<4, 14>(&mut rng, ridge, 5);
        if moderate {
            p.b = p.w * SVector::<f64, 4>::from_fn(|_, _| rng.uniform(-2.0, 2.0));
        }
        let mut solver = Hildreth::<4, 14>::new(settings);
        let mut x = SVector::<f64, 4>::zeros();
        let r = solver.solve(&p, &mut x);
        statuses[r.status as usize] += 1;
        if r.status == QpStatus::Solved {
            let beta = solver.multipliers();
            for i in 0..p.rows {
                let residual = (p.a.row(i) * x)[0] - p.c[i];
                max_violation = max_violation.max(residual);
                max_complementarity = max_complementarity.max((beta[i] * residual).abs());
            }
        }
        cold.push(r.sweeps);
        let mut q = p;
        q.b *= 1.0 + 1e-3;
        warm.push(solver.solve(&q, &mut x).sweeps);
    }
    let b_kind = if moderate {
        "b = W x_t, |x_t| <= 2"
    } else {
        "b uniform in [-5, 5]"
    };
    println!("ridge {ridge:e}, {b_kind}, max_sweeps {max_sweeps}, {count} problems:");
    println!("  outcomes: {}", outcomes(&statuses));
    println!(
        "  sweeps cold: {}; warm (b * 1.001): {}",
        percentiles(&mut cold),
        percentiles(&mut warm)
    );
    println!(
        "  solved: max row violation {max_violation:.1e}, max |beta_i slack_i| {max_complementarity:.1e}"
    );
}

/// Solves `count` problems of each infeasible family cold and prints how
/// many the Farkas test recognised and after how many sweeps.
fn detection_rates(ridge: f64, count: usize) {
    let mut rng = SplitMix64::new(99);
    let (mut pairs, mut product) = (Detection::default(), Detection::default());
    for _ in 0..count {
        // The two families draw alternately from one generator.
        let p = infeasible_pair_problem(&mut rng, ridge);
        pairs.record(solve_cold(&p));
        let p = infeasible_product_problem(&mut rng, ridge);
        product.record(solve_cold(&p));
    }
    println!("ridge {ridge:e}, {count} problems of each family:");
    pairs.print("infeasible pairs (N 3, M 6)");
    product.print("infeasible product shape (N 4, M 14)");
}

/// Outcomes of the solves of one infeasible family.
#[derive(Default)]
struct Detection {
    statuses: [u32; 5],
    /// Sweeps of the solves that ended `Infeasible`.
    detected_after: Vec<u32>,
}

impl Detection {
    fn record(&mut self, (status, sweeps): (QpStatus, u32)) {
        self.statuses[status as usize] += 1;
        if status == QpStatus::Infeasible {
            self.detected_after.push(sweeps);
        }
    }

    fn print(&mut self, family: &str) {
        let total: u32 = self.statuses.iter().sum();
        let detected = self.detected_after.len();
        let rate = 100.0 * detected as f64 / f64::from(total.max(1));
        println!(
            "  {family}: detected {detected}/{total} ({rate:.1} %); outcomes: {}",
            outcomes(&self.statuses)
        );
        if detected > 0 {
            println!(
                "    sweeps to detection: {}",
                percentiles(&mut self.detected_after)
            );
        }
    }
}

fn solve_cold<const N: usize, const M: usize>(p: &QpProblem<N, M>) -> (QpStatus, u32) {
    let mut solver = Hildreth::<N, M>::new(HildrethSettings::default());
    let mut x = SVector::<f64, N>::zeros();
    let r = solver.solve(p, &mut x);
    (r.status, r.sweeps)
}

/// "median m, p90 a, p99 b, max c" of the values (sorted in place).
fn percentiles(v: &mut [u32]) -> String {
    if v.is_empty() {
        return "none".into();
    }
    v.sort_unstable();
    let n = v.len();
    format!(
        "median {}, p90 {}, p99 {}, max {}",
        v[n / 2],
        v[n * 9 / 10],
        v[n * 99 / 100],
        v[n - 1]
    )
}

/// The non-zero outcome counts, e.g. "Solved 177, IterationCap 123".
fn outcomes(statuses: &[u32; 5]) -> String {
    let parts: Vec<String> = STATUS_NAMES
        .iter()
        .zip(statuses)
        .filter(|(_, &n)| n > 0)
        .map(|(name, n)| format!("{name} {n}"))
        .collect();
    parts.join(", ")
}
