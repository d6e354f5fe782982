//! The JSON messages of the recorder's own channels, their JSON Schemas
//! derived from the types (`schemars`), and their Foxglove [`Encode`].
//!
//! * Field names keep the wire names and their unit suffixes; every field is
//!   required and no other field is allowed (`additionalProperties: false`),
//!   so a schema validator rejects `{}` and any misspelt field.
//! * Floats are written in Rust's shortest round-trip form (parsing one back
//!   gives the exact `f64` that crossed the shared memory). A non-finite float
//!   is written `null` (JSON has no NaN): [`Real`]'s schema is
//!   `number or null`.
//! * Bit sets are written twice: the raw integer (`status_flags`,
//!   `mode_flags`, `fault_flags`) and a table of named booleans beside it
//!   (`status`, `mode`, `faults`), one per bit the wire defines.
//! * `publish_time_ns` stays the sender's CLOCK_MONOTONIC stamp; the MCAP log
//!   and publish times are Unix-epoch (see [`crate::clock`]).

use foxglove::bytes::BufMut;
use foxglove::{Encode, Schema};
use pointwise_driver::ipc::{
    fault, mode, status, JointState, Telemetry, TorqueCommand, MAX_JOINTS, MAX_TASK_DIMENSION,
};
use schemars::{json_schema, JsonSchema, SchemaGenerator};
use serde::Serialize;
use std::borrow::Cow;

/// Schema name of the joint-state channel.
pub const JOINT_STATE_SCHEMA: &str = "pointwise.JointState";
/// Schema name of the torque-command channel.
pub const TORQUE_COMMAND_SCHEMA: &str = "pointwise.TorqueCommand";
/// Schema name of the telemetry channel.
pub const TELEMETRY_SCHEMA: &str = "pointwise.Telemetry";

/// A float as JSON: a number, or `null` when it is not finite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Real(pub f64);

impl JsonSchema for Real {
    fn schema_name() -> Cow<'static, str> {
        "Real".into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> schemars::Schema {
        json_schema!({
            "type": ["number", "null"],
            "description": "a float; null when it was not finite (NaN or infinite)"
        })
    }
}

/// The first `count` entries (at most all) of a wire array, as JSON reals:
/// only the arm's joints (or the task's coordinates) are recorded.
fn reals<const N: usize>(v: &[f64; N], count: u32) -> Vec<Real> {
    v[..(count as usize).min(N)]
        .iter()
        .copied()
        .map(Real)
        .collect()
}

/// Generates a table of named booleans decoded from a bit set: the struct,
/// one documented field per bit, and its `From<u32>`.
macro_rules! flag_table {
    ($(#[$meta:meta])* $name:ident { $($(#[$doc:meta])* $field:ident = $bit:path),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            $($(#[$doc])* pub $field: bool,)+
        }

        impl From<u32> for $name {
            fn from(bits: u32) -> Self {
                Self { $($field: bits & $bit != 0,)+ }
            }
        }

        impl $name {
            /// The names of the bits that are set, in bit order.
            pub fn set_names(&self) -> Vec<&'static str> {
                let mut names = Vec::new();
                $(if self.$field { names.push(stringify!($field)); })+
                names
            }
        }
    };
}

flag_table! {
    /// The plant's `status_flags`, decoded.
    PlantStatus {
        /// The plant's command watchdog fired (safe fallback torque).
        fault_watchdog = status::FAULT_WATCHDOG,
        /// A joint sensor is faulty.
        fault_sensor = status::FAULT_SENSOR,
        /// The last command exceeded the limits and was clipped.
        saturated_command = status::SATURATED_COMMAND,
        /// The plant runs in lockstep (simulated time).
        lockstep = status::LOCKSTEP,
        /// The command applied was older than the previous state.
        stale_command = status::STALE_COMMAND,
        /// A joint reached its mechanical limit.
        joint_limit = status::JOINT_LIMIT,
        /// The driver holds the arm with its safe action.
        held = status::HELD,
    }
}

flag_table! {
    /// The controller's `mode_flags`, decoded.
    ControllerMode {
        /// Normal closed-loop control.
        active = mode::ACTIVE,
        /// Bringing the arm to rest.
        safe_stop = mode::SAFE_STOP,
        /// The answered state was refused; the torque is the safe action.
        fault = mode::FAULT,
        /// A torque component sits on its bound.
        saturated = mode::SATURATED,
        /// A fallback law computed the torque.
        fallback = mode::FALLBACK,
        /// The controller is inactive (lifecycle).
        inactive = mode::INACTIVE,
        /// An operator stopped the controller.
        operator_stop = mode::OPERATOR_STOP,
    }
}

flag_table! {
    /// The controller's `fault_flags`, decoded.
    ControllerFaults {
        /// The state was stale.
        stale_state = fault::STALE_STATE,
        /// A cycle overran its deadline.
        overrun = fault::OVERRUN,
        /// The QP gave no usable solution.
        qp_failed = fault::QP_FAILED,
        /// The plant reported a fault.
        plant_fault = fault::PLANT_FAULT,
        /// No fresh state for the state timeout.
        no_state = fault::NO_STATE,
        /// The safe action was commanded.
        safe_stop = fault::SAFE_STOP,
        /// The state was non-finite, out of limits or flagged faulty.
        bad_state = fault::BAD_STATE,
        /// The state's sequence went backwards or jumped ahead.
        out_of_sequence = fault::OUT_OF_SEQUENCE,
        /// A fault is latched until restart.
        latched = fault::LATCHED,
        /// The controller is inactive.
        inactive = fault::INACTIVE,
        /// An operator stopped the controller.
        operator_stop = fault::OPERATOR_STOP,
        /// First cycle after a change through the control service.
        reconfigured = fault::RECONFIGURED,
        /// The run has lost its path.
        tracking_lost = fault::TRACKING_LOST,
    }
}

/// A point in the base frame (m); the planar SCARA's has z = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PointM {
    /// x (m).
    pub x: Real,
    /// y (m).
    pub y: Real,
    /// z (m).
    pub z: Real,
}

impl From<[f64; 3]> for PointM {
    fn from(p: [f64; 3]) -> Self {
        Self {
            x: Real(p[0]),
            y: Real(p[1]),
            z: Real(p[2]),
        }
    }
}

/// A joint state as recorded (`pointwise.JointState`).
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "pointwise.JointState")]
pub struct JointStateMessage {
    /// Plant publication counter.
    pub sequence: u64,
    /// Plant clock at the sample (ns); simulated time in lockstep.
    pub plant_time_ns: u64,
    /// Plant clock at the sample (s).
    pub plant_time_s: f64,
    /// CLOCK_MONOTONIC at publication (ns).
    pub publish_time_ns: u64,
    /// Plant status bits (raw).
    pub status_flags: u32,
    /// Plant status bits, decoded.
    pub status: PlantStatus,
    /// Joints of the arm (count).
    pub joint_count: u32,
    /// Joint angles q1..qN (rad), `joint_count` of them.
    #[schemars(length(max = MAX_JOINTS))]
    pub q_rad: Vec<Real>,
    /// Joint rates (rad/s), `joint_count` of them.
    #[schemars(length(max = MAX_JOINTS))]
    pub qd_rad_s: Vec<Real>,
}

impl From<&JointState> for JointStateMessage {
    fn from(m: &JointState) -> Self {
        Self {
            sequence: m.sequence,
            plant_time_ns: m.plant_time_ns,
            plant_time_s: m.plant_time_ns as f64 * 1e-9,
            publish_time_ns: m.publish_time_ns,
            status_flags: m.status_flags,
            status: m.status_flags.into(),
            joint_count: m.joint_count,
            q_rad: reals(&m.q_rad, m.joint_count),
            qd_rad_s: reals(&m.qd_rad_s, m.joint_count),
        }
    }
}

/// A torque command as recorded (`pointwise.TorqueCommand`).
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "pointwise.TorqueCommand")]
pub struct TorqueCommandMessage {
    /// Controller publication counter.
    pub sequence: u64,
    /// Sequence of the answered joint state.
    pub state_sequence: u64,
    /// CLOCK_MONOTONIC publish time of the answered joint state (ns).
    pub state_publish_time_ns: u64,
    /// CLOCK_MONOTONIC at publication (ns).
    pub publish_time_ns: u64,
    /// Controller mode bits (raw).
    pub mode_flags: u32,
    /// Controller mode bits, decoded.
    pub mode: ControllerMode,
    /// Joints of the arm (count).
    pub joint_count: u32,
    /// Joint torques tau1..tauN (N·m), `joint_count` of them.
    #[schemars(length(max = MAX_JOINTS))]
    pub tau_nm: Vec<Real>,
}

impl From<&TorqueCommand> for TorqueCommandMessage {
    fn from(m: &TorqueCommand) -> Self {
        Self {
            sequence: m.sequence,
            state_sequence: m.state_sequence,
            state_publish_time_ns: m.state_publish_time_ns,
            publish_time_ns: m.publish_time_ns,
            mode_flags: m.mode_flags,
            mode: m.mode_flags.into(),
            joint_count: m.joint_count,
            tau_nm: reals(&m.tau_nm, m.joint_count),
        }
    }
}

/// A telemetry record as recorded (`pointwise.Telemetry`).
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "pointwise.Telemetry")]
pub struct TelemetryMessage {
    /// Telemetry counter.
    pub sequence: u64,
    /// Sequence of the joint state used.
    pub state_sequence: u64,
    /// Control time t_k (s).
    pub time_s: Real,
    /// Joints of the arm (count).
    pub joint_count: u32,
    /// Coordinates of the law's task (count).
    pub task_dimension: u32,
    /// Desired tip position (m).
    pub desired_tip_m: PointM,
    /// Actual tip position (m).
    pub actual_tip_m: PointM,
    /// Tip error desired − actual (m).
    pub error_m: PointM,
    /// Path error |desired − actual| (mm).
    pub path_error_mm: Real,
    /// The law's task error in its task coordinates, `task_dimension` of them.
    #[schemars(length(max = MAX_TASK_DIMENSION))]
    pub task_error: Vec<Real>,
    /// Joint angles (rad), `joint_count` of them.
    #[schemars(length(max = MAX_JOINTS))]
    pub q_rad: Vec<Real>,
    /// Joint rates (rad/s), `joint_count` of them.
    #[schemars(length(max = MAX_JOINTS))]
    pub qd_rad_s: Vec<Real>,
    /// Commanded joint torques (N·m), `joint_count` of them.
    #[schemars(length(max = MAX_JOINTS))]
    pub tau_nm: Vec<Real>,
    /// Velocity gains per task coordinate (1/s; SCARA: kv1, kv2).
    #[schemars(length(max = MAX_TASK_DIMENSION))]
    pub kv_per_s: Vec<Real>,
    /// Position gains per task coordinate (1/s²; SCARA: kp1, kp2).
    #[schemars(length(max = MAX_TASK_DIMENSION))]
    pub kp_per_s2: Vec<Real>,
    /// QP sweeps this cycle.
    pub qp_iterations: u32,
    /// QP status: 0 none, 1 solved, 2 cap, 3 infeasible, 4 not PD, 5 non-finite.
    pub qp_status: u32,
    /// Bit mask of the joints whose torque sits on its bound.
    pub active_bounds: u32,
    /// Fallback code, 0 = none.
    pub fallback: u32,
    /// Controller fault bits (raw).
    pub fault_flags: u32,
    /// Controller fault bits, decoded.
    pub faults: ControllerFaults,
    /// Compute time, wake-up to publish (ns).
    pub compute_ns: u64,
    /// Wake-up lateness (ns, negative = early).
    pub wakeup_lateness_ns: i64,
    /// Overruns since start.
    pub overruns: u64,
    /// Stale states since start.
    pub stale_states: u64,
    /// Cycles since start.
    pub cycles: u64,
    /// CLOCK_MONOTONIC at publication (ns).
    pub publish_time_ns: u64,
}

impl From<&Telemetry> for TelemetryMessage {
    fn from(m: &Telemetry) -> Self {
        Self {
            sequence: m.sequence,
            state_sequence: m.state_sequence,
            time_s: Real(m.time_s),
            joint_count: m.joint_count,
            task_dimension: m.task_dimension,
            desired_tip_m: m.desired_tip_m.into(),
            actual_tip_m: m.actual_tip_m.into(),
            error_m: m.error_m.into(),
            path_error_mm: Real(m.error_m[0].hypot(m.error_m[1]).hypot(m.error_m[2]) * 1e3),
            task_error: reals(&m.task_error, m.task_dimension),
            q_rad: reals(&m.q_rad, m.joint_count),
            qd_rad_s: reals(&m.qd_rad_s, m.joint_count),
            tau_nm: reals(&m.tau_nm, m.joint_count),
            kv_per_s: reals(&m.kv_per_s, m.task_dimension),
            kp_per_s2: reals(&m.kp_per_s2, m.task_dimension),
            qp_iterations: m.qp_iterations,
            qp_status: m.qp_status,
            active_bounds: m.active_bounds,
            fallback: m.fallback,
            fault_flags: m.fault_flags,
            faults: m.fault_flags.into(),
            compute_ns: m.compute_ns,
            wakeup_lateness_ns: m.wakeup_lateness_ns,
            overruns: m.overruns,
            stale_states: m.stale_states,
            cycles: m.cycles,
            publish_time_ns: m.publish_time_ns,
        }
    }
}

/// The JSON Schema of `T` as bytes: draft 2020-12, subschemas inlined
/// (Foxglove resolves no `$ref`), titled by the type's `schemars(title)`.
pub fn json_schema_of<T: JsonSchema>() -> Vec<u8> {
    let settings = schemars::generate::SchemaSettings::draft2020_12().with(|s| {
        s.inline_subschemas = true;
    });
    let schema = settings.into_generator().into_root_schema_for::<T>();
    serde_json::to_vec(&schema).expect("a JSON Schema serialises")
}

/// Implements Foxglove's [`Encode`] for a message: JSON, with the schema
/// derived from the type under the given name.
macro_rules! json_encode {
    ($ty:ty => $name:expr) => {
        impl Encode for $ty {
            type Error = serde_json::Error;

            fn get_schema() -> Option<Schema> {
                Some(Schema::new($name, "jsonschema", json_schema_of::<$ty>()))
            }

            fn get_message_encoding() -> String {
                "json".into()
            }

            fn encode(&self, buf: &mut impl BufMut) -> Result<(), Self::Error> {
                serde_json::to_writer(buf.writer(), self)
            }
        }
    };
}

json_encode!(JointStateMessage => JOINT_STATE_SCHEMA);
json_encode!(TorqueCommandMessage => TORQUE_COMMAND_SCHEMA);
json_encode!(TelemetryMessage => TELEMETRY_SCHEMA);

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    fn schema<T: Encode>() -> Value {
        serde_json::from_slice(&T::get_schema().unwrap().data).unwrap()
    }

    /// Every serialised field is in `properties` and in `required`, and
    /// nothing else is allowed, at every level of nesting.
    fn every_field_required(schema: &Value, value: &Value, at: &str) {
        let Some(fields) = value.as_object() else {
            return;
        };
        let props = schema["properties"]
            .as_object()
            .unwrap_or_else(|| panic!("{at}"));
        let required: Vec<&str> = schema["required"]
            .as_array()
            .unwrap_or_else(|| panic!("{at} has no required list"))
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(schema["additionalProperties"], false, "{at}");
        assert_eq!(props.len(), fields.len(), "{at}");
        for (name, v) in fields {
            assert!(props.contains_key(name), "{at}.{name} not in the schema");
            assert!(
                required.contains(&name.as_str()),
                "{at}.{name} not required"
            );
            every_field_required(&props[name], v, &format!("{at}.{name}"));
        }
    }

    #[test]
    fn derived_schemas_require_every_field_and_nothing_else() {
        let t = Telemetry {
            fault_flags: fault::OVERRUN | fault::TRACKING_LOST,
            ..Telemetry::default()
        };
        let cases = [
            (
                schema::<JointStateMessage>(),
                serde_json::to_value(JointStateMessage::from(&JointState::default())).unwrap(),
            ),
            (
                schema::<TorqueCommandMessage>(),
                serde_json::to_value(TorqueCommandMessage::from(&TorqueCommand::default()))
                    .unwrap(),
            ),
            (
                schema::<TelemetryMessage>(),
                serde_json::to_value(TelemetryMessage::from(&t)).unwrap(),
            ),
        ];
        for (schema, value) in cases {
            let title = schema["title"].as_str().unwrap().to_string();
            every_field_required(&schema, &value, &title);
        }
    }

    #[test]
    fn schema_names_are_the_pointwise_ones() {
        assert_eq!(
            JointStateMessage::get_schema().unwrap().name,
            "pointwise.JointState"
        );
        assert_eq!(TelemetryMessage::get_message_encoding(), "json");
    }

    #[test]
    fn flags_decode_into_named_booleans_beside_the_raw_bits() {
        let t = Telemetry {
            fault_flags: fault::QP_FAILED | fault::LATCHED,
            ..Telemetry::default()
        };
        let v = serde_json::to_value(TelemetryMessage::from(&t)).unwrap();
        assert_eq!(v["fault_flags"], fault::QP_FAILED | fault::LATCHED);
        assert_eq!(v["faults"]["qp_failed"], true);
        assert_eq!(v["faults"]["latched"], true);
        assert_eq!(v["faults"]["overrun"], false);
        let names = ControllerFaults::from(t.fault_flags).set_names();
        assert_eq!(names, ["qp_failed", "latched"]);
        assert_eq!(
            ControllerMode::from(mode::ACTIVE | mode::SATURATED).set_names(),
            ["active", "saturated"]
        );
        assert!(PlantStatus::from(status::LOCKSTEP).lockstep);
    }

    /// The decoded table and the driver's one list of fault names cannot
    /// drift apart: every named bit decodes to exactly its own field.
    #[test]
    fn every_fault_bit_the_driver_names_is_decoded_under_that_name() {
        for (bit, name) in fault::NAMES {
            let lower = name.to_ascii_lowercase();
            assert_eq!(ControllerFaults::from(bit).set_names(), [lower.as_str()]);
        }
        let all = fault::NAMES.iter().fold(0, |acc, (bit, _)| acc | bit);
        assert_eq!(
            ControllerFaults::from(all).set_names().len(),
            fault::NAMES.len()
        );
    }

    #[test]
    fn floats_round_trip_exactly_and_non_finite_ones_are_null() {
        let c = TorqueCommand {
            tau_nm: pointwise_driver::ipc::messages::padded([0.1 + 0.2, -3.999_999_999_999_999_6]),
            ..TorqueCommand::default()
        };
        let text = serde_json::to_string(&TorqueCommandMessage::from(&c)).unwrap();
        let v: Value = serde_json::from_str(&text).unwrap();
        for j in 0..2 {
            assert_eq!(
                v["tau_nm"][j].as_f64().unwrap().to_bits(),
                c.tau_nm[j].to_bits()
            );
        }
        let s = JointState::new(0, 0, [f64::NAN, f64::INFINITY], [0.0; 2]);
        let v = serde_json::to_value(JointStateMessage::from(&s)).unwrap();
        assert!(v["q_rad"][0].is_null() && v["q_rad"][1].is_null());
    }

    #[test]
    fn only_the_arms_joints_and_the_tasks_coordinates_are_recorded() {
        let s = JointState::new(3, 0, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], [0.0; 7]);
        let v = serde_json::to_value(JointStateMessage::from(&s)).unwrap();
        assert_eq!(v["joint_count"], 7);
        assert_eq!(v["q_rad"].as_array().unwrap().len(), 7);
        assert_eq!(v["q_rad"][6], 0.7);
        let mut t = Telemetry::default();
        t.set_scara_gains([1.0, 2.0, 3.0, 4.0]);
        t.set_planar_tip([0.5, 0.0], [0.5, 0.003], [0.0, -0.003]);
        let v = serde_json::to_value(TelemetryMessage::from(&t)).unwrap();
        assert_eq!(v["kv_per_s"], serde_json::json!([1.0, 2.0]));
        assert_eq!(v["kp_per_s2"], serde_json::json!([3.0, 4.0]));
        assert_eq!(v["task_error"], serde_json::json!([0.0, -0.003]));
        assert_eq!(v["tau_nm"].as_array().unwrap().len(), 2);
        assert_eq!(v["actual_tip_m"]["z"], 0.0);
        assert!((v["path_error_mm"].as_f64().unwrap() - 3.0).abs() < 1e-12);
        // A receiver's bound on the count: never past the wire array.
        let mut wide = t;
        wide.joint_count = 1000;
        let v = serde_json::to_value(TelemetryMessage::from(&wide)).unwrap();
        assert_eq!(v["q_rad"].as_array().unwrap().len(), MAX_JOINTS);
    }
}
