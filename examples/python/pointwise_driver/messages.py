"""The wire messages of docs/driver.md as ctypes structures.

Plain C layouts, native byte order, 8-byte aligned, no padding: the same bytes
as the Rust `#[repr(C)]` structs in `crates/driver/src/ipc/messages.rs`
(layout 2: arrays of MAX_JOINTS entries, the first `joint_count` used, the
rest 0.0). iceoryx2 connects a
Python port to a Rust one only when the payload's type name, size and
alignment agree, so each structure names its exact type name.
"""

from __future__ import annotations

import ctypes

from .errors import DriverError

#: Written into every message's `layout_version`; part of every type name.
LAYOUT_VERSION = 2
#: Entries of every joint array on the wire; `joint_count` of them are used.
MAX_JOINTS = 8

# JointState.status_flags bits (docs/driver.md, "Status flags").
FAULT_WATCHDOG = 1 << 0
FAULT_SENSOR = 1 << 1
SATURATED_COMMAND = 1 << 2
LOCKSTEP = 1 << 3
STALE_COMMAND = 1 << 4
JOINT_LIMIT = 1 << 5
HELD = 1 << 6
BRAKED = 1 << 7

# TorqueCommand.mode_flags bits (docs/driver.md, "Mode flags").
MODE_ACTIVE = 1 << 0
MODE_SAFE_STOP = 1 << 1
MODE_FAULT = 1 << 2
MODE_SATURATED = 1 << 3
MODE_FALLBACK = 1 << 4
MODE_INACTIVE = 1 << 5
MODE_OPERATOR_STOP = 1 << 6


class JointState(ctypes.Structure):
    """`pointwise_JointState_v2`: 168 bytes, published by the driver once per period."""

    _fields_ = [
        ("layout_version", ctypes.c_uint32),  # 0
        ("status_flags", ctypes.c_uint32),  # 4
        ("sequence", ctypes.c_uint64),  # 8
        ("plant_time_ns", ctypes.c_uint64),  # 16
        ("publish_time_ns", ctypes.c_uint64),  # 24
        ("joint_count", ctypes.c_uint32),  # 32
        ("reserved", ctypes.c_uint32),  # 36
        ("q_rad", ctypes.c_double * MAX_JOINTS),  # 40
        ("qd_rad_s", ctypes.c_double * MAX_JOINTS),  # 104
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name (the bindings ask for it)."""
        return "pointwise_JointState_v2"


class TorqueCommand(ctypes.Structure):
    """`pointwise_TorqueCommand_v2`: 112 bytes, one per state the controller answers."""

    _fields_ = [
        ("layout_version", ctypes.c_uint32),  # 0
        ("mode_flags", ctypes.c_uint32),  # 4
        ("sequence", ctypes.c_uint64),  # 8
        ("state_sequence", ctypes.c_uint64),  # 16
        ("state_publish_time_ns", ctypes.c_uint64),  # 24
        ("publish_time_ns", ctypes.c_uint64),  # 32
        ("joint_count", ctypes.c_uint32),  # 40
        ("reserved", ctypes.c_uint32),  # 44
        ("tau_nm", ctypes.c_double * MAX_JOINTS),  # 48
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name (the bindings ask for it)."""
        return "pointwise_TorqueCommand_v2"


assert ctypes.sizeof(JointState) == 168 and ctypes.alignment(JointState) == 8
assert JointState.joint_count.offset == 32 and JointState.q_rad.offset == 40 and JointState.qd_rad_s.offset == 104
assert ctypes.sizeof(TorqueCommand) == 112 and ctypes.alignment(TorqueCommand) == 8
assert TorqueCommand.state_sequence.offset == 16 and TorqueCommand.joint_count.offset == 40
assert TorqueCommand.tau_nm.offset == 48


def command_refusal(cmd: TorqueCommand, joints: int) -> str | None:
    """Why a driver of an arm of `joints` joints refuses `cmd`, or None.

    As docs/driver.md says: another layout version, another joint count, or
    an entry past the count that is not 0.0 (NaN included).
    """
    if cmd.layout_version != LAYOUT_VERSION:
        return f"message layout version {cmd.layout_version}, this build speaks {LAYOUT_VERSION}"
    if cmd.joint_count != joints:
        return f"message for {cmd.joint_count} joints, this arm has {joints}"
    for i in range(joints, MAX_JOINTS):
        if cmd.tau_nm[i] != 0.0:
            return f"unused entry tau_nm[{i}] is not 0.0"
    return None


def check_wire(wire: dict) -> None:
    """Refuses a `pointwise` binary whose messages differ from these structures.

    `wire` is the `wire` object of `pointwise scenario --resolved --json`.
    """
    if wire["layout_version"] != LAYOUT_VERSION or wire["max_joints"] != MAX_JOINTS:
        raise DriverError(
            f"the pointwise binary speaks layout {wire['layout_version']} with {wire['max_joints']} joints at most, "
            f"this kit layout {LAYOUT_VERSION} with {MAX_JOINTS}"
        )
    if not 1 <= wire["joints"] <= MAX_JOINTS:
        raise DriverError(f"the scenario's arm has {wire['joints']} joints, the wire carries 1 to {MAX_JOINTS}")
    for key, struct in (("joint_state", JointState), ("torque_cmd", TorqueCommand)):
        theirs = wire["messages"][key]
        ours = {
            "type_name": struct.type_name(),
            "size_bytes": ctypes.sizeof(struct),
            "alignment_bytes": ctypes.alignment(struct),
        }
        if theirs != ours:
            raise DriverError(f"message {key}: the pointwise binary has {theirs}, this kit {ours}")
