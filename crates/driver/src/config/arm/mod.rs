//! Arm scenarios: a TOML file for any serial arm described by a URDF (the
//! SCARA scenario format stays as it is). A file is an arm scenario when its
//! `[robot]` table has a `urdf` key. Unknown keys are errors; every value is
//! checked by [`ArmScenario::new`], and an error names its field.
//!
//! The joint count N is known only once the URDF is read, while the core's
//! [`ArmPlant<N>`] and [`ArmController<N>`] are const-generic: [`dispatch`]
//! calls a [`WithJointCount`] visitor with the scenario's N, for each N in
//! [`SUPPORTED_JOINT_COUNTS`], so that callers (sim, compare, later the
//! daemons) are written once, generic over N.
//!
//! Three steps, a file each: `schema` (the TOML tables as serde reads them),
//! `resolve` (every value checked and resolved per joint into an
//! [`ArmScenario`]) and `build` (the scenario's chains, path, controller and
//! plant for its N).
//!
//! [`ArmPlant<N>`]: pointwise_core::plant::ArmPlant
//! [`ArmController<N>`]: pointwise_core::control::ArmController

mod build;
mod resolve;
mod schema;

use super::{
    ConfigError, FaultRecovery, IpcConfig, RealtimeConfig, SafeAction, SafetyConfig, TimingConfig,
    TrackingSettings,
};
use crate::urdf::{read_arm, Arm, STANDARD_GRAVITY_M_S2};
use nalgebra::{UnitQuaternion, Vector3};
use pointwise_core::arm::{ArmState, ArmTorqueLimits, NullSpacePosture};
use pointwise_core::control::arm::{start_state, tip_orientation, MAX_JOINT_SEGMENTS};
use pointwise_core::control::hold::SafeResponse;
use pointwise_core::control::{
    ArmController, ArmLawChoice, ArmLawKind, ArmMpcChoice, ArmMpcWeights, ArmPath, ArmTaskKind,
    Joints, SupportedJoints, MAX_TASK_DIMENSION, SUPPORTED_JOINT_COUNTS,
};
use pointwise_core::identification::{ArmIdentificationSettings, RlsPayload};
use pointwise_core::law::{check_horizons, PdTarget, SingularityDamping};
use pointwise_core::model::chain::{ChainError, JointVector, LinkInertia, SerialChain};
use pointwise_core::path::{Circle3, JointTrajectory, Line3};
use pointwise_core::plant::{ArmPlant, ArmPlantEffects, ArmPlantOptions};
use pointwise_core::qp::HildrethSettings;
use pointwise_core::settings::{
    non_negative, non_negative_each, positive, positive_each, SettingsError,
};
pub use resolve::ArmSafety;
pub use schema::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use super::arm_model::{check_scale, resolve_payload};
pub use super::arm_model::{ArmModelConfig, ArmModelError, PayloadConfig, TipPayload};
use super::scenario::{MAX_STEPS, MAX_TORQUE_NM};
use super::StartMotion;

fn invalid(field: impl Into<String>, message: impl Into<String>) -> SettingsError {
    SettingsError::new(field, message)
}

fn finite_each(field: &str, values: &[f64]) -> Result<(), SettingsError> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(
                format!("{field}[{i}]"),
                format!("{v:?} must be a finite number"),
            ));
        }
    }
    Ok(())
}

fn vector(field: &str, v: &[f64; 3]) -> Result<Vector3<f64>, SettingsError> {
    finite_each(field, v)?;
    Ok(Vector3::from(*v))
}

/// A validated arm scenario: the URDF arm and every value checked, ready to
/// build the plant and controller for its joint count.
#[derive(Debug, Clone)]
pub struct ArmScenario {
    /// The configuration it was built from.
    pub config: ArmConfig,
    /// The URDF file read (resolved against the scenario's directory).
    pub urdf_path: PathBuf,
    /// The arm the URDF describes.
    pub arm: Arm,
    /// Torque bound per joint (N·m, N).
    pub torque_max_nm: Vec<f64>,
    /// Joint positions at t = 0 (rad, m).
    pub start_q: Vec<f64>,
    /// Joint rates at t = 0 (rad/s, m/s).
    pub start_qd: Vec<f64>,
    /// The law for the task's dimension.
    pub law: ArmLawChoice,
    /// Control period T (s).
    pub control_period_s: f64,
    /// Plant RK4 steps per control period.
    pub substeps: u32,
    /// Number of control steps N (the run samples k = 0..=N).
    pub steps: u64,
    /// The daemons' safety settings per joint.
    pub safety: ArmSafety,
    /// The plant's effects, one value per joint.
    pub plant_effects: ArmPlantEffectsPerJoint,
    /// The controller's model error per link and its payload.
    pub model_error: ArmModelError,
    joint_count: usize,
}

/// The `[plant]` table resolved to one value per joint (the units of
/// [`ArmPlantConfig`]), as `plant-sim` applies it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmPlantEffectsPerJoint {
    /// Viscous friction per joint (N·m·s/rad, N·s/m).
    pub viscous_friction_nm_s_rad: Vec<f64>,
    /// Coulomb friction per joint (N·m, N).
    pub coulomb_friction_nm: Vec<f64>,
    /// Encoder resolution per joint (rad, m); 0: continuous.
    pub encoder_resolution_rad: Vec<f64>,
    /// Standard deviation of the position noise per joint (rad, m).
    pub position_noise_rad: Vec<f64>,
    /// Standard deviation of the rate noise per joint (rad/s, m/s).
    pub velocity_noise_rad_s: Vec<f64>,
    /// Seed of the noise.
    pub noise_seed: u64,
    /// The body the true arm carries at its tip (zero mass: none).
    pub payload: TipPayload,
    /// Whether a payload was given (a zero one is not merged: the chain
    /// stays bit for bit the URDF's).
    #[serde(skip)]
    pub has_payload: bool,
}

impl ArmScenario {
    /// The arm's joint count N.
    pub fn joint_count(&self) -> usize {
        self.joint_count
    }

    /// The task dimension m.
    pub fn task_dimension(&self) -> usize {
        resolve::task_dimension(self.config.task.kind, self.joint_count)
    }

    /// Control time t_k = k T (s).
    pub fn time_of_step(&self, k: u64) -> f64 {
        k as f64 * self.control_period_s
    }
}

/// Code generic over the joint count, run by [`dispatch`] with the
/// scenario's N.
pub trait WithJointCount {
    /// What the visitor returns.
    type Output;
    /// Runs with `N` = the scenario's joint count.
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>;
}

/// Calls `visitor` with the scenario's joint count as the const N (each of
/// [`SUPPORTED_JOINT_COUNTS`]); an error only for a count outside them,
/// which [`ArmScenario::new`] has already refused.
pub fn dispatch<V: WithJointCount>(
    scenario: &ArmScenario,
    visitor: V,
) -> Result<V::Output, SettingsError> {
    match scenario.joint_count {
        2 => Ok(visitor.run::<2>(scenario)),
        3 => Ok(visitor.run::<3>(scenario)),
        6 => Ok(visitor.run::<6>(scenario)),
        7 => Ok(visitor.run::<7>(scenario)),
        n => Err(invalid(
            "robot.urdf",
            format!("arm scenarios run {SUPPORTED_JOINT_COUNTS:?} joints, not {n}"),
        )),
    }
}
