//! The `pointwise` command-line tool.

#[macro_use]
mod cli;

use clap::Parser;
use cli::{Cli, Command};
use std::process::ExitCode;

fn main() -> ExitCode {
    pointwise::logging::init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return cli::usage_error(&e),
    };
    let result = match &cli.command {
        Command::Sim(a) => cli::sim::run(a),
        Command::Paper(a) => cli::paper::run(a),
        Command::Compare(a) => cli::compare::run(a),
        Command::Bound(a) => cli::bound::run(a),
        Command::Controller(a) => cli::controller::run(a),
        Command::Launch(a) => cli::launch::run(a),
        Command::Bench(cli::BenchCommand::Latency(a)) => cli::bench::latency(a),
        Command::BenchEcho(a) => cli::bench::echo(a),
        Command::Record(a) => cli::record::run("record", a),
        Command::Replay(a) => cli::record::run("replay", a),
        Command::Info(a) => cli::info::run(a),
        Command::Plot(a) => cli::plot::run(a),
        Command::Model(a) => cli::model::run(a),
        Command::Scenario(a) => cli::scenario::run(a),
        Command::Dynamics(a) => cli::dynamics::run(a),
        Command::Check(a) => cli::check::run(a),
        Command::Status(a) => cli::operate::status(a),
        Command::Activate(a) => cli::operate::lifecycle(a, pointwise::ipc::request::ACTIVATE),
        Command::Deactivate(a) => cli::operate::lifecycle(a, pointwise::ipc::request::DEACTIVATE),
        Command::Stop(a) => cli::operate::lifecycle(a, pointwise::ipc::request::STOP),
        Command::Param(a) => cli::operate::param(a),
        Command::Switch(a) => cli::operate::switch(a),
        Command::Topic(t) => cli::topic::run(t),
        Command::Completions(a) => cli::completions(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            cli::out::exit_quietly_on_broken_pipe(e.as_ref());
            let exit = e.downcast_ref::<cli::ExitWith>();
            if !exit.is_some_and(|x| x.message.is_empty()) {
                let line = format!("error: {e}").replace('\n', " ");
                errln!("{}", cli::cap_line(&line));
            }
            match exit {
                Some(exit) => ExitCode::from(exit.code),
                None => ExitCode::FAILURE,
            }
        }
    }
}
