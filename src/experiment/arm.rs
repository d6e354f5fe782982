//! The comparison of the three laws on an arm scenario (`pointwise compare`),
//! the arm counterpart of the paper's experiment: each law with the exact
//! model, then each law against a model-error sweep (every link mass and
//! inertia of the controller's model scaled by [`ARM_MASS_SCALES`]). Every
//! run is an offline run ([`run_arm_offline`]) whose every torque is checked
//! against the bound.

use crate::config::ArmScenario;
use crate::plot::data::SweepLine;
use crate::sim::{run_arm_offline, ArmSummary};
use pointwise_core::control::ArmLawKind;
use pointwise_core::settings::SettingsError;
use serde::Serialize;
use std::fmt::Write as _;

/// Factors on the controller model's masses in the sweep (1 = exact).
pub const ARM_MASS_SCALES: [f64; 5] = [0.5, 0.8, 1.0, 1.25, 1.5];

/// The comparison's results.
#[derive(Debug, Clone, Serialize)]
pub struct ArmComparison {
    /// Robot name.
    pub robot: String,
    /// Joints N.
    pub joints: usize,
    /// Task.
    pub task: String,
    /// Torque bound per joint (N·m, N).
    pub torque_bound_nm: Vec<f64>,
    /// Reference gains (kv 1/s, kp 1/s²) of RMAC and pointwise optimal, on
    /// every task axis (the first axis's if they differ).
    pub reference_gains: (f64, f64),
    /// Every run: each law at each mass scale, law by law.
    pub runs: Vec<ArmSummary>,
    /// Sample times of the exact-model runs (s).
    #[serde(skip)]
    pub t_s: Vec<f64>,
    /// Tip error (mm) over time of each law with the exact model.
    #[serde(skip)]
    pub exact_tip_errors_mm: Vec<(String, Vec<f64>)>,
}

/// Runs the three laws at every mass scale; `progress(done, total)` after each run.
pub fn compare(
    scenario: &ArmScenario,
    mut progress: impl FnMut(usize, usize),
) -> Result<ArmComparison, SettingsError> {
    let total = ArmLawKind::PAPER.len() * ARM_MASS_SCALES.len();
    let mut runs = Vec::with_capacity(total);
    let mut t_s = Vec::new();
    let mut exact = Vec::new();
    for kind in ArmLawKind::PAPER {
        for scale in ARM_MASS_SCALES {
            let variant = scenario.with_law_and_mass_scale(kind, scale)?;
            let record = run_arm_offline(&variant)?;
            if scale == 1.0 {
                t_s = record.rows.iter().map(|r| r.time_s).collect();
                let errors = record.rows.iter().map(|r| r.tip_error_m() * 1e3).collect();
                exact.push((kind.name().to_string(), errors));
            }
            runs.push(record.summary);
            progress(runs.len(), total);
        }
    }
    let first = runs.first();
    Ok(ArmComparison {
        robot: scenario.config.robot.name.clone(),
        joints: scenario.joint_count(),
        task: first.map(|r| r.task.clone()).unwrap_or_default(),
        torque_bound_nm: scenario.torque_max_nm.clone(),
        reference_gains: (scenario.law.kv_per_s[0], scenario.law.kp_per_s2[0]),
        runs,
        t_s,
        exact_tip_errors_mm: exact,
    })
}

impl ArmComparison {
    /// The label of a run's law: the fixed gains beside RMAC and pointwise optimal.
    fn label(&self, law: &str) -> String {
        if law == ArmLawKind::PdOptimal.name() {
            law.to_string()
        } else {
            let (kv, kp) = self.reference_gains;
            format!("{law} kv={kv} kp={kp}")
        }
    }

    /// The sweep as the model-error figure draws it: per law, (mass scale,
    /// max tip error mm, mean tip error mm).
    pub fn sweep_lines(&self) -> Vec<SweepLine> {
        let mut lines: Vec<SweepLine> = Vec::new();
        for r in &self.runs {
            let label = self.label(&r.law);
            let point = (r.mass_scale, r.max_tip_error_mm, r.mean_tip_error_mm);
            match lines.iter_mut().find(|l| l.label == label) {
                Some(l) => l.points.push(point),
                None => lines.push(SweepLine {
                    label,
                    points: vec![point],
                }),
            }
        }
        lines
    }

    /// The results table as CSV, one line per run.
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "law,mass_scale,max_tip_error_mm,mean_tip_error_mm,max_tip_error_second_half_mm,max_torque_ratio,saturated_fraction,qp_iterations_mean,qp_iterations_max,fallbacks,torques_checked,torques_outside_bound,tracking_lost_at_s,non_finite_step\n",
        );
        for r in &self.runs {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.law,
                r.mass_scale,
                r.max_tip_error_mm,
                r.mean_tip_error_mm,
                r.max_tip_error_second_half_mm,
                r.max_torque_ratio,
                r.saturated_fraction,
                r.qp_iterations_mean,
                r.qp_iterations_max,
                r.fallbacks,
                r.torques_checked,
                r.torques_outside_bound,
                r.tracking_lost_at_s
                    .map_or(String::new(), |t| t.to_string()),
                r.non_finite.map_or(String::new(), |n| n.step.to_string())
            );
        }
        s
    }

    /// The runs that went non-finite, one phrase each: `LAW xSCALE (non-finite
    /// from step K)`.
    pub fn non_finite_runs(&self) -> Vec<String> {
        self.runs
            .iter()
            .filter_map(|r| {
                let n = r.non_finite?;
                Some(format!("{} x{} ({})", r.law, r.mass_scale, n.figure()))
            })
            .collect()
    }

    /// The results table as Markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "# {}: the three laws and a model-error sweep\n\n{} joints, task {}, torque bound {:?} N·m; \
             RMAC and pointwise optimal with kv = {} 1/s, kp = {} 1/s² on every task axis. \
             The controller's model has every link mass and inertia scaled by the factor; \
             the plant is the URDF arm. Tip error: 3-D distance of the tip from the path's point (mm). \
             Every torque of every run was checked against the bound.\n",
            self.robot,
            self.joints,
            self.task,
            self.torque_bound_nm,
            self.reference_gains.0,
            self.reference_gains.1
        );
        s.push_str("| law | mass factor | max tip error (mm) | mean (mm) | 2nd-half max (mm) | peak \\|τ\\|/τmax | saturated steps | QP sweeps mean / max | fallbacks | torques checked / outside | tracking lost at (s) |\n");
        s.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
        for r in &self.runs {
            let _ = writeln!(
                s,
                "| {} | {} | {:.3} | {:.4} | {:.4} | {:.3} | {:.1}% | {:.2} / {} | {} | {} / {} | {} |",
                r.law,
                r.mass_scale,
                r.max_tip_error_mm,
                r.mean_tip_error_mm,
                r.max_tip_error_second_half_mm,
                r.max_torque_ratio,
                r.saturated_fraction * 100.0,
                r.qp_iterations_mean,
                r.qp_iterations_max,
                r.fallbacks,
                r.torques_checked,
                r.torques_outside_bound,
                r.tracking_lost_at_s.map_or("—".to_string(), |t| format!("{t:.3}"))
            );
        }
        s
    }
}
