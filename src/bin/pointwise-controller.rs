//! `pointwise-controller`: the controller daemon as a binary of its own,
//! linking only what the control cycle and its report need (no plotting,
//! recording or command-line tools), so that the pages it locks into memory
//! are its own. `pointwise launch` runs it on the scenario file it wrote;
//! `pointwise controller` is the same daemon with the run commands'
//! overrides.

use clap::Parser;
use pointwise::config::{AnyScenario, ClockMode};
use pointwise::daemon::controller::{serve, ControllerOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// The pointwise controller daemon: a fixed-rate loop over iceoryx2 shared memory.
#[derive(Debug, Parser)]
#[command(name = "pointwise-controller", version, about)]
struct Args {
    /// Scenario TOML, SCARA or arm format (default: the built-in paper scenario).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Clock mode, realtime or lockstep (overrides ipc.clock).
    #[arg(long, value_parser = parse_clock)]
    clock: Option<ClockMode>,
    /// Write the loop statistics as JSON here when the daemon stops.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Keep running after the path's end (until a signal).
    #[arg(long)]
    hold: bool,
    /// Start inactive: hold the arm with the safe action until `pointwise activate ROBOT`.
    #[arg(long)]
    inactive: bool,
    /// iceoryx2 node name.
    #[arg(long, value_parser = parse_node_name)]
    node_name: Option<String>,
}

fn parse_clock(s: &str) -> Result<ClockMode, String> {
    [ClockMode::Realtime, ClockMode::Lockstep]
        .into_iter()
        .find(|c| c.name() == s)
        .ok_or_else(|| format!("unknown clock {s:?}; expected realtime or lockstep"))
}

fn parse_node_name(s: &str) -> Result<String, String> {
    pointwise::ipc::services::check_node_name(s).map(|()| s.to_string())
}

fn main() -> ExitCode {
    pointwise::logging::init();
    let args = match Args::try_parse() {
        Ok(args) => args,
        Err(e) if !e.use_stderr() => {
            // --help, --version
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            let text = e.to_string();
            eprintln!(
                "pointwise-controller: {}",
                text.lines().next().unwrap_or("bad command line")
            );
            return ExitCode::from(2);
        }
    };
    let options = ControllerOptions {
        node_name: args.node_name,
        hold: args.hold,
        inactive: args.inactive,
    };
    let run = AnyScenario::load(args.config.as_deref(), args.clock)
        .map_err(|e| e.into())
        .and_then(|scenario| serve(&scenario, &options, args.report.as_deref()));
    match run {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pointwise-controller: error: {e}");
            ExitCode::FAILURE
        }
    }
}
