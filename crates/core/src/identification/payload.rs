//! Online identification of the payload an `N`-joint arm carries at its tip:
//! the ten inertial parameters of a rigid body fixed to the tip frame,
//! estimated every cycle from the torques commanded and the joint states
//! measured, without joint accelerations. The SCARA's three masses stay
//! with [`RlsInertia`](super::RlsInertia); this is its twin for any
//! [`SerialChain`].
//!
//! # The parameters
//!
//! `π = (m, h_x, h_y, h_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)`: the mass m
//! (kg), the first moment `h = m c` (kg·m, c the centre of mass) and the
//! rotational inertia about the tip frame's origin (kg·m²), all in the tip
//! frame. A body's spatial momentum at the tip-frame twist `u = (ω, v)`
//! (angular; linear velocity of the frame's origin; tip-frame coordinates)
//! is linear in them: `I u = (I_o ω + h × v, m v + ω × h)`.
//!
//! # The regression
//!
//! Every body b of the arm (each link, and the payload on the tip frame)
//! moves with the twist `v_b = J_b q̇` in its own frame, where column j of
//! the body Jacobian `J_b` is joint j's motion axis seen from b. That column
//! turns in b's frame with the joints beyond j: `d/dt J_b,j = J_b,j ×
//! Σ_{k>j} J_b,k q̇_k` (the spatial motion cross product). Newton–Euler for
//! each body, `τ = Σ_b J_bᵀ (I_b (J_b q̈ + J̇_b q̇) + v_b ×* I_b v_b − I_b g_b)`
//! with `g_b = (0, R_bᵀ g)` the gravity in b's frame, and the generalised
//! momentum `p = M q̇ = Σ_b J_bᵀ I_b v_b`, whose rate is `ṗ = Σ_b (J̇_bᵀ
//! I_b v_b + J_bᵀ I_b (J_b q̈ + J̇_b q̇))`, give the momentum equation
//!
//! `ṗ = τ + r(q, q̇)`, `r = Σ_b (J̇_bᵀ I_b v_b − J_bᵀ (v_b ×* I_b v_b) + J_bᵀ I_b g_b)`,
//!
//! free of q̈ (the arm's form of `ṗ = τ + Cᵀ q̇ − g`). Integrated over one
//! control period under the held torque τ_k:
//!
//! `p(t_{k+1}) − p(t_k) − ∫ r dt = τ_k Δt`,
//!
//! N equations, exact but for the trapezoidal rule on ∫ r dt. Both p and r
//! split into the known links' part (the controller's model without the
//! payload) and the payload's, `Y_p(q, q̇) π` and `Y_r(q, q̇) π`, so each
//! joint's equation is one row in π. Both sides pass through the same
//! first-order filter (`F_k = α F_{k−1} + u_k`, `α = exp(−Δt / T_f)`), as
//! the SCARA's, which keeps them exact and averages the rate noise over T_f.
//!
//! # The estimator
//!
//! Recursive least squares in π, in information form (10 × 10), each
//! joint's equation scaled by its torque bound and `residual_std_relative`;
//! old equations fade with `forgetting_time_constant_s` towards the prior
//! (the controller model's payload, default none), whose standard deviation
//! is `prior_std_relative` times the model's total mass for m, times `r` for
//! each first moment and times `r²` for each inertia, `r` =
//! `payload_radius_m`. The estimate is projected onto the bodies that fit
//! in a ball of radius r about the tip frame's origin: the mass clamped to
//! ≥ 0, the centre of mass pulled into the ball, and the second moment about
//! the centre of mass, `Σ = ½ tr(I_c) 1 − I_c` (positive semi-definite
//! exactly when I_c is and its principal moments obey the triangle
//! inequality), clamped to eigenvalues in `[0, m r²]`. So the payload is
//! always a body ([`LinkInertia::is_body`]) and [`RlsPayload::model`] a
//! valid chain. Non-finite inputs are skipped; information that is not
//! positive definite restarts from the prior. Everything is fixed-size: no
//! allocation per cycle.

use super::information::InformationRls;
use super::IdentificationMethod;
use crate::arm::{ArmState, ArmTorqueLimits};
use crate::model::chain::{
    cross_force, cross_motion, ChainError, JointKind, JointVector, LinkInertia, SerialChain,
};
use crate::settings::{positive, SettingsError};
use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// How many inertial parameters a payload has.
pub const PAYLOAD_PARAMETERS: usize = 10;

/// A payload's inertial parameters π (see the [module](self) documentation).
pub type PayloadParameters = SVector<f64, PAYLOAD_PARAMETERS>;

/// N equations (one row per joint) in the payload's parameters.
type Regressor<const N: usize> = SMatrix<f64, N, PAYLOAD_PARAMETERS>;

/// The information of an estimate of π.
type Information = SMatrix<f64, PAYLOAD_PARAMETERS, PAYLOAD_PARAMETERS>;

/// The settings of an arm's online identification (`[identification]` of an
/// arm scenario): the SCARA's keys ([`IdentificationSettings`](super::IdentificationSettings)),
/// with the prior's scale taken from the arm, and the payload's size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmIdentificationSettings {
    /// `off` (default) or `rls` (the tip payload's ten parameters).
    pub method: IdentificationMethod,
    /// Time constant T_f of the filter on the momentum equations (s, > 0);
    /// default 0.02 s.
    pub filter_time_constant_s: f64,
    /// Time constant of the forgetting (s, > 0): an equation this old counts
    /// 1/e as much as a new one; default 1 s.
    pub forgetting_time_constant_s: f64,
    /// Prior standard deviation of the payload's mass, as a multiple of the
    /// controller model's total mass (> 0); default 1.
    pub prior_std_relative: f64,
    /// Standard deviation of an equation's residual, in units of the joint's
    /// torque bound (> 0); default 0.01.
    pub residual_std_relative: f64,
    /// Radius of the ball about the tip frame's origin that holds the
    /// payload (m, > 0): the centre of mass stays inside it and the inertia
    /// is that of a body inside it; default 0.2 m.
    pub payload_radius_m: f64,
}

impl Default for ArmIdentificationSettings {
    fn default() -> Self {
        let scara = super::IdentificationSettings::default();
        Self {
            method: IdentificationMethod::Off,
            filter_time_constant_s: scara.filter_time_constant_s,
            forgetting_time_constant_s: scara.forgetting_time_constant_s,
            prior_std_relative: scara.prior_std_relative,
            residual_std_relative: scara.residual_std_relative,
            payload_radius_m: 0.2,
        }
    }
}

impl ArmIdentificationSettings {
    /// Checks every field (finite and > 0); the error names the field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("filter_time_constant_s", self.filter_time_constant_s)?;
        positive(
            "forgetting_time_constant_s",
            self.forgetting_time_constant_s,
        )?;
        positive("prior_std_relative", self.prior_std_relative)?;
        positive("residual_std_relative", self.residual_std_relative)?;
        positive("payload_radius_m", self.payload_radius_m)?;
        Ok(())
    }

    /// The estimator these settings ask for, on `base` (the controller's
    /// model without any payload) starting from the payload `prior` (tip
    /// frame), for a loop of period `control_period_s` (s) and the torque
    /// bound `limits`; `None` when the method is `off`. Call
    /// [`validate`](Self::validate) first.
    pub fn build<const N: usize>(
        &self,
        base: &SerialChain<N>,
        prior: &LinkInertia,
        limits: &ArmTorqueLimits<N>,
        control_period_s: f64,
    ) -> Result<Option<RlsPayload<N>>, ChainError> {
        match self.method {
            IdentificationMethod::Off => Ok(None),
            IdentificationMethod::Rls => {
                RlsPayload::new(*self, base, prior, limits, control_period_s).map(Some)
            }
        }
    }
}

/// The parameters π of `body` (mass, centre of mass and inertia about it,
/// tip frame).
pub fn parameters_of(body: &LinkInertia) -> PayloadParameters {
    let h = body.com_m * body.mass_kg;
    let i = body.inertia_about(&Vector3::zeros());
    PayloadParameters::from_column_slice(&[
        body.mass_kg,
        h.x,
        h.y,
        h.z,
        i[(0, 0)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 1)],
        i[(1, 2)],
        i[(2, 2)],
    ])
}

/// The body nearest to the parameters `pi` that fits in a ball of radius
/// `radius_m` (m) about the tip frame's origin (see the [module](self)
/// documentation); no body (zero mass) for non-finite parameters.
pub fn project(pi: &PayloadParameters, radius_m: f64) -> LinkInertia {
    let m = pi[0];
    if !(pi.iter().all(|v| v.is_finite()) && m > 0.0 && radius_m > 0.0) {
        return LinkInertia::ZERO;
    }
    let mut c = Vector3::new(pi[1], pi[2], pi[3]) / m;
    let distance = c.norm();
    if distance > radius_m {
        c *= radius_m / distance;
    }
    let about_origin = Matrix3::new(
        pi[4], pi[5], pi[6], pi[5], pi[7], pi[8], pi[6], pi[8], pi[9],
    );
    let about_com = about_origin - (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
    let second_moment = Matrix3::identity() * (0.5 * about_com.trace()) - about_com;
    let eigen = second_moment.symmetric_eigen();
    let limit = m * radius_m * radius_m;
    let clamped = eigen.eigenvalues.map(|l| l.clamp(0.0, limit));
    let v = eigen.eigenvectors;
    let second_moment = v * Matrix3::from_diagonal(&clamped) * v.transpose();
    let inertia = Matrix3::identity() * second_moment.trace() - second_moment;
    LinkInertia {
        mass_kg: m,
        com_m: c,
        inertia_kg_m2: (inertia + inertia.transpose()) * 0.5,
    }
}

/// The spatial momentum `(about the origin, linear)` of the body with
/// parameters `pi` at twist `u`, in the body's frame.
fn momentum_of(pi: &PayloadParameters, u: &Vector6<f64>) -> Vector6<f64> {
    let (w, v) = (u.fixed_rows::<3>(0), u.fixed_rows::<3>(3));
    let h = Vector3::new(pi[1], pi[2], pi[3]);
    let i = Matrix3::new(
        pi[4], pi[5], pi[6], pi[5], pi[7], pi[8], pi[6], pi[8], pi[9],
    );
    let angular = i * w + h.cross(&v);
    let linear = v * pi[0] + w.cross(&h);
    Vector6::new(
        angular.x, angular.y, angular.z, linear.x, linear.y, linear.z,
    )
}

/// One body's frame in motion: its Jacobian, the Jacobian's rate, its twist
/// and the gravity, all in its own frame.
struct BodyMotion<const N: usize> {
    /// Joints that move the body (the first `joints` columns are used).
    joints: usize,
    columns: [Vector6<f64>; N],
    column_rates: [Vector6<f64>; N],
    twist: Vector6<f64>,
    gravity: Vector6<f64>,
}

impl<const N: usize> BodyMotion<N> {
    /// The body with frame `pose` (base frame) moved by the first `joints`
    /// joints of `chain`, whose link frames are `frames`, at rates `qd`.
    fn new(
        chain: &SerialChain<N>,
        frames: &[Isometry3<f64>; N],
        pose: &Isometry3<f64>,
        joints: usize,
        qd: &JointVector<N>,
    ) -> Self {
        let to_body = pose.rotation.inverse();
        let origin = pose.translation.vector;
        let mut columns = [Vector6::zeros(); N];
        for (j, column) in columns.iter_mut().enumerate().take(joints) {
            let joint = &chain.joints()[j];
            let axis = frames[j].rotation * joint.axis.into_inner();
            let (w, v) = match joint.kind {
                JointKind::Revolute => (axis, axis.cross(&(origin - frames[j].translation.vector))),
                JointKind::Prismatic => (Vector3::zeros(), axis),
            };
            let (w, v) = (to_body * w, to_body * v);
            *column = Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z);
        }
        let mut column_rates = [Vector6::zeros(); N];
        let mut beyond = Vector6::zeros();
        for j in (0..joints).rev() {
            column_rates[j] = cross_motion(&columns[j], &beyond);
            beyond += columns[j] * qd[j];
        }
        let g = to_body * chain.gravity_m_s2();
        Self {
            joints,
            columns,
            column_rates,
            twist: beyond,
            gravity: Vector6::new(0.0, 0.0, 0.0, g.x, g.y, g.z),
        }
    }

    /// The body's share of the momentum p and of the rest r of the momentum
    /// equation, for its spatial inertia `inertia` (momentum at a twist).
    fn terms(
        &self,
        inertia: impl Fn(&Vector6<f64>) -> Vector6<f64>,
    ) -> (JointVector<N>, JointVector<N>) {
        let momentum = inertia(&self.twist);
        let weight = inertia(&self.gravity);
        let gyroscopic = cross_force(&self.twist, &momentum);
        let mut p = JointVector::<N>::zeros();
        let mut r = JointVector::<N>::zeros();
        for j in 0..self.joints {
            let column = &self.columns[j];
            p[j] = column.dot(&momentum);
            r[j] =
                self.column_rates[j].dot(&momentum) - column.dot(&gyroscopic) + column.dot(&weight);
        }
        (p, r)
    }
}

/// The momentum equation's terms at one state: the known links' momentum
/// and rest (N·m·s, N·m), and the payload's as rows in π.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MomentumTerms<const N: usize> {
    /// Momentum of the known links, M₀ q̇ (N·m·s, N·s).
    pub momentum: JointVector<N>,
    /// The rest r of the known links (N·m, N).
    pub rest: JointVector<N>,
    /// The payload's momentum, `momentum_rows π`.
    pub momentum_rows: Regressor<N>,
    /// The payload's rest, `rest_rows π`.
    pub rest_rows: Regressor<N>,
}

impl<const N: usize> MomentumTerms<N> {
    /// The terms of `base` (the arm without payload) and of a payload on its
    /// tip frame at `state`.
    pub fn at(base: &SerialChain<N>, state: &ArmState<N>) -> Self {
        let mut terms = Self {
            momentum: JointVector::zeros(),
            rest: JointVector::zeros(),
            momentum_rows: Regressor::zeros(),
            rest_rows: Regressor::zeros(),
        };
        if N == 0 {
            return terms;
        }
        let frames = base.link_frames(&state.q);
        for (i, link) in base.links().iter().enumerate() {
            let body = BodyMotion::new(base, &frames, &frames[i], i + 1, &state.qd);
            let pi = parameters_of(link);
            let (p, r) = body.terms(|u| momentum_of(&pi, u));
            terms.momentum += p;
            terms.rest += r;
        }
        let tip = frames[N - 1] * base.tip();
        let body = BodyMotion::new(base, &frames, &tip, N, &state.qd);
        for k in 0..PAYLOAD_PARAMETERS {
            let unit = PayloadParameters::from_fn(|i, _| if i == k { 1.0 } else { 0.0 });
            let (p, r) = body.terms(|u| momentum_of(&unit, u));
            terms.momentum_rows.set_column(k, &p);
            terms.rest_rows.set_column(k, &r);
        }
        terms
    }

    /// Whether every number is finite.
    fn is_finite(&self) -> bool {
        self.momentum
            .iter()
            .chain(self.rest.iter())
            .chain(self.momentum_rows.iter())
            .chain(self.rest_rows.iter())
            .all(|v| v.is_finite())
    }
}

/// The largest gap between two samples that still makes an equation, in
/// control periods (as the SCARA's).
const MAX_GAP_PERIODS: f64 = 4.0;

/// The sample an equation starts from: its time, terms and the torque held after it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Held<const N: usize> {
    t_s: f64,
    terms: MomentumTerms<N>,
    tau: JointVector<N>,
}

/// The last sample observed and its terms (for [`RlsPayload::commanded`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Observed<const N: usize> {
    t_s: f64,
    state: ArmState<N>,
    terms: MomentumTerms<N>,
}

/// Online estimate of the payload on an arm's tip frame by regularised
/// recursive least squares (see the [module](self) documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct RlsPayload<const N: usize> {
    settings: ArmIdentificationSettings,
    control_period_s: f64,
    /// The controller's model without payload.
    base: SerialChain<N>,
    /// Torque bound per joint (N·m, N), each joint's equation scale.
    tau_scale: JointVector<N>,
    /// The least squares in π, from the prior payload's parameters.
    rls: InformationRls<PAYLOAD_PARAMETERS>,
    /// Least-squares parameters before the projection.
    estimate: PayloadParameters,
    filtered_rows: Regressor<N>,
    filtered_rhs: JointVector<N>,
    held: Option<Held<N>>,
    observed: Option<Observed<N>>,
    /// The projected estimate and the model carrying it.
    payload: LinkInertia,
    model: SerialChain<N>,
}

impl<const N: usize> RlsPayload<N> {
    /// An estimator on `base` (the controller's model without payload)
    /// starting at the payload `prior` (tip frame; a zero mass for none);
    /// refused when `base` cannot carry `prior`.
    pub fn new(
        settings: ArmIdentificationSettings,
        base: &SerialChain<N>,
        prior: &LinkInertia,
        limits: &ArmTorqueLimits<N>,
        control_period_s: f64,
    ) -> Result<Self, ChainError> {
        let model = base.with_tip_payload(prior)?;
        let total_kg: f64 = base.links().iter().map(|l| l.mass_kg).sum::<f64>() + prior.mass_kg;
        let std_kg = settings.prior_std_relative * total_kg;
        let r = settings.payload_radius_m;
        let std = PayloadParameters::from_fn(|i, _| match i {
            0 => std_kg,
            1..=3 => std_kg * r,
            _ => std_kg * r * r,
        });
        let prior_information = Information::from_diagonal(&std.map(|s| 1.0 / (s * s)));
        let prior_parameters = parameters_of(prior);
        let tau_scale = limits.max_nm().map(|t| t.max(0.0));
        Ok(Self {
            settings,
            control_period_s,
            base: *base,
            tau_scale,
            rls: InformationRls::new(prior_parameters, prior_information),
            estimate: prior_parameters,
            filtered_rows: Regressor::zeros(),
            filtered_rhs: JointVector::zeros(),
            held: None,
            observed: None,
            payload: *prior,
            model,
        })
    }

    /// The controller's model carrying the current estimate: always valid.
    pub fn model(&self) -> &SerialChain<N> {
        &self.model
    }

    /// The identified payload (tip frame): the estimate projected onto the
    /// bodies that fit the payload's ball, always a body.
    pub fn payload(&self) -> &LinkInertia {
        &self.payload
    }

    /// The least-squares parameters π before the projection.
    pub fn parameters(&self) -> &PayloadParameters {
        &self.estimate
    }

    /// Standard deviation of the estimated mass by the information (kg);
    /// never above the prior's.
    pub fn mass_std_kg(&self) -> f64 {
        self.rls
            .information()
            .cholesky()
            .map_or(0.0, |c| c.inverse()[(0, 0)].max(0.0).sqrt())
    }

    /// How many joint equations have updated the estimate.
    pub fn updates(&self) -> u64 {
        self.rls.updates()
    }

    /// Forgets the last sample (the torque applied after it is not known):
    /// the next equation starts at the next sample. The estimate stays.
    pub fn break_chain(&mut self) {
        self.held = None;
        self.observed = None;
        self.filtered_rows = Regressor::zeros();
        self.filtered_rhs = JointVector::zeros();
    }

    /// Takes the sample at `t_s` (s) measured as `state`: with the previous
    /// sample and the torque held since, one filtered equation per joint
    /// updates the estimate. Call before the law runs on `state`, then
    /// [`commanded`](Self::commanded) with the torque it chose.
    pub fn observe(&mut self, t_s: f64, state: &ArmState<N>) {
        let finite =
            t_s.is_finite() && state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite());
        if !finite {
            self.break_chain();
            return;
        }
        let terms = MomentumTerms::at(&self.base, state);
        if !terms.is_finite() {
            self.break_chain();
            return;
        }
        self.observed = Some(Observed {
            t_s,
            state: *state,
            terms,
        });
        let Some(held) = self.held else {
            return;
        };
        let dt = t_s - held.t_s;
        if !(dt > 0.0 && dt <= MAX_GAP_PERIODS * self.control_period_s) {
            self.held = None;
            self.filtered_rows = Regressor::zeros();
            self.filtered_rhs = JointVector::zeros();
            return;
        }
        let a = &held.terms;
        let half = 0.5 * dt;
        let rows = (terms.momentum_rows - a.momentum_rows) - (terms.rest_rows + a.rest_rows) * half;
        let known = (terms.momentum - a.momentum) - (terms.rest + a.rest) * half;
        let rhs = held.tau * dt - known;
        let alpha = (-dt / self.settings.filter_time_constant_s).exp();
        self.filtered_rows = self.filtered_rows * alpha + rows;
        self.filtered_rhs = self.filtered_rhs * alpha + rhs;
        // Forgetting towards the prior: old equations fade, the prior stays.
        self.rls
            .forget((-dt / self.settings.forgetting_time_constant_s).exp());
        // The filter's gain at constant input: each equation in units of bound·T_f.
        let gain = dt / (1.0 - alpha);
        for i in 0..N {
            let scale = self.tau_scale[i] * gain * self.settings.residual_std_relative;
            self.rls.add(
                &self.filtered_rows.row(i).into_owned(),
                self.filtered_rhs[i],
                scale,
            );
        }
        self.solve();
    }

    /// The torque (N·m, N) commanded on the sample last observed at `t_s`
    /// (s) as `state`, held until the next one.
    pub fn commanded(&mut self, t_s: f64, state: &ArmState<N>, tau: &JointVector<N>) {
        let finite = t_s.is_finite()
            && state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite())
            && tau.iter().all(|v| v.is_finite());
        if !finite {
            self.break_chain();
            return;
        }
        let terms = match self.observed {
            Some(o) if o.t_s == t_s && o.state == *state => o.terms,
            _ => MomentumTerms::at(&self.base, state),
        };
        if !terms.is_finite() {
            self.break_chain();
            return;
        }
        self.held = Some(Held {
            t_s,
            terms,
            tau: *tau,
        });
    }

    /// The least-squares parameters from the information, projected, and
    /// the model carrying them. Information that is not finite or not
    /// positive definite restarts from the prior; a model the chain refuses
    /// (never, for a body) keeps the previous one.
    fn solve(&mut self) {
        self.estimate = self.rls.solve();
        let payload = project(&self.estimate, self.settings.payload_radius_m);
        if let Ok(model) = self.base.with_tip_payload(&payload) {
            self.payload = payload;
            self.model = model;
        }
    }
}

#[cfg(test)]
mod tests;
