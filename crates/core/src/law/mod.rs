//! The paper's SCARA's laws behind one trait: the paper's three and a
//! model-predictive law.
//!
//! Every law maps (desired tip motion, measured joint state) to a torque with
//! `|tau_i| <= tau_max_i`, plus diagnostics. Laws are pure and deterministic and
//! allocate nothing in [`ControlLaw::step`]; the QP scratch space lives in the law.
//!
//! The paper's three laws are the N-joint laws of [`arm`](crate::arm) on the
//! SCARA's closed form ([`Scara`] as [`ArmDynamics`](crate::model::ArmDynamics)),
//! tracking the tip's x-y ([`PlanarTipTask`]): [`Rmac`], [`PointwiseOptimal`]
//! and [`PdOptimal`] name them with the SCARA's sizes, and so does the
//! model-predictive law [`Mpc`]. This module keeps what is the SCARA's own:
//! its `[law]` tables and the trait the SCARA's controller steps.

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

use crate::arm::{
    ArmLaw, ArmLawOutput, ArmMpc, ArmPdOptimal, ArmPointwiseOptimal, ArmPreview, ArmRmac, ArmState,
    ArmTask, PlanarTipTask, TaskLinearisation,
};
use crate::model::{Joint2, JointState2, Scara};
use crate::path::{PathPreview, PathSample};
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

/// Diagnostics of one law step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawDiagnostics {
    /// Feedback gains used (kv1, kv2 in 1/s; kp1, kp2 in 1/s²).
    pub gains: [f64; 4],
    /// QP sweeps (Hildreth iterations); 0 for RMAC or an unconstrained optimum.
    pub qp_iterations: u32,
    /// QP outcome; `None` for RMAC.
    pub qp_status: Option<QpStatus>,
    /// Bit i set when the QP's constraint row i was active.
    pub qp_active_rows: u32,
    /// Bit i set when joint i's torque is at its bound.
    pub torque_at_bound: u32,
    /// Fallback used, if any.
    pub fallback: Fallback,
    /// Damping of the inverse Jacobian near a singularity (m); 0 away from it.
    pub jacobian_damping_m: f64,
}

/// The result of one law step: a bounded torque and what happened.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawOutput {
    /// Commanded joint torque (N·m), always within the bounds and finite.
    pub tau: Joint2,
    /// What the law did.
    pub diagnostics: LawDiagnostics,
}

/// A bounded-torque control law: pure, deterministic, allocation-free per step.
pub trait ControlLaw {
    /// Computes the torque for the measured `state` and the `desired` tip motion
    /// with the controller's `model`.
    fn step(&mut self, model: &Scara, state: &JointState2, desired: &PathSample) -> LawOutput;

    /// The same step with a `preview` of the path ahead, for a law that
    /// plans; `desired` is the preview at t_k. The default ignores the
    /// preview (the three paper laws need only the present).
    fn step_with_preview(
        &mut self,
        model: &Scara,
        state: &JointState2,
        desired: &PathSample,
        preview: &PathPreview<'_>,
    ) -> LawOutput {
        let _ = preview;
        self.step(model, state, desired)
    }

    /// Forgets state carried between cycles (QP warm start, previous torque).
    fn reset(&mut self) {}
}

/// Any of the four laws, dispatched statically. Built once per run and held
/// inline (PD-optimal carries its QP scratch space; the MPC boxes its plan
/// once, when it is built).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyLaw {
    /// See [`Rmac`].
    Rmac(Rmac),
    /// See [`PointwiseOptimal`].
    PointwiseOptimal(PointwiseOptimal),
    /// See [`PdOptimal`].
    PdOptimal(PdOptimal),
    /// See [`Mpc`].
    Mpc(Mpc),
}

impl AnyLaw {
    /// Which law this is.
    pub fn kind(&self) -> LawKind {
        match self {
            Self::Rmac(_) => LawKind::Rmac,
            Self::PointwiseOptimal(_) => LawKind::PointwiseOptimal,
            Self::PdOptimal(_) => LawKind::PdOptimal,
            Self::Mpc(_) => LawKind::Mpc,
        }
    }
}

/// The measured state as the arm laws take it, and the planar tip task
/// linearised there against `desired`.
fn planar_task(
    model: &Scara,
    state: &JointState2,
    desired: &PathSample,
) -> (ArmState<2>, TaskLinearisation<2, 2>) {
    let arm_state = ArmState {
        q: state.q,
        qd: state.qd,
    };
    let task = PlanarTipTask.linearise(model, &arm_state, desired);
    (arm_state, task)
}

impl ControlLaw for AnyLaw {
    fn step(&mut self, model: &Scara, state: &JointState2, desired: &PathSample) -> LawOutput {
        let (s, task) = planar_task(model, state, desired);
        match self {
            Self::Rmac(l) => ArmLaw::<2, 2, Scara>::step(l, model, &s, &task),
            Self::PointwiseOptimal(l) => ArmLaw::<2, 2, Scara>::step(l, model, &s, &task),
            Self::PdOptimal(l) => ArmLaw::<2, 2, Scara>::step(l, model, &s, &task),
            Self::Mpc(l) => ArmLaw::<2, 2, Scara>::step(l, model, &s, &task),
        }
        .into()
    }

    fn step_with_preview(
        &mut self,
        model: &Scara,
        state: &JointState2,
        desired: &PathSample,
        preview: &PathPreview<'_>,
    ) -> LawOutput {
        let Self::Mpc(l) = self else {
            // The paper's three laws look at the present only.
            return self.step(model, state, desired);
        };
        let (s, task) = planar_task(model, state, desired);
        ArmLaw::<2, 2, Scara>::step_with_preview(l, model, &s, &task, preview).into()
    }

    fn reset(&mut self) {
        match self {
            Self::Rmac(l) => ArmLaw::<2, 2, Scara>::reset(l),
            Self::PointwiseOptimal(l) => ArmLaw::<2, 2, Scara>::reset(l),
            Self::PdOptimal(l) => ArmLaw::<2, 2, Scara>::reset(l),
            Self::Mpc(l) => ArmLaw::<2, 2, Scara>::reset(l),
        }
    }
}

impl ArmPreview<2, 2, Scara> for PathPreview<'_> {
    /// The planar tip task at `state` against the path `ahead_s` after the
    /// control time.
    fn task_at(&self, model: &Scara, state: &ArmState<2>, ahead_s: f64) -> TaskLinearisation<2, 2> {
        PlanarTipTask.linearise(model, state, &self.ahead(ahead_s))
    }

    fn within_run(&self, ahead_s: f64) -> bool {
        PathPreview::within_run(self, ahead_s)
    }
}

impl From<ArmLawOutput<2, 2>> for LawOutput {
    /// An arm law's step on the SCARA in the SCARA's terms: the gains as
    /// (kv1, kv2, kp1, kp2).
    fn from(out: ArmLawOutput<2, 2>) -> Self {
        let d = out.diagnostics;
        Self {
            tau: out.torque.nm(),
            diagnostics: LawDiagnostics {
                gains: [out.kv[0], out.kv[1], out.kp[0], out.kp[1]],
                qp_iterations: d.qp_iterations,
                qp_status: d.qp_status,
                qp_active_rows: d.qp_active_rows,
                torque_at_bound: d.torque_at_bound,
                fallback: d.fallback,
                jacobian_damping_m: d.jacobian_damping,
            },
        }
    }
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
