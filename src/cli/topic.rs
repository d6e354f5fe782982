//! `pointwise topic list|echo|hz`: the robots' topics on this machine, one
//! topic's messages decoded as JSON lines, and a topic's rate and jitter —
//! each through a passive observer of the shared memory, which takes one of
//! the topic's subscriber slots while it runs.

use super::operate::discover_prefix;
use super::CliResult;
use clap::{Args, Subcommand, ValueEnum};
use pointwise::ipc::services::list_robots;
use pointwise::ipc::{
    JointState, Message, Observer, ServiceNames, Telemetry, Topic, TorqueCommand,
};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// Node name of the topic tools' observers.
const TOPIC_NODE: &str = "pointwise-topic";

/// Messages an observer may queue between two drains.
const OBSERVER_BUFFER: usize = 1024;

/// `pointwise topic ...`.
#[derive(Debug, Subcommand)]
pub enum TopicCommand {
    /// Every robot's topics on this machine: service, message type, processes attached.
    List {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Print a topic's messages as they arrive, one JSON object per line.
    Echo {
        /// Robot and topic.
        #[command(flatten)]
        topic: TopicArgs,
        /// Stop after this many messages (default: until interrupted).
        #[arg(long, value_name = "N")]
        count: Option<u64>,
    },
    /// Measure a topic's rate (Hz) and the jitter of its publish times, once per window.
    Hz {
        /// Robot and topic.
        #[command(flatten)]
        topic: TopicArgs,
        /// Seconds per report (0 < S <= 60).
        #[arg(long, value_name = "S", default_value_t = 1.0, value_parser = parse_window)]
        window: f64,
        /// Stop after this many reports (default: until interrupted).
        #[arg(long, value_name = "K")]
        reports: Option<u64>,
        /// Print each report as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Which topic of which robot.
#[derive(Debug, Args)]
pub struct TopicArgs {
    /// The robot (`[robot] name` of its scenario).
    #[arg(value_name = "ROBOT")]
    pub robot: String,
    /// The topic.
    #[arg(value_enum, value_name = "TOPIC")]
    pub topic: TopicName,
    /// Service-name prefix of the robot; without it, the prefix of the one
    /// robot of that name running on this machine.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Seconds to wait for the first message before giving up (0 < S <= 60).
    #[arg(long, value_name = "S", default_value_t = 2.0, value_parser = parse_window)]
    pub timeout: f64,
}

/// A robot's published topics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TopicName {
    /// The plant's joint states (`JointState`).
    #[value(name = "joint_state")]
    JointState,
    /// The controller's torque commands (`TorqueCommand`).
    #[value(name = "torque_cmd")]
    TorqueCmd,
    /// The controller's per-cycle telemetry (`Telemetry`).
    #[value(name = "telemetry")]
    Telemetry,
}

fn parse_window(s: &str) -> Result<f64, String> {
    super::parse_seconds(s, 60.0)
}

/// A message the tools decode: its JSON form and its publish time.
trait Decoded: Topic + Copy {
    /// Every field, arrays cut to the message's joint count (and task
    /// dimension), in SI units as the field names say.
    fn to_json(&self) -> Value;
    /// CLOCK_MONOTONIC when it was published (ns).
    fn published_ns(&self) -> u64;
}

/// The first `n` entries of `values` (at most all of them).
fn first(values: &[f64], n: u32) -> &[f64] {
    &values[..(n as usize).min(values.len())]
}

impl Decoded for JointState {
    fn to_json(&self) -> Value {
        json!({
            "layout_version": self.layout_version,
            "status_flags": self.status_flags,
            "sequence": self.sequence,
            "plant_time_ns": self.plant_time_ns,
            "publish_time_ns": self.publish_time_ns,
            "joint_count": self.joint_count,
            "q_rad": first(&self.q_rad, self.joint_count),
            "qd_rad_s": first(&self.qd_rad_s, self.joint_count),
        })
    }
    fn published_ns(&self) -> u64 {
        self.publish_time_ns
    }
}

impl Decoded for TorqueCommand {
    fn to_json(&self) -> Value {
        json!({
            "layout_version": self.layout_version,
            "mode_flags": self.mode_flags,
            "sequence": self.sequence,
            "state_sequence": self.state_sequence,
            "state_publish_time_ns": self.state_publish_time_ns,
            "publish_time_ns": self.publish_time_ns,
            "joint_count": self.joint_count,
            "tau_nm": first(&self.tau_nm, self.joint_count),
        })
    }
    fn published_ns(&self) -> u64 {
        self.publish_time_ns
    }
}

impl Decoded for Telemetry {
    fn to_json(&self) -> Value {
        let (n, d) = (self.joint_count, self.task_dimension);
        json!({
            "layout_version": self.layout_version,
            "fault_flags": self.fault_flags,
            "sequence": self.sequence,
            "state_sequence": self.state_sequence,
            "time_s": self.time_s,
            "joint_count": n,
            "task_dimension": d,
            "desired_tip_m": self.desired_tip_m,
            "actual_tip_m": self.actual_tip_m,
            "error_m": self.error_m,
            "task_error": first(&self.task_error, d),
            "q_rad": first(&self.q_rad, n),
            "qd_rad_s": first(&self.qd_rad_s, n),
            "tau_nm": first(&self.tau_nm, n),
            "kv_per_s": first(&self.kv_per_s, d),
            "kp_per_s2": first(&self.kp_per_s2, d),
            "qp_iterations": self.qp_iterations,
            "qp_status": self.qp_status,
            "active_bounds": self.active_bounds,
            "fallback": self.fallback,
            "compute_ns": self.compute_ns,
            "wakeup_lateness_ns": self.wakeup_lateness_ns,
            "overruns": self.overruns,
            "stale_states": self.stale_states,
            "cycles": self.cycles,
            "publish_time_ns": self.publish_time_ns,
        })
    }
    fn published_ns(&self) -> u64 {
        self.publish_time_ns
    }
}

/// `pointwise topic ...`.
pub fn run(command: &TopicCommand) -> CliResult {
    match command {
        TopicCommand::List { json } => list(*json),
        TopicCommand::Echo { topic, count } => match topic.topic {
            TopicName::JointState => echo::<JointState>(topic, *count),
            TopicName::TorqueCmd => echo::<TorqueCommand>(topic, *count),
            TopicName::Telemetry => echo::<Telemetry>(topic, *count),
        },
        TopicCommand::Hz {
            topic,
            window,
            reports,
            json,
        } => {
            let every = Duration::from_secs_f64(*window);
            match topic.topic {
                TopicName::JointState => hz::<JointState>(topic, every, *reports, *json),
                TopicName::TorqueCmd => hz::<TorqueCommand>(topic, every, *reports, *json),
                TopicName::Telemetry => hz::<Telemetry>(topic, every, *reports, *json),
            }
        }
    }
}

/// One row of `topic list`.
#[derive(Debug, serde::Serialize)]
struct TopicRow {
    service: String,
    message: &'static str,
    processes: Vec<String>,
}

fn list(as_json: bool) -> CliResult {
    let mut rows = Vec::new();
    for r in list_robots()? {
        let names = ServiceNames::new(&r.prefix, &r.robot);
        for (service, message, nodes) in [
            (names.joint_state, JointState::TYPE_NAME, &r.state_nodes),
            (names.torque_cmd, TorqueCommand::TYPE_NAME, &r.command_nodes),
            (names.telemetry, Telemetry::TYPE_NAME, &r.telemetry_nodes),
        ] {
            if !nodes.is_empty() {
                rows.push(TopicRow {
                    service,
                    message,
                    processes: nodes
                        .iter()
                        .map(|n| format!("{}:{}", n.name, n.pid))
                        .collect(),
                });
            }
        }
    }
    if as_json {
        outln!("{}", serde_json::to_string(&rows)?)?;
        return Ok(());
    }
    if rows.is_empty() {
        outln!("no robot is running on this machine")?;
        return Ok(());
    }
    let width = |f: &dyn Fn(&TopicRow) -> usize, head: &str| {
        rows.iter().map(f).max().unwrap_or(0).max(head.len())
    };
    let ws = width(&|r| r.service.len(), "SERVICE");
    let wm = width(&|r| r.message.len(), "MESSAGE");
    outln!("{:<ws$}  {:<wm$}  PROCESSES", "SERVICE", "MESSAGE")?;
    for r in &rows {
        outln!(
            "{:<ws$}  {:<wm$}  {}",
            r.service,
            r.message,
            r.processes.join(",")
        )?;
    }
    Ok(())
}

/// Opens an observer of `args`' topic, its robot's prefix found by
/// discovery when not given.
fn observe<T: Decoded>(
    args: &TopicArgs,
) -> Result<(Observer<T>, String), Box<dyn std::error::Error>> {
    let prefix = discover_prefix(&args.robot, args.prefix.as_deref())?;
    let names = ServiceNames::new(&prefix, &args.robot);
    let service = T::service_name(&names).to_owned();
    let observer = Observer::<T>::open(&names, TOPIC_NODE, OBSERVER_BUFFER)
        .map_err(|e| format!("cannot observe {service}: {e}"))?;
    Ok((observer, service))
}

/// Waits for the first message of `observer` (up to `timeout_s`), passing
/// every message queued by then to `f`; an error naming `service` if none came.
fn first_messages<T: Decoded>(
    observer: &mut Observer<T>,
    service: &str,
    timeout_s: f64,
    f: impl FnMut(&T),
) -> CliResult {
    let n = observer.wait_drain(Duration::from_secs_f64(timeout_s), f)?;
    if n == 0 {
        return Err(format!(
            "no message on {service} within {timeout_s} s (is the robot running?)"
        )
        .into());
    }
    Ok(())
}

fn echo<T: Decoded>(args: &TopicArgs, count: Option<u64>) -> CliResult {
    let (mut observer, service) = observe::<T>(args)?;
    pointwise::daemon::install_signal_handlers();
    let wanted = |printed: u64| count.is_none_or(|c| printed < c);
    let (mut printed, mut lines, mut waited) = (0u64, Vec::<String>::new(), false);
    loop {
        let mut take = |m: &T| {
            if wanted(printed) {
                lines.push(m.to_json().to_string());
                printed += 1;
            }
        };
        if waited {
            observer.wait_drain(Duration::from_millis(100), &mut take)?;
        } else {
            first_messages(&mut observer, &service, args.timeout, &mut take)?;
            waited = true;
        }
        for line in lines.drain(..) {
            outln!("{line}")?;
        }
        if !wanted(printed) || pointwise::daemon::stop_requested() {
            return Ok(());
        }
    }
}

/// The rate and jitter of one window of publish times.
#[derive(Debug, PartialEq, serde::Serialize)]
struct RateReport {
    /// Messages received in the window (count).
    messages: usize,
    /// (messages − 1) over the span of their publish times (Hz).
    rate_hz: f64,
    /// Mean interval between consecutive publish times (ms).
    period_mean_ms: f64,
    /// Shortest interval (ms).
    period_min_ms: f64,
    /// Longest interval (ms).
    period_max_ms: f64,
    /// Standard deviation of the intervals (ms): the jitter.
    period_std_dev_ms: f64,
}

impl RateReport {
    /// The report of publish times `stamps_ns` (in arrival order), `None`
    /// with fewer than two.
    fn of(stamps_ns: &[u64]) -> Option<Self> {
        if stamps_ns.len() < 2 {
            return None;
        }
        let gaps: Vec<f64> = stamps_ns
            .windows(2)
            .map(|w| w[1].saturating_sub(w[0]) as f64 * 1e-6)
            .collect();
        let n = gaps.len() as f64;
        let mean = gaps.iter().sum::<f64>() / n;
        let var = gaps.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / n;
        let span_s = stamps_ns[stamps_ns.len() - 1].saturating_sub(stamps_ns[0]) as f64 * 1e-9;
        Some(Self {
            messages: stamps_ns.len(),
            rate_hz: if span_s > 0.0 {
                n / span_s
            } else {
                f64::INFINITY
            },
            period_mean_ms: mean,
            period_min_ms: gaps.iter().copied().fold(f64::INFINITY, f64::min),
            period_max_ms: gaps.iter().copied().fold(0.0, f64::max),
            period_std_dev_ms: var.sqrt(),
        })
    }
}

fn hz<T: Decoded>(
    args: &TopicArgs,
    window: Duration,
    reports: Option<u64>,
    as_json: bool,
) -> CliResult {
    let (mut observer, service) = observe::<T>(args)?;
    pointwise::daemon::install_signal_handlers();
    let mut stamps: Vec<u64> = Vec::new();
    first_messages(&mut observer, &service, args.timeout, |m| {
        stamps.push(m.published_ns())
    })?;
    let mut done = 0u64;
    while reports.is_none_or(|k| done < k) {
        let start = Instant::now();
        while start.elapsed() < window && !pointwise::daemon::stop_requested() {
            observer.wait_drain(Duration::from_millis(10), |m| stamps.push(m.published_ns()))?;
        }
        match RateReport::of(&stamps) {
            Some(r) if as_json => outln!("{}", serde_json::to_string(&r)?)?,
            Some(r) => outln!(
                "{service}: {:.1} Hz over {} messages; period mean {:.3} ms, min {:.3}, max {:.3}, std dev {:.3}",
                r.rate_hz,
                r.messages,
                r.period_mean_ms,
                r.period_min_ms,
                r.period_max_ms,
                r.period_std_dev_ms
            )?,
            None if as_json => outln!("{}", json!({ "messages": stamps.len() }))?,
            None => outln!("{service}: {} messages in the window", stamps.len())?,
        }
        done += 1;
        if pointwise::daemon::stop_requested() {
            break;
        }
        // The next window starts from this window's last message.
        let last = stamps.last().copied();
        stamps.clear();
        stamps.extend(last);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rate_report_measures_the_intervals_of_the_publish_times() {
        let r = RateReport::of(&[0, 1_000_000, 2_000_000, 4_000_000]).unwrap();
        assert_eq!(r.messages, 4);
        assert!((r.rate_hz - 750.0).abs() < 1e-9, "{r:?}");
        assert!((r.period_mean_ms - 4.0 / 3.0).abs() < 1e-12);
        assert_eq!((r.period_min_ms, r.period_max_ms), (1.0, 2.0));
        let var: f64 = [1.0f64, 1.0, 2.0]
            .iter()
            .map(|g| (g - 4.0 / 3.0).powi(2))
            .sum::<f64>()
            / 3.0;
        assert!((r.period_std_dev_ms - var.sqrt()).abs() < 1e-12);
        assert_eq!(RateReport::of(&[5]), None);
    }
}
