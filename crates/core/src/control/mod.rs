//! One control cycle, shared by the offline simulator and the controller daemon:
//! sample the path at t_k, run the law on the measured state, check the torque.

pub mod lifecycle;
pub mod safety;
pub mod supervisor;
#[cfg(test)]
mod tests;

use crate::law::{AnyLaw, BoundedTorque, ControlLaw, Fallback, LawDiagnostics, TorqueLimits};
use crate::model::{JointState2, Scara, Task2};
use crate::path::{AnyPath, Path, PathSample};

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
}

/// The controller's pure core: model, path, law and bound. No IPC, no logging,
/// no allocation in [`Controller::step`].
#[derive(Debug, Clone)]
pub struct Controller {
    model: Scara,
    path: AnyPath,
    law: AnyLaw,
    limits: TorqueLimits,
}

impl Controller {
    /// A controller from its parts: the controller's `model` of the arm, the
    /// desired `path`, a fresh `law` and the torque bound it enforces.
    pub fn new(model: Scara, path: AnyPath, law: AnyLaw, limits: TorqueLimits) -> Self {
        Self {
            model,
            path,
            law,
            limits,
        }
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
        let out = self.law.step(&self.model, state, &desired);
        let mut diagnostics = out.diagnostics;
        // The one check before the torque leaves the core, whatever the law returned.
        let (tau, at_bound, finite) = self.limits.bound(&out.tau);
        if !finite {
            diagnostics.fallback = Fallback::ZeroTorque;
        }
        diagnostics.torque_at_bound = at_bound;
        if !diagnostics.gains.iter().all(|g| g.is_finite()) {
            diagnostics.gains = [0.0; 4];
        }
        ControlStep {
            t_s,
            desired,
            tip,
            error,
            tau,
            diagnostics,
        }
    }

    /// The law this controller runs.
    pub fn law(&self) -> &AnyLaw {
        &self.law
    }

    /// Replaces the law between two cycles (a fresh law of any kind, e.g.
    /// one built from changed settings): the next [`step`](Self::step) runs
    /// it. The model, the path and the bound stay. No allocation.
    pub fn set_law(&mut self, law: AnyLaw) {
        self.law = law;
    }

    /// Forgets the law's carried state (after a fault or a restart).
    pub fn reset(&mut self) {
        self.law.reset();
    }
}
