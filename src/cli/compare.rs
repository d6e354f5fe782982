//! `pointwise compare`: the three laws on an arm scenario and a model-error
//! sweep, as Markdown, CSV, JSON and figures.

use super::progress::Progress;
use super::{CliResult, CompareArgs};
use pointwise::config::{ArmScenario, ConfigError};
use pointwise::experiment::arm::compare;
use pointwise::output;
use std::io::Write;

/// Runs the comparison and writes DIR/compare.{md,csv,json} and the figures.
pub fn run(args: &CompareArgs) -> CliResult {
    if !pointwise::config::arm::is_arm_file(&args.config) {
        // Reads the file for the error line (missing, unreadable), or says
        // what it is.
        std::fs::read_to_string(&args.config).map_err(|source| ConfigError::Read {
            path: args.config.clone(),
            source,
        })?;
        return Err(format!(
            "{}: not an arm scenario (no [robot] urdf = ...); `pointwise paper --config` compares the laws on a SCARA scenario",
            args.config.display()
        )
        .into());
    }
    let scenario = ArmScenario::load(&args.config)?;
    let total = (pointwise_core::control::ArmLawKind::PAPER.len()
        * pointwise::experiment::arm::ARM_MASS_SCALES.len()) as u64;
    let progress = Progress::new("arm comparison", total);
    let report = compare(&scenario, |done, _| progress.update(done as u64, "runs"));
    progress.finish();
    let report = report.map_err(ConfigError::Invalid)?;
    let outside: u64 = report.runs.iter().map(|r| r.torques_outside_bound).sum();
    let dir = &args.out;
    output::create_dir(dir)?;
    let md = output::stage(&dir.join("compare.md"), |f| {
        f.write_all(report.to_markdown().as_bytes())
    })?;
    let csv = output::stage(&dir.join("compare.csv"), |f| {
        f.write_all(report.to_csv().as_bytes())
    })?;
    let json = serde_json::to_string_pretty(&report)? + "\n";
    let json = output::stage(&dir.join("compare.json"), |f| f.write_all(json.as_bytes()))?;
    output::commit_all([md, csv, json])?;
    let title = format!(
        "Tip error of each law, {} ({} joints), exact model",
        report.robot, report.joints
    );
    pointwise::plot::plot_arm_comparison(
        dir,
        &title,
        &report.t_s,
        &report.exact_tip_errors_mm,
        &report.sweep_lines(),
    )?;
    let non_finite = report.non_finite_runs();
    outln!(
        "arm comparison: {} runs written to {}/compare.md, compare.csv, compare.json, tip_errors.{{png,svg}}, model_error.{{png,svg}}; {} torques checked, {} outside the bound{}",
        report.runs.len(),
        dir.display(),
        report.runs.iter().map(|r| r.torques_checked).sum::<u64>(),
        outside,
        super::non_finite_note(&non_finite)
    )?;
    if outside > 0 {
        return Err(format!("{outside} torques outside the bound").into());
    }
    super::non_finite_runs_verdict(&non_finite, report.runs.len())
}
