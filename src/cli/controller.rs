//! `pointwise controller`: the controller daemon on its own.

use super::{CliResult, ControllerArgs};
use pointwise::daemon::controller::{self, ControllerOptions};

/// Runs the controller daemon until the path's end or a signal.
pub fn run(args: &ControllerArgs) -> CliResult {
    let mut config = args.scenario.config()?;
    if let Some(c) = args.clock {
        config.ipc.clock = c;
    }
    let scenario = pointwise::config::Scenario::new(config)
        .map_err(pointwise::config::ConfigError::Invalid)?;
    pointwise::daemon::install_signal_handlers();
    let report = controller::run(
        &scenario,
        &ControllerOptions {
            node_name: args.node_name.clone(),
            hold: args.hold,
            inactive: args.inactive,
        },
    )?;
    if let Some(path) = &args.report {
        pointwise::daemon::report::write_report(path, &report)?;
    }
    Ok(())
}
