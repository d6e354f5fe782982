//! `pointwise paper`: the paper's experiment, written as Markdown and JSON.

use super::progress::Progress;
use super::{CliResult, PaperArgs};
use pointwise::config::Config;

/// Runs the experiment and writes DIR/paper.md and DIR/paper.json.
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
    let report = report?;
    let dir = &args.out;
    let write = || -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("paper.md"), report.to_markdown())?;
        let json = serde_json::to_string_pretty(&report).map_err(std::io::Error::other)?;
        std::fs::write(dir.join("paper.json"), json + "\n")
    };
    write().map_err(|e| format!("cannot write {}: {e}", dir.display()))?;
    println!(
        "paper experiment: {} runs written to {}/paper.md and paper.json",
        report.runs.len(),
        dir.display()
    );
    Ok(())
}
