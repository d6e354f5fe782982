//! The operator's messages: a [`ControlRequest`] to a robot's control
//! service and its [`ControlResponse`], with the text fields' helpers and
//! their layout pins.

use iceoryx2::prelude::ZeroCopySend;

use super::*;

/// Bytes of [`ControlRequest::robot`] and [`ControlRequest::key`].
pub const CONTROL_NAME_BYTES: usize = 64;
/// Bytes of [`ControlRequest::value`].
pub const CONTROL_VALUE_BYTES: usize = 128;
/// Bytes of [`ControlResponse::law`].
pub const CONTROL_LAW_BYTES: usize = 32;
/// Bytes of [`ControlResponse::text`].
pub const CONTROL_TEXT_BYTES: usize = 4096;

/// `text` in a NUL-padded byte field, cut at a character boundary to fit
/// (the last byte always stays NUL); returns the bytes written.
pub fn write_text<const N: usize>(field: &mut [u8; N], text: &str) -> usize {
    let mut end = text.len().min(N - 1);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    field.fill(0);
    field[..end].copy_from_slice(&text.as_bytes()[..end]);
    end
}

/// The text of a NUL-padded byte field (up to the first NUL); `None` when
/// it is not UTF-8.
pub fn read_text<const N: usize>(field: &[u8; N]) -> Option<&str> {
    let end = field.iter().position(|b| *b == 0).unwrap_or(N);
    core::str::from_utf8(&field[..end]).ok()
}

/// A request to a robot's control service (operator tools to the
/// controller), answered by one [`ControlResponse`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pointwise_ControlRequest_v2")]
pub struct ControlRequest {
    /// Layout version of this message (unitless, must equal [`LAYOUT_VERSION`]).
    pub layout_version: u32,
    /// What is asked (unitless code, see [`request`]).
    pub kind: u32,
    /// The client's request counter, echoed in the response (count).
    pub sequence: u64,
    /// CLOCK_MONOTONIC when the request was sent (ns).
    pub send_time_ns: u64,
    /// The robot the request is meant for, NUL-padded UTF-8; a controller
    /// of another robot refuses it.
    pub robot: [u8; CONTROL_NAME_BYTES],
    /// The parameter's key, e.g. `law.kv`, NUL-padded UTF-8 (PARAM_GET, PARAM_SET).
    pub key: [u8; CONTROL_NAME_BYTES],
    /// The new value as TOML, e.g. `[50.0, 50.0]` or `"rmac"`, NUL-padded
    /// UTF-8 (PARAM_SET; SWITCH: the law's name).
    pub value: [u8; CONTROL_VALUE_BYTES],
}

impl ControlRequest {
    /// A request of `kind` for `robot` with `key` and `value` (cut to fit).
    pub fn new(kind: u32, sequence: u64, robot: &str, key: &str, value: &str) -> Self {
        let mut r = Self {
            layout_version: LAYOUT_VERSION,
            kind,
            sequence,
            send_time_ns: 0,
            robot: [0; CONTROL_NAME_BYTES],
            key: [0; CONTROL_NAME_BYTES],
            value: [0; CONTROL_VALUE_BYTES],
        };
        write_text(&mut r.robot, robot);
        write_text(&mut r.key, key);
        write_text(&mut r.value, value);
        r
    }
}

impl Message for ControlRequest {
    const TYPE_NAME: &'static str = "pointwise_ControlRequest_v2";
    #[inline]
    fn layout_version(&self) -> u32 {
        self.layout_version
    }
}

/// The controller's answer to a [`ControlRequest`]: the outcome, what the
/// request changed, and the controller's status at the moment of answering.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pointwise_ControlResponse_v2")]
pub struct ControlResponse {
    /// Layout version of this message (unitless, must equal [`LAYOUT_VERSION`]).
    pub layout_version: u32,
    /// Done or refused (unitless code, see [`outcome`]).
    pub outcome: u32,
    /// `sequence` of the answered request (count).
    pub request_sequence: u64,
    /// Lifecycle after the request (unitless code, see [`lifecycle`]).
    pub lifecycle: u32,
    /// 0 realtime, 1 lockstep (unitless code).
    pub clock: u32,
    /// Telemetry fault bits of the controller's last cycle (bit set, see [`fault`]).
    pub fault_flags: u32,
    /// `status_flags` of the last state received (bit set, see [`status`]):
    /// the plant's watchdog as the plant reports it.
    pub plant_status_flags: u32,
    /// Process id of the controller (count).
    pub server_pid: u32,
    /// Bytes of `text` in use, before its NUL padding (count).
    pub text_len: u32,
    /// Control cycles so far (count).
    pub cycles: u64,
    /// Cycles past their deadline so far (count).
    pub overruns: u64,
    /// Periods without a fresh state so far (count).
    pub stale_states: u64,
    /// States refused by the supervisor so far (count).
    pub state_faults: u64,
    /// Safe-action commands so far (count).
    pub safe_commands: u64,
    /// Changes made through the control service so far (count).
    pub changes: u64,
    /// For a change: `sequence` of the last state answered before it took
    /// effect; commands answering later states follow it (count).
    /// `u64::MAX` when the request changed nothing.
    pub effective_after_state: u64,
    /// `sequence` of the last state received, `u64::MAX` before the first (count).
    pub last_state_sequence: u64,
    /// Age of the last state received when answering (ns), `u64::MAX`
    /// before the first.
    pub last_state_age_ns: u64,
    /// Control cycles per second over the last whole second (Hz).
    pub rate_hz: f64,
    /// CLOCK_MONOTONIC when the response was sent (ns).
    pub publish_time_ns: u64,
    /// Name of the law running after the request, e.g. `pd-optimal`,
    /// NUL-padded UTF-8.
    pub law: [u8; CONTROL_LAW_BYTES],
    /// The answer as NUL-padded UTF-8: the reason of a refusal, the value of
    /// a get (TOML), the configuration of a dump (TOML), or what changed.
    pub text: [u8; CONTROL_TEXT_BYTES],
}

impl Default for ControlResponse {
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            outcome: outcome::DONE,
            request_sequence: 0,
            lifecycle: lifecycle::ACTIVE,
            clock: 0,
            fault_flags: 0,
            plant_status_flags: 0,
            server_pid: 0,
            text_len: 0,
            cycles: 0,
            overruns: 0,
            stale_states: 0,
            state_faults: 0,
            safe_commands: 0,
            changes: 0,
            effective_after_state: u64::MAX,
            last_state_sequence: u64::MAX,
            last_state_age_ns: u64::MAX,
            rate_hz: 0.0,
            publish_time_ns: 0,
            law: [0; CONTROL_LAW_BYTES],
            text: [0; CONTROL_TEXT_BYTES],
        }
    }
}

impl Message for ControlResponse {
    const TYPE_NAME: &'static str = "pointwise_ControlResponse_v2";
    #[inline]
    fn layout_version(&self) -> u32 {
        self.layout_version
    }
}

// ---- layout pins ---------------------------------------------------------

const _: () = assert!(core::mem::size_of::<ControlRequest>() == 280);
const _: () = assert!(core::mem::align_of::<ControlRequest>() == 8);
const _: () = {
    use core::mem::offset_of;
    assert!(offset_of!(ControlRequest, layout_version) == 0);
    assert!(offset_of!(ControlRequest, kind) == 4);
    assert!(offset_of!(ControlRequest, sequence) == 8);
    assert!(offset_of!(ControlRequest, send_time_ns) == 16);
    assert!(offset_of!(ControlRequest, robot) == 24);
    assert!(offset_of!(ControlRequest, key) == 88);
    assert!(offset_of!(ControlRequest, value) == 152);
};

const _: () = assert!(core::mem::size_of::<ControlResponse>() == 160 + CONTROL_TEXT_BYTES);
const _: () = assert!(core::mem::align_of::<ControlResponse>() == 8);
const _: () = {
    use core::mem::offset_of;
    assert!(offset_of!(ControlResponse, layout_version) == 0);
    assert!(offset_of!(ControlResponse, outcome) == 4);
    assert!(offset_of!(ControlResponse, request_sequence) == 8);
    assert!(offset_of!(ControlResponse, lifecycle) == 16);
    assert!(offset_of!(ControlResponse, clock) == 20);
    assert!(offset_of!(ControlResponse, fault_flags) == 24);
    assert!(offset_of!(ControlResponse, plant_status_flags) == 28);
    assert!(offset_of!(ControlResponse, server_pid) == 32);
    assert!(offset_of!(ControlResponse, text_len) == 36);
    assert!(offset_of!(ControlResponse, cycles) == 40);
    assert!(offset_of!(ControlResponse, overruns) == 48);
    assert!(offset_of!(ControlResponse, stale_states) == 56);
    assert!(offset_of!(ControlResponse, state_faults) == 64);
    assert!(offset_of!(ControlResponse, safe_commands) == 72);
    assert!(offset_of!(ControlResponse, changes) == 80);
    assert!(offset_of!(ControlResponse, effective_after_state) == 88);
    assert!(offset_of!(ControlResponse, last_state_sequence) == 96);
    assert!(offset_of!(ControlResponse, last_state_age_ns) == 104);
    assert!(offset_of!(ControlResponse, rate_hz) == 112);
    assert!(offset_of!(ControlResponse, publish_time_ns) == 120);
    assert!(offset_of!(ControlResponse, law) == 128);
    assert!(offset_of!(ControlResponse, text) == 160);
};
