"""The wire messages of docs/driver.md as ctypes structures.

Plain C layouts, native byte order, 8-byte aligned, no padding: the same bytes
as the Rust `#[repr(C)]` structs in `src/ipc/messages.rs`. iceoryx2 connects a
Python port to a Rust one only when the payload's type name, size and
alignment agree, so each structure names its exact type name.
"""

from __future__ import annotations

import ctypes

from .errors import DriverError

#: Written into every message's `layout_version`; part of every type name.
LAYOUT_VERSION = 1
#: Joints per message.
JOINTS = 2

# JointState.status_flags bits (docs/driver.md, "Status flags").
FAULT_WATCHDOG = 1 << 0
FAULT_SENSOR = 1 << 1
SATURATED_COMMAND = 1 << 2
LOCKSTEP = 1 << 3
STALE_COMMAND = 1 << 4
JOINT_LIMIT = 1 << 5
HELD = 1 << 6

# TorqueCommand.mode_flags bits (docs/driver.md, "Mode flags").
MODE_ACTIVE = 1 << 0
MODE_SAFE_STOP = 1 << 1
MODE_FAULT = 1 << 2
MODE_SATURATED = 1 << 3
MODE_FALLBACK = 1 << 4
MODE_INACTIVE = 1 << 5
MODE_OPERATOR_STOP = 1 << 6


class JointState(ctypes.Structure):
    """`pointwise_JointState_v1`: 64 bytes, published by the driver once per period."""

    _fields_ = [
        ("layout_version", ctypes.c_uint32),  # 0
        ("status_flags", ctypes.c_uint32),  # 4
        ("sequence", ctypes.c_uint64),  # 8
        ("plant_time_ns", ctypes.c_uint64),  # 16
        ("publish_time_ns", ctypes.c_uint64),  # 24
        ("q_rad", ctypes.c_double * JOINTS),  # 32
        ("qd_rad_s", ctypes.c_double * JOINTS),  # 48
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name (the bindings ask for it)."""
        return "pointwise_JointState_v1"


class TorqueCommand(ctypes.Structure):
    """`pointwise_TorqueCommand_v1`: 56 bytes, one per state the controller answers."""

    _fields_ = [
        ("layout_version", ctypes.c_uint32),  # 0
        ("mode_flags", ctypes.c_uint32),  # 4
        ("sequence", ctypes.c_uint64),  # 8
        ("state_sequence", ctypes.c_uint64),  # 16
        ("state_publish_time_ns", ctypes.c_uint64),  # 24
        ("publish_time_ns", ctypes.c_uint64),  # 32
        ("tau_nm", ctypes.c_double * JOINTS),  # 40
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name (the bindings ask for it)."""
        return "pointwise_TorqueCommand_v1"


assert ctypes.sizeof(JointState) == 64 and ctypes.alignment(JointState) == 8
assert JointState.q_rad.offset == 32 and JointState.qd_rad_s.offset == 48
assert ctypes.sizeof(TorqueCommand) == 56 and ctypes.alignment(TorqueCommand) == 8
assert TorqueCommand.state_sequence.offset == 16 and TorqueCommand.tau_nm.offset == 40


def check_wire(wire: dict) -> None:
    """Refuses a `pointwise` binary whose messages differ from these structures.

    `wire` is the `wire` object of `pointwise scenario --resolved --json`.
    """
    if wire["layout_version"] != LAYOUT_VERSION or wire["joints"] != JOINTS:
        raise DriverError(
            f"the pointwise binary speaks layout {wire['layout_version']} with {wire['joints']} joints, "
            f"this kit layout {LAYOUT_VERSION} with {JOINTS}"
        )
    for key, struct in (("joint_state", JointState), ("torque_cmd", TorqueCommand)):
        theirs = wire["messages"][key]
        ours = {
            "type_name": struct.type_name(),
            "size_bytes": ctypes.sizeof(struct),
            "alignment_bytes": ctypes.alignment(struct),
        }
        if theirs != ours:
            raise DriverError(f"message {key}: the pointwise binary has {theirs}, this kit {ours}")
