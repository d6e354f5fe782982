//! `pointwise paper`: the paper's experiment, written as Markdown and JSON.

use super::{CliResult, PaperArgs};
use pointwise::config::Config;
use std::io::IsTerminal;

/// Runs the experiment and writes DIR/paper.md and DIR/paper.json.
pub fn run(args: &PaperArgs) -> CliResult {
    let base = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let tty = std::io::stderr().is_terminal();
    let report = pointwise::experiment::run(&base, |done, total| {
        if tty {
            eprint!("\rpaper experiment: run {done}/{total}");
            if done == total {
                eprintln!();
            }
        }
    })?;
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
