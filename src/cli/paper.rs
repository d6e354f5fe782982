//! `pointwise paper`: the paper's experiment, written as Markdown and JSON.

use super::progress::Progress;
use super::{CliResult, PaperArgs};
use pointwise::config::Config;
use pointwise::output;
use std::io::Write;

/// Runs the experiment and the scenario's two offline bounds (reference
/// rows) and writes DIR/paper.md and DIR/paper.json.
pub fn run(args: &PaperArgs) -> CliResult {
    let base = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let total = pointwise::experiment::plan(&base).len() as u64;
    let progress = Progress::new("paper experiment", total);
    let report = pointwise::experiment::run(&base, |done, _| {
        progress.update(done as u64, "runs");
    });
    progress.finish();
    let mut report = report?;
    let began = std::time::Instant::now();
    report.bounds = pointwise::experiment::bounds(&base)?;
    errln!(
        "offline bounds (min of the max, min of the mean): {:.1} s",
        began.elapsed().as_secs_f64()
    );
    let dir = &args.out;
    // Both files are written in full before either is put in place; the
    // error names the file and says when the disk is full.
    output::create_dir(dir)?;
    let md = output::stage(&dir.join("paper.md"), |f| {
        f.write_all(report.to_markdown().as_bytes())
    })?;
    let json = serde_json::to_string_pretty(&report)? + "\n";
    let json = output::stage(&dir.join("paper.json"), |f| f.write_all(json.as_bytes()))?;
    output::commit_all([md, json])?;
    let non_finite: Vec<String> = report
        .runs
        .iter()
        .filter_map(|r| {
            let n = r.summary.non_finite?;
            Some(format!(
                "{} x{} ({})",
                r.spec.label,
                r.spec.model_scale,
                n.figure()
            ))
        })
        .collect();
    outln!(
        "paper experiment: {} runs written to {}/paper.md and paper.json{}",
        report.runs.len(),
        dir.display(),
        super::non_finite_note(&non_finite)
    )?;
    super::non_finite_runs_verdict(&non_finite, report.runs.len())
}
