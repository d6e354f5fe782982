//! One control cycle, shared by the offline simulator and the controller daemon:
//! sample the path at t_k, run the law on the measured state, check the torque.

pub mod arm;
pub mod hold;
pub mod lifecycle;
pub mod safety;
pub mod supervisor;
#[cfg(test)]
mod tests;
pub mod tracking;

use crate::identification::RlsInertia;
use crate::law::{AnyLaw, BoundedTorque, ControlLaw, Fallback, LawDiagnostics, TorqueLimits};
use crate::model::{JointState2, Scara, Task2};
use crate::path::{AnyPath, Path, PathPreview, PathSample};
use tracking::{TrackingMonitor, TrackingSettings};

pub use arm::{
    ArmControlStep, ArmController, ArmLawChoice, ArmLawKind, ArmMpcChoice, ArmMpcWeights, ArmPath,
    ArmTaskKind, Joints, SupportedJoints, MAX_TASK_DIMENSION, SUPPORTED_JOINT_COUNTS,
};

/// What one cycle computed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlStep {
    /// Control time t_k (s).
    pub t_s: f64,
    /// Desired tip motion at t_k.
    pub desired: PathSample,
    /// Measured tip position (m).
    pub tip: Task2,
    /// Tip error x_d − x (m).
    pub error: Task2,
    /// Torque to command (N·m): finite and within the bound, by its type.
    pub tau: BoundedTorque,
    /// The law's diagnostics.
    pub diagnostics: LawDiagnostics,
    /// True from the cycle at which the path was lost on (see [`tracking`]).
    pub tracking_lost: bool,
}

/// The controller's pure core: model, path, law and bound. No IPC, no logging,
/// no allocation in [`Controller::step`].
#[derive(Debug, Clone)]
pub struct Controller {
    model: Scara,
    path: AnyPath,
    law: AnyLaw,
    limits: TorqueLimits,
    tracking: TrackingMonitor,
    run_end_s: Option<f64>,
    /// Online estimate of the model's masses; `None`: the model as configured.
    identification: Option<RlsInertia>,
}

impl Controller {
    /// A controller from its parts: the controller's `model` of the arm, the
    /// desired `path`, a fresh `law`, the torque bound it enforces and when it
    /// counts the path as lost.
    pub fn new(
        model: Scara,
        path: AnyPath,
        law: AnyLaw,
        limits: TorqueLimits,
        tracking: TrackingSettings,
    ) -> Self {
        Self {
            model,
            path,
            law,
            limits,
            tracking: TrackingMonitor::new(tracking),
            run_end_s: None,
            identification: None,
        }
    }

    /// The same controller with an online estimate of its model's masses
    /// (`None`, the default: the model as configured). The law then runs on
    /// the estimator's model, which is always valid.
    pub fn with_identification(mut self, identification: Option<RlsInertia>) -> Self {
        self.identification = identification;
        self
    }

    /// The online estimate of the model's masses, if the controller identifies them.
    pub fn identification(&self) -> Option<&RlsInertia> {
        self.identification.as_ref()
    }

    /// The same controller for a run that ends at `run_end_s` (s), or has no
    /// end (`None`, the default): a planning law counts nothing after it.
    pub fn with_run_end_s(mut self, run_end_s: Option<f64>) -> Self {
        self.run_end_s = run_end_s;
        self
    }

    /// The torque bound this controller enforces.
    pub fn limits(&self) -> &TorqueLimits {
        &self.limits
    }

    /// Where the path wants the tip at time `t_s` and where the measured
    /// `state` puts it, by the controller's model: (desired motion, tip (m),
    /// error x_d − x (m)). Also for the cycles the law does not run (the safe
    /// action), so that telemetry describes every measured state; a
    /// non-finite angle gives a non-finite tip and error.
    pub fn observe(&self, t_s: f64, state: &JointState2) -> (PathSample, Task2, Task2) {
        let desired = self.path.sample(t_s);
        let tip = self.model.forward_kinematics(&state.q);
        (desired, tip, desired.position - tip)
    }

    /// Runs one cycle at time `t_s` on the measured `state`.
    pub fn step(&mut self, t_s: f64, state: &JointState2) -> ControlStep {
        let (desired, tip, error) = self.observe(t_s, state);
        let preview = PathPreview::Along {
            path: &self.path,
            t_s,
            until_s: self.run_end_s.unwrap_or(f64::INFINITY),
        };
        if let Some(id) = &mut self.identification {
            id.observe(t_s, state);
        }
        let model = self
            .identification
            .as_ref()
            .map_or(&self.model, |id| id.model());
        let out = self.law.step_with_preview(model, state, &desired, &preview);
        let mut diagnostics = out.diagnostics;
        // The one check before the torque leaves the core, whatever the law returned.
        let (tau, at_bound, finite) = self.limits.bound(&out.tau);
        if !finite {
            diagnostics.fallback = Fallback::ZeroTorque;
        }
        diagnostics.torque_at_bound = at_bound;
        if let Some(id) = &mut self.identification {
            id.commanded(t_s, state, &tau.nm());
        }
        if !diagnostics.gains.iter().all(|g| g.is_finite()) {
            diagnostics.gains = [0.0; 4];
        }
        let tracking_lost = self.tracking.observe(t_s, error[0].hypot(error[1]));
        ControlStep {
            t_s,
            desired,
            tip,
            error,
            tau,
            diagnostics,
            tracking_lost,
        }
    }

    /// The law this controller runs.
    pub fn law(&self) -> &AnyLaw {
        &self.law
    }

    /// The time (s) of the cycle at which the path was lost, if it was. A
    /// [`reset`](Self::reset) keeps it: it describes the controller's run.
    pub fn tracking_lost_at_s(&self) -> Option<f64> {
        self.tracking.lost_at_s()
    }

    /// Replaces the law between two cycles (a fresh law of any kind, e.g.
    /// one built from changed settings): the next [`step`](Self::step) runs
    /// it. The model, the path and the bound stay. No allocation.
    pub fn set_law(&mut self, law: AnyLaw) {
        self.law = law;
    }

    /// Forgets the law's carried state (after a fault or a restart); the
    /// identified masses stay, but their next equation starts at the next
    /// state (the torque applied in between is not the law's).
    pub fn reset(&mut self) {
        self.law.reset();
        if let Some(id) = &mut self.identification {
            id.break_chain();
        }
    }
}
