"""The wire messages of docs/driver.md as ctypes structures.

Plain C layouts, native byte order, 8-byte aligned, no padding: the same bytes
as the Rust `#[repr(C)]` structs in `crates/driver/src/ipc/messages.rs`
(layout 2: arrays of MAX_JOINTS entries, the first `joint_count` used, the
rest 0.0). iceoryx2 0.10 connects a
Python port to a Rust service only when the payload's type name and size are
the same and its alignment is no larger, so each structure names its exact
type name and has the Rust alignment (8).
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

# ControlRequest.kind codes (docs/driver.md, "Request kinds").
REQUEST_STATUS = 1
REQUEST_ACTIVATE = 2
REQUEST_DEACTIVATE = 3
REQUEST_STOP = 4
# ControlResponse.outcome codes: done, refused (`text` says why), and the
# server does not speak the request's layout version (its own is the
# response's `layout_version`).
OUTCOME_DONE = 0
OUTCOME_REFUSED = 1
OUTCOME_UNSUPPORTED_LAYOUT = 2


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


class ControlRequest(ctypes.Structure):
    """`pointwise_ControlRequest_v2`: 280 bytes, a request to a control service."""

    _fields_ = [
        ("layout_version", ctypes.c_uint32),  # 0
        ("kind", ctypes.c_uint32),  # 4
        ("sequence", ctypes.c_uint64),  # 8
        ("send_time_ns", ctypes.c_uint64),  # 16
        ("robot", ctypes.c_char * 64),  # 24, NUL-padded UTF-8
        ("key", ctypes.c_char * 64),  # 88
        ("value", ctypes.c_char * 128),  # 152
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name (the bindings ask for it)."""
        return "pointwise_ControlRequest_v2"


class ControlResponse(ctypes.Structure):
    """`pointwise_ControlResponse_v2`: 4256 bytes, the answer to one request."""

    _fields_ = [
        ("layout_version", ctypes.c_uint32),  # 0
        ("outcome", ctypes.c_uint32),  # 4
        ("request_sequence", ctypes.c_uint64),  # 8
        ("lifecycle", ctypes.c_uint32),  # 16
        ("clock", ctypes.c_uint32),  # 20
        ("fault_flags", ctypes.c_uint32),  # 24
        ("plant_status_flags", ctypes.c_uint32),  # 28
        ("server_pid", ctypes.c_uint32),  # 32
        ("text_len", ctypes.c_uint32),  # 36
        ("cycles", ctypes.c_uint64),  # 40
        ("overruns", ctypes.c_uint64),  # 48
        ("stale_states", ctypes.c_uint64),  # 56
        ("state_faults", ctypes.c_uint64),  # 64
        ("safe_commands", ctypes.c_uint64),  # 72
        ("changes", ctypes.c_uint64),  # 80
        ("effective_after_state", ctypes.c_uint64),  # 88
        ("last_state_sequence", ctypes.c_uint64),  # 96
        ("last_state_age_ns", ctypes.c_uint64),  # 104
        ("rate_hz", ctypes.c_double),  # 112
        ("publish_time_ns", ctypes.c_uint64),  # 120
        ("law", ctypes.c_char * 32),  # 128
        ("text", ctypes.c_char * 4096),  # 160
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 payload type name (the bindings ask for it)."""
        return "pointwise_ControlResponse_v2"


def control_request(kind: int, robot: str, key: str = "", value: str = "") -> ControlRequest:
    """A request of `kind` for `robot` in this kit's layout (the client numbers
    and stamps it)."""
    r = ControlRequest()
    r.layout_version = LAYOUT_VERSION
    r.kind = kind
    r.robot, r.key, r.value = (t.encode()[: n - 1] for t, n in ((robot, 64), (key, 64), (value, 128)))
    return r


assert ctypes.sizeof(JointState) == 168 and ctypes.alignment(JointState) == 8
assert JointState.joint_count.offset == 32 and JointState.q_rad.offset == 40 and JointState.qd_rad_s.offset == 104
assert ctypes.sizeof(TorqueCommand) == 112 and ctypes.alignment(TorqueCommand) == 8
assert TorqueCommand.state_sequence.offset == 16 and TorqueCommand.joint_count.offset == 40
assert TorqueCommand.tau_nm.offset == 48
assert ctypes.sizeof(ControlRequest) == 280 and ctypes.alignment(ControlRequest) == 8
assert ControlRequest.robot.offset == 24 and ControlRequest.value.offset == 152
assert ctypes.sizeof(ControlResponse) == 4256 and ctypes.alignment(ControlResponse) == 8
assert ControlResponse.rate_hz.offset == 112 and ControlResponse.text.offset == 160


def command_refusal(cmd: TorqueCommand, joints: int) -> str | None:
    """Why a driver of an arm of `joints` joints refuses `cmd`, or None.

    As docs/driver.md says: another layout version, another joint count (0
    included: `joints` is at least 1), or an entry past the count that is
    not 0.0 (NaN included); `reserved` is ignored.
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
    for key, struct in (
        ("joint_state", JointState),
        ("torque_cmd", TorqueCommand),
        ("control_request", ControlRequest),
        ("control_response", ControlResponse),
    ):
        theirs = wire["messages"][key]
        ours = {
            "type_name": struct.type_name(),
            "size_bytes": ctypes.sizeof(struct),
            "alignment_bytes": ctypes.alignment(struct),
        }
        if theirs != ours:
            raise DriverError(f"message {key}: the pointwise binary has {theirs}, this kit {ours}")
