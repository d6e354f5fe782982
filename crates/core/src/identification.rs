//! Online identification of the arm's inertia: the three masses of the
//! controller's model (m1, m2, mt; the lengths are measured, not guessed),
//! estimated every cycle from the torques commanded and the joint states
//! measured, without joint accelerations.
//!
//! # The regression
//!
//! The SCARA's dynamics are linear in three base parameters,
//! `M(q) = [[θ1 + 2 θ2 c2, θ3 + θ2 c2], [θ3 + θ2 c2, θ3]]`, and those are
//! linear in the masses: `θ = A m` with
//! `θ1 = l1²/3 m1 + (l1² + l2²/3) m2 + (l1² + l2²) mt`,
//! `θ2 = l1 l2 (m2/2 + mt)`, `θ3 = l2² (m2/3 + mt)` (A is invertible for any
//! lengths). The generalised momentum `p = M(q) q̇` obeys `ṗ = τ + C(q, q̇)ᵀ q̇`
//! (because `Ṁ = C + Cᵀ`), and `Cᵀ q̇ = (0, −θ2 s2 q̇1 (q̇1 + q̇2))`. Integrated
//! over one control period under the held torque τ_k:
//!
//! `p(t_{k+1}) − p(t_k) + θ2 ∫ s2 q̇1 (q̇1 + q̇2) dt · e2 = τ_k Δt`,
//!
//! two equations linear in θ that need positions and velocities only (the
//! integral by the trapezoidal rule). Both sides are passed through the same
//! first-order filter (`F_k = α F_{k−1} + u_k`, `α = exp(−Δt / T_f)`), which
//! keeps the equations exact and averages the velocity noise over T_f.
//!
//! # The estimator
//!
//! Recursive least squares in the masses, in information form, each joint's
//! equation scaled by its torque bound and `residual_std_relative`. Old
//! equations fade with the time constant `forgetting_time_constant_s`, and
//! they fade towards the prior (the configured masses with a standard
//! deviation of `prior_std_relative` times their sum): the information is
//! `R = R0 + Σ_j λ^j φ_jᵀ φ_j`, so the covariance R⁻¹ never exceeds the
//! prior's, and a direction the motion does not excite (a circle that barely
//! moves the elbow) stays near the prior instead of drifting with the
//! sensor noise. The estimate, `R⁻¹ (R0 m0 + Σ_j λ^j φ_jᵀ y_j)` by Cholesky,
//! is projected onto the masses an arm may have ([`ScaraParams::validate`]:
//! link masses from 1 g, payload from 0), so [`RlsInertia::model`] is always
//! a valid model with a positive-definite mass matrix. Non-finite inputs are
//! skipped; information that is not positive definite restarts from the
//! prior. Everything is fixed-size: no allocation per cycle.

mod information;
pub mod payload;
pub use payload::{ArmIdentificationSettings, RlsPayload};

use crate::arm::ArmState;
use crate::law::TorqueLimits;
use crate::model::chain::{JointVector, SerialChain};
use crate::model::ArmDynamics;
use crate::model::{Joint2, JointState2, Scara, ScaraParams};
use crate::model::{LINK_MASS_RANGE_KG, PAYLOAD_RANGE_KG};
use crate::settings::{positive, SettingsError};
use information::InformationRls;
use nalgebra::{Matrix3, RowVector3, Vector3};
use serde::{Deserialize, Serialize};

/// Whether, and how, the controller identifies the arm's inertia.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum IdentificationMethod {
    /// The configured controller model is used as it is (the default).
    #[default]
    Off,
    /// Recursive least squares on the filtered momentum equations ([`RlsInertia`]).
    Rls,
}

impl IdentificationMethod {
    /// The name used in the config and in summaries.
    pub fn name(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Rls => "rls",
        }
    }
}

/// Settings of the online identification (`[identification]`), one set for
/// every law and every case.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentificationSettings {
    /// `off` (default) or `rls`.
    pub method: IdentificationMethod,
    /// Time constant T_f of the filter on the momentum equations (s, > 0);
    /// default 0.02 s.
    pub filter_time_constant_s: f64,
    /// Time constant of the forgetting (s, > 0): an equation this old counts
    /// 1/e as much as a new one; default 1 s.
    pub forgetting_time_constant_s: f64,
    /// Prior standard deviation of each mass, as a multiple of the
    /// configured model's total mass (> 0); default 1.
    pub prior_std_relative: f64,
    /// Standard deviation of an equation's residual, in units of the joint's
    /// torque bound (> 0): how much one equation is trusted against the
    /// prior; default 0.01.
    pub residual_std_relative: f64,
}

impl Default for IdentificationSettings {
    fn default() -> Self {
        Self {
            method: IdentificationMethod::Off,
            filter_time_constant_s: 0.02,
            forgetting_time_constant_s: 1.0,
            prior_std_relative: 1.0,
            residual_std_relative: 0.01,
        }
    }
}

impl IdentificationSettings {
    /// Checks every field (finite and > 0); the error names the field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("filter_time_constant_s", self.filter_time_constant_s)?;
        positive(
            "forgetting_time_constant_s",
            self.forgetting_time_constant_s,
        )?;
        positive("prior_std_relative", self.prior_std_relative)?;
        positive("residual_std_relative", self.residual_std_relative)?;
        Ok(())
    }

    /// The estimator these settings ask for, starting from `model`, for a
    /// loop of period `control_period_s` (s) and the torque bound `limits`;
    /// `None` when the method is `off`. Call [`validate`](Self::validate) first.
    pub fn build(
        &self,
        model: &Scara,
        limits: &TorqueLimits,
        control_period_s: f64,
    ) -> Option<RlsInertia> {
        match self.method {
            IdentificationMethod::Off => None,
            IdentificationMethod::Rls => {
                Some(RlsInertia::new(*self, model, limits, control_period_s))
            }
        }
    }
}

/// The largest gap between two samples that still makes an equation, in
/// control periods: a longer gap (a missed state, a safe action) restarts
/// the chain.
const MAX_GAP_PERIODS: f64 = 4.0;

/// The sample an equation starts from: its time, state and the torque held after it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Held {
    t_s: f64,
    state: JointState2,
    tau: Joint2,
}

/// Online estimate of the masses (m1, m2, mt) of the controller's model by
/// regularised recursive least squares (see the [module](self) documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct RlsInertia {
    settings: IdentificationSettings,
    control_period_s: f64,
    /// The model the estimate started from (lengths and prior masses).
    prior: Scara,
    /// θ = A m (kg·m² per kg).
    a: Matrix3<f64>,
    /// Torque bound per joint (N·m), each joint's equation scale.
    tau_scale: Joint2,
    /// The least squares in the masses (kg; information in 1/kg²), from
    /// the prior masses.
    rls: InformationRls<3>,
    /// Least-squares masses (m1, m2, mt) (kg) before the projection.
    estimate: Vector3<f64>,
    /// Filtered regressor rows (one per joint, in masses) and filtered torque impulses.
    filtered_rows: [RowVector3<f64>; 2],
    filtered_impulse: Joint2,
    /// The last sample and the torque commanded on it.
    held: Option<Held>,
    /// The model with the projected estimate.
    model: Scara,
}

impl RlsInertia {
    /// An estimator starting at `model`'s masses.
    pub fn new(
        settings: IdentificationSettings,
        model: &Scara,
        limits: &TorqueLimits,
        control_period_s: f64,
    ) -> Self {
        let p = model.params();
        let (l1, l2) = (p.l1_m, p.l2_m);
        let a = Matrix3::new(
            l1 * l1 / 3.0,
            l1 * l1 + l2 * l2 / 3.0,
            l1 * l1 + l2 * l2,
            0.0,
            l1 * l2 / 2.0,
            l1 * l2,
            0.0,
            l2 * l2 / 3.0,
            l2 * l2,
        );
        let total = p.m1_kg + p.m2_kg + p.mt_kg;
        let std = settings.prior_std_relative * total;
        let prior_information = Matrix3::identity() / (std * std);
        let prior_masses = Vector3::new(p.m1_kg, p.m2_kg, p.mt_kg);
        let tmax = limits.max_nm();
        // A joint without torque (bound 0) gives no equation: scale 0 skips it.
        let tau_scale = Joint2::new(tmax[0].max(0.0), tmax[1].max(0.0));
        Self {
            settings,
            control_period_s,
            prior: *model,
            a,
            tau_scale,
            rls: InformationRls::new(prior_masses, prior_information),
            estimate: prior_masses,
            filtered_rows: [RowVector3::zeros(); 2],
            filtered_impulse: Joint2::zeros(),
            held: None,
            model: *model,
        }
    }

    /// The controller's model with the current estimate: always valid.
    pub fn model(&self) -> &Scara {
        &self.model
    }

    /// The masses (m1, m2, mt) (kg) of [`model`](Self::model): the estimate
    /// projected onto the masses an arm may have.
    pub fn masses_kg(&self) -> [f64; 3] {
        let p = self.model.params();
        [p.m1_kg, p.m2_kg, p.mt_kg]
    }

    /// Standard deviations of the estimated masses by the information (kg);
    /// never above the prior's.
    pub fn masses_std_kg(&self) -> [f64; 3] {
        let cov = self
            .rls
            .information()
            .cholesky()
            .map_or(Matrix3::zeros(), |c| c.inverse());
        [0, 1, 2].map(|i| cov[(i, i)].max(0.0).sqrt())
    }

    /// How many joint equations have updated the estimate.
    pub fn updates(&self) -> u64 {
        self.rls.updates()
    }

    /// Forgets the last sample (the torque applied after it is not known:
    /// a safe action, a restart): the next equation starts at the next
    /// sample. The estimate stays.
    pub fn break_chain(&mut self) {
        self.held = None;
        self.filtered_rows = [RowVector3::zeros(); 2];
        self.filtered_impulse = Joint2::zeros();
    }

    /// Takes the sample at `t_s` (s) measured as `state`: with the previous
    /// sample and the torque held since, one filtered equation per joint
    /// updates the estimate. Call before the law runs on `state`, then
    /// [`commanded`](Self::commanded) with the torque it chose.
    pub fn observe(&mut self, t_s: f64, state: &JointState2) {
        let finite =
            t_s.is_finite() && state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite());
        if !finite {
            self.break_chain();
            return;
        }
        let Some(held) = self.held else {
            return;
        };
        let dt = t_s - held.t_s;
        if !(dt > 0.0 && dt <= MAX_GAP_PERIODS * self.control_period_s) {
            self.break_chain();
            return;
        }
        let rows = self.rows_in_masses(&held.state, state, dt);
        let alpha = (-dt / self.settings.filter_time_constant_s).exp();
        for (i, row) in rows.iter().enumerate() {
            self.filtered_rows[i] = self.filtered_rows[i] * alpha + row;
            self.filtered_impulse[i] = self.filtered_impulse[i] * alpha + held.tau[i] * dt;
        }
        // Forgetting towards the prior: old equations fade, the prior stays.
        self.rls
            .forget((-dt / self.settings.forgetting_time_constant_s).exp());
        // The filter's gain at constant input: each equation in units of bound·T_f.
        let gain = dt / (1.0 - alpha);
        for i in 0..2 {
            let scale = self.tau_scale[i] * gain * self.settings.residual_std_relative;
            self.rls
                .add(&self.filtered_rows[i], self.filtered_impulse[i], scale);
        }
        self.solve();
    }

    /// The torque (N·m) commanded on the sample last observed at `t_s` (s),
    /// held until the next one.
    pub fn commanded(&mut self, t_s: f64, state: &JointState2, tau: &Joint2) {
        let finite = t_s.is_finite()
            && state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite())
            && tau.iter().all(|v| v.is_finite());
        self.held = finite.then_some(Held {
            t_s,
            state: *state,
            tau: *tau,
        });
        if !finite {
            self.break_chain();
        }
    }

    /// The two momentum equations from `a` to `b` over `dt` (s), as rows in the masses.
    fn rows_in_masses(&self, a: &JointState2, b: &JointState2, dt: f64) -> [RowVector3<f64>; 2] {
        let momentum_rows = |s: &JointState2| {
            let c2 = s.q[1].cos();
            let (w1, w2) = (s.qd[0], s.qd[1]);
            (
                RowVector3::new(w1, c2 * (2.0 * w1 + w2), w2),
                RowVector3::new(0.0, c2 * w1, w1 + w2),
            )
        };
        let coriolis = |s: &JointState2| s.q[1].sin() * s.qd[0] * (s.qd[0] + s.qd[1]);
        let (pa1, pa2) = momentum_rows(a);
        let (pb1, pb2) = momentum_rows(b);
        let row1 = pb1 - pa1;
        let mut row2 = pb2 - pa2;
        row2[1] += 0.5 * dt * (coriolis(a) + coriolis(b));
        [row1 * self.a, row2 * self.a]
    }

    /// The least-squares masses from the information, projected onto the
    /// masses an arm may have, and the model built from them. Information
    /// that is not finite or not positive definite restarts from the prior.
    fn solve(&mut self) {
        self.estimate = self.rls.solve();
        let (lo, hi) = LINK_MASS_RANGE_KG;
        let (plo, phi) = PAYLOAD_RANGE_KG;
        let params = ScaraParams {
            m1_kg: self.estimate[0].clamp(lo, hi),
            m2_kg: self.estimate[1].clamp(lo, hi),
            mt_kg: self.estimate[2].clamp(plo, phi),
            ..*self.prior.params()
        };
        // Inside the ranges by construction; the prior if it ever were not.
        self.model = Scara::new(params).unwrap_or(self.prior);
    }
}

/// An online estimate of some of the controller's model's parameters, as
/// the controller runs it every cycle: [`observe`](Self::observe) the
/// measured state before the law runs, tell it the torque
/// [`commanded`](Self::commanded) after, and the law runs on
/// [`model`](Self::model). Fixed-size: no allocation per cycle.
pub trait OnlineIdentification<const N: usize, D> {
    /// The controller's model with the current estimate: always valid.
    fn model(&self) -> &D;
    /// Takes the sample at `t_s` (s) measured as `state`.
    fn observe(&mut self, t_s: f64, state: &ArmState<N>);
    /// The torque (N·m, N) commanded on the sample last observed at `t_s`
    /// (s), held until the next one.
    fn commanded(&mut self, t_s: f64, state: &ArmState<N>, tau: &JointVector<N>);
    /// Forgets the last sample (the torque applied after it is not the
    /// law's); the estimate stays.
    fn break_chain(&mut self);
}

/// A controller's model of the arm and the online identification it has:
/// the SCARA's closed form its three masses ([`RlsInertia`]), a serial
/// chain the payload on its tip ([`RlsPayload`]).
pub trait IdentifiableModel<const N: usize>: ArmDynamics<N> + Clone + std::fmt::Debug {
    /// The estimator of this model's parameters.
    type Identification: OnlineIdentification<N, Self> + Clone + std::fmt::Debug;
}

impl IdentifiableModel<2> for Scara {
    type Identification = RlsInertia;
}

impl OnlineIdentification<2, Scara> for RlsInertia {
    fn model(&self) -> &Scara {
        RlsInertia::model(self)
    }
    fn observe(&mut self, t_s: f64, state: &ArmState<2>) {
        RlsInertia::observe(self, t_s, &(*state).into());
    }
    fn commanded(&mut self, t_s: f64, state: &ArmState<2>, tau: &Joint2) {
        RlsInertia::commanded(self, t_s, &(*state).into(), tau);
    }
    fn break_chain(&mut self) {
        RlsInertia::break_chain(self);
    }
}

impl<const N: usize> IdentifiableModel<N> for SerialChain<N> {
    type Identification = RlsPayload<N>;
}

impl<const N: usize> OnlineIdentification<N, SerialChain<N>> for RlsPayload<N> {
    fn model(&self) -> &SerialChain<N> {
        RlsPayload::model(self)
    }
    fn observe(&mut self, t_s: f64, state: &ArmState<N>) {
        RlsPayload::observe(self, t_s, state);
    }
    fn commanded(&mut self, t_s: f64, state: &ArmState<N>, tau: &JointVector<N>) {
        RlsPayload::commanded(self, t_s, state, tau);
    }
    fn break_chain(&mut self) {
        RlsPayload::break_chain(self);
    }
}

#[cfg(test)]
mod tests;
