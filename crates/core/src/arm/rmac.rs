//! Resolved motion acceleration control for any serial arm, with
//! elementwise saturation.

use super::{
    after_bound, check_each, ArmDiagnostics, ArmLaw, ArmLawOutput, ArmLinearisation, ArmState,
    ArmTorqueLimits, NullSpacePosture, TaskLinearisation,
};
use crate::law::{Fallback, SingularityDamping};
use crate::model::ArmDynamics;
use crate::settings::SettingsError;
use nalgebra::SVector;

/// Fixed diagonal gains of the task-space PD reference, per task axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmRmacSettings<const M: usize> {
    /// Velocity gains (1/s, >= 0).
    pub kv: [f64; M],
    /// Position gains (1/s², >= 0).
    pub kp: [f64; M],
    /// Inverse-Jacobian damping near singularities.
    pub damping: SingularityDamping,
}

impl<const M: usize> ArmRmacSettings<M> {
    /// The same gains `kv` (1/s) and `kp` (1/s²) on every axis.
    pub fn uniform(kv: f64, kp: f64) -> Self {
        Self {
            kv: [kv; M],
            kp: [kp; M],
            damping: SingularityDamping::default(),
        }
    }

    /// Checks the gains are finite and >= 0 and the damping positive.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_each("kv", &self.kv, false)?;
        check_each("kp", &self.kp, false)?;
        self.damping.validate().map_err(|e| e.within("damping"))
    }
}

/// The fixed-gain reference `ẍ_d + Kv ė + Kp e`.
pub(crate) fn reference_acceleration<const N: usize, const M: usize>(
    task: &TaskLinearisation<N, M>,
    kv: &SVector<f64, M>,
    kp: &SVector<f64, M>,
) -> SVector<f64, M> {
    task.desired_acceleration + kv.component_mul(&task.edot) + kp.component_mul(&task.e)
}

/// RMAC for N joints: `τ = bound(M^ (J# (a − J̇q̇) + P q̈₀) + h^)`.
#[derive(Debug, Clone)]
pub struct ArmRmac<const N: usize, const M: usize> {
    kv: SVector<f64, M>,
    kp: SVector<f64, M>,
    damping: SingularityDamping,
    limits: ArmTorqueLimits<N>,
    posture: Option<NullSpacePosture<N>>,
}

impl<const N: usize, const M: usize> ArmRmac<N, M> {
    /// A law with these gains, this torque bound and, for a redundant arm,
    /// an optional null-space posture term.
    pub fn new(
        settings: ArmRmacSettings<M>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self {
        Self {
            kv: SVector::from(settings.kv),
            kp: SVector::from(settings.kp),
            damping: settings.damping,
            limits,
            posture,
        }
    }
}

impl<const N: usize, const M: usize> ArmRmac<N, M> {
    /// The torque bound.
    pub fn limits(&self) -> &ArmTorqueLimits<N> {
        &self.limits
    }
}

impl<const N: usize, const M: usize, D: ArmDynamics<N> + ?Sized> ArmLaw<N, M, D> for ArmRmac<N, M> {
    fn step(
        &mut self,
        model: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) -> ArmLawOutput<N, M> {
        let lin = ArmLinearisation::new(model, state, task, &self.damping, self.posture.as_ref());
        let a = reference_acceleration(task, &self.kv, &self.kp);
        let (torque, torque_at_bound, finite) = self.limits.bound(&lin.torque_for(&a));
        ArmLawOutput {
            torque,
            kv: self.kv,
            kp: self.kp,
            diagnostics: ArmDiagnostics {
                torque_at_bound,
                fallback: after_bound(Fallback::None, finite),
                jacobian_damping: lin.damping,
                ..ArmDiagnostics::default()
            },
        }
    }
}
