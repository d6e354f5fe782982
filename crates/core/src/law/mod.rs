//! The paper's SCARA's laws: the paper's three and a model-predictive law,
//! each the N-joint law of [`arm`](crate::arm) on the SCARA's closed form
//! ([`Scara`](crate::model::Scara) as [`ArmDynamics`](crate::model::ArmDynamics)),
//! tracking the tip's x-y ([`PlanarTipTask`](crate::arm::PlanarTipTask)).
//!
//! Every law maps (desired tip motion, measured joint state) to a torque with
//! `|tau_i| <= tau_max_i`, plus diagnostics; laws are pure and deterministic
//! and allocate nothing per step ([`ArmLaw`](crate::arm::ArmLaw)).
//! [`Rmac`], [`PointwiseOptimal`], [`PdOptimal`] and [`Mpc`] name them with
//! the SCARA's sizes. This module keeps what is the SCARA's own: its `[law]`
//! tables ([`LawSettings`], which the controller takes as an
//! [`ArmLawChoice`](crate::control::ArmLawChoice)), the law kinds, the
//! torque bound and the fallbacks every law reports.

mod limits;
mod mpc;
mod pd_optimal;
mod pointwise_optimal;
mod settings;
mod singularity;

pub use crate::arm::{check_horizons, PdTarget};
pub use limits::{BoundedTorque, TorqueLimits, TorqueLimitsError};
pub use mpc::MpcSettings;
pub use pd_optimal::PdOptimalSettings;
pub use pointwise_optimal::PointwiseOptimalSettings;
pub use settings::LawSettings;
pub use singularity::SingularityDamping;

use crate::arm::{ArmMpc, ArmPdOptimal, ArmPointwiseOptimal, ArmRmac};
use crate::qp::QpStatus;
use serde::{Deserialize, Serialize};

/// Resolved motion acceleration control (Luh, Walker, Paul 1980) on the
/// SCARA: [`ArmRmac`] with two joints and the tip's x-y.
pub type Rmac = ArmRmac<2, 2>;
/// Spong's pointwise optimal control (1986) on the SCARA:
/// [`ArmPointwiseOptimal`] with two joints, the tip's x-y and its four
/// torque rows.
pub type PointwiseOptimal = ArmPointwiseOptimal<2, 2, 4>;
/// The paper's pointwise PD-optimal control on the SCARA: [`ArmPdOptimal`]
/// with two joints, the tip's x-y, four gains and room for twelve rows.
pub type PdOptimal = ArmPdOptimal<2, 2, 4, 12>;
/// The model-predictive law on the SCARA: [`ArmMpc`] with two joints, the
/// tip's x-y and a state of four.
pub type Mpc = ArmMpc<2, 2, 4>;

/// Which law to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LawKind {
    /// Resolved motion acceleration control with elementwise saturation.
    Rmac,
    /// Spong's pointwise optimal control: a box-constrained QP in the torques.
    PointwiseOptimal,
    /// The paper's pointwise PD-optimal control: a QP in the four gains.
    #[default]
    PdOptimal,
    /// Model-predictive control: a 100 ms torque plan, one box QP per cycle.
    Mpc,
}

impl LawKind {
    /// The name used on the command line and in summaries.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rmac => "rmac",
            Self::PointwiseOptimal => "pointwise-optimal",
            Self::PdOptimal => "pd-optimal",
            Self::Mpc => "mpc",
        }
    }

    /// Parses a command-line name.
    pub fn from_name(name: &str) -> Option<Self> {
        [
            Self::Rmac,
            Self::PointwiseOptimal,
            Self::PdOptimal,
            Self::Mpc,
        ]
        .into_iter()
        .find(|k| k.name() == name)
    }
}

/// What a law did when its QP did not give a usable answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum Fallback {
    /// No fallback: the law's own answer was used.
    #[default]
    None = 0,
    /// The QP stopped early (iteration cap or infeasible); its last iterate,
    /// made feasible (PD-optimal: projected onto k >= 0; MPC: its iterates
    /// are inside the box), was used and the torque clipped to the bound.
    ClippedIterate = 1,
    /// The QP could not be set up (non-finite or degenerate data); the law's
    /// unconstrained answer (RMAC's torque; for PD-optimal the feed-forward with
    /// zero gains) was clipped to the bound.
    Saturated = 2,
    /// The law's output was not finite; zero torque was commanded.
    ZeroTorque = 3,
    /// The model-predictive QP could not be set up or factored: the previous
    /// plan, shifted by one period and clipped, was used.
    ShiftedPlan = 4,
}

/// Diagonal weight of the task-space acceleration objective (Q = diag(q)).
pub fn check_weights(q: &[f64; 2]) -> bool {
    q.iter().all(|w| w.is_finite() && *w > 0.0)
}

/// The fallback a QP law takes for its solver's outcome: none when solved;
/// the last iterate, clipped, when the solver stopped early; the law's
/// unconstrained answer, saturated, when the QP could not be set up. (A
/// non-finite torque after that is [`Fallback::ZeroTorque`], decided at the
/// bound.)
pub(crate) fn qp_fallback(status: QpStatus) -> Fallback {
    match status {
        QpStatus::Solved => Fallback::None,
        QpStatus::IterationCap | QpStatus::Infeasible => Fallback::ClippedIterate,
        QpStatus::NotPositiveDefinite | QpStatus::NonFinite => Fallback::Saturated,
    }
}

#[cfg(test)]
mod tests;
