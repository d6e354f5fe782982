//! `pointwise record` and `pointwise replay`: run the `pointwise-recorder`
//! binary beside this one (crate `pointwise-recorder`, which holds the
//! Foxglove SDK and its tokio runtime, so this binary, which is also the
//! controller daemon, holds neither).

use super::launch::{sibling_binary, RECORDER_BINARY};
use super::{CliResult, RecorderArgs};
use std::os::unix::process::CommandExt;
use std::process::Command;

/// Replaces this process by `pointwise-recorder SUBCOMMAND ARGS...`: signals,
/// the parent process and the exit status are the recorder's own.
pub fn run(subcommand: &str, args: &RecorderArgs) -> CliResult {
    let recorder = sibling_binary(RECORDER_BINARY)?;
    let error = Command::new(&recorder)
        .arg(subcommand)
        .args(&args.args)
        .exec();
    Err(format!("cannot run {}: {error}", recorder.display()).into())
}
