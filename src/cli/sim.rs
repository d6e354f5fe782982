//! `pointwise sim`: one offline run.

use super::{check_tracking, summary_line, CliResult, SimArgs};

/// Runs the scenario in-process and reports it.
pub fn run(args: &SimArgs) -> CliResult {
    let scenario = args.scenario.scenario()?;
    let record = pointwise::sim::run_offline(&scenario);
    if let Some(dir) = &args.out {
        // The error names the file and says when the disk is full.
        record.write_to(dir)?;
    }
    println!("{}", summary_line(&record.summary));
    check_tracking(&record.summary, &scenario)
}
