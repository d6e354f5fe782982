//! `pointwise record`: the recorder as its own process.

use super::{CliResult, RecordArgs};
use pointwise::record::{self, RecordOptions};

/// Records the robot's traffic into an MCAP file until a signal or `--duration`.
pub fn run(args: &RecordArgs) -> CliResult {
    let config = match &args.config {
        Some(p) => pointwise::config::Config::load(p)?,
        None => pointwise::config::Config::default(),
    };
    let mut options = RecordOptions::new(args.out.clone());
    options.duration = args.duration;
    options.flush_interval = std::time::Duration::from_millis(args.flush_ms);
    options.buffer = args.buffer;
    options.ready_file = args.ready_file.clone();
    options.stop_with_parent = args.stop_with_parent;
    options.from_start = args.from_start;
    pointwise::daemon::install_signal_handlers();
    let stats = record::run(&config, &options)?;
    eprintln!("record: {} to {}", stats.line(), args.out.display());
    Ok(())
}
