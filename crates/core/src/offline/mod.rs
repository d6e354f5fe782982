//! The offline optimal-control bound: the torques that minimise the mean (or
//! the max) path error of a whole run, with the exact plant, as a reference
//! for what any controller can reach on a scenario.
//!
//! **Problem.** Torques tau_0 … tau_{N-1}, each held over one control period
//! (zero-order hold) and boxed by the torque bound; the state s_k of the arm
//! at t_k follows the plant's own RK4 period map ([`PeriodMap`], the real
//! [`Plant`](crate::plant::Plant) code) from the scenario's initial state;
//! the path error of sample k is |x_d(t_k) − x(q_k)| (the summary's
//! definition), k = 0..=N.
//!
//! **Objectives.** [`Objective::MeanPathError`] minimises the mean of
//! sqrt(|e|² + ε²) (mm) with ε continued 0.05 → 0.005 → 0.0005 mm.
//! [`Objective::MaxPathError`] minimises the mean of (|e|/s)^(2p), the 2p-norm
//! of the error, with p continued 4 → 16 → 64 → 256 and s the max error at
//! each stage's start; its 2p-th root tends to the max as p grows, and it is
//! smooth and separable over the samples (an epigraph variable would couple
//! them). Every stage starts where the last one ended.
//!
//! **Method.** Box-constrained DDP in Gauss–Newton form (see `ddp`): exact
//! linearisations of every period, a Riccati-like backward sweep with a
//! two-variable box QP per step, a forward rollout of the corrected law with
//! a backtracking line search on the true (smoothed) cost. A nonconvex
//! problem: the answer is a local optimum from the given start torques, and
//! never worse than them for the cost minimised.
//!
//! **Checks.** [`OfflineProblem::gradient`] is the exact gradient of a cost by
//! the adjoint (backward) recursion over the same linearisations, so that
//! the optimum's box KKT conditions (the projected gradient) can be read off.
//!
//! Sensor effects are ignored (the bound is on the true state); friction is
//! integrated as the plant does. Deterministic; allocates (offline only).

pub mod arm;
mod cost;
mod ddp;
mod dense;
mod dynamics;
#[cfg(test)]
mod tests;

pub use arm::{ArmOfflineProblem, ArmOfflineSolution};
pub use cost::SampleCost;
pub use ddp::{IterationReport, StageStatus};
pub use dynamics::{PeriodMap, StateJacobian, TorqueJacobian};

use crate::law::{BoundedTorque, TorqueLimits};
use crate::model::{Joint2, JointState2, Scara, Task2};
use crate::plant::PlantOptions;
use crate::settings::{positive, SettingsError};
use std::fmt;

/// What the bound minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// The mean path error over the samples.
    MeanPathError,
    /// The largest path error over the samples.
    MaxPathError,
}

impl Objective {
    /// The name used on the command line and in summaries (`mean`, `max`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::MeanPathError => "mean",
            Self::MaxPathError => "max",
        }
    }
}

/// The solver's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OfflineSettings {
    /// Iterations per continuation stage, >= 1.
    pub max_iterations_per_stage: u32,
    /// A stage ends when an iteration lowers its cost by less than this
    /// fraction of it (the last stage: and the KKT test below holds);
    /// finite and > 0.
    pub relative_tolerance: f64,
    /// The last stage ends only when, besides, the largest projected
    /// gradient is at most this fraction of the largest gradient component
    /// (the bounds' multipliers included); finite and > 0.
    pub kkt_tolerance: f64,
}

impl Default for OfflineSettings {
    fn default() -> Self {
        Self {
            max_iterations_per_stage: 60,
            relative_tolerance: 1e-7,
            kkt_tolerance: 1e-4,
        }
    }
}

impl OfflineSettings {
    /// The solver's settings for one continuation stage: the KKT test only
    /// in the `last` one.
    fn stage(&self, last: bool) -> ddp::DdpSettings {
        ddp::DdpSettings {
            max_iterations: self.max_iterations_per_stage,
            relative_tolerance: self.relative_tolerance,
            kkt_tolerance: if last {
                self.kkt_tolerance
            } else {
                f64::INFINITY
            },
        }
    }

    /// Checks both fields.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if self.max_iterations_per_stage == 0 {
            return Err(SettingsError::new(
                "max_iterations_per_stage",
                "0 must be at least 1",
            ));
        }
        positive("relative_tolerance", self.relative_tolerance)?;
        positive("kkt_tolerance", self.kkt_tolerance)?;
        Ok(())
    }
}

/// Why an offline problem could not be set up or solved.
#[derive(Debug, Clone, PartialEq)]
pub enum OfflineError {
    /// No control step: the run is a single sample.
    EmptyRun,
    /// The desired point of a sample is not finite.
    NonFiniteDesired {
        /// The sample k.
        step: usize,
    },
    /// The initial state is not finite.
    NonFiniteInitialState,
    /// The start torques do not have one entry per control step.
    StartLength {
        /// Control steps N.
        expected: usize,
        /// Start torques given.
        given: usize,
    },
    /// A start torque is not finite.
    NonFiniteStart {
        /// The control step k.
        step: usize,
    },
    /// The arm's state became non-finite under the start torques.
    Diverged {
        /// The first sample k with a non-finite state.
        step: usize,
    },
    /// A settings value out of range.
    Settings(SettingsError),
}

impl fmt::Display for OfflineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::EmptyRun => write!(f, "the run has no control step"),
            Self::NonFiniteDesired { step } => {
                write!(f, "the desired tip position at step {step} is not finite")
            }
            Self::NonFiniteInitialState => write!(f, "the initial state is not finite"),
            Self::StartLength { expected, given } => write!(
                f,
                "{given} start torques given for {expected} control steps"
            ),
            Self::NonFiniteStart { step } => {
                write!(f, "the start torque of step {step} is not finite")
            }
            Self::Diverged { step } => write!(
                f,
                "the arm's state is not finite at step {step} under the start torques"
            ),
            Self::Settings(e) => write!(f, "offline settings: {e}"),
        }
    }
}

impl std::error::Error for OfflineError {}

/// One continuation stage of a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageReport {
    /// The cost of the stage.
    pub cost: SampleCost,
    /// Its figure (mm, see [`SampleCost::figure_mm`]) at the stage's start.
    pub start_figure_mm: f64,
    /// Its figure (mm) at the stage's end.
    pub end_figure_mm: f64,
    /// Iterations used.
    pub iterations: u32,
    /// How the stage ended.
    pub status: StageStatus,
}

/// The optimum found and how it was reached.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineSolution {
    /// One torque per control step, inside the bound by its type.
    pub torques: Vec<BoundedTorque>,
    /// The path error (mm) of every sample k = 0..=N under them.
    pub path_errors_mm: Vec<f64>,
    /// The continuation stages, in order.
    pub stages: Vec<StageReport>,
    /// The last stage's cost.
    pub final_cost: SampleCost,
    /// Largest |projected gradient| of the last stage's mean cost at the
    /// optimum (per N·m): 0 at a box KKT point.
    pub projected_gradient_max: f64,
    /// Largest |gradient| of the same cost at the optimum, the components
    /// that press a torque against its bound included (per N·m): the scale
    /// of the bound's multipliers, to read `projected_gradient_max` against.
    pub gradient_max: f64,
}

impl OfflineSolution {
    /// The largest path error (mm).
    pub fn max_path_error_mm(&self) -> f64 {
        self.path_errors_mm.iter().copied().fold(0.0, f64::max)
    }

    /// The mean path error over the samples (mm).
    pub fn mean_path_error_mm(&self) -> f64 {
        self.path_errors_mm.iter().sum::<f64>() / self.path_errors_mm.len() as f64
    }
}

/// The offline optimal-control problem of one run.
#[derive(Debug, Clone)]
pub struct OfflineProblem {
    model: Scara,
    options: PlantOptions,
    limits: TorqueLimits,
    initial: JointState2,
    desired: Vec<Task2>,
}

impl OfflineProblem {
    /// The run from `initial` along the desired tip positions `desired` (m)
    /// at t_0 … t_N, on the true arm `model` integrated as `options` say,
    /// torques boxed by `limits`.
    pub fn new(
        model: Scara,
        options: PlantOptions,
        limits: TorqueLimits,
        initial: JointState2,
        desired: Vec<Task2>,
    ) -> Result<Self, OfflineError> {
        check_run(
            desired.iter().map(|x| x.as_slice()),
            initial.q.iter().chain(initial.qd.iter()),
        )?;
        Ok(Self {
            model,
            options,
            limits,
            initial,
            desired,
        })
    }

    /// Control steps N.
    pub fn steps(&self) -> usize {
        self.desired.len() - 1
    }

    /// Samples N + 1.
    pub fn samples(&self) -> usize {
        self.desired.len()
    }

    /// The torque bound.
    pub fn limits(&self) -> TorqueLimits {
        self.limits
    }

    /// The arm's period map.
    pub fn period_map(&self) -> PeriodMap {
        PeriodMap::new(self.model, self.options, self.limits)
    }

    /// The states at t_0 … t_N under `torques` (clipped into the bound).
    pub fn rollout(&self, torques: &[Joint2]) -> Vec<JointState2> {
        self.rollout_with(&mut self.period_map(), torques)
    }

    fn rollout_with(&self, map: &mut PeriodMap, torques: &[Joint2]) -> Vec<JointState2> {
        let mut states = Vec::with_capacity(torques.len() + 1);
        states.push(self.initial);
        for tau in torques {
            let next = map.step(states.last().expect("never empty"), tau);
            states.push(next);
        }
        states
    }

    /// The tip error x_d(t_k) − x(q) of sample k in state `state` (mm).
    pub fn error_mm(&self, k: usize, state: &JointState2) -> Task2 {
        (self.desired[k] - self.model.forward_kinematics(&state.q)) * 1e3
    }

    /// The path error (mm) of every sample under `torques`.
    pub fn path_errors_mm(&self, torques: &[Joint2]) -> Vec<f64> {
        let states = self.rollout(torques);
        (0..states.len())
            .map(|k| self.error_mm(k, &states[k]).norm())
            .collect()
    }

    /// The mean of `cost` over the samples of `states`.
    pub fn mean_cost(&self, cost: &SampleCost, states: &[JointState2]) -> f64 {
        let sum: f64 = (0..states.len())
            .map(|k| cost.evaluate(&self.error_mm(k, &states[k])).0)
            .sum();
        sum / states.len() as f64
    }

    /// The mean of `cost` under `torques` and its exact gradient with respect
    /// to every torque (per N·m), by the adjoint recursion.
    pub fn gradient(&self, cost: &SampleCost, torques: &[Joint2]) -> (f64, Vec<Joint2>) {
        let map = self.period_map();
        let states = self.rollout(torques);
        let (a, b): (Vec<_>, Vec<_>) = (0..torques.len())
            .map(|k| map.linearise(&states[k], &torques[k]))
            .unzip();
        let mut gradient = vec![Joint2::zeros(); torques.len()];
        ddp::adjoint_gradient(self, cost, &states, (&a, &b), &mut gradient);
        (self.mean_cost(cost, &states), gradient)
    }

    /// The largest |component| of the projected gradient: the gradient with
    /// the components that push a torque out of its bound dropped.
    pub fn projected_gradient_max(&self, torques: &[Joint2], gradient: &[Joint2]) -> f64 {
        let max = self.limits.max_nm();
        let mut worst: f64 = 0.0;
        for (tau, g) in torques.iter().zip(gradient) {
            for i in 0..2 {
                let at_upper = tau[i] >= max[i] * (1.0 - 1e-12);
                let at_lower = tau[i] <= -max[i] * (1.0 - 1e-12);
                // At the upper bound a negative gradient (more torque would
                // help) is the bound's doing; at the lower, a positive one.
                let pg = if at_upper {
                    g[i].max(0.0)
                } else if at_lower {
                    g[i].min(0.0)
                } else {
                    g[i]
                };
                worst = worst.max(pg.abs());
            }
        }
        worst
    }

    /// Minimises `objective` from the torques `start` (one per control step,
    /// clipped into the bound), calling `on_iteration` after every iteration
    /// with the stage's index.
    pub fn solve(
        &self,
        objective: Objective,
        settings: &OfflineSettings,
        start: &[Joint2],
        mut on_iteration: impl FnMut(usize, &IterationReport),
    ) -> Result<OfflineSolution, OfflineError> {
        check_start(settings, self.steps(), start.iter().map(|t| t.as_slice()))?;
        let mut torques: Vec<Joint2> = start.iter().map(|t| self.limits.clamp(t).0).collect();
        let states = self.rollout(&torques);
        if let Some(step) = states.iter().position(|s| !finite_state(s)) {
            return Err(OfflineError::Diverged { step });
        }
        let mut stages = Vec::new();
        let schedule = schedule(objective);
        let mut final_cost = schedule[0];
        let last = schedule.len() - 1;
        for (index, mut cost) in schedule.into_iter().enumerate() {
            let ddp_settings = settings.stage(index == last);
            if let SampleCost::PowerError { power, .. } = cost {
                let errors = self.path_errors_mm(&torques);
                let scale_mm = errors.iter().copied().fold(0.0, f64::max).max(1e-6);
                cost = SampleCost::PowerError { power, scale_mm };
            }
            let states = self.rollout(&torques);
            let start_figure_mm = cost.figure_mm(self.mean_cost(&cost, &states));
            let (status, iterations) =
                ddp::minimise(self, &cost, ddp_settings, &mut torques, &mut |report| {
                    on_iteration(index, report)
                });
            let states = self.rollout(&torques);
            stages.push(StageReport {
                cost,
                start_figure_mm,
                end_figure_mm: cost.figure_mm(self.mean_cost(&cost, &states)),
                iterations,
                status,
            });
            final_cost = cost;
        }
        let (_, gradient) = self.gradient(&final_cost, &torques);
        Ok(OfflineSolution {
            projected_gradient_max: self.projected_gradient_max(&torques, &gradient),
            gradient_max: gradient.iter().map(|g| g.amax()).fold(0.0, f64::max),
            path_errors_mm: self.path_errors_mm(&torques),
            torques: torques.iter().map(|t| self.limits.bound(t).0).collect(),
            stages,
            final_cost,
        })
    }
}

/// Checks a run's desired points (one per sample, at least two) and its
/// initial state are finite.
fn check_run<'a>(
    desired: impl ExactSizeIterator<Item = &'a [f64]>,
    mut initial: impl Iterator<Item = &'a f64>,
) -> Result<(), OfflineError> {
    if desired.len() < 2 {
        return Err(OfflineError::EmptyRun);
    }
    let mut desired = desired;
    if let Some(step) = desired.position(|x| !x.iter().all(|v| v.is_finite())) {
        return Err(OfflineError::NonFiniteDesired { step });
    }
    if !initial.all(|v| v.is_finite()) {
        return Err(OfflineError::NonFiniteInitialState);
    }
    Ok(())
}

/// Checks the settings and the start torques: one per control step, finite.
fn check_start<'a>(
    settings: &OfflineSettings,
    steps: usize,
    mut start: impl ExactSizeIterator<Item = &'a [f64]>,
) -> Result<(), OfflineError> {
    settings.validate().map_err(OfflineError::Settings)?;
    if start.len() != steps {
        return Err(OfflineError::StartLength {
            expected: steps,
            given: start.len(),
        });
    }
    if let Some(step) = start.position(|t| !t.iter().all(|v| v.is_finite())) {
        return Err(OfflineError::NonFiniteStart { step });
    }
    Ok(())
}

/// The continuation stages of `objective`, in order; a power stage's scale
/// is set from the errors at its start.
fn schedule(objective: Objective) -> Vec<SampleCost> {
    match objective {
        Objective::MeanPathError => [0.05, 0.005, 0.0005]
            .iter()
            .map(|&smoothing_mm| SampleCost::SmoothedError { smoothing_mm })
            .collect(),
        Objective::MaxPathError => [4, 16, 64, 256, 1024, 4096]
            .iter()
            .map(|&power| SampleCost::PowerError {
                power,
                scale_mm: 1.0,
            })
            .collect(),
    }
}

fn finite_state(s: &JointState2) -> bool {
    s.q.iter().chain(s.qd.iter()).all(|v| v.is_finite())
}
