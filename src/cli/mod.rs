//! The `pointwise` command line: argument types and the commands they run.

#[macro_use]
pub mod out;

pub mod bench;
pub mod bound;
pub mod check;
pub mod compare;
pub mod controller;
pub mod dynamics;
pub mod info;
pub mod launch;
pub mod model;
pub mod operate;
pub mod paper;
pub mod plot;
pub mod progress;
pub mod record;
pub mod scenario;
pub mod sim;
pub mod topic;

use clap::{Args, Parser, Subcommand};
use pointwise::config::{ClockMode, Config, ConfigError, IdentificationMethod, Scenario};
use pointwise::law::LawKind;
use std::path::PathBuf;

/// pointwise: bounded-torque control of a SCARA arm (pointwise PD-optimal, RMAC, pointwise optimal).
#[derive(Debug, Parser)]
#[command(name = "pointwise", version, about)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Offline lockstep simulation of one scenario, in-process.
    Sim(SimArgs),
    /// The paper's experiment: every law, gain pair and model error.
    Paper(PaperArgs),
    /// An arm scenario's comparison: the three laws and a model-error sweep.
    Compare(CompareArgs),
    /// The offline bound: the torques that minimise the run's mean or max path error.
    Bound(BoundArgs),
    /// The controller daemon: fixed-rate loop over iceoryx2 shared memory.
    Controller(ControllerArgs),
    /// Start the plant and the controller as two processes and run the scenario.
    Launch(LaunchArgs),
    /// Record joint states, torque commands and telemetry into an MCAP file and/or serve them
    /// live to Foxglove (runs pointwise-recorder; `record --help` for its options).
    Record(RecorderArgs),
    /// Re-publish an MCAP recording to Foxglove over WebSocket (runs pointwise-recorder;
    /// `replay --help` for its options).
    Replay(RecorderArgs),
    /// Summarise an MCAP recording: channels, counts, duration, drops, the run's config.
    Info(info::InfoArgs),
    /// Draw the paper's figures (PNG and SVG) for a run or paper directory.
    Plot(PlotArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// (internal) The echo side of `bench latency`'s raw ping-pong.
    #[command(hide = true)]
    BenchEcho(BenchEchoArgs),
    /// Print the true arm's mass matrix and bias torque at given or random states (JSON).
    Model(ModelArgs),
    /// Print the scenario with every default filled in, or resolved (`--resolved`) for drivers.
    Scenario(scenario::ScenarioShowArgs),
    /// Print any URDF arm's dynamics and kinematics at random states (JSON).
    Dynamics(DynamicsArgs),
    /// Validate a scenario without running it; print it resolved (a SCARA file as TOML that --config
    /// reads back, an arm file as a one-line summary).
    Check(check::CheckArgs),
    /// Every robot on this machine: processes, lifecycle, clock, law, rate, faults, watchdog.
    Status(operate::StatusArgs),
    /// Hand a robot to its law (also leaves a stop).
    Activate(operate::RobotArgs),
    /// Hold a robot with the safe action until `activate`.
    Deactivate(operate::RobotArgs),
    /// The safe action now, latched until `activate`.
    Stop(operate::RobotArgs),
    /// Live parameters of a running controller.
    #[command(subcommand)]
    Param(operate::ParamCommand),
    /// Switch a running controller's law between two cycles.
    Switch(operate::SwitchArgs),
    /// A robot's topics on this machine: list them, print one (`echo`), measure its rate (`hz`).
    #[command(subcommand)]
    Topic(topic::TopicCommand),
    /// Print a shell completion script, e.g. `pointwise completions bash > /etc/bash_completion.d/pointwise`.
    Completions(CompletionsArgs),
}

/// `pointwise completions`.
#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

/// Writes the completion script of `shell` for the whole command line to stdout.
pub fn completions(args: &CompletionsArgs) -> CliResult {
    use clap::CommandFactory;
    let mut command = Cli::command();
    // Into memory first: clap_complete panics when its writer fails.
    let mut script = Vec::new();
    clap_complete::generate(args.shell, &mut command, "pointwise", &mut script);
    out::stdout_bytes(&script)?;
    Ok(())
}

/// `pointwise bench ...`.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Loop latency and jitter beside the raw iceoryx2 floor, in one run.
    Latency(LatencyArgs),
}

/// `pointwise bench latency`.
#[derive(Debug, Args)]
pub struct LatencyArgs {
    /// Seconds per measured phase (there are eleven), at most 600.
    #[arg(long, default_value_t = 10.0, value_parser = parse_bench_duration, allow_hyphen_values = true)]
    pub duration: f64,
    /// Loop rate (Hz), 1 to 20000, e.g. 1000 or 10000.
    #[arg(long, default_value_t = 1000.0, value_parser = parse_bench_rate, allow_hyphen_values = true)]
    pub rate: f64,
    /// Base scenario (default: the paper's).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Write DIR/latency.json and DIR/histogram_*.csv.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// `pointwise bench-echo` (internal).
#[derive(Debug, Args)]
pub struct BenchEchoArgs {
    /// Service prefix.
    #[arg(long)]
    pub prefix: String,
    /// How to wait for a state.
    #[arg(long, value_enum)]
    pub mode: WaitArg,
}

/// A scenario file plus the overrides every run command accepts.
#[derive(Debug, Args, Clone)]
pub struct ScenarioArgs {
    /// Scenario TOML (default: the built-in paper scenario, as in config/paper.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Control law (overrides law.kind).
    #[arg(long, value_parser = law_parser())]
    pub law: Option<LawKind>,
    /// Velocity gain on both axes, 1/s (overrides law.kv).
    #[arg(long, allow_hyphen_values = true)]
    pub kv: Option<f64>,
    /// Position gain on both axes, 1/s² (overrides law.kp).
    #[arg(long, allow_hyphen_values = true)]
    pub kp: Option<f64>,
    /// Factor on every mass of the controller's model (overrides controller_model.mass_scale).
    #[arg(long, allow_hyphen_values = true)]
    pub model_scale: Option<f64>,
    /// Online identification, off or rls: the SCARA model's masses, an arm's tip payload (overrides identification.method).
    #[arg(long, value_parser = parse_identification)]
    pub identification: Option<IdentificationMethod>,
}

fn parse_identification(s: &str) -> Result<IdentificationMethod, String> {
    [IdentificationMethod::Off, IdentificationMethod::Rls]
        .into_iter()
        .find(|m| m.name() == s)
        .ok_or_else(|| format!("unknown identification {s:?}; expected off or rls"))
}

/// A control law as the command line names it; clap lists these values in
/// `--help`, in its errors and in shell completions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LawArg {
    /// Resolved motion acceleration control, torques clipped to their bounds.
    Rmac,
    /// Spong's pointwise optimal control: a box QP in the torques.
    PointwiseOptimal,
    /// The paper's pointwise PD-optimal control: a QP in the four gains.
    PdOptimal,
    /// Model-predictive control: a 100 ms torque plan re-planned every cycle (the SCARA by one box QP, an arm by one box-DDP iteration).
    Mpc,
}

impl From<LawArg> for LawKind {
    fn from(law: LawArg) -> Self {
        match law {
            LawArg::Rmac => Self::Rmac,
            LawArg::PointwiseOptimal => Self::PointwiseOptimal,
            LawArg::PdOptimal => Self::PdOptimal,
            LawArg::Mpc => Self::Mpc,
        }
    }
}

/// The parser of `--law`: the values of [`LawArg`], giving a [`LawKind`].
pub fn law_parser() -> impl clap::builder::TypedValueParser<Value = LawKind> {
    use clap::builder::TypedValueParser;
    clap::builder::EnumValueParser::<LawArg>::new().map(LawKind::from)
}

/// A clock mode as the command line names it (see [`ClockMode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockArg {
    /// Each process keeps its own rate on the wall clock.
    Realtime,
    /// The plant waits for the answer to each state: deterministic, as fast as the CPU allows.
    Lockstep,
}

impl From<ClockArg> for ClockMode {
    fn from(clock: ClockArg) -> Self {
        match clock {
            ClockArg::Realtime => Self::Realtime,
            ClockArg::Lockstep => Self::Lockstep,
        }
    }
}

/// The parser of `--clock`: the values of [`ClockArg`], giving a [`ClockMode`].
pub fn clock_parser() -> impl clap::builder::TypedValueParser<Value = ClockMode> {
    use clap::builder::TypedValueParser;
    clap::builder::EnumValueParser::<ClockArg>::new().map(ClockMode::from)
}

/// How the bench's echo side waits (see [`pointwise::config::WaitMode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WaitArg {
    /// Spin on the subscriber.
    BusyPoll,
    /// Sleep on an iceoryx2 event.
    Event,
}

impl From<WaitArg> for pointwise::config::WaitMode {
    fn from(mode: WaitArg) -> Self {
        match mode {
            WaitArg::BusyPoll => Self::BusyPoll,
            WaitArg::Event => Self::Event,
        }
    }
}

impl ScenarioArgs {
    /// The configuration: the file (or the defaults) with the overrides applied.
    pub fn config(&self) -> Result<Config, ConfigError> {
        let mut c = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        };
        if let Some(l) = self.law {
            c.law.kind = l;
        }
        if let Some(v) = self.kv {
            c.law.kv = [v; 2];
        }
        if let Some(v) = self.kp {
            c.law.kp = [v; 2];
        }
        if let Some(s) = self.model_scale {
            c.controller_model.mass_scale = s;
        }
        if let Some(m) = self.identification {
            c.identification.method = m;
        }
        Ok(c)
    }

    /// The validated scenario.
    pub fn scenario(&self) -> Result<Scenario, ConfigError> {
        Ok(Scenario::new(self.config()?)?)
    }

    /// The validated arm scenario with the overrides applied, when the file
    /// is an arm scenario (`[robot] urdf = ...`); `None` for the SCARA format.
    /// `--law mpc` runs the N-joint model-predictive law; `--identification
    /// rls` identifies the arm's tip payload.
    pub fn arm_scenario(&self) -> Option<Result<pointwise::config::ArmScenario, ConfigError>> {
        let path = self.config.as_ref()?;
        if !pointwise::config::arm::is_arm_file(path) {
            return None;
        }
        Some(self.arm_config(path))
    }

    fn arm_config(
        &self,
        path: &std::path::Path,
    ) -> Result<pointwise::config::ArmScenario, ConfigError> {
        use pointwise::config::arm::PerAxis;
        use pointwise_core::control::ArmLawKind;
        let mut c = pointwise::config::ArmConfig::load(path)?;
        if let Some(l) = self.law {
            c.law.kind = match l {
                LawKind::Rmac => ArmLawKind::Rmac,
                LawKind::PointwiseOptimal => ArmLawKind::PointwiseOptimal,
                LawKind::PdOptimal => ArmLawKind::PdOptimal,
                LawKind::Mpc => ArmLawKind::Mpc,
            };
        }
        if let Some(v) = self.kv {
            c.law.kv_per_s = PerAxis::Same(v);
        }
        if let Some(v) = self.kp {
            c.law.kp_per_s2 = PerAxis::Same(v);
        }
        if let Some(s) = self.model_scale {
            c.controller_model.mass_scale = s;
        }
        if let Some(m) = self.identification {
            c.identification.method = m;
        }
        let dir = path.parent().unwrap_or(std::path::Path::new("."));
        Ok(pointwise::config::ArmScenario::new(c, dir)?)
    }
}

/// `pointwise sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Write DIR/trace.csv and DIR/summary.json.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// `pointwise bound`.
#[derive(Debug, Args)]
pub struct BoundArgs {
    /// Scenario TOML (default: the built-in paper scenario).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// What to minimise: mean or max (path error).
    #[arg(long, default_value = "mean", value_parser = parse_objective)]
    pub objective: pointwise_core::offline::Objective,
    /// Start torques: mpc (an mpc run's), law (the scenario's law's run), zero, or a DIR holding an earlier run's trace.csv of the same scenario (a sim, a lockstep launch, a bound) [default: mpc for the SCARA, law for a URDF arm].
    #[arg(long, value_parser = parse_bound_start)]
    pub start: Option<pointwise::bound::BoundStart>,
    /// Optimiser iterations per continuation stage, at least 1.
    #[arg(long, default_value_t = 60)]
    pub max_iterations: u32,
    /// Write DIR/trace.csv, DIR/summary.json and DIR/bound.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

fn parse_objective(s: &str) -> Result<pointwise_core::offline::Objective, String> {
    use pointwise_core::offline::Objective;
    match s {
        "mean" => Ok(Objective::MeanPathError),
        "max" => Ok(Objective::MaxPathError),
        _ => Err(format!("unknown objective {s:?}; expected mean or max")),
    }
}

fn parse_bound_start(s: &str) -> Result<pointwise::bound::BoundStart, String> {
    use pointwise::bound::BoundStart;
    match s {
        "mpc" => Ok(BoundStart::Mpc),
        "law" => Ok(BoundStart::ScenarioLaw),
        "zero" => Ok(BoundStart::Zero),
        // A directory named like a keyword is reached as ./mpc.
        _ if std::path::Path::new(s).is_dir() => Ok(BoundStart::Run(PathBuf::from(s))),
        _ => Err(format!(
            "unknown start {s:?}; expected mpc, law, zero or a run's directory"
        )),
    }
}

/// `pointwise paper`.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// Base scenario (default: the paper's).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Write DIR/paper.md and DIR/paper.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// `pointwise compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Arm scenario TOML (`[robot] urdf = ...`), e.g. config/panda.toml.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Write DIR/compare.md, compare.csv, compare.json and the figures
    /// tip_errors and model_error (PNG and SVG).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// `pointwise controller`.
#[derive(Debug, Args)]
pub struct ControllerArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Clock mode (overrides ipc.clock).
    #[arg(long, value_parser = clock_parser())]
    pub clock: Option<ClockMode>,
    /// Write the loop statistics as JSON here when the daemon stops.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Keep running after the path's end (until a signal).
    #[arg(long)]
    pub hold: bool,
    /// Start inactive: hold the arm with the safe action until `pointwise activate ROBOT`.
    #[arg(long)]
    pub inactive: bool,
    /// iceoryx2 node name.
    #[arg(long, value_parser = parse_node_name)]
    pub node_name: Option<String>,
}

fn parse_node_name(s: &str) -> Result<String, String> {
    pointwise::ipc::services::check_node_name(s).map(|()| s.to_string())
}

/// `pointwise launch`.
#[derive(Debug, Args)]
pub struct LaunchArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Clock mode (overrides ipc.clock).
    #[arg(long, value_parser = clock_parser())]
    pub clock: Option<ClockMode>,
    /// Service-name prefix (overrides ipc.prefix), e.g. to run a second
    /// robot of the same name beside the first.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Write DIR/summary.json and DIR/trace.csv from what crossed the shared memory.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Also record the run into this MCAP file (`pointwise record` beside the daemons).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Serve the run live to Foxglove (WebSocket) on ADDR (default 127.0.0.1:8765).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub foxglove: Option<std::net::SocketAddr>,
    /// Run this plant instead of plant-sim: a program and its arguments,
    /// split at whitespace, to which `--config FILE --report FILE` are
    /// appended (see docs/driver.md), e.g.
    /// "python3 examples/mujoco-plant/plant.py".
    #[arg(long, value_name = "COMMAND")]
    pub plant: Option<String>,
}

/// `pointwise record` and `pointwise replay`: the arguments go to the
/// `pointwise-recorder` binary beside this one, unparsed.
#[derive(Debug, Args)]
#[command(disable_help_flag = true)]
pub struct RecorderArgs {
    /// Arguments of `pointwise-recorder record` / `replay` (see their --help).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, num_args = 0..)]
    pub args: Vec<std::ffi::OsString>,
}

/// `pointwise plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// A run directory (trace.csv, summary.json), a paper directory (paper.json) or a recording (FILE.mcap).
    #[arg(value_name = "RUN")]
    pub run: PathBuf,
    /// Where to write the figures (created).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Loop-latency data: CSV `bucket_ns,count` (e.g. histogram_loop_rtt.csv of `bench latency`)
    /// or JSON with a `loop_rtt_ns` sample array (default: looked for in RUN).
    #[arg(long, value_name = "FILE")]
    pub latency: Option<PathBuf>,
}

fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').collect();
    let parse = |p: &str| {
        p.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{p:?} is not a finite number"))
    };
    match parts.as_slice() {
        [a, b] => Ok([parse(a)?, parse(b)?]),
        _ => Err(format!(
            "{s:?}: expected two comma-separated numbers, e.g. 0.1,1.2"
        )),
    }
}

/// A number of seconds that is finite and > 0, at most `max_s`.
pub fn parse_seconds(s: &str, max_s: f64) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= max_s => Ok(v),
        Ok(v) => Err(format!(
            "{v:?} s must be a number of seconds > 0 and <= {max_s:?}"
        )),
        Err(_) => Err(format!("{s:?} is not a number of seconds")),
    }
}

/// Longest `bench latency --duration` per phase (s): its samples are kept in
/// memory, 8 bytes each, so this bounds what a run may allocate.
pub const MAX_BENCH_PHASE_S: f64 = 600.0;

fn parse_bench_duration(s: &str) -> Result<f64, String> {
    parse_seconds(s, MAX_BENCH_PHASE_S)
}

fn parse_bench_rate(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && (1.0..=20_000.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?} must be between 1 and 20000 Hz")),
    }
}

fn parse_rate(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v >= 0.0)
        .ok_or_else(|| format!("{s:?} must be a finite number >= 0"))
}

/// `pointwise model`.
#[derive(Debug, Args)]
pub struct ModelArgs {
    /// Scenario and overrides (only `[arm]` is used).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Joint angles q1,q2 (rad) of one state to evaluate (with --qd).
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true, requires = "qd")]
    pub q: Option<[f64; 2]>,
    /// Joint rates qd1,qd2 (rad/s) of that state (with --q).
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true, requires = "q")]
    pub qd: Option<[f64; 2]>,
    /// Also evaluate this many random states: angles uniform in [-pi, pi),
    /// rates uniform in [-max-rate, max-rate).
    #[arg(long, default_value_t = 0)]
    pub random: u32,
    /// Seed of the random states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Largest random joint rate (rad/s).
    #[arg(long, default_value_t = 10.0, value_parser = parse_rate)]
    pub max_rate_rad_s: f64,
}

/// `pointwise dynamics`.
#[derive(Debug, Args)]
pub struct DynamicsArgs {
    /// The robot's URDF file.
    #[arg(long)]
    pub urdf: std::path::PathBuf,
    /// The tip link (needed when the tree has more than one end link).
    #[arg(long)]
    pub tip: Option<String>,
    /// Gravity in the base frame, x,y,z (m/s²).
    #[arg(long, value_parser = parse_vector3, allow_hyphen_values = true, default_value = "0,0,-9.81")]
    pub gravity: [f64; 3],
    /// How many random states (positions within the joint limits).
    #[arg(long, default_value_t = 10, allow_hyphen_values = true, value_parser = clap::value_parser!(u32).range(0..=1_000_000))]
    pub random: u32,
    /// Seed of the random states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Largest random joint rate (rad/s or m/s; the URDF's speed limit if lower).
    #[arg(long, default_value_t = 2.0, allow_hyphen_values = true, value_parser = parse_rate)]
    pub max_rate: f64,
    /// Also forward dynamics at each state under a random torque (within the
    /// URDF's effort limits; ±10 N·m or N without one) and its exact
    /// derivatives by q, q̇ and τ.
    #[arg(long)]
    pub derivatives: bool,
}

/// Parses `x,y,z` of finite numbers.
fn parse_vector3(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').collect();
    let values: Option<Vec<f64>> = parts
        .iter()
        .map(|p| p.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect();
    match values.as_deref() {
        Some([x, y, z]) => Ok([*x, *y, *z]),
        _ => Err(format!("{s:?} is not three finite numbers x,y,z")),
    }
}

/// Sends SIGINT to a child process, as Ctrl-C would: the daemons stop cleanly on it.
pub fn interrupt(child: &std::process::Child) {
    // SAFETY: kill with our own child's pid and SIGINT has no memory effects.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
}

/// Reports a command-line parse failure: `--help` and `--version` print as
/// usual (exit 0); a usage error is one line on stderr, exit 2.
pub fn usage_error(e: &clap::Error) -> std::process::ExitCode {
    use clap::error::ErrorKind;
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion)
        || e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    {
        let _ = e.print();
        return if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
            std::process::ExitCode::from(2)
        } else {
            std::process::ExitCode::SUCCESS
        };
    }
    // clap's message, without its usage block and hints, on one line.
    let text = e.render().to_string();
    let message = text.split("\n\nUsage:").next().unwrap_or(&text);
    let message = message
        .split("\n\nFor more information")
        .next()
        .unwrap_or(message);
    let message = message
        .split("\n\n  tip:")
        .next()
        .unwrap_or(message)
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    let message = if message.starts_with("error:") {
        message
    } else {
        format!("error: {message}")
    };
    errln!("{} (see --help)", cap_line(&message));
    std::process::ExitCode::from(2)
}

/// At most this many characters of an error line are printed.
pub const MAX_ERROR_LINE: usize = 400;

/// `line` cut to [`MAX_ERROR_LINE`] characters, marked when cut.
pub fn cap_line(line: &str) -> String {
    if line.chars().count() <= MAX_ERROR_LINE {
        return line.to_string();
    }
    let mut cut: String = line.chars().take(MAX_ERROR_LINE).collect();
    cut.push_str("… (cut)");
    cut
}

/// A failure with its own exit status (instead of 1), printed as one line
/// (none when the message is empty: the command has said what happened).
#[derive(Debug)]
pub struct ExitWith {
    /// The process exit status.
    pub code: u8,
    /// What to print after `error: `.
    pub message: String,
}

impl std::fmt::Display for ExitWith {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ExitWith {}

/// Exit status of `sim` and `launch` for a run that lost its path (files
/// written, summary printed, a `warning: tracking lost ...` line on stderr).
pub const TRACKING_LOST_EXIT: u8 = 3;

/// Exit status of `sim`, `launch`, `compare` and `paper` for a run that
/// went non-finite (files written, summary printed, one `error: non-finite
/// run: ...` line on stderr): a failed run, told apart from a bad config
/// (1) and a lost path (3).
pub const NON_FINITE_EXIT: u8 = 4;

/// The verdict at the end of a run, one code path for the SCARA and every
/// arm, offline or launched: a lost path (`tracking_lost`, its warning
/// line) warns once; then a non-finite run fails with its error line and
/// exit [`NON_FINITE_EXIT`], a lost one with exit [`TRACKING_LOST_EXIT`]
/// and no further line; `Ok` when neither.
pub fn run_verdict(
    non_finite: Option<&pointwise::sim::NonFinite>,
    tracking_lost: Option<String>,
) -> CliResult {
    let lost = tracking_lost.is_some();
    if let Some(line) = tracking_lost {
        errln!("warning: {line}");
    }
    if let Some(n) = non_finite {
        return Err(ExitWith {
            code: NON_FINITE_EXIT,
            message: n.message(),
        }
        .into());
    }
    if lost {
        return Err(ExitWith {
            code: TRACKING_LOST_EXIT,
            message: String::new(),
        }
        .into());
    }
    Ok(())
}

/// The part of a line of `compare` or `paper` that names its non-finite
/// runs (`runs`, one phrase each; the first three, then how many in all):
/// empty when there are none.
pub fn non_finite_note(runs: &[String]) -> String {
    const NAMED: usize = 3;
    match runs.len() {
        0 => String::new(),
        n if n <= NAMED => format!("; non-finite: {}", runs.join(", ")),
        n => format!("; non-finite: {}, ... ({n} runs)", runs[..NAMED].join(", ")),
    }
}

/// The verdict of `compare` or `paper` on its non-finite runs (`runs` of
/// `total`): exit [`NON_FINITE_EXIT`] with one line when there are any.
pub fn non_finite_runs_verdict(runs: &[String], total: usize) -> CliResult {
    match runs.first() {
        None => Ok(()),
        Some(first) => Err(ExitWith {
            code: NON_FINITE_EXIT,
            message: format!(
                "{} of {total} runs went non-finite (first: {first}); their error figures are unknown",
                runs.len()
            ),
        }
        .into()),
    }
}

/// The verdict of a SCARA run (see [`run_verdict`]).
pub fn check_tracking(
    s: &pointwise::sim::Summary,
    scenario: &pointwise::config::Scenario,
) -> CliResult {
    run_verdict(
        s.non_finite.as_ref(),
        s.tracking_lost_warning(&scenario.config.tracking),
    )
}

/// A command's failure, printed as one line.
pub type CliResult = Result<(), Box<dyn std::error::Error>>;

/// One line describing a run summary.
pub fn summary_line(s: &pointwise::sim::Summary) -> String {
    let identified = match s.identified_masses_kg {
        Some([m1, m2, mt]) => {
            format!(", identified masses ({m1:.4}, {m2:.4}, {mt:.4}) kg")
        }
        None => String::new(),
    };
    let error = match &s.non_finite {
        Some(n) => format!("path error unknown ({})", n.figure()),
        None => format!(
            "path error max {:.3} mm mean {:.3} mm",
            s.max_path_error_mm, s.mean_path_error_mm
        ),
    };
    format!(
        "{}: {} of {} samples, {error}, |tau| max ({:.3}, {:.3}) N·m of ({}, {}), at bound {:.1} %, QP sweeps mean {:.1} max {}, capped {}, infeasible {}{}{}",
        s.law,
        s.samples,
        s.steps + 1,
        s.max_abs_torque_nm[0],
        s.max_abs_torque_nm[1],
        s.torque_bound_nm[0],
        s.torque_bound_nm[1],
        s.bound_active_fraction * 100.0,
        s.qp_iterations_mean,
        s.qp_iterations_max,
        s.qp_capped,
        s.qp_infeasible,
        identified,
        pointwise::sim::laws_text(&s.laws)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn every_law_and_clock_is_offered_under_its_own_name() {
        let laws: Vec<&str> = LawArg::value_variants()
            .iter()
            .map(|a| {
                let name = a.to_possible_value().unwrap().get_name().to_string();
                assert_eq!(name, LawKind::from(*a).name(), "{a:?}");
                LawKind::from(*a).name()
            })
            .collect();
        assert_eq!(laws, ["rmac", "pointwise-optimal", "pd-optimal", "mpc"]);
        for a in ClockArg::value_variants() {
            let name = a.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(name, ClockMode::from(*a).name(), "{a:?}");
        }
        assert_eq!(ClockArg::value_variants().len(), 2);
    }

    #[test]
    fn compare_and_paper_name_their_non_finite_runs_and_fail_with_exit_4() {
        let runs: Vec<String> = (1..=5)
            .map(|k| format!("law{k} x1 (non-finite from step {k})"))
            .collect();
        assert_eq!(non_finite_note(&[]), "");
        assert!(non_finite_runs_verdict(&[], 5).is_ok());
        assert_eq!(
            non_finite_note(&runs[..1]),
            "; non-finite: law1 x1 (non-finite from step 1)"
        );
        assert_eq!(
            non_finite_note(&runs),
            "; non-finite: law1 x1 (non-finite from step 1), law2 x1 (non-finite from step 2), \
             law3 x1 (non-finite from step 3), ... (5 runs)"
        );
        let e = non_finite_runs_verdict(&runs, 15).unwrap_err();
        let exit = e.downcast_ref::<ExitWith>().unwrap();
        assert_eq!(exit.code, NON_FINITE_EXIT);
        assert_eq!(
            exit.message,
            "5 of 15 runs went non-finite (first: law1 x1 (non-finite from step 1)); their error figures are unknown"
        );
    }

    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}

/// The book's generated reference pages (docs/src/reference/commands.md and
/// defaults.md), written from the clap definitions and the settings types;
/// a test fails when the files in the repository differ from them.
#[cfg(test)]
mod reference {
    use super::*;
    use clap::CommandFactory;
    use std::path::Path;

    /// The note at the top of every generated page.
    const GENERATED: &str = "<!-- Generated by `POINTWISE_BLESS=1 cargo test --workspace --release --bin pointwise reference`; do not edit. -->";

    /// `## pointwise ...` and the long help of `cmd` and of every visible
    /// subcommand below it, depth first.
    fn command_pages(cmd: &clap::Command, out: &mut String) {
        let name = cmd.get_bin_name().unwrap_or(cmd.get_name()).to_owned();
        out.push_str(&format!(
            "\n## `{name}`\n\n```text\n{}\n```\n",
            cmd.clone().render_long_help().to_string().trim_end()
        ));
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
            if sub.get_name() != "help" {
                command_pages(sub, out);
            }
        }
    }

    fn commands_page() -> String {
        let mut root = Cli::command();
        root.build();
        let mut out = format!(
            "{GENERATED}\n\n# Every command's options\n\nThe `--help` of every command, as this build prints it. \
             [Command line](cli.md) has the overview.\n"
        );
        command_pages(&root, &mut out);
        out
    }

    fn defaults_page() -> String {
        let scara = toml::to_string(&Config::default()).unwrap();
        let panda = ScenarioArgs {
            config: Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/panda.toml")),
            law: None,
            kv: None,
            kp: None,
            model_scale: None,
            identification: None,
        }
        .arm_scenario()
        .unwrap()
        .unwrap();
        let mut arm = panda.config.clone();
        arm.robot.urdf = "config/robots/panda/panda.urdf".into();
        format!(
            "{GENERATED}\n\n# Every key and its default\n\nWhat the settings types fill in. \
             [Scenario keys](scenario.md) says what each key means.\n\n\
             ## The SCARA format: the built-in paper scenario\n\n\
             Every key of a SCARA scenario with its default (`pointwise scenario` prints the same).\n\n\
             ```toml\n{scara}```\n\n\
             ## An arm scenario: `config/panda.toml` with every default filled in\n\n\
             (`pointwise scenario --config config/panda.toml` prints the same, its URDF by absolute path.)\n\n\
             ```toml\n{}```\n",
            toml::to_string(&arm).unwrap()
        )
    }

    /// Compares `text` with the repository's `path` (writes it instead
    /// under `POINTWISE_BLESS=1`).
    fn check_page(path: &str, text: &str) {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
        if std::env::var("POINTWISE_BLESS").is_ok_and(|v| v == "1") {
            std::fs::write(&file, text).unwrap();
            return;
        }
        let on_disk = std::fs::read_to_string(&file).unwrap_or_default();
        assert!(
            on_disk == text,
            "{path} is stale: regenerate it with POINTWISE_BLESS=1 cargo test --workspace --release --bin pointwise reference"
        );
    }

    #[test]
    fn the_command_reference_is_generated_from_the_clap_definitions() {
        let page = commands_page();
        for name in [
            "pointwise sim",
            "pointwise topic echo",
            "pointwise param set",
            "pointwise launch",
        ] {
            assert!(page.contains(&format!("## `{name}`")), "{name}");
        }
        assert!(page.contains("--prefix <PREFIX>"));
        check_page("docs/src/reference/commands.md", &page);
    }

    #[test]
    fn the_defaults_reference_is_generated_from_the_settings_types() {
        let page = defaults_page();
        assert!(page.contains("control_period_s = 0.001"));
        assert!(page.contains("hold_frequency_rad_s"));
        check_page("docs/src/reference/defaults.md", &page);
    }
}
