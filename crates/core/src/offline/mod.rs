//! The offline optimal-control bound: the torques that minimise the mean (or
//! the max) path error of a whole run, with the exact plant, as a reference
//! for what any controller can reach on a scenario. One problem for every
//! arm and every model of it ([`ArmOfflineProblem`], over
//! [`ArmDynamics`](crate::model::ArmDynamics): a URDF arm's chain or the
//! paper's SCARA in closed form), one solver (the dense DDP, `dense.rs`).
//!
//! **Problem.** Torques τ_0 … τ_{N−1}, each held over one control period
//! (zero-order hold) and boxed by the torque bound; the state at t_k follows
//! the true arm's plant ([`ArmPlant`](crate::plant::ArmPlant), the code every
//! simulation integrates) from the scenario's initial state; the path error
//! of sample k is |x_d(t_k) − x(q_k)| (the summaries' definition), k = 0..=N,
//! and every joint keeps within its rate limit (see [`arm`]).
//!
//! **Objectives.** [`Objective::MeanPathError`] minimises the mean of
//! sqrt(|e|² + ε²) (mm) with ε continued 0.05 → 0.005 → 0.0005 mm.
//! [`Objective::MaxPathError`] minimises the mean of (|e|/s)^(2p), the 2p-norm
//! of the error, with p continued 4 → 16 → … → 4096 and s the max error at
//! each stage's start; its 2p-th root tends to the max as p grows, and it is
//! smooth and separable over the samples (an epigraph variable would couple
//! them). Every stage starts where the last one ended.
//!
//! **Method.** Box-constrained DDP in Gauss–Newton form (`dense.rs`). A
//! nonconvex problem: the answer is a local optimum from the given start
//! torques, and never worse than them for the cost minimised. The solution
//! reports the projected gradient of its last cost (the box KKT test).
//!
//! Sensor effects are ignored (the bound is on the true state); friction is
//! integrated as the plant does. Deterministic; allocates (offline only).

pub mod arm;
mod cost;
mod dense;
#[cfg(test)]
mod tests;

pub use arm::{ArmOfflineProblem, ArmOfflineSolution};
pub use cost::SampleCost;
pub use dense::{IterationReport, StageStatus};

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
    fn stage(&self, last: bool) -> dense::DdpSettings {
        dense::DdpSettings {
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
