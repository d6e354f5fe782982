//! The PD-optimal QPs of a paper run, solved by our Hildreth solver and by
//! Clarabel (an interior-point solver), for agreement and speed.
//!
//! `cargo bench --bench qp_vs_clarabel` prints the agreement and a median
//! speed ratio measured side by side, then criterion's own figures.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use criterion::{criterion_group, Criterion};
use nalgebra::SVector;
use pointwise::config::{Config, Scenario};
use pointwise::law::{LawKind, PdOptimal};
use pointwise::path::Path;
use pointwise::qp::{Hildreth, HildrethSettings, QpProblem, QpStatus};
use pointwise_core::arm::{ArmLaw, ArmTask, PlanarTipTask};
use pointwise_core::model::Scara;
use std::hint::black_box;
use std::time::Instant;

type X = SVector<f64, 4>;
/// PD-optimal's QP on the SCARA: four scaled gains, up to twelve rows.
type PdQp = QpProblem<4, 12>;

/// Every QP PD-optimal solved on the paper's circle (exact model, bound (4, 2) N·m).
fn record_problems() -> Vec<PdQp> {
    let mut config = Config::default();
    config.law.kind = LawKind::PdOptimal;
    let scenario = Scenario::new(config).expect("paper scenario");
    let settings = scenario
        .config
        .law
        .choice(scenario.control_period_s)
        .pd_optimal::<2, 2>()
        .expect("the paper scenario's PD-optimal settings");
    let mut law = PdOptimal::new(settings, scenario.arm_limits(), None);
    let mut plant = scenario.make_plant();
    let mut problems = Vec::new();
    for k in 0..=scenario.steps {
        let t = scenario.time_of_step(k);
        let arm_state = plant.measure();
        // The problem the law is about to solve: the controller's model, the
        // measured state and the path sample at t_k, as the controller
        // linearises the planar task before it steps the law.
        let desired = scenario.path.sample(t);
        let model = &scenario.controller_model;
        let task = PlanarTipTask.linearise(model, &arm_state, &desired);
        problems.push(law.problem_at(model, &arm_state, &task).qp);
        let out = ArmLaw::<2, 2, Scara>::step(&mut law, model, &arm_state, &task);
        plant.step(&scenario.arm_limits().bound(&out.torque.nm()).0);
    }
    problems
}

fn hildreth_cold(p: &PdQp) -> (X, QpStatus) {
    hildreth_with(p, HildrethSettings::default())
}

fn hildreth_with(p: &PdQp, settings: HildrethSettings) -> (X, QpStatus) {
    let mut s = Hildreth::<4, 12>::new(settings);
    let mut x = X::zeros();
    let r = s.solve(p, &mut x);
    (x, r.status)
}

/// Clarabel on the same QP, as given. (Dividing W and b by trace(W) was tried:
/// Clarabel then failed 6 of the 1983 problems and agreed less.)
fn clarabel(p: &PdQp) -> (X, SolverStatus) {
    let n = 4;
    let m = p.rows;
    let upper: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| if j >= i { p.w[(i, j)] } else { 0.0 })
                .collect()
        })
        .collect();
    let a: Vec<Vec<f64>> = (0..m)
        .map(|i| (0..n).map(|j| p.a[(i, j)]).collect())
        .collect();
    let pm = CscMatrix::from(&upper);
    let am = CscMatrix::from(&a);
    let q: Vec<f64> = (0..n).map(|i| -p.b[i]).collect();
    let c: Vec<f64> = (0..m).map(|i| p.c[i]).collect();
    let cones = [SupportedConeT::NonnegativeConeT(m)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .build()
        .expect("settings");
    let mut solver =
        DefaultSolver::new(&pm, &q, &am, &c, &cones, settings).expect("clarabel setup");
    solver.solve();
    (
        X::from_column_slice(&solver.solution.x),
        solver.solution.status,
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Objective 1/2 x'Wx - b'x.
fn objective(p: &PdQp, x: &X) -> f64 {
    0.5 * x.dot(&(p.w * x)) - p.b.dot(x)
}

fn report(problems: &[PdQp]) {
    let tight = HildrethSettings {
        tolerance: 1e-12,
        max_sweeps: 1_000_000,
        warm_start: false,
    };
    let (mut max_diff, mut max_diff_tight, mut max_obj_gap, mut max_row_diff): (
        f64,
        f64,
        f64,
        f64,
    ) = (0.0, 0.0, 0.0, 0.0);
    let (mut solved, mut capped, mut clarabel_ok) = (0, 0, 0);
    // Largest (Hildreth objective - Clarabel objective), scaled: <= 0 means
    // Hildreth's answer is never the worse one.
    let mut worst_signed: f64 = f64::NEG_INFINITY;
    let mut worst_at = 0usize;
    for p in problems {
        let (xh, sh) = hildreth_cold(p);
        let (xt, _) = hildreth_with(p, tight);
        let (xc, sc) = clarabel(p);
        if sh == QpStatus::Solved {
            solved += 1;
        } else {
            capped += 1;
        }
        if matches!(sc, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            clarabel_ok += 1;
            max_diff = max_diff.max((xh - xc).amax());
            max_diff_tight = max_diff_tight.max((xt - xc).amax());
            let scale = 1.0 + objective(p, &xc).abs();
            let gap = (objective(p, &xh) - objective(p, &xc)) / scale;
            max_obj_gap = max_obj_gap.max(gap.abs());
            if (xh - xc).amax() >= max_diff {
                worst_at = clarabel_ok;
            }
            worst_signed = worst_signed.max(gap);
            // The torque rows G ks (rows 0 and 1): what the arm actually gets.
            for i in 0..2 {
                let d: f64 = (0..4).map(|j| p.a[(i, j)] * (xh[j] - xc[j])).sum();
                max_row_diff = max_row_diff.max(d.abs());
            }
        }
    }
    println!(
        "{} PD-optimal QPs of the paper run: Hildreth solved {solved}, stopped early {capped}; Clarabel solved {clarabel_ok}",
        problems.len()
    );
    println!(
        "agreement with Clarabel (scaled gains h kv, h^2 kp): max |dx| = {max_diff:.3e} at Hildreth's default tolerance 1e-7, {max_diff_tight:.3e} at 1e-12"
    );
    println!(
        "  max relative objective gap {max_obj_gap:.3e} (largest Hildreth-minus-Clarabel {worst_signed:.3e}); max torque difference |G dx| = {max_row_diff:.3e} N·m"
    );
    let p = &problems[worst_at.saturating_sub(1)];
    println!(
        "  largest |dx| at QP {}: trace(W) = {:.3e}, smallest diagonal of W = {:.3e} (the ridge): the objective is flat there",
        worst_at.saturating_sub(1),
        p.w.trace(),
        (0..4).map(|i| p.w[(i, i)]).fold(f64::INFINITY, f64::min)
    );
    // Side-by-side timing, interleaved, 7 rounds over the whole set.
    let (mut th, mut tw, mut tc) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..7 {
        let t = Instant::now();
        for p in problems {
            black_box(hildreth_cold(black_box(p)));
        }
        th.push(t.elapsed().as_secs_f64() / problems.len() as f64);
        let t = Instant::now();
        let mut warm = Hildreth::<4, 12>::new(HildrethSettings::default());
        let mut x = X::zeros();
        for p in problems {
            let _ = black_box(warm.solve(black_box(p), &mut x));
        }
        tw.push(t.elapsed().as_secs_f64() / problems.len() as f64);
        let t = Instant::now();
        for p in problems {
            black_box(clarabel(black_box(p)));
        }
        tc.push(t.elapsed().as_secs_f64() / problems.len() as f64);
    }
    let (h, w, c) = (median(th), median(tw), median(tc));
    println!(
        "median time per QP: Hildreth cold {:.3} us, Hildreth warm (as in the loop) {:.3} us, Clarabel {:.3} us",
        h * 1e6,
        w * 1e6,
        c * 1e6
    );
    println!(
        "speed ratio Clarabel / Hildreth: {:.0}x cold, {:.0}x warm",
        c / h,
        c / w
    );
}

fn bench(c: &mut Criterion) {
    let problems = record_problems();
    report(&problems);
    let mut g = c.benchmark_group("pd_optimal_qp");
    g.bench_function("hildreth_warm_sequence", |b| {
        b.iter(|| {
            let mut s = Hildreth::<4, 12>::new(HildrethSettings::default());
            let mut x = X::zeros();
            for p in &problems {
                let _ = black_box(s.solve(black_box(p), &mut x));
            }
        })
    });
    g.bench_function("clarabel_sequence", |b| {
        b.iter(|| {
            for p in &problems {
                black_box(clarabel(black_box(p)));
            }
        })
    });
    g.sample_size(10);
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
