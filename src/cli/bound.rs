//! `pointwise bound`: the offline bound of a scenario, replayed and written
//! like a `sim` run (trace.csv, summary.json) plus the optimiser's report
//! (bound.json).

use super::{summary_line, BoundArgs, CliResult};
use pointwise::bound::{run_bound, BoundRun};
use pointwise::config::{Config, Scenario};
use pointwise::output;
use pointwise_core::offline::{OfflineSettings, SampleCost, StageStatus};
use std::io::Write;
use std::time::Instant;

/// Solves, prints one line per continuation stage and the replay's summary,
/// and writes DIR/trace.csv, DIR/summary.json and DIR/bound.json.
pub fn run(args: &BoundArgs) -> CliResult {
    let config = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let scenario = Scenario::new(config)?;
    let settings = OfflineSettings {
        max_iterations_per_stage: args.max_iterations,
        ..OfflineSettings::default()
    };
    let began = Instant::now();
    let mut last_stage = usize::MAX;
    let bound = run_bound(
        &scenario,
        args.objective,
        args.start,
        &settings,
        |stage, report| {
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
        },
    )?;
    let seconds = began.elapsed().as_secs_f64();
    let s = &bound.start.summary;
    outln!(
        "start ({}): path error max {:.4} mm mean {:.4} mm",
        args.start.name(),
        s.max_path_error_mm,
        s.mean_path_error_mm
    )?;
    for (i, stage) in bound.solution.stages.iter().enumerate() {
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
        bound.solution.projected_gradient_max,
        bound.solution.gradient_max,
        iterations(&bound),
        seconds
    )?;
    outln!("{}", summary_line(&bound.record.summary))?;
    write(args, &bound, seconds)?;
    Ok(())
}

fn iterations(bound: &BoundRun) -> u32 {
    bound.solution.stages.iter().map(|s| s.iterations).sum()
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

fn write(args: &BoundArgs, bound: &BoundRun, seconds: f64) -> CliResult {
    let stages: Vec<_> = bound
        .solution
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
    let report = serde_json::json!({
        "objective": args.objective.name(),
        "start": args.start.name(),
        "start_max_path_error_mm": bound.start.summary.max_path_error_mm,
        "start_mean_path_error_mm": bound.start.summary.mean_path_error_mm,
        "max_path_error_mm": bound.record.summary.max_path_error_mm,
        "mean_path_error_mm": bound.record.summary.mean_path_error_mm,
        "stages": stages,
        "iterations": iterations(bound),
        "projected_gradient_max": bound.solution.projected_gradient_max,
        "gradient_max": bound.solution.gradient_max,
        "seconds": seconds,
    });
    // The run's files first (all or nothing), then the report beside them.
    bound.record.write_to(&args.out)?;
    let text = serde_json::to_string_pretty(&report)? + "\n";
    let staged = output::stage(&args.out.join("bound.json"), |f| {
        f.write_all(text.as_bytes())
    })?;
    output::commit_all([staged])?;
    Ok(())
}
