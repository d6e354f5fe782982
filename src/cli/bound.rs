//! `pointwise bound`: the offline bound of a scenario, replayed and written
//! like a `sim` run (trace.csv, summary.json) plus the optimiser's report
//! (bound.json).

use super::sim::arm_summary_line;
use super::{summary_line, BoundArgs, CliResult};
use pointwise::bound::{run_arm_bound, run_bound, BoundStart};
use pointwise::config::AnyScenario;
use pointwise::output;
use pointwise_core::offline::{
    IterationReport, OfflineSettings, SampleCost, StageReport, StageStatus,
};
use std::io::Write;
use std::time::Instant;

/// What the printout and bound.json say of a solved bound, of either arm.
struct Outcome<'a> {
    start: BoundStart,
    start_max_mm: f64,
    start_mean_mm: f64,
    max_mm: f64,
    mean_mm: f64,
    stages: &'a [StageReport],
    projected_gradient_max: f64,
    gradient_max: f64,
    /// Largest |q̇_i| / v_i (URDF arms, whose rate limits the bound keeps).
    rate_ratio_max: Option<f64>,
    summary_line: String,
}

/// Solves, prints one line per continuation stage and the replay's summary,
/// and writes DIR/trace.csv, DIR/summary.json and DIR/bound.json.
pub fn run(args: &BoundArgs) -> CliResult {
    let settings = OfflineSettings {
        max_iterations_per_stage: args.max_iterations,
        ..OfflineSettings::default()
    };
    let began = Instant::now();
    let mut last_stage = usize::MAX;
    let mut progress = |stage: usize, report: &IterationReport| {
        if stage != last_stage {
            last_stage = stage;
            errln!("stage {stage}:");
        }
        errln!(
            "  iteration {:3}: cost {:.9e}, step {}, regularisation {:.1e}",
            report.iteration,
            report.cost,
            report.step,
            report.regularisation
        );
    };
    match AnyScenario::load(args.config.as_deref(), None)? {
        AnyScenario::Scara(scenario) => {
            let start = args.start.clone().unwrap_or(BoundStart::Mpc);
            let bound = run_bound(&scenario, args.objective, &start, &settings, progress)?;
            let seconds = began.elapsed().as_secs_f64();
            let outcome = Outcome {
                start,
                start_max_mm: bound.start.summary.max_path_error_mm,
                start_mean_mm: bound.start.summary.mean_path_error_mm,
                max_mm: bound.record.summary.max_path_error_mm,
                mean_mm: bound.record.summary.mean_path_error_mm,
                stages: &bound.solution.stages,
                projected_gradient_max: bound.solution.projected_gradient_max,
                gradient_max: bound.solution.gradient_max,
                rate_ratio_max: None,
                summary_line: summary_line(&bound.record.summary),
            };
            report(&outcome, seconds)?;
            bound.record.write_to(&args.out)?;
            write_report(args, &outcome, seconds)
        }
        AnyScenario::Arm(scenario) => {
            let start = args.start.clone().unwrap_or(BoundStart::ScenarioLaw);
            let bound = run_arm_bound(&scenario, args.objective, &start, &settings, &mut progress)?;
            let seconds = began.elapsed().as_secs_f64();
            let outcome = Outcome {
                start,
                start_max_mm: bound.start.summary.max_tip_error_mm,
                start_mean_mm: bound.start.summary.mean_tip_error_mm,
                max_mm: bound.record.summary.max_tip_error_mm,
                mean_mm: bound.record.summary.mean_tip_error_mm,
                stages: &bound.stages,
                projected_gradient_max: bound.projected_gradient_max,
                gradient_max: bound.gradient_max,
                rate_ratio_max: Some(bound.rate_ratio_max),
                summary_line: arm_summary_line(&bound.record.summary),
            };
            report(&outcome, seconds)?;
            bound.record.write_to(&args.out)?;
            write_report(args, &outcome, seconds)
        }
    }
}

/// The printout: the start, one line per stage, the optimality test, the
/// replay's summary.
fn report(o: &Outcome, seconds: f64) -> CliResult {
    outln!(
        "start ({}): path error max {:.4} mm mean {:.4} mm",
        o.start.name(),
        o.start_max_mm,
        o.start_mean_mm
    )?;
    for (i, stage) in o.stages.iter().enumerate() {
        outln!(
            "stage {i} {}: {} iterations, {}, {:.5} -> {:.5} mm",
            cost_name(&stage.cost),
            stage.iterations,
            status_name(stage.status),
            stage.start_figure_mm,
            stage.end_figure_mm
        )?;
    }
    outln!(
        "projected gradient max {:.2e} (gradient max {:.2e}, the bounds' multipliers included); {} iterations in {:.1} s",
        o.projected_gradient_max,
        o.gradient_max,
        iterations(o.stages),
        seconds
    )?;
    if let Some(ratio) = o.rate_ratio_max {
        outln!("largest joint rate {:.3} of its limit", ratio)?;
    }
    outln!("{}", o.summary_line)?;
    Ok(())
}

fn iterations(stages: &[StageReport]) -> u32 {
    stages.iter().map(|s| s.iterations).sum()
}

fn cost_name(cost: &SampleCost) -> String {
    match cost {
        SampleCost::SmoothedError { smoothing_mm } => {
            format!("mean of sqrt(e² + ({smoothing_mm} mm)²)")
        }
        SampleCost::PowerError { power, scale_mm } => {
            format!("{}-norm mean of e (scale {scale_mm:.4} mm)", 2 * power)
        }
    }
}

fn status_name(status: StageStatus) -> &'static str {
    match status {
        StageStatus::Converged => "converged",
        StageStatus::IterationCap => "iteration cap",
        StageStatus::NoProgress => "no further progress",
    }
}

/// DIR/bound.json, beside the run's files already written.
fn write_report(args: &BoundArgs, o: &Outcome, seconds: f64) -> CliResult {
    let stages: Vec<_> = o
        .stages
        .iter()
        .map(|s| {
            serde_json::json!({
                "cost": cost_name(&s.cost),
                "iterations": s.iterations,
                "status": status_name(s.status),
                "start_figure_mm": s.start_figure_mm,
                "end_figure_mm": s.end_figure_mm,
            })
        })
        .collect();
    let mut report = serde_json::json!({
        "objective": args.objective.name(),
        "start": o.start.name(),
        "start_max_path_error_mm": o.start_max_mm,
        "start_mean_path_error_mm": o.start_mean_mm,
        "max_path_error_mm": o.max_mm,
        "mean_path_error_mm": o.mean_mm,
        "stages": stages,
        "iterations": iterations(o.stages),
        "projected_gradient_max": o.projected_gradient_max,
        "gradient_max": o.gradient_max,
        "seconds": seconds,
    });
    if let Some(ratio) = o.rate_ratio_max {
        report["joint_rate_ratio_max"] = ratio.into();
    }
    let text = serde_json::to_string_pretty(&report)? + "\n";
    let staged = output::stage(&args.out.join("bound.json"), |f| {
        f.write_all(text.as_bytes())
    })?;
    output::commit_all([staged])?;
    Ok(())
}
