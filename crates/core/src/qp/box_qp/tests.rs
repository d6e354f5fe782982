//! Unit tests of the projected Newton box-QP solver: KKT conditions on random
//! problems, a brute-force comparison over every active set on small ones,
//! warm starts, the iteration cap and every failure outcome.

use super::*;
use proptest::prelude::*;

/// A random SPD matrix `R' R + mu I` from entries in [-1, 1], with a spread
/// of scales so that some problems are ill-conditioned.
fn spd<const N: usize>(entries: &[f64], mu: f64) -> SMatrix<f64, N, N> {
    let r = SMatrix::<f64, N, N>::from_iterator(entries.iter().copied().take(N * N));
    r.transpose() * r + SMatrix::<f64, N, N>::identity() * mu
}

fn problem<const N: usize>(v: &[f64], mu: f64) -> BoxQp<N> {
    let h = spd::<N>(v, mu);
    let g = SVector::<f64, N>::from_iterator(v[N * N..].iter().map(|x| 3.0 * x));
    let lower = SVector::<f64, N>::from_iterator(v[N * N + N..].iter().map(|x| -0.2 - x.abs()));
    let upper = SVector::<f64, N>::from_iterator(v[N * N + 2 * N..].iter().map(|x| 0.1 + x.abs()));
    BoxQp { h, g, lower, upper }
}

/// The KKT conditions of a box QP, with a tolerance scaled to the data.
fn assert_kkt<const N: usize>(p: &BoxQp<N>, z: &SVector<f64, N>) -> Result<(), TestCaseError> {
    let q = p.h * z + p.g;
    let tol = 1e-7 * (1.0 + p.g.amax() + (p.h * z).amax());
    for i in 0..N {
        prop_assert!(
            z[i] >= p.lower[i] && z[i] <= p.upper[i],
            "z[{i}] = {} outside",
            z[i]
        );
        if z[i] <= p.lower[i] {
            prop_assert!(q[i] >= -tol, "gradient {} at the lower bound of {i}", q[i]);
        } else if z[i] >= p.upper[i] {
            prop_assert!(q[i] <= tol, "gradient {} at the upper bound of {i}", q[i]);
        } else {
            prop_assert!(q[i].abs() <= tol, "gradient {} at free {i}", q[i]);
        }
    }
    Ok(())
}

/// The optimum by enumeration: every variable at its lower bound, its upper
/// bound or free (3^N active sets), the free ones from the reduced linear
/// system; the best feasible candidate is the unique optimum.
fn brute_force<const N: usize>(p: &BoxQp<N>) -> SVector<f64, N> {
    let mut best: Option<(f64, SVector<f64, N>)> = None;
    for code in 0..3usize.pow(N as u32) {
        let mut state = [0usize; 8];
        let mut c = code;
        for s in state.iter_mut().take(N) {
            *s = c % 3;
            c /= 3;
        }
        let mut z = SVector::<f64, N>::zeros();
        let mut m = p.h;
        let mut rhs = -p.g;
        for i in 0..N {
            if state[i] != 2 {
                z[i] = if state[i] == 0 {
                    p.lower[i]
                } else {
                    p.upper[i]
                };
            }
        }
        for i in 0..N {
            if state[i] == 2 {
                for j in 0..N {
                    if state[j] != 2 {
                        rhs[i] -= p.h[(i, j)] * z[j];
                    }
                }
            } else {
                for j in 0..N {
                    m[(i, j)] = 0.0;
                    m[(j, i)] = 0.0;
                }
                m[(i, i)] = 1.0;
                rhs[i] = z[i];
            }
        }
        let Some(chol) = m.cholesky() else { continue };
        let sol = chol.solve(&rhs);
        let feasible = (0..N).all(|i| sol[i] >= p.lower[i] - 1e-12 && sol[i] <= p.upper[i] + 1e-12);
        if feasible {
            let f = p.objective(&sol);
            if best.as_ref().is_none_or(|(b, _)| f < *b) {
                best = Some((f, sol));
            }
        }
    }
    best.expect("a box QP always has a feasible candidate").1
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn answers_satisfy_the_kkt_conditions(v in proptest::collection::vec(-1.0..1.0f64, 24 * 24 + 72), mu in prop_oneof![Just(1e-3), Just(0.1), Just(10.0)]) {
        let p = problem::<24>(&v, mu);
        let mut z = SVector::<f64, 24>::zeros();
        let r = ProjectedNewton::new(BoxQpSettings { tolerance: 1e-10, max_iterations: 100 }).solve(&p, &mut z);
        prop_assert_eq!(r.status, BoxQpStatus::Solved);
        assert_kkt(&p, &z)?;
    }

    #[test]
    fn small_problems_match_the_brute_force_optimum(v in proptest::collection::vec(-1.0..1.0f64, 16 + 12), mu in prop_oneof![Just(1e-2), Just(1.0)]) {
        let p = problem::<4>(&v, mu);
        let mut z = SVector::<f64, 4>::zeros();
        let r = ProjectedNewton::new(BoxQpSettings { tolerance: 1e-12, max_iterations: 100 }).solve(&p, &mut z);
        prop_assert_eq!(r.status, BoxQpStatus::Solved);
        let best = brute_force(&p);
        let scale = 1.0 + best.amax();
        prop_assert!((z - best).amax() <= 1e-7 * scale, "{z} vs {best}");
        prop_assert!(p.objective(&z) <= p.objective(&best) + 1e-12 * (1.0 + p.objective(&best).abs()));
    }

    /// Any start, finite or not: the answer is finite and inside the box.
    #[test]
    fn every_answer_is_inside_the_box(v in proptest::collection::vec(-1.0..1.0f64, 36 + 18), start in proptest::collection::vec(prop_oneof![-1e3..1e3f64, Just(f64::NAN), Just(f64::INFINITY)], 6), cap in 1u32..4) {
        let p = problem::<6>(&v, 1e-4);
        let mut z = SVector::<f64, 6>::from_iterator(start);
        let r = ProjectedNewton::new(BoxQpSettings { tolerance: 1e-12, max_iterations: cap }).solve(&p, &mut z);
        prop_assert!(matches!(r.status, BoxQpStatus::Solved | BoxQpStatus::IterationCap));
        for i in 0..6 {
            prop_assert!(z[i].is_finite() && z[i] >= p.lower[i] && z[i] <= p.upper[i]);
        }
    }
}

#[test]
fn the_unconstrained_minimiser_inside_the_box_is_one_newton_step() {
    let p = BoxQp::<2> {
        h: SMatrix::<f64, 2, 2>::new(2.0, 0.5, 0.5, 1.0),
        g: SVector::<f64, 2>::new(-0.1, 0.2),
        lower: SVector::<f64, 2>::repeat(-1.0),
        upper: SVector::<f64, 2>::repeat(1.0),
    };
    let mut z = SVector::<f64, 2>::zeros();
    let r = ProjectedNewton::new(BoxQpSettings::default()).solve(&p, &mut z);
    assert_eq!(
        (r.status, r.iterations, r.at_bound),
        (BoxQpStatus::Solved, 1, 0)
    );
    let exact = p.h.try_inverse().unwrap() * -p.g;
    assert!((z - exact).amax() < 1e-15);
}

#[test]
fn a_warm_start_at_the_answer_takes_no_iteration() {
    let v: Vec<f64> = (0..24 * 24 + 72)
        .map(|i| ((i * 7919) % 200) as f64 / 100.0 - 1.0)
        .collect();
    let p = problem::<24>(&v, 0.1);
    let solver = ProjectedNewton::new(BoxQpSettings::default());
    let mut z = SVector::<f64, 24>::zeros();
    let cold = solver.solve(&p, &mut z);
    assert_eq!(cold.status, BoxQpStatus::Solved);
    assert!(cold.iterations >= 2 && cold.at_bound != 0, "{cold:?}");
    let warm = solver.solve(&p, &mut z);
    assert_eq!((warm.status, warm.iterations), (BoxQpStatus::Solved, 0));
}

#[test]
fn the_iteration_cap_returns_a_feasible_iterate_no_worse_than_the_start() {
    let v: Vec<f64> = (0..24 * 24 + 72)
        .map(|i| ((i * 104_729) % 200) as f64 / 100.0 - 1.0)
        .collect();
    let p = problem::<24>(&v, 1e-3);
    let start = SVector::<f64, 24>::repeat(0.05);
    let mut z = start;
    let r = ProjectedNewton::new(BoxQpSettings {
        tolerance: 1e-12,
        max_iterations: 1,
    })
    .solve(&p, &mut z);
    assert_eq!((r.status, r.iterations), (BoxQpStatus::IterationCap, 1));
    assert!(p.objective(&z) < p.objective(&p.project(&start)));
    assert_eq!(p.project(&z), z);
}

#[test]
fn bad_data_gives_non_finite_and_the_projected_start() {
    let good = BoxQp::<2> {
        h: SMatrix::<f64, 2, 2>::identity(),
        g: SVector::<f64, 2>::new(1.0, -1.0),
        lower: SVector::<f64, 2>::repeat(-1.0),
        upper: SVector::<f64, 2>::repeat(1.0),
    };
    let solver = ProjectedNewton::new(BoxQpSettings::default());
    let mut nan_g = good;
    nan_g.g[1] = f64::NAN;
    let mut crossed = good;
    crossed.lower[0] = 2.0;
    for p in [nan_g, crossed] {
        let mut z = SVector::<f64, 2>::new(5.0, f64::NAN);
        let r = solver.solve(&p, &mut z);
        assert_eq!(r.status, BoxQpStatus::NonFinite);
        assert!(z.iter().all(|v| v.is_finite()));
    }
    let mut z = SVector::<f64, 2>::new(5.0, f64::NAN);
    let _ = solver.solve(&nan_g, &mut z);
    assert_eq!(z, SVector::<f64, 2>::new(1.0, 0.0));
    let mut indefinite = good;
    indefinite.h[(1, 1)] = -1.0;
    let mut z = SVector::<f64, 2>::zeros();
    let r = solver.solve(&indefinite, &mut z);
    assert_eq!(r.status, BoxQpStatus::NotPositiveDefinite);
    assert!(good.project(&z) == z);
}

#[test]
fn bad_settings_name_their_field() {
    let s = BoxQpSettings {
        tolerance: 0.0,
        ..BoxQpSettings::default()
    };
    assert_eq!(s.validate().unwrap_err().field, "tolerance");
    let s = BoxQpSettings {
        max_iterations: 0,
        ..BoxQpSettings::default()
    };
    assert_eq!(s.validate().unwrap_err().field, "max_iterations");
}
