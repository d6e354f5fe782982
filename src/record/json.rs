//! JSON encodings of the wire messages and their JSON Schemas, as written to
//! the MCAP channels. Foxglove decodes `json` channels with a `jsonschema`
//! schema without any plugin, so every field below is plottable by its path,
//! e.g. `/pointwise/scara/telemetry.actual_tip_m.x`.
//!
//! Field names keep the wire names and their unit suffixes. Floats are written
//! in Rust's shortest round-trip form, so parsing a value back gives the exact
//! `f64` that crossed the shared memory. Non-finite floats become `null`
//! (JSON has no NaN).

use crate::ipc::{JointState, Telemetry, TorqueCommand};
use serde::Serialize;
use serde_json::{json, Value};

/// Schema name of the joint-state channel.
pub const JOINT_STATE_SCHEMA: &str = "pointwise.JointState";
/// Schema name of the torque-command channel.
pub const TORQUE_COMMAND_SCHEMA: &str = "pointwise.TorqueCommand";
/// Schema name of the telemetry channel.
pub const TELEMETRY_SCHEMA: &str = "pointwise.Telemetry";
/// Schema name of the tip-pose channels: Foxglove's own `foxglove.PoseInFrame`,
/// which its 3D panel draws (with history, the tip's path).
pub const POSE_SCHEMA: &str = "foxglove.PoseInFrame";
/// Frame id of the tip poses: the arm's base frame (x, y in the joint plane).
pub const BASE_FRAME: &str = "base";

/// A planar point (m).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PointM {
    /// x in the base frame (m).
    pub x: f64,
    /// y in the base frame (m).
    pub y: f64,
}

impl From<[f64; 2]> for PointM {
    fn from(p: [f64; 2]) -> Self {
        Self { x: p[0], y: p[1] }
    }
}

/// JSON form of a [`JointState`].
#[derive(Debug, Clone, Serialize)]
pub struct JointStateJson {
    /// Plant publication counter (count).
    pub sequence: u64,
    /// Plant clock at the sample (ns).
    pub plant_time_ns: u64,
    /// Plant clock at the sample (s), for plotting.
    pub plant_time_s: f64,
    /// CLOCK_MONOTONIC at publication (ns).
    pub publish_time_ns: u64,
    /// Plant status bits.
    pub status_flags: u32,
    /// Joint angles (rad).
    pub q_rad: [f64; 2],
    /// Joint rates (rad/s).
    pub qd_rad_s: [f64; 2],
}

impl From<&JointState> for JointStateJson {
    fn from(m: &JointState) -> Self {
        Self {
            sequence: m.sequence,
            plant_time_ns: m.plant_time_ns,
            plant_time_s: m.plant_time_ns as f64 * 1e-9,
            publish_time_ns: m.publish_time_ns,
            status_flags: m.status_flags,
            q_rad: m.q_rad,
            qd_rad_s: m.qd_rad_s,
        }
    }
}

/// JSON form of a [`TorqueCommand`].
#[derive(Debug, Clone, Serialize)]
pub struct TorqueCommandJson {
    /// Controller publication counter (count).
    pub sequence: u64,
    /// Sequence of the answered joint state (count).
    pub state_sequence: u64,
    /// Publish time of the answered joint state (ns, CLOCK_MONOTONIC).
    pub state_publish_time_ns: u64,
    /// CLOCK_MONOTONIC at publication (ns).
    pub publish_time_ns: u64,
    /// Controller mode bits.
    pub mode_flags: u32,
    /// Joint torques (N·m).
    pub tau_nm: [f64; 2],
}

impl From<&TorqueCommand> for TorqueCommandJson {
    fn from(m: &TorqueCommand) -> Self {
        Self {
            sequence: m.sequence,
            state_sequence: m.state_sequence,
            state_publish_time_ns: m.state_publish_time_ns,
            publish_time_ns: m.publish_time_ns,
            mode_flags: m.mode_flags,
            tau_nm: m.tau_nm,
        }
    }
}

/// The four pointwise gains.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct GainsJson {
    /// Velocity gain, x axis (1/s).
    pub kv1: f64,
    /// Velocity gain, y axis (1/s).
    pub kv2: f64,
    /// Position gain, x axis (1/s²).
    pub kp1: f64,
    /// Position gain, y axis (1/s²).
    pub kp2: f64,
}

/// JSON form of a [`Telemetry`] record.
#[derive(Debug, Clone, Serialize)]
pub struct TelemetryJson {
    /// Telemetry counter (count).
    pub sequence: u64,
    /// Sequence of the joint state used (count).
    pub state_sequence: u64,
    /// Control time t_k (s).
    pub time_s: f64,
    /// Desired tip position (m).
    pub desired_tip_m: PointM,
    /// Actual tip position (m).
    pub actual_tip_m: PointM,
    /// Tip error desired − actual (m).
    pub error_m: PointM,
    /// Path error |desired − actual| (mm).
    pub path_error_mm: f64,
    /// Joint angles (rad).
    pub q_rad: [f64; 2],
    /// Joint rates (rad/s).
    pub qd_rad_s: [f64; 2],
    /// Commanded joint torques (N·m).
    pub tau_nm: [f64; 2],
    /// Pointwise gains.
    pub gains: GainsJson,
    /// QP sweeps this cycle (count).
    pub qp_iterations: u32,
    /// QP status code (see `daemon::wire::qp_status_code`).
    pub qp_status: u32,
    /// Torque bounds active (count).
    pub active_bounds: u32,
    /// Fallback code (0 = none).
    pub fallback: u32,
    /// Controller fault bits.
    pub fault_flags: u32,
    /// Compute time, wake-up to publish (ns).
    pub compute_ns: u64,
    /// Wake-up lateness (ns, negative = early).
    pub wakeup_lateness_ns: i64,
    /// Overruns since start (count).
    pub overruns: u64,
    /// Stale states since start (count).
    pub stale_states: u64,
    /// Cycles since start (count).
    pub cycles: u64,
    /// CLOCK_MONOTONIC at publication (ns).
    pub publish_time_ns: u64,
}

impl From<&Telemetry> for TelemetryJson {
    fn from(m: &Telemetry) -> Self {
        Self {
            sequence: m.sequence,
            state_sequence: m.state_sequence,
            time_s: m.time_s,
            desired_tip_m: m.desired_tip_m.into(),
            actual_tip_m: m.actual_tip_m.into(),
            error_m: m.error_m.into(),
            path_error_mm: m.error_m[0].hypot(m.error_m[1]) * 1e3,
            q_rad: m.q_rad,
            qd_rad_s: m.qd_rad_s,
            tau_nm: m.tau_nm,
            gains: GainsJson {
                kv1: m.gains[0],
                kv2: m.gains[1],
                kp1: m.gains[2],
                kp2: m.gains[3],
            },
            qp_iterations: m.qp_iterations,
            qp_status: m.qp_status,
            active_bounds: m.active_bounds,
            fallback: m.fallback,
            fault_flags: m.fault_flags,
            compute_ns: m.compute_ns,
            wakeup_lateness_ns: m.wakeup_lateness_ns,
            overruns: m.overruns,
            stale_states: m.stale_states,
            cycles: m.cycles,
            publish_time_ns: m.publish_time_ns,
        }
    }
}

/// A `foxglove.Time`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TimeJson {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl TimeJson {
    /// From nanoseconds.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A `foxglove.Vector3` / position (m).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Vector3Json {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}

/// A `foxglove.Quaternion` (unitless).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct QuaternionJson {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// A `foxglove.Pose`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PoseJson {
    /// Position (m).
    pub position: Vector3Json,
    /// Orientation (identity for the tip point).
    pub orientation: QuaternionJson,
}

/// A `foxglove.PoseInFrame`: the tip as a pose in the base frame.
#[derive(Debug, Clone, Serialize)]
pub struct PoseInFrameJson {
    /// Time of the pose.
    pub timestamp: TimeJson,
    /// Frame id ([`BASE_FRAME`]).
    pub frame_id: &'static str,
    /// The pose.
    pub pose: PoseJson,
}

impl PoseInFrameJson {
    /// The tip point `p` (m, planar) at `time_ns`, identity orientation.
    pub fn tip(time_ns: u64, p: [f64; 2]) -> Self {
        Self {
            timestamp: TimeJson::from_ns(time_ns),
            frame_id: BASE_FRAME,
            pose: PoseJson {
                position: Vector3Json {
                    x: p[0],
                    y: p[1],
                    z: 0.0,
                },
                orientation: QuaternionJson {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
        }
    }
}

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn integer(description: &str) -> Value {
    json!({ "type": "integer", "description": description })
}

fn pair(description: &str) -> Value {
    json!({
        "type": "array",
        "items": { "type": "number" },
        "minItems": 2,
        "maxItems": 2,
        "description": description
    })
}

fn point(description: &str) -> Value {
    json!({
        "type": "object",
        "description": description,
        "properties": { "x": number("x (m)"), "y": number("y (m)") }
    })
}

fn object(title: &str, description: &str, properties: Value) -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties
    })
}

/// JSON Schema of [`JointStateJson`].
pub fn joint_state_schema() -> Value {
    object(
        JOINT_STATE_SCHEMA,
        "Joint state published by the plant once per control period",
        json!({
            "sequence": integer("plant publication counter"),
            "plant_time_ns": integer("plant clock at the sample (ns)"),
            "plant_time_s": number("plant clock at the sample (s)"),
            "publish_time_ns": integer("CLOCK_MONOTONIC at publication (ns)"),
            "status_flags": integer("plant status bits"),
            "q_rad": pair("joint angles q1, q2 (rad)"),
            "qd_rad_s": pair("joint rates (rad/s)")
        }),
    )
}

/// JSON Schema of [`TorqueCommandJson`].
pub fn torque_command_schema() -> Value {
    object(
        TORQUE_COMMAND_SCHEMA,
        "Torque command published by the controller in answer to a joint state",
        json!({
            "sequence": integer("controller publication counter"),
            "state_sequence": integer("sequence of the answered joint state"),
            "state_publish_time_ns": integer("publish time of the answered joint state (ns)"),
            "publish_time_ns": integer("CLOCK_MONOTONIC at publication (ns)"),
            "mode_flags": integer("controller mode bits"),
            "tau_nm": pair("joint torques tau1, tau2 (N·m)")
        }),
    )
}

/// JSON Schema of [`TelemetryJson`].
pub fn telemetry_schema() -> Value {
    object(
        TELEMETRY_SCHEMA,
        "Controller telemetry, one record per control cycle",
        json!({
            "sequence": integer("telemetry counter"),
            "state_sequence": integer("sequence of the joint state used"),
            "time_s": number("control time t_k (s)"),
            "desired_tip_m": point("desired tip position (m)"),
            "actual_tip_m": point("actual tip position (m)"),
            "error_m": point("tip error desired - actual (m)"),
            "path_error_mm": number("path error |desired - actual| (mm)"),
            "q_rad": pair("joint angles (rad)"),
            "qd_rad_s": pair("joint rates (rad/s)"),
            "tau_nm": pair("commanded joint torques (N·m)"),
            "gains": {
                "type": "object",
                "description": "pointwise gains",
                "properties": {
                    "kv1": number("velocity gain x (1/s)"),
                    "kv2": number("velocity gain y (1/s)"),
                    "kp1": number("position gain x (1/s^2)"),
                    "kp2": number("position gain y (1/s^2)")
                }
            },
            "qp_iterations": integer("QP sweeps this cycle"),
            "qp_status": integer("QP status: 0 none, 1 solved, 2 cap, 3 infeasible, 4 not PD, 5 non-finite"),
            "active_bounds": integer("torque bounds active"),
            "fallback": integer("fallback code, 0 = none"),
            "fault_flags": integer("controller fault bits"),
            "compute_ns": integer("compute time, wake-up to publish (ns)"),
            "wakeup_lateness_ns": integer("wake-up lateness (ns, negative = early)"),
            "overruns": integer("overruns since start"),
            "stale_states": integer("stale states since start"),
            "cycles": integer("cycles since start"),
            "publish_time_ns": integer("CLOCK_MONOTONIC at publication (ns)")
        }),
    )
}

/// JSON Schema of `foxglove.PoseInFrame` ([`PoseInFrameJson`]).
pub fn pose_schema() -> Value {
    let time = json!({
        "type": "object",
        "properties": { "sec": { "type": "integer" }, "nsec": { "type": "integer" } }
    });
    let xyz = json!({
        "type": "object",
        "properties": {
            "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" }
        }
    });
    let quat = json!({
        "type": "object",
        "properties": {
            "x": { "type": "number" }, "y": { "type": "number" },
            "z": { "type": "number" }, "w": { "type": "number" }
        }
    });
    object(
        POSE_SCHEMA,
        "A timestamped pose in a named coordinate frame",
        json!({
            "timestamp": time,
            "frame_id": { "type": "string" },
            "pose": {
                "type": "object",
                "properties": { "position": xyz, "orientation": quat }
            }
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_name_every_serialised_field() {
        let cases: [(Value, Value); 4] = [
            (
                joint_state_schema(),
                serde_json::to_value(JointStateJson::from(&JointState::default())).unwrap(),
            ),
            (
                torque_command_schema(),
                serde_json::to_value(TorqueCommandJson::from(&TorqueCommand::default())).unwrap(),
            ),
            (
                telemetry_schema(),
                serde_json::to_value(TelemetryJson::from(&Telemetry::default())).unwrap(),
            ),
            (
                pose_schema(),
                serde_json::to_value(PoseInFrameJson::tip(1, [0.0, 0.0])).unwrap(),
            ),
        ];
        for (schema, value) in cases {
            let props = schema["properties"].as_object().unwrap();
            let fields = value.as_object().unwrap();
            assert_eq!(
                props.keys().collect::<Vec<_>>(),
                fields.keys().collect::<Vec<_>>(),
                "{}",
                schema["title"]
            );
        }
    }

    #[test]
    fn floats_round_trip_exactly() {
        let c = TorqueCommand {
            tau_nm: [0.1 + 0.2, -3.999_999_999_999_999_6],
            ..TorqueCommand::default()
        };
        let text = serde_json::to_string(&TorqueCommandJson::from(&c)).unwrap();
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(
            v["tau_nm"][0].as_f64().unwrap().to_bits(),
            c.tau_nm[0].to_bits()
        );
        assert_eq!(
            v["tau_nm"][1].as_f64().unwrap().to_bits(),
            c.tau_nm[1].to_bits()
        );
    }
}
