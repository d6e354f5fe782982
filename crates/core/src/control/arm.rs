//! One control cycle of an `N`-joint arm, over any model of it (a serial
//! chain, or the SCARA's closed form: [`ScaraController`](super::ScaraController)).
//! Sample the path at t_k, linearise the
//! task at the measured state with the controller's model, run the law
//! (RMAC, pointwise optimal, PD-optimal or the MPC, [`crate::arm`], the
//! MPC with the path ahead), bound the torque and watch the tracking.
//!
//! The laws are const-generic in the task dimension and in the sizes of
//! their QPs (`2 M` gains, `2 N + 2 M` rows), which stable Rust cannot
//! compute from `N`; [`SupportedJoints`] names those sizes for each joint
//! count in [`SUPPORTED_JOINT_COUNTS`], so an [`ArmController<N>`] exists
//! for exactly those `N`.

mod start;
pub use start::{start_state, StartError};

use super::tracking::{TrackingMonitor, TrackingSettings};
use crate::arm::{
    ArmLaw, ArmLawOutput, ArmMpc, ArmMpcSettings, ArmPdOptimal, ArmPdOptimalSettings,
    ArmPointwiseOptimal, ArmPointwiseOptimalSettings, ArmPreview, ArmRmac, ArmRmacSettings,
    ArmState, ArmTask, ArmTorqueLimits, BoundedArmTorque, JointDampingReference, JointSpaceTask,
    NullSpacePosture, PlanarTipTask, TaskLinearisation, TaskPreview, TipPoseTask, TipPositionTask,
};
use crate::identification::{IdentifiableModel, OnlineIdentification};
use crate::law::{Fallback, PdTarget, SingularityDamping};
use crate::model::chain::{JointVector, SerialChain};
use crate::model::ArmDynamics;
use crate::path::{
    AnyPath, Circle3, JointPath, JointSample, JointTrajectory, Line3, Path, PathSample,
    PointSample, PoseSample, SpacePath,
};
use crate::qp::{BoxQpSettings, HildrethSettings, QpStatus};
use crate::settings::SettingsError;
use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

/// Most task coordinates a step reports (the wire's `MAX_TASK_DIMENSION`).
pub const MAX_TASK_DIMENSION: usize = 8;

/// Most segments of a multi-segment joint trajectory.
pub const MAX_JOINT_SEGMENTS: usize = 8;

/// The joint counts an [`ArmController`] is built for (see [`SupportedJoints`]).
pub const SUPPORTED_JOINT_COUNTS: [usize; 4] = [2, 3, 6, 7];

/// What the arm tracks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmTaskKind {
    /// The joints follow a joint trajectory (task dimension N).
    Joint,
    /// The tip's x and y follow a path (task dimension 2; the path's z and
    /// the tip's z are reported but not tracked).
    PlanarTip,
    /// The tip position follows a 3-D path (task dimension 3).
    TipPosition,
    /// The tip frame follows a 3-D path holding `orientation` (base frame;
    /// task dimension 6).
    Pose {
        /// The tip frame's orientation to hold.
        orientation: UnitQuaternion<f64>,
    },
}

impl ArmTaskKind {
    /// The task dimension m for an arm of `joints` joints.
    pub fn dimension(&self, joints: usize) -> usize {
        match self {
            Self::Joint => joints,
            Self::PlanarTip => 2,
            Self::TipPosition => 3,
            Self::Pose { .. } => 6,
        }
    }

    /// The name used in config files (`joint`, `planar-tip`, `tip-position`, `pose`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Joint => "joint",
            Self::PlanarTip => "planar-tip",
            Self::TipPosition => "tip-position",
            Self::Pose { .. } => "pose",
        }
    }
}

/// The desired motion: a joint trajectory (for the joint task) or a tip
/// path in 3-D (for the tip tasks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmPath<const N: usize> {
    /// A joint quintic (one segment) or multi-segment joint trajectory.
    Joint(JointTrajectory<N, MAX_JOINT_SEGMENTS>),
    /// A straight tip line, rest to rest.
    Line(Line3),
    /// A tip circle in any plane.
    Circle(Circle3),
    /// A tip path in the base's x-y plane (z = 0): the SCARA scenario's
    /// circle or line.
    Planar(AnyPath),
}

impl<const N: usize> ArmPath<N> {
    /// How long the path runs (s).
    pub fn duration_s(&self) -> f64 {
        match self {
            Self::Joint(p) => p.duration_s(),
            Self::Line(p) => p.duration_s(),
            Self::Circle(p) => p.duration_s(),
            Self::Planar(p) => p.duration_s(),
        }
    }

    /// The tip path's sample at `t_s`; `None` for a joint trajectory.
    pub fn point(&self, t_s: f64) -> Option<PointSample> {
        self.tip().map(|p| p.sample(t_s))
    }

    /// The tip path; `None` for a joint trajectory.
    fn tip(&self) -> Option<TipPath> {
        match *self {
            Self::Joint(_) => None,
            Self::Line(p) => Some(TipPath::Line(p)),
            Self::Circle(p) => Some(TipPath::Circle(p)),
            Self::Planar(p) => Some(TipPath::Planar(p)),
        }
    }
}

/// A tip path of the tip tasks.
#[derive(Debug, Clone, Copy, PartialEq)]
enum TipPath {
    Line(Line3),
    Circle(Circle3),
    Planar(AnyPath),
}

impl TipPath {
    fn sample(&self, t_s: f64) -> PointSample {
        match self {
            Self::Line(p) => p.sample(t_s),
            Self::Circle(p) => p.sample(t_s),
            Self::Planar(p) => p.sample(t_s).into(),
        }
    }

    /// The sample at `t_s` in the x-y plane, for the planar tip task (a
    /// planar path's own sample, bit for bit).
    fn planar_sample(&self, t_s: f64) -> PathSample {
        self.sample_with_planar(t_s).1
    }

    /// The sample at `t_s` in 3-D and in the x-y plane, the path sampled
    /// once.
    fn sample_with_planar(&self, t_s: f64) -> (PointSample, PathSample) {
        match self {
            Self::Planar(p) => {
                let s = p.sample(t_s);
                (s.into(), s)
            }
            Self::Line(_) | Self::Circle(_) => {
                let p = self.sample(t_s);
                (p, p.into())
            }
        }
    }
}

/// Which law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ArmLawKind {
    /// Resolved motion acceleration control, clipped.
    Rmac,
    /// Spong's pointwise optimal control.
    PointwiseOptimal,
    /// The paper's pointwise PD-optimal control (the default).
    #[default]
    PdOptimal,
    /// The model-predictive law ([`ArmMpc`]).
    Mpc,
}

impl ArmLawKind {
    /// The paper's three laws, in its order (what `compare` sweeps).
    pub const PAPER: [Self; 3] = [Self::Rmac, Self::PointwiseOptimal, Self::PdOptimal];

    /// Every kind: the paper's three, then the MPC.
    pub const ALL: [Self; 4] = [
        Self::Rmac,
        Self::PointwiseOptimal,
        Self::PdOptimal,
        Self::Mpc,
    ];

    /// The name used in config files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rmac => "rmac",
            Self::PointwiseOptimal => "pointwise-optimal",
            Self::PdOptimal => "pd-optimal",
            Self::Mpc => "mpc",
        }
    }
}

/// The law and its settings for any task dimension: per-axis values are
/// given for up to [`MAX_TASK_DIMENSION`] axes, of which the task's first m
/// are used. Checked when the controller is built, by the law's own
/// settings check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLawChoice {
    /// Which law.
    pub kind: ArmLawKind,
    /// Velocity gains of RMAC's and pointwise optimal's reference (1/s).
    pub kv_per_s: [f64; MAX_TASK_DIMENSION],
    /// Position gains of RMAC's and pointwise optimal's reference (1/s²).
    pub kp_per_s2: [f64; MAX_TASK_DIMENSION],
    /// Objective weights of the two QP laws (dimensionless, > 0).
    pub q_weights: [f64; MAX_TASK_DIMENSION],
    /// Inverse-Jacobian damping near singularities.
    pub damping: SingularityDamping,
    /// PD-optimal's target (`horizon`, `literal` or `feasible-horizon`).
    pub pd_target: PdTarget,
    /// PD-optimal's horizon (s); the shortest of `feasible-horizon`.
    pub pd_horizon_s: f64,
    /// PD-optimal `feasible-horizon`: the longest horizon (s).
    pub pd_max_horizon_s: f64,
    /// PD-optimal `feasible-horizon`: the target torque's reach beyond the
    /// bound (factor >= 1).
    pub pd_target_overdrive: f64,
    /// PD-optimal `feasible-horizon`: the horizon's release time constant (s).
    pub pd_horizon_release_s: f64,
    /// PD-optimal's optional joint rate limit one period ahead, per joint
    /// (rad/s, m/s; the first N entries are used).
    pub pd_joint_velocity_limit_rad_s: Option<[f64; MAX_TASK_DIMENSION]>,
    /// PD-optimal's optional torque rate limit, per joint (N·m/s, N/s; the
    /// first N entries are used).
    pub pd_torque_rate_limit_nm_s: Option<[f64; MAX_TASK_DIMENSION]>,
    /// Control period T of PD-optimal's rate rows and horizon release (s).
    pub control_period_s: f64,
    /// PD-optimal's ridge relative to the Hessian's trace.
    pub pd_ridge_relative: f64,
    /// Pointwise optimal's ridge relative to the Hessian's trace.
    pub pointwise_ridge_relative: f64,
    /// Pointwise optimal's null-space weight w₀ (redundant arms).
    pub null_space_weight: f64,
    /// Hildreth solver settings of the QP laws.
    pub qp: HildrethSettings,
    /// The model-predictive law's settings (it shares `q_weights` and
    /// `damping`).
    pub mpc: ArmMpcChoice,
}

/// The model-predictive law's weights and solver, for any task dimension
/// and joint count (the `[law.mpc]` table of an arm scenario; see
/// [`ArmMpcSettings`]). It shares `q_weights` and `damping` with the other
/// laws; the control period and the joints' rate limits come from the
/// scenario's `[timing]` and `[safety]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmMpcWeights {
    /// Weight of the task rate error against the position error (s, >= 0).
    pub velocity_weight_s: f64,
    /// Torque-rate penalty, torques in units of their bound (s, >= 0).
    pub torque_rate_weight_s: f64,
    /// Joint-rate damping of a redundant arm (mm²·s²/rad², >= 0).
    pub null_damping_s2: f64,
    /// Null-space joint-rate damping of a redundant arm (mm²·s²/rad², >= 0;
    /// 0: off).
    pub null_space_damping_s2: f64,
    /// What `null_damping_s2` measures the joint rates against: the
    /// task's least-norm joint rate (`"task-rate"`, the default) or rest
    /// (`"rest"`).
    pub null_damping_reference: JointDampingReference,
    /// Weight toward the `[posture]`, when one is given (mm²/rad², >= 0).
    pub posture_weight: f64,
    /// The joint-rate penalty and the rate guard start this fraction below
    /// each joint's rate limit (in [0, 1)).
    pub rate_margin: f64,
    /// Most DDP iterations per control cycle (1 to 10).
    pub iterations: u32,
    /// With more than one iteration, a cycle stops after an iteration that
    /// lowered the plan's cost by at most this (mm² times control periods,
    /// >= 0; 0: always `iterations`).
    pub converged_decrease: f64,
    /// Each interval's box QP (`[law.mpc.qp]`).
    pub qp: BoxQpSettings,
}

impl Default for ArmMpcWeights {
    fn default() -> Self {
        let d = ArmMpcSettings::<1>::default();
        Self {
            velocity_weight_s: d.velocity_weight_s,
            torque_rate_weight_s: d.torque_rate_weight_s,
            null_damping_s2: d.null_damping_s2,
            null_space_damping_s2: d.null_space_damping_s2,
            null_damping_reference: d.null_damping_reference,
            posture_weight: d.posture_weight,
            rate_margin: d.rate_margin,
            iterations: d.iterations,
            converged_decrease: d.converged_decrease,
            qp: d.qp,
        }
    }
}

impl ArmMpcWeights {
    /// The law's settings of a task of dimension `M` with these weights,
    /// the other settings at their defaults.
    pub fn settings<const M: usize>(&self) -> ArmMpcSettings<M> {
        ArmMpcSettings {
            velocity_weight_s: self.velocity_weight_s,
            torque_rate_weight_s: self.torque_rate_weight_s,
            null_damping_s2: self.null_damping_s2,
            null_space_damping_s2: self.null_space_damping_s2,
            null_damping_reference: self.null_damping_reference,
            posture_weight: self.posture_weight,
            rate_margin: self.rate_margin,
            iterations: self.iterations,
            converged_decrease: self.converged_decrease,
            qp: self.qp,
            ..ArmMpcSettings::default()
        }
    }

    /// Checks every weight and the solver settings, as the law does (a
    /// field named without a prefix).
    pub fn validate(&self) -> Result<(), SettingsError> {
        self.settings::<1>().validate()
    }
}

/// The model-predictive law's settings for any task dimension and joint
/// count: its weights, and what the scenario fills in (the control period
/// and the joints' rate limits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMpcChoice {
    /// The weights and solver.
    pub weights: ArmMpcWeights,
    /// Control period (s).
    pub control_period_s: f64,
    /// Each joint's rate limit (rad/s, m/s; infinite: none), first N used.
    pub rate_limit_rad_s: [f64; MAX_TASK_DIMENSION],
}

impl Default for ArmMpcChoice {
    fn default() -> Self {
        Self {
            weights: ArmMpcWeights::default(),
            control_period_s: ArmMpcSettings::<1>::default().control_period_s,
            rate_limit_rad_s: [f64::INFINITY; MAX_TASK_DIMENSION],
        }
    }
}

impl Default for ArmLawChoice {
    /// PD-optimal with its defaults; reference gains kv = 40 /s, kp = 400 /s²
    /// (critically damped at 20 rad/s) for the fixed-gain laws.
    fn default() -> Self {
        let pd = ArmPdOptimalSettings::<1, 1>::default();
        let po = ArmPointwiseOptimalSettings::<1>::uniform(40.0, 400.0);
        Self {
            kind: ArmLawKind::PdOptimal,
            kv_per_s: [40.0; MAX_TASK_DIMENSION],
            kp_per_s2: [400.0; MAX_TASK_DIMENSION],
            q_weights: [1.0; MAX_TASK_DIMENSION],
            damping: SingularityDamping::default(),
            pd_target: pd.target,
            pd_horizon_s: pd.horizon_s,
            pd_max_horizon_s: pd.max_horizon_s,
            pd_target_overdrive: pd.target_overdrive,
            pd_horizon_release_s: pd.horizon_release_s,
            pd_joint_velocity_limit_rad_s: None,
            pd_torque_rate_limit_nm_s: None,
            control_period_s: pd.control_period_s,
            pd_ridge_relative: pd.ridge_relative,
            pointwise_ridge_relative: po.ridge_relative,
            null_space_weight: po.null_space_weight,
            qp: HildrethSettings::default(),
            mpc: ArmMpcChoice::default(),
        }
    }
}

fn first<const M: usize>(values: &[f64; MAX_TASK_DIMENSION]) -> [f64; M] {
    std::array::from_fn(|i| values[i])
}

impl ArmLawChoice {
    /// RMAC's settings for a task of dimension `M`, checked by the law's
    /// own check.
    pub fn rmac<const M: usize>(&self) -> Result<ArmRmacSettings<M>, SettingsError> {
        let s = ArmRmacSettings {
            kv: first(&self.kv_per_s),
            kp: first(&self.kp_per_s2),
            damping: self.damping,
        };
        s.validate().map(|_| s)
    }

    /// Pointwise optimal's settings for a task of dimension `M`, checked.
    pub fn pointwise_optimal<const M: usize>(
        &self,
    ) -> Result<ArmPointwiseOptimalSettings<M>, SettingsError> {
        let s = ArmPointwiseOptimalSettings {
            kv: first(&self.kv_per_s),
            kp: first(&self.kp_per_s2),
            q_weights: first(&self.q_weights),
            ridge_relative: self.pointwise_ridge_relative,
            null_space_weight: self.null_space_weight,
            damping: self.damping,
            qp: self.qp,
        };
        s.validate().map(|_| s)
    }

    /// PD-optimal's settings for `N` joints and a task of dimension `M`,
    /// checked.
    pub fn pd_optimal<const N: usize, const M: usize>(
        &self,
    ) -> Result<ArmPdOptimalSettings<N, M>, SettingsError> {
        let s = ArmPdOptimalSettings {
            q_weights: first(&self.q_weights),
            target: self.pd_target,
            horizon_s: self.pd_horizon_s,
            max_horizon_s: self.pd_max_horizon_s,
            target_overdrive: self.pd_target_overdrive,
            horizon_release_s: self.pd_horizon_release_s,
            ridge_relative: self.pd_ridge_relative,
            control_period_s: self.control_period_s,
            joint_velocity_limit_rad_s: self.pd_joint_velocity_limit_rad_s.as_ref().map(first),
            torque_rate_limit_nm_s: self.pd_torque_rate_limit_nm_s.as_ref().map(first),
            damping: self.damping,
            qp: self.qp,
        };
        s.validate().map(|_| s)
    }

    /// The model-predictive law's settings for a task of dimension `M`,
    /// checked (a refusal named `mpc.<field>`).
    pub fn mpc<const M: usize>(&self) -> Result<ArmMpcSettings<M>, SettingsError> {
        let s = ArmMpcSettings {
            q_weights: first(&self.q_weights),
            control_period_s: self.mpc.control_period_s,
            damping: self.damping,
            ..self.mpc.weights.settings()
        };
        s.validate().map_err(|e| e.within("mpc")).map(|_| s)
    }
}

/// The joint counts an [`ArmController`] exists for: `Joints<N>` implements
/// this for each `N` in [`SUPPORTED_JOINT_COUNTS`], naming the law types
/// whose QP sizes depend on `N` (pointwise optimal: `2 N` rows; PD-optimal:
/// `2 m` gains and `2 N + 2 m` rows for each task dimension m; the MPC:
/// its state of 2 N).
pub trait SupportedJoints<const N: usize, D: ArmDynamics<N> + ?Sized = SerialChain<N>> {
    /// Pointwise optimal for a task of dimension `M`.
    type PointwiseOptimal<const M: usize>: ArmLaw<N, M, D> + Clone + std::fmt::Debug;
    /// PD-optimal for the joint task (m = N).
    type PdOptimalJoint: ArmLaw<N, N, D> + Clone + std::fmt::Debug;
    /// PD-optimal for the planar tip task (m = 2).
    type PdOptimalPlanar: ArmLaw<N, 2, D> + Clone + std::fmt::Debug;
    /// PD-optimal for the tip-position task (m = 3).
    type PdOptimalPosition: ArmLaw<N, 3, D> + Clone + std::fmt::Debug;
    /// PD-optimal for the pose task (m = 6).
    type PdOptimalPose: ArmLaw<N, 6, D> + Clone + std::fmt::Debug;
    /// The MPC for a task of dimension `M`.
    type Mpc<const M: usize>: ArmLaw<N, M, D> + Clone + std::fmt::Debug;

    /// An MPC law with each joint's rate limit (rad/s, m/s).
    fn mpc<const M: usize>(
        settings: ArmMpcSettings<M>,
        limits: ArmTorqueLimits<N>,
        rate_limit_rad_s: [f64; N],
        posture: Option<NullSpacePosture<N>>,
    ) -> Self::Mpc<M>;

    /// A pointwise optimal law.
    fn pointwise_optimal<const M: usize>(
        settings: ArmPointwiseOptimalSettings<M>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self::PointwiseOptimal<M>;
    /// A PD-optimal law for the joint task.
    fn pd_optimal_joint(
        settings: ArmPdOptimalSettings<N, N>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self::PdOptimalJoint;
    /// A PD-optimal law for the planar tip task.
    fn pd_optimal_planar(
        settings: ArmPdOptimalSettings<N, 2>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self::PdOptimalPlanar;
    /// A PD-optimal law for the tip-position task.
    fn pd_optimal_position(
        settings: ArmPdOptimalSettings<N, 3>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self::PdOptimalPosition;
    /// A PD-optimal law for the pose task.
    fn pd_optimal_pose(
        settings: ArmPdOptimalSettings<N, 6>,
        limits: ArmTorqueLimits<N>,
        posture: Option<NullSpacePosture<N>>,
    ) -> Self::PdOptimalPose;
}

/// The marker type [`SupportedJoints`] is implemented on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Joints<const N: usize>;

macro_rules! supported_joints {
    ($($n:literal: $po:literal, $jg:literal, $jr:literal, $planar:literal, $position:literal, $pose:literal;)*) => {$(
        impl<D: ArmDynamics<$n> + ?Sized> SupportedJoints<$n, D> for Joints<$n> {
            type PointwiseOptimal<const M: usize> = ArmPointwiseOptimal<$n, M, $po>;
            type PdOptimalJoint = ArmPdOptimal<$n, $n, $jg, $jr>;
            type PdOptimalPlanar = ArmPdOptimal<$n, 2, 4, $planar>;
            type PdOptimalPosition = ArmPdOptimal<$n, 3, 6, $position>;
            type PdOptimalPose = ArmPdOptimal<$n, 6, 12, $pose>;
            type Mpc<const M: usize> = ArmMpc<$n, M, $po>;

            fn mpc<const M: usize>(
                settings: ArmMpcSettings<M>,
                limits: ArmTorqueLimits<$n>,
                rate_limit_rad_s: [f64; $n],
                posture: Option<NullSpacePosture<$n>>,
            ) -> Self::Mpc<M> {
                ArmMpc::new(settings, limits, rate_limit_rad_s, posture)
            }

            fn pointwise_optimal<const M: usize>(
                settings: ArmPointwiseOptimalSettings<M>,
                limits: ArmTorqueLimits<$n>,
                posture: Option<NullSpacePosture<$n>>,
            ) -> Self::PointwiseOptimal<M> {
                ArmPointwiseOptimal::new(settings, limits, posture)
            }
            fn pd_optimal_joint(
                settings: ArmPdOptimalSettings<$n, $n>,
                limits: ArmTorqueLimits<$n>,
                posture: Option<NullSpacePosture<$n>>,
            ) -> Self::PdOptimalJoint {
                ArmPdOptimal::new(settings, limits, posture)
            }
            fn pd_optimal_planar(
                settings: ArmPdOptimalSettings<$n, 2>,
                limits: ArmTorqueLimits<$n>,
                posture: Option<NullSpacePosture<$n>>,
            ) -> Self::PdOptimalPlanar {
                ArmPdOptimal::new(settings, limits, posture)
            }
            fn pd_optimal_position(
                settings: ArmPdOptimalSettings<$n, 3>,
                limits: ArmTorqueLimits<$n>,
                posture: Option<NullSpacePosture<$n>>,
            ) -> Self::PdOptimalPosition {
                ArmPdOptimal::new(settings, limits, posture)
            }
            fn pd_optimal_pose(
                settings: ArmPdOptimalSettings<$n, 6>,
                limits: ArmTorqueLimits<$n>,
                posture: Option<NullSpacePosture<$n>>,
            ) -> Self::PdOptimalPose {
                ArmPdOptimal::new(settings, limits, posture)
            }
        }
    )*};
}

// N: pointwise rows 2N (also the MPC's state size); joint-task gains 2N,
// rows 6N; PD-optimal rows 4N + 4 (planar), 4N + 6 (position), 4N + 12
// (pose) (2N torque, 2M sign, 2N optional velocity rows).
supported_joints! {
    2: 4, 4, 12, 12, 14, 20;
    3: 6, 6, 18, 16, 18, 24;
    6: 12, 12, 36, 28, 30, 36;
    7: 14, 14, 42, 32, 34, 40;
}

/// One of the four laws for a task of dimension `M`.
#[derive(Debug, Clone)]
enum LawOf<const N: usize, const M: usize, Po, Pd, Mp> {
    Rmac(ArmRmac<N, M>),
    PointwiseOptimal(Po),
    PdOptimal(Pd),
    Mpc(Mp),
}

impl<const N: usize, const M: usize, D, Po, Pd, Mp> ArmLaw<N, M, D> for LawOf<N, M, Po, Pd, Mp>
where
    D: ArmDynamics<N> + ?Sized,
    Po: ArmLaw<N, M, D>,
    Pd: ArmLaw<N, M, D>,
    Mp: ArmLaw<N, M, D>,
{
    fn step(
        &mut self,
        chain: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) -> ArmLawOutput<N, M> {
        match self {
            Self::Rmac(l) => l.step(chain, state, task),
            Self::PointwiseOptimal(l) => l.step(chain, state, task),
            Self::PdOptimal(l) => l.step(chain, state, task),
            Self::Mpc(l) => l.step(chain, state, task),
        }
    }

    fn step_with_preview(
        &mut self,
        chain: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
        preview: &dyn ArmPreview<N, M, D>,
    ) -> ArmLawOutput<N, M> {
        match self {
            Self::Rmac(l) => l.step_with_preview(chain, state, task, preview),
            Self::PointwiseOptimal(l) => l.step_with_preview(chain, state, task, preview),
            Self::PdOptimal(l) => l.step_with_preview(chain, state, task, preview),
            Self::Mpc(l) => l.step_with_preview(chain, state, task, preview),
        }
    }

    fn reset(&mut self) {
        match self {
            Self::Rmac(l) => ArmLaw::<N, M, D>::reset(l),
            Self::PointwiseOptimal(l) => l.reset(),
            Self::PdOptimal(l) => l.reset(),
            Self::Mpc(l) => l.reset(),
        }
    }
}

/// The law `$law` (an [`ArmLawChoice`]) for a task of dimension `$m`,
/// PD-optimal built by `SupportedJoints::$pd`; `?` on a setting the law's
/// own check refuses (named `law.<field>`). Used where `N` is in scope.
macro_rules! law_of {
    ($law:expr, $limits:expr, $posture:expr, $m:tt, $pd:ident) => {{
        let law: &ArmLawChoice = $law;
        let within = |e: SettingsError| e.within("law");
        match law.kind {
            ArmLawKind::Rmac => LawOf::Rmac(ArmRmac::new(
                law.rmac::<$m>().map_err(within)?,
                $limits,
                $posture,
            )),
            ArmLawKind::PointwiseOptimal => {
                LawOf::PointwiseOptimal(<Joints<N> as SupportedJoints<N, D>>::pointwise_optimal(
                    law.pointwise_optimal::<$m>().map_err(within)?,
                    $limits,
                    $posture,
                ))
            }
            ArmLawKind::PdOptimal => LawOf::PdOptimal(<Joints<N> as SupportedJoints<N, D>>::$pd(
                law.pd_optimal::<N, $m>().map_err(within)?,
                $limits,
                $posture,
            )),
            ArmLawKind::Mpc => LawOf::Mpc(<Joints<N> as SupportedJoints<N, D>>::mpc(
                law.mpc::<$m>().map_err(within)?,
                $limits,
                first(&law.mpc.rate_limit_rad_s),
                $posture,
            )),
        }
    }};
}

type PoOf<const N: usize, const M: usize, D> =
    <Joints<N> as SupportedJoints<N, D>>::PointwiseOptimal<M>;
type MpOf<const N: usize, const M: usize, D> = <Joints<N> as SupportedJoints<N, D>>::Mpc<M>;
type PdOf<const N: usize, D> = <Joints<N> as SupportedJoints<N, D>>::PdOptimalJoint;
type PlanarOf<const N: usize, D> = <Joints<N> as SupportedJoints<N, D>>::PdOptimalPlanar;
type PositionOf<const N: usize, D> = <Joints<N> as SupportedJoints<N, D>>::PdOptimalPosition;
type PoseOf<const N: usize, D> = <Joints<N> as SupportedJoints<N, D>>::PdOptimalPose;

/// The task, its path and its law, over the controller's model `D`.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
enum TaskLaw<const N: usize, D>
where
    D: ArmDynamics<N>,
    Joints<N>: SupportedJoints<N, D>,
{
    Joint {
        path: JointTrajectory<N, MAX_JOINT_SEGMENTS>,
        law: LawOf<N, N, PoOf<N, N, D>, PdOf<N, D>, MpOf<N, N, D>>,
    },
    Planar {
        path: TipPath,
        law: LawOf<N, 2, PoOf<N, 2, D>, PlanarOf<N, D>, MpOf<N, 2, D>>,
    },
    Position {
        path: TipPath,
        law: LawOf<N, 3, PoOf<N, 3, D>, PositionOf<N, D>, MpOf<N, 3, D>>,
    },
    Pose {
        path: TipPath,
        orientation: UnitQuaternion<f64>,
        law: LawOf<N, 6, PoOf<N, 6, D>, PoseOf<N, D>, MpOf<N, 6, D>>,
    },
}

/// What one cycle computed: exactly what the arm's telemetry carries from
/// the law. Task coordinates beyond `task_dimension` are 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmControlStep<const N: usize> {
    /// Control time t_k (s).
    pub t_s: f64,
    /// Desired tip position, base frame (m); for the joint task the tip of
    /// the desired joints by the controller's model.
    pub desired_tip_m: [f64; 3],
    /// Measured tip position by the controller's model (m).
    pub actual_tip_m: [f64; 3],
    /// Tip position error desired − actual (m).
    pub error_m: [f64; 3],
    /// Task dimension m.
    pub task_dimension: u32,
    /// The law's task error x_d − x in its task coordinates (m, rad).
    pub task_error: [f64; MAX_TASK_DIMENSION],
    /// Torque to command (N·m, N): finite and within the bound, by its type.
    pub tau: BoundedArmTorque<N>,
    /// Velocity gains per task coordinate (1/s).
    pub kv_per_s: [f64; MAX_TASK_DIMENSION],
    /// Position gains per task coordinate (1/s²).
    pub kp_per_s2: [f64; MAX_TASK_DIMENSION],
    /// QP sweeps; 0 for RMAC.
    pub qp_iterations: u32,
    /// QP outcome; `None` for RMAC.
    pub qp_status: Option<QpStatus>,
    /// Bit i set when joint i's torque is at its bound.
    pub active_bounds: u32,
    /// Fallback used, if any.
    pub fallback: Fallback,
    /// True from the cycle at which the path was lost on (see
    /// [`tracking`](super::tracking)).
    pub tracking_lost: bool,
}

/// The tip error the tracking monitor watches (m): the distance in x-y for
/// the planar task, in 3-D for the others. Run summaries watch the same.
pub fn tracked_error(planar: bool, e: &[f64; 3]) -> f64 {
    if planar {
        e[0].hypot(e[1])
    } else {
        (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
    }
}

/// The controller's pure core for an `N`-joint arm: the controller's model
/// `D` (a serial chain, or the SCARA's closed form), path, task, law, bound
/// and tracking monitor. No IPC, no logging, no allocation in
/// [`ArmController::step`].
#[derive(Debug, Clone)]
pub struct ArmController<const N: usize, D = SerialChain<N>>
where
    D: IdentifiableModel<N>,
    Joints<N>: SupportedJoints<N, D>,
{
    model: D,
    task: TaskLaw<N, D>,
    limits: ArmTorqueLimits<N>,
    /// The null-space posture term every law of this controller gets.
    posture: Option<NullSpacePosture<N>>,
    law_kind: ArmLawKind,
    tracking: TrackingMonitor,
    /// Online estimate of the model's parameters (a chain's tip payload,
    /// the SCARA's masses); `None`: the model as configured.
    identification: Option<D::Identification>,
    /// When the run ends (s; infinite: no end): the MPC counts no error after it.
    run_end_s: f64,
}

impl<const N: usize, D> ArmController<N, D>
where
    D: IdentifiableModel<N>,
    Joints<N>: SupportedJoints<N, D>,
{
    /// A controller from its parts: the controller's `model` of the arm,
    /// the desired `path`, the `task` and `law` (checked here), the
    /// null-space `posture` term of a redundant arm (ignored when N equals
    /// the task dimension), the torque bound and when it counts the path as
    /// lost. Refuses a task of higher dimension than N or above
    /// [`MAX_TASK_DIMENSION`], a joint path for a tip task and a tip path
    /// for the joint task, naming the field (`task.kind`, `path.kind`,
    /// `law.<field>`).
    pub fn new(
        model: D,
        path: ArmPath<N>,
        task: ArmTaskKind,
        law: &ArmLawChoice,
        posture: Option<NullSpacePosture<N>>,
        limits: ArmTorqueLimits<N>,
        tracking: TrackingSettings,
    ) -> Result<Self, SettingsError> {
        let m = task.dimension(N);
        if m > N || m > MAX_TASK_DIMENSION {
            return Err(SettingsError::new(
                "task.kind",
                format!(
                    "{} has {m} task coordinates; an arm of {N} joints can track at most {}",
                    task.name(),
                    N.min(MAX_TASK_DIMENSION)
                ),
            ));
        }
        if let Some(p) = &posture {
            p.validate().map_err(|e| e.within("posture"))?;
        }
        tracking.validate().map_err(|e| e.within("tracking"))?;
        let tip_path = path.tip();
        let wrong_path = |wanted: &str| {
            SettingsError::new(
                "path.kind",
                format!("the {} task needs {wanted}", task.name()),
            )
        };
        let task = match task {
            ArmTaskKind::Joint => {
                let ArmPath::Joint(path) = path else {
                    return Err(wrong_path(
                        "a joint path (joint-quintic or joint-trajectory)",
                    ));
                };
                TaskLaw::Joint {
                    path,
                    law: law_of!(law, limits, posture, N, pd_optimal_joint),
                }
            }
            ArmTaskKind::PlanarTip => TaskLaw::Planar {
                path: tip_path.ok_or_else(|| wrong_path("a tip path (circle or line)"))?,
                law: law_of!(law, limits, posture, 2, pd_optimal_planar),
            },
            ArmTaskKind::TipPosition => TaskLaw::Position {
                path: tip_path.ok_or_else(|| wrong_path("a tip path (circle or line)"))?,
                law: law_of!(law, limits, posture, 3, pd_optimal_position),
            },
            ArmTaskKind::Pose { orientation } => {
                if !orientation.coords.iter().all(|v| v.is_finite()) {
                    return Err(SettingsError::new(
                        "task.orientation",
                        "must be a finite rotation",
                    ));
                }
                TaskLaw::Pose {
                    path: tip_path.ok_or_else(|| wrong_path("a tip path (circle or line)"))?,
                    orientation,
                    law: law_of!(law, limits, posture, 6, pd_optimal_pose),
                }
            }
        };
        Ok(Self {
            model,
            task,
            limits,
            posture,
            law_kind: law.kind,
            tracking: TrackingMonitor::new(tracking),
            identification: None,
            run_end_s: f64::INFINITY,
        })
    }

    /// The same controller for a run that ends at `run_end_s` (s): a
    /// planning law ([`ArmMpc`]) counts no error after it. Without it the
    /// run has no end.
    pub fn with_run_end(mut self, run_end_s: f64) -> Self {
        self.run_end_s = run_end_s;
        self
    }

    /// The same controller with an online estimate of its model's
    /// parameters (a chain's tip payload, the SCARA's masses; `None`, the
    /// default: the model as configured). Every law then runs on the
    /// estimator's model ([`OnlineIdentification::model`]), which is always
    /// valid; the kinematics stays the configured model's.
    pub fn with_identification(mut self, identification: Option<D::Identification>) -> Self {
        self.identification = identification;
        self
    }

    /// The online estimate, if the controller identifies its model.
    pub fn identification(&self) -> Option<&D::Identification> {
        self.identification.as_ref()
    }

    /// Replaces the law between two cycles by a fresh one built from `law`
    /// (any kind; checked here, naming the field `law.<field>`): the next
    /// [`step`](Self::step) runs it. The model, path, task, posture term,
    /// bound and tracking monitor stay; the new law starts without a warm
    /// start, as after [`reset`](Self::reset). On a refusal the running law
    /// is untouched. No allocation when `law` is valid (every law is
    /// fixed-size).
    pub fn set_law(&mut self, law: &ArmLawChoice) -> Result<(), SettingsError> {
        let (limits, posture) = (self.limits, self.posture);
        match &mut self.task {
            TaskLaw::Joint { law: running, .. } => {
                *running = law_of!(law, limits, posture, N, pd_optimal_joint);
            }
            TaskLaw::Planar { law: running, .. } => {
                *running = law_of!(law, limits, posture, 2, pd_optimal_planar);
            }
            TaskLaw::Position { law: running, .. } => {
                *running = law_of!(law, limits, posture, 3, pd_optimal_position);
            }
            TaskLaw::Pose { law: running, .. } => {
                *running = law_of!(law, limits, posture, 6, pd_optimal_pose);
            }
        }
        self.law_kind = law.kind;
        Ok(())
    }

    /// The kind of the law running.
    pub fn law_kind(&self) -> ArmLawKind {
        self.law_kind
    }

    /// The torque bound this controller enforces.
    pub fn limits(&self) -> &ArmTorqueLimits<N> {
        &self.limits
    }

    /// The controller's model of the arm the laws run on: the configured
    /// one, or the identified one when the controller identifies its payload.
    pub fn model(&self) -> &D {
        self.identification
            .as_ref()
            .map_or(&self.model, |id| id.model())
    }

    /// The task dimension m.
    pub fn task_dimension(&self) -> usize {
        match &self.task {
            TaskLaw::Joint { .. } => N,
            TaskLaw::Planar { .. } => 2,
            TaskLaw::Position { .. } => 3,
            TaskLaw::Pose { .. } => 6,
        }
    }

    /// Where the path wants the tip at `t_s` and where the measured `state`
    /// puts it, by the controller's model: (desired, actual, error) tip
    /// positions (m). Also for the cycles the law does not run; a
    /// non-finite state gives a non-finite tip and error.
    pub fn observe(&self, t_s: f64, state: &ArmState<N>) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let desired = match &self.task {
            TaskLaw::Joint { path, .. } => self.model.tip_position(&path.sample(t_s).position),
            TaskLaw::Planar { path, .. }
            | TaskLaw::Position { path, .. }
            | TaskLaw::Pose { path, .. } => path.sample(t_s).position,
        };
        tips(&self.model, desired, &state.q)
    }

    /// Runs one cycle at time `t_s` on the measured `state`.
    pub fn step(&mut self, t_s: f64, state: &ArmState<N>) -> ArmControlStep<N> {
        if let Some(id) = &mut self.identification {
            id.observe(t_s, state);
        }
        let configured = &self.model;
        let model = self
            .identification
            .as_ref()
            .map_or(configured, |id| id.model());
        let remaining_s = self.run_end_s - t_s;
        // The path is sampled once at t_k: the same sample is the law's
        // desired motion and the telemetry's desired tip.
        let (desired, (task_error, kv, kp, diagnostics, torque)) = match &mut self.task {
            TaskLaw::Joint { path, law } => {
                let path = &*path;
                let now = path.sample(t_s);
                let sample = |ahead: f64| -> JointSample<N> { path.sample(t_s + ahead) };
                let desired = configured.tip_position(&now.position);
                let out = unpack(law, model, state, &JointSpaceTask, now, sample, remaining_s);
                (desired, out)
            }
            TaskLaw::Planar { path, law } => {
                let path = &*path;
                let (point, now) = path.sample_with_planar(t_s);
                let sample = |ahead: f64| path.planar_sample(t_s + ahead);
                let out = unpack(law, model, state, &PlanarTipTask, now, sample, remaining_s);
                (point.position, out)
            }
            TaskLaw::Position { path, law } => {
                let path = &*path;
                let now = path.sample(t_s);
                let sample = |ahead: f64| path.sample(t_s + ahead);
                let out = unpack(
                    law,
                    model,
                    state,
                    &TipPositionTask,
                    now,
                    sample,
                    remaining_s,
                );
                (now.position, out)
            }
            TaskLaw::Pose {
                path,
                orientation,
                law,
            } => {
                let (path, orientation) = (&*path, *orientation);
                let point = path.sample(t_s);
                let now = PoseSample::fixed_orientation(point, orientation);
                let sample = |ahead: f64| {
                    PoseSample::fixed_orientation(path.sample(t_s + ahead), orientation)
                };
                let out = unpack(law, model, state, &TipPoseTask, now, sample, remaining_s);
                (point.position, out)
            }
        };
        let (desired_tip_m, actual_tip_m, error_m) = tips(configured, desired, &state.q);
        // The one check before the torque leaves the core, whatever the law returned.
        let (tau, active_bounds, finite) = self.limits.bound(&torque);
        let fallback = if finite {
            diagnostics.fallback
        } else {
            Fallback::ZeroTorque
        };
        if let Some(id) = &mut self.identification {
            id.commanded(t_s, state, &tau.nm());
        }
        let gains_finite = kv.iter().chain(kp.iter()).all(|g| g.is_finite());
        let (kv_per_s, kp_per_s2) = if gains_finite {
            (kv, kp)
        } else {
            ([0.0; MAX_TASK_DIMENSION], [0.0; MAX_TASK_DIMENSION])
        };
        let m = self.task_dimension();
        let planar = matches!(self.task, TaskLaw::Planar { .. });
        let tracking_lost = self.tracking.observe(t_s, tracked_error(planar, &error_m));
        ArmControlStep {
            t_s,
            desired_tip_m,
            actual_tip_m,
            error_m,
            task_dimension: m as u32,
            task_error,
            tau,
            kv_per_s,
            kp_per_s2,
            qp_iterations: diagnostics.qp_iterations,
            qp_status: diagnostics.qp_status,
            active_bounds,
            fallback,
            tracking_lost,
        }
    }

    /// The time (s) of the cycle at which the path was lost, if it was.
    pub fn tracking_lost_at_s(&self) -> Option<f64> {
        self.tracking.lost_at_s()
    }

    /// Forgets the law's carried state (the QP's warm start), e.g. after a
    /// fault or a restart; an identified payload stays, but its next
    /// equation starts at the next state (the torque applied in between is
    /// not the law's).
    pub fn reset(&mut self) {
        if let Some(id) = &mut self.identification {
            id.break_chain();
        }
        match &mut self.task {
            TaskLaw::Joint { law, .. } => law.reset(),
            TaskLaw::Planar { law, .. } => law.reset(),
            TaskLaw::Position { law, .. } => law.reset(),
            TaskLaw::Pose { law, .. } => law.reset(),
        }
    }
}

/// The telemetry's tip positions (m): `desired`, the tip of `model` at
/// `q`, and the error desired − actual.
fn tips<const N: usize, D: ArmDynamics<N>>(
    model: &D,
    desired: nalgebra::Vector3<f64>,
    q: &JointVector<N>,
) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let actual = model.tip_position(q);
    (desired.into(), actual.into(), (desired - actual).into())
}

/// What a law step gives, in the fixed-size form of [`ArmControlStep`]:
/// (task error, kv, kp, diagnostics, torque before the controller's bound).
type Unpacked<const N: usize> = (
    [f64; MAX_TASK_DIMENSION],
    [f64; MAX_TASK_DIMENSION],
    [f64; MAX_TASK_DIMENSION],
    crate::arm::ArmDiagnostics,
    JointVector<N>,
);

/// Steps `law` on `task` with the desired motion `now` at the control time
/// and `sample(ahead_s)` the path `ahead_s` after it, the run going on for
/// `remaining_s`.
fn unpack<const N: usize, const M: usize, D: ArmDynamics<N>, T: ArmTask<N, M>>(
    law: &mut impl ArmLaw<N, M, D>,
    model: &D,
    state: &ArmState<N>,
    task: &T,
    now: T::Desired,
    sample: impl Fn(f64) -> T::Desired,
    remaining_s: f64,
) -> Unpacked<N> {
    let linearised = task.linearise(model, state, &now);
    let preview = TaskPreview {
        task,
        sample,
        remaining_s,
    };
    let out = law.step_with_preview(model, state, &linearised, &preview);
    let mut e = [0.0; MAX_TASK_DIMENSION];
    let mut kv = [0.0; MAX_TASK_DIMENSION];
    let mut kp = [0.0; MAX_TASK_DIMENSION];
    for i in 0..M.min(MAX_TASK_DIMENSION) {
        e[i] = linearised.e[i];
        kv[i] = out.kv[i];
        kp[i] = out.kp[i];
    }
    (e, kv, kp, out.diagnostics, out.torque.nm())
}

/// The start posture's tip orientation, for a pose task that holds it.
pub fn tip_orientation<const N: usize>(
    model: &SerialChain<N>,
    q: &JointVector<N>,
) -> UnitQuaternion<f64> {
    model.tip_pose(q).rotation
}

#[cfg(test)]
mod tests;
