//! A model-predictive law for any serial arm of `N` joints and a task of
//! dimension `M`: one box-constrained DDP (iLQR) iteration per cycle over a
//! 100 ms plan, warm-started from the previous plan.
//!
//! # The plan
//!
//! The horizon is cut into [`MPC_INTERVALS`] intervals of
//! [`MPC_INTERVAL_PERIODS`] control periods (ten of one period, then nine
//! of ten: 100 periods, 100 ms at 1 kHz). The torque is held on each
//! interval and boxed by the bound; the first interval's torque is the one
//! commanded. Decision variables are torques in units of their bound,
//! `z = τ / τ_max` in [-1, 1].
//!
//! # Prediction
//!
//! The controller's model (any [`ArmDynamics`]: a [`SerialChain`] or the
//! SCARA's closed form) with the acceleration of the
//! interval's start held over the interval (a second-order Taylor step:
//! `q' = q + h q̇ + h²/2 q̈`, `q̇' = q̇ + h q̈`), one forward-dynamics call
//! per interval; its tangent comes from the model's exact forward-dynamics
//! derivatives ([`ArmDynamics::forward_dynamics_derivatives`]). The SCARA's
//! law discretises the same way.
//!
//! # Cost
//!
//! At the end of every interval, weighted by its length in periods, the
//! task error and its rate against the desired motion at that time (the
//! [`ArmPreview`]), in mm (mrad for an orientation):
//! `Σ Q_a (e_a² + w_v² ė_a²)`; the joint-rate penalty of the offline bound
//! (`rate_penalty (|q̇_i| − (1 − rate_margin) v_i)²` beyond 99 % of each
//! rate limit v_i: the safety layer refuses a state beyond it); for a
//! redundant arm (N > M) the joint-rate damping `null_damping_s2 |q̇|²`,
//! the optional null-space damping `null_space_damping_s2 |P q̇|²` (`P` the
//! task Jacobian's null-space projector) and,
//! with a [`NullSpacePosture`], `posture_weight |q − q_posture|²`. Per
//! interval the torque-rate penalty `torque_rate_weight_s |Δz|² / h`, Δz
//! counted from the torque commanded last cycle on the first interval and
//! from the nominal plan's previous interval on the others (decoupled so
//! that the recursion needs no extra state; exact on the first interval).
//!
//! # One iteration per cycle
//!
//! 1. **Shift.** The previous plan moved on by one period is the nominal
//!    plan; without one (first cycle, after a reset or a fallback), every
//!    interval takes RMAC's torque (kv = 40 /s, kp = 400 /s²) at the
//!    measured state, clipped.
//! 2. **Roll out** the nominal plan from the measured state, with the
//!    tangent (A_k, B_k) of every interval and the Gauss–Newton derivatives
//!    of the cost at every node (the task Jacobian of
//!    [`TaskLinearisation`]; the rate-error term's dependence on q dropped).
//! 3. **Backward pass**: the Riccati recursion of the value function's
//!    quadratic model; at each interval a box QP in the torque step
//!    ([`ProjectedNewton`], N variables), its feedback gain on the joints
//!    left free (clamped ones get none, as in Tassa, Mansard and Todorov's
//!    box-DDP, 2014).
//! 4. **Forward pass** with the feedback, the torques clipped into the box,
//!    steps α = 1, 1/2, … 1/128: the first that lowers the predicted cost
//!    is the new plan; none does: the nominal plan stays. A
//!    Levenberg–Marquardt term (relative to each interval's torque Hessian)
//!    carried from cycle to cycle shortens the Newton step after a cycle
//!    whose full step failed and lengthens it after one whose full step
//!    succeeded.
//!
//! Cost per cycle: O(K N³) with K = 19 intervals, instead of the condensed
//! QP's O((K N)³).
//!
//! # Outcomes
//!
//! The cost's rate penalty is soft; a **rate guard** then keeps each
//! joint's rate one period ahead, as the controller's model predicts it
//! under the first interval's torque, within `(1 − rate_margin)` of its
//! limit: where it is not, the first torque moves by the least that brings
//! the predicted rates inside (a box QP in the rate change, then clipped
//! into the torque box, which wins where the two conflict; the joints held
//! are reported as `qp_active_rows`). It holds exactly for the model: a
//! plant that differs from it (model error) can still cross a limit.
//!
//! Every torque leaves through [`ArmTorqueLimits::bound`]. Non-finite data
//! (state, model terms, a failed factorisation): the nominal plan's first
//! torque clipped (and guarded, when the state is finite),
//! [`Fallback::ShiftedPlan`], and the next cycle starts
//! cold. Nothing allocates in a step: the plan and the recursion's arrays
//! live in the law (boxed at construction).

use super::rmac::reference_acceleration;
use super::{
    after_bound, check_each, ArmDiagnostics, ArmLaw, ArmLawOutput, ArmLinearisation, ArmState,
    ArmTask, ArmTorqueLimits, NullSpacePosture, TaskLinearisation,
};
use crate::law::{Fallback, SingularityDamping};
use crate::model::chain::{JointMatrix, JointVector, SerialChain};
use crate::model::ArmDynamics;
use crate::qp::{BoxQp, BoxQpSettings, BoxQpStatus, ProjectedNewton, QpStatus};
use crate::settings::{at_least_one, non_negative, positive, SettingsError};
use nalgebra::{Cholesky, SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Number of plan intervals.
pub const MPC_INTERVALS: usize = 19;
/// Length of each plan interval in control periods (100 in all).
pub const MPC_INTERVAL_PERIODS: [u32; MPC_INTERVALS] = [
    1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 10, 10, 10, 10, 10, 10, 10, 10, 10,
];
/// Most DDP iterations per cycle.
pub const MAX_MPC_ITERATIONS: u32 = 10;
/// Task errors enter the cost in mm (and mrad): metres times this.
const COST_SCALE: f64 = 1e3;
/// Levenberg–Marquardt term added to every interval's torque Hessian
/// (per unit of bound squared).
const REGULARISATION: f64 = 1e-9;
/// Line-search steps tried, longest first.
const STEPS: [f64; 8] = [1.0, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625, 0.0078125];
/// The adaptive Levenberg–Marquardt factor's range (relative to the mean
/// diagonal of each interval's torque Hessian) and its change per cycle.
const MU_MIN: f64 = 1e-8;
const MU_MAX: f64 = 1.0;
const MU_FACTOR: f64 = 4.0;

const K: usize = MPC_INTERVALS;

/// Start of each interval in control periods (the last entry: 100).
const fn interval_starts() -> [u32; K + 1] {
    let mut s = [0; K + 1];
    let mut j = 0;
    while j < K {
        s[j + 1] = s[j] + MPC_INTERVAL_PERIODS[j];
        j += 1;
    }
    s
}
const STARTS: [u32; K + 1] = interval_starts();

/// The desired motion ahead of the control time, as the task sees it at a
/// predicted state of the controller's model `D`.
pub trait ArmPreview<const N: usize, const M: usize, D: ArmDynamics<N> + ?Sized = SerialChain<N>> {
    /// The task linearised at `state` of `model` against the desired motion
    /// `ahead_s` seconds after the control time (the plan's cost uses e, ė
    /// and J only: `jdot_qdot` may be zero).
    fn task_at(&self, model: &D, state: &ArmState<N>, ahead_s: f64) -> TaskLinearisation<N, M>;

    /// Whether the instant `ahead_s` after the control time is inside the
    /// run (a planning law counts no error after the run's end, so that a
    /// run that ends with its path does not brake for the path's hold).
    fn within_run(&self, ahead_s: f64) -> bool {
        let _ = ahead_s;
        true
    }
}

/// A preview from a task and a sampler of its desired motion: `sample(t)`
/// is the desired motion at `t` seconds after the control time.
#[derive(Debug, Clone, Copy)]
pub struct TaskPreview<'a, T, F> {
    /// The task.
    pub task: &'a T,
    /// The desired motion `t` seconds ahead.
    pub sample: F,
    /// How long after the control time the run goes on (s; infinite: no end).
    pub remaining_s: f64,
}

impl<const N: usize, const M: usize, T, F, D> ArmPreview<N, M, D> for TaskPreview<'_, T, F>
where
    T: ArmTask<N, M>,
    F: Fn(f64) -> T::Desired,
    D: ArmDynamics<N> + ?Sized,
{
    fn task_at(&self, model: &D, state: &ArmState<N>, ahead_s: f64) -> TaskLinearisation<N, M> {
        self.task
            .linearise_without_jdot(model, state, &(self.sample)(ahead_s))
    }

    fn within_run(&self, ahead_s: f64) -> bool {
        ahead_s <= self.remaining_s + 1e-9
    }
}

/// The preview of a law stepped without a path ([`ArmLaw::step`]): the
/// desired motion moved on at constant acceleration, the task's output
/// linear in q about the measured state (`x(q) ≈ x₀ + J (q − q₀)`).
#[derive(Debug, Clone, Copy)]
pub struct LinearisedPreview<const N: usize, const M: usize> {
    /// The task at the measured state.
    pub task: TaskLinearisation<N, M>,
    /// The measured state.
    pub state: ArmState<N>,
}

impl<const N: usize, const M: usize, D: ArmDynamics<N> + ?Sized> ArmPreview<N, M, D>
    for LinearisedPreview<N, M>
{
    fn task_at(&self, _model: &D, state: &ArmState<N>, ahead_s: f64) -> TaskLinearisation<N, M> {
        let t = &self.task;
        let desired_velocity = t.edot + t.jacobian * self.state.qd;
        TaskLinearisation {
            e: t.e
                + desired_velocity * ahead_s
                + t.desired_acceleration * (0.5 * ahead_s * ahead_s)
                - t.jacobian * (state.q - self.state.q),
            edot: desired_velocity + t.desired_acceleration * ahead_s - t.jacobian * state.qd,
            desired_acceleration: t.desired_acceleration,
            jacobian: t.jacobian,
            jdot_qdot: SVector::zeros(),
        }
    }
}

/// What the joint-rate damping of a redundant arm (`null_damping_s2`)
/// measures the joint rates against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JointDampingReference {
    /// The task's least-norm joint rate J⁺ẋ_d (ẋ_d the desired task rate,
    /// J⁺ the task Jacobian's right inverse, damped by 1e-9 of J Jᵀ's mean diagonal): damps the
    /// self-motion and the joints' departures from the task's own motion
    /// without resisting that motion (the default).
    #[default]
    TaskRate,
    /// Rest, `|q̇|²`: also resists the task's own joint motion, a steady
    /// lag (the law before 2026-12-25).
    Rest,
}

/// Settings of [`ArmMpc`] for a task of dimension `M`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMpcSettings<const M: usize> {
    /// Weight of each task axis's error (dimensionless, > 0).
    pub q_weights: [f64; M],
    /// Weight of the task rate error against the position error (s, >= 0):
    /// `e² + w_v² ė²`.
    pub velocity_weight_s: f64,
    /// Torque-rate penalty, torques in units of their bound (s, >= 0).
    pub torque_rate_weight_s: f64,
    /// Joint-rate damping of a redundant arm, `|q̇ − r|²` with `r` set by
    /// `null_damping_reference` (mm²·s²/rad², >= 0).
    pub null_damping_s2: f64,
    /// Damping of a redundant arm's null-space joint rates alone, `|P q̇|²`
    /// with `P` the task Jacobian's null-space projector (mm²·s²/rad²,
    /// >= 0; 0: off): damps the self-motion without the lag.
    pub null_space_damping_s2: f64,
    /// What `null_damping_s2` damps the joint rates toward.
    pub null_damping_reference: JointDampingReference,
    /// Weight toward the null-space posture, when one is given (mm²/rad², >= 0).
    pub posture_weight: f64,
    /// Weight of a joint rate beyond its limit's margin (mm²·s²/rad², >= 0).
    pub rate_penalty: f64,
    /// The rate penalty starts this fraction below each limit (in [0, 1)).
    pub rate_margin: f64,
    /// Most DDP iterations per cycle (1 to [`MAX_MPC_ITERATIONS`]).
    pub iterations: u32,
    /// With more than one iteration, a cycle stops after an iteration
    /// that lowered the plan's predicted cost by at most this (in the
    /// cost's units, mm² times control periods; >= 0; 0: every cycle runs
    /// all `iterations`). A steady cycle's warm-started plan then takes one
    /// iteration, a transient (the start, a model that changed under
    /// identification) more. Stopping early matters beyond compute: under
    /// a wrong model a cycle that converges its plan tracks worse than one
    /// that carries the corrections of the cycles before it.
    pub converged_decrease: f64,
    /// Control period (s, > 0).
    pub control_period_s: f64,
    /// Each interval's box QP.
    pub qp: BoxQpSettings,
    /// Inverse-Jacobian damping of the cold start's RMAC torque.
    pub damping: SingularityDamping,
}

impl<const M: usize> Default for ArmMpcSettings<M> {
    fn default() -> Self {
        Self {
            q_weights: [1.0; M],
            velocity_weight_s: 0.005,
            torque_rate_weight_s: 1e-4,
            null_damping_s2: 0.3,
            null_space_damping_s2: 0.3,
            null_damping_reference: JointDampingReference::TaskRate,
            posture_weight: 1e-3,
            rate_penalty: crate::offline::arm::RATE_PENALTY,
            rate_margin: crate::offline::arm::RATE_MARGIN,
            iterations: 1,
            converged_decrease: 30.0,
            control_period_s: 0.001,
            qp: BoxQpSettings::default(),
            damping: SingularityDamping::default(),
        }
    }
}

impl<const M: usize> ArmMpcSettings<M> {
    /// Checks every weight is finite and >= 0 (the axis weights > 0), the
    /// margin in [0, 1), the iterations in 1..=[`MAX_MPC_ITERATIONS`], the
    /// period > 0 and the solver settings.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_each("q_weights", &self.q_weights, true)?;
        non_negative("velocity_weight_s", self.velocity_weight_s)?;
        non_negative("torque_rate_weight_s", self.torque_rate_weight_s)?;
        non_negative("null_damping_s2", self.null_damping_s2)?;
        non_negative("null_space_damping_s2", self.null_space_damping_s2)?;
        non_negative("posture_weight", self.posture_weight)?;
        non_negative("rate_penalty", self.rate_penalty)?;
        if !(self.rate_margin >= 0.0 && self.rate_margin < 1.0) {
            return Err(SettingsError::new(
                "rate_margin",
                format!("{:?} must be a number in [0, 1)", self.rate_margin),
            ));
        }
        at_least_one("iterations", self.iterations)?;
        non_negative("converged_decrease", self.converged_decrease)?;
        if self.iterations > MAX_MPC_ITERATIONS {
            return Err(SettingsError::new(
                "iterations",
                format!("{} must be at most {MAX_MPC_ITERATIONS}", self.iterations),
            ));
        }
        positive("control_period_s", self.control_period_s)?;
        self.qp.validate().map_err(|e| e.within("qp"))?;
        self.damping.validate().map_err(|e| e.within("damping"))
    }
}

/// The plan, the nominal trajectory and the recursion's arrays (`S` = 2N).
#[derive(Debug, Clone)]
struct Work<const N: usize, const S: usize> {
    /// The plan, per interval, in units of the bound (inside [-1, 1]).
    plan: [JointVector<N>; K],
    /// Whether `plan` holds a previous cycle's plan.
    warm: bool,
    /// The torque commanded last cycle, in units of the bound.
    previous: Option<JointVector<N>>,
    /// Nominal states at the interval starts and at the end.
    xs: [SVector<f64, S>; K + 1],
    /// The tangent of each interval's step, in the structure of the
    /// Taylor step: `A = E + G [∂q̈/∂q  ∂q̈/∂q̇]` and `B = G (∂q̈/∂τ) diag(τ_max)`
    /// with `E = [[1, h], [0, 1]]` and `G = [h²/2; h]` (blocks of N), so that
    /// the backward pass multiplies N-wide blocks instead of 2N-square ones.
    d_q: [JointMatrix<N>; K],
    d_qd: [JointMatrix<N>; K],
    d_z: [JointMatrix<N>; K],
    /// Each node's cost model (node 0, the measured state, unused).
    l: [NodeQuadratic<N>; K + 1],
    lu: [JointVector<N>; K],
    luu: [JointMatrix<N>; K],
    feedforward: [JointVector<N>; K],
    /// The feedback gains on the joint positions and on the rates.
    feedback_q: [JointMatrix<N>; K],
    feedback_qd: [JointMatrix<N>; K],
    trial: [JointVector<N>; K],
    /// (nominal, accepted) predicted cost of the last cycle.
    costs: (f64, f64),
    /// The Levenberg–Marquardt factor: raised after a cycle whose full step
    /// did not lower the cost, lowered after one whose full step did.
    mu: f64,
}

/// The model-predictive law for `N` joints and a task of dimension `M`;
/// `S` must be 2 N (the state's size, which stable Rust cannot compute
/// from `N`).
#[derive(Debug, Clone)]
pub struct ArmMpc<const N: usize, const M: usize, const S: usize> {
    settings: ArmMpcSettings<M>,
    limits: ArmTorqueLimits<N>,
    /// Where the rate penalty starts per joint (rad/s, m/s).
    rate_threshold: JointVector<N>,
    posture: Option<NullSpacePosture<N>>,
    solver: ProjectedNewton,
    work: Box<Work<N, S>>,
}

fn state_of<const N: usize, const S: usize>(x: &SVector<f64, S>) -> ArmState<N> {
    ArmState {
        q: x.fixed_rows::<N>(0).into_owned(),
        qd: x.fixed_rows::<N>(N).into_owned(),
    }
}

fn vector_of<const N: usize, const S: usize>(s: &ArmState<N>) -> SVector<f64, S> {
    let mut x = SVector::<f64, S>::zeros();
    x.fixed_rows_mut::<N>(0).copy_from(&s.q);
    x.fixed_rows_mut::<N>(N).copy_from(&s.qd);
    x
}

/// A node cost's Gauss–Newton gradient and Hessian by the joint positions
/// and rates, in blocks of N (the cost has no position–rate cross term).
#[derive(Debug, Clone, Copy)]
struct NodeQuadratic<const N: usize> {
    gq: JointVector<N>,
    gv: JointVector<N>,
    hqq: JointMatrix<N>,
    hvv: JointMatrix<N>,
}

impl<const N: usize> NodeQuadratic<N> {
    const ZERO: Self = Self {
        gq: JointVector::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; 1])),
        gv: JointVector::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; 1])),
        hqq: JointMatrix::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; N])),
        hvv: JointMatrix::from_array_storage(nalgebra::ArrayStorage([[0.0; N]; N])),
    };

    fn is_finite(&self) -> bool {
        finite(&self.gq) && finite(&self.gv) && finite(&self.hqq) && finite(&self.hvv)
    }
}

/// The damped right inverse `J⁺ = Jᵀ (J Jᵀ + ε I)⁻¹` of a task Jacobian `J`
/// (M × N, M < N), ε = 1e-9 of J Jᵀ's mean diagonal so that it stays
/// bounded near a singularity, through one factor of `J Jᵀ + ε I`; when
/// even that cannot be solved (a non-finite J), J⁺ is taken as zero and
/// the null-space projector as the identity.
struct RightInverse<'a, const N: usize, const M: usize> {
    jacobian: &'a SMatrix<f64, M, N>,
    factor: Option<Cholesky<f64, nalgebra::Const<M>>>,
}

impl<'a, const N: usize, const M: usize> RightInverse<'a, N, M> {
    fn new(jacobian: &'a SMatrix<f64, M, N>) -> Self {
        let jjt = jacobian * jacobian.transpose();
        let epsilon = 1e-9 * (jjt.trace() / M as f64) + f64::MIN_POSITIVE;
        let factor = epsilon
            .is_finite()
            .then(|| Cholesky::new(jjt + SMatrix::<f64, M, M>::identity() * epsilon))
            .flatten();
        Self { jacobian, factor }
    }

    /// J⁺ x.
    fn times(&self, x: &SVector<f64, M>) -> JointVector<N> {
        match &self.factor {
            Some(c) => self.jacobian.transpose() * c.solve(x),
            None => JointVector::<N>::zeros(),
        }
    }

    /// P v = v − J⁺ J v, the part of `v` in the null space of J.
    fn null_space_part(&self, v: &JointVector<N>) -> JointVector<N> {
        v - self.times(&(self.jacobian * v))
    }

    /// The projector `P = I − J⁺ J` (eigenvalues in [0, 1]).
    fn projector(&self) -> JointMatrix<N> {
        match &self.factor {
            Some(c) => {
                JointMatrix::<N>::identity() - self.jacobian.transpose() * c.solve(self.jacobian)
            }
            None => JointMatrix::<N>::identity(),
        }
    }

    /// The task's least-norm joint rate J⁺ ẋ_d for the task rate ẋ_d =
    /// ė + J q̇ of `t` at joint rate `qd`.
    fn task_joint_rate(&self, t: &TaskLinearisation<N, M>, qd: &JointVector<N>) -> JointVector<N> {
        self.times(&(t.edot + self.jacobian * qd))
    }
}

/// (A + Aᵀ) / 2.
fn symmetric<const N: usize>(a: JointMatrix<N>) -> JointMatrix<N> {
    (a + a.transpose()) * 0.5
}

fn finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

impl<const N: usize, const M: usize, const S: usize> ArmMpc<N, M, S> {
    /// The law with `settings` (checked by the caller,
    /// [`ArmMpcSettings::validate`]), the torque bound, each joint's rate
    /// limit (rad/s, m/s; infinite: none) and the null-space `posture` of a
    /// redundant arm (ignored when N equals M).
    ///
    /// # Panics
    /// When `S` is not 2 N (a programming error, caught by every test).
    pub fn new(
        settings: ArmMpcSettings<M>,
        limits: ArmTorqueLimits<N>,
        rate_limit_rad_s: [f64; N],
        posture: Option<NullSpacePosture<N>>,
    ) -> Self {
        assert_eq!(S, 2 * N, "ArmMpc's state size S must be 2 N");
        let margin = 1.0 - settings.rate_margin;
        let rate_threshold = JointVector::<N>::from_fn(|i, _| {
            let v = rate_limit_rad_s[i];
            if v.is_finite() && v > 0.0 {
                v * margin
            } else {
                f64::INFINITY
            }
        });
        let work = Box::new(Work {
            plan: [JointVector::zeros(); K],
            warm: false,
            previous: None,
            xs: [SVector::zeros(); K + 1],
            d_q: [JointMatrix::zeros(); K],
            d_qd: [JointMatrix::zeros(); K],
            d_z: [JointMatrix::zeros(); K],
            l: [NodeQuadratic::ZERO; K + 1],
            lu: [JointVector::zeros(); K],
            luu: [JointMatrix::zeros(); K],
            feedforward: [JointVector::zeros(); K],
            feedback_q: [JointMatrix::zeros(); K],
            feedback_qd: [JointMatrix::zeros(); K],
            trial: [JointVector::zeros(); K],
            costs: (f64::NAN, f64::NAN),
            mu: MU_MIN,
        });
        Self {
            solver: ProjectedNewton::new(settings.qp),
            settings,
            limits,
            rate_threshold,
            posture: if N > M { posture } else { None },
            work,
        }
    }

    /// The predicted cost of the last cycle's nominal (shifted) plan and of
    /// the plan it kept (equal when no step lowered it; NaN before the
    /// first step or after a fallback).
    pub fn predicted_costs(&self) -> (f64, f64) {
        self.work.costs
    }

    /// The plan's torques per interval (N·m, N), inside the bound.
    pub fn plan_nm(&self) -> [JointVector<N>; K] {
        let max = self.limits.max_nm();
        std::array::from_fn(|j| self.work.plan[j].component_mul(&max))
    }

    /// Interval lengths (s).
    fn length_s(&self, j: usize) -> f64 {
        MPC_INTERVAL_PERIODS[j] as f64 * self.settings.control_period_s
    }

    /// The state after interval `j` from `x` under the torque `z` (units of
    /// the bound), and the acceleration used; `None` when the forward
    /// dynamics fail.
    fn advance<D: ArmDynamics<N> + ?Sized>(
        &self,
        chain: &D,
        j: usize,
        x: &SVector<f64, S>,
        z: &JointVector<N>,
    ) -> Option<SVector<f64, S>> {
        let s = state_of::<N, S>(x);
        let tau = z.component_mul(&self.limits.max_nm());
        let qdd = chain.forward_dynamics(&s.q, &s.qd, &tau)?;
        Some(self.taylor(j, &s, &qdd))
    }

    fn taylor(&self, j: usize, s: &ArmState<N>, qdd: &JointVector<N>) -> SVector<f64, S> {
        let h = self.length_s(j);
        vector_of::<N, S>(&ArmState {
            q: s.q + s.qd * h + qdd * (0.5 * h * h),
            qd: s.qd + qdd * h,
        })
    }

    /// The node cost of state `x` at `ahead_s` (weight `w`), with its
    /// Gauss–Newton gradient and Hessian when `derivatives` is given.
    fn node_cost<D: ArmDynamics<N> + ?Sized>(
        &self,
        chain: &D,
        preview: &dyn ArmPreview<N, M, D>,
        x: &SVector<f64, S>,
        ahead_s: f64,
        w: f64,
        derivatives: Option<&mut NodeQuadratic<N>>,
    ) -> f64 {
        if !preview.within_run(ahead_s) {
            if let Some(l) = derivatives {
                *l = NodeQuadratic::ZERO;
            }
            return 0.0;
        }
        let s = state_of::<N, S>(x);
        let t = preview.task_at(chain, &s, ahead_s);
        let st = &self.settings;
        let q = SVector::<f64, M>::from(st.q_weights);
        let e = t.e * COST_SCALE;
        let ed = t.edot * COST_SCALE;
        let wv2 = st.velocity_weight_s * st.velocity_weight_s;
        let mut cost = e.dot(&q.component_mul(&e)) + wv2 * ed.dot(&q.component_mul(&ed));
        let redundant = N > M;
        let about_task_rate = redundant
            && st.null_damping_s2 > 0.0
            && st.null_damping_reference == JointDampingReference::TaskRate;
        let damps_null_space = redundant && st.null_space_damping_s2 > 0.0;
        // One factor of J Jᵀ serves both terms.
        let inverse = (about_task_rate || damps_null_space).then(|| RightInverse::new(&t.jacobian));
        let damped = match &inverse {
            Some(inverse) if about_task_rate => s.qd - inverse.task_joint_rate(&t, &s.qd),
            _ => s.qd,
        };
        if redundant {
            cost += st.null_damping_s2 * damped.norm_squared();
        }
        let null_space = inverse
            .as_ref()
            .filter(|_| damps_null_space)
            .map(|inverse| {
                let pqd = inverse.null_space_part(&s.qd);
                cost += st.null_space_damping_s2 * pqd.norm_squared();
                (inverse, pqd)
            });
        if let Some(p) = &self.posture {
            cost += st.posture_weight * (s.q - p.posture).norm_squared();
        }
        let mut excess = JointVector::<N>::zeros();
        for i in 0..N {
            let over = s.qd[i].abs() - self.rate_threshold[i];
            if over > 0.0 {
                excess[i] = over * s.qd[i].signum();
                cost += st.rate_penalty * over * over;
            }
        }
        if let Some(l) = derivatives {
            let jq = t.jacobian.transpose() * SMatrix::<f64, M, M>::from_diagonal(&q);
            let jqj = jq * t.jacobian * (2.0 * COST_SCALE * COST_SCALE);
            let mut gq = -(jq * e) * (2.0 * COST_SCALE);
            let mut gv = -(jq * ed) * (2.0 * COST_SCALE * wv2);
            let mut hqq = jqj;
            let mut hvv = jqj * wv2;
            if redundant {
                gv += damped * (2.0 * st.null_damping_s2);
                hvv += JointMatrix::<N>::identity() * (2.0 * st.null_damping_s2);
            }
            if let Some((inverse, pqd)) = &null_space {
                // P is symmetric and (up to its damping, 1e-9) idempotent:
                // Pᵀ P = P.
                let p = symmetric(inverse.projector());
                gv += p * pqd * (2.0 * st.null_space_damping_s2);
                hvv += p * (2.0 * st.null_space_damping_s2);
            }
            if let Some(p) = &self.posture {
                gq += (s.q - p.posture) * (2.0 * st.posture_weight);
                hqq += JointMatrix::<N>::identity() * (2.0 * st.posture_weight);
            }
            for i in 0..N {
                if excess[i] != 0.0 {
                    gv[i] += 2.0 * st.rate_penalty * excess[i];
                    hvv[(i, i)] += 2.0 * st.rate_penalty;
                }
            }
            *l = NodeQuadratic {
                gq: gq * w,
                gv: gv * w,
                hqq: hqq * w,
                hvv: hvv * w,
            };
        }
        cost * w
    }

    /// The torque-rate cost of `z` on interval `j` against `reference`.
    fn rate_cost(&self, j: usize, z: &JointVector<N>, reference: &JointVector<N>) -> f64 {
        self.settings.torque_rate_weight_s * (z - reference).norm_squared() / self.length_s(j)
    }

    /// What interval `j`'s torque-rate term counts from.
    fn rate_reference(&self, j: usize, plan: &[JointVector<N>; K]) -> JointVector<N> {
        if j == 0 {
            self.work.previous.unwrap_or(plan[0])
        } else {
            plan[j - 1]
        }
    }

    /// Rolls the nominal plan out from `x0`, filling the tangents and cost
    /// derivatives; the predicted cost, `None` on non-finite data.
    fn linearise<D: ArmDynamics<N> + ?Sized>(
        &mut self,
        chain: &D,
        preview: &dyn ArmPreview<N, M, D>,
        x0: &SVector<f64, S>,
    ) -> Option<f64> {
        let max = self.limits.max_nm();
        let period = self.settings.control_period_s;
        self.work.xs[0] = *x0;
        let mut total = 0.0;
        for j in 0..K {
            let s = state_of::<N, S>(&self.work.xs[j]);
            let z = self.work.plan[j];
            let tau = z.component_mul(&max);
            let d = chain.forward_dynamics_derivatives(&s.q, &s.qd, &tau)?;
            let h = self.length_s(j);
            let mut d_z = d.d_qdd_d_tau;
            for c in 0..N {
                d_z.column_mut(c).scale_mut(max[c]);
            }
            let next = self.taylor(j, &s, &d.qdd);
            let reference = self.rate_reference(j, &self.work.plan);
            let r = self.settings.torque_rate_weight_s / h;
            total += r * (z - reference).norm_squared();
            let ahead = STARTS[j + 1] as f64 * period;
            let weight = MPC_INTERVAL_PERIODS[j] as f64;
            let mut l = NodeQuadratic::ZERO;
            total += self.node_cost(chain, preview, &next, ahead, weight, Some(&mut l));
            if !(finite(&d.d_qdd_d_q)
                && finite(&d.d_qdd_d_qd)
                && finite(&d_z)
                && finite(&next)
                && l.is_finite())
            {
                return None;
            }
            let w = &mut *self.work;
            w.d_q[j] = d.d_qdd_d_q;
            w.d_qd[j] = d.d_qdd_d_qd;
            w.d_z[j] = d_z;
            w.xs[j + 1] = next;
            w.lu[j] = (z - reference) * (2.0 * r);
            w.luu[j] = JointMatrix::<N>::identity() * (2.0 * r + REGULARISATION);
            w.l[j + 1] = l;
        }
        total.is_finite().then_some(total)
    }

    /// The backward pass: feed-forward steps and feedback gains; `false` on
    /// a failed factorisation or non-finite data. Returns the box QPs'
    /// iterations.
    fn backward(&mut self) -> Option<u32> {
        let period = self.settings.control_period_s;
        let w = &mut *self.work;
        // The value function's gradient (vq, vv) and Hessian [[p, r], [rᵀ, t]]
        // by (q, q̇), in blocks of N.
        let end = &w.l[K];
        let (mut vq, mut vv) = (end.gq, end.gv);
        let (mut p, mut r, mut t) = (end.hqq, JointMatrix::<N>::zeros(), end.hvv);
        let mut iterations = 0;
        for j in (0..K).rev() {
            // The interval's tangent is A = E + G [f_q f_qd], B = G d with
            // E = [[1, h], [0, 1]] and G = [h²/2; h]: its products with the
            // value function are sums of N-square blocks.
            let h = MPC_INTERVAL_PERIODS[j] as f64 * period;
            let h2 = 0.5 * h * h;
            let (f_q, f_qd, d) = (&w.d_q[j], &w.d_qd[j], &w.d_z[j]);
            // Products with a transposed factor as plain products with its
            // transpose: nalgebra's `tr_mul` of two N × N matrices takes
            // about 1.7 times as long here.
            let (f_qt, f_qdt, dt) = (f_q.transpose(), f_qd.transpose(), d.transpose());
            let g_v = vq * h2 + vv * h;
            let qx_q = vq + f_qt * g_v;
            let qx_v = vq * h + vv + f_qdt * g_v;
            let qu = dt * g_v + w.lu[j];
            // V G, then V A = V E + (V G) [f_q f_qd].
            let rt = r.transpose();
            let vg_q = p * h2 + r * h;
            let vg_v = rt * h2 + t * h;
            let va_qq = p + vg_q * f_q;
            let va_qv = p * h + r + vg_q * f_qd;
            let va_vq = rt + vg_v * f_q;
            let va_vv = rt * h + t + vg_v * f_qd;
            // Gᵀ V A and Gᵀ V G.
            let gva_q = va_qq * h2 + va_vq * h;
            let gva_v = va_qv * h2 + va_vv * h;
            let gvg = vg_q * h2 + vg_v * h;
            // Aᵀ V A = Eᵀ (V A) + [f_q f_qd]ᵀ (Gᵀ V A).
            let qxx_qq = va_qq + f_qt * gva_q;
            let qxx_qv = va_qv + f_qt * gva_v;
            let qxx_vq = va_qq * h + va_vq + f_qdt * gva_q;
            let qxx_vv = va_qv * h + va_vv + f_qdt * gva_v;
            let quu = dt * (gvg * d) + w.luu[j];
            let (qux_q, qux_v) = (dt * gva_q, dt * gva_v);
            let mean_diagonal = quu.trace() / N as f64;
            let quu =
                symmetric(quu) + JointMatrix::<N>::identity() * (w.mu * mean_diagonal.max(0.0));
            let qp = BoxQp {
                h: quu,
                g: qu,
                lower: -JointVector::<N>::repeat(1.0) - w.plan[j],
                upper: JointVector::<N>::repeat(1.0) - w.plan[j],
            };
            let mut step = JointVector::<N>::zeros();
            let report = self.solver.solve(&qp, &mut step);
            iterations += report.iterations;
            if matches!(
                report.status,
                BoxQpStatus::NonFinite | BoxQpStatus::NotPositiveDefinite
            ) {
                return None;
            }
            // The feedback acts on the joints left free.
            let mut hf = quu;
            let (mut rf_q, mut rf_v) = (qux_q, qux_v);
            for i in 0..N {
                let clamped = i < 32 && report.at_bound & (1 << i) != 0;
                if clamped {
                    for c in 0..N {
                        hf[(i, c)] = 0.0;
                        hf[(c, i)] = 0.0;
                    }
                    hf[(i, i)] = 1.0;
                    rf_q.row_mut(i).fill(0.0);
                    rf_v.row_mut(i).fill(0.0);
                }
            }
            let factor = Cholesky::new(hf)?;
            let gain_q = -factor.solve(&rf_q);
            let gain_v = -factor.solve(&rf_v);
            let k = step;
            let c = quu * k + qu;
            vq = qx_q + gain_q.tr_mul(&c) + qux_q.tr_mul(&k);
            vv = qx_v + gain_v.tr_mul(&c) + qux_v.tr_mul(&k);
            // Kᵀ Q_uu K + Kᵀ Q_ux = 0 (the gain solves Q_uu K = −Q_ux on the
            // free rows and is 0 on the clamped ones): what stays of
            // Q_xx + Kᵀ Q_uu K + Kᵀ Q_ux + Q_uxᵀ K, symmetrised.
            let (qux_qt, qux_vt) = (qux_q.transpose(), qux_v.transpose());
            p = symmetric(qxx_qq + qux_qt * gain_q);
            t = symmetric(qxx_vv + qux_vt * gain_v);
            r = (qxx_qv + qux_qt * gain_v + (qxx_vq + qux_vt * gain_q).transpose()) * 0.5;
            w.feedforward[j] = k;
            w.feedback_q[j] = gain_q;
            w.feedback_qd[j] = gain_v;
            if j > 0 {
                let l = &w.l[j];
                vq += l.gq;
                vv += l.gv;
                p += l.hqq;
                t += l.hvv;
            }
            if !(finite(&vq) && finite(&vv) && finite(&p) && finite(&r) && finite(&t)) {
                return None;
            }
        }
        Some(iterations)
    }

    /// The forward pass with step `alpha` from `x0`: the trial plan in
    /// `work.trial` and its predicted cost (NaN on failure).
    fn forward<D: ArmDynamics<N> + ?Sized>(
        &mut self,
        chain: &D,
        preview: &dyn ArmPreview<N, M, D>,
        x0: &SVector<f64, S>,
        alpha: f64,
    ) -> f64 {
        let period = self.settings.control_period_s;
        let mut x = *x0;
        let mut total = 0.0;
        for j in 0..K {
            let w = &self.work;
            let dx = x - w.xs[j];
            let dz = w.feedforward[j] * alpha
                + w.feedback_q[j] * dx.fixed_rows::<N>(0)
                + w.feedback_qd[j] * dx.fixed_rows::<N>(N);
            let z = (w.plan[j] + dz).map(|v| v.clamp(-1.0, 1.0));
            let reference = if j == 0 {
                w.previous.unwrap_or(z)
            } else {
                self.work.trial[j - 1]
            };
            total += self.rate_cost(j, &z, &reference);
            self.work.trial[j] = z;
            let Some(next) = self.advance(chain, j, &x, &z) else {
                return f64::NAN;
            };
            x = next;
            let ahead = STARTS[j + 1] as f64 * period;
            total += self.node_cost(
                chain,
                preview,
                &x,
                ahead,
                MPC_INTERVAL_PERIODS[j] as f64,
                None,
            );
        }
        total
    }

    /// The previous plan moved on by one period.
    fn shift(&mut self) {
        let old = self.work.plan;
        for (j, start) in STARTS[..K].iter().enumerate() {
            let t = start + 1;
            let i = (0..K).rfind(|&i| STARTS[i] <= t).unwrap_or(K - 1);
            self.work.plan[j] = old[i];
        }
    }

    /// The cold start: RMAC's torque at the measured state, clipped, on
    /// every interval.
    fn cold_start<D: ArmDynamics<N> + ?Sized>(
        &mut self,
        chain: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) {
        let lin = ArmLinearisation::new(chain, state, task, &self.settings.damping, None);
        let a = reference_acceleration(
            task,
            &SVector::<f64, M>::repeat(40.0),
            &SVector::<f64, M>::repeat(400.0),
        );
        let z = self.to_units(&lin.torque_for(&a));
        self.work.plan = [z; K];
    }

    /// The rate guard: keeps every joint's rate one period ahead, as the
    /// controller's model predicts it under the first interval's torque,
    /// within `(1 − rate_margin)` of its limit, where the cost's soft
    /// penalty alone did not (the safety layer refuses a state beyond a
    /// limit). The plan's first torque moves by the least (in units of the
    /// bound) that brings the predicted rates inside: a box QP in the rate
    /// change, then clipped into the torque box (the bound wins where the
    /// two conflict). Returns how many joints the guard held at their
    /// margin (0 when it changed nothing).
    fn guard_rates<D: ArmDynamics<N> + ?Sized>(&mut self, chain: &D, state: &ArmState<N>) -> u32 {
        if self.rate_threshold.iter().all(|v| v.is_infinite()) {
            // No joint has a rate limit (the SCARA): nothing to predict.
            return 0;
        }
        let period = self.settings.control_period_s;
        let max = self.limits.max_nm();
        let z = self.work.plan[0];
        let Some(qdd) = chain.forward_dynamics(&state.q, &state.qd, &z.component_mul(&max)) else {
            return 0;
        };
        let rates = state.qd + qdd * period;
        let over = (0..N).any(|i| rates[i].abs() > self.rate_threshold[i]);
        if !over || !finite(&rates) {
            return 0;
        }
        // z = z₀ + G⁻¹ Δr with G⁻¹ = diag(1/τ_max) M / T: the torque change
        // that changes the rates one period ahead by Δr.
        let mut inverse_gain = chain.mass_matrix(&state.q) / period;
        for r in 0..N {
            inverse_gain.row_mut(r).scale_mut(1.0 / max[r]);
        }
        /// Finite stand-in for the bound of a joint without a rate limit.
        const UNLIMITED_RAD_S: f64 = 1e9;
        let limit = self.rate_threshold.map(|v| v.min(UNLIMITED_RAD_S));
        let qp = BoxQp {
            h: symmetric(inverse_gain.tr_mul(&inverse_gain)),
            g: JointVector::<N>::zeros(),
            lower: -limit - rates,
            upper: limit - rates,
        };
        let mut change = JointVector::<N>::zeros().sup(&qp.lower).inf(&qp.upper);
        let report = self.solver.solve(&qp, &mut change);
        if !matches!(
            report.status,
            BoxQpStatus::Solved | BoxQpStatus::IterationCap
        ) {
            return 0;
        }
        let guarded = (z + inverse_gain * change).map(|v| v.clamp(-1.0, 1.0));
        if !finite(&guarded) {
            return 0;
        }
        self.work.plan[0] = guarded;
        report.at_bound.count_ones()
    }

    /// A torque in units of the bound, clipped into [-1, 1] (0 where not
    /// finite or the bound is 0).
    fn to_units(&self, tau: &JointVector<N>) -> JointVector<N> {
        let max = self.limits.max_nm();
        JointVector::<N>::from_fn(|i, _| {
            let z = tau[i] / max[i];
            if z.is_finite() {
                z.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        })
    }

    /// [`ArmLaw::step_with_preview`], telling `probe` each time a phase of
    /// the cycle ends: `"linearise"` (the roll-out with its tangents and
    /// cost derivatives), `"backward"` (the Riccati recursion and its box
    /// QPs), once per iteration each, and `"forward"` (a trial step of the line
    /// search) after each step tried. The law
    /// reads no clock; a benchmark's probe can, to split the cycle's time.
    pub fn step_probed<D: ArmDynamics<N> + ?Sized>(
        &mut self,
        chain: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
        preview: &dyn ArmPreview<N, M, D>,
        probe: &mut impl FnMut(&'static str),
    ) -> ArmLawOutput<N, M> {
        if self.work.warm {
            self.shift();
        } else {
            self.cold_start(chain, state, task);
        }
        let x0 = vector_of::<N, S>(state);
        let mut fallback = Fallback::None;
        let mut iterations = 0;
        let mut improved = false;
        let mut ok = finite(&x0);
        let mut first_cost = f64::NAN;
        let mut cost = f64::NAN;
        if ok {
            for _ in 0..self.settings.iterations {
                let linearised = self.linearise(chain, preview, &x0);
                probe("linearise");
                let Some(nominal) = linearised else {
                    ok = false;
                    break;
                };
                if first_cost.is_nan() {
                    first_cost = nominal;
                }
                cost = nominal;
                let backward = self.backward();
                probe("backward");
                let Some(qp_iterations) = backward else {
                    ok = false;
                    break;
                };
                iterations += qp_iterations;
                let accepted = STEPS.iter().find_map(|&alpha| {
                    let c = self.forward(chain, preview, &x0, alpha);
                    probe("forward");
                    (c < nominal).then_some((alpha, c))
                });
                let mu = &mut self.work.mu;
                *mu = if accepted.is_some_and(|(alpha, _)| alpha == 1.0) {
                    (*mu / MU_FACTOR).max(MU_MIN)
                } else {
                    (*mu * MU_FACTOR).min(MU_MAX)
                };
                match accepted {
                    Some((_, c)) => {
                        self.work.plan = self.work.trial;
                        cost = c;
                        improved = true;
                        if nominal - c <= self.settings.converged_decrease {
                            break;
                        }
                    }
                    None => break,
                }
            }
        }
        if !ok {
            fallback = Fallback::ShiftedPlan;
        }
        let guarded_joints = if finite(&x0) {
            self.guard_rates(chain, state)
        } else {
            0
        };
        let z = self.work.plan[0];
        let (torque, at_bound, finite_torque) =
            self.limits.bound(&z.component_mul(&self.limits.max_nm()));
        if ok && finite_torque {
            self.work.warm = true;
            self.work.previous = Some(z);
            self.work.costs = (first_cost, cost);
        } else {
            self.work.warm = false;
            self.work.previous = None;
            self.work.costs = (f64::NAN, f64::NAN);
            self.work.mu = MU_MIN;
        }
        let status = if !ok {
            QpStatus::NotPositiveDefinite
        } else if improved {
            QpStatus::Solved
        } else {
            QpStatus::IterationCap
        };
        ArmLawOutput {
            torque,
            kv: SVector::zeros(),
            kp: SVector::zeros(),
            diagnostics: ArmDiagnostics {
                qp_iterations: iterations,
                qp_status: Some(status),
                qp_active_rows: guarded_joints,
                torque_at_bound: at_bound,
                fallback: after_bound(fallback, finite_torque),
                jacobian_damping: 0.0,
            },
        }
    }
}

impl<const N: usize, const M: usize, const S: usize, D: ArmDynamics<N> + ?Sized> ArmLaw<N, M, D>
    for ArmMpc<N, M, S>
{
    /// A step without a path: the desired motion extrapolated at constant
    /// acceleration, the task linear about the measured state
    /// ([`LinearisedPreview`]).
    fn step(
        &mut self,
        chain: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
    ) -> ArmLawOutput<N, M> {
        let preview = LinearisedPreview {
            task: *task,
            state: *state,
        };
        self.step_probed(chain, state, task, &preview, &mut |_| {})
    }

    fn step_with_preview(
        &mut self,
        chain: &D,
        state: &ArmState<N>,
        task: &TaskLinearisation<N, M>,
        preview: &dyn ArmPreview<N, M, D>,
    ) -> ArmLawOutput<N, M> {
        self.step_probed(chain, state, task, preview, &mut |_| {})
    }

    fn reset(&mut self) {
        self.work.warm = false;
        self.work.previous = None;
        self.work.mu = MU_MIN;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// The null-space projector of random 3 × 7 Jacobians: J P = 0, P
    /// symmetric and idempotent, and it keeps a null-space rate and removes
    /// a task-space one (the damping it weighs costs the task nothing).
    #[test]
    fn the_null_space_projector_removes_the_task_and_keeps_the_self_motion() {
        let mut rng = SplitMix64::new(7);
        for _ in 0..100 {
            let j = SMatrix::<f64, 3, 7>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let p = RightInverse::new(&j).projector();
            assert!((j * p).amax() < 1e-6, "J P = {}", j * p);
            assert!((p - p.transpose()).amax() < 1e-12);
            assert!((p * p - p).amax() < 1e-6);
            let v = JointVector::<7>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let self_motion = p * v;
            assert!((p * self_motion - self_motion).amax() < 1e-8);
            let task_motion = j.transpose() * nalgebra::Vector3::new(1.0, -2.0, 0.5);
            assert!((p * task_motion).amax() < 1e-6 * task_motion.amax());
        }
        let broken = SMatrix::<f64, 3, 7>::from_element(f64::NAN);
        assert_eq!(
            RightInverse::new(&broken).projector(),
            JointMatrix::<7>::identity()
        );
    }

    /// The task-rate reference of the joint damping: J⁺ẋ_d gives the task
    /// rate ẋ_d and has no self-motion, so an arm moving with it plus a
    /// self-motion is damped for the self-motion alone.
    #[test]
    fn the_task_joint_rate_gives_the_task_rate_without_self_motion() {
        let mut rng = SplitMix64::new(11);
        for _ in 0..100 {
            let jacobian = SMatrix::<f64, 3, 7>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let vector =
                |rng: &mut SplitMix64| JointVector::<7>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
            let task_rate = nalgebra::Vector3::new(0.3, -0.2, 0.1);
            let p = RightInverse::new(&jacobian).projector();
            let self_motion = p * vector(&mut rng);
            let least_norm = jacobian.transpose()
                * (jacobian * jacobian.transpose())
                    .try_inverse()
                    .expect("a random Jacobian has full rank")
                * task_rate;
            let qd = least_norm + self_motion;
            let t = TaskLinearisation {
                e: nalgebra::Vector3::zeros(),
                edot: task_rate - jacobian * qd,
                desired_acceleration: nalgebra::Vector3::zeros(),
                jacobian,
                jdot_qdot: nalgebra::Vector3::zeros(),
            };
            let r = RightInverse::new(&jacobian).task_joint_rate(&t, &qd);
            assert_eq!(
                RightInverse::new(&jacobian).null_space_part(&qd),
                qd - RightInverse::new(&jacobian).times(&(jacobian * qd))
            );
            assert!(
                (jacobian * r - task_rate).amax() < 1e-8,
                "J r = {}",
                jacobian * r
            );
            assert!((p * r).amax() < 1e-8, "P r = {}", p * r);
            assert!((qd - r - self_motion).amax() < 1e-8);
        }
        let broken = TaskLinearisation::<7, 3> {
            e: nalgebra::Vector3::zeros(),
            edot: nalgebra::Vector3::zeros(),
            desired_acceleration: nalgebra::Vector3::zeros(),
            jacobian: SMatrix::<f64, 3, 7>::from_element(f64::NAN),
            jdot_qdot: nalgebra::Vector3::zeros(),
        };
        let inverse = RightInverse::new(&broken.jacobian);
        assert_eq!(
            inverse.task_joint_rate(&broken, &JointVector::<7>::repeat(1.0)),
            JointVector::<7>::zeros()
        );
    }
}
