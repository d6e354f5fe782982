//! The Foxglove side of the recorder, without any IPC: wire messages go in,
//! and come out on the SDK's channels, to an MCAP file, to a live WebSocket
//! server, or both.
//!
//! The MCAP file is the SDK's `McapWriter` over [`FlushFile`]: the SDK
//! encodes the messages, schemas and channels; our file layer decides when
//! bytes reach the disk (the SDK writes through a `BufWriter` or a seekable
//! file whose chunk lengths are patched in after the fact, which a SIGKILL
//! leaves unreadable, and gives no way to undo a flush that did not fit on
//! the disk).

use crate::clock::{sim_ns_of_seconds, TimeBase};
use crate::file::FlushFile;
use crate::messages::{
    ControllerFaults, ControllerMode, JointStateMessage, PlantStatus, TelemetryMessage,
    TorqueCommandMessage,
};
use crate::scene::{self, Severity};
pub use crate::view::ArmView;
use crate::{Flushed, RecordError, RecorderStats};
use foxglove::messages::{FrameTransforms, Log, PoseInFrame, SceneUpdate};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{
    Channel, Context, Encode, FoxgloveError, McapWriteOptions, McapWriter, McapWriterHandle,
    SinkId, WebSocketServerHandle,
};
use pointwise_driver::ipc::{status, JointState, Telemetry, TorqueCommand};
use std::collections::BTreeMap;
use std::fs::File;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// MCAP profile written to the header (none of the ROS profiles apply).
pub const PROFILE: &str = "";
/// Target chunk size (bytes, uncompressed) before a chunk is closed even
/// without a flush (in memory: it reaches the file at the next flush).
pub const CHUNK_SIZE_BYTES: u64 = 256 * 1024;
/// Bytes waiting in memory at which the recording flushes without waiting
/// for the flush interval, so a long interval cannot hold an unbounded amount.
pub const MAX_UNFLUSHED_BYTES: usize = 4 * 1024 * 1024;
/// Name of the metadata record written first (run description).
pub const RUN_METADATA: &str = "pointwise.run";
/// Name of the metadata record written last (recorder statistics).
pub const RECORDER_METADATA: &str = "pointwise.recorder";
/// Interval between two scene messages (Unix ns of log time): a live viewer
/// that connects later gets the links and the path within this long.
pub const SCENE_INTERVAL_NS: u64 = 1_000_000_000;
/// Joint-state times kept to stamp the commands that answer them (count):
/// two subscriber buffers' worth.
pub const STATE_TIMES_KEPT: usize = 2 * crate::DEFAULT_BUFFER;
/// The live server's default address.
pub const DEFAULT_LIVE_ADDR: &str = "127.0.0.1:8765";

/// MCAP / WebSocket topic names of one robot's channels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// `/pointwise/<robot>/joint_state` (`pointwise.JointState`).
    pub joint_state: String,
    /// `/pointwise/<robot>/torque_cmd` (`pointwise.TorqueCommand`).
    pub torque_cmd: String,
    /// `/pointwise/<robot>/telemetry` (`pointwise.Telemetry`).
    pub telemetry: String,
    /// `/pointwise/<robot>/transforms` (`foxglove.FrameTransforms`).
    pub transforms: String,
    /// `/pointwise/<robot>/scene` (`foxglove.SceneUpdate`).
    pub scene: String,
    /// `/pointwise/<robot>/model` (`foxglove.SceneUpdate`): the arm's
    /// meshes, once.
    pub model: String,
    /// `/pointwise/<robot>/tip/actual` (`foxglove.PoseInFrame`).
    pub tip_actual: String,
    /// `/pointwise/<robot>/tip/desired` (`foxglove.PoseInFrame`).
    pub tip_desired: String,
    /// `/pointwise/<robot>/log` (`foxglove.Log`): faults and state changes.
    pub log: String,
}

impl Topics {
    /// The topics of `robot`.
    pub fn new(robot: &str) -> Self {
        let base = format!("/pointwise/{robot}");
        Self {
            joint_state: format!("{base}/joint_state"),
            torque_cmd: format!("{base}/torque_cmd"),
            telemetry: format!("{base}/telemetry"),
            transforms: format!("{base}/transforms"),
            scene: format!("{base}/scene"),
            model: format!("{base}/model"),
            tip_actual: format!("{base}/tip/actual"),
            tip_desired: format!("{base}/tip/desired"),
            log: format!("{base}/log"),
        }
    }

    /// True for the `model` topic of some robot, `/pointwise/<robot>/model`.
    pub fn is_model(topic: &str) -> bool {
        topic
            .strip_prefix("/pointwise/")
            .and_then(|rest| rest.strip_suffix("/model"))
            .is_some_and(|robot| !robot.is_empty() && !robot.contains('/'))
    }
}

struct Channels {
    joint_state: Channel<JointStateMessage>,
    torque_cmd: Channel<TorqueCommandMessage>,
    telemetry: Channel<TelemetryMessage>,
    transforms: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    model: Channel<SceneUpdate>,
    tip_actual: Channel<PoseInFrame>,
    tip_desired: Channel<PoseInFrame>,
    log: Channel<Log>,
}

impl Channels {
    fn new(ctx: &Arc<Context>, topics: &Topics) -> Self {
        fn build<T: Encode>(ctx: &Arc<Context>, topic: &str) -> Channel<T> {
            ctx.channel_builder(topic).build::<T>()
        }
        Self {
            joint_state: build(ctx, &topics.joint_state),
            torque_cmd: build(ctx, &topics.torque_cmd),
            telemetry: build(ctx, &topics.telemetry),
            transforms: build(ctx, &topics.transforms),
            scene: build(ctx, &topics.scene),
            model: build(ctx, &topics.model),
            tip_actual: build(ctx, &topics.tip_actual),
            tip_desired: build(ctx, &topics.tip_desired),
            log: build(ctx, &topics.log),
        }
    }
}

struct FileSink {
    /// `None` once closed.
    handle: Option<McapWriterHandle<FlushFile>>,
    /// A flush failed: the file is cut back to the last flush that fit and
    /// must not be touched again, not even by the SDK's close on drop
    /// (which would only warn that it cannot write).
    failed: bool,
    path: PathBuf,
    /// Bytes the file layer holds in memory until the next flush.
    pending: Arc<AtomicUsize>,
    /// What the file held after the last successful flush.
    flushed: Flushed,
}

/// Where a recording goes: an MCAP file, a live server, or both.
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// The MCAP file to write (created with its parent directories, replaced).
    pub file: Option<PathBuf>,
    /// Serve the channels live (Foxglove WebSocket protocol) on this address.
    pub live: Option<SocketAddr>,
    /// Least interval between two frame-transform messages (log time);
    /// `None`: one per telemetry record (every control cycle).
    pub transform_interval: Option<std::time::Duration>,
}

/// The last value of each bit set, to log its changes.
#[derive(Debug, Default)]
struct LastFlags {
    status: Option<u32>,
    mode: Option<u32>,
    faults: Option<u32>,
}

/// One recording: the SDK's context with the robot's channels and the sinks
/// on it (file, live server).
///
/// * Log and publish time of every message are Unix-epoch ns ([`TimeBase`]);
///   the monotonic stamps stay fields of the messages.
/// * Each telemetry record also gives the frame transforms (at most one per
///   [`Outputs::transform_interval`]), the actual and desired tip poses; the
///   scene goes out with the first one and every [`SCENE_INTERVAL_NS`]
///   after; the arm's model ([`scene::model`]) with the first one, and
///   again to each live viewer that subscribes to it; changes of the
///   plant's status, the controller's mode and its fault bits go out as log
///   lines.
/// * The file changes only on [`Recording::flush`] (the recorder calls it
///   every flush interval; the recording also flushes itself when
///   [`MAX_UNFLUSHED_BYTES`] wait): after a crash or SIGKILL it is a complete
///   MCAP file without a summary that holds every message up to the last
///   flush (see [`crate::file`]). On a full disk the file keeps everything
///   up to the last flush that fit and [`RecordError::DiskFull`] says how
///   much that is.
pub struct Recording {
    ctx: Arc<Context>,
    channels: Channels,
    file: Option<FileSink>,
    live: Option<WebSocketServerHandle>,
    time: TimeBase,
    view: ArmView,
    stats: RecorderStats,
    /// Simulated time of the recent joint states by sequence (for the
    /// lockstep time of the commands that answer them), at most
    /// [`STATE_TIMES_KEPT`].
    state_times: BTreeMap<u64, u64>,
    last_flags: LastFlags,
    last_scene_ns: Option<u64>,
    /// Least interval between two frame-transform messages (ns; 0: every
    /// telemetry record), and the log time of the last one sent.
    transform_interval_ns: u64,
    last_transforms_ns: Option<u64>,
    /// The arm's model ([`scene::model`]), built once; `None` without one.
    model: Option<SceneUpdate>,
    /// Whether the model has gone out to every sink (the file and the live
    /// viewers connected then).
    model_sent: bool,
    /// Live viewers that subscribed to the model since.
    model_requests: Arc<ModelRequests>,
    /// Log times of the first and the last message written (ns).
    log_times_ns: Option<(u64, u64)>,
}

/// The live viewers that subscribed to the model channel and have not had
/// the model yet: the server's listener adds them, the recording sends it to
/// each (to that viewer only, so the file holds the meshes once).
#[derive(Debug, Default)]
pub(crate) struct ModelRequests {
    topic: String,
    sinks: Mutex<Vec<SinkId>>,
}

impl ModelRequests {
    /// Watches the subscriptions to `topic`.
    pub(crate) fn new(topic: String) -> Self {
        Self {
            topic,
            sinks: Mutex::default(),
        }
    }

    /// The viewers that subscribed since the last call.
    pub(crate) fn take(&self) -> Vec<SinkId> {
        self.sinks
            .lock()
            .map(|mut s| std::mem::take(&mut *s))
            .unwrap_or_default()
    }
}

impl ServerListener for ModelRequests {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        if channel.topic() == self.topic {
            if let (Some(sink), Ok(mut sinks)) = (client.sink_id(), self.sinks.lock()) {
                sinks.push(sink);
            }
        }
    }
}

fn write_err(path: &Path, flushed: Option<Flushed>, source: FoxgloveError) -> RecordError {
    let disk_full = match &source {
        FoxgloveError::IoError(e) => crate::is_disk_full(e),
        FoxgloveError::McapError(mcap::McapError::Io(e)) => crate::is_disk_full(e),
        _ => false,
    };
    if disk_full {
        RecordError::DiskFull {
            path: path.to_path_buf(),
            flushed,
        }
    } else {
        RecordError::Write {
            path: path.to_path_buf(),
            source,
        }
    }
}

impl Drop for FileSink {
    fn drop(&mut self) {
        if self.failed {
            // The process is about to report the failure and exit; the
            // handle's close could only fail again.
            std::mem::forget(self.handle.take());
        }
    }
}

impl FileSink {
    fn handle(&self) -> &McapWriterHandle<FlushFile> {
        self.handle.as_ref().expect("open until finish")
    }
}

impl Recording {
    /// Opens the outputs: creates the file (header, schemas, channels and a
    /// `pointwise.run` metadata record with `run`, flushed) and starts the
    /// live server. `time` maps the stamps to log times.
    pub fn create(
        robot: &str,
        outputs: &Outputs,
        view: ArmView,
        time: TimeBase,
        mut run: BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        let ctx = Context::new();
        let topics = Topics::new(robot);
        let channels = Channels::new(&ctx, &topics);
        run.insert("log_time".into(), time.name().into());
        let file = match &outputs.file {
            Some(path) => Some(Self::create_file(&ctx, path, run)?),
            None => None,
        };
        let model_requests = Arc::new(ModelRequests::new(topics.model));
        let live = match outputs.live {
            Some(addr) => Some(start_live_with(&ctx, addr, Some(model_requests.clone()))?),
            None => None,
        };
        let model = scene::model(&view, 0);
        Ok(Self {
            ctx,
            channels,
            file,
            live,
            time,
            view,
            stats: RecorderStats::default(),
            state_times: BTreeMap::new(),
            last_flags: LastFlags::default(),
            last_scene_ns: None,
            transform_interval_ns: outputs
                .transform_interval
                .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)),
            last_transforms_ns: None,
            model,
            model_sent: false,
            model_requests,
            log_times_ns: None,
        })
    }

    fn create_file(
        ctx: &Arc<Context>,
        path: &Path,
        run: BTreeMap<String, String>,
    ) -> Result<FileSink, RecordError> {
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
            // an empty or partial header; a regular file only, never what
            // else `--out` may name (as root, `--out /dev/full` would
            // delete the device, and the next recording would then "work").
            if std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
                let _ = std::fs::remove_file(path);
            }
            write_err(path, None, source)
        };
        let flush_file = FlushFile::new(file, MAX_UNFLUSHED_BYTES + 64 * 1024);
        let pending = flush_file.pending_gauge();
        // Seeking disabled: the writer builds each chunk in memory and hands
        // it to the file whole (see `crate::file`). No compression: a reader
        // without codecs reads every chunk.
        let options = McapWriteOptions::new()
            .compression(None)
            .profile(PROFILE)
            .chunk_size(Some(CHUNK_SIZE_BYTES))
            .disable_seeking(true);
        let handle = McapWriter::with_options(options)
            .context(ctx)
            .create(flush_file)
            .map_err(&err)?;
        let written = handle
            .write_metadata(RUN_METADATA, run)
            .and_then(|()| handle.flush());
        if let Err(e) = written {
            // Its close on drop could only fail again, with a warning of its
            // own: one line says what happened (as `FileSink`'s drop does).
            std::mem::forget(handle);
            return Err(err(e));
        }
        Ok(FileSink {
            handle: Some(handle),
            failed: false,
            path: path.to_path_buf(),
            pending,
            flushed: Flushed::default(),
        })
    }

    /// The port of the live server, if one runs.
    pub fn live_port(&self) -> Option<u16> {
        self.live.as_ref().map(WebSocketServerHandle::port)
    }

    fn logged(&mut self, log_time_ns: u64) -> Result<(), RecordError> {
        self.stats.messages_written += 1;
        self.log_times_ns = Some(match self.log_times_ns {
            None => (log_time_ns, log_time_ns),
            Some((first, last)) => (first.min(log_time_ns), last.max(log_time_ns)),
        });
        let too_much = self
            .file
            .as_ref()
            .is_some_and(|f| f.pending.load(Ordering::Relaxed) >= MAX_UNFLUSHED_BYTES);
        if too_much {
            self.flush()?;
        }
        Ok(())
    }

    fn log<T: Encode>(
        &mut self,
        channel: fn(&Channels) -> &Channel<T>,
        message: &T,
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        channel(&self.channels).log_with_time(message, log_time_ns);
        self.logged(log_time_ns)
    }

    fn log_line(
        &mut self,
        severity: Severity,
        name: &str,
        message: String,
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        let line = scene::log_line(severity, name, message, log_time_ns);
        self.log(|c| &c.log, &line, log_time_ns)
    }

    /// Logs what changed between two values of a bit set, as one line.
    fn log_flag_change(
        &mut self,
        name: &str,
        what: &str,
        before: Option<Vec<&'static str>>,
        now: Vec<&'static str>,
        raised_is_fault: bool,
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        let before = before.unwrap_or_default();
        let raised: Vec<_> = now
            .iter()
            .filter(|n| !before.contains(n))
            .copied()
            .collect();
        let cleared: Vec<_> = before
            .iter()
            .filter(|n| !now.contains(n))
            .copied()
            .collect();
        if raised.is_empty() && cleared.is_empty() {
            return Ok(());
        }
        let mut text = format!("{what}:");
        if !raised.is_empty() {
            text.push_str(&format!(" set {}", raised.join(", ")));
        }
        if !cleared.is_empty() {
            text.push_str(&format!(" cleared {}", cleared.join(", ")));
        }
        let severity = if raised_is_fault && !raised.is_empty() {
            Severity::Warning
        } else {
            Severity::Info
        };
        self.log_line(severity, name, text, log_time_ns)
    }

    /// Marks a gap in what reached the recorder (a remote recorder's link
    /// went silent or lost messages): one warning line on the log channel,
    /// named `source`, at `log_time_ns` (Unix ns).
    pub fn mark_gap(
        &mut self,
        source: &str,
        text: String,
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        self.log_line(Severity::Warning, source, text, log_time_ns)
    }

    /// Records a joint state received at `arrived_unix_ns`.
    pub fn joint_state(&mut self, m: &JointState, arrived_unix_ns: u64) -> Result<(), RecordError> {
        self.stats.joint_state.observe(m.sequence);
        self.state_times.insert(m.sequence, m.plant_time_ns);
        while self.state_times.len() > STATE_TIMES_KEPT {
            self.state_times.pop_first();
        }
        let t = self
            .time
            .log_time_ns(m.publish_time_ns, m.plant_time_ns, arrived_unix_ns);
        self.log(|c| &c.joint_state, &JointStateMessage::from(m), t)?;
        // The lockstep bit is information, not a state change worth a line.
        let shown = m.status_flags & !status::LOCKSTEP;
        if self.last_flags.status != Some(shown) {
            let before = self
                .last_flags
                .status
                .map(|b| PlantStatus::from(b).set_names());
            self.last_flags.status = Some(shown);
            let now = PlantStatus::from(shown).set_names();
            self.log_flag_change("plant", "plant status", before, now, true, t)?;
        }
        Ok(())
    }

    /// Records a torque command received at `arrived_unix_ns`; in lockstep
    /// it is filed under the simulated time of the state it answers (or of
    /// the newest state, when that one is no longer known).
    pub fn torque_command(
        &mut self,
        m: &TorqueCommand,
        arrived_unix_ns: u64,
    ) -> Result<(), RecordError> {
        self.stats.torque_cmd.observe(m.sequence);
        let sim_ns = self
            .state_times
            .get(&m.state_sequence)
            .or_else(|| self.state_times.values().next_back())
            .copied()
            .unwrap_or(0);
        let t = self
            .time
            .log_time_ns(m.publish_time_ns, sim_ns, arrived_unix_ns);
        self.log(|c| &c.torque_cmd, &TorqueCommandMessage::from(m), t)?;
        if self.last_flags.mode != Some(m.mode_flags) {
            let before = self
                .last_flags
                .mode
                .map(|b| ControllerMode::from(b).set_names());
            self.last_flags.mode = Some(m.mode_flags);
            let now = ControllerMode::from(m.mode_flags).set_names();
            self.log_flag_change("controller", "controller mode", before, now, false, t)?;
        }
        Ok(())
    }

    /// Records a telemetry record received at `arrived_unix_ns`, and from it
    /// the arm's frame transforms, the actual and desired tip poses, the
    /// scene when it is due, and a log line when the fault bits change.
    pub fn telemetry(&mut self, m: &Telemetry, arrived_unix_ns: u64) -> Result<(), RecordError> {
        self.stats.telemetry.observe(m.sequence);
        let t = self.time.log_time_ns(
            m.publish_time_ns,
            sim_ns_of_seconds(m.time_s),
            arrived_unix_ns,
        );
        self.log(|c| &c.telemetry, &TelemetryMessage::from(m), t)?;
        // The view's joints: the arm it was built for, whatever the record says.
        let joints = self.view.joints.len().min(m.q_rad.len());
        if self
            .last_transforms_ns
            .is_none_or(|last| t < last || t - last >= self.transform_interval_ns)
        {
            let transforms = scene::frame_transforms(&self.view, &m.q_rad[..joints], t);
            self.log(|c| &c.transforms, &transforms, t)?;
            self.last_transforms_ns = Some(t);
        }
        self.send_model(t)?;
        let base = &self.view.base_frame;
        let actual = scene::tip_pose(base, m.actual_tip_m, t);
        let desired = scene::tip_pose(base, m.desired_tip_m, t);
        self.log(|c| &c.tip_actual, &actual, t)?;
        self.log(|c| &c.tip_desired, &desired, t)?;
        if self
            .last_scene_ns
            .is_none_or(|last| t.saturating_sub(last) >= SCENE_INTERVAL_NS)
        {
            let update = scene::scene(&self.view, t);
            self.log(|c| &c.scene, &update, t)?;
            self.last_scene_ns = Some(t);
        }
        if self.last_flags.faults != Some(m.fault_flags) {
            let before = self
                .last_flags
                .faults
                .map(|b| ControllerFaults::from(b).set_names());
            self.last_flags.faults = Some(m.fault_flags);
            let now = ControllerFaults::from(m.fault_flags).set_names();
            self.log_flag_change("controller", "controller faults", before, now, true, t)?;
        }
        Ok(())
    }

    /// Sends the model with the first telemetry record to every sink, and
    /// after that to each live viewer that subscribes to it (that viewer
    /// only). Its entities carry the log time `t`.
    fn send_model(&mut self, t: u64) -> Result<(), RecordError> {
        let Some(model) = &mut self.model else {
            return Ok(());
        };
        let requests = self.model_requests.take();
        if self.model_sent && requests.is_empty() {
            return Ok(());
        }
        let stamp = scene::timestamp(t);
        for e in &mut model.entities {
            e.timestamp = Some(stamp);
        }
        let meta = foxglove::PartialMetadata::with_log_time(t);
        if !self.model_sent {
            // The file and every viewer connected now (one asking already
            // gets it here).
            self.channels.model.log_with_meta(model, meta);
            self.model_sent = true;
            return self.logged(t);
        }
        for sink in requests {
            self.channels
                .model
                .log_with_meta_to_sink(model, meta, Some(sink));
        }
        Ok(())
    }

    /// Closes the current chunk and writes everything since the last flush
    /// to the file, which is then a complete MCAP file (without a summary).
    /// Without a file this only counts.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        let messages = self.stats.messages_written;
        let span_s = self
            .log_times_ns
            .map_or(0.0, |(first, last)| (last - first) as f64 * 1e-9);
        if let Some(f) = &mut self.file {
            if let Err(source) = f.handle().flush() {
                f.failed = true;
                return Err(write_err(&f.path, Some(f.flushed), source));
            }
            f.flushed = Flushed { messages, span_s };
        }
        self.stats.flushes += 1;
        Ok(())
    }

    /// What the file holds for certain: the state after the last flush.
    pub fn flushed(&self) -> Flushed {
        self.file
            .as_ref()
            .map_or_else(Flushed::default, |f| f.flushed)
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

    /// Writes the `pointwise.recorder` metadata (the statistics), the
    /// summary section and the footer, closes the file and stops the live
    /// server.
    pub fn finish(mut self) -> Result<RecorderStats, RecordError> {
        if let Some(live) = self.live.take() {
            live.stop().wait_blocking();
        }
        if let Some(mut f) = self.file.take() {
            let flushed = Some(f.flushed);
            let path = f.path.clone();
            if let Err(e) = f
                .handle()
                .write_metadata(RECORDER_METADATA, self.stats.to_metadata())
            {
                f.failed = true;
                return Err(write_err(&path, flushed, e));
            }
            let handle = f.handle.take().expect("open until finish");
            let file = handle.close().map_err(|e| write_err(&path, flushed, e))?;
            // The summary and footer are on disk; cut the provisional end after them.
            file.close()
                .map_err(|e| write_err(&path, flushed, FoxgloveError::IoError(e)))?;
        }
        drop(self.ctx);
        Ok(self.stats.clone())
    }
}

/// Starts the SDK's WebSocket server for `ctx` on `addr`.
pub fn start_live(
    ctx: &Arc<Context>,
    addr: SocketAddr,
) -> Result<WebSocketServerHandle, RecordError> {
    start_live_with(ctx, addr, None)
}

/// [`start_live`], with `listener` told of every subscription.
pub(crate) fn start_live_with(
    ctx: &Arc<Context>,
    addr: SocketAddr,
    listener: Option<Arc<ModelRequests>>,
) -> Result<WebSocketServerHandle, RecordError> {
    let mut server = ctx
        .websocket_server()
        .name("pointwise")
        .bind(addr.ip().to_string(), addr.port());
    if let Some(listener) = listener {
        server = server.listener(listener);
    }
    server
        .start_blocking()
        .map_err(|source| RecordError::Live { addr, source })
}
