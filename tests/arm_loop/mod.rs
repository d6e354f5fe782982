//! The offline closed loop of the N-joint laws (`pointwise_core::arm`) on a
//! URDF arm, shared by `tests/panda_circle.rs` (what each law achieves) and
//! `benches/n_joint_laws.rs` (what one step costs, replayed on the states a
//! run visited): the controller at 1 kHz
//! with zero-order hold, the arm integrated by the core's
//! [`ArmPlant`] (RK4 at 0.1 ms on the chain's forward dynamics), every
//! torque checked against the bound.

#![allow(dead_code)]

use nalgebra::Vector3;
use pointwise_core::arm::{ArmLaw, ArmState, ArmTask, ArmTorqueLimits};
use pointwise_core::model::chain::{JointVector, SerialChain};
use pointwise_core::path::{Circle3, SpacePath};
use pointwise_core::plant::{ArmPlant, ArmPlantEffects, ArmPlantOptions};
use std::path::Path;
use std::time::{Duration, Instant};

/// Controller period (s).
pub const CONTROL_PERIOD_S: f64 = 1e-3;
/// RK4 steps per control period (0.1 ms each).
pub const PLANT_STEPS: usize = 10;
/// The Panda's published joint torque limits (N·m).
pub const PANDA_LIMITS_NM: [f64; 7] = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
/// A common Panda start posture (rad): elbow bent, hand pointing down.
pub const PANDA_READY_RAD: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// The Franka Panda from `config/robots/panda/panda.urdf`, tip
/// `panda_hand_tcp`, in gravity 9.81 m/s² along −z.
pub fn panda() -> SerialChain<7> {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/robots/panda/panda.urdf");
    pointwise_driver::urdf::load_arm(&urdf, Some("panda_hand_tcp"))
        .expect("the Panda URDF loads")
        .chain::<7>(Vector3::new(0.0, 0.0, -9.81))
        .expect("the Panda is a 7-joint chain")
}

/// The paper's circle placed in the Panda's workspace: radius 10 cm at
/// 0.5 m/s (one lap in 1.26 s), `laps` laps, in the plane tilted 30° from
/// the vertical y-z plane in front of the arm, starting at the tip of the
/// ready posture.
pub fn panda_circle(chain: &SerialChain<7>, laps: f64) -> Circle3 {
    let start = chain.tip_position(&JointVector::<7>::from(PANDA_READY_RAD));
    let tilt = 30f64.to_radians();
    let normal = Vector3::new(tilt.cos(), 0.0, tilt.sin());
    let start_direction = Vector3::new(0.0, 1.0, 0.0);
    Circle3::new(
        start - start_direction * 0.1,
        0.1,
        0.5,
        laps,
        normal,
        start_direction,
    )
    .expect("a valid circle")
}

/// What one closed-loop run gave.
#[derive(Debug, Clone)]
pub struct LoopFigures<const N: usize> {
    /// Largest task error over the run (the task's `error` measure).
    pub max_error: f64,
    /// Mean task error over the run.
    pub mean_error: f64,
    /// Largest task error after `settle_s`.
    pub settled_max_error: f64,
    /// Largest |τ_i| / τ_max,i over the run (<= 1 when the bound held).
    pub max_torque_ratio: f64,
    /// Control steps run (every one's torque was checked).
    pub steps: usize,
    /// The measured state at each control step k (t = k · 1 ms).
    pub visited: Vec<ArmState<N>>,
}

/// Runs `law` on `task` for `duration_s` from `start`: the law sees the
/// controller's `model`, the arm moves as `truth`; `desired(t)` is the
/// desired motion and `error(state, t)` the task error to measure. Panics
/// if any torque leaves `limits`.
#[allow(clippy::too_many_arguments)]
pub fn run<const N: usize, const M: usize, T: ArmTask<N, M>>(
    law: &mut impl ArmLaw<N, M>,
    task: &T,
    truth: &SerialChain<N>,
    model: &SerialChain<N>,
    limits: &ArmTorqueLimits<N>,
    start: ArmState<N>,
    duration_s: f64,
    settle_s: f64,
    desired: impl Fn(f64) -> T::Desired,
    error: impl Fn(&ArmState<N>, f64) -> f64,
) -> LoopFigures<N> {
    let steps = (duration_s / CONTROL_PERIOD_S).round() as usize;
    let mut figures = LoopFigures {
        max_error: 0.0,
        mean_error: 0.0,
        settled_max_error: 0.0,
        max_torque_ratio: 0.0,
        steps: 0,
        visited: Vec::with_capacity(steps + 1),
    };
    let mut plant = ArmPlant::new(
        *truth,
        ArmPlantOptions {
            step_s: CONTROL_PERIOD_S / PLANT_STEPS as f64,
            substeps: PLANT_STEPS as u32,
            effects: ArmPlantEffects::default(),
        },
        start,
    );
    let mut error_sum = 0.0;
    for k in 0..=steps {
        let t = k as f64 * CONTROL_PERIOD_S;
        let state = plant.measure();
        let e = error(&state, t);
        figures.max_error = figures.max_error.max(e);
        if t >= settle_s {
            figures.settled_max_error = figures.settled_max_error.max(e);
        }
        error_sum += e;
        figures.visited.push(state);
        let linearised = task.linearise(model, &state, &desired(t));
        let out = law.step(model, &state, &linearised);
        let tau = out.torque.nm();
        assert!(
            limits.contains(&tau),
            "step {k}: torque {tau} outside {:?}",
            limits.max_nm()
        );
        for i in 0..N {
            let ratio = tau[i].abs() / limits.max_nm()[i];
            figures.max_torque_ratio = figures.max_torque_ratio.max(ratio);
        }
        figures.steps += 1;
        plant.step(&out.torque);
    }
    figures.mean_error = error_sum / figures.steps as f64;
    figures
}

/// The tip's distance from a 3-D path's point at `t` (m).
pub fn tip_error<'a, const N: usize, P: SpacePath>(
    chain: &'a SerialChain<N>,
    path: &'a P,
) -> impl Fn(&ArmState<N>, f64) -> f64 + 'a {
    move |s: &ArmState<N>, t: f64| (chain.tip_position(&s.q) - path.sample(t).position).norm()
}

/// Times `law` stepping through the `visited` states `passes` times (reset
/// before each pass, so each pass warm-starts as the run did): the
/// wall-clock time of each control step, linearisation included, and the
/// QP sweeps of each.
pub fn replay_times<const N: usize, const M: usize, T: ArmTask<N, M>>(
    law: &mut impl ArmLaw<N, M>,
    task: &T,
    model: &SerialChain<N>,
    visited: &[ArmState<N>],
    desired: impl Fn(f64) -> T::Desired,
    passes: usize,
) -> (Vec<Duration>, Vec<u32>) {
    let mut times = Vec::with_capacity(visited.len() * passes);
    let mut sweeps = Vec::with_capacity(visited.len() * passes);
    for _ in 0..passes {
        law.reset();
        for (k, state) in visited.iter().enumerate() {
            let goal = desired(k as f64 * CONTROL_PERIOD_S);
            let began = Instant::now();
            let linearised = task.linearise(model, state, &goal);
            let out = law.step(model, state, &linearised);
            times.push(began.elapsed());
            sweeps.push(out.diagnostics.qp_iterations);
            std::hint::black_box(out);
        }
    }
    (times, sweeps)
}

/// p50, p99 and max of `times` (µs).
pub fn percentiles_us(times: &[Duration]) -> (f64, f64, f64) {
    let mut us: Vec<f64> = times.iter().map(|d| d.as_secs_f64() * 1e6).collect();
    us.sort_by(f64::total_cmp);
    let at = |p: f64| us[((us.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.99), us[us.len() - 1])
}
