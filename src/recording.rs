//! Reading recordings back (the plain `mcap` crate, no Foxglove SDK): what a
//! file holds ([`RecordingInfo`], for `pointwise info`) and its telemetry as
//! trace rows (for `pointwise plot FILE.mcap`).
//!
//! Both read every record front to back (chunks flattened), so they work on
//! a finished file and on the file of a killed recorder (no summary section)
//! alike.

use crate::control::MAX_TASK_DIMENSION;
use crate::sim::arm::MAX_TRACE_JOINTS;
use crate::sim::ArmTraceRow;
use mcap::read::ChunkFlattener;
use mcap::records::Record;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// Name of the run-description metadata record the recorder writes first.
pub const RUN_METADATA: &str = "pointwise.run";
/// Name of the statistics metadata record the recorder writes last.
pub const RECORDER_METADATA: &str = "pointwise.recorder";

/// A failure to read a recording.
#[derive(Debug)]
pub enum RecordingError {
    /// The file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not readable MCAP.
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: mcap::McapError,
    },
    /// A telemetry message is not the recorder's JSON.
    BadTelemetry {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl fmt::Display for RecordingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            Self::Mcap { path, source } => {
                write!(
                    f,
                    "{} is not a readable MCAP file: {source}",
                    path.display()
                )
            }
            Self::BadTelemetry { path, message } => {
                write!(f, "{}: bad telemetry message: {message}", path.display())
            }
        }
    }
}

impl std::error::Error for RecordingError {}

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema name (empty without a schema).
    pub schema: String,
    /// Schema encoding, e.g. `jsonschema`, `protobuf`.
    pub schema_encoding: String,
    /// Message encoding, e.g. `json`, `protobuf`.
    pub message_encoding: String,
    /// Messages in the file (count).
    pub messages: u64,
}

/// What a recording holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecordingInfo {
    /// File size (bytes).
    pub bytes: u64,
    /// Whether the file has a summary section (a recorder that finished);
    /// without one, it is the file of a killed recorder, read to its last flush.
    pub has_summary: bool,
    /// Channels by id.
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// First and last log time (Unix ns), if any message.
    pub log_time_ns: Option<(u64, u64)>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

impl RecordingInfo {
    /// Messages in the file (count).
    pub fn messages(&self) -> u64 {
        self.channels.values().map(|c| c.messages).sum()
    }

    /// Log time from the first to the last message (s).
    pub fn duration_s(&self) -> f64 {
        self.log_time_ns
            .map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 * 1e-9)
    }
}

fn read(path: &Path) -> Result<Vec<u8>, RecordingError> {
    std::fs::read(path).map_err(|source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Walks every record of `bytes`, chunks flattened.
fn each_record(
    path: &Path,
    bytes: &[u8],
    mut f: impl FnMut(Record<'_>) -> Result<(), RecordingError>,
) -> Result<(), RecordingError> {
    let err = |source| RecordingError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    for record in ChunkFlattener::new(bytes).map_err(err)? {
        f(record.map_err(err)?)?;
    }
    Ok(())
}

/// Reads what `path` holds.
pub fn info(path: &Path) -> Result<RecordingInfo, RecordingError> {
    let bytes = read(path)?;
    let mut info = RecordingInfo {
        bytes: bytes.len() as u64,
        has_summary: matches!(mcap::Summary::read(&bytes), Ok(Some(_))),
        ..RecordingInfo::default()
    };
    let mut schemas: BTreeMap<u16, (String, String)> = BTreeMap::new();
    each_record(path, &bytes, |record| {
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                let (schema, schema_encoding) =
                    schemas.get(&c.schema_id).cloned().unwrap_or_default();
                info.channels.entry(c.id).or_insert(ChannelInfo {
                    topic: c.topic,
                    schema,
                    schema_encoding,
                    message_encoding: c.message_encoding,
                    messages: 0,
                });
            }
            Record::Message { header, .. } => {
                if let Some(c) = info.channels.get_mut(&header.channel_id) {
                    c.messages += 1;
                }
                let t = header.log_time;
                info.log_time_ns = Some(match info.log_time_ns {
                    None => (t, t),
                    Some((a, b)) => (a.min(t), b.max(t)),
                });
            }
            Record::Metadata(m) => {
                info.metadata.insert(m.name, m.metadata);
            }
            _ => {}
        }
        Ok(())
    })?;
    Ok(info)
}

fn real(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// A `{x, y, z}` point (a missing coordinate NaN).
fn point(v: &serde_json::Value) -> [f64; 3] {
    [real(&v["x"]), real(&v["y"]), real(&v["z"])]
}

/// The first `count` entries of a JSON array into `to` (a missing one NaN).
fn entries(v: &serde_json::Value, count: usize, to: &mut [f64]) {
    for (i, slot) in to.iter_mut().take(count).enumerate() {
        *slot = real(&v[i]);
    }
}

/// An unsigned field (0 when absent).
fn count(v: &serde_json::Value, name: &str) -> u32 {
    v[name].as_u64().unwrap_or(0) as u32
}

/// The telemetry of the recording at `path` (channel `.../telemetry`,
/// `pointwise.Telemetry`, of any arm) as trace rows, in the order recorded:
/// each record's own joint count and task dimension, its arrays read to
/// those lengths.
pub fn telemetry_trace(path: &Path) -> Result<Vec<ArmTraceRow>, RecordingError> {
    let bytes = read(path)?;
    let mut telemetry_channels = Vec::new();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut rows = Vec::new();
    each_record(path, &bytes, |record| {
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c)
                if schemas.get(&c.schema_id).map(String::as_str) == Some("pointwise.Telemetry") =>
            {
                telemetry_channels.push(c.id);
            }
            Record::Message { header, data } if telemetry_channels.contains(&header.channel_id) => {
                let v: serde_json::Value =
                    serde_json::from_slice(&data).map_err(|e| RecordingError::BadTelemetry {
                        path: path.to_path_buf(),
                        message: e.to_string(),
                    })?;
                let joints = (count(&v, "joint_count") as usize).min(MAX_TRACE_JOINTS);
                let task = (count(&v, "task_dimension") as usize).min(MAX_TASK_DIMENSION);
                let mut r = ArmTraceRow {
                    time_s: real(&v["time_s"]),
                    desired_tip_m: point(&v["desired_tip_m"]),
                    actual_tip_m: point(&v["actual_tip_m"]),
                    error_m: point(&v["error_m"]),
                    joint_count: joints as u32,
                    task_dimension: task as u32,
                    qp_iterations: count(&v, "qp_iterations"),
                    qp_status: count(&v, "qp_status"),
                    active_bounds: count(&v, "active_bounds"),
                    fallback: count(&v, "fallback"),
                    ..ArmTraceRow::default()
                };
                entries(&v["task_error"], task, &mut r.task_error);
                entries(&v["q_rad"], joints, &mut r.q_rad);
                entries(&v["qd_rad_s"], joints, &mut r.qd_rad_s);
                entries(&v["tau_nm"], joints, &mut r.tau_nm);
                entries(&v["kv_per_s"], task, &mut r.kv_per_s);
                entries(&v["kp_per_s2"], task, &mut r.kp_per_s2);
                rows.push(r);
            }
            _ => {}
        }
        Ok(())
    })?;
    Ok(rows)
}

/// `unix_ns` as an ISO 8601 UTC date and time with milliseconds.
pub fn utc(unix_ns: u64) -> String {
    let secs = unix_ns / 1_000_000_000;
    let millis = (unix_ns % 1_000_000_000) / 1_000_000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates_are_civil() {
        assert_eq!(utc(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(utc(951_782_400_000_000_000), "2000-02-29T00:00:00.000Z");
        assert_eq!(utc(1_765_798_245_123_456_789), "2025-12-15T11:30:45.123Z");
    }
}
