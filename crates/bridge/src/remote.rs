//! The remote tools: what another host does with a bridge's keys.
//!
//! * [`Inbound`]: a Zenoh subscriber that checks each sample's type name,
//!   size and layout version ([`frame::decode`]) and hands out the driver's
//!   message values; a sample of another layout is refused, counted per
//!   robot and topic, and logged once per key and reason.
//! * [`status`]: every robot of every host that a bridge reports, with the
//!   rate, the last sequence and the fault bits by name.
//! * [`record`]: one robot of a fleet into MCAP through the recorder crate's
//!   [`Recording`], with the link's gaps marked on its log channel.

use crate::forward::STATUS_TYPE_NAME;
use crate::frame::{self, BridgeStatus, Forwarded, Refusal, TopicCounts, STATUS_TOPIC};
use crate::link::LinkError;
use pointwise_driver::config::ClockMode;
use pointwise_driver::ipc::{fault, JointState, Telemetry, TorqueCommand};
use pointwise_recorder::clock::{unix_now_ns, TimeBase};
use pointwise_recorder::{Outputs, RecordError, RecordTarget, RecorderStats, Recording};
use serde::Serialize;
use std::collections::{BTreeMap, HashSet};
use std::fmt;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

/// Samples a remote tool's subscriber queues before Zenoh waits for it
/// (about 20 s of one robot's three topics at 1 kHz).
pub const INBOUND_QUEUE: usize = 1 << 16;

/// One accepted sample.
#[derive(Debug, Clone)]
pub enum Received {
    /// A joint state.
    JointState(JointState),
    /// A torque command.
    TorqueCmd(TorqueCommand),
    /// A telemetry record (boxed: 560 bytes against the others' 168 at most).
    Telemetry(Box<Telemetry>),
    /// A bridge's status.
    Status(BridgeStatus),
}

/// A subscriber of bridge keys that refuses foreign layouts.
pub struct Inbound {
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    refused: BTreeMap<(String, String), TopicCounts>,
    logged: HashSet<(String, String)>,
}

fn decode_as<T: Forwarded>(sample: &Sample) -> Result<T, Refusal> {
    let name = sample.attachment().map(|a| a.to_bytes());
    frame::decode::<T>(name.as_deref(), &sample.payload().to_bytes())
}

impl Inbound {
    /// Subscribes to `key_expr` (e.g. `pointwise/*/*/*`).
    pub fn open(session: &Session, key_expr: &str) -> Result<Self, LinkError> {
        let subscriber = session
            .declare_subscriber(key_expr.to_owned())
            .with(FifoChannel::new(INBOUND_QUEUE))
            .wait()
            .map_err(|e| LinkError::Declare {
                key: key_expr.to_owned(),
                reason: e.to_string(),
            })?;
        Ok(Self {
            subscriber,
            refused: BTreeMap::new(),
            logged: HashSet::new(),
        })
    }

    /// The next accepted sample as `(host, robot, value)`, waiting up to
    /// `timeout`; `None` when none came (refused ones are counted and
    /// skipped).
    pub fn recv(&mut self, timeout: Duration) -> Option<(String, String, Received)> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let sample = match self.subscriber.recv_timeout(left) {
                Ok(Some(s)) => s,
                _ => return None,
            };
            let key = sample.key_expr().as_str().to_owned();
            let Some((host, robot, topic)) = frame::split_key(&key) else {
                continue;
            };
            let (host, robot) = (host.to_owned(), robot.to_owned());
            let value = match topic {
                JointState::TOPIC => decode_as(&sample).map(Received::JointState),
                TorqueCommand::TOPIC => decode_as(&sample).map(Received::TorqueCmd),
                Telemetry::TOPIC => decode_as(&sample).map(|t| Received::Telemetry(Box::new(t))),
                STATUS_TOPIC => {
                    let is_status = sample
                        .attachment()
                        .is_some_and(|a| a.to_bytes().as_ref() == STATUS_TYPE_NAME.as_bytes());
                    match serde_json::from_slice::<BridgeStatus>(&sample.payload().to_bytes()) {
                        Ok(s) if is_status => Ok(Received::Status(s)),
                        _ => continue,
                    }
                }
                _ => continue,
            };
            match value {
                Ok(v) => return Some((host, robot, v)),
                Err(refusal) => {
                    let counts = self.refused.entry((host, robot)).or_default();
                    if let Some(c) = counts.of_mut(topic) {
                        *c += 1;
                    }
                    let reason = refusal.to_string();
                    if self.logged.insert((key.clone(), reason.clone())) {
                        tracing::warn!("refused a sample on {key}: {reason}");
                    }
                }
            }
        }
    }

    /// Samples refused so far, per `(host, robot)` and topic.
    pub fn refused(&self) -> &BTreeMap<(String, String), TopicCounts> {
        &self.refused
    }
}

/// What `status` knows of one robot.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RemoteRobot {
    /// The bridge's host.
    pub host: String,
    /// The robot.
    pub robot: String,
    /// Its iceoryx2 prefix on its host (from the bridge's status).
    pub prefix: Option<String>,
    /// The controller's rate from the telemetry sequences and stamps seen (Hz).
    pub rate_hz: Option<f64>,
    /// Sequence of the last telemetry record seen.
    pub last_sequence: Option<u64>,
    /// Sequence of the last joint state seen.
    pub last_state_sequence: Option<u64>,
    /// Fault bits of the last telemetry record, by name.
    pub faults: Vec<&'static str>,
    /// Samples received in the window (count).
    pub received: u64,
    /// Samples refused in the window for another layout (count).
    pub refused: u64,
    /// The bridge's own counts (its last status).
    pub bridge: Option<BridgeStatus>,
    #[serde(skip)]
    first_telemetry: Option<(u64, u64)>,
    #[serde(skip)]
    last_telemetry: Option<(u64, u64)>,
}

/// The names of the fault bits set in `flags` (`fault::NAMES`).
pub fn fault_names(flags: u32) -> Vec<&'static str> {
    fault::NAMES
        .iter()
        .filter(|(bit, _)| flags & bit != 0)
        .map(|(_, name)| *name)
        .collect()
}

impl RemoteRobot {
    fn see(&mut self, value: &Received) {
        self.received += 1;
        match value {
            Received::Telemetry(t) => {
                let at = (t.sequence, t.publish_time_ns);
                self.first_telemetry.get_or_insert(at);
                self.last_telemetry = Some(at);
                self.last_sequence = Some(t.sequence);
                self.faults = fault_names(t.fault_flags);
                if let (Some((s0, t0)), Some((s1, t1))) =
                    (self.first_telemetry, self.last_telemetry)
                {
                    if s1 > s0 && t1 > t0 {
                        self.rate_hz = Some((s1 - s0) as f64 / ((t1 - t0) as f64 * 1e-9));
                    }
                }
            }
            Received::JointState(s) => self.last_state_sequence = Some(s.sequence),
            Received::TorqueCmd(_) => {}
            Received::Status(s) => {
                self.prefix = Some(s.prefix.clone());
                self.bridge = Some(s.clone());
            }
        }
    }
}

/// Listens for `window` and returns every robot heard of, sorted by host
/// and robot.
pub fn status(session: &Session, window: Duration) -> Result<Vec<RemoteRobot>, LinkError> {
    let mut inbound = Inbound::open(session, &frame::key("*", "*", "*"))?;
    let mut robots: BTreeMap<(String, String), RemoteRobot> = BTreeMap::new();
    let end = Instant::now() + window;
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        let Some((host, robot, value)) = inbound.recv(left) else {
            continue;
        };
        robots
            .entry((host.clone(), robot.clone()))
            .or_insert_with(|| RemoteRobot {
                host,
                robot,
                ..RemoteRobot::default()
            })
            .see(&value);
    }
    for ((host, robot), counts) in inbound.refused() {
        robots
            .entry((host.clone(), robot.clone()))
            .or_insert_with(|| RemoteRobot {
                host: host.clone(),
                robot: robot.clone(),
                ..RemoteRobot::default()
            })
            .refused = counts.total();
    }
    Ok(robots.into_values().collect())
}

/// The table `pointwise status --zenoh` prints.
pub fn status_table(robots: &[RemoteRobot]) -> String {
    let mut rows = vec![[
        "HOST",
        "ROBOT",
        "PREFIX",
        "RATE_HZ",
        "LAST_SEQ",
        "FAULTS",
        "FORWARDED",
        "DROPPED",
        "REFUSED",
        "CONTROL",
    ]
    .map(String::from)];
    let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    for r in robots {
        rows.push([
            r.host.clone(),
            r.robot.clone(),
            opt(r
                .prefix
                .clone()
                .map(|p| if p.is_empty() { "\"\"".into() } else { p })),
            opt(r.rate_hz.map(|h| format!("{h:.1}"))),
            opt(r.last_sequence.map(|s| s.to_string())),
            if r.faults.is_empty() {
                "-".into()
            } else {
                r.faults.join(",")
            },
            opt(r.bridge.as_ref().map(|b| b.forwarded.total().to_string())),
            opt(r.bridge.as_ref().map(|b| b.dropped.total().to_string())),
            r.refused.to_string(),
            opt(r
                .bridge
                .as_ref()
                .map(|b| if b.control { "yes" } else { "no" }.into())),
        ]);
    }
    let widths: Vec<usize> = (0..rows[0].len())
        .map(|i| rows.iter().map(|r| r[i].len()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for row in rows {
        let cells: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    out
}

/// How to record a remote robot.
#[derive(Debug, Clone)]
pub struct RemoteRecordOptions {
    /// The bridge's host name.
    pub host: String,
    /// The robot (default: the scenario's `[robot] name`).
    pub robot: String,
    /// The MCAP file (replaced if it exists).
    pub out: PathBuf,
    /// Stop after this long; `None`: at SIGINT/SIGTERM.
    pub duration: Option<Duration>,
    /// Close a chunk and flush the file this often.
    pub flush_interval: Duration,
    /// A link silent this long, then heard again, is marked as a gap.
    pub gap_after: Duration,
    /// Give up when no bridge status came within this long.
    pub wait_for_bridge: Duration,
    /// Created (empty) once the bridge's first status arrived: from then on
    /// the bridge knows this subscriber and every forwarded message reaches it.
    pub ready_file: Option<PathBuf>,
    /// The endpoints, for the run metadata.
    pub endpoints: Vec<String>,
}

/// A remote recorder failure.
#[derive(Debug)]
pub enum RemoteRecordError {
    /// The Zenoh side.
    Link(LinkError),
    /// The recording.
    Record(RecordError),
    /// No bridge reported the robot in time.
    NoBridge {
        /// The key listened to.
        key: String,
        /// How long (s).
        waited_s: f64,
    },
}

impl fmt::Display for RemoteRecordError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Link(e) => write!(f, "{e}"),
            Self::Record(e) => write!(f, "{e}"),
            Self::NoBridge { key, waited_s } => write!(
                f,
                "no bridge reported {key} within {waited_s:.1} s (is pointwise-bridge running there, with this robot, and reachable?)"
            ),
        }
    }
}

impl std::error::Error for RemoteRecordError {}

impl From<RecordError> for RemoteRecordError {
    fn from(e: RecordError) -> Self {
        Self::Record(e)
    }
}
impl From<LinkError> for RemoteRecordError {
    fn from(e: LinkError) -> Self {
        Self::Link(e)
    }
}

/// What a remote recording saw of its link.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LinkStats {
    /// Gaps marked (count).
    pub gaps: u64,
    /// Samples refused for another layout (count).
    pub refused: u64,
    /// The recorder's own statistics.
    pub recorder: RecorderStats,
}

/// The gap tracker of one topic: silences and sequence jumps.
#[derive(Debug, Default)]
struct GapWatch {
    last_sequence: Option<u64>,
}

impl GapWatch {
    /// A text when `sequence` skips some after the last one.
    fn skipped(&mut self, topic: &str, sequence: u64) -> Option<String> {
        let text = match self.last_sequence {
            Some(last) if sequence > last + 1 => Some(format!(
                "link gap: {topic} sequences {}..={} missing ({} messages)",
                last + 1,
                sequence - 1,
                sequence - last - 1
            )),
            _ => None,
        };
        self.last_sequence = Some(sequence);
        text
    }
}

/// Records `options.robot` of `options.host` through `session` until
/// SIGINT/SIGTERM (install the handlers first) or the duration. `target` is
/// the robot's scenario, SCARA or URDF arm (its clock and its view in 3-D,
/// as [`RecordTarget::load`] reads it for the local recorder).
pub fn record(
    session: &Session,
    target: &RecordTarget,
    options: &RemoteRecordOptions,
) -> Result<LinkStats, RemoteRecordError> {
    let key = frame::key(&options.host, &options.robot, "*");
    let mut inbound = Inbound::open(session, &key)?;
    let stop = || pointwise_driver::signals::stop_requested();

    // The bridge's status first: its clock offset, and the proof that it
    // routes to this subscriber. Data before it is kept in order.
    let mut early: Vec<Received> = Vec::new();
    let started = Instant::now();
    let status = loop {
        if stop() || started.elapsed() >= options.wait_for_bridge {
            return Err(RemoteRecordError::NoBridge {
                key,
                waited_s: started.elapsed().as_secs_f64(),
            });
        }
        match inbound.recv(Duration::from_millis(50)) {
            Some((_, _, Received::Status(s))) => break s,
            Some((_, _, other)) => early.push(other),
            None => {}
        }
    };
    let time = match target.ipc.clock {
        ClockMode::Realtime => TimeBase::Realtime {
            unix_minus_monotonic_ns: status.unix_minus_monotonic_ns,
        },
        ClockMode::Lockstep => TimeBase::Lockstep {
            start_unix_ns: None,
        },
    };
    let mut run = BTreeMap::new();
    run.insert("robot".into(), options.robot.clone());
    run.insert("host".into(), options.host.clone());
    run.insert("link".into(), "zenoh".into());
    run.insert("zenoh_key".into(), key.clone());
    run.insert("zenoh_endpoints".into(), options.endpoints.join(" "));
    run.insert("ipc_prefix".into(), status.prefix.clone());
    run.insert("clock".into(), target.ipc.clock.name().into());
    run.insert(
        "clock_domain".into(),
        "CLOCK_MONOTONIC of the bridge's host".into(),
    );
    run.insert(
        "unix_minus_monotonic_ns".into(),
        status.unix_minus_monotonic_ns.to_string(),
    );
    run.insert(
        "bridge_layout_version".into(),
        status.layout_version.to_string(),
    );
    run.insert("recorder_pid".into(), std::process::id().to_string());
    run.insert(
        "pointwise_version".into(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    if let Some(toml) = &target.config_toml {
        run.insert("config_toml".into(), toml.clone());
    }
    let outputs = Outputs {
        file: Some(options.out.clone()),
        live: None,
        transform_interval: None,
    };
    let mut rec = Recording::create(&options.robot, &outputs, target.view.clone(), time, run)?;
    if let Some(ready) = &options.ready_file {
        std::fs::write(ready, b"").map_err(|source| RecordError::Io {
            path: ready.clone(),
            source,
        })?;
    }

    let mut stats = LinkStats::default();
    let mut watches: [GapWatch; 3] = Default::default();
    let mut last_data: Option<Instant> = None;
    let mut write = |rec: &mut Recording,
                     value: Received,
                     stats: &mut LinkStats,
                     last_data: &mut Option<Instant>|
     -> Result<(), RecordError> {
        let now = unix_now_ns();
        let (topic, sequence, watch) = match &value {
            Received::JointState(m) => (JointState::TOPIC, m.sequence, 0),
            Received::TorqueCmd(m) => (TorqueCommand::TOPIC, m.sequence, 1),
            Received::Telemetry(m) => (Telemetry::TOPIC, m.sequence, 2),
            Received::Status(_) => return Ok(()),
        };
        if let Some(at) = *last_data {
            let silent = at.elapsed();
            if silent >= options.gap_after {
                stats.gaps += 1;
                rec.mark_gap(
                    "link",
                    format!("link gap: no message for {:.3} s", silent.as_secs_f64()),
                    now,
                )?;
            }
        }
        *last_data = Some(Instant::now());
        if let Some(text) = watches[watch].skipped(topic, sequence) {
            stats.gaps += 1;
            rec.mark_gap("link", text, now)?;
        }
        match value {
            Received::JointState(m) => rec.joint_state(&m, now),
            Received::TorqueCmd(m) => rec.torque_command(&m, now),
            Received::Telemetry(m) => rec.telemetry(&m, now),
            Received::Status(_) => Ok(()),
        }
    };
    for value in early {
        write(&mut rec, value, &mut stats, &mut last_data)?;
    }
    let start = Instant::now();
    let mut last_flush = start;
    loop {
        let stopping = stop() || options.duration.is_some_and(|d| start.elapsed() >= d);
        if let Some((_, _, value)) =
            inbound.recv(Duration::from_millis(if stopping { 0 } else { 5 }))
        {
            write(&mut rec, value, &mut stats, &mut last_data)?;
        } else if stopping {
            break;
        }
        if last_flush.elapsed() >= options.flush_interval {
            rec.flush()?;
            last_flush = Instant::now();
        }
    }
    stats.refused = inbound.refused().values().map(TopicCounts::total).sum();
    let s = rec.stats_mut();
    s.duration_s = start.elapsed().as_secs_f64();
    s.stop_reason = Some(if stop() {
        pointwise_recorder::RecorderStop::Signal
    } else {
        pointwise_recorder::RecorderStop::Duration
    });
    stats.recorder = rec.finish()?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_bits_are_named_from_the_drivers_table() {
        assert!(fault_names(0).is_empty());
        assert_eq!(
            fault_names(fault::OVERRUN | fault::TRACKING_LOST),
            ["OVERRUN", "TRACKING_LOST"]
        );
    }

    #[test]
    fn a_sequence_jump_is_a_gap_and_a_resend_is_not() {
        let mut w = GapWatch::default();
        assert_eq!(w.skipped("telemetry", 1), None);
        assert_eq!(w.skipped("telemetry", 2), None);
        assert_eq!(w.skipped("telemetry", 2), None);
        let gap = w.skipped("telemetry", 6).unwrap();
        assert!(gap.contains("3..=5") && gap.contains("3 messages"), "{gap}");
    }
}
