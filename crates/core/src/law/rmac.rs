//! Resolved motion acceleration control (Luh, Walker, Paul 1980) with
//! elementwise saturation.

use super::{
    gains, ControlLaw, Fallback, LawDiagnostics, LawOutput, SingularityDamping, TaskSpace,
    TorqueLimits,
};
use crate::model::{JointState2, Scara, Task2};
use crate::path::PathSample;

/// Fixed diagonal gains of the task-space PD reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RmacSettings {
    /// Velocity gains per axis (1/s).
    pub kv: [f64; 2],
    /// Position gains per axis (1/s²).
    pub kp: [f64; 2],
    /// Inverse-Jacobian damping near singularities.
    pub damping: SingularityDamping,
}

/// RMAC: `a = xdd_d + Kv edot + Kp e`, `tau = clip(M^ J# (a − Jdot qd) + c^)`.
#[derive(Debug, Clone)]
pub struct Rmac {
    settings: RmacSettings,
    limits: TorqueLimits,
}

impl Rmac {
    /// A law with these gains and this torque bound.
    pub fn new(settings: RmacSettings, limits: TorqueLimits) -> Self {
        Self { settings, limits }
    }
}

/// The fixed-gain PD reference acceleration `xdd_d + Kv edot + Kp e` (m/s²).
pub(crate) fn reference_acceleration(
    ts: &TaskSpace,
    desired: &PathSample,
    kv: &[f64; 2],
    kp: &[f64; 2],
) -> Task2 {
    desired.acceleration
        + Task2::new(kv[0] * ts.edot[0], kv[1] * ts.edot[1])
        + Task2::new(kp[0] * ts.e[0], kp[1] * ts.e[1])
}

impl ControlLaw for Rmac {
    fn step(&mut self, model: &Scara, state: &JointState2, desired: &PathSample) -> LawOutput {
        let s = &self.settings;
        let ts = TaskSpace::new(model, state, desired, &s.damping);
        let a = reference_acceleration(&ts, desired, &s.kv, &s.kp);
        let (tau, torque_at_bound, finite) = self.limits.clamp(&ts.torque_for(&a));
        LawOutput {
            tau,
            diagnostics: LawDiagnostics {
                gains: gains(&s.kv, &s.kp),
                torque_at_bound,
                fallback: if finite {
                    Fallback::None
                } else {
                    Fallback::ZeroTorque
                },
                jacobian_damping_m: ts.damping_m,
                ..LawDiagnostics::default()
            },
        }
    }
}
