//! The run summary (`summary.json`, a stable format scripts build on) and a
//! finished run: its summary and its trace.

use super::trace::{write_trace_csv, TraceRow};
use super::verdict::{self, NonFinite, NonFiniteMonitor, Sample};
use crate::config::Scenario;
use crate::law::{Fallback, LawKind, PdTarget};
use crate::output::{self, WriteError};
use crate::qp::QpStatus;
use pointwise_core::control::tracking::{TrackingMonitor, TrackingSettings};
use pointwise_core::control::ArmControlStep;
use serde::{Deserialize, Serialize};
use std::io::Write;

/// The run summary (`summary.json`). Key names are stable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Law name (`rmac`, `pointwise-optimal`, `pd-optimal`, `mpc`), or
    /// `bound-mean` / `bound-max` for the replay of `pointwise bound`.
    pub law: String,
    /// Every law the run used, in order, each from the step it first
    /// answered: one entry (the starting `law` from step 0) unless a
    /// launched run was switched (`pointwise switch`).
    #[serde(default)]
    pub laws: Vec<LawSpan>,
    /// Control steps N (samples k = 0..=N).
    pub steps: u64,
    /// Samples summarised (N + 1 for a complete run).
    pub samples: u64,
    /// Largest path error (mm); unknown (NaN, `null` in JSON) when the run
    /// went non-finite (see `non_finite`), as are the other error figures.
    pub max_path_error_mm: f64,
    /// Mean path error (mm).
    pub mean_path_error_mm: f64,
    /// Path error at the last sample (mm).
    pub final_path_error_mm: f64,
    /// Largest path error over the second half of the run, once the start-up
    /// transient (the arm starts at rest, the path does not) is over (mm);
    /// null when the run stopped before its second half.
    pub max_path_error_second_half_mm: Option<f64>,
    /// Largest |tau_i| per joint (N·m).
    pub max_abs_torque_nm: [f64; 2],
    /// Torque bound per joint (N·m).
    pub torque_bound_nm: [f64; 2],
    /// Fraction of samples with some joint's torque at its bound.
    pub bound_active_fraction: f64,
    /// Mean QP sweeps per step.
    pub qp_iterations_mean: f64,
    /// Largest QP sweeps in one step.
    pub qp_iterations_max: u32,
    /// Steps whose QP hit its sweep cap.
    pub qp_capped: u64,
    /// Steps whose QP was detected infeasible.
    pub qp_infeasible: u64,
    /// Steps that used a fallback answer.
    pub fallbacks: u64,
    /// Samples whose tip position is unknown (a non-finite measured angle,
    /// answered with the safe action): not in the path error figures, whose
    /// mean is over the other samples. Omitted when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub samples_without_position: u64,
    /// Fixed velocity gains (1/s) of RMAC and pointwise optimal; null for the others.
    pub kv: Option<[f64; 2]>,
    /// Fixed position gains (1/s²) of RMAC and pointwise optimal; null for the others.
    pub kp: Option<[f64; 2]>,
    /// PD-optimal target (`horizon` or `literal`); null for the others.
    pub pd_target: Option<PdTarget>,
    /// PD-optimal horizon (s); null for the others.
    pub horizon_s: Option<f64>,
    /// Factor on every mass in the controller's model.
    pub model_scale: f64,
    /// True when the run lost its path: the path error stayed above
    /// `tracking.lost_error_m` for `tracking.lost_after_s` (see
    /// `pointwise_core::control::tracking`).
    pub tracking_lost: bool,
    /// The control step at which the path was lost; null when it was not.
    pub tracking_lost_step: Option<u64>,
    /// Where the run first went non-finite (state, tip error or torque) and
    /// how the controller answered it; null when it stayed finite. A
    /// non-finite run failed (see [`crate::sim::verdict`]).
    pub non_finite: Option<NonFinite>,
    /// The controller model's masses (m1, m2, mt) (kg) as identified online
    /// at the run's end (`[identification] method = "rls"`); omitted when
    /// identification is off or the run's figures came over IPC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identified_masses_kg: Option<[f64; 3]>,
}

/// One law of a run (`summary.json`'s `laws`) and the control step from
/// which it ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LawSpan {
    /// Law name (as the summary's `law`).
    pub law: String,
    /// The first control step k it answered.
    pub from_step: u64,
    /// That step's time t_k = k T (s).
    pub from_s: f64,
}

impl LawSpan {
    /// The law a run starts with: `law` from step 0.
    pub fn starting(law: &str) -> Self {
        Self {
            law: law.to_string(),
            from_step: 0,
            from_s: 0.0,
        }
    }
}

/// The summary line's `, laws: pd-optimal (from 0 s), mpc (from 2.345 s)`,
/// or nothing when the run used one law.
pub fn laws_text(laws: &[LawSpan]) -> String {
    if laws.len() < 2 {
        return String::new();
    }
    let each: Vec<String> = laws
        .iter()
        .map(|l| {
            let s = format!("{:.3}", l.from_s);
            let s = s.trim_end_matches('0').trim_end_matches('.');
            format!("{} (from {s} s)", l.law)
        })
        .collect();
    format!(", laws: {}", each.join(", "))
}

/// What a summary counts of one cycle beyond its trace row: whether a
/// torque was at its bound, the QP's outcome and the law's fallback.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleOutcome {
    /// Bit i set when joint i's torque is at its bound.
    pub torque_at_bound: u32,
    /// The QP's outcome; `None` for RMAC (or a cycle without a law).
    pub qp_status: Option<QpStatus>,
    /// The fallback the law used, if any.
    pub fallback: Fallback,
}

impl<const N: usize> From<&ArmControlStep<N>> for CycleOutcome {
    fn from(step: &ArmControlStep<N>) -> Self {
        Self {
            torque_at_bound: step.active_bounds,
            qp_status: step.qp_status,
            fallback: step.fallback,
        }
    }
}

/// Accumulates a [`Summary`] row by row, without storing the rows.
#[derive(Debug, Clone)]
pub struct SummaryBuilder {
    summary: Summary,
    tracking: TrackingMonitor,
    non_finite: NonFiniteMonitor,
    control_period_s: f64,
    error_sum_mm: f64,
    iterations_sum: u64,
    bound_active: u64,
}

impl SummaryBuilder {
    /// An empty summary for this scenario.
    pub fn new(scenario: &Scenario) -> Self {
        let law = &scenario.config.law;
        let fixed = matches!(law.kind, LawKind::Rmac | LawKind::PointwiseOptimal);
        let pd = (law.kind == LawKind::PdOptimal).then_some(&law.pd_optimal);
        Self {
            summary: Summary {
                law: law.kind.name().to_string(),
                laws: vec![LawSpan::starting(law.kind.name())],
                steps: scenario.steps,
                samples: 0,
                max_path_error_mm: 0.0,
                mean_path_error_mm: 0.0,
                final_path_error_mm: 0.0,
                max_path_error_second_half_mm: None,
                max_abs_torque_nm: [0.0; 2],
                torque_bound_nm: scenario.limits.max_nm().into(),
                bound_active_fraction: 0.0,
                qp_iterations_mean: 0.0,
                qp_iterations_max: 0,
                qp_capped: 0,
                qp_infeasible: 0,
                fallbacks: 0,
                samples_without_position: 0,
                kv: fixed.then_some(law.kv),
                kp: fixed.then_some(law.kp),
                pd_target: pd.map(|p| p.target),
                horizon_s: pd.map(|p| p.horizon_s),
                model_scale: scenario.config.controller_model.mass_scale,
                tracking_lost: false,
                tracking_lost_step: None,
                non_finite: None,
                identified_masses_kg: None,
            },
            tracking: TrackingMonitor::new(scenario.config.tracking),
            non_finite: NonFiniteMonitor::default(),
            control_period_s: scenario.control_period_s,
            error_sum_mm: 0.0,
            iterations_sum: 0,
            bound_active: 0,
        }
    }

    /// Adds one sample that the law answered.
    pub fn add(&mut self, row: &TraceRow, diagnostics: &CycleOutcome) {
        self.add_answer(row, diagnostics, false);
    }

    /// Adds one sample; `safe_action`: the controller answered it with its
    /// safe action (a launched run's telemetry says so).
    pub fn add_answer(&mut self, row: &TraceRow, diagnostics: &CycleOutcome, safe_action: bool) {
        self.non_finite.observe(&Sample {
            step: verdict::step_of(row.t, self.control_period_s),
            time_s: row.t,
            q: &row.q,
            qd: &row.qd,
            error_m: &row.e,
            tau: &row.tau,
            law_torque_zeroed: diagnostics.fallback == Fallback::ZeroTorque,
            safe_action,
        });
        let s = &mut self.summary;
        let err_mm = row.path_error_m() * 1e3;
        s.samples += 1;
        if err_mm.is_finite() {
            s.max_path_error_mm = s.max_path_error_mm.max(err_mm);
            s.final_path_error_mm = err_mm;
            if 2 * (s.samples - 1) >= s.steps {
                let so_far = s.max_path_error_second_half_mm.unwrap_or(0.0);
                s.max_path_error_second_half_mm = Some(so_far.max(err_mm));
            }
            self.error_sum_mm += err_mm;
        } else {
            s.samples_without_position += 1;
        }
        for i in 0..2 {
            s.max_abs_torque_nm[i] = s.max_abs_torque_nm[i].max(row.tau[i].abs());
        }
        if diagnostics.torque_at_bound != 0 {
            self.bound_active += 1;
        }
        self.iterations_sum += u64::from(row.qp_iterations);
        s.qp_iterations_max = s.qp_iterations_max.max(row.qp_iterations);
        match diagnostics.qp_status {
            Some(QpStatus::IterationCap) => s.qp_capped += 1,
            Some(QpStatus::Infeasible) => s.qp_infeasible += 1,
            _ => {}
        }
        if diagnostics.fallback != Fallback::None {
            s.fallbacks += 1;
        }
        if !s.tracking_lost && self.tracking.observe(row.t, row.path_error_m()) {
            s.tracking_lost = true;
            s.tracking_lost_step = Some(verdict::step_of(row.t, self.control_period_s));
        }
    }

    /// Records the masses (kg) the controller identified online.
    pub fn set_identified_masses_kg(&mut self, masses_kg: Option<[f64; 3]>) {
        self.summary.identified_masses_kg = masses_kg;
    }

    /// The summary so far.
    pub fn finish(&self) -> Summary {
        let mut s = self.summary.clone();
        let n = s.samples.max(1) as f64;
        let measured = (s.samples - s.samples_without_position).max(1) as f64;
        s.mean_path_error_mm = self.error_sum_mm / measured;
        s.bound_active_fraction = self.bound_active as f64 / n;
        s.qp_iterations_mean = self.iterations_sum as f64 / n;
        s.non_finite = self.non_finite.first();
        if s.non_finite.is_some() {
            // Unknown, not the figures of the samples that stayed finite.
            s.max_path_error_mm = f64::NAN;
            s.mean_path_error_mm = f64::NAN;
            s.final_path_error_mm = f64::NAN;
            s.max_path_error_second_half_mm = s.max_path_error_second_half_mm.map(|_| f64::NAN);
        }
        s
    }
}

impl Summary {
    /// The warning line of a run that lost its path (without `warning: `),
    /// or `None` when it kept it.
    pub fn tracking_lost_warning(&self, tracking: &TrackingSettings) -> Option<String> {
        verdict::tracking_lost_warning(self.tracking_lost_step, tracking)
    }
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// A finished run: its summary and every row.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// The summary.
    pub summary: Summary,
    /// One row per sample k = 0..=N.
    pub rows: Vec<TraceRow>,
}

impl RunRecord {
    /// Writes `dir/trace.csv` and `dir/summary.json`, creating `dir`. Both
    /// are written in full before either is put in place, so a full disk
    /// leaves neither half-written (see [`crate::output`]).
    pub fn write_to(&self, dir: &std::path::Path) -> Result<(), WriteError> {
        output::create_dir(dir)?;
        let trace = output::stage(&dir.join("trace.csv"), |f| write_trace_csv(f, &self.rows))?;
        let json = serde_json::to_string_pretty(&self.summary).map_err(std::io::Error::other);
        let summary = output::stage(&dir.join("summary.json"), |f| {
            f.write_all((json? + "\n").as_bytes())
        })?;
        output::commit_all([trace, summary])
    }
}
