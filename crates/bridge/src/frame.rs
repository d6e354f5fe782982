//! What travels over Zenoh: each message's bytes exactly as they lie in
//! shared memory, under a key of its host, robot and topic, with the
//! message's type name as the sample's attachment. The receiving host checks
//! the type name, the size and the layout version before it reads a value
//! (a message of another layout is refused and counted, as on shared
//! memory).
//!
//! ## Keys
//! | key                                   | payload                              |
//! |---------------------------------------|--------------------------------------|
//! | `pointwise/<host>/<robot>/joint_state`| [`JointState`] bytes                 |
//! | `pointwise/<host>/<robot>/torque_cmd` | [`TorqueCommand`] bytes              |
//! | `pointwise/<host>/<robot>/telemetry`  | [`Telemetry`] bytes                  |
//! | `pointwise/<host>/<robot>/bridge`     | [`BridgeStatus`] JSON, once a second |
//! | `pointwise/<host>/<robot>/control`    | queryable: `ControlRequest` bytes in, `ControlResponse` bytes out (`--allow-control` only) |

use pointwise_driver::ipc::{
    ControlRequest, ControlResponse, JointState, LayoutMismatch, Message, Telemetry, Topic,
    TorqueCommand,
};
use serde::{Deserialize, Serialize};
use std::fmt;

/// First chunk of every key.
pub const KEY_ROOT: &str = "pointwise";
/// Topic chunk of the bridge's status key.
pub const STATUS_TOPIC: &str = "bridge";
/// Topic chunk of the control queryable.
pub const CONTROL_TOPIC: &str = "control";

/// A message whose shared-memory bytes are its wire form.
///
/// # Safety
/// Implement only for `#[repr(C)]` types without padding (every byte is a
/// field's byte) whose every bit pattern is a valid value (integers and
/// floats only), so that viewing a value as bytes and reading bytes back as a
/// value are both sound. The driver's messages pin their layouts at compile
/// time (`messages.rs`, checked against `docs/driver.md`).
pub unsafe trait PlainMessage: Message {}

// SAFETY: integers and f64 only, sizes and offsets pinned in messages.rs
// (no padding).
unsafe impl PlainMessage for JointState {}
// SAFETY: as above.
unsafe impl PlainMessage for TorqueCommand {}
// SAFETY: as above.
unsafe impl PlainMessage for Telemetry {}
// SAFETY: integers, f64 and byte arrays only, layout pinned in messages.rs.
unsafe impl PlainMessage for ControlRequest {}
// SAFETY: as above.
unsafe impl PlainMessage for ControlResponse {}

/// A topic the bridge forwards: its key chunk and the two counters every
/// forwarded message carries.
pub trait Forwarded: Topic + PlainMessage {
    /// The topic's key chunk (`joint_state`, `torque_cmd`, `telemetry`).
    const TOPIC: &'static str;
    /// The publisher's counter (count).
    fn sequence(&self) -> u64;
    /// CLOCK_MONOTONIC of the publishing host when it was published (ns).
    fn publish_time_ns(&self) -> u64;
}

impl Forwarded for JointState {
    const TOPIC: &'static str = "joint_state";
    fn sequence(&self) -> u64 {
        self.sequence
    }
    fn publish_time_ns(&self) -> u64 {
        self.publish_time_ns
    }
}

impl Forwarded for TorqueCommand {
    const TOPIC: &'static str = "torque_cmd";
    fn sequence(&self) -> u64 {
        self.sequence
    }
    fn publish_time_ns(&self) -> u64 {
        self.publish_time_ns
    }
}

impl Forwarded for Telemetry {
    const TOPIC: &'static str = "telemetry";
    fn sequence(&self) -> u64 {
        self.sequence
    }
    fn publish_time_ns(&self) -> u64 {
        self.publish_time_ns
    }
}

/// The bytes of `msg` as they are in shared memory.
pub fn bytes_of<T: PlainMessage>(msg: &T) -> &[u8] {
    // SAFETY: `PlainMessage` promises no padding, so all
    // `size_of::<T>()` bytes are initialised; the slice borrows `msg`.
    unsafe { std::slice::from_raw_parts((msg as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// Why a received sample was not taken.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// Its attachment names another type (another layout version's name,
    /// or no pointwise message at all).
    TypeName {
        /// The type this key carries in this build.
        expected: &'static str,
        /// The name it came with (empty without an attachment).
        found: String,
    },
    /// Its size is not this build's size of the message.
    Size {
        /// The message.
        message: &'static str,
        /// This build's size (bytes).
        expected: usize,
        /// The sample's size (bytes).
        found: usize,
    },
    /// The right name and size but another `layout_version` field.
    Layout(LayoutMismatch),
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TypeName { expected, found } => write!(
                f,
                "message type {found:?} where this build reads {expected:?} (another layout version)"
            ),
            Self::Size {
                message,
                expected,
                found,
            } => write!(
                f,
                "{message} of {found} bytes where this build's layout has {expected}"
            ),
            Self::Layout(m) => write!(
                f,
                "{} of layout version {} where this build reads version {}",
                m.message, m.found, m.expected
            ),
        }
    }
}

/// Reads a `T` from a sample's payload after checking its type name (the
/// attachment), its size and its layout version.
pub fn decode<T: PlainMessage>(type_name: Option<&[u8]>, payload: &[u8]) -> Result<T, Refusal> {
    let name = type_name.unwrap_or_default();
    if name != T::TYPE_NAME.as_bytes() {
        return Err(Refusal::TypeName {
            expected: T::TYPE_NAME,
            found: String::from_utf8_lossy(name).chars().take(80).collect(),
        });
    }
    let expected = std::mem::size_of::<T>();
    if payload.len() != expected {
        return Err(Refusal::Size {
            message: T::TYPE_NAME,
            expected,
            found: payload.len(),
        });
    }
    // SAFETY: `payload` holds exactly `size_of::<T>()` bytes and every bit
    // pattern is a valid `T` (`PlainMessage`); the read is unaligned-safe.
    let msg: T = unsafe { std::ptr::read_unaligned(payload.as_ptr().cast::<T>()) };
    msg.check_layout().map_err(Refusal::Layout)?;
    Ok(msg)
}

/// `pointwise/<host>/<robot>/<topic>`.
pub fn key(host: &str, robot: &str, topic: &str) -> String {
    format!("{KEY_ROOT}/{host}/{robot}/{topic}")
}

/// The host, robot and topic of a key made by [`key`].
pub fn split_key(key: &str) -> Option<(&str, &str, &str)> {
    let mut parts = key.split('/');
    let (root, host, robot, topic) = (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
    (root == KEY_ROOT && parts.next().is_none()).then_some((host, robot, topic))
}

/// Checks a host or robot name used as one key chunk: 1 to 64 ASCII
/// letters, digits, `-`, `_` or `.` (no `/`, no Zenoh wildcard or
/// verbatim characters).
pub fn check_key_chunk(what: &str, name: &str) -> Result<(), String> {
    let ok = (1..=64).contains(&name.len())
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
    if ok {
        Ok(())
    } else {
        let shown: String = name.chars().take(40).collect();
        Err(format!(
            "{what} {shown:?} must be 1 to 64 ASCII letters, digits, '-', '_' or '.' (it is one Zenoh key chunk)"
        ))
    }
}

/// Per-topic counts (messages).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicCounts {
    /// Joint states.
    pub joint_state: u64,
    /// Torque commands.
    pub torque_cmd: u64,
    /// Telemetry records.
    pub telemetry: u64,
}

impl TopicCounts {
    /// The three summed.
    pub fn total(&self) -> u64 {
        self.joint_state + self.torque_cmd + self.telemetry
    }

    /// The counter of `topic` (a [`Forwarded::TOPIC`]).
    pub fn of_mut(&mut self, topic: &str) -> Option<&mut u64> {
        match topic {
            "joint_state" => Some(&mut self.joint_state),
            "torque_cmd" => Some(&mut self.torque_cmd),
            "telemetry" => Some(&mut self.telemetry),
            _ => None,
        }
    }
}

/// What a bridge says about one robot, once a second, on
/// `pointwise/<host>/<robot>/bridge` (JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeStatus {
    /// The bridge's host name (the key's `<host>`).
    pub host: String,
    /// The robot (the key's `<robot>`).
    pub robot: String,
    /// The robot's iceoryx2 service prefix on its host.
    pub prefix: String,
    /// The layout version the bridge forwards (its build's).
    pub layout_version: u32,
    /// Unix time minus CLOCK_MONOTONIC on the bridge's host (ns): turns the
    /// messages' monotonic stamps into Unix times on another host.
    pub unix_minus_monotonic_ns: i128,
    /// `--rate`: most messages per topic and second forwarded (Hz); `None`
    /// forwards every message.
    pub rate_hz: Option<f64>,
    /// Messages sent to Zenoh.
    pub forwarded: TopicCounts,
    /// Messages left out by `--rate`.
    pub decimated: TopicCounts,
    /// Messages the network could not take (the bridge's queue was full).
    pub dropped: TopicCounts,
    /// Messages refused on shared memory for a foreign layout version.
    pub refused: TopicCounts,
    /// Whether the control service is reachable through this bridge.
    pub control: bool,
    /// Seconds since the bridge subscribed to the robot (s).
    pub uptime_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use pointwise_driver::ipc::{JOINTS, LAYOUT_VERSION};

    #[test]
    fn a_message_round_trips_through_its_bytes() {
        let mut t = Telemetry {
            sequence: 42,
            fault_flags: 3,
            ..Telemetry::default()
        };
        t.tau_nm[0] = -1.25;
        let back: Telemetry = decode(Some(Telemetry::TYPE_NAME.as_bytes()), bytes_of(&t)).unwrap();
        assert_eq!(back, t);
        assert_eq!(bytes_of(&t).len(), std::mem::size_of::<Telemetry>());
    }

    #[test]
    fn another_type_name_size_or_layout_version_is_refused() {
        let s = JointState::new(7, 0, [0.1; JOINTS], [0.0; JOINTS]);
        let bytes = bytes_of(&s).to_vec();
        let name = JointState::TYPE_NAME.as_bytes();
        let wrong = decode::<JointState>(Some(b"pointwise_JointState_v999"), &bytes);
        assert!(matches!(wrong, Err(Refusal::TypeName { .. })), "{wrong:?}");
        assert!(matches!(
            decode::<JointState>(None, &bytes),
            Err(Refusal::TypeName { .. })
        ));
        assert!(matches!(
            decode::<JointState>(Some(name), &bytes[..40]),
            Err(Refusal::Size { found: 40, .. })
        ));
        let mut other = s;
        other.layout_version = LAYOUT_VERSION + 1;
        match decode::<JointState>(Some(name), bytes_of(&other)) {
            Err(Refusal::Layout(m)) => assert_eq!(m.found, LAYOUT_VERSION + 1),
            r => panic!("{r:?}"),
        }
        assert_eq!(decode::<JointState>(Some(name), &bytes).unwrap(), s);
    }

    #[test]
    fn keys_split_back_into_host_robot_and_topic() {
        let k = key("cell-3", "scara", Telemetry::TOPIC);
        assert_eq!(k, "pointwise/cell-3/scara/telemetry");
        assert_eq!(split_key(&k), Some(("cell-3", "scara", "telemetry")));
        assert_eq!(split_key("pointwise/a/b"), None);
        assert_eq!(split_key("other/a/b/c"), None);
        assert!(check_key_chunk("host", "cell-3.lab_2").is_ok());
        for bad in ["", "a/b", "a*", "$x", "a b"] {
            assert!(check_key_chunk("host", bad).is_err(), "{bad:?}");
        }
    }
}
