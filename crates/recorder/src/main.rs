//! `pointwise-recorder`: records a robot to MCAP and/or serves it live to
//! Foxglove, and replays recordings. `pointwise record` and `pointwise
//! replay` run this binary with their arguments.

use clap::{Args, Parser, Subcommand};
use pointwise_recorder::replay::{self, ReplayOptions};
use pointwise_recorder::sink::DEFAULT_LIVE_ADDR;
use pointwise_recorder::{RecordOptions, RecordTarget, DEFAULT_BUFFER};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Records a pointwise robot to MCAP and serves it live to Foxglove.
#[derive(Debug, Parser)]
#[command(name = "pointwise-recorder", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Record joint states, torque commands and telemetry into an MCAP file and/or serve them live.
    Record(RecordArgs),
    /// Re-publish a recording to Foxglove over its WebSocket protocol.
    Replay(ReplayArgs),
}

/// Longest `record --duration`: about 31 years.
const MAX_RECORD_DURATION_S: f64 = 1e9;

fn parse_record_duration(s: &str) -> Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= MAX_RECORD_DURATION_S => {
            Ok(Duration::from_secs_f64(v))
        }
        Ok(v) => Err(format!(
            "{v:?} s must be a number of seconds > 0 and <= {MAX_RECORD_DURATION_S:?}"
        )),
        Err(_) => Err(format!("{s:?} is not a number of seconds")),
    }
}

fn parse_buffer(s: &str) -> Result<usize, String> {
    let max = DEFAULT_BUFFER;
    match s.trim().parse::<usize>() {
        Ok(v) if (1..=max).contains(&v) => Ok(v),
        _ => Err(format!(
            "{s:?} must be a whole number of messages in 1..={max}"
        )),
    }
}

/// `--transform-hz`: a rate in (0, 1e6] Hz as the interval between two
/// transform messages.
fn parse_transform_hz(s: &str) -> Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e6 => Ok(Duration::from_secs_f64(1.0 / v)),
        _ => Err(format!("{s:?} must be a rate in Hz > 0 and <= 1e6")),
    }
}

fn parse_rate(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1e6 => Ok(v),
        _ => Err(format!(
            "{s:?} must be a playback rate above 0 (1 = as recorded)"
        )),
    }
}

/// `record`.
#[derive(Debug, Args)]
struct RecordArgs {
    /// The MCAP file to write (replaced if it exists); optional with --live.
    #[arg(long, value_name = "FILE", required_unless_present = "live")]
    out: Option<PathBuf>,
    /// Also serve the channels live to Foxglove (WebSocket) on ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_LIVE_ADDR)]
    live: Option<SocketAddr>,
    /// Scenario whose robot to record, SCARA or URDF arm (`[robot] name`, `[ipc] prefix`, `[ipc] clock`; default: the paper's).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "S", value_parser = parse_record_duration, allow_hyphen_values = true)]
    duration: Option<Duration>,
    /// Close a chunk and flush the file this often (ms); a killed recorder loses at most this much.
    #[arg(long, value_name = "MS", default_value_t = 100,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    flush_ms: u64,
    /// Subscriber buffer per topic (messages, 1..=4096); a smaller one drops sooner when behind.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_BUFFER, value_parser = parse_buffer)]
    buffer: usize,
    /// Create this (empty) file once subscribed, so a launcher knows when to start the daemons.
    #[arg(long, value_name = "FILE", hide = true)]
    ready_file: Option<PathBuf>,
    /// Stop (and finish the file) when the parent process exits.
    #[arg(long, hide = true)]
    stop_with_parent: bool,
    /// The daemons start after the recorder: count messages lost before the first received one.
    #[arg(long)]
    from_start: bool,
    /// Record the arm's frame transforms at most this often (Hz; default: every control cycle): a smaller recording that a viewer scrubs further back.
    #[arg(long, value_name = "HZ", value_parser = parse_transform_hz)]
    transform_hz: Option<Duration>,
}

/// `replay`.
#[derive(Debug, Args)]
struct ReplayArgs {
    /// The MCAP recording.
    #[arg(value_name = "FILE")]
    file: PathBuf,
    /// Playback rate (1 = as recorded, 2 = twice as fast).
    #[arg(long, value_name = "X", default_value_t = 1.0, value_parser = parse_rate)]
    rate: f64,
    /// Serve it on ADDR.
    #[arg(long, value_name = "ADDR", default_value = DEFAULT_LIVE_ADDR)]
    live: SocketAddr,
    /// Start at once instead of waiting for the first client.
    #[arg(long)]
    no_wait: bool,
}

fn record(args: &RecordArgs) -> Result<(), Box<dyn std::error::Error>> {
    let target = RecordTarget::load(args.config.as_deref())?;
    let mut options = RecordOptions::new(args.out.clone());
    options.duration = args.duration;
    options.flush_interval = Duration::from_millis(args.flush_ms);
    options.buffer = args.buffer;
    options.ready_file = args.ready_file.clone();
    options.stop_with_parent = args.stop_with_parent;
    options.from_start = args.from_start;
    options.live = args.live;
    options.transform_interval = args.transform_hz;
    pointwise_driver::signals::install_signal_handlers();
    let stats = pointwise_recorder::run(&target, &options)?;
    match &args.out {
        Some(out) => eprintln!("record: {} to {}", stats.line(), out.display()),
        None => eprintln!("record: {} (live only)", stats.line()),
    }
    Ok(())
}

fn replay(args: &ReplayArgs) -> Result<(), Box<dyn std::error::Error>> {
    pointwise_driver::signals::install_signal_handlers();
    let stats = replay::run(&ReplayOptions {
        file: args.file.clone(),
        rate: args.rate,
        live: args.live,
        no_wait: args.no_wait,
    })?;
    eprintln!(
        "replay: {} messages, {:.3} s of recording in {:.3} s",
        stats.messages, stats.span_s, stats.wall_s
    );
    Ok(())
}

/// clap's message on one line, without its usage block.
fn usage_error(e: &clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        let _ = e.print();
        return if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
            ExitCode::from(2)
        } else {
            ExitCode::SUCCESS
        };
    }
    let text = e.render().to_string();
    let message = text.split("\n\nUsage:").next().unwrap_or(&text);
    let message = message.split_whitespace().collect::<Vec<_>>().join(" ");
    eprintln!("{message} (see --help)");
    ExitCode::from(2)
}

fn main() -> ExitCode {
    pointwise_driver::logging::init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(&e),
    };
    let result = match &cli.command {
        Command::Record(a) => record(a),
        Command::Replay(a) => replay(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.to_string().replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}
