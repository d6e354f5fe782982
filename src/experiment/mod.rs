//! The paper's experiment (Hyun et al. 1988, section 5) as one function: the
//! three laws on the circle at the paper's gains, the PD-optimal control runs,
//! and the model-error sweep of Fig. 8; beside them, marked as beyond the
//! paper, PD-optimal's feasible-horizon target and the model-predictive law;
//! and the offline bounds of the scenario as reference rows ([`bounds`]).

pub mod arm;

use crate::bound::{run_bound, BoundError, BoundStart};
use crate::config::{Config, IdentificationMethod, Scenario, ScenarioError};
use crate::law::{LawKind, PdTarget};
use crate::sim::{run_offline, Summary};
use pointwise_core::offline::{Objective, OfflineSettings};
use serde::Serialize;

/// The paper's three fixed gain pairs (Kv, Kp), on both axes.
pub const PAPER_GAINS: [(f64, f64); 3] = [(1.0, 1.0), (12.0, 36.0), (54.0, 300.0)];
/// Model-scale factors of the robustness sweep (Fig. 8).
pub const MODEL_SCALES: [f64; 6] = [0.3, 0.5, 0.7, 1.0, 1.2, 1.5];

/// What one run of the experiment was.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSpec {
    /// Short label, e.g. `rmac kv=12 kp=36`.
    pub label: String,
    /// Which group of the experiment it belongs to.
    pub group: &'static str,
    /// Law.
    pub law: LawKind,
    /// Fixed gains (kv, kp) for RMAC and pointwise optimal.
    pub gains: Option<(f64, f64)>,
    /// PD-optimal target.
    pub target: Option<PdTarget>,
    /// Factor on every mass of the controller's model.
    pub model_scale: f64,
    /// Online identification of the model's masses; omitted from
    /// `paper.json` when off (every paper run).
    #[serde(skip_serializing_if = "is_off")]
    pub identification: IdentificationMethod,
}

fn is_off(method: &IdentificationMethod) -> bool {
    *method == IdentificationMethod::Off
}

/// One run and its result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunResult {
    /// What ran.
    pub spec: RunSpec,
    /// Its summary, as `pointwise sim` writes it.
    pub summary: Summary,
}

/// The whole experiment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperReport {
    /// Horizon h of PD-optimal (s).
    pub horizon_s: f64,
    /// Control period (s).
    pub control_period_s: f64,
    /// Every run.
    pub runs: Vec<RunResult>,
    /// The offline bounds of the exact-model scenario (reference rows; empty
    /// until [`bounds`] fills them).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub bounds: Vec<BoundResult>,
}

/// One offline bound of the scenario, as `pointwise bound` computes it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundResult {
    /// Row label, e.g. `lower bound: min of the mean`.
    pub label: String,
    /// The objective minimised (`mean` or `max`).
    pub objective: &'static str,
    /// The replay's summary, as `pointwise bound` writes it.
    pub summary: Summary,
    /// Optimiser iterations over every continuation stage.
    pub iterations: u32,
}

/// The offline bounds (min of the max, min of the mean path error) of the
/// exact-model scenario `base`, each from an mpc run's torques, with the
/// default optimiser settings (as `pointwise bound`).
pub fn bounds(base: &Config) -> Result<Vec<BoundResult>, BoundError> {
    let mut exact = base.clone();
    exact.controller_model.mass_scale = 1.0;
    let scenario = Scenario::new(exact).map_err(|e| BoundError::Config(e.into()))?;
    let mut out = Vec::new();
    for (objective, label) in [
        (Objective::MaxPathError, "lower bound: min of the max"),
        (Objective::MeanPathError, "lower bound: min of the mean"),
    ] {
        let b = run_bound(
            &scenario,
            objective,
            &BoundStart::Mpc,
            &OfflineSettings::default(),
            |_, _| {},
        )?;
        out.push(BoundResult {
            label: label.to_string(),
            objective: objective.name(),
            summary: b.record.summary,
            iterations: b.solution.stages.iter().map(|s| s.iterations).sum(),
        });
    }
    Ok(out)
}

/// The list of runs, in report order.
pub fn plan(base: &Config) -> Vec<RunSpec> {
    let h = base.law.pd_optimal.horizon_s;
    let mut specs = Vec::new();
    let fixed = |law: LawKind, g: (f64, f64), scale: f64, group| RunSpec {
        label: format!("{} kv={} kp={}", law.name(), g.0, g.1),
        group,
        law,
        gains: Some(g),
        target: None,
        model_scale: scale,
        identification: IdentificationMethod::Off,
    };
    let pd = |target: PdTarget, scale: f64, group| RunSpec {
        label: match target {
            PdTarget::Horizon => "pd-optimal".to_string(),
            PdTarget::Literal => "pd-optimal literal target".to_string(),
            PdTarget::FeasibleHorizon => "pd-optimal feasible-horizon target".to_string(),
        },
        group,
        law: LawKind::PdOptimal,
        gains: None,
        target: Some(target),
        model_scale: scale,
        identification: IdentificationMethod::Off,
    };
    let mpc = |scale: f64, group| RunSpec {
        label: "mpc".to_string(),
        group,
        law: LawKind::Mpc,
        gains: None,
        target: None,
        model_scale: scale,
        identification: IdentificationMethod::Off,
    };
    let mpc_identified = |scale: f64, group| RunSpec {
        label: "mpc, rls identification".to_string(),
        identification: IdentificationMethod::Rls,
        ..mpc(scale, group)
    };
    let control_gains = (2.0 / h, 1.0 / (h * h));
    for law in [LawKind::Rmac, LawKind::PointwiseOptimal] {
        for g in PAPER_GAINS {
            specs.push(fixed(law, g, 1.0, "exact-model"));
        }
    }
    specs.push(pd(PdTarget::Horizon, 1.0, "exact-model"));
    specs.push(pd(PdTarget::FeasibleHorizon, 1.0, "beyond-the-paper"));
    specs.push(mpc(1.0, "beyond-the-paper"));
    specs.push(mpc_identified(1.0, "beyond-the-paper"));
    specs.push(fixed(
        LawKind::PointwiseOptimal,
        control_gains,
        1.0,
        "control",
    ));
    specs.push(fixed(LawKind::Rmac, control_gains, 1.0, "control"));
    specs.push(pd(PdTarget::Literal, 1.0, "control"));
    for scale in MODEL_SCALES {
        for law in [LawKind::Rmac, LawKind::PointwiseOptimal] {
            for g in PAPER_GAINS {
                specs.push(fixed(law, g, scale, "model-error"));
            }
        }
        specs.push(fixed(
            LawKind::PointwiseOptimal,
            control_gains,
            scale,
            "model-error",
        ));
        specs.push(pd(PdTarget::Horizon, scale, "model-error"));
        specs.push(pd(PdTarget::FeasibleHorizon, scale, "model-error"));
        specs.push(mpc(scale, "model-error"));
        specs.push(mpc_identified(scale, "model-error"));
    }
    specs
}

/// The scenario of one run: `base` with the run's law, gains and model scale.
pub fn scenario_for(base: &Config, spec: &RunSpec) -> Result<Scenario, ScenarioError> {
    let mut c = base.clone();
    c.law.kind = spec.law;
    if let Some((kv, kp)) = spec.gains {
        c.law.kv = [kv; 2];
        c.law.kp = [kp; 2];
    }
    if let Some(t) = spec.target {
        c.law.pd_optimal.target = t;
    }
    c.controller_model.mass_scale = spec.model_scale;
    c.identification.method = spec.identification;
    Scenario::new(c)
}

/// Runs every planned run, calling `progress(done, total)` after each.
pub fn run(
    base: &Config,
    mut progress: impl FnMut(usize, usize),
) -> Result<PaperReport, ScenarioError> {
    let specs = plan(base);
    let total = specs.len();
    let mut runs = Vec::with_capacity(total);
    for (i, spec) in specs.into_iter().enumerate() {
        let scenario = scenario_for(base, &spec)?;
        let summary = run_offline(&scenario).summary;
        runs.push(RunResult { spec, summary });
        progress(i + 1, total);
    }
    Ok(PaperReport {
        horizon_s: base.law.pd_optimal.horizon_s,
        control_period_s: base.timing.control_period_s,
        runs,
        bounds: Vec::new(),
    })
}

impl PaperReport {
    /// The report as Markdown tables.
    pub fn to_markdown(&self) -> String {
        use std::fmt::Write;
        let mut md = String::new();
        let _ = writeln!(
            md,
            "# The paper's experiment\n\nCircle centre (450, 130) mm, radius 30 mm, 190.2 mm/s, two laps; torque bound (4, 2) N·m; control period {} ms; PD-optimal horizon h = {} ms.\n",
            self.control_period_s * 1e3,
            self.horizon_s * 1e3
        );
        let _ = writeln!(md, "## Exact model (Fig. 4) and control runs\n");
        let _ = writeln!(
            md,
            "| run | max error (mm) | mean error (mm) | max error, 2nd half (mm) | max abs torque (N·m) | at bound | QP sweeps mean / max | capped | infeasible |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|"
        );
        for b in &self.bounds {
            let s = &b.summary;
            let _ = writeln!(
                md,
                "| {} (offline, `pointwise bound --objective {}`) | {:.4} | {:.4} | {} | {:.3}, {:.3} | {:.1} % | – | – | – |",
                b.label,
                b.objective,
                s.max_path_error_mm,
                s.mean_path_error_mm,
                s.max_path_error_second_half_mm
                    .map_or("–".to_string(), |e| format!("{e:.4}")),
                s.max_abs_torque_nm[0],
                s.max_abs_torque_nm[1],
                s.bound_active_fraction * 100.0,
            );
        }
        for r in self.runs.iter().filter(|r| r.spec.group != "model-error") {
            let s = &r.summary;
            let _ = writeln!(
                md,
                "| {}{} | {:.3} | {:.3} | {} | {:.3}, {:.3} | {:.1} % | {:.1} / {} | {} | {} |",
                r.spec.label,
                match r.spec.group {
                    "control" => " (control)",
                    "beyond-the-paper" => " (beyond the paper)",
                    _ => "",
                },
                s.max_path_error_mm,
                s.mean_path_error_mm,
                s.max_path_error_second_half_mm
                    .map_or("–".to_string(), |e| format!("{e:.4}")),
                s.max_abs_torque_nm[0],
                s.max_abs_torque_nm[1],
                s.bound_active_fraction * 100.0,
                s.qp_iterations_mean,
                s.qp_iterations_max,
                s.qp_capped,
                s.qp_infeasible
            );
        }
        let _ = writeln!(
            md,
            "\n## Model error (Fig. 8): max / mean path error (mm) against the factor on every mass of the controller's model\n"
        );
        let mut header = "| run |".to_string();
        let mut rule = "|---|".to_string();
        for s in crate::experiment::MODEL_SCALES {
            let _ = write!(header, " {s} |");
            rule.push_str("---:|");
        }
        let _ = writeln!(md, "{header}\n{rule}");
        let sweep: Vec<&RunResult> = self
            .runs
            .iter()
            .filter(|r| r.spec.group == "model-error")
            .collect();
        let mut labels: Vec<&str> = Vec::new();
        for r in &sweep {
            if !labels.contains(&r.spec.label.as_str()) {
                labels.push(&r.spec.label);
            }
        }
        for label in labels {
            let _ = write!(md, "| {label} |");
            for scale in MODEL_SCALES {
                match sweep
                    .iter()
                    .find(|r| r.spec.label == label && r.spec.model_scale == scale)
                {
                    Some(r) => {
                        let _ = write!(
                            md,
                            " {:.2} / {:.2} |",
                            r.summary.max_path_error_mm, r.summary.mean_path_error_mm
                        );
                    }
                    None => md.push_str(" – |"),
                }
            }
            md.push('\n');
        }
        md
    }
}
