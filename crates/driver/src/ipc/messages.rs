//! Zero-copy message layouts shared by the controller and the plant simulator.
//!
//! Every message is a `#[repr(C)]` plain struct without implicit padding: all
//! 8-byte fields come first (or sit at 8-byte offsets), 4-byte fields come in
//! pairs. Sizes and field offsets are pinned by compile-time assertions at the
//! bottom of this file so that an accidental reordering fails the build instead
//! of silently breaking a peer written in another language.
//!
//! Each struct carries an explicit, stable iceoryx2 type name that contains the
//! layout version (`pointwise_<Type>_v<LAYOUT_VERSION>`). iceoryx2 0.10 opens
//! an existing service only for the same payload type name and size and an
//! alignment no larger than the service's, so a peer built with another
//! layout normally cannot even open the service. The `layout_version` field
//! is the second line of defence: receivers refuse messages whose version
//! differs (see [`Message::check_layout`]); the control service answers such
//! a request with [`outcome::UNSUPPORTED_LAYOUT`].
//!
//! When the layout changes: bump [`LAYOUT_VERSION`], rename the `type_name`
//! attributes to the new version and update the size/offset assertions.

use core::fmt;

use iceoryx2::prelude::ZeroCopySend;
use pointwise_core::arm::BoundedArmTorque;
use pointwise_core::law::BoundedTorque;

/// Version of the message layouts defined in this file. Written into every
/// message's `layout_version` field and part of every iceoryx2 type name.
pub const LAYOUT_VERSION: u32 = 2;

/// Most joints a message carries: arrays of joint values have this many
/// entries, of which the first `joint_count` are used.
pub const MAX_JOINTS: usize = 8;

/// Most task coordinates a telemetry record carries (a 6-D pose fits).
pub const MAX_TASK_DIMENSION: usize = 8;

/// Number of joints of the paper's SCARA arm.
pub const JOINTS: usize = 2;

/// Task coordinates of the SCARA's planar tip task (x, y).
pub const SCARA_TASK_DIMENSION: usize = 2;

/// Bit flags of [`JointState::status_flags`] (set by the plant).
pub mod status {
    /// The plant's command watchdog fired: no fresh torque command arrived in
    /// time, so the plant applies its safe fallback torque (zero / braking).
    pub const FAULT_WATCHDOG: u32 = 1 << 0;
    /// A (simulated) joint sensor is faulty; `q_rad`/`qd_rad_s` are unreliable.
    pub const FAULT_SENSOR: u32 = 1 << 1;
    /// The last applied torque command exceeded the actuator limits and was
    /// clipped by the plant.
    pub const SATURATED_COMMAND: u32 = 1 << 2;
    /// The plant runs in lockstep with the controller: `plant_time_ns` is
    /// simulated time that only advances once a command answering the previous
    /// state arrived.
    pub const LOCKSTEP: u32 = 1 << 3;
    /// The torque command applied during the last step was older than the
    /// previous state (the controller did not answer the latest state).
    pub const STALE_COMMAND: u32 = 1 << 4;
    /// A joint reached its mechanical limit during the last step.
    pub const JOINT_LIMIT: u32 = 1 << 5;
    /// The driver holds the arm with its safe action whatever it is
    /// commanded: inactive, or stopped by an operator through its control
    /// service (latched until activated).
    pub const HELD: u32 = 1 << 6;
    /// The arm's own brakes hold it: the driver engaged them for its safe
    /// action (watchdog or lifecycle) and writes zero torque meanwhile.
    pub const BRAKED: u32 = 1 << 7;
    /// All bits that denote a fault (as opposed to informational bits).
    pub const FAULT_MASK: u32 = FAULT_WATCHDOG | FAULT_SENSOR;
}

/// Bit flags of [`TorqueCommand::mode_flags`] (set by the controller).
pub mod mode {
    /// Normal closed-loop bounded-torque control.
    pub const ACTIVE: u32 = 1 << 0;
    /// The controller is bringing the arm to rest (damping-only command);
    /// the plant should keep applying the command.
    pub const SAFE_STOP: u32 = 1 << 1;
    /// The controller refused the state this command answers (or has had no
    /// fresh state for the state timeout); `tau_nm` is its safe action (zero
    /// torque or the damping brake, inside the bound): apply it. Always with
    /// [`SAFE_STOP`].
    pub const FAULT: u32 = 1 << 2;
    /// At least one torque component sits on its bound.
    pub const SATURATED: u32 = 1 << 3;
    /// The QP did not produce a usable solution; a fallback law computed `tau_nm`.
    pub const FALLBACK: u32 = 1 << 4;
    /// The controller is inactive (lifecycle): `tau_nm` is its safe action,
    /// held until it is activated. Always with [`SAFE_STOP`].
    pub const INACTIVE: u32 = 1 << 5;
    /// An operator stopped the controller (`pointwise stop`): `tau_nm` is its
    /// safe action, latched until it is activated. Always with [`SAFE_STOP`].
    pub const OPERATOR_STOP: u32 = 1 << 6;
}

/// Bit flags of [`Telemetry::fault_flags`] (set by the controller).
pub mod fault {
    /// The state answered was stale (older than the state timeout) or stamped
    /// further in the future than that.
    pub const STALE_STATE: u32 = 1 << 0;
    /// A cycle since the previous telemetry record ended past its deadline
    /// (realtime).
    pub const OVERRUN: u32 = 1 << 1;
    /// The law's QP gave no usable solution and a fallback computed the
    /// torque (as `TorqueCommand` mode `FALLBACK`).
    pub const QP_FAILED: u32 = 1 << 2;
    /// The plant reported a fault in `JointState::status_flags`.
    pub const PLANT_FAULT: u32 = 1 << 3;
    /// No fresh joint state arrived for the state timeout.
    pub const NO_STATE: u32 = 1 << 4;
    /// The controller commanded its safe action this cycle.
    pub const SAFE_STOP: u32 = 1 << 5;
    /// The state was non-finite, outside the joint position/velocity limits,
    /// or flagged `FAULT_SENSOR` by the driver.
    pub const BAD_STATE: u32 = 1 << 6;
    /// The state's sequence went backwards or jumped too far ahead.
    pub const OUT_OF_SEQUENCE: u32 = 1 << 7;
    /// A fault is latched until restart (`recovery = "explicit-reset"`).
    pub const LATCHED: u32 = 1 << 8;
    /// The controller is inactive (lifecycle) and commands its safe action.
    pub const INACTIVE: u32 = 1 << 9;
    /// An operator stopped the controller; the safe action is latched until
    /// it is activated.
    pub const OPERATOR_STOP: u32 = 1 << 10;
    /// The first cycle after a change through the control service: new
    /// parameters, another law, or a lifecycle transition.
    pub const RECONFIGURED: u32 = 1 << 11;
    /// The run has lost its path: the path error stayed above
    /// `tracking.lost_error_m` for `tracking.lost_after_s`; set from that
    /// cycle on (the controller keeps commanding the law's torque).
    pub const TRACKING_LOST: u32 = 1 << 12;

    /// Every fault bit with its name, in bit order (for status lines and logs).
    pub const NAMES: [(u32, &str); 13] = [
        (STALE_STATE, "STALE_STATE"),
        (OVERRUN, "OVERRUN"),
        (QP_FAILED, "QP_FAILED"),
        (PLANT_FAULT, "PLANT_FAULT"),
        (NO_STATE, "NO_STATE"),
        (SAFE_STOP, "SAFE_STOP"),
        (BAD_STATE, "BAD_STATE"),
        (OUT_OF_SEQUENCE, "OUT_OF_SEQUENCE"),
        (LATCHED, "LATCHED"),
        (INACTIVE, "INACTIVE"),
        (OPERATOR_STOP, "OPERATOR_STOP"),
        (RECONFIGURED, "RECONFIGURED"),
        (TRACKING_LOST, "TRACKING_LOST"),
    ];
}

/// Codes of [`ControlRequest::kind`].
pub mod request {
    /// The controller's status; changes nothing.
    pub const STATUS: u32 = 1;
    /// Hand the arm to the law (also leaves a stop and opens a latched fault).
    pub const ACTIVATE: u32 = 2;
    /// Hold the arm with the safe action until `ACTIVATE`.
    pub const DEACTIVATE: u32 = 3;
    /// The safe action now, latched until `ACTIVATE`.
    pub const STOP: u32 = 4;
    /// The value of the parameter `key` (TOML value in `text`).
    pub const PARAM_GET: u32 = 5;
    /// Set the parameter `key` to the TOML value `value`.
    pub const PARAM_SET: u32 = 6;
    /// The whole live configuration as TOML (in `text`).
    pub const PARAM_DUMP: u32 = 7;
    /// Switch the law to the kind named in `value` (bumpless, between two cycles).
    pub const SWITCH: u32 = 8;
}

/// Codes of [`ControlResponse::outcome`].
pub mod outcome {
    /// Done (or, for a status or a get, answered).
    pub const DONE: u32 = 0;
    /// Refused; `text` says why and nothing changed.
    pub const REFUSED: u32 = 1;
    /// The request's `layout_version` is not this server's: nothing was
    /// done, and the response's `layout_version` is the version the server
    /// speaks (`text` says both). `layout_version` and `outcome` keep their
    /// offsets (0 and 4) in every layout version.
    pub const UNSUPPORTED_LAYOUT: u32 = 2;
}

/// Codes of [`ControlResponse::lifecycle`].
pub mod lifecycle {
    /// The law commands the arm.
    pub const ACTIVE: u32 = 0;
    /// The safe action holds the arm until activated.
    pub const INACTIVE: u32 = 1;
    /// Stopped by an operator, latched until activated.
    pub const STOPPED: u32 = 2;
}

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

/// A received message carried a `layout_version` this build does not speak.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayoutMismatch {
    /// iceoryx2 type name of the refused message, e.g. `pointwise_JointState_v2`.
    pub message: &'static str,
    /// `layout_version` found in the message.
    pub found: u32,
    /// [`LAYOUT_VERSION`] of this build.
    pub expected: u32,
}

impl fmt::Display for LayoutMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "message layout version {}, this build speaks {}",
            self.found, self.expected
        )
    }
}

impl std::error::Error for LayoutMismatch {}

/// A received message of this build's layout whose arm does not fit: its
/// `joint_count` (or `task_dimension`) is not the configured arm's or is
/// above the maximum, or an entry past the count is not 0.0.
///
/// Unused entries must be exactly ±0.0 on the wire: a sender that wrote more
/// joints than it announced is broken, and its message is refused rather
/// than half read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShapeMismatch {
    /// `joint_count` differs from the arm the receiver was configured for
    /// (`expected`), or is 0 or exceeds [`MAX_JOINTS`] (a receiver without
    /// an arm, `expected == None`, refuses only that).
    JointCount {
        /// iceoryx2 type name of the refused message.
        message: &'static str,
        /// `joint_count` found in the message (count).
        found: u32,
        /// The receiver's joint count, `None` for a receiver taking any.
        expected: Option<u32>,
    },
    /// `task_dimension` of a telemetry record exceeds [`MAX_TASK_DIMENSION`].
    TaskDimension {
        /// `task_dimension` found (count).
        found: u32,
    },
    /// The entry `index` (0-based) of the array `field`, at or past the
    /// count, is not 0.0.
    UnusedEntry {
        /// iceoryx2 type name of the refused message.
        message: &'static str,
        /// The array field, e.g. `tau_nm`.
        field: &'static str,
        /// Index of the offending entry.
        index: usize,
    },
}

impl fmt::Display for ShapeMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::JointCount {
                found,
                expected: Some(expected),
                ..
            } => write!(f, "message for {found} joints, this arm has {expected}"),
            Self::JointCount {
                found,
                expected: None,
                ..
            } => write!(
                f,
                "message for {found} joints, an arm has 1 to {MAX_JOINTS}"
            ),
            Self::TaskDimension { found } => write!(
                f,
                "telemetry of task dimension {found}, at most {MAX_TASK_DIMENSION}"
            ),
            Self::UnusedEntry { field, index, .. } => {
                write!(f, "unused entry {field}[{index}] is not 0.0")
            }
        }
    }
}

impl std::error::Error for ShapeMismatch {}

/// Why a receiver dropped a message: the layout version, or the arm's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Another [`LAYOUT_VERSION`].
    Layout(LayoutMismatch),
    /// Another joint count, or non-zero unused entries.
    Shape(ShapeMismatch),
}

impl Refusal {
    /// The layout mismatch, when that is why.
    pub fn layout(&self) -> Option<LayoutMismatch> {
        match self {
            Self::Layout(m) => Some(*m),
            Self::Shape(_) => None,
        }
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Layout(m) => m.fmt(f),
            Self::Shape(m) => m.fmt(f),
        }
    }
}

impl std::error::Error for Refusal {}

impl From<LayoutMismatch> for Refusal {
    fn from(m: LayoutMismatch) -> Self {
        Self::Layout(m)
    }
}

impl From<ShapeMismatch> for Refusal {
    fn from(m: ShapeMismatch) -> Self {
        Self::Shape(m)
    }
}

/// Common interface of all pointwise messages.
pub trait Message: Copy + fmt::Debug + ZeroCopySend + 'static {
    /// Stable cross-language type name (identical to the `#[type_name]` given
    /// to iceoryx2).
    const TYPE_NAME: &'static str;

    /// The `layout_version` field of this message.
    fn layout_version(&self) -> u32;

    /// `Ok` when the message was written with this build's [`LAYOUT_VERSION`].
    #[inline]
    fn check_layout(&self) -> Result<(), LayoutMismatch> {
        let found = self.layout_version();
        if found == LAYOUT_VERSION {
            Ok(())
        } else {
            Err(LayoutMismatch {
                message: Self::TYPE_NAME,
                found,
                expected: LAYOUT_VERSION,
            })
        }
    }

    /// `Ok` when the message fits an arm of `joints` joints (`None`: any
    /// count up to [`MAX_JOINTS`]) with every unused entry 0.0. Messages
    /// without joints (the control service's) always fit.
    #[inline]
    fn check_shape(&self, joints: Option<u32>) -> Result<(), ShapeMismatch> {
        let _ = joints;
        Ok(())
    }

    /// [`check_layout`](Self::check_layout), then
    /// [`check_shape`](Self::check_shape): what every receiver checks.
    #[inline]
    fn check(&self, joints: Option<u32>) -> Result<(), Refusal> {
        self.check_layout()?;
        self.check_shape(joints)?;
        Ok(())
    }
}

/// `values` in a wire array of [`MAX_JOINTS`] entries, the rest 0.0.
/// `N > MAX_JOINTS` does not compile.
#[inline]
pub const fn padded<const N: usize>(values: [f64; N]) -> [f64; MAX_JOINTS] {
    const { assert!(N <= MAX_JOINTS, "more joints than MAX_JOINTS") };
    let mut out = [0.0; MAX_JOINTS];
    let mut i = 0;
    while i < N {
        out[i] = values[i];
        i += 1;
    }
    out
}

/// The first `N` entries of a wire array. `N > MAX_JOINTS` does not compile.
#[inline]
pub const fn leading<const N: usize>(values: &[f64; MAX_JOINTS]) -> [f64; N] {
    const { assert!(N <= MAX_JOINTS, "more joints than MAX_JOINTS") };
    let mut out = [0.0; N];
    let mut i = 0;
    while i < N {
        out[i] = values[i];
        i += 1;
    }
    out
}

/// Checks the joint count against `joints` and that `fields` are 0.0 past it.
fn check_joint_arrays(
    message: &'static str,
    found: u32,
    joints: Option<u32>,
    fields: &[(&'static str, &[f64; MAX_JOINTS])],
) -> Result<(), ShapeMismatch> {
    let fits = match joints {
        Some(expected) => found == expected,
        None => true,
    };
    if !fits || found == 0 || found as usize > MAX_JOINTS {
        return Err(ShapeMismatch::JointCount {
            message,
            found,
            expected: joints,
        });
    }
    check_unused(message, found as usize, fields)
}

/// Every entry of `fields` from `count` on is 0.0.
fn check_unused(
    message: &'static str,
    count: usize,
    fields: &[(&'static str, &[f64; MAX_JOINTS])],
) -> Result<(), ShapeMismatch> {
    for (field, values) in fields {
        if let Some(index) = (count..MAX_JOINTS).find(|&i| values[i] != 0.0) {
            return Err(ShapeMismatch::UnusedEntry {
                message,
                field,
                index,
            });
        }
    }
    Ok(())
}

/// Joint state published by the plant once per plant step.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pointwise_JointState_v2")]
pub struct JointState {
    /// Layout version of this message (unitless, must equal [`LAYOUT_VERSION`]).
    pub layout_version: u32,
    /// Plant status bits (unitless bit set, see [`status`]).
    pub status_flags: u32,
    /// Plant publication counter, +1 per published state (count).
    pub sequence: u64,
    /// Plant's own clock at the sampled state (ns); simulated time in lockstep.
    pub plant_time_ns: u64,
    /// CLOCK_MONOTONIC when the state was published (ns, see [`monotonic_ns`]).
    pub publish_time_ns: u64,
    /// Joints of the arm, 1..=[`MAX_JOINTS`] (count).
    pub joint_count: u32,
    /// Reserved: senders write 0, receivers ignore it (a layout that gives
    /// it a meaning bumps [`LAYOUT_VERSION`]).
    pub reserved: u32,
    /// Joint positions q1..qN (rad, m for a prismatic joint); 0.0 past `joint_count`.
    pub q_rad: [f64; MAX_JOINTS],
    /// Joint velocities q̇1..q̇N (rad/s, m/s); 0.0 past `joint_count`.
    pub qd_rad_s: [f64; MAX_JOINTS],
}

impl JointState {
    /// A state of an `N`-joint arm with this build's layout version, no
    /// status bits and `publish_time_ns == 0`. Stamp `publish_time_ns`
    /// (normally with [`monotonic_ns`]) right before publishing.
    pub const fn new<const N: usize>(
        sequence: u64,
        plant_time_ns: u64,
        q_rad: [f64; N],
        qd_rad_s: [f64; N],
    ) -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            status_flags: 0,
            sequence,
            plant_time_ns,
            publish_time_ns: 0,
            joint_count: N as u32,
            reserved: 0,
            q_rad: padded(q_rad),
            qd_rad_s: padded(qd_rad_s),
        }
    }

    /// The first `N` joint positions (rad); check the shape first.
    #[inline]
    pub const fn positions<const N: usize>(&self) -> [f64; N] {
        leading(&self.q_rad)
    }

    /// The first `N` joint velocities (rad/s); check the shape first.
    #[inline]
    pub const fn velocities<const N: usize>(&self) -> [f64; N] {
        leading(&self.qd_rad_s)
    }

    /// `Ok` when the message speaks this build's [`LAYOUT_VERSION`].
    #[inline]
    pub fn check_layout(&self) -> Result<(), LayoutMismatch> {
        Message::check_layout(self)
    }
}

impl Default for JointState {
    /// A SCARA (2-joint) state at rest at 0.
    fn default() -> Self {
        Self::new(0, 0, [0.0; JOINTS], [0.0; JOINTS])
    }
}

impl Message for JointState {
    const TYPE_NAME: &'static str = "pointwise_JointState_v2";
    #[inline]
    fn layout_version(&self) -> u32 {
        self.layout_version
    }
    #[inline]
    fn check_shape(&self, joints: Option<u32>) -> Result<(), ShapeMismatch> {
        check_joint_arrays(
            Self::TYPE_NAME,
            self.joint_count,
            joints,
            &[("q_rad", &self.q_rad), ("qd_rad_s", &self.qd_rad_s)],
        )
    }
}

/// Torque command published by the controller in answer to a [`JointState`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pointwise_TorqueCommand_v2")]
pub struct TorqueCommand {
    /// Layout version of this message (unitless, must equal [`LAYOUT_VERSION`]).
    pub layout_version: u32,
    /// Controller mode bits (unitless bit set, see [`mode`]).
    pub mode_flags: u32,
    /// Controller publication counter, +1 per published command (count).
    pub sequence: u64,
    /// `sequence` of the [`JointState`] this command answers (count).
    pub state_sequence: u64,
    /// `publish_time_ns` of the answered [`JointState`], echoed (ns, CLOCK_MONOTONIC).
    pub state_publish_time_ns: u64,
    /// CLOCK_MONOTONIC when the command was published (ns, see [`monotonic_ns`]).
    pub publish_time_ns: u64,
    /// Joints of the arm, 1..=[`MAX_JOINTS`] (count).
    pub joint_count: u32,
    /// Reserved: senders write 0, receivers ignore it (a layout that gives
    /// it a meaning bumps [`LAYOUT_VERSION`]).
    pub reserved: u32,
    /// Joint torques τ1..τN (N·m, N for a prismatic joint); 0.0 past `joint_count`.
    pub tau_nm: [f64; MAX_JOINTS],
}

impl TorqueCommand {
    /// A command answering `state` with a torque of an `N`-joint arm that
    /// has passed the limit check: copies the state's `sequence` and
    /// `publish_time_ns`; `publish_time_ns` of the command is left 0 (stamp
    /// it right before publishing). The receiver bounds the torque again: a
    /// message on the wire is anybody's.
    pub fn new<const N: usize>(
        sequence: u64,
        mode_flags: u32,
        state: &JointState,
        tau: BoundedArmTorque<N>,
    ) -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            mode_flags,
            sequence,
            state_sequence: state.sequence,
            state_publish_time_ns: state.publish_time_ns,
            publish_time_ns: 0,
            joint_count: N as u32,
            reserved: 0,
            tau_nm: padded(tau.to_array()),
        }
    }

    /// [`new`](Self::new) for the SCARA's 2-joint [`BoundedTorque`].
    pub fn scara(sequence: u64, mode_flags: u32, state: &JointState, tau: BoundedTorque) -> Self {
        let mut c = Self::new(
            sequence,
            mode_flags,
            state,
            BoundedArmTorque::<JOINTS>::zero(),
        );
        c.tau_nm = padded(tau.to_array());
        c
    }

    /// The first `N` joint torques (N·m); check the shape first.
    #[inline]
    pub const fn torques<const N: usize>(&self) -> [f64; N] {
        leading(&self.tau_nm)
    }

    /// `Ok` when the message speaks this build's [`LAYOUT_VERSION`].
    #[inline]
    pub fn check_layout(&self) -> Result<(), LayoutMismatch> {
        Message::check_layout(self)
    }
}

impl Default for TorqueCommand {
    /// A SCARA (2-joint) zero-torque command answering nothing.
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            mode_flags: 0,
            sequence: 0,
            state_sequence: 0,
            state_publish_time_ns: 0,
            publish_time_ns: 0,
            joint_count: JOINTS as u32,
            reserved: 0,
            tau_nm: [0.0; MAX_JOINTS],
        }
    }
}

impl Message for TorqueCommand {
    const TYPE_NAME: &'static str = "pointwise_TorqueCommand_v2";
    #[inline]
    fn layout_version(&self) -> u32 {
        self.layout_version
    }
    #[inline]
    fn check_shape(&self, joints: Option<u32>) -> Result<(), ShapeMismatch> {
        check_joint_arrays(
            Self::TYPE_NAME,
            self.joint_count,
            joints,
            &[("tau_nm", &self.tau_nm)],
        )
    }
}

/// Controller telemetry, one message per control cycle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pointwise_Telemetry_v2")]
pub struct Telemetry {
    /// Layout version of this message (unitless, must equal [`LAYOUT_VERSION`]).
    pub layout_version: u32,
    /// Controller fault bits of this cycle (unitless bit set, see [`fault`]).
    pub fault_flags: u32,
    /// Telemetry counter, +1 per published message (count).
    pub sequence: u64,
    /// `sequence` of the [`JointState`] used in this cycle (count).
    pub state_sequence: u64,
    /// Control time t_k of this cycle (s).
    pub time_s: f64,
    /// Joints of the arm, 1..=[`MAX_JOINTS`] (count).
    pub joint_count: u32,
    /// Coordinates of the law's task, 1..=[`MAX_TASK_DIMENSION`] (count):
    /// 2 for the SCARA's planar tip, 3 for a tip position, 6 for a pose, N
    /// for a joint-space task.
    pub task_dimension: u32,
    /// Desired tip position x, y, z in the base frame (m); the planar SCARA has z = 0.
    pub desired_tip_m: [f64; 3],
    /// Actual tip position x, y, z from forward kinematics (m).
    pub actual_tip_m: [f64; 3],
    /// Tip position error desired − actual, x, y, z (m).
    pub error_m: [f64; 3],
    /// The law's task error x_d − x in its own task coordinates (SCARA: x,
    /// y in m; pose: 3 position in m, 3 rotation vector in rad; joint task:
    /// the joint errors); 0.0 past `task_dimension`.
    pub task_error: [f64; MAX_TASK_DIMENSION],
    /// Joint positions used in this cycle (rad); 0.0 past `joint_count`.
    pub q_rad: [f64; MAX_JOINTS],
    /// Joint velocities used in this cycle (rad/s); 0.0 past `joint_count`.
    pub qd_rad_s: [f64; MAX_JOINTS],
    /// Commanded joint torques (N·m); 0.0 past `joint_count`.
    pub tau_nm: [f64; MAX_JOINTS],
    /// The law's velocity gains per task coordinate (1/s; SCARA: kv1, kv2);
    /// 0.0 past `task_dimension`.
    pub kv_per_s: [f64; MAX_TASK_DIMENSION],
    /// The law's position gains per task coordinate (1/s²; SCARA: kp1,
    /// kp2); 0.0 past `task_dimension`.
    pub kp_per_s2: [f64; MAX_TASK_DIMENSION],
    /// QP solver iterations in this cycle (count).
    pub qp_iterations: u32,
    /// QP solver status code (unitless enum code, defined by the QP module).
    pub qp_status: u32,
    /// Bit mask of the joints whose torque sits on its bound (bit i: joint i).
    pub active_bounds: u32,
    /// Fallback law in use: 0 = QP solution used, otherwise fallback id (unitless).
    pub fallback: u32,
    /// Compute time of this cycle, wake-up to publish (ns).
    pub compute_ns: u64,
    /// Actual wake-up minus scheduled wake-up (ns, negative = early).
    pub wakeup_lateness_ns: i64,
    /// Cycles that overran their period since start (count).
    pub overruns: u64,
    /// Cycles that ran on a stale joint state since start (count).
    pub stale_states: u64,
    /// Control cycles since start (count).
    pub cycles: u64,
    /// CLOCK_MONOTONIC when the record was published (ns, see [`monotonic_ns`]).
    pub publish_time_ns: u64,
}

impl Telemetry {
    /// An all-zero telemetry record of the SCARA (2 joints, task dimension
    /// 2) with this build's layout version; set `joint_count` and
    /// `task_dimension` for another arm.
    pub const fn new(sequence: u64, state_sequence: u64, time_s: f64) -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            fault_flags: 0,
            sequence,
            state_sequence,
            time_s,
            joint_count: JOINTS as u32,
            task_dimension: SCARA_TASK_DIMENSION as u32,
            desired_tip_m: [0.0; 3],
            actual_tip_m: [0.0; 3],
            error_m: [0.0; 3],
            task_error: [0.0; MAX_TASK_DIMENSION],
            q_rad: [0.0; MAX_JOINTS],
            qd_rad_s: [0.0; MAX_JOINTS],
            tau_nm: [0.0; MAX_JOINTS],
            kv_per_s: [0.0; MAX_TASK_DIMENSION],
            kp_per_s2: [0.0; MAX_TASK_DIMENSION],
            qp_iterations: 0,
            qp_status: 0,
            active_bounds: 0,
            fallback: 0,
            compute_ns: 0,
            wakeup_lateness_ns: 0,
            overruns: 0,
            stale_states: 0,
            cycles: 0,
            publish_time_ns: 0,
        }
    }

    /// The first `N` joint positions (rad).
    #[inline]
    pub const fn positions<const N: usize>(&self) -> [f64; N] {
        leading(&self.q_rad)
    }

    /// The first `N` joint velocities (rad/s).
    #[inline]
    pub const fn velocities<const N: usize>(&self) -> [f64; N] {
        leading(&self.qd_rad_s)
    }

    /// The first `N` commanded joint torques (N·m).
    #[inline]
    pub const fn torques<const N: usize>(&self) -> [f64; N] {
        leading(&self.tau_nm)
    }

    /// The SCARA's gains kv1, kv2 (1/s), kp1, kp2 (1/s²), in the order of
    /// the core's `LawDiagnostics::gains`.
    #[inline]
    pub const fn scara_gains(&self) -> [f64; 4] {
        [
            self.kv_per_s[0],
            self.kv_per_s[1],
            self.kp_per_s2[0],
            self.kp_per_s2[1],
        ]
    }

    /// Sets the SCARA's gains from kv1, kv2 (1/s), kp1, kp2 (1/s²); the
    /// other entries become 0.0.
    #[inline]
    pub const fn set_scara_gains(&mut self, gains: [f64; 4]) {
        self.kv_per_s = padded([gains[0], gains[1]]);
        self.kp_per_s2 = padded([gains[2], gains[3]]);
    }

    /// Sets the planar SCARA's tip positions x, y (m) with z = 0 and its
    /// task error (the planar tip error x, y).
    #[inline]
    pub const fn set_planar_tip(
        &mut self,
        desired_m: [f64; 2],
        actual_m: [f64; 2],
        error_m: [f64; 2],
    ) {
        self.desired_tip_m = [desired_m[0], desired_m[1], 0.0];
        self.actual_tip_m = [actual_m[0], actual_m[1], 0.0];
        self.error_m = [error_m[0], error_m[1], 0.0];
        self.task_error = padded(error_m);
    }

    /// `Ok` when the message speaks this build's [`LAYOUT_VERSION`].
    #[inline]
    pub fn check_layout(&self) -> Result<(), LayoutMismatch> {
        Message::check_layout(self)
    }
}

impl Default for Telemetry {
    fn default() -> Self {
        Self::new(0, 0, 0.0)
    }
}

impl Message for Telemetry {
    const TYPE_NAME: &'static str = "pointwise_Telemetry_v2";
    #[inline]
    fn layout_version(&self) -> u32 {
        self.layout_version
    }
    #[inline]
    fn check_shape(&self, joints: Option<u32>) -> Result<(), ShapeMismatch> {
        check_joint_arrays(
            Self::TYPE_NAME,
            self.joint_count,
            joints,
            &[
                ("q_rad", &self.q_rad),
                ("qd_rad_s", &self.qd_rad_s),
                ("tau_nm", &self.tau_nm),
            ],
        )?;
        let m = self.task_dimension;
        if m as usize > MAX_TASK_DIMENSION {
            return Err(ShapeMismatch::TaskDimension { found: m });
        }
        check_unused(
            Self::TYPE_NAME,
            m as usize,
            &[
                ("task_error", &self.task_error),
                ("kv_per_s", &self.kv_per_s),
                ("kp_per_s2", &self.kp_per_s2),
            ],
        )
    }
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

/// CLOCK_MONOTONIC in nanoseconds, the clock of every `*_time_ns` field
/// (comparable across processes on one machine); one implementation for the
/// whole crate, in [`crate::rt`].
pub use crate::rt::monotonic_ns;

// ---- layout pins ---------------------------------------------------------

const _: () = assert!(core::mem::size_of::<JointState>() == 168);
const _: () = assert!(core::mem::align_of::<JointState>() == 8);
const _: () = {
    use core::mem::offset_of;
    assert!(offset_of!(JointState, layout_version) == 0);
    assert!(offset_of!(JointState, status_flags) == 4);
    assert!(offset_of!(JointState, sequence) == 8);
    assert!(offset_of!(JointState, plant_time_ns) == 16);
    assert!(offset_of!(JointState, publish_time_ns) == 24);
    assert!(offset_of!(JointState, joint_count) == 32);
    assert!(offset_of!(JointState, reserved) == 36);
    assert!(offset_of!(JointState, q_rad) == 40);
    assert!(offset_of!(JointState, qd_rad_s) == 104);
};

const _: () = assert!(core::mem::size_of::<TorqueCommand>() == 112);
const _: () = assert!(core::mem::align_of::<TorqueCommand>() == 8);
const _: () = {
    use core::mem::offset_of;
    assert!(offset_of!(TorqueCommand, layout_version) == 0);
    assert!(offset_of!(TorqueCommand, mode_flags) == 4);
    assert!(offset_of!(TorqueCommand, sequence) == 8);
    assert!(offset_of!(TorqueCommand, state_sequence) == 16);
    assert!(offset_of!(TorqueCommand, state_publish_time_ns) == 24);
    assert!(offset_of!(TorqueCommand, publish_time_ns) == 32);
    assert!(offset_of!(TorqueCommand, joint_count) == 40);
    assert!(offset_of!(TorqueCommand, reserved) == 44);
    assert!(offset_of!(TorqueCommand, tau_nm) == 48);
};

const _: () = assert!(core::mem::size_of::<Telemetry>() == 560);
const _: () = assert!(core::mem::align_of::<Telemetry>() == 8);
const _: () = {
    use core::mem::offset_of;
    assert!(offset_of!(Telemetry, layout_version) == 0);
    assert!(offset_of!(Telemetry, fault_flags) == 4);
    assert!(offset_of!(Telemetry, sequence) == 8);
    assert!(offset_of!(Telemetry, state_sequence) == 16);
    assert!(offset_of!(Telemetry, time_s) == 24);
    assert!(offset_of!(Telemetry, joint_count) == 32);
    assert!(offset_of!(Telemetry, task_dimension) == 36);
    assert!(offset_of!(Telemetry, desired_tip_m) == 40);
    assert!(offset_of!(Telemetry, actual_tip_m) == 64);
    assert!(offset_of!(Telemetry, error_m) == 88);
    assert!(offset_of!(Telemetry, task_error) == 112);
    assert!(offset_of!(Telemetry, q_rad) == 176);
    assert!(offset_of!(Telemetry, qd_rad_s) == 240);
    assert!(offset_of!(Telemetry, tau_nm) == 304);
    assert!(offset_of!(Telemetry, kv_per_s) == 368);
    assert!(offset_of!(Telemetry, kp_per_s2) == 432);
    assert!(offset_of!(Telemetry, qp_iterations) == 496);
    assert!(offset_of!(Telemetry, qp_status) == 500);
    assert!(offset_of!(Telemetry, active_bounds) == 504);
    assert!(offset_of!(Telemetry, fallback) == 508);
    assert!(offset_of!(Telemetry, compute_ns) == 512);
    assert!(offset_of!(Telemetry, wakeup_lateness_ns) == 520);
    assert!(offset_of!(Telemetry, overruns) == 528);
    assert!(offset_of!(Telemetry, stale_states) == 536);
    assert!(offset_of!(Telemetry, cycles) == 544);
    assert!(offset_of!(Telemetry, publish_time_ns) == 552);
};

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_match_iceoryx2_type_names() {
        // SAFETY: `type_name` is only unsafe because implementors promise
        // uniqueness; calling it is harmless.
        unsafe {
            assert_eq!(
                <JointState as ZeroCopySend>::type_name(),
                JointState::TYPE_NAME
            );
            assert_eq!(
                <TorqueCommand as ZeroCopySend>::type_name(),
                TorqueCommand::TYPE_NAME
            );
            assert_eq!(
                <Telemetry as ZeroCopySend>::type_name(),
                Telemetry::TYPE_NAME
            );
        }
        for name in [
            JointState::TYPE_NAME,
            TorqueCommand::TYPE_NAME,
            Telemetry::TYPE_NAME,
        ] {
            assert!(name.ends_with(&format!("_v{LAYOUT_VERSION}")), "{name}");
        }
    }

    #[test]
    fn control_texts_round_trip_and_are_cut_at_a_character_boundary() {
        let r = ControlRequest::new(request::PARAM_SET, 3, "scara", "law.kv", "[50.0, 50.0]");
        assert_eq!(read_text(&r.robot), Some("scara"));
        assert_eq!(read_text(&r.key), Some("law.kv"));
        assert_eq!(read_text(&r.value), Some("[50.0, 50.0]"));
        let mut field = [0u8; 8];
        write_text(&mut field, "aé€bcdef");
        // 7 bytes fit; '€' (3 bytes from offset 3) ends at 6, 'b' at 7.
        assert_eq!(read_text(&field), Some("aé€b"));
        write_text(&mut field, "ab");
        assert_eq!(read_text(&field), Some("ab"), "old bytes are cleared");
        field[0] = 0xff;
        assert_eq!(read_text(&field), None);
        unsafe {
            assert_eq!(
                <ControlRequest as ZeroCopySend>::type_name(),
                ControlRequest::TYPE_NAME
            );
            assert_eq!(
                <ControlResponse as ZeroCopySend>::type_name(),
                ControlResponse::TYPE_NAME
            );
        }
    }

    #[test]
    fn defaults_speak_this_layout() {
        assert_eq!(JointState::default().check_layout(), Ok(()));
        assert_eq!(TorqueCommand::default().check_layout(), Ok(()));
        assert_eq!(Telemetry::default().check_layout(), Ok(()));
    }

    #[test]
    fn layout_mismatch_is_typed_and_one_line() {
        let s = JointState {
            layout_version: 7,
            ..JointState::default()
        };
        let err = s.check_layout().unwrap_err();
        assert_eq!(
            err,
            LayoutMismatch {
                message: "pointwise_JointState_v2",
                found: 7,
                expected: 2
            }
        );
        assert_eq!(
            err.to_string(),
            "message layout version 7, this build speaks 2"
        );
    }

    #[test]
    fn constructors_fill_n_joints_and_zero_the_rest() {
        let s = JointState::new(1, 2, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0]);
        assert_eq!(s.joint_count, 3);
        assert_eq!(s.positions::<3>(), [0.1, 0.2, 0.3]);
        assert_eq!(s.q_rad[3..], [0.0; 5]);
        assert_eq!(s.qd_rad_s[3..], [0.0; 5]);
        let limits = pointwise_core::arm::ArmTorqueLimits::new([87.0; 7]).unwrap();
        let tau = limits
            .bound(&[100.0, -1.0, 2.0, 3.0, 4.0, 5.0, -90.0].into())
            .0;
        let c = TorqueCommand::new(4, mode::ACTIVE, &s, tau);
        assert_eq!(c.joint_count, 7);
        assert_eq!(c.torques::<7>(), [87.0, -1.0, 2.0, 3.0, 4.0, 5.0, -87.0]);
        assert_eq!(c.tau_nm[7], 0.0);
        assert_eq!(s.check(Some(3)), Ok(()));
        assert_eq!(c.check(Some(7)), Ok(()));
        assert_eq!(c.check(None), Ok(()));
        let t = Telemetry::default();
        assert_eq!((t.joint_count, t.task_dimension), (2, 2));
        assert_eq!(t.check(Some(2)), Ok(()));
    }

    #[test]
    fn another_joint_count_or_a_used_unused_entry_is_refused() {
        let s = JointState::new(1, 2, [0.1, 0.2], [0.0, 0.0]);
        assert_eq!(
            s.check(Some(7)),
            Err(Refusal::Shape(ShapeMismatch::JointCount {
                message: "pointwise_JointState_v2",
                found: 2,
                expected: Some(7)
            }))
        );
        assert_eq!(
            s.check(Some(7)).unwrap_err().to_string(),
            "message for 2 joints, this arm has 7"
        );
        let mut wide = s;
        wide.joint_count = 9;
        assert!(matches!(
            wide.check(None),
            Err(Refusal::Shape(ShapeMismatch::JointCount {
                found: 9,
                expected: None,
                ..
            }))
        ));
        let mut c = TorqueCommand::default();
        c.tau_nm[2] = f64::NAN;
        assert_eq!(
            c.check(Some(2)),
            Err(Refusal::Shape(ShapeMismatch::UnusedEntry {
                message: "pointwise_TorqueCommand_v2",
                field: "tau_nm",
                index: 2
            }))
        );
        c.tau_nm[2] = -0.0;
        assert_eq!(c.check(Some(2)), Ok(()), "-0.0 is 0.0");
        let mut t = Telemetry::default();
        t.kp_per_s2[5] = 1.0;
        assert!(matches!(
            t.check(None),
            Err(Refusal::Shape(ShapeMismatch::UnusedEntry {
                field: "kp_per_s2",
                index: 5,
                ..
            }))
        ));
        t.kp_per_s2[5] = 0.0;
        t.task_dimension = 9;
        assert!(matches!(
            t.check(None),
            Err(Refusal::Shape(ShapeMismatch::TaskDimension { found: 9 }))
        ));
        // The layout is checked first.
        let mut old = wide;
        old.layout_version = 1;
        assert!(matches!(old.check(Some(2)), Err(Refusal::Layout(_))));
    }

    #[test]
    fn scara_helpers_round_trip() {
        let mut t = Telemetry::default();
        t.set_scara_gains([1.0, 2.0, 3.0, 4.0]);
        assert_eq!(t.scara_gains(), [1.0, 2.0, 3.0, 4.0]);
        assert_eq!(t.kv_per_s[..2], [1.0, 2.0]);
        assert_eq!(t.kp_per_s2[..2], [3.0, 4.0]);
        t.set_planar_tip([0.5, 0.1], [0.4, 0.2], [0.1, -0.1]);
        assert_eq!(t.desired_tip_m, [0.5, 0.1, 0.0]);
        assert_eq!(t.task_error[..3], [0.1, -0.1, 0.0]);
        assert_eq!(t.check(Some(2)), Ok(()));
    }

    #[test]
    fn torque_command_answers_state() {
        let mut s = JointState::new(41, 5, [0.1, 0.2], [0.0, 0.0]);
        s.publish_time_ns = 1234;
        let limits = pointwise_core::law::TorqueLimits::new([4.0, 2.0]).unwrap();
        let (tau, _, _) = limits.bound(&pointwise_core::model::Joint2::new(1.0, -1.0));
        let c = TorqueCommand::scara(9, mode::ACTIVE, &s, tau);
        assert_eq!(c.torques::<2>(), [1.0, -1.0]);
        assert_eq!(c.state_sequence, 41);
        assert_eq!(c.state_publish_time_ns, 1234);
        assert_eq!(c.sequence, 9);
        assert_eq!(c.layout_version, LAYOUT_VERSION);
    }

    #[test]
    fn monotonic_is_monotonic_and_nonzero() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0);
        assert!(b >= a);
    }
}
