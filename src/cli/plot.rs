//! `pointwise plot`: the paper's figures for a run or the paper experiment.

use super::{CliResult, PlotArgs};

/// Writes the figures and names them, one line each.
pub fn run(args: &PlotArgs) -> CliResult {
    let report = pointwise::plot::plot_dir(&args.run, &args.out, args.latency.as_deref())?;
    for note in &report.notes {
        errln!("note: {note}");
    }
    outln!(
        "plot: {} files written to {}",
        report.written.len(),
        args.out.display()
    )?;
    for path in &report.written {
        outln!("  {}", path.display())?;
    }
    Ok(())
}
