//! Unit tests of the Hildreth solver: KKT checks on random problems, a brute-force
//! active-set comparison, infeasibility, warm starts and every failure outcome.

use super::*;
use crate::rng::SplitMix64;
use proptest::prelude::*;

#[path = "families.rs"]
mod families;
use families::{
    infeasible_pair_problem, infeasible_product_problem, product_problem, random_product_problem,
    ridge_hessian,
};

fn tight(max_sweeps: u32) -> HildrethSettings {
    HildrethSettings {
        tolerance: 1e-10,
        max_sweeps,
        warm_start: true,
    }
}

fn objective<const N: usize, const M: usize>(p: &QpProblem<N, M>, x: &SVector<f64, N>) -> f64 {
    0.5 * x.dot(&(p.w * x)) - p.b.dot(x)
}

fn all_zero<const M: usize>(v: &SVector<f64, M>) -> bool {
    v.iter().all(|&b| b == 0.0)
}

/// Checks the KKT conditions of a `Solved` answer with scale-aware bounds.
fn assert_kkt<const N: usize, const M: usize>(
    p: &QpProblem<N, M>,
    x: &SVector<f64, N>,
    beta: &SVector<f64, M>,
    report: &QpReport,
) -> Result<(), TestCaseError> {
    let rows = p.rows.min(M);
    // A rare slow case may use up the sweep budget; it proves nothing
    // either way, so it is discarded (proptest fails if that happens often).
    prop_assume!(report.status != QpStatus::IterationCap);
    prop_assert_eq!(report.status, QpStatus::Solved);
    let mut at_beta = SVector::<f64, N>::zeros();
    for i in 0..rows {
        prop_assert!(beta[i] >= 0.0, "dual infeasible beta[{}] = {}", i, beta[i]);
        for j in 0..N {
            at_beta[j] += p.a[(i, j)] * beta[i];
        }
    }
    for i in rows..M {
        prop_assert_eq!(beta[i], 0.0);
    }
    let stationarity = (p.w * x - p.b + at_beta).norm();
    let scale = 1.0 + p.b.norm() + at_beta.norm() + (p.w * x).norm();
    prop_assert!(
        stationarity <= 1e-9 * scale,
        "stationarity {stationarity:e}"
    );
    for i in 0..rows {
        let ax: f64 = (0..N).map(|j| p.a[(i, j)] * x[j]).sum();
        let row_norm: f64 = (0..N).map(|j| p.a[(i, j)].powi(2)).sum::<f64>().sqrt();
        let slack_scale = 1.0 + p.c[i].abs() + row_norm * x.norm();
        let residual = ax - p.c[i];
        prop_assert!(
            residual <= 1e-6 * slack_scale,
            "row {i} violated by {residual:e}"
        );
        let compl = (beta[i] * residual).abs();
        prop_assert!(
            compl <= 1e-6 * slack_scale * (1.0 + beta[i]),
            "row {i}: complementarity {compl:e} (beta {}, residual {residual:e})",
            beta[i]
        );
        let bit = i < 32 && report.active_rows & (1 << i) != 0;
        prop_assert_eq!(bit, beta[i] > 0.0);
    }
    Ok(())
}

/// Random feasible problem: `c = A x0 + slack`, slack >= 0 (sometimes 0).
#[allow(clippy::too_many_arguments)]
fn general_problem<const N: usize, const M: usize>(
    e: &[f64],
    b: &[f64],
    a: &[f64],
    x0: &[f64],
    slack: &[f64],
    rows: usize,
    ridge: f64,
) -> QpProblem<N, M> {
    let e = SMatrix::<f64, N, N>::from_column_slice(e);
    let a = SMatrix::<f64, M, N>::from_column_slice(a);
    let x0 = SVector::<f64, N>::from_column_slice(x0);
    let c = a * x0 + SVector::<f64, M>::from_column_slice(slack);
    QpProblem {
        w: ridge_hessian(&e, ridge),
        b: SVector::from_column_slice(b),
        a,
        c,
        rows,
    }
}

/// Sweep budget of the tight-tolerance property tests.
const KKT_SWEEPS: u32 = 300_000;

/// Ridge factors for which Gauss-Seidel nearly always converges within
/// `KKT_SWEEPS` at tolerance 1e-10. (Smaller ridges make `W` and `P`
/// ill-conditioned, and near acute vertices the sweeps can then run into
/// the millions; `benches/hildreth_sweeps.rs` measures that regime.)
fn ridge_strategy() -> impl Strategy<Value = f64> {
    prop_oneof![Just(3e-3), 3e-3..1e-1f64]
}

/// Slacks of `c = A x0 + slack`: the first `k < n` rows are tight at `x0`,
/// the rest have positive slack. (Far more than `n` tight rows make `x0` a
/// degenerate vertex, where Gauss-Seidel can crawl for millions of sweeps.)
fn slack_strategy(m: usize, n: usize) -> impl Strategy<Value = Vec<f64>> {
    (prop::collection::vec(0.0..1.0f64, m), 0..n).prop_map(|(mut slack, k)| {
        for s in slack.iter_mut().take(k) {
            *s = 0.0;
        }
        slack
    })
}

fn solve_fresh<const N: usize, const M: usize>(
    settings: HildrethSettings,
    p: &QpProblem<N, M>,
) -> (QpReport, SVector<f64, N>, SVector<f64, M>) {
    let mut solver = Hildreth::<N, M>::new(settings);
    let mut x = SVector::<f64, N>::from_element(123.0);
    let report = solver.solve(p, &mut x);
    (report, x, *solver.multipliers())
}

fn product_strategy<const N: usize, const M: usize>(
    max_j: usize,
) -> impl Strategy<Value = QpProblem<N, M>> {
    (1..=max_j).prop_flat_map(|j| {
        (
            prop::collection::vec(-1.0..1.0f64, N * N),
            ridge_strategy(),
            prop::collection::vec(-5.0..5.0f64, N),
            prop::collection::vec(-2.0..2.0f64, j * N),
            prop::collection::vec(0.1..2.0f64, j),
            prop::collection::vec(-0.95..0.95f64, j),
        )
            .prop_map(move |(e, ridge, b, g, t, u)| {
                let e = SMatrix::<f64, N, N>::from_column_slice(&e);
                let b = SVector::<f64, N>::from_column_slice(&b);
                product_problem::<N, M>(&e, ridge, &b, &g, &t, &u, j)
            })
    })
}

fn general_strategy<const N: usize, const M: usize>() -> impl Strategy<Value = QpProblem<N, M>> {
    (
        prop::collection::vec(-1.0..1.0f64, N * N),
        prop::collection::vec(-5.0..5.0f64, N),
        prop::collection::vec(-1.0..1.0f64, M * N),
        prop::collection::vec(-1.0..1.0f64, N),
        slack_strategy(M, N),
        1..=M,
        ridge_strategy(),
    )
        .prop_map(|(e, b, a, x0, slack, rows, ridge)| {
            general_problem::<N, M>(&e, &b, &a, &x0, &slack, rows, ridge)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn kkt_general_n2_m4(p in general_strategy::<2, 4>()) {
        let (report, x, beta) = solve_fresh(tight(KKT_SWEEPS), &p);
        assert_kkt(&p, &x, &beta, &report)?;
    }

    #[test]
    fn kkt_general_n4_m14(p in general_strategy::<4, 14>()) {
        let (report, x, beta) = solve_fresh(tight(KKT_SWEEPS), &p);
        assert_kkt(&p, &x, &beta, &report)?;
    }

    #[test]
    fn kkt_product_shape_n2_m8(p in product_strategy::<2, 8>(3)) {
        let (report, x, beta) = solve_fresh(tight(KKT_SWEEPS), &p);
        assert_kkt(&p, &x, &beta, &report)?;
    }

    #[test]
    fn kkt_product_shape_n4_m14(p in product_strategy::<4, 14>(5)) {
        let (report, x, beta) = solve_fresh(tight(KKT_SWEEPS), &p);
        assert_kkt(&p, &x, &beta, &report)?;
    }

    /// Infeasible pairs `a'x <= -s1`, `-a'x <= -s2` among random rows.
    #[test]
    fn infeasible_random_pairs_are_reported(
        a in prop::collection::vec(-1.0..1.0f64, 6 * 3),
        pair in prop::collection::vec(-1.0..1.0f64, 3),
        s in prop::collection::vec(0.01..2.0f64, 2),
        e in prop::collection::vec(-1.0..1.0f64, 9),
        b in prop::collection::vec(-5.0..5.0f64, 3),
        ridge in ridge_strategy(),
    ) {
        let pair = SVector::<f64, 3>::from_column_slice(&pair);
        prop_assume!(pair.norm() > 0.1);
        let mut am = SMatrix::<f64, 6, 3>::from_column_slice(&a);
        let mut c = SVector::<f64, 6>::from_element(1.0);
        am.set_row(1, &pair.transpose());
        am.set_row(4, &(-pair).transpose());
        c[1] = -s[0];
        c[4] = -s[1];
        let p = QpProblem {
            w: ridge_hessian(&SMatrix::<f64, 3, 3>::from_column_slice(&e), ridge),
            b: SVector::from_column_slice(&b),
            a: am,
            c,
            rows: 6,
        };
        let (report, x, beta) = solve_fresh(HildrethSettings::default(), &p);
        // The Farkas test may need more sweeps than allowed; never Solved.
        prop_assert!(
            matches!(report.status, QpStatus::Infeasible | QpStatus::IterationCap),
            "{:?}", report.status
        );
        prop_assert!(x.iter().all(|v| v.is_finite()));
        prop_assert!(all_zero(&beta));
    }

    /// Scaling all data by `s` (`W`, `b`, `A`, `c`) leaves `x` and the
    /// multipliers unchanged; scaling the variables (`x = sigma y`) leaves
    /// the dual problem unchanged. The answer must follow, with no false
    /// infeasibility from the pivot floor, the rounding allowances or the
    /// Farkas test. (For large `s`, rows with `c_i = 0` are held to a
    /// relatively tighter absolute tolerance, so `IterationCap` is allowed.)
    #[test]
    fn scaled_problems_give_the_same_answer(
        p in general_strategy::<3, 6>(),
        s in prop_oneof![Just(1e-4), Just(1e-2), Just(1e2), Just(1e4)],
        sigma in prop_oneof![Just(1e-3), Just(1.0), Just(1e3)],
    ) {
        let (reference, x_ref, beta_ref) = solve_fresh(tight(KKT_SWEEPS), &p);
        prop_assume!(reference.status != QpStatus::IterationCap);
        prop_assert_eq!(reference.status, QpStatus::Solved);
        let mut q = p;
        q.w *= s;
        q.b *= s;
        q.a *= s;
        q.c *= s;
        let scale = SMatrix::<f64, 3, 3>::identity() * sigma;
        q.w = scale * q.w * scale;
        q.b = scale * q.b;
        q.a *= sigma;
        let (report, y, beta) = solve_fresh(tight(KKT_SWEEPS), &q);
        prop_assert!(
            matches!(report.status, QpStatus::Solved | QpStatus::IterationCap),
            "{:?}", report.status
        );
        if report.status == QpStatus::Solved {
            let x = y * sigma;
            prop_assert!((x - x_ref).norm() <= 1e-5 * (1.0 + x_ref.norm()), "{x:?} vs {x_ref:?}");
            prop_assert!((beta - beta_ref).norm() <= 1e-4 * (1.0 + beta_ref.norm()));
        }
    }

    /// A scaled infeasible problem is never called solved and never
    /// yields a non-finite point. (How often the verdict is reached at
    /// each scale: `infeasibility_detection_is_scale_free`.)
    #[test]
    fn scaled_infeasible_problems_are_never_solved(
        seed in any::<u64>(),
        obj_scale in prop_oneof![Just(1e-6), Just(1.0), Just(1e6)],
        row_scale in prop_oneof![Just(1e-4), Just(1.0), Just(1e4)],
    ) {
        let q = scaled(infeasible_pair_problem(&mut SplitMix64::new(seed), 1e-1), obj_scale, row_scale);
        let (report, x, _) = solve_fresh(HildrethSettings::default(), &q);
        prop_assert!(x.iter().all(|v| v.is_finite()));
        prop_assert!(
            matches!(report.status, QpStatus::Infeasible | QpStatus::IterationCap),
            "{:?}", report.status
        );
    }
}

/// `p` with its objective scaled by `obj_scale` and its rows by `row_scale`:
/// the same minimiser and the same feasible set.
fn scaled<const N: usize, const M: usize>(
    mut p: QpProblem<N, M>,
    obj_scale: f64,
    row_scale: f64,
) -> QpProblem<N, M> {
    p.w *= obj_scale;
    p.b *= obj_scale;
    p.a *= row_scale;
    p.c *= row_scale;
    p
}

/// In exact arithmetic the sweeps and the Farkas test are scale-free; in
/// floating point a single problem may be detected at a different sweep
/// (one seed needed 56 sweeps unscaled and 2092 at every other scale), so
/// the property is stated over a fixed sample: each scale detects as many
/// of 1000 infeasible problems within the default 1000 sweeps as the
/// unscaled problems do, to 0.5 %, and at least 99 %.
#[test]
fn infeasibility_detection_is_scale_free() {
    const N: usize = 1000;
    let scales = [
        (1e-6, 1e-4),
        (1e-6, 1e4),
        (1e6, 1e-4),
        (1e6, 1e4),
        (1e-6, 1.0),
        (1.0, 1e4),
    ];
    let detected = |p: &QpProblem<3, 6>| {
        let (report, _, _) = solve_fresh(HildrethSettings::default(), p);
        u32::from(report.status == QpStatus::Infeasible)
    };
    let mut rng = SplitMix64::new(77);
    let mut unscaled = 0;
    let mut at_scale = [0u32; 6];
    for _ in 0..N {
        let p = infeasible_pair_problem(&mut rng, 1e-1);
        unscaled += detected(&p);
        for (count, &(o, r)) in at_scale.iter_mut().zip(&scales) {
            *count += detected(&scaled(p, o, r));
        }
    }
    assert!(unscaled >= 990, "{unscaled} of {N} detected unscaled");
    for (count, scale) in at_scale.iter().zip(&scales) {
        assert!(
            count.abs_diff(unscaled) <= 5,
            "{count} of {N} detected at scale {scale:?}, {unscaled} unscaled"
        );
    }
}

/// Exhaustive active-set solution: the feasible KKT point of lowest
/// objective. For each subset S of at most N rows it solves
/// `(A_S W^-1 A_S') lambda = A_S x_u - c_S` (padded to N x N with an
/// identity block) and keeps `x = x_u - W^-1 A_S' lambda` when
/// `lambda >= 0` and every row holds.
fn brute_force<const N: usize, const M: usize>(p: &QpProblem<N, M>) -> Option<SVector<f64, N>> {
    let rows = p.rows;
    let w_inv = p.w.try_inverse()?;
    let x_u = w_inv * p.b;
    let mut best: Option<(f64, SVector<f64, N>)> = None;
    for mask in 0u32..(1 << rows) {
        if mask.count_ones() as usize > N {
            continue;
        }
        // Rows of A_S in the first k rows of `a_s`, zero below.
        let mut a_s = SMatrix::<f64, N, N>::zeros();
        let mut rhs = SVector::<f64, N>::zeros();
        let mut k = 0;
        for i in (0..rows).filter(|i| mask & (1 << i) != 0) {
            a_s.set_row(k, &p.a.row(i));
            rhs[k] = (p.a.row(i) * x_u)[0] - p.c[i];
            k += 1;
        }
        let mut schur = a_s * w_inv * a_s.transpose();
        for r in k..N {
            schur[(r, r)] = 1.0;
        }
        // S is positive definite when the chosen rows are independent.
        let lambda = match Cholesky::new(schur).map(|chol| chol.solve(&rhs)) {
            Some(l) if (schur * l - rhs).norm() <= 1e-9 * (1.0 + rhs.norm()) => l,
            _ => continue,
        };
        let x = x_u - w_inv * a_s.transpose() * lambda;
        let lambda_ok = lambda.iter().all(|&l| l >= -1e-9 * (1.0 + lambda.amax()));
        let primal_ok = (0..rows).all(|i| {
            let ax = (p.a.row(i) * x)[0];
            ax <= p.c[i] + 1e-9 * (1.0 + p.c[i].abs())
        });
        if lambda_ok && primal_ok {
            let f = objective(p, &x);
            if best.as_ref().is_none_or(|(fb, _)| f < *fb) {
                best = Some((f, x));
            }
        }
    }
    best.map(|(_, x)| x)
}

/// Returns how many of the problems had a non-empty active set.
fn brute_force_batch<const N: usize>(rng: &mut SplitMix64, count: usize) -> usize {
    const M: usize = 8;
    let mut constrained = 0;
    let mut solver = Hildreth::<N, M>::new(tight(2_000_000));
    for case in 0..count {
        let e: Vec<f64> = (0..N * N).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let b: Vec<f64> = (0..N).map(|_| rng.uniform(-5.0, 5.0)).collect();
        let a: Vec<f64> = (0..M * N).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let x0: Vec<f64> = (0..N).map(|_| rng.uniform(-1.0, 1.0)).collect();
        // Fewer than N rows tight at x0 (see `slack_strategy`).
        let tight_rows = rng.below(N);
        let slack: Vec<f64> = (0..M)
            .map(|i| {
                if i < tight_rows {
                    0.0
                } else {
                    rng.uniform(0.0, 1.0)
                }
            })
            .collect();
        let rows = 1 + rng.below(M);
        let ridge = [3e-3, 1e-2, 1e-1][rng.below(3)];
        let p = general_problem::<N, M>(&e, &b, &a, &x0, &slack, rows, ridge);
        let expected = brute_force(&p).expect("feasible by construction");
        let mut x = SVector::<f64, N>::zeros();
        // Alternate warm and cold solves; both must give the optimum.
        if case % 2 == 0 {
            solver.reset();
        }
        let report = solver.solve(&p, &mut x);
        assert_eq!(report.status, QpStatus::Solved, "case {case}: {p:?}");
        let err = (x - expected).norm();
        assert!(
            err <= 1e-5 * (1.0 + expected.norm()),
            "N={N} case {case}: hildreth {x:?} vs brute force {expected:?} (err {err:e})"
        );
        if report.active_rows != 0 {
            constrained += 1;
        }
    }
    constrained
}

#[test]
fn matches_brute_force_active_set_enumeration() {
    let mut rng = SplitMix64::new(0x5EED_0F41_71D2_E7A5);
    let constrained = brute_force_batch::<2>(&mut rng, 1000)
        + brute_force_batch::<3>(&mut rng, 1000)
        + brute_force_batch::<4>(&mut rng, 1000);
    // The comparison must exercise constraints, not just the fast path.
    assert!(
        constrained > 1500,
        "only {constrained} of 3000 cases had active rows"
    );
}

fn two_d(a: [[f64; 2]; 4], c: [f64; 4], rows: usize, b: [f64; 2]) -> QpProblem<2, 4> {
    QpProblem {
        w: SMatrix::<f64, 2, 2>::identity(),
        b: SVector::<f64, 2>::new(b[0], b[1]),
        a: SMatrix::<f64, 4, 2>::from_fn(|i, j| a[i][j]),
        c: SVector::<f64, 4>::from_column_slice(&c),
        rows,
    }
}

/// Whether the Farkas test fires within the sweep budget varies from problem
/// to problem (`cargo bench --bench hildreth_sweeps` prints the rates); what
/// always holds is that an infeasible problem is never called solved, its
/// answer is finite and the multipliers are cleared.
#[test]
fn infeasible_families_are_never_solved() {
    fn check<const N: usize, const M: usize>(p: &QpProblem<N, M>) {
        let (report, x, beta) = solve_fresh(HildrethSettings::default(), p);
        assert!(
            matches!(report.status, QpStatus::Infeasible | QpStatus::IterationCap),
            "infeasible problem ended as {:?}: {p:?}",
            report.status
        );
        assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
        assert!(all_zero(&beta), "{beta:?}");
    }
    for ridge in [1e-3, 1e-1] {
        let mut rng = SplitMix64::new(99);
        for _ in 0..150 {
            check(&infeasible_pair_problem(&mut rng, ridge));
            check(&infeasible_product_problem(&mut rng, ridge));
        }
    }
}

/// The law's shape with a feed-forward past the bound: row 0 of G is
/// positive and `r_0 = 1.5 > t_0 = 1`, so `G_0 x <= -0.5` contradicts
/// `x >= 0`. A well-conditioned case the Farkas test must recognise.
#[test]
fn product_shape_with_the_feed_forward_past_the_bound_is_infeasible() {
    let p = product_problem::<4, 14>(
        &SMatrix::<f64, 4, 4>::identity(),
        1e-1,
        &SVector::<f64, 4>::new(1.0, -1.0, 0.5, 2.0),
        &[1.0, 0.5, 0.25, 2.0, -0.3, 1.0, 0.7, -0.2],
        &[1.0, 1.0],
        &[1.5, 0.2],
        2,
    );
    let (report, x, beta) = solve_fresh(HildrethSettings::default(), &p);
    assert_eq!(report.status, QpStatus::Infeasible, "{report:?}");
    assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
    assert!(all_zero(&beta), "{beta:?}");
}

#[test]
fn contradictory_bounds_are_infeasible() {
    // x1 <= -1 and -x1 <= -1.
    let p = two_d(
        [[1.0, 0.0], [-1.0, 0.0], [0.0; 2], [0.0; 2]],
        [-1.0, -1.0, 0.0, 0.0],
        2,
        [0.3, 0.7],
    );
    let mut solver = Hildreth::<2, 4>::default();
    let mut x = SVector::<f64, 2>::zeros();
    let report = solver.solve(&p, &mut x);
    assert_eq!(report.status, QpStatus::Infeasible);
    assert!(report.sweeps < 10, "took {} sweeps", report.sweeps);
    assert!(x.iter().all(|v| v.is_finite()));
    assert!(all_zero(solver.multipliers()));
    // The second coordinate is unconstrained and must still be right.
    assert!((x[1] - 0.7).abs() < 1e-12);
}

#[test]
fn empty_triangle_is_infeasible() {
    // x2 <= -1, and x2 >= 1 + |x1| split into two rows: no feasible point.
    let p = two_d(
        [[0.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [0.0; 2]],
        [-1.0, -1.0, -1.0, 0.0],
        3,
        [0.0, 0.0],
    );
    let mut solver = Hildreth::<2, 4>::default();
    let mut x = SVector::<f64, 2>::zeros();
    let report = solver.solve(&p, &mut x);
    assert_eq!(report.status, QpStatus::Infeasible);
    assert!(x.iter().all(|v| v.is_finite()));
}

#[test]
fn narrow_but_feasible_wedges_are_not_called_infeasible() {
    // x1 <= -1 and -x1 + k x2 <= -1: feasible only for x2 <= -2 / k.
    for (k, sweeps) in [(1e-1, 100_000), (1e-2, 1_000_000), (1e-4, 100_000)] {
        let p = two_d(
            [[1.0, 0.0], [-1.0, k], [0.0; 2], [0.0; 2]],
            [-1.0, -1.0, 0.0, 0.0],
            2,
            [0.0, 0.0],
        );
        let (report, x, _) = solve_fresh(tight(sweeps), &p);
        assert!(x.iter().all(|v| v.is_finite()));
        if k >= 1e-2 {
            assert_eq!(report.status, QpStatus::Solved, "k = {k}");
            assert!(
                (x[0] + 1.0).abs() < 1e-6 && (x[1] + 2.0 / k).abs() < 1e-6 / k,
                "{x:?}"
            );
        } else {
            // Gauss-Seidel crawls here; it may run out of sweeps but the
            // Farkas test must not fire on a feasible problem.
            assert_ne!(report.status, QpStatus::Infeasible, "k = {k}");
        }
    }
}

#[test]
fn warm_start_reduces_sweeps_on_perturbed_problems() {
    let mut rng = SplitMix64::new(42);
    let (mut total_warm, mut total_cold, mut compared) = (0u64, 0u64, 0u32);
    let settings = HildrethSettings {
        tolerance: 1e-9,
        ..tight(1_000_000)
    };
    for _ in 0..100 {
        let p = random_product_problem::<4, 14>(&mut rng, 1e-2, 5);
        let mut warm = Hildreth::<4, 14>::new(settings);
        let mut x = SVector::<f64, 4>::zeros();
        let first = warm.solve(&p, &mut x);
        assert_eq!(first.status, QpStatus::Solved);
        let mut q = p;
        q.b *= 1.0 + 1e-4;
        q.c[0] += 1e-5;
        let warm_report = warm.solve(&q, &mut x);
        let (cold_report, x_cold, _) = solve_fresh(settings, &q);
        assert_eq!(warm_report.status, QpStatus::Solved);
        assert_eq!(cold_report.status, QpStatus::Solved);
        assert!((x - x_cold).norm() <= 1e-6 * (1.0 + x_cold.norm()));
        if cold_report.sweeps > 0 {
            compared += 1;
            total_warm += u64::from(warm_report.sweeps);
            total_cold += u64::from(cold_report.sweeps);
            assert!(
                warm_report.sweeps <= cold_report.sweeps,
                "warm {} > cold {}",
                warm_report.sweeps,
                cold_report.sweeps
            );
        }
    }
    assert!(compared > 50, "only {compared} constrained cases");
    assert!(
        2 * total_warm < total_cold,
        "warm {total_warm} vs cold {total_cold}"
    );
}

#[test]
fn warm_start_only_when_enabled_and_rows_match() {
    let mut rng = SplitMix64::new(7);
    let p = (0..100)
        .map(|_| random_product_problem::<4, 14>(&mut rng, 1e-3, 5))
        .find(|p| solve_fresh(tight(1_000_000), p).0.sweeps > 20)
        .expect("a problem needing more than 20 sweeps");
    let (cold, _, _) = solve_fresh(tight(1_000_000), &p);
    let mut off = Hildreth::<4, 14>::new(HildrethSettings {
        warm_start: false,
        ..tight(1_000_000)
    });
    let mut x = SVector::<f64, 4>::zeros();
    let _ = off.solve(&p, &mut x);
    assert_eq!(off.solve(&p, &mut x).sweeps, cold.sweeps);

    let mut on = Hildreth::<4, 14>::new(tight(1_000_000));
    let _ = on.solve(&p, &mut x);
    assert!(on.solve(&p, &mut x).sweeps < cold.sweeps);
    // A different row count must start cold: same sweeps as a fresh solver.
    let mut fewer = p;
    fewer.rows -= 1;
    let (cold_fewer, _, _) = solve_fresh(tight(1_000_000), &fewer);
    let _ = on.solve(&p, &mut x);
    assert_eq!(on.solve(&fewer, &mut x).sweeps, cold_fewer.sweeps);
    // reset() forgets the multipliers.
    let _ = on.solve(&p, &mut x);
    on.reset();
    assert!(all_zero(on.multipliers()));
    assert_eq!(on.solve(&p, &mut x).sweeps, cold.sweeps);
}

#[test]
fn zero_rows_are_skipped() {
    // Rows 0 and 2 are all-zero (0 <= 1, 0 <= 0); row 1 is x1 <= -1.
    let with_zero = two_d(
        [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]],
        [1.0, -1.0, 0.0, -0.5],
        4,
        [2.0, 1.0],
    );
    let (report, x, beta) = solve_fresh(tight(10_000), &with_zero);
    assert_eq!(report.status, QpStatus::Solved);
    assert!(x.iter().all(|v| v.is_finite()) && beta.iter().all(|v| v.is_finite()));
    assert_eq!(beta[0], 0.0);
    assert_eq!(beta[2], 0.0);
    assert!(
        (x - SVector::<f64, 2>::new(-1.0, -0.5)).norm() < 1e-9,
        "{x:?}"
    );
    assert!(
        (beta[1] - 3.0).abs() < 1e-9 && (beta[3] - 1.5).abs() < 1e-9,
        "{beta:?}"
    );
    assert_eq!(report.active_rows, 0b1010);

    // A violated zero row (0 <= -1) cannot be satisfied by any x.
    let mut violated = with_zero;
    violated.c[2] = -1.0;
    let (report, x, beta) = solve_fresh(tight(10_000), &violated);
    assert_eq!(report.status, QpStatus::Infeasible);
    assert!(
        (x - SVector::<f64, 2>::new(-1.0, -0.5)).norm() < 1e-9,
        "{x:?}"
    );
    assert!(all_zero(&beta));

    // Only zero rows, satisfied: the fast path returns W^-1 b.
    let only_zero = two_d([[0.0; 2]; 4], [0.0, 1.0, 2.0, 3.0], 4, [2.0, 1.0]);
    let (report, x, _) = solve_fresh(tight(10_000), &only_zero);
    assert_eq!((report.status, report.sweeps), (QpStatus::Solved, 0));
    assert_eq!(x, SVector::<f64, 2>::new(2.0, 1.0));
}

#[test]
fn iteration_cap_is_reported() {
    // Two coupled active rows need several sweeps.
    let p = two_d(
        [[1.0, 1.0], [1.0, -0.5], [0.0; 2], [0.0; 2]],
        [-1.0, -1.0, 0.0, 0.0],
        2,
        [1.0, 1.0],
    );
    let (full, _, _) = solve_fresh(tight(10_000), &p);
    assert_eq!(full.status, QpStatus::Solved);
    assert!(full.sweeps > 3);

    let mut solver = Hildreth::<2, 4>::new(HildrethSettings {
        max_sweeps: 1,
        ..tight(1)
    });
    let mut x = SVector::<f64, 2>::from_element(f64::NAN);
    let report = solver.solve(&p, &mut x);
    assert_eq!(report.status, QpStatus::IterationCap);
    assert_eq!(report.sweeps, 1);
    assert!(x.iter().all(|v| v.is_finite()));
    assert!(all_zero(solver.multipliers()));
    // One sweep by hand: x_u = (1, 1), d = (-3, -1.5), P = [2 0.5; 0.5 1.25],
    // beta = (1.5, 0.6), x = x_u - A' beta = (-1.1, -0.2).
    assert!(
        (x - SVector::<f64, 2>::new(-1.1, -0.2)).norm() < 1e-12,
        "{x:?}"
    );
}

#[test]
fn unused_rows_are_ignored_even_if_garbage() {
    let clean = two_d(
        [[1.0, 1.0], [1.0, -0.5], [0.0; 2], [0.0; 2]],
        [-1.0, -1.0, 0.0, 0.0],
        2,
        [1.0, 1.0],
    );
    let mut dirty = clean;
    for j in 0..2 {
        dirty.a[(2, j)] = f64::NAN;
        dirty.a[(3, j)] = f64::INFINITY;
    }
    dirty.c[2] = f64::NAN;
    dirty.c[3] = f64::NEG_INFINITY;
    let (r_clean, x_clean, b_clean) = solve_fresh(tight(10_000), &clean);
    let (r_dirty, x_dirty, b_dirty) = solve_fresh(tight(10_000), &dirty);
    assert_eq!(r_clean.status, QpStatus::Solved);
    assert_eq!(r_clean, r_dirty);
    assert_eq!(x_clean, x_dirty);
    assert_eq!(b_clean, b_dirty);
    assert_eq!((b_dirty[2], b_dirty[3]), (0.0, 0.0));

    // Garbage inside a used row is reported.
    let mut used = dirty;
    used.rows = 3;
    let (report, x, _) = solve_fresh(tight(10_000), &used);
    assert_eq!(report.status, QpStatus::NonFinite);
    assert_eq!(x, SVector::<f64, 2>::zeros());

    // rows > M is treated as M.
    let mut all = clean;
    all.rows = usize::MAX;
    let mut exact = clean;
    exact.rows = 4;
    assert_eq!(
        solve_fresh(tight(10_000), &all).1,
        solve_fresh(tight(10_000), &exact).1
    );
}

#[test]
fn unconstrained_fast_path() {
    let p = two_d(
        [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0; 2]],
        [5.0, 5.0, 5.0, 0.0],
        3,
        [1.0, -2.0],
    );
    let (report, x, beta) = solve_fresh(HildrethSettings::default(), &p);
    assert_eq!(
        report,
        QpReport {
            status: QpStatus::Solved,
            sweeps: 0,
            active_rows: 0
        }
    );
    assert_eq!(x, SVector::<f64, 2>::new(1.0, -2.0));
    assert!(all_zero(&beta));
    // No rows at all.
    let mut none = p;
    none.rows = 0;
    assert_eq!(solve_fresh(HildrethSettings::default(), &none).0.sweeps, 0);
}

#[test]
fn bad_hessians_and_non_finite_data() {
    let good = two_d(
        [[1.0, 1.0], [1.0, -0.5], [0.0; 2], [0.0; 2]],
        [-1.0, -1.0, 0.0, 0.0],
        2,
        [1.0, 1.0],
    );
    type Spoil = fn(&mut QpProblem<2, 4>);
    let cases: [(Spoil, QpStatus); 6] = [
        (|p| p.w[(1, 1)] = -1.0, QpStatus::NotPositiveDefinite),
        (|p| p.w = SMatrix::zeros(), QpStatus::NotPositiveDefinite),
        (
            |p| p.w = SMatrix::from_element(1.0),
            QpStatus::NotPositiveDefinite,
        ),
        (|p| p.w[(0, 1)] = f64::NAN, QpStatus::NonFinite),
        (|p| p.b[0] = f64::INFINITY, QpStatus::NonFinite),
        (|p| p.c[1] = f64::NAN, QpStatus::NonFinite),
    ];
    for (spoil, expected) in cases {
        let mut solver = Hildreth::<2, 4>::default();
        let mut x = SVector::<f64, 2>::zeros();
        assert_eq!(solver.solve(&good, &mut x).status, QpStatus::Solved);
        assert!(!all_zero(solver.multipliers()));
        let mut bad = good;
        spoil(&mut bad);
        x.fill(9.0);
        let report = solver.solve(&bad, &mut x);
        assert_eq!(report.status, expected);
        assert_eq!(x, SVector::<f64, 2>::zeros());
        assert!(all_zero(solver.multipliers()));
    }
}

#[test]
fn settings_validation() {
    assert_eq!(HildrethSettings::default().validate(), Ok(()));
    let d = HildrethSettings::default();
    assert_eq!(
        (d.tolerance, d.max_sweeps, d.warm_start),
        (1e-7, 1000, true)
    );
    for bad in [0.0, -1e-9, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let s = HildrethSettings {
            tolerance: bad,
            ..d
        };
        assert!(matches!(
            s.validate(),
            Err(QpSettingsError::InvalidTolerance { .. })
        ));
        assert!(Hildreth::<2, 2>::try_new(s).is_err());
    }
    let s = HildrethSettings { max_sweeps: 0, ..d };
    assert_eq!(s.validate(), Err(QpSettingsError::ZeroMaxSweeps));
    for err in [
        QpSettingsError::ZeroMaxSweeps,
        QpSettingsError::InvalidTolerance { value: f64::NAN },
    ] {
        let text = err.to_string();
        assert!(!text.is_empty() && !text.contains('\n'), "{text}");
        let _: &dyn std::error::Error = &err;
    }
    assert_eq!(*Hildreth::<2, 2>::try_new(d).unwrap().settings(), d);
}

/// Random product-shape problems (feasible at `x = 0`) in the regime the
/// law runs in: a 1e-4 ridge, default settings, cold and then warm after a
/// small change of `b`. Many run out of sweeps (`cargo bench --bench
/// hildreth_sweeps` prints how many, and the sweep percentiles), but none is
/// ever called infeasible, non-finite or not positive definite, and the
/// answer is always finite.
#[test]
fn feasible_product_problems_are_never_called_infeasible() {
    let mut rng = SplitMix64::new(2024);
    for moderate in [false, true] {
        for _ in 0..300 {
            let mut p = random_product_problem::<4, 14>(&mut rng, 1e-4, 5);
            if moderate {
                // b = W x_t with |x_t| <= 2: x_u not far out along weak directions.
                p.b = p.w * SVector::<f64, 4>::from_fn(|_, _| rng.uniform(-2.0, 2.0));
            }
            let mut solver = Hildreth::<4, 14>::default();
            let mut x = SVector::<f64, 4>::zeros();
            let cold = solver.solve(&p, &mut x);
            let mut q = p;
            q.b *= 1.0 + 1e-3;
            let warm = solver.solve(&q, &mut x);
            for report in [cold, warm] {
                assert!(
                    matches!(report.status, QpStatus::Solved | QpStatus::IterationCap),
                    "feasible problem ended as {:?}: {p:?}",
                    report.status
                );
            }
            assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
        }
    }
}

// The sizes of the N-joint PD-optimal QP (`arm::ArmPdOptimal`): 2m gains and
// 2N + 2m rows, the product shape `[G; -G; -I]` with N rows of G.
proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The Panda's tip position: 6 gains, 7 joints, 20 rows.
    #[test]
    fn kkt_arm_shape_position_task_n6_m20(p in product_strategy::<6, 20>(7)) {
        let (report, x, beta) = solve_fresh(tight(KKT_SWEEPS), &p);
        assert_kkt(&p, &x, &beta, &report)?;
    }

    /// The Panda's tip pose: 12 gains, 7 joints, 26 rows.
    #[test]
    fn kkt_arm_shape_pose_task_n12_m26(p in product_strategy::<12, 26>(7)) {
        let (report, x, beta) = solve_fresh(tight(KKT_SWEEPS), &p);
        assert_kkt(&p, &x, &beta, &report)?;
    }

    /// A 7-joint joint-space task: 14 gains, 28 rows.
    #[test]
    fn kkt_arm_shape_joint_task_n14_m28(p in product_strategy::<14, 28>(7)) {
        let (report, x, beta) = solve_fresh(tight(KKT_SWEEPS), &p);
        assert_kkt(&p, &x, &beta, &report)?;
    }
}

/// Hildreth against the exhaustive active-set solution on the product shape
/// of the arm law at sizes small enough to enumerate: `N` gains and `j`
/// joints (`2 j + N` rows). Returns how many had active rows.
fn brute_force_product_batch<const N: usize, const M: usize>(
    rng: &mut SplitMix64,
    joints: usize,
    count: usize,
) -> usize {
    let mut constrained = 0;
    let mut solver = Hildreth::<N, M>::new(tight(2_000_000));
    for case in 0..count {
        let ridge = [3e-3, 1e-2, 1e-1][rng.below(3)];
        let p = random_product_problem::<N, M>(rng, ridge, joints);
        assert_eq!(p.rows, M);
        let expected = brute_force(&p).expect("feasible at x = 0 by construction");
        let mut x = SVector::<f64, N>::zeros();
        if case % 2 == 0 {
            solver.reset();
        }
        let report = solver.solve(&p, &mut x);
        assert_eq!(report.status, QpStatus::Solved, "case {case}: {p:?}");
        let err = (x - expected).norm();
        assert!(
            err <= 1e-5 * (1.0 + expected.norm()),
            "{N} gains case {case}: hildreth {x:?} vs brute force {expected:?} (err {err:e})"
        );
        if report.active_rows != 0 {
            constrained += 1;
        }
    }
    constrained
}

#[test]
fn arm_shaped_problems_match_brute_force_active_set_enumeration() {
    let mut rng = SplitMix64::new(0xA70F_5EED);
    // 2 joints × planar task (4 gains, 8 rows); 3 joints × 3-D position
    // (6 gains, 12 rows); 4 joints × 3-D position (6 gains, 14 rows).
    let constrained = brute_force_product_batch::<4, 8>(&mut rng, 2, 400)
        + brute_force_product_batch::<6, 12>(&mut rng, 3, 200)
        + brute_force_product_batch::<6, 14>(&mut rng, 4, 100);
    assert!(
        constrained > 300,
        "only {constrained} of 700 cases had active rows"
    );
}
