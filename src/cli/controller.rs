//! `pointwise controller`: the controller daemon on its own.

use super::{CliResult, ControllerArgs};
use pointwise::daemon::controller::{self, ControllerOptions};

/// Runs the controller daemon until the path's end or a signal.
pub fn run(args: &ControllerArgs) -> CliResult {
    let options = ControllerOptions {
        node_name: args.node_name.clone(),
        hold: args.hold,
        inactive: args.inactive,
    };
    if let Some(arm) = args.scenario.arm_scenario() {
        let mut arm = arm?;
        if let Some(c) = args.clock {
            arm.config.ipc.clock = c;
        }
        pointwise::daemon::install_signal_handlers();
        let report = controller::run_arm(&arm, &options)?;
        if let Some(path) = &args.report {
            pointwise::daemon::report::write_report(path, &report)?;
        }
        return Ok(());
    }
    let mut config = args.scenario.config()?;
    if let Some(c) = args.clock {
        config.ipc.clock = c;
    }
    let scenario = pointwise::config::Scenario::new(config)
        .map_err(pointwise::config::ConfigError::Invalid)?;
    pointwise::daemon::install_signal_handlers();
    let report = controller::run(&scenario, &options)?;
    if let Some(path) = &args.report {
        pointwise::daemon::report::write_report(path, &report)?;
    }
    Ok(())
}
