//! JSON encodings of the wire messages and their JSON Schemas, as written to
//! the MCAP channels. Foxglove decodes `json` channels with a `jsonschema`
//! schema without any plugin, so every field below is plottable by its path,
//! e.g. `/pointwise/scara/telemetry.actual_tip_m.x`.
//!
//! Field names keep the wire names and their unit suffixes. Floats are written
//! in Rust's shortest round-trip form, so parsing a value back gives the exact
//! `f64` that crossed the shared memory. Non-finite floats become `null`
//! (JSON has no NaN).
//!
//! Each JSON shape is one table (`json_shape!`): a row per field with its
//! name, type, the wire value it carries and its schema description. The
//! struct, its `From` the wire message and its schema's `properties` are
//! generated from that row, so a field is named once here (beside the wire
//! field it comes from) and the schema cannot miss or misname a field. The
//! Foxglove pose is not ours and stays written out by hand.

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

/// Generates, from one table, a JSON shape: the struct (each field documented
/// with its schema description), its conversion from the source value, and
/// the JSON Schema `properties` of its fields. One row per field:
///
/// `name: Type = value, kind("description")`, where `value` is an expression
/// in the source (bound to the name given after `from`) and `kind` a function
/// of the description giving the field's schema ([`integer`], [`number`],
/// [`pair`], [`point`], [`gains`]).
macro_rules! json_shape {
    (
        $(#[$meta:meta])*
        $shape:ident from $source:ty as $m:ident {
            $($field:ident: $ty:ty = $value:expr, $kind:ident($description:literal)),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, Serialize)]
        pub struct $shape {
            $(#[doc = $description] pub $field: $ty,)+
        }

        impl From<$source> for $shape {
            fn from($m: $source) -> Self {
                Self { $($field: $value,)+ }
            }
        }

        impl $shape {
            /// JSON Schema of each field, by field name.
            pub fn properties() -> Value {
                let mut p = serde_json::Map::new();
                $(p.insert(stringify!($field).into(), $kind($description));)+
                Value::Object(p)
            }
        }
    };
}

json_shape! {
    /// A planar point (m).
    PointM from [f64; 2] as p {
        x: f64 = p[0], number("x (m)"),
        y: f64 = p[1], number("y (m)"),
    }
}

json_shape! {
    /// The four pointwise gains.
    GainsJson from [f64; 4] as g {
        kv1: f64 = g[0], number("velocity gain x (1/s)"),
        kv2: f64 = g[1], number("velocity gain y (1/s)"),
        kp1: f64 = g[2], number("position gain x (1/s^2)"),
        kp2: f64 = g[3], number("position gain y (1/s^2)"),
    }
}

json_shape! {
    /// JSON form of a [`JointState`].
    JointStateJson from &JointState as m {
        sequence: u64 = m.sequence, integer("plant publication counter"),
        plant_time_ns: u64 = m.plant_time_ns, integer("plant clock at the sample (ns)"),
        plant_time_s: f64 = m.plant_time_ns as f64 * 1e-9, number("plant clock at the sample (s)"),
        publish_time_ns: u64 = m.publish_time_ns, integer("CLOCK_MONOTONIC at publication (ns)"),
        status_flags: u32 = m.status_flags, integer("plant status bits"),
        q_rad: [f64; 2] = m.q_rad, pair("joint angles q1, q2 (rad)"),
        qd_rad_s: [f64; 2] = m.qd_rad_s, pair("joint rates (rad/s)"),
    }
}

json_shape! {
    /// JSON form of a [`TorqueCommand`].
    TorqueCommandJson from &TorqueCommand as m {
        sequence: u64 = m.sequence, integer("controller publication counter"),
        state_sequence: u64 = m.state_sequence, integer("sequence of the answered joint state"),
        state_publish_time_ns: u64 = m.state_publish_time_ns,
            integer("publish time of the answered joint state (ns)"),
        publish_time_ns: u64 = m.publish_time_ns, integer("CLOCK_MONOTONIC at publication (ns)"),
        mode_flags: u32 = m.mode_flags, integer("controller mode bits"),
        tau_nm: [f64; 2] = m.tau_nm, pair("joint torques tau1, tau2 (N·m)"),
    }
}

json_shape! {
    /// JSON form of a [`Telemetry`] record.
    TelemetryJson from &Telemetry as m {
        sequence: u64 = m.sequence, integer("telemetry counter"),
        state_sequence: u64 = m.state_sequence, integer("sequence of the joint state used"),
        time_s: f64 = m.time_s, number("control time t_k (s)"),
        desired_tip_m: PointM = m.desired_tip_m.into(), point("desired tip position (m)"),
        actual_tip_m: PointM = m.actual_tip_m.into(), point("actual tip position (m)"),
        error_m: PointM = m.error_m.into(), point("tip error desired - actual (m)"),
        path_error_mm: f64 = m.error_m[0].hypot(m.error_m[1]) * 1e3,
            number("path error |desired - actual| (mm)"),
        q_rad: [f64; 2] = m.q_rad, pair("joint angles (rad)"),
        qd_rad_s: [f64; 2] = m.qd_rad_s, pair("joint rates (rad/s)"),
        tau_nm: [f64; 2] = m.tau_nm, pair("commanded joint torques (N·m)"),
        gains: GainsJson = m.gains.into(), gains("pointwise gains"),
        qp_iterations: u32 = m.qp_iterations, integer("QP sweeps this cycle"),
        qp_status: u32 = m.qp_status,
            integer("QP status: 0 none, 1 solved, 2 cap, 3 infeasible, 4 not PD, 5 non-finite"),
        active_bounds: u32 = m.active_bounds, integer("torque bounds active"),
        fallback: u32 = m.fallback, integer("fallback code, 0 = none"),
        fault_flags: u32 = m.fault_flags, integer("controller fault bits"),
        compute_ns: u64 = m.compute_ns, integer("compute time, wake-up to publish (ns)"),
        wakeup_lateness_ns: i64 = m.wakeup_lateness_ns,
            integer("wake-up lateness (ns, negative = early)"),
        overruns: u64 = m.overruns, integer("overruns since start"),
        stale_states: u64 = m.stale_states, integer("stale states since start"),
        cycles: u64 = m.cycles, integer("cycles since start"),
        publish_time_ns: u64 = m.publish_time_ns, integer("CLOCK_MONOTONIC at publication (ns)"),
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

/// A nested object with these `properties`.
fn nested(description: &str, properties: Value) -> Value {
    json!({
        "type": "object",
        "description": description,
        "properties": properties
    })
}

fn point(description: &str) -> Value {
    nested(description, PointM::properties())
}

fn gains(description: &str) -> Value {
    nested(description, GainsJson::properties())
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
        JointStateJson::properties(),
    )
}

/// JSON Schema of [`TorqueCommandJson`].
pub fn torque_command_schema() -> Value {
    object(
        TORQUE_COMMAND_SCHEMA,
        "Torque command published by the controller in answer to a joint state",
        TorqueCommandJson::properties(),
    )
}

/// JSON Schema of [`TelemetryJson`].
pub fn telemetry_schema() -> Value {
    object(
        TELEMETRY_SCHEMA,
        "Controller telemetry, one record per control cycle",
        TelemetryJson::properties(),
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
