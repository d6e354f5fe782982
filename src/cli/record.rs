//! `pointwise record` and `pointwise replay`: run the `pointwise-recorder`
//! binary beside this one (crate `pointwise-recorder`, which holds the
//! Foxglove SDK and its tokio runtime, so this binary, which is also the
//! controller daemon, holds neither). `record --zenoh ENDPOINT` records a
//! robot of another host instead: it runs `pointwise-bridge record` (crate
//! `pointwise-bridge`, which alone links Zenoh).

use super::launch::{sibling_binary, RECORDER_BINARY};
use super::{CliResult, RecorderArgs};
use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::process::Command;

/// The bridge's binary (crate `pointwise-bridge`), beside this one.
pub const BRIDGE_BINARY: &str = "pointwise-bridge";

/// The endpoint of `--zenoh ENDPOINT` / `--zenoh=ENDPOINT` and the other
/// arguments; `None` without `--zenoh`.
pub fn split_zenoh(args: &[OsString]) -> Option<(OsString, Vec<OsString>)> {
    let mut endpoint = None;
    let mut rest = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.to_str() {
            Some("--zenoh") => endpoint = Some(it.next().cloned().unwrap_or_default()),
            Some(s) if s.starts_with("--zenoh=") => endpoint = Some(s["--zenoh=".len()..].into()),
            _ => rest.push(a.clone()),
        }
    }
    endpoint.map(|e| (e, rest))
}

/// Replaces this process by `pointwise-bridge ARGS...`.
pub fn exec_bridge(args: Vec<OsString>) -> CliResult {
    let bridge = sibling_binary(BRIDGE_BINARY)?;
    let error = Command::new(&bridge).args(args).exec();
    Err(format!("cannot run {}: {error}", bridge.display()).into())
}

/// Replaces this process by `pointwise-recorder SUBCOMMAND ARGS...` (or,
/// for `record --zenoh ENDPOINT ARGS...`, by `pointwise-bridge record
/// --connect ENDPOINT ARGS...`): signals, the parent process and the exit
/// status are the child's own.
pub fn run(subcommand: &str, args: &RecorderArgs) -> CliResult {
    if subcommand == "record" {
        if let Some((endpoint, rest)) = split_zenoh(&args.args) {
            let mut bridge_args: Vec<OsString> =
                vec!["record".into(), "--connect".into(), endpoint];
            bridge_args.extend(rest);
            return exec_bridge(bridge_args);
        }
    }
    let recorder = sibling_binary(RECORDER_BINARY)?;
    let error = Command::new(&recorder)
        .arg(subcommand)
        .args(&args.args)
        .exec();
    Err(format!("cannot run {}: {error}", recorder.display()).into())
}
