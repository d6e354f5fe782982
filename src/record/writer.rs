//! The MCAP side of the recorder, without any IPC: messages go in with their
//! receive time, JSON comes out on one channel per topic.

use super::file::FlushFile;
use super::json::{
    joint_state_schema, pose_schema, telemetry_schema, torque_command_schema, JointStateJson,
    PoseInFrameJson, TelemetryJson, TorqueCommandJson, JOINT_STATE_SCHEMA, POSE_SCHEMA,
    TELEMETRY_SCHEMA, TORQUE_COMMAND_SCHEMA,
};
use super::{ChannelStats, Flushed, RecordError, RecorderStats};
use crate::ipc::{JointState, Telemetry, TorqueCommand};
use mcap::records::{MessageHeader, Metadata};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

/// MCAP profile written to the header (none of the well-known ROS profiles
/// apply; readers only need the `json` encoding).
pub const PROFILE: &str = "";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of every schema.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Target chunk size (bytes, uncompressed) before a chunk is closed even
/// without a flush (in memory: it reaches the file at the next flush).
pub const CHUNK_SIZE_BYTES: u64 = 256 * 1024;
/// Bytes waiting in memory at which the sink flushes without waiting for the
/// flush interval, so a long interval cannot hold an unbounded amount.
pub const MAX_UNFLUSHED_BYTES: usize = 4 * 1024 * 1024;
/// Name of the metadata record written first (run description).
pub const RUN_METADATA: &str = "pointwise.run";
/// Name of the metadata record written last (recorder statistics).
pub const RECORDER_METADATA: &str = "pointwise.recorder";

/// MCAP topic names of one robot's channels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// `/pointwise/<robot>/joint_state`
    pub joint_state: String,
    /// `/pointwise/<robot>/torque_cmd`
    pub torque_cmd: String,
    /// `/pointwise/<robot>/telemetry`
    pub telemetry: String,
    /// `/pointwise/<robot>/tip/actual`: `foxglove.PoseInFrame` of the actual tip.
    pub tip_actual: String,
    /// `/pointwise/<robot>/tip/desired`: `foxglove.PoseInFrame` of the desired tip.
    pub tip_desired: String,
}

impl Topics {
    /// The topics of `robot`.
    pub fn new(robot: &str) -> Self {
        let base = format!("/pointwise/{robot}");
        Self {
            joint_state: format!("{base}/joint_state"),
            torque_cmd: format!("{base}/torque_cmd"),
            telemetry: format!("{base}/telemetry"),
            tip_actual: format!("{base}/tip/actual"),
            tip_desired: format!("{base}/tip/desired"),
        }
    }
}

struct Channels {
    joint_state: u16,
    torque_cmd: u16,
    telemetry: u16,
    tip_actual: u16,
    tip_desired: u16,
}

/// Writes the three topics (and the derived tip poses) to one MCAP file.
///
/// * `log_time` of every message is its receive time, `publish_time` the
///   sender's `publish_time_ns`; both CLOCK_MONOTONIC (ns). The tip poses
///   derived from a telemetry record carry its times. The run metadata gives
///   the offset to Unix time.
/// * The file changes only on [`McapSink::flush`] (the recorder calls it every
///   flush interval; the sink also flushes itself when
///   [`MAX_UNFLUSHED_BYTES`] wait): it closes the chunk, writes the complete
///   chunks since the last flush and a provisional footer, so after a crash or
///   SIGKILL the file is a complete MCAP file without a summary section that
///   holds every message up to the last flush (see [`super::file`]). No chunk
///   with an unfinished length is ever on disk.
/// * On a full disk the file keeps everything up to the last flush that fit,
///   still complete and readable, and [`RecordError::DiskFull`] says how much
///   that is.
/// * [`McapSink::finish`] writes the recorder statistics as metadata, then the
///   summary section (statistics, indexes) and the footer.
pub struct McapSink {
    writer: mcap::Writer<FlushFile>,
    channels: Channels,
    path: PathBuf,
    buf: Vec<u8>,
    stats: RecorderStats,
    /// Message bytes written since the last flush (an upper bound of what
    /// waits in memory, records' framing aside).
    unflushed_bytes: usize,
    /// Log times of the first and the last message written (ns).
    log_times_ns: Option<(u64, u64)>,
    /// What the file held after the last successful flush.
    flushed: Flushed,
}

/// The error of a failed MCAP write to `path`: a full disk is
/// [`RecordError::DiskFull`] with what the file still holds (`flushed`;
/// `None` when it holds nothing and was removed).
fn mcap_err(path: &Path, flushed: Option<Flushed>, source: mcap::McapError) -> RecordError {
    match &source {
        mcap::McapError::Io(e) if crate::output::is_disk_full(e) => RecordError::DiskFull {
            path: path.to_path_buf(),
            flushed,
        },
        _ => RecordError::Mcap {
            path: path.to_path_buf(),
            source,
        },
    }
}

fn metadata_err(path: &Path) -> impl Fn(mcap::McapError) -> RecordError + '_ {
    move |source| mcap_err(path, None, source)
}

impl McapSink {
    /// Creates `path` (truncating it, and creating its missing parent
    /// directories), writes the header, the schemas, the channels and a
    /// `pointwise.run` metadata record with `run` (e.g. robot, config).
    pub fn create(
        path: &Path,
        robot: &str,
        run: BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let file = File::create(path).map_err(io)?;
        let err = |source| {
            // Nothing readable reached the file: remove it rather than leave
            // an empty or partial header.
            let _ = std::fs::remove_file(path);
            metadata_err(path)(source)
        };
        // Seeking disabled: the writer builds each chunk in memory and hands
        // it to the file whole (see `super::file`).
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .profile(PROFILE)
            .chunk_size(Some(CHUNK_SIZE_BYTES))
            .disable_seeking(true)
            .create(FlushFile::new(file, MAX_UNFLUSHED_BYTES + 64 * 1024))
            .map_err(&err)?;
        let topics = Topics::new(robot);
        let no_meta = BTreeMap::new();
        let mut channel = |schema_name: &str, schema: serde_json::Value, topic: &str| {
            let data = serde_json::to_vec(&schema).expect("a JSON value serialises");
            let schema_id = writer.add_schema(schema_name, SCHEMA_ENCODING, &data)?;
            writer.add_channel(schema_id, topic, MESSAGE_ENCODING, &no_meta)
        };
        let js = channel(
            JOINT_STATE_SCHEMA,
            joint_state_schema(),
            &topics.joint_state,
        );
        let tq = channel(
            TORQUE_COMMAND_SCHEMA,
            torque_command_schema(),
            &topics.torque_cmd,
        );
        let tl = channel(TELEMETRY_SCHEMA, telemetry_schema(), &topics.telemetry);
        let ta = channel(POSE_SCHEMA, pose_schema(), &topics.tip_actual);
        let td = channel(POSE_SCHEMA, pose_schema(), &topics.tip_desired);
        let channels = Channels {
            joint_state: js.map_err(&err)?,
            torque_cmd: tq.map_err(&err)?,
            telemetry: tl.map_err(&err)?,
            tip_actual: ta.map_err(&err)?,
            tip_desired: td.map_err(&err)?,
        };
        writer
            .write_metadata(&Metadata {
                name: RUN_METADATA.into(),
                metadata: run,
            })
            .map_err(&err)?;
        writer.flush().map_err(&err)?;
        Ok(Self {
            writer,
            channels,
            path: path.to_path_buf(),
            buf: Vec::with_capacity(1024),
            stats: RecorderStats::default(),
            unflushed_bytes: 0,
            log_times_ns: None,
            flushed: Flushed::default(),
        })
    }

    fn write<T: Serialize>(
        &mut self,
        channel: u16,
        sequence: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: &T,
    ) -> Result<(), RecordError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, message).expect("plain structs serialise");
        let header = MessageHeader {
            channel_id: channel,
            sequence: sequence as u32,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| mcap_err(&self.path, Some(self.flushed), source))?;
        self.stats.messages_written += 1;
        self.log_times_ns = Some(match self.log_times_ns {
            None => (log_time_ns, log_time_ns),
            Some((first, last)) => (first, last.max(log_time_ns)),
        });
        self.unflushed_bytes += self.buf.len();
        if self.unflushed_bytes >= MAX_UNFLUSHED_BYTES {
            self.flush()?;
        }
        Ok(())
    }

    /// Records a joint state received at `log_time_ns` (CLOCK_MONOTONIC).
    pub fn joint_state(&mut self, m: &JointState, log_time_ns: u64) -> Result<(), RecordError> {
        self.stats.joint_state.observe(m.sequence);
        let ch = self.channels.joint_state;
        self.write(
            ch,
            m.sequence,
            log_time_ns,
            m.publish_time_ns,
            &JointStateJson::from(m),
        )
    }

    /// Records a torque command received at `log_time_ns` (CLOCK_MONOTONIC).
    pub fn torque_command(
        &mut self,
        m: &TorqueCommand,
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        self.stats.torque_cmd.observe(m.sequence);
        let ch = self.channels.torque_cmd;
        self.write(
            ch,
            m.sequence,
            log_time_ns,
            m.publish_time_ns,
            &TorqueCommandJson::from(m),
        )
    }

    /// Records a telemetry record received at `log_time_ns` (CLOCK_MONOTONIC),
    /// and the actual and desired tip as `foxglove.PoseInFrame`.
    pub fn telemetry(&mut self, m: &Telemetry, log_time_ns: u64) -> Result<(), RecordError> {
        self.stats.telemetry.observe(m.sequence);
        let (tl, ta, td) = (
            self.channels.telemetry,
            self.channels.tip_actual,
            self.channels.tip_desired,
        );
        self.write(
            tl,
            m.sequence,
            log_time_ns,
            m.publish_time_ns,
            &TelemetryJson::from(m),
        )?;
        self.write(
            ta,
            m.sequence,
            log_time_ns,
            m.publish_time_ns,
            &PoseInFrameJson::tip(m.publish_time_ns, m.actual_tip_m),
        )?;
        self.write(
            td,
            m.sequence,
            log_time_ns,
            m.publish_time_ns,
            &PoseInFrameJson::tip(m.publish_time_ns, m.desired_tip_m),
        )
    }

    /// Closes the current chunk and writes everything since the last flush
    /// to the file, which is then a complete MCAP file (without a summary):
    /// everything written so far survives a crash of this process.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer
            .flush()
            .map_err(|source| mcap_err(&self.path, Some(self.flushed), source))?;
        self.stats.flushes += 1;
        self.unflushed_bytes = 0;
        self.flushed = Flushed {
            messages: self.stats.messages_written,
            span_s: self
                .log_times_ns
                .map_or(0.0, |(first, last)| (last - first) as f64 * 1e-9),
        };
        Ok(())
    }

    /// What the file holds for certain: the state after the last flush.
    pub fn flushed(&self) -> Flushed {
        self.flushed
    }

    /// Declares that recording started before the publishers: the first
    /// joint state is sequence 0, the first command and telemetry record
    /// sequence 1, so anything lost before the first received message counts
    /// as dropped too.
    pub fn expect_from_start(&mut self) {
        self.stats.joint_state.expected_first = Some(0);
        self.stats.torque_cmd.expected_first = Some(1);
        self.stats.telemetry.expected_first = Some(1);
    }

    /// Statistics so far.
    pub fn stats(&self) -> &RecorderStats {
        &self.stats
    }

    /// Mutable statistics (the IPC loop adds what only it knows: refused
    /// messages, busy time).
    pub fn stats_mut(&mut self) -> &mut RecorderStats {
        &mut self.stats
    }

    /// Writes the `pointwise.recorder` metadata (the statistics), the summary
    /// section and the footer, and closes the file.
    pub fn finish(mut self) -> Result<RecorderStats, RecordError> {
        let metadata = Metadata {
            name: RECORDER_METADATA.into(),
            metadata: self.stats.to_metadata(),
        };
        let flushed = Some(self.flushed);
        let err = |source| mcap_err(&self.path, flushed, source);
        self.writer.write_metadata(&metadata).map_err(err)?;
        self.writer.finish().map_err(err)?;
        // The summary and footer are on disk; cut the provisional end after them.
        self.writer
            .into_inner()
            .close()
            .map_err(|e| err(mcap::McapError::Io(e)))?;
        Ok(self.stats.clone())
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
