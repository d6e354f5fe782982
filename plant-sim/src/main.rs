//! `plant-sim`: the simulated arm (the SCARA, or any URDF arm of an arm
//! scenario) as a process of its own.

use clap::Parser;
use pointwise_driver::config::AnyScenario;
use std::path::PathBuf;
use std::process::ExitCode;

/// Simulated plant (the SCARA or any URDF arm): integrates the arm and speaks the driver messages over iceoryx2.
#[derive(Debug, Parser)]
#[command(name = "plant-sim", version, about)]
struct Args {
    /// Scenario TOML (default: the built-in paper scenario).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Write the plant's statistics as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// iceoryx2 node name.
    #[arg(long, value_parser = parse_node_name)]
    node_name: Option<String>,
    /// Stay up at the end of the path (until SIGINT/SIGTERM), e.g. beside a
    /// `pointwise controller --hold` that an operator drives.
    #[arg(long)]
    hold: bool,
}

fn parse_node_name(s: &str) -> Result<String, String> {
    pointwise_driver::ipc::services::check_node_name(s).map(|()| s.to_string())
}

fn main() -> ExitCode {
    pointwise_driver::logging::init();
    let args = match Args::try_parse() {
        Ok(args) => args,
        Err(e) if !e.use_stderr() => {
            // --help, --version
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            // A usage error: clap's first line only, exit 2.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("bad command line");
            eprintln!("plant-sim: {first}");
            return ExitCode::from(2);
        }
    };
    let run = || -> Result<(), Box<dyn std::error::Error>> {
        let scenario = AnyScenario::load(args.config.as_deref(), None)?;
        pointwise_driver::signals::install_signal_handlers();
        let options = plant_sim::PlantRunOptions {
            node_name: args.node_name.clone(),
            hold: args.hold,
        };
        let report = match &scenario {
            AnyScenario::Arm(arm) => plant_sim::run_arm(arm, &options)?,
            AnyScenario::Scara(scara) => plant_sim::run(scara, &options)?,
        };
        if let Some(path) = &args.report {
            pointwise_driver::report::write_report(path, &report)?;
        }
        Ok(())
    };
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant-sim: error: {e}");
            ExitCode::FAILURE
        }
    }
}
