//! `pointwise controller`: the controller daemon on its own, with the run
//! commands' overrides (`--law`, `--kv`, ...). `launch` starts the lean
//! `pointwise-controller` binary instead, on a scenario file it has written.

use super::{CliResult, ControllerArgs};
use pointwise::config::{AnyScenario, ConfigError, Scenario};
use pointwise::daemon::controller::{self, ControllerOptions};

pub fn run(args: &ControllerArgs) -> CliResult {
    let options = ControllerOptions {
        node_name: args.node_name.clone(),
        hold: args.hold,
        inactive: args.inactive,
    };
    let scenario = match args.scenario.arm_scenario() {
        Some(arm) => {
            let mut arm = arm?;
            if let Some(c) = args.clock {
                arm.config.ipc.clock = c;
            }
            AnyScenario::Arm(Box::new(arm))
        }
        None => {
            let mut config = args.scenario.config()?;
            if let Some(c) = args.clock {
                config.ipc.clock = c;
            }
            AnyScenario::Scara(Box::new(
                Scenario::new(config).map_err(ConfigError::Invalid)?,
            ))
        }
    };
    controller::serve(&scenario, &options, args.report.as_deref())
}
