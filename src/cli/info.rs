//! `pointwise info FILE.mcap`: what a recording holds.

use super::CliResult;
use clap::Args;
use pointwise::recording::{self, RECORDER_METADATA, RUN_METADATA};
use std::path::PathBuf;

/// `pointwise info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The MCAP recording.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Leave out the run's configuration (TOML).
    #[arg(long)]
    pub no_config: bool,
}

/// Prints the channels with their schemas and counts, the time span, the
/// recorder's statistics (drops) and the run's configuration.
pub fn run(args: &InfoArgs) -> CliResult {
    let info = recording::info(&args.file)?;
    outln!("file:      {} ({} bytes)", args.file.display(), info.bytes)?;
    outln!(
        "complete:  {}",
        if info.has_summary {
            "yes (summary section)"
        } else {
            "no summary section: the recorder did not finish (read to its last flush)"
        }
    )?;
    match info.log_time_ns {
        Some((first, last)) => outln!(
            "time:      {} to {} ({:.3} s of log time)",
            recording::utc(first),
            recording::utc(last),
            info.duration_s()
        ),
        None => outln!("time:      no messages"),
    }?;
    outln!("messages:  {}", info.messages())?;
    outln!("channels:")?;
    let width = info
        .channels
        .values()
        .map(|c| c.topic.len())
        .max()
        .unwrap_or(0);
    for c in info.channels.values() {
        outln!(
            "  {:width$}  {:>8}  {} ({} / {})",
            c.topic,
            c.messages,
            c.schema,
            c.schema_encoding,
            c.message_encoding
        )?;
    }
    let run = info.metadata.get(RUN_METADATA);
    let recorder = info.metadata.get(RECORDER_METADATA);
    if let Some(run) = run {
        let get = |k: &str| run.get(k).map_or("?", String::as_str);
        outln!(
            "run:       robot {}, ipc prefix {}, clock {}, log time {}",
            get("robot"),
            get("ipc_prefix"),
            get("clock"),
            get("log_time")
        )?;
    }
    match recorder {
        Some(r) => {
            let get = |k: &str| r.get(k).map_or("?", String::as_str);
            outln!(
                "recorder:  dropped {} (joint_state {}, torque_cmd {}, telemetry {}), received joint_state {}, torque_cmd {}, telemetry {}; stopped by {}",
                get("dropped"),
                get("joint_state.dropped"),
                get("torque_cmd.dropped"),
                get("telemetry.dropped"),
                get("joint_state.received"),
                get("torque_cmd.received"),
                get("telemetry.received"),
                get("stop_reason"),
            )?;
        }
        None => outln!("recorder:  no statistics (the recorder did not finish)")?,
    }
    if !args.no_config {
        if let Some(toml) = run.and_then(|r| r.get("config_toml")) {
            outln!("config:")?;
            for line in toml.lines() {
                outln!("  {line}")?;
            }
        }
    }
    Ok(())
}
