//! `pointwise-bridge`: forwards this host's robots to Zenoh (no
//! subcommand), and the remote tools that `pointwise record --zenoh` and
//! `pointwise status --zenoh` run (`record`, `status`), and the bridge's
//! benchmark (`bench`).

use clap::{Args, Parser, Subcommand};
use pointwise_bridge::forward::{self, ForwardOptions, RobotRef, Selection, DEFAULT_QUEUE};
use pointwise_bridge::link::{self, LinkOptions};
use pointwise_bridge::{bench, frame, host_name, remote};
use pointwise_driver::config::Config;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Forwards this host's robots (joint states, torque commands, telemetry)
/// from iceoryx2 to Zenoh under pointwise/<host>/<robot>/<topic>.
#[derive(Debug, Parser)]
#[command(
    name = "pointwise-bridge",
    version,
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    forward: ForwardArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Record one robot of a fleet into MCAP from a bridge's keys (`pointwise record --zenoh`).
    Record(RecordArgs),
    /// List every robot of every host that a bridge reports (`pointwise status --zenoh`).
    Status(StatusArgs),
    /// Measure the bridge: throughput, added latency, the controller's round trip with and without it.
    Bench(bench::BenchArgs),
}

/// Where the Zenoh session listens and connects.
#[derive(Debug, Args, Clone)]
struct LinkArgs {
    /// Listen on this endpoint (tcp/ADDR:PORT or tls/ADDR:PORT); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Connect to this endpoint (tcp/ADDR:PORT or tls/ADDR:PORT); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A Zenoh configuration file (JSON5): access control, TLS certificates, ...
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
}

impl LinkArgs {
    fn options(&self) -> LinkOptions {
        LinkOptions {
            zenoh_config: self.zenoh_config.clone(),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
        }
    }
}

fn parse_seconds(s: &str) -> Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e9 => Ok(Duration::from_secs_f64(v)),
        _ => Err(format!("{s:?} must be a number of seconds > 0 and <= 1e9")),
    }
}

fn parse_rate(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e6 => Ok(v),
        _ => Err(format!(
            "{s:?} must be a rate in Hz above 0 and at most 1e6"
        )),
    }
}

fn parse_queue(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(v) if (1..=1 << 20).contains(&v) => Ok(v),
        _ => Err(format!(
            "{s:?} must be a whole number of messages in 1..=1048576"
        )),
    }
}

fn parse_chunk(s: &str) -> Result<String, String> {
    frame::check_key_chunk("name", s).map(|()| s.to_owned())
}

/// The bridge itself.
#[derive(Debug, Args)]
struct ForwardArgs {
    #[command(flatten)]
    link: LinkArgs,
    /// Forward the robot of this scenario (`[robot] name`, `[ipc] prefix`); repeatable.
    /// Without --config or --robot: every robot found under --prefix, looked for once a second.
    #[arg(long, value_name = "FILE")]
    config: Vec<PathBuf>,
    /// Forward this robot (under --prefix); repeatable.
    #[arg(long, value_name = "NAME", value_parser = parse_chunk)]
    robot: Vec<String>,
    /// The iceoryx2 service prefix of --robot and of the robots discovered.
    #[arg(long, value_name = "PREFIX", default_value = "")]
    prefix: String,
    /// This host's name in the keys (default: the host name).
    #[arg(long, value_name = "NAME", value_parser = parse_chunk)]
    host: Option<String>,
    /// Forward at most this many messages per topic and second (default: every message).
    #[arg(long, value_name = "HZ", value_parser = parse_rate)]
    rate: Option<f64>,
    /// Queue to the network (messages); when full, messages are dropped and counted.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_QUEUE, value_parser = parse_queue)]
    queue: usize,
    /// Serve each robot's control service on pointwise/<host>/<robot>/control; needs access
    /// control or TLS on every endpoint in --zenoh-config.
    #[arg(long)]
    allow_control: bool,
    /// Stop after this many seconds (default: at SIGINT/SIGTERM).
    #[arg(long, value_name = "S", value_parser = parse_seconds)]
    duration: Option<Duration>,
    /// Create this (empty) file once subscribed and connected.
    #[arg(long, value_name = "FILE", hide = true)]
    ready_file: Option<PathBuf>,
}

/// `record`.
#[derive(Debug, Args)]
struct RecordArgs {
    #[command(flatten)]
    link: LinkArgs,
    /// The bridge's host name (its --host).
    #[arg(long, value_name = "NAME", value_parser = parse_chunk)]
    host: String,
    /// The robot (default: the scenario's `[robot] name`).
    #[arg(long, value_name = "NAME", value_parser = parse_chunk)]
    robot: Option<String>,
    /// The robot's scenario, SCARA or URDF arm: its clock, arm and path (default: the paper's).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The MCAP file to write (replaced if it exists).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Stop after this many seconds (default: at SIGINT/SIGTERM).
    #[arg(long, value_name = "S", value_parser = parse_seconds)]
    duration: Option<Duration>,
    /// Close a chunk and flush the file this often (ms).
    #[arg(long, value_name = "MS", default_value_t = 100,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    flush_ms: u64,
    /// Mark a gap when no message came for this long and then one did (ms).
    #[arg(long, value_name = "MS", default_value_t = 500,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    gap_ms: u64,
    /// Give up when no bridge reports the robot within this many seconds.
    #[arg(long, value_name = "S", default_value = "10", value_parser = parse_seconds)]
    wait: Duration,
    /// Create this (empty) file once the bridge's first status arrived.
    #[arg(long, value_name = "FILE", hide = true)]
    ready_file: Option<PathBuf>,
}

/// `status`.
#[derive(Debug, Args)]
struct StatusArgs {
    #[command(flatten)]
    link: LinkArgs,
    /// Listen this long for the bridges' samples (s; bridges report once a second).
    #[arg(long, value_name = "S", default_value = "2", value_parser = parse_seconds)]
    window: Duration,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

type CliResult = Result<(), Box<dyn std::error::Error>>;

fn forward_cmd(args: &ForwardArgs) -> CliResult {
    let config = link::zenoh_config(&args.link.options())?;
    if args.allow_control {
        link::check_control_protected(&config)?;
    }
    let mut pinned: Vec<RobotRef> = Vec::new();
    for path in &args.config {
        let c = Config::load(path)?;
        pinned.push(RobotRef {
            prefix: c.ipc.prefix.clone(),
            robot: c.robot.name.clone(),
        });
    }
    for robot in &args.robot {
        pinned.push(RobotRef {
            prefix: args.prefix.clone(),
            robot: robot.clone(),
        });
    }
    let selection = if pinned.is_empty() {
        Selection::Discover {
            prefix: args.prefix.clone(),
        }
    } else {
        Selection::Pinned(pinned)
    };
    let options = ForwardOptions {
        host: args.host.clone().unwrap_or_else(host_name),
        selection,
        rate_hz: args.rate,
        queue: args.queue,
        allow_control: args.allow_control,
        ready_file: args.ready_file.clone(),
        duration: args.duration,
    };
    pointwise_driver::signals::install_signal_handlers();
    let session = link::open(config)?;
    let stats = forward::run(session, &options)?;
    eprintln!("{}", stats.line());
    Ok(())
}

fn record_cmd(args: &RecordArgs) -> CliResult {
    let link_options = args.link.options();
    let zconfig = link::zenoh_config(&link_options)?;
    let target = pointwise_recorder::RecordTarget::load(args.config.as_deref())?;
    let robot = args.robot.clone().unwrap_or_else(|| target.robot.clone());
    frame::check_key_chunk("robot", &robot)?;
    let options = remote::RemoteRecordOptions {
        host: args.host.clone(),
        robot,
        out: args.out.clone(),
        duration: args.duration,
        flush_interval: Duration::from_millis(args.flush_ms),
        gap_after: Duration::from_millis(args.gap_ms),
        wait_for_bridge: args.wait,
        ready_file: args.ready_file.clone(),
        endpoints: link_options
            .connect
            .iter()
            .chain(&link_options.listen)
            .cloned()
            .collect(),
    };
    pointwise_driver::signals::install_signal_handlers();
    let session = link::open(zconfig)?;
    let stats = remote::record(&session, &target, &options)?;
    eprintln!(
        "record: {} to {}; link gaps marked {}, refused {} of another layout",
        stats.recorder.line(),
        args.out.display(),
        stats.gaps,
        stats.refused
    );
    Ok(())
}

fn status_cmd(args: &StatusArgs) -> CliResult {
    let config = link::zenoh_config(&args.link.options())?;
    let session = link::open(config)?;
    let robots = remote::status(&session, args.window)?;
    if args.json {
        println!("{}", serde_json::to_string(&robots)?);
    } else if robots.is_empty() {
        println!(
            "no bridge reported a robot within {:.1} s",
            args.window.as_secs_f64()
        );
    } else {
        print!("{}", remote::status_table(&robots));
    }
    Ok(())
}

/// clap's message on one line, without its usage block.
fn usage_error(e: &clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    let text = e.render().to_string();
    let message = text.split("\n\nUsage:").next().unwrap_or(&text);
    let message = message.split_whitespace().collect::<Vec<_>>().join(" ");
    eprintln!("{message} (see --help)");
    ExitCode::from(2)
}

/// The log filter when neither RUST_LOG nor POINTWISE_LOG is set: info,
/// with Zenoh's own start-up chatter kept to warnings.
const DEFAULT_LOG: &str = "info,zenoh=warn,zenoh_transport=warn,zenoh_link_commons=warn,zenoh_link_tcp=warn,zenoh_link_tls=warn,zenoh_config=warn,zenoh_runtime=warn";

fn main() -> ExitCode {
    if pointwise_driver::logging::LOG_ENV_VARS
        .iter()
        .all(|v| std::env::var(v).map_or(true, |s| s.trim().is_empty()))
    {
        // Single-threaded here: nothing else reads the environment yet.
        std::env::set_var("POINTWISE_LOG", DEFAULT_LOG);
    }
    pointwise_driver::logging::init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(&e),
    };
    let result = match &cli.command {
        None => forward_cmd(&cli.forward),
        Some(Command::Record(a)) => record_cmd(a),
        Some(Command::Status(a)) => status_cmd(a),
        Some(Command::Bench(a)) => bench::run(a).map_err(Into::into),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.to_string().replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}
