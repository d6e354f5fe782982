//! The one offline problem on the paper's SCARA in closed form: its rollout
//! is the SCARA plant's, its gradient the objective's, and its optima
//! improve their start inside the torque bound.

use super::dense::{self, DenseProblem};
use super::*;
use crate::arm::{ArmState, ArmTorqueLimits};
use crate::model::chain::JointVector;
use crate::model::{Elbow, Joint2, JointState2, Scara, ScaraParams, Task2};
use crate::plant::{ArmPlant, PlantEffects, PlantOptions};
use nalgebra::DVector;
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

const LIMITS_NM: [f64; 2] = [4.0, 2.0];

fn limits() -> ArmTorqueLimits<2> {
    ArmTorqueLimits::new(LIMITS_NM).unwrap()
}

/// The paper's kind of start: the arm at rest with the tip at (480, 130) mm.
fn initial() -> JointState2 {
    JointState2 {
        q: model()
            .inverse_kinematics(&Task2::new(0.48, 0.13), Elbow::Positive)
            .unwrap(),
        qd: Joint2::zeros(),
    }
}

/// The SCARA's true plant as the N-joint plant over its closed form.
fn plant(effects: PlantEffects) -> ArmPlant<2, Scara> {
    ArmPlant::new(model(), options(effects).into(), initial().into())
}

/// A short run of the paper's kind: a circle of radius 30 mm about
/// (450, 130) mm at 190.2 mm/s from (480, 130) mm.
fn circle(steps: usize) -> Vec<[f64; 3]> {
    let (cx, cy, r, w) = (0.45, 0.13, 0.03, 0.1902 / 0.03);
    (0..=steps)
        .map(|k| {
            let a = w * k as f64 * 1e-3;
            [cx + r * a.cos(), cy + r * a.sin(), 0.0]
        })
        .collect()
}

fn circle_problem(steps: usize, effects: PlantEffects) -> ArmOfflineProblem<2, Scara> {
    let s = initial();
    ArmOfflineProblem::new(
        plant(effects),
        limits(),
        [f64::INFINITY; 2],
        ArmState { q: s.q, qd: s.qd },
        circle(steps),
        true,
    )
    .unwrap()
}

/// Torques that roughly follow the circle: a fixed-gain joint PD on the
/// inverse kinematics of the path, clipped (a cheap, non-optimal start).
fn pd_start(steps: usize) -> Vec<JointVector<2>> {
    let m = model();
    let desired = circle(steps);
    let mut plant = ArmPlant::new(m, options(PlantEffects::default()).into(), initial().into());
    let bound = crate::law::TorqueLimits::new(LIMITS_NM).unwrap();
    let mut out = Vec::new();
    for x in &desired[1..] {
        let s = plant.true_state();
        let q = m
            .inverse_kinematics(&Task2::new(x[0], x[1]), Elbow::Positive)
            .unwrap();
        let (tau, _, _) = bound.bound(&((q - s.q) * 400.0 - s.qd * 20.0));
        out.push(tau.nm());
        plant.step(&tau.into());
    }
    out
}

fn dense(torques: &[JointVector<2>]) -> Vec<DVector<f64>> {
    torques
        .iter()
        .map(|t| DVector::from_column_slice(t.as_slice()))
        .collect()
}

#[test]
fn the_rollout_is_the_scara_plants_bit_for_bit() {
    let effects = PlantEffects {
        viscous_friction_nm_s_rad: [0.1, 0.05],
        coulomb_friction_nm: [0.02, 0.01],
        ..PlantEffects::default()
    };
    let problem = circle_problem(50, effects);
    let torques = pd_start(50);
    let states = problem.rollout(&dense(&torques));
    let mut plant = plant(effects);
    let bound = crate::law::TorqueLimits::new(LIMITS_NM).unwrap();
    for (k, tau) in torques.iter().enumerate() {
        let s = plant.true_state();
        assert_eq!(states[k].as_slice(), &[s.q[0], s.q[1], s.qd[0], s.qd[1]]);
        plant.step(&bound.bound(tau).0.into());
    }
}

#[test]
fn the_closed_forms_tangent_matches_central_differences() {
    let effects = PlantEffects {
        viscous_friction_nm_s_rad: [0.1, 0.05],
        ..PlantEffects::default()
    };
    let p = circle_problem(1, effects);
    let x = DVector::from_row_slice(&[0.3, 1.2, 2.0, -3.0]);
    let u = DVector::from_row_slice(&[1.5, -0.7]);
    let (a, b) = p.linearise(&x, &u);
    let h = 1e-4;
    for j in 0..4 {
        let (mut plus, mut minus) = (x.clone(), x.clone());
        plus[j] += h;
        minus[j] -= h;
        let column = (p.step(&plus, &u) - p.step(&minus, &u)) / (2.0 * h);
        let err = (column - a.column(j)).amax();
        assert!(
            err < 1e-7 * (1.0 + a.column(j).amax()),
            "A column {j}: {err}"
        );
    }
    for j in 0..2 {
        let (mut plus, mut minus) = (u.clone(), u.clone());
        plus[j] += h;
        minus[j] -= h;
        let column = (p.step(&x, &plus) - p.step(&x, &minus)) / (2.0 * h);
        let err = (column - b.column(j)).amax();
        assert!(
            err < 1e-9 * (1.0 + b.column(j).amax()),
            "B column {j}: {err}"
        );
    }
}

#[test]
fn the_adjoint_gradient_matches_finite_differences_of_the_objective() {
    let problem = circle_problem(120, PlantEffects::default());
    let torques = dense(&pd_start(120));
    let states = problem.rollout(&torques);
    let mut lin = Vec::new();
    dense::linearise_all(&problem, &states, &torques, &mut lin);
    for cost in [
        SampleCost::SmoothedError { smoothing_mm: 0.01 },
        SampleCost::PowerError {
            power: 8,
            scale_mm: 5.0,
        },
    ] {
        let gradient = dense::adjoint_gradient(&problem, &cost, &states, &lin);
        let scale = gradient.iter().map(|g| g.amax()).fold(0.0, f64::max);
        assert!(scale > 0.0);
        for &k in &[0usize, 7, 40, 119] {
            for i in 0..2 {
                // Small enough for the O(h²) error, large enough that the
                // rollouts' rounding (1e-16 rad) stays far below h's effect.
                let h = 1e-4;
                let (mut plus, mut minus) = (torques.clone(), torques.clone());
                plus[k][i] += h;
                minus[k][i] -= h;
                let f = |t: &[DVector<f64>]| problem.mean_cost(&cost, &problem.rollout(t));
                let fd = (f(&plus) - f(&minus)) / (2.0 * h);
                let err = (fd - gradient[k][i]).abs();
                assert!(
                    err <= 1e-6 * scale + 1e-6 * gradient[k][i].abs(),
                    "{cost:?} step {k} joint {i}: adjoint {} fd {fd}",
                    gradient[k][i]
                );
            }
        }
    }
}

#[test]
fn the_mean_optimum_improves_its_start_and_is_a_box_kkt_point() {
    let problem = circle_problem(150, PlantEffects::default());
    let start = pd_start(150);
    let before = problem.tip_errors_mm(&start);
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
        solution.mean_tip_error_mm() < mean_before,
        "{} >= {mean_before}",
        solution.mean_tip_error_mm()
    );
    for t in &solution.torques {
        for (v, m) in t.nm().iter().zip(LIMITS_NM) {
            assert!(v.abs() <= m);
        }
    }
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
    let start = pd_start(150);
    let before = problem
        .tip_errors_mm(&start)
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
    assert!(solution.max_tip_error_mm() < before);
    for stage in &solution.stages {
        assert!(stage.end_figure_mm <= stage.start_figure_mm);
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let problem = circle_problem(10, PlantEffects::default());
    let start = vec![JointVector::<2>::zeros(); 10];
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
    let s = initial();
    let new = |desired: Vec<[f64; 3]>| {
        let state = ArmState { q: s.q, qd: s.qd };
        ArmOfflineProblem::new(
            plant(PlantEffects::default()),
            limits(),
            [f64::INFINITY; 2],
            state,
            desired,
            true,
        )
    };
    assert_eq!(new(vec![[0.0; 3]]).unwrap_err(), OfflineError::EmptyRun);
    assert_eq!(
        new(vec![[0.0; 3], [f64::INFINITY, 0.0, 0.0]]).unwrap_err(),
        OfflineError::NonFiniteDesired { step: 1 }
    );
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
        let start: Vec<JointVector<2>> =
            raw.iter().map(|&(a, b)| JointVector::<2>::new(a, b)).collect();
        let settings = OfflineSettings { max_iterations_per_stage: 5, ..OfflineSettings::default() };
        let solution = problem.solve(objective, &settings, &start, |_, _| {}).unwrap();
        prop_assert_eq!(solution.torques.len(), 30);
        for t in &solution.torques {
            for (v, m) in t.nm().iter().zip(LIMITS_NM) {
                prop_assert!(v.is_finite() && v.abs() <= m);
            }
        }
    }
}
