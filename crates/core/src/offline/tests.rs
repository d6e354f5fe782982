use super::ddp::box_qp_2;
use super::*;
use crate::model::{Mat2, ScaraParams};
use crate::plant::{Plant, PlantEffects};
use proptest::prelude::*;

fn options(effects: PlantEffects) -> PlantOptions {
    PlantOptions {
        step_s: 1e-4,
        substeps: 10,
        effects,
    }
}

fn model() -> Scara {
    Scara::new(ScaraParams::PAPER).unwrap()
}

fn limits() -> TorqueLimits {
    TorqueLimits::new([4.0, 2.0]).unwrap()
}

/// A short run of the paper's kind: a circle of radius 30 mm about
/// (450, 130) mm at 190.2 mm/s from (480, 130) mm, the arm at rest there.
fn circle_problem(steps: usize, effects: PlantEffects) -> OfflineProblem {
    let m = model();
    let (cx, cy, r, w) = (0.45, 0.13, 0.03, 0.1902 / 0.03);
    let desired = (0..=steps)
        .map(|k| {
            let a = w * k as f64 * 1e-3;
            Task2::new(cx + r * a.cos(), cy + r * a.sin())
        })
        .collect();
    let q = m
        .inverse_kinematics(&Task2::new(0.48, 0.13), crate::model::Elbow::Positive)
        .unwrap();
    let initial = JointState2 {
        q,
        qd: Joint2::zeros(),
    };
    OfflineProblem::new(m, options(effects), limits(), initial, desired).unwrap()
}

/// Torques that roughly follow the circle: a fixed-gain joint PD on the
/// inverse kinematics of the path, clipped (a cheap, non-optimal start).
fn pd_start(problem: &OfflineProblem) -> Vec<Joint2> {
    let m = model();
    let mut map = problem.period_map();
    let mut s = problem.initial;
    let mut out = Vec::new();
    for k in 0..problem.steps() {
        let qd = m
            .inverse_kinematics(&problem.desired[k + 1], crate::model::Elbow::Positive)
            .unwrap();
        let tau = (qd - s.q) * 400.0 - s.qd * 20.0;
        let tau = problem.limits.clamp(&tau).0;
        out.push(tau);
        s = map.step(&s, &tau);
    }
    out
}

#[test]
fn the_period_map_is_the_plants_step() {
    let effects = PlantEffects {
        viscous_friction_nm_s_rad: [0.1, 0.05],
        coulomb_friction_nm: [0.02, 0.01],
        ..PlantEffects::default()
    };
    let problem = circle_problem(50, effects);
    let torques = pd_start(&problem);
    let states = problem.rollout(&torques);
    let mut plant = Plant::new(model(), options(effects), problem.initial);
    for (k, tau) in torques.iter().enumerate() {
        assert_eq!(plant.true_state(), states[k]);
        plant.step(&limits().bound(tau).0);
    }
    assert_eq!(plant.true_state(), states[torques.len()]);
}

#[test]
fn the_linearisation_matches_central_differences_of_the_plant() {
    let effects = PlantEffects {
        viscous_friction_nm_s_rad: [0.1, 0.05],
        ..PlantEffects::default()
    };
    let problem = circle_problem(1, effects);
    let mut map = problem.period_map();
    let s = JointState2 {
        q: Joint2::new(0.3, 1.2),
        qd: Joint2::new(2.0, -3.0),
    };
    let tau = Joint2::new(1.5, -0.7);
    let (a, b) = map.linearise(&s, &tau);
    let h = 1e-4;
    for j in 0..4 {
        let mut plus = dynamics::to_vector(&s);
        let mut minus = plus;
        plus[j] += h;
        minus[j] -= h;
        let fd = (dynamics::to_vector(&map.step(&dynamics::from_vector(&plus), &tau))
            - dynamics::to_vector(&map.step(&dynamics::from_vector(&minus), &tau)))
            / (2.0 * h);
        let err = (fd - a.column(j)).amax();
        assert!(err < 1e-7 * (1.0 + a.column(j).amax()), "column {j}: {err}");
    }
    for j in 0..2 {
        let mut tp = tau;
        let mut tm = tau;
        tp[j] += h;
        tm[j] -= h;
        let fd = (dynamics::to_vector(&map.step(&s, &tp))
            - dynamics::to_vector(&map.step(&s, &tm)))
            / (2.0 * h);
        let err = (fd - b.column(j)).amax();
        assert!(
            err < 1e-9 * (1.0 + b.column(j).amax()),
            "torque column {j}: {err}"
        );
    }
}

#[test]
fn the_adjoint_gradient_matches_finite_differences_of_the_objective() {
    let problem = circle_problem(120, PlantEffects::default());
    let torques = pd_start(&problem);
    for cost in [
        SampleCost::SmoothedError { smoothing_mm: 0.01 },
        SampleCost::PowerError {
            power: 8,
            scale_mm: 5.0,
        },
    ] {
        let (value, gradient) = problem.gradient(&cost, &torques);
        let scale = gradient.iter().map(|g| g.amax()).fold(0.0, f64::max);
        assert!(scale > 0.0);
        for &k in &[0usize, 7, 40, 119] {
            for i in 0..2 {
                // Small enough for the O(h²) error, large enough that the
                // rollouts' rounding (1e-16 rad) stays far below h's effect.
                let h = 1e-4;
                let mut plus = torques.clone();
                let mut minus = torques.clone();
                plus[k][i] += h;
                minus[k][i] -= h;
                let f = |t: &[Joint2]| problem.mean_cost(&cost, &problem.rollout(t));
                let fd = (f(&plus) - f(&minus)) / (2.0 * h);
                let err = (fd - gradient[k][i]).abs();
                assert!(
                    err <= 1e-6 * scale + 1e-6 * gradient[k][i].abs(),
                    "{cost:?} step {k} joint {i}: adjoint {} fd {fd} (value {value})",
                    gradient[k][i]
                );
            }
        }
    }
}

#[test]
fn the_mean_optimum_improves_its_start_and_is_a_box_kkt_point() {
    let problem = circle_problem(150, PlantEffects::default());
    let start = pd_start(&problem);
    let before = problem.path_errors_mm(&start);
    let solution = problem
        .solve(
            Objective::MeanPathError,
            &OfflineSettings::default(),
            &start,
            |_, _| {},
        )
        .unwrap();
    let mean_before = before.iter().sum::<f64>() / before.len() as f64;
    assert!(
        solution.mean_path_error_mm() < mean_before,
        "{} >= {mean_before}",
        solution.mean_path_error_mm()
    );
    // Every torque inside the bound.
    for t in &solution.torques {
        assert!(limits().contains(&t.nm()));
    }
    // Box KKT: the projected gradient vanishes next to the start's gradient.
    assert!(
        solution.projected_gradient_max <= 1e-3 * solution.gradient_max,
        "projected gradient {} against the gradient {}",
        solution.projected_gradient_max,
        solution.gradient_max
    );
}

#[test]
fn the_max_optimum_lowers_the_largest_error() {
    let problem = circle_problem(150, PlantEffects::default());
    let start = pd_start(&problem);
    let before = problem
        .path_errors_mm(&start)
        .into_iter()
        .fold(0.0, f64::max);
    let solution = problem
        .solve(
            Objective::MaxPathError,
            &OfflineSettings::default(),
            &start,
            |_, _| {},
        )
        .unwrap();
    assert!(solution.max_path_error_mm() < before);
    for stage in &solution.stages {
        assert!(stage.end_figure_mm <= stage.start_figure_mm);
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let problem = circle_problem(10, PlantEffects::default());
    let start = vec![Joint2::zeros(); 10];
    let settings = OfflineSettings::default();
    assert_eq!(
        problem
            .solve(Objective::MeanPathError, &settings, &start[..9], |_, _| {})
            .unwrap_err(),
        OfflineError::StartLength {
            expected: 10,
            given: 9
        }
    );
    let mut nan = start.clone();
    nan[3][1] = f64::NAN;
    assert_eq!(
        problem
            .solve(Objective::MeanPathError, &settings, &nan, |_, _| {})
            .unwrap_err(),
        OfflineError::NonFiniteStart { step: 3 }
    );
    let bad = OfflineSettings {
        relative_tolerance: f64::NAN,
        ..settings
    };
    assert!(matches!(
        problem.solve(Objective::MaxPathError, &bad, &start, |_, _| {}),
        Err(OfflineError::Settings(e)) if e.field == "relative_tolerance"
    ));
    let bad = OfflineSettings {
        kkt_tolerance: 0.0,
        ..settings
    };
    assert!(matches!(
        problem.solve(Objective::MeanPathError, &bad, &start, |_, _| {}),
        Err(OfflineError::Settings(e)) if e.field == "kkt_tolerance"
    ));
    let m = model();
    let o = options(PlantEffects::default());
    assert_eq!(
        OfflineProblem::new(m, o, limits(), problem.initial, vec![Task2::zeros()]).unwrap_err(),
        OfflineError::EmptyRun
    );
    assert_eq!(
        OfflineProblem::new(
            m,
            o,
            limits(),
            problem.initial,
            vec![Task2::zeros(), Task2::new(f64::INFINITY, 0.0)]
        )
        .unwrap_err(),
        OfflineError::NonFiniteDesired { step: 1 }
    );
}

#[test]
fn the_two_variable_box_qp_matches_brute_force() {
    let h = Mat2::new(2.0, 0.9, 0.9, 1.0);
    let lo = Joint2::new(-1.0, -0.5);
    let hi = Joint2::new(0.3, 2.0);
    for g in [
        Joint2::new(0.1, 0.1),
        Joint2::new(-5.0, 1.0),
        Joint2::new(3.0, -4.0),
        Joint2::new(-1.0, -9.0),
    ] {
        let (d, _) = box_qp_2(&h, &g, &lo, &hi);
        let f = |d: &Joint2| 0.5 * d.dot(&(h * d)) + g.dot(d);
        let mut best = f64::INFINITY;
        for i in 0..=400 {
            for j in 0..=400 {
                let x = Joint2::new(
                    lo[0] + (hi[0] - lo[0]) * i as f64 / 400.0,
                    lo[1] + (hi[1] - lo[1]) * j as f64 / 400.0,
                );
                best = best.min(f(&x));
            }
        }
        assert!(f(&d) <= best + 1e-12, "g = {g:?}");
        assert!((0..2).all(|i| d[i] >= lo[i] && d[i] <= hi[i]));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// Whatever the start torques (even far outside the bound), the solution's
    /// torques are finite and inside the bound.
    #[test]
    fn solutions_are_always_inside_the_bound(
        raw in proptest::collection::vec((-50.0f64..50.0, -50.0f64..50.0), 30),
        objective in prop_oneof![Just(Objective::MeanPathError), Just(Objective::MaxPathError)],
    ) {
        let problem = circle_problem(30, PlantEffects::default());
        let start: Vec<Joint2> = raw.iter().map(|&(a, b)| Joint2::new(a, b)).collect();
        let settings = OfflineSettings { max_iterations_per_stage: 5, ..OfflineSettings::default() };
        let solution = problem.solve(objective, &settings, &start, |_, _| {}).unwrap();
        prop_assert_eq!(solution.torques.len(), 30);
        for t in &solution.torques {
            prop_assert!(limits().contains(&t.nm()));
        }
    }
}
