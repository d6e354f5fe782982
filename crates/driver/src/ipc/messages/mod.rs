//! Zero-copy message layouts shared by the controller and the plant simulator.
//!
//! Every message is a `#[repr(C)]` plain struct without implicit padding: all
//! 8-byte fields come first (or sit at 8-byte offsets), 4-byte fields come in
//! pairs. Sizes and field offsets are pinned by compile-time assertions at the
//! end of each message's file, so that an accidental reordering fails the
//! build instead of silently breaking a peer written in another language.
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
//!
//! The module is split along its seams: `flags` (the bit flags and codes
//! of the fields), `data` (the loop's messages: [`JointState`],
//! [`TorqueCommand`], [`Telemetry`]) and `control` (the operator's
//! [`ControlRequest`] and [`ControlResponse`]); here the shared part (the
//! versions and sizes, the [`Message`] trait, why a message is refused).

use core::fmt;

use iceoryx2::prelude::ZeroCopySend;

mod control;
mod data;
mod flags;

pub use control::{
    read_text, write_text, ControlRequest, ControlResponse, CONTROL_LAW_BYTES, CONTROL_NAME_BYTES,
    CONTROL_TEXT_BYTES, CONTROL_VALUE_BYTES,
};
pub use data::{JointState, Telemetry, TorqueCommand};
pub use flags::{fault, lifecycle, mode, outcome, request, status};

/// Version of the message layouts defined in this module. Written into every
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

/// CLOCK_MONOTONIC in nanoseconds, the clock of every `*_time_ns` field
/// (comparable across processes on one machine); one implementation for the
/// whole crate, in [`crate::rt`].
pub use crate::rt::monotonic_ns;

#[cfg(test)]
mod tests;
