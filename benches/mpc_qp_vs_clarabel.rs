//! The model-predictive law's own QPs (paper circle and the 250 mm/s circle),
//! solved by our projected Newton method and by Clarabel (an interior-point
//! solver), for agreement and speed; and the law's whole cycle time.
//!
//! `cargo bench --bench mpc_qp_vs_clarabel` prints the figures, all measured
//! in the same run.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::SVector;
use pointwise::config::{Config, PathConfig, Scenario};
use pointwise::law::{AnyLaw, LawKind, MpcQp, VARIABLES};
use pointwise::path::{Path, PathPreview};
use pointwise::qp::{BoxQpSettings, BoxQpStatus, ProjectedNewton};
use std::hint::black_box;
use std::time::Instant;

type Z = SVector<f64, VARIABLES>;

/// Every QP the law solved in one run of `config`, with the warm start it had.
fn record(config: Config) -> Vec<(MpcQp, Z)> {
    let scenario = Scenario::new(config).expect("scenario");
    let mut controller = scenario.make_controller();
    let mut plant = scenario.make_plant();
    let run_end = scenario.time_of_step(scenario.steps);
    let mut problems = Vec::new();
    for k in 0..=scenario.steps {
        let t = scenario.time_of_step(k);
        let state = plant.measure();
        let desired = scenario.path.sample(t);
        let preview = PathPreview::Along {
            path: &scenario.path,
            t_s: t,
            until_s: run_end,
        };
        if let AnyLaw::Mpc(law) = controller.law() {
            let p = law.build_problem(&scenario.controller_model, &state, &desired, &preview);
            problems.push((p.qp, p.start));
        }
        let step = controller.step(t, &state);
        plant.step(&step.tau);
    }
    problems
}

fn clarabel(p: &MpcQp) -> (Z, SolverStatus) {
    let n = VARIABLES;
    let upper: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| if j >= i { p.h[(i, j)] } else { 0.0 })
                .collect()
        })
        .collect();
    // Box as 2n rows: z <= upper, -z <= -lower.
    let a: Vec<Vec<f64>> = (0..2 * n)
        .map(|r| {
            (0..n)
                .map(|j| match (r < n, r % n == j) {
                    (true, true) => 1.0,
                    (false, true) => -1.0,
                    _ => 0.0,
                })
                .collect()
        })
        .collect();
    let b: Vec<f64> = (0..2 * n)
        .map(|r| if r < n { p.upper[r] } else { -p.lower[r - n] })
        .collect();
    let q: Vec<f64> = p.g.iter().copied().collect();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .build()
        .expect("settings");
    let mut solver = DefaultSolver::new(
        &CscMatrix::from(&upper),
        &q,
        &CscMatrix::from(&a),
        &b,
        &[SupportedConeT::NonnegativeConeT(2 * n)],
        settings,
    )
    .expect("clarabel setup");
    solver.solve();
    (
        Z::from_column_slice(&solver.solution.x),
        solver.solution.status,
    )
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn compare(name: &str, problems: &[(MpcQp, Z)]) {
    let solver = ProjectedNewton::new(BoxQpSettings::default());
    let (mut solved, mut capped, mut clarabel_ok) = (0, 0, 0);
    let (mut max_dz, mut max_gap, mut worst_signed) = (0.0f64, 0.0f64, f64::NEG_INFINITY);
    let mut iterations = Vec::new();
    for (p, start) in problems {
        let mut z = *start;
        let r = solver.solve(p, &mut z);
        iterations.push(f64::from(r.iterations));
        match r.status {
            BoxQpStatus::Solved => solved += 1,
            _ => capped += 1,
        }
        let (zc, sc) = clarabel(p);
        if matches!(sc, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            clarabel_ok += 1;
            let zc = p.project(&zc);
            max_dz = max_dz.max((z - zc).amax());
            let scale = 1.0 + p.objective(&zc).abs();
            let gap = (p.objective(&z) - p.objective(&zc)) / scale;
            max_gap = max_gap.max(gap.abs());
            worst_signed = worst_signed.max(gap);
        }
    }
    println!(
        "{name}: {} QPs of {VARIABLES} variables; projected Newton solved {solved}, capped {capped} (iterations median {}, p99 {}, max {}); Clarabel solved {clarabel_ok}",
        problems.len(),
        percentile(iterations.clone(), 0.5),
        percentile(iterations.clone(), 0.99),
        percentile(iterations, 1.0)
    );
    println!(
        "  agreement: max |dz| = {max_dz:.3e} (torque per unit of bound), max relative objective gap {max_gap:.3e} (largest ours-minus-Clarabel {worst_signed:.3e})"
    );
    let (mut warm, mut cold, mut ipm) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..5 {
        let t = Instant::now();
        for (p, start) in problems {
            let mut z = *start;
            let _ = black_box(solver.solve(black_box(p), &mut z));
        }
        warm.push(t.elapsed().as_secs_f64() / problems.len() as f64);
        let t = Instant::now();
        for (p, _) in problems {
            let mut z = Z::zeros();
            let _ = black_box(solver.solve(black_box(p), &mut z));
        }
        cold.push(t.elapsed().as_secs_f64() / problems.len() as f64);
        let t = Instant::now();
        for (p, _) in problems {
            black_box(clarabel(black_box(p)));
        }
        ipm.push(t.elapsed().as_secs_f64() / problems.len() as f64);
    }
    let (w, c, i) = (
        percentile(warm, 0.5),
        percentile(cold, 0.5),
        percentile(ipm, 0.5),
    );
    println!(
        "  median time per QP: projected Newton warm (as in the loop) {:.2} us, cold {:.2} us, Clarabel {:.2} us; Clarabel / ours = {:.0}x warm, {:.0}x cold",
        w * 1e6,
        c * 1e6,
        i * 1e6,
        i / w,
        i / c
    );
}

/// The law's whole cycle (build the problem, solve, apply), timed per cycle.
fn cycle_times(name: &str, config: Config) {
    let scenario = Scenario::new(config).expect("scenario");
    let mut times = Vec::new();
    for _ in 0..5 {
        let mut controller = scenario.make_controller();
        let mut plant = scenario.make_plant();
        for k in 0..=scenario.steps {
            let state = plant.measure();
            let t = Instant::now();
            let step = controller.step(scenario.time_of_step(k), black_box(&state));
            times.push(t.elapsed().as_secs_f64() * 1e6);
            plant.step(&step.tau);
        }
    }
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    println!(
        "{name}: controller cycle with mpc over {} cycles: mean {mean:.1} us, median {:.1} us, p99 {:.1} us, max {:.1} us",
        times.len(),
        percentile(times.clone(), 0.5),
        percentile(times.clone(), 0.99),
        percentile(times, 1.0)
    );
}

fn main() {
    let mut paper = Config::default();
    paper.law.kind = LawKind::Mpc;
    let mut fast = paper.clone();
    if let PathConfig::Circle { speed_m_s, .. } = &mut fast.path {
        *speed_m_s = 0.25;
    }
    compare("paper circle", &record(paper.clone()));
    compare("250 mm/s circle", &record(fast.clone()));
    cycle_times("paper circle", paper);
    cycle_times("250 mm/s circle", fast);
}
