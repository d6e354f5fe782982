//! Seeded random QP families shared by the unit tests (`tests.rs`) and the
//! sweep-statistics bench (`benches/hildreth_sweeps.rs`), so both measure
//! the same problems. The including module brings `QpProblem`, `SMatrix`,
//! `SVector` and `SplitMix64` into scope.

use super::{QpProblem, SMatrix, SVector, SplitMix64};

/// `W = E'E + ridge * trace(E'E) * I`.
pub fn ridge_hessian<const N: usize>(e: &SMatrix<f64, N, N>, ridge: f64) -> SMatrix<f64, N, N> {
    let ete = e.tr_mul(e);
    let trace = ete.trace().max(1e-6);
    ete + SMatrix::<f64, N, N>::identity() * (ridge * trace)
}

/// The product shape `[G; -G; -I] x <= [t - r; t + r; 0]` with `j` rows of
/// `G` and `r = t * u`; feasible at `x = 0` when `|u| < 1`. Rows after
/// `2 j + N` are NaN (the solver ignores them).
pub fn product_problem<const N: usize, const M: usize>(
    e: &SMatrix<f64, N, N>,
    ridge: f64,
    b: &SVector<f64, N>,
    g: &[f64],
    t: &[f64],
    u: &[f64],
    j: usize,
) -> QpProblem<N, M> {
    let mut a = SMatrix::<f64, M, N>::from_element(f64::NAN);
    let mut c = SVector::<f64, M>::from_element(f64::NAN);
    for k in 0..j {
        let r = t[k] * u[k];
        for col in 0..N {
            let gk = g[k * N + col];
            a[(k, col)] = gk;
            a[(j + k, col)] = -gk;
        }
        c[k] = t[k] - r;
        c[j + k] = t[k] + r;
    }
    for i in 0..N {
        for col in 0..N {
            a[(2 * j + i, col)] = if i == col { -1.0 } else { 0.0 };
        }
        c[2 * j + i] = 0.0;
    }
    QpProblem {
        w: ridge_hessian(e, ridge),
        b: *b,
        a,
        c,
        rows: 2 * j + N,
    }
}

pub fn random_product_problem<const N: usize, const M: usize>(
    rng: &mut SplitMix64,
    ridge: f64,
    j: usize,
) -> QpProblem<N, M> {
    let e = SMatrix::<f64, N, N>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
    let b = SVector::<f64, N>::from_fn(|_, _| rng.uniform(-5.0, 5.0));
    let g: Vec<f64> = (0..j * N).map(|_| rng.uniform(-2.0, 2.0)).collect();
    let t: Vec<f64> = (0..j).map(|_| rng.uniform(0.1, 2.0)).collect();
    let u: Vec<f64> = (0..j).map(|_| rng.uniform(-0.95, 0.95)).collect();
    product_problem(&e, ridge, &b, &g, &t, &u, j)
}

pub fn infeasible_pair_problem(rng: &mut SplitMix64, ridge: f64) -> QpProblem<3, 6> {
    let e = SMatrix::<f64, 3, 3>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
    let mut a = SMatrix::<f64, 6, 3>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
    let mut c = SVector::<f64, 6>::from_element(1.0);
    let pair = SVector::<f64, 3>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
    a.set_row(1, &pair.transpose());
    a.set_row(4, &(-pair).transpose());
    c[1] = -rng.uniform(0.01, 2.0);
    c[4] = -rng.uniform(0.01, 2.0);
    QpProblem {
        w: ridge_hessian(&e, ridge),
        b: SVector::from_fn(|_, _| rng.uniform(-5.0, 5.0)),
        a,
        c,
        rows: 6,
    }
}

pub fn infeasible_product_problem(rng: &mut SplitMix64, ridge: f64) -> QpProblem<4, 14> {
    let mut p = random_product_problem::<4, 14>(rng, ridge, 5);
    for col in 0..4 {
        let g = rng.uniform(0.1, 2.0);
        p.a[(0, col)] = g;
        p.a[(5, col)] = -g;
    }
    let t = p.c[0].min(p.c[5]).max(0.1);
    let r = t * rng.uniform(1.01, 2.0);
    p.c[0] = t - r;
    p.c[5] = t + r;
    p
}
