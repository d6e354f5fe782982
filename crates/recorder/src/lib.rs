//! The pointwise recorder: a passive process that subscribes to a robot's
//! joint states, torque commands and telemetry and hands them to the
//! Foxglove SDK, which writes them to an MCAP file, serves them live over
//! Foxglove's WebSocket protocol, or both. It also replays recordings
//! ([`replay`]). Its own binary, `pointwise-recorder`, keeps the SDK (and
//! tokio, which its server needs) out of the controller and plant binaries;
//! `pointwise record`, `pointwise replay` and `pointwise launch --record /
//! --foxglove` run it.
//!
//! ## What a recording holds
//! | channel                          | schema                    | one message per      |
//! |----------------------------------|---------------------------|----------------------|
//! | `/pointwise/<robot>/joint_state` | `pointwise.JointState`    | joint state          |
//! | `/pointwise/<robot>/torque_cmd`  | `pointwise.TorqueCommand` | torque command       |
//! | `/pointwise/<robot>/telemetry`   | `pointwise.Telemetry`     | control cycle        |
//! | `/pointwise/<robot>/transforms`  | `foxglove.FrameTransforms`| control cycle (or `--transform-hz`) |
//! | `/pointwise/<robot>/tip/actual`  | `foxglove.PoseInFrame`    | control cycle        |
//! | `/pointwise/<robot>/tip/desired` | `foxglove.PoseInFrame`    | control cycle        |
//! | `/pointwise/<robot>/scene`       | `foxglove.SceneUpdate`    | first cycle, then 1/s|
//! | `/pointwise/<robot>/model`       | `foxglove.SceneUpdate`    | first cycle (live: and each viewer that subscribes) |
//! | `/pointwise/<robot>/log`         | `foxglove.Log`            | change of a bit set  |
//!
//! The `pointwise.*` channels are JSON with JSON Schemas derived from the
//! types ([`messages`]); the `foxglove.*` ones are the SDK's protobuf
//! messages with their descriptors ([`scene`]). Log and publish times are
//! Unix-epoch ns ([`clock`]).
//!
//! ## It never slows the loop
//! The recorder only subscribes (buffer [`DEFAULT_BUFFER`] messages per topic,
//! safe overflow): publishing never waits for it. When it falls behind, the
//! oldest queued messages are overwritten; it notices the gaps in each topic's
//! sequence numbers, counts them as dropped, warns on stderr (at most once per
//! second) and writes the counts into the final `pointwise.recorder` metadata
//! record. Messages lost before the first one received are counted only when
//! the recorder knows it started before the publishers (`--from-start`, which
//! `launch --record` passes); a recorder attached mid-run cannot tell.
//!
//! ## Stopping and crashing
//! On SIGINT/SIGTERM (or at `--duration`) it drains what is queued, writes the
//! statistics, the summary section and the footer. The file changes only at
//! flushes: every flush interval (default 100 ms) it closes the current chunk
//! and writes the complete chunks since the last flush followed by a
//! provisional footer ([`file`]). So after SIGKILL or a crash the file is a
//! complete MCAP file, only without a summary section, holding the header, the
//! schemas, the channels and every message up to the last flush: standard
//! readers (the mcap crate's `MessageStream`, Python's `mcap` reader, indexed
//! or not) read it to the end without an error; `mcap recover` adds an index.
//!
//! ## A full disk
//! A flush that does not fit is undone: the file is cut back to the last
//! flush that fit, still complete, and the recorder stops with one line
//! saying the disk is full and how much the file holds
//! ([`RecordError::DiskFull`]).

#![warn(missing_docs)]

pub mod clock;
pub mod file;
pub mod messages;
pub mod replay;
pub mod scene;
pub mod sink;
pub mod view;

pub use sink::{Outputs, Recording, Topics};
pub use view::{ArmView, RecordTarget};

use pointwise_driver::ipc::{CycleError, IpcError, Observer, ServiceNames, SetupError, Topic};
use pointwise_driver::signals::stop_requested;
use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Whether `e` says the filesystem is full (ENOSPC) or the quota used up
/// (EDQUOT).
pub fn is_disk_full(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::ENOSPC) | Some(libc::EDQUOT))
}

/// Subscriber buffer per topic (messages): the services' maximum, about 4 s
/// of a 1 kHz loop.
pub const DEFAULT_BUFFER: usize = pointwise_driver::ipc::services::MAX_OBSERVER_BUFFER;
/// Default interval between flushes (closed chunk + file flush).
pub const DEFAULT_FLUSH_INTERVAL: Duration = Duration::from_millis(100);
/// Sleep between two drains of the subscribers.
pub const POLL_INTERVAL: Duration = Duration::from_millis(1);
/// Shortest interval between two "fell behind" warnings.
const WARN_INTERVAL: Duration = Duration::from_secs(1);

/// A recorder failure.
#[derive(Debug)]
pub enum RecordError {
    /// The output file could not be created or written.
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The Foxglove SDK's MCAP writer failed.
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: foxglove::FoxgloveError,
    },
    /// The live server could not start (e.g. the address is in use).
    Live {
        /// The address asked for.
        addr: std::net::SocketAddr,
        /// The cause.
        source: foxglove::FoxgloveError,
    },
    /// The scenario does not describe an arm and a path to draw.
    Scenario(String),
    /// The disk filled up. The file keeps what it held after the last flush
    /// that fit, as a complete MCAP file without a summary section.
    DiskFull {
        /// The file.
        path: PathBuf,
        /// What the file still holds; `None` when not even its header fit
        /// (the file was removed).
        flushed: Option<Flushed>,
    },
    /// Subscribing or receiving failed.
    Ipc(IpcError),
}

/// What a recording's file holds after a flush.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Flushed {
    /// MCAP messages in the file, including the derived tip poses (count).
    pub messages: u64,
    /// Log time from the first to the last of them (s).
    pub span_s: f64,
}

impl fmt::Display for RecordError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "cannot write {}: {source}", path.display()),
            Self::Write { path, source } => {
                write!(f, "cannot write MCAP {}: {source}", path.display())
            }
            Self::Live { addr, source } => {
                write!(f, "cannot serve Foxglove live on {addr}: {source}")
            }
            Self::Scenario(e) => write!(f, "{e}"),
            Self::DiskFull {
                path,
                flushed: None,
            } => write!(f, "disk full: {} not written", path.display()),
            Self::DiskFull {
                path,
                flushed: Some(held),
            } => write!(
                f,
                "disk full: {} is incomplete: it holds the first {} messages ({:.3} s of recording, up to the last flush that fit) and nothing after",
                path.display(),
                held.messages,
                held.span_s
            ),
            Self::Ipc(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RecordError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Write { source, .. } | Self::Live { source, .. } => Some(source),
            Self::Scenario(_) => None,
            Self::DiskFull { .. } => None,
            Self::Ipc(e) => Some(e),
        }
    }
}

impl From<IpcError> for RecordError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

impl From<SetupError> for RecordError {
    fn from(e: SetupError) -> Self {
        Self::Ipc(e.into())
    }
}

impl From<CycleError> for RecordError {
    fn from(e: CycleError) -> Self {
        Self::Ipc(e.into())
    }
}

/// What the recorder saw of one topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ChannelStats {
    /// Messages received and written (count).
    pub received: u64,
    /// Messages lost to the recorder: sequence numbers skipped between two
    /// received messages (count).
    pub dropped: u64,
    /// Messages received again with the same sequence (the plant re-sends an
    /// unanswered state) (count).
    pub resent: u64,
    /// Times the sequence went backwards: the publisher restarted (count).
    pub restarts: u64,
    /// Messages refused for a foreign layout version (count).
    pub refused: u64,
    /// Sequence of the first message received.
    pub first_sequence: Option<u64>,
    /// Sequence the publisher starts with, when the recorder is known to have
    /// subscribed before it (`launch --record`): a first message above it
    /// counts the difference as dropped.
    pub expected_first: Option<u64>,
    /// Sequence of the last message received.
    pub last_sequence: Option<u64>,
}

/// Statistics of one recording.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RecorderStats {
    /// Joint-state topic.
    pub joint_state: ChannelStats,
    /// Torque-command topic.
    pub torque_cmd: ChannelStats,
    /// Telemetry topic.
    pub telemetry: ChannelStats,
    /// MCAP messages written, including the derived tip poses (count).
    pub messages_written: u64,
    /// Flushes (closed chunks written to the file) (count).
    pub flushes: u64,
    /// Wall time from the first subscription to the end (s).
    pub duration_s: f64,
    /// Time spent receiving, encoding and writing, i.e. not sleeping (s).
    pub busy_s: f64,
    /// Why the recording ended; `None` while it runs.
    pub stop_reason: Option<RecorderStop>,
}

/// Why a recording ended, as its metadata names it (`stop_reason`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum RecorderStop {
    /// SIGINT or SIGTERM (`signal`).
    #[serde(rename = "signal")]
    Signal,
    /// `--duration` elapsed (`duration`).
    #[serde(rename = "duration")]
    Duration,
    /// The parent process exited (`--stop-with-parent`; `parent exited`).
    #[serde(rename = "parent exited")]
    ParentExited,
}

impl RecorderStop {
    /// The name the metadata and the log use, as serde writes it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Signal => "signal",
            Self::Duration => "duration",
            Self::ParentExited => "parent exited",
        }
    }
}

impl RecorderStats {
    /// Messages received on the three topics (count).
    pub fn received(&self) -> u64 {
        self.joint_state.received + self.torque_cmd.received + self.telemetry.received
    }

    /// Messages dropped on the three topics (count).
    pub fn dropped(&self) -> u64 {
        self.joint_state.dropped + self.torque_cmd.dropped + self.telemetry.dropped
    }

    /// The statistics as MCAP metadata (string to string).
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        for (name, c) in [
            ("joint_state", &self.joint_state),
            ("torque_cmd", &self.torque_cmd),
            ("telemetry", &self.telemetry),
        ] {
            m.insert(format!("{name}.received"), c.received.to_string());
            m.insert(format!("{name}.dropped"), c.dropped.to_string());
            m.insert(format!("{name}.resent"), c.resent.to_string());
            m.insert(format!("{name}.restarts"), c.restarts.to_string());
            m.insert(format!("{name}.refused"), c.refused.to_string());
            let seq = |s: Option<u64>| s.map_or_else(String::new, |s| s.to_string());
            m.insert(format!("{name}.first_sequence"), seq(c.first_sequence));
            m.insert(format!("{name}.last_sequence"), seq(c.last_sequence));
        }
        m.insert("dropped".into(), self.dropped().to_string());
        m.insert("messages_written".into(), self.messages_written.to_string());
        m.insert("flushes".into(), self.flushes.to_string());
        m.insert("duration_s".into(), format!("{}", self.duration_s));
        m.insert("busy_s".into(), format!("{}", self.busy_s));
        m.insert(
            "stop_reason".into(),
            self.stop_reason.map_or("", RecorderStop::name).into(),
        );
        m
    }

    /// One line for stderr.
    pub fn line(&self) -> String {
        let rate = if self.duration_s > 0.0 {
            self.received() as f64 / self.duration_s
        } else {
            0.0
        };
        format!(
            "recorded {} messages in {:.2} s ({:.0}/s, busy {:.1} %): joint_state {}, torque_cmd {}, telemetry {}; dropped {} (joint_state {}, torque_cmd {}, telemetry {})",
            self.received(),
            self.duration_s,
            rate,
            if self.duration_s > 0.0 { 100.0 * self.busy_s / self.duration_s } else { 0.0 },
            self.joint_state.received,
            self.torque_cmd.received,
            self.telemetry.received,
            self.dropped(),
            self.joint_state.dropped,
            self.torque_cmd.dropped,
            self.telemetry.dropped,
        )
    }
}

/// How to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The MCAP file to write; `None`: live only.
    pub out: Option<PathBuf>,
    /// Stop after this long (wall time); `None`: until SIGINT/SIGTERM.
    pub duration: Option<Duration>,
    /// Interval between flushes.
    pub flush_interval: Duration,
    /// Subscriber buffer per topic (messages, `1..=DEFAULT_BUFFER`).
    pub buffer: usize,
    /// Created (empty) once every subscriber exists, so a launcher can start
    /// the daemons knowing that nothing they publish is missed.
    pub ready_file: Option<PathBuf>,
    /// Stop when the parent process exits (a launcher that died), so a
    /// recorder is never left running alone.
    pub stop_with_parent: bool,
    /// The publishers start after the recorder (see
    /// [`Recording::expect_from_start`]).
    pub from_start: bool,
    /// Also serve the channels live to Foxglove on this address.
    pub live: Option<std::net::SocketAddr>,
    /// Least interval between two frame-transform messages; `None`: every
    /// control cycle (see [`Outputs::transform_interval`]).
    pub transform_interval: Option<Duration>,
}

impl RecordOptions {
    /// Defaults for `out`: no duration limit, 100 ms flushes, full buffers,
    /// no live server.
    pub fn new(out: Option<PathBuf>) -> Self {
        Self {
            out,
            duration: None,
            flush_interval: DEFAULT_FLUSH_INTERVAL,
            buffer: DEFAULT_BUFFER,
            ready_file: None,
            stop_with_parent: false,
            from_start: false,
            live: None,
            transform_interval: None,
        }
    }
}

impl ChannelStats {
    /// Accounts for one received message with publisher sequence `sequence`:
    /// a jump forward counts the skipped sequences as dropped; the same
    /// sequence again is a re-send (the plant repeats an unanswered state); a
    /// jump back is a publisher restart. Before the first message, sequences
    /// below it count as dropped only when [`ChannelStats::expected_first`]
    /// is set (the recorder started before the publisher).
    pub fn observe(&mut self, sequence: u64) {
        self.received += 1;
        match self.last_sequence {
            None => {
                self.first_sequence = Some(sequence);
                if let Some(first) = self.expected_first {
                    self.dropped += sequence.saturating_sub(first);
                }
            }
            Some(last) if sequence > last => self.dropped += sequence - last - 1,
            Some(last) if sequence == last => self.resent += 1,
            Some(_) => self.restarts += 1,
        }
        self.last_sequence = Some(sequence);
    }
}

/// Drains `obs` into the recording; returns the count.
fn drain<T: Topic>(
    obs: &mut Observer<T>,
    rec: &mut Recording,
    write: fn(&mut Recording, &T, u64) -> Result<(), RecordError>,
) -> Result<usize, RecordError> {
    let mut failed = None;
    let n = obs.drain(|m| {
        if failed.is_none() {
            if let Err(e) = write(rec, m, clock::unix_now_ns()) {
                failed = Some(e);
            }
        }
    });
    // A foreign layout is counted by the observer and skipped.
    let n = n?;
    match failed {
        Some(e) => Err(e),
        None => Ok(n),
    }
}

/// Records the robot of `target` (its `[robot] name` and `[ipc] prefix`;
/// a SCARA or any URDF arm) until SIGINT/SIGTERM (install the handlers
/// first, e.g. [`pointwise_driver::signals::install_signal_handlers`]) or
/// `options.duration`. Returns the statistics, also written into the file.
pub fn run(target: &RecordTarget, options: &RecordOptions) -> Result<RecorderStats, RecordError> {
    let names = ServiceNames::new(&target.ipc.prefix, &target.robot);
    let node = |topic: &str| format!("pointwise-recorder-{}-{topic}", std::process::id());
    let mut js = Observer::open(&names, &node("js"), options.buffer)?;
    let mut tq = Observer::open(&names, &node("tq"), options.buffer)?;
    let mut tl = Observer::open(&names, &node("tl"), options.buffer)?;

    for line in &target.view.model_warnings {
        eprintln!("record: warning: {line}");
    }
    let time = clock::TimeBase::new(target.ipc.clock);
    let mut run = BTreeMap::new();
    run.insert("robot".into(), target.robot.clone());
    run.insert("ipc_prefix".into(), target.ipc.prefix.clone());
    run.insert("clock".into(), target.ipc.clock.name().into());
    run.insert("clock_domain".into(), "CLOCK_MONOTONIC".into());
    run.insert(
        "unix_minus_monotonic_ns".into(),
        match time {
            clock::TimeBase::Realtime {
                unix_minus_monotonic_ns,
            } => unix_minus_monotonic_ns,
            clock::TimeBase::Lockstep { .. } => clock::unix_minus_monotonic_ns(),
        }
        .to_string(),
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
        file: options.out.clone(),
        live: options.live,
        transform_interval: options.transform_interval,
    };
    let mut rec = Recording::create(&target.robot, &outputs, target.view.clone(), time, run)?;
    if let Some(port) = rec.live_port() {
        eprintln!(
            "record: serving Foxglove live on ws://{}:{port} (Foxglove: Open connection, Foxglove WebSocket)",
            options.live.map_or("127.0.0.1".into(), |a| a.ip().to_string())
        );
    }
    if options.from_start {
        rec.expect_from_start();
    }
    if let Some(ready) = &options.ready_file {
        std::fs::write(ready, b"").map_err(|source| RecordError::Io {
            path: ready.clone(),
            source,
        })?;
    }

    // SAFETY: getppid has no preconditions and cannot fail.
    let parent = unsafe { libc::getppid() };
    let orphaned = || options.stop_with_parent && unsafe { libc::getppid() } != parent;
    let start = Instant::now();
    let mut last_flush = start;
    let mut last_warn: Option<Instant> = None;
    let mut warned_dropped = 0;
    let mut busy = Duration::ZERO;
    let stop_reason = loop {
        let orphan = orphaned();
        let stopping = stop_requested() || orphan;
        let timed_out = options.duration.is_some_and(|d| start.elapsed() >= d);
        let t0 = Instant::now();
        // Drain until empty: one drain may leave what arrived meanwhile.
        loop {
            let n = drain(&mut js, &mut rec, Recording::joint_state)?
                + drain(&mut tq, &mut rec, Recording::torque_command)?
                + drain(&mut tl, &mut rec, Recording::telemetry)?;
            if n == 0 || !(stopping || timed_out) {
                break;
            }
        }
        if last_flush.elapsed() >= options.flush_interval {
            rec.flush()?;
            last_flush = Instant::now();
        }
        busy += t0.elapsed();
        let dropped = rec.stats().dropped();
        if dropped > warned_dropped && last_warn.is_none_or(|w| w.elapsed() >= WARN_INTERVAL) {
            let s = rec.stats();
            tracing::warn!(
                "recorder fell behind: {} messages dropped so far (joint_state {}, torque_cmd {}, telemetry {})",
                dropped,
                s.joint_state.dropped,
                s.torque_cmd.dropped,
                s.telemetry.dropped
            );
            warned_dropped = dropped;
            last_warn = Some(Instant::now());
        }
        if orphan {
            break RecorderStop::ParentExited;
        }
        if stopping {
            break RecorderStop::Signal;
        }
        if timed_out {
            break RecorderStop::Duration;
        }
        std::thread::sleep(POLL_INTERVAL);
    };
    let stats = rec.stats_mut();
    stats.joint_state.refused = js.refused_messages();
    stats.torque_cmd.refused = tq.refused_messages();
    stats.telemetry.refused = tl.refused_messages();
    stats.duration_s = start.elapsed().as_secs_f64();
    stats.busy_s = busy.as_secs_f64();
    stats.stop_reason = Some(stop_reason);
    rec.finish()
}

#[cfg(test)]
mod tests;
