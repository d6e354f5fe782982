//! `pointwise check --config FILE`: validates a scenario without running
//! anything and prints it resolved (every default filled in) as TOML that
//! `--config` reads back, headed by comment lines with what the daemons
//! derive from it.

use super::CliResult;
use clap::Args;
use pointwise::config::{Config, ConfigError, Scenario};
use pointwise::ipc::ServiceNames;
use std::path::PathBuf;

/// `pointwise check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The scenario TOML to check.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
}

/// Checks the file; on success prints the resolved scenario on stdout.
pub fn run(args: &CheckArgs) -> CliResult {
    if pointwise::config::arm::is_arm_file(&args.config) {
        let arm = pointwise::config::ArmScenario::load(&args.config)?;
        outln!(
            "arm scenario {}: {} joints from {}, task {:?}, law {}, {} control steps of {} s",
            arm.config.robot.name,
            arm.joint_count(),
            arm.urdf_path.display(),
            arm.config.task.kind,
            arm.config.law.kind.name(),
            arm.steps,
            arm.control_period_s
        )?;
        return Ok(());
    }
    let config = Config::load(&args.config)?;
    let scenario = Scenario::new(config).map_err(ConfigError::Invalid)?;
    out!("{}", resolved_toml(&scenario)?)?;
    Ok(())
}

/// The scenario as TOML that `--config` reads back, under comment lines
/// naming what the daemons derive (steps, period, services).
pub fn resolved_toml(scenario: &Scenario) -> Result<String, toml::ser::Error> {
    let cfg = &scenario.config;
    let names = ServiceNames::new(&cfg.ipc.prefix, &cfg.robot.name);
    let body = toml::to_string(cfg)?;
    Ok(format!(
        "# valid: robot {:?}, {} control steps of {} s ({} plant substeps), law {}, clock {}\n\
         # services: {}, {}, {}\n{body}",
        cfg.robot.name,
        scenario.steps,
        scenario.control_period_s,
        scenario.substeps,
        cfg.law.kind.name(),
        cfg.ipc.clock,
        names.joint_state,
        names.torque_cmd,
        names.telemetry,
    ))
}
