#!/usr/bin/env python3
"""A foreign plant for pointwise: the SCARA arm simulated by MuJoCo, speaking
the driver contract (docs/driver.md) through the iceoryx2 Python bindings.

    python3 examples/mujoco-plant/plant.py --config config/paper.toml [--prefix P]

It builds the arm from the MJCF model config/scara.xml (checked against the
config's [arm] section), steps MuJoCo's RK4 at timing.plant_step_s, publishes a
JointState once per control period and applies the TorqueCommands that answer
them, in both clocks (ipc.clock = "realtime" | "lockstep"), with the command
watchdog and its safe action ([safety]). Nothing here imports pointwise: the
wire layouts, service names and settings are written out from the contract.

Requires: pip install iceoryx2==0.10.0 mujoco
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import signal
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import iceoryx2 as iox2
import mujoco
import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_MODEL = HERE.parent.parent / "config" / "scara.xml"

LAYOUT_VERSION = 1
JOINTS = 2

# JointState.status_flags bits (docs/driver.md, "Status and mode flags").
FAULT_WATCHDOG = 1 << 0
FAULT_SENSOR = 1 << 1
SATURATED_COMMAND = 1 << 2
LOCKSTEP = 1 << 3
STALE_COMMAND = 1 << 4

# An unanswered state is re-sent this often while the plant waits without a
# deadline; blocking waits re-check for a stop request as often (s).
RESEND_INTERVAL_S = 0.050
# Slice of the poll-and-sleep wait for a command before a deadline (s).
POLL_SLICE_S = 50e-6
# How long the plant waits for the answer to the scenario's last state (s).
FINAL_ANSWER_WAIT_S = 0.200


class PlantError(Exception):
    """A configuration or model problem, reported as one line."""


# ---- wire layouts ---------------------------------------------------------


class JointState(ctypes.Structure):
    """pointwise_JointState_v1: 64 bytes, 8-byte aligned, no padding."""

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
        return "pointwise_JointState_v1"


class TorqueCommand(ctypes.Structure):
    """pointwise_TorqueCommand_v1: 56 bytes, 8-byte aligned, no padding."""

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
        return "pointwise_TorqueCommand_v1"


assert ctypes.sizeof(JointState) == 64 and ctypes.alignment(JointState) == 8
assert JointState.q_rad.offset == 32 and JointState.qd_rad_s.offset == 48
assert ctypes.sizeof(TorqueCommand) == 56 and ctypes.alignment(TorqueCommand) == 8
assert TorqueCommand.tau_nm.offset == 40


# ---- configuration --------------------------------------------------------


def _get(table: dict, key: str, default):
    value = table.get(key, default)
    return default if value is None else value


@dataclass
class Settings:
    """The parts of a pointwise scenario a plant needs, with the defaults of
    config/paper.toml for every key the file omits."""

    robot: str
    prefix: str
    clock: str
    wait: str
    arm: dict
    torque_max_nm: list[float]
    control_period_s: float
    plant_step_s: float
    substeps: int
    steps: int
    q0: list[float]
    command_timeout_periods: int
    safe_action: str
    damping_nm_s_rad: list[float]
    recovery: str
    plant_core: int | None
    fifo_priority: int
    lock_memory: bool
    spin_finish_s: float


def _ik(x: float, y: float, l1: float, l2: float, elbow: str) -> list[float]:
    cos_q2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if not -1.0 <= cos_q2 <= 1.0:
        raise PlantError(f"path start ({x}, {y}) m is out of the arm's reach")
    sin_q2 = math.sqrt(max(0.0, 1.0 - cos_q2 * cos_q2))
    if elbow == "negative":
        sin_q2 = -sin_q2
    q2 = math.atan2(sin_q2, cos_q2)
    q1 = math.atan2(y, x) - math.atan2(l2 * sin_q2, l1 + l2 * cos_q2)
    return [q1, q2]


def load_settings(path: Path, prefix: str | None, clock: str | None) -> Settings:
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise PlantError(f"{path}: {e}") from e
    arm_t = doc.get("arm", {})
    arm = {
        "m1_kg": float(_get(arm_t, "m1_kg", 2.7)),
        "m2_kg": float(_get(arm_t, "m2_kg", 1.7)),
        "mt_kg": float(_get(arm_t, "mt_kg", 0.6)),
        "l1_m": float(_get(arm_t, "l1_m", 0.4)),
        "l2_m": float(_get(arm_t, "l2_m", 0.3)),
    }
    timing = doc.get("timing", {})
    period = float(_get(timing, "control_period_s", 0.001))
    step = float(_get(timing, "plant_step_s", 0.0001))
    if not (period > 0 and step > 0):
        raise PlantError("timing: control_period_s and plant_step_s must be > 0")
    ratio = period / step
    substeps = round(ratio)
    if substeps < 1 or abs(ratio - substeps) > 1e-9 * ratio:
        raise PlantError(
            f"timing.plant_step_s: {step} s must divide timing.control_period_s = {period} s"
        )
    path_t = doc.get("path", {"kind": "circle"})
    kind = path_t.get("kind", "circle")
    elbow = path_t.get("elbow", "positive")
    if kind == "circle":
        center = _get(path_t, "center_m", [0.45, 0.13])
        radius = float(_get(path_t, "radius_m", 0.03))
        speed = float(_get(path_t, "speed_m_s", 0.1902))
        angle = float(_get(path_t, "start_angle_rad", 0.0))
        laps = float(_get(path_t, "laps", 2.0))
        start = (center[0] + radius * math.cos(angle), center[1] + radius * math.sin(angle))
        path_duration = laps * math.tau / (speed / radius)
    elif kind == "line":
        start = tuple(path_t["start_m"])
        path_duration = float(path_t["duration_s"])
    else:
        raise PlantError(f"path.kind: unknown kind {kind!r}")
    duration = float(_get(timing, "duration_s", path_duration))
    steps = math.floor(duration / period + 1e-9)
    plant_t = doc.get("plant", {})
    for key, value in plant_t.items():
        values = value if isinstance(value, list) else [value]
        if key != "noise_seed" and any(v != 0 for v in values):
            raise PlantError(f"plant.{key}: the MuJoCo plant models no friction or sensor effects")
    ipc = doc.get("ipc", {})
    rt = doc.get("realtime", {})
    safety = doc.get("safety", {})
    limits = doc.get("limits", {})
    settings = Settings(
        robot=_get(doc.get("robot", {}), "name", "scara"),
        prefix=prefix if prefix is not None else _get(ipc, "prefix", ""),
        clock=clock or _get(ipc, "clock", "realtime"),
        wait=_get(ipc, "wait", "event"),
        arm=arm,
        torque_max_nm=[float(v) for v in _get(limits, "torque_max_nm", [4.0, 2.0])],
        control_period_s=period,
        plant_step_s=step,
        substeps=substeps,
        steps=steps,
        q0=_ik(start[0], start[1], arm["l1_m"], arm["l2_m"], elbow),
        command_timeout_periods=int(_get(safety, "command_timeout_periods", 3)),
        safe_action=_get(safety, "safe_action", "zero-torque"),
        damping_nm_s_rad=[float(v) for v in _get(safety, "damping_nm_s_rad", [0.5, 0.2])],
        recovery=_get(safety, "recovery", "on-fresh-input"),
        plant_core=rt.get("plant_core", 0),
        fifo_priority=int(_get(rt, "fifo_priority", 80)),
        lock_memory=bool(_get(rt, "lock_memory", True)),
        spin_finish_s=float(_get(rt, "spin_finish_s", 5e-5)),
    )
    if settings.clock not in ("realtime", "lockstep"):
        raise PlantError(f"ipc.clock: {settings.clock!r} must be realtime or lockstep")
    if settings.safe_action not in ("zero-torque", "damping"):
        raise PlantError(f"safety.safe_action: {settings.safe_action!r} must be zero-torque or damping")
    if settings.recovery not in ("on-fresh-input", "explicit-reset"):
        raise PlantError(f"safety.recovery: {settings.recovery!r} must be on-fresh-input or explicit-reset")
    if settings.command_timeout_periods < 1:
        raise PlantError("safety.command_timeout_periods: must be at least 1")
    return settings


# ---- the MuJoCo arm ---------------------------------------------------------


class MujocoArm:
    """The arm: MJCF model, checked against the config, RK4 at the plant step."""

    def __init__(self, model_path: Path, s: Settings):
        try:
            self.model = mujoco.MjModel.from_xml_path(str(model_path))
        except ValueError as e:
            raise PlantError(f"{model_path}: {e}") from e
        m = self.model
        if m.nv != 2 or m.nu != 2:
            raise PlantError(f"{model_path}: expected 2 joints and 2 motors")
        m.opt.timestep = s.plant_step_s
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self._check_against(s.arm, model_path)
        self.data = mujoco.MjData(m)
        self.data.qpos[:] = s.q0
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(m, self.data)
        self.substeps = s.substeps
        self.period_s = s.control_period_s
        self.periods = 0

    def _check_against(self, arm: dict, model_path: Path) -> None:
        m = self.model
        body = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i): i for i in range(m.nbody)}
        try:
            b1, b2, bt = body["link1"], body["link2"], body["tip"]
        except KeyError as e:
            raise PlantError(f"{model_path}: missing body {e}") from e
        l1, l2 = arm["l1_m"], arm["l2_m"]
        expected = {
            "link1 mass (kg)": (m.body_mass[b1], arm["m1_kg"]),
            "link2 mass (kg)": (m.body_mass[b2], arm["m2_kg"]),
            "tip mass (kg)": (m.body_mass[bt], arm["mt_kg"]),
            "l1 (m)": (m.body_pos[b2][0], l1),
            "l2 (m)": (m.body_pos[bt][0], l2),
            "link1 centre (m)": (m.body_ipos[b1][0], l1 / 2),
            "link2 centre (m)": (m.body_ipos[b2][0], l2 / 2),
            "link1 Izz (kg m^2)": (m.body_inertia[b1][2], arm["m1_kg"] * l1 * l1 / 12),
            "link2 Izz (kg m^2)": (m.body_inertia[b2][2], arm["m2_kg"] * l2 * l2 / 12),
            "tip Izz (kg m^2)": (m.body_inertia[bt][2], 0.0),
        }
        for what, (found, want) in expected.items():
            if abs(found - want) > 1e-12 * max(1.0, abs(want)):
                raise PlantError(
                    f"{model_path}: {what} is {found}, the config's [arm] needs {want}"
                )

    def read_state(self) -> tuple[list[float], list[float], int]:
        d = self.data
        t_ns = round(self.periods * self.period_s * 1e9)
        return [float(d.qpos[0]), float(d.qpos[1])], [float(d.qvel[0]), float(d.qvel[1])], t_ns

    def write_torque(self, tau: list[float]) -> None:
        self.data.ctrl[0] = tau[0]
        self.data.ctrl[1] = tau[1]

    def advance(self) -> None:
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        self.periods += 1


# ---- IPC --------------------------------------------------------------------

PUBSUB_SETTINGS = {
    # The same for joint_state and torque_cmd except history (docs/driver.md).
    "max_publishers": 1,
    "max_subscribers": 4,
    "max_nodes": 16,
    "subscriber_max_buffer_size": 4096,
    "subscriber_max_borrowed_samples": 2,
}
EVENT_SETTINGS = {"max_notifiers": 2, "max_listeners": 8, "max_nodes": 16, "event_id_max_value": 15}
PORT_BUFFER = 4


def _open_pubsub(node, name: str, payload, history: int):
    b = node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload)
    s = PUBSUB_SETTINGS
    service = (
        b.max_publishers(s["max_publishers"])
        .max_subscribers(s["max_subscribers"])
        .max_nodes(s["max_nodes"])
        .subscriber_max_buffer_size(s["subscriber_max_buffer_size"])
        .subscriber_max_borrowed_samples(s["subscriber_max_borrowed_samples"])
        .history_size(history)
        .enable_safe_overflow(True)
        .open_or_create()
    )
    c = service.static_config
    found = (
        c.max_publishers,
        c.max_subscribers,
        c.max_nodes,
        c.subscriber_max_buffer_size,
        c.subscriber_max_borrowed_samples,
        c.history_size,
        c.has_safe_overflow,
    )
    want = tuple(s.values()) + (history, True)
    if found != want:
        raise PlantError(f"service {name} exists with settings {found}, the contract needs {want}")
    return service


def _open_event(node, name: str):
    s = EVENT_SETTINGS
    service = (
        node.service_builder(iox2.ServiceName.new(name))
        .event()
        .max_notifiers(s["max_notifiers"])
        .max_listeners(s["max_listeners"])
        .max_nodes(s["max_nodes"])
        .event_id_max_value(s["event_id_max_value"])
        .disable_deadline()
        .disable_notifier_created_event()
        .disable_notifier_dropped_event()
        .disable_notifier_dead_event()
        .open_or_create()
    )
    c = service.static_config
    found = (c.max_notifiers, c.max_listeners, c.max_nodes, c.event_id_max_value)
    extras = (c.deadline, c.notifier_created_event, c.notifier_dropped_event, c.notifier_dead_event)
    if found != tuple(s.values()) or any(x is not None for x in extras):
        raise PlantError(f"event service {name} exists with other settings")
    return service


class PlantPorts:
    """Joint-state publisher + notifier, torque subscriber + listener."""

    def __init__(self, s: Settings, node_name: str):
        base = f"{s.prefix}pointwise/{s.robot}"
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(node_name))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        state_service = _open_pubsub(self.node, f"{base}/joint_state", JointState, 1)
        try:
            self.state_pub = (
                state_service.publisher_builder()
                .max_loaned_samples(2)
                .backpressure_strategy(iox2.BackpressureStrategy.DiscardData)
                .create()
            )
        except iox2.PublisherCreateError as e:
            raise PlantError(f"another plant already owns {base}/joint_state ({e})") from e
        self.state_notifier = _open_event(self.node, f"{base}/joint_state/event").notifier_builder().create()
        torque_service = _open_pubsub(self.node, f"{base}/torque_cmd", TorqueCommand, 0)
        self.torque_sub = torque_service.subscriber_builder().buffer_size(PORT_BUFFER).history_request(0).create()
        self.torque_listener = _open_event(self.node, f"{base}/torque_cmd/event").listener_builder().create()
        self.refused = 0

    def publish_state(self, msg: JointState) -> None:
        self.state_pub.send_copy(msg)
        self.state_notifier.notify()

    def drain_torque(self) -> list[TorqueCommand]:
        """Every queued command (this build's layout only), oldest first."""
        self.torque_listener.try_wait()
        out = []
        while True:
            sample = self.torque_sub.receive()
            if sample is None:
                return out
            cmd = TorqueCommand.from_buffer_copy(sample.payload().contents)
            sample.delete()
            if cmd.layout_version == LAYOUT_VERSION:
                out.append(cmd)
            else:
                self.refused += 1

    def wait_torque(self, timeout_s: float) -> list[TorqueCommand]:
        cmds = self.drain_torque()
        if cmds or timeout_s <= 0:
            return cmds
        self.torque_listener.timed_wait(iox2.Duration.from_secs_f64(timeout_s))
        return self.drain_torque()


# ---- the runner -------------------------------------------------------------


def monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def percentiles(values: list[int]) -> dict:
    if not values:
        return {"p50": 0.0, "p90": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "count": 0}
    v = sorted(values)
    n = len(v)

    def at(p: float) -> float:
        return float(v[min(max(math.ceil(p * n), 1), n) - 1])

    return {"p50": at(0.5), "p90": at(0.9), "p99": at(0.99), "p999": at(0.999), "max": float(v[-1]), "count": n}


@dataclass
class Report:
    clock: str
    periods: int = 0
    states_published: int = 0
    late_commands: int = 0
    periods_without_command: int = 0
    out_of_bounds_commands: int = 0
    unmatched_commands: int = 0
    watchdog_trips: int = 0
    watchdog_periods: int = 0
    watchdog_recoveries: int = 0
    missed_deadlines: int = 0
    sched_fifo: bool = False
    pinned_core: int | None = None
    stop_reason: str = ""
    rtt: list[int] = field(default_factory=list)
    trip_latency: list[int] = field(default_factory=list)
    watchdog_tripped_at_end: bool = False

    def to_json(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k not in ("rtt", "trip_latency")}
        d["loop_rtt_ns"] = percentiles(self.rtt)
        d["watchdog_time_to_safe_ns"] = percentiles(self.trip_latency)
        return d


STOP = False


def _on_signal(_signum, _frame) -> None:
    global STOP
    STOP = True


class Runner:
    """The plant loop of docs/driver.md, in both clocks."""

    def __init__(self, arm: MujocoArm, ports: PlantPorts, s: Settings, report: Report):
        self.arm, self.ports, self.s, self.report = arm, ports, s, report
        self.held: TorqueCommand | None = None
        self.last: JointState | None = None
        self.qd = [0.0, 0.0]
        self.tripped = False
        self.saturated = False
        self.last_fresh_ns = monotonic_ns()
        self.timeout = s.command_timeout_periods

    # -- the watchdog ----------------------------------------------------------
    def fresh(self, latest: int, answered: int) -> bool:
        return answered <= latest and latest - answered < self.timeout

    def check(self, latest: int, answered: int | None) -> str:
        ok = answered is not None and self.fresh(latest, answered)
        if not self.tripped:
            if ok:
                return "command"
            self.tripped = True
            return "tripped"
        if ok and self.s.recovery == "on-fresh-input":
            self.tripped = False
            return "recovered"
        return "safe"

    def safe_torque(self) -> list[float]:
        if self.s.safe_action == "zero-torque":
            return [0.0, 0.0]
        d = self.s.damping_nm_s_rad
        return self.bound([-d[0] * self.qd[0], -d[1] * self.qd[1]])

    def bound(self, tau) -> list[float]:
        if not all(math.isfinite(t) for t in tau):
            return [0.0, 0.0]
        m = self.s.torque_max_nm
        return [min(max(tau[i], -m[i]), m[i]) for i in range(JOINTS)]

    # -- messages ---------------------------------------------------------------
    def publish(self, k: int) -> None:
        q, qd, t_ns = self.arm.read_state()
        self.qd = qd
        msg = JointState()
        msg.layout_version = LAYOUT_VERSION
        msg.sequence = k
        msg.plant_time_ns = t_ns
        msg.q_rad[0], msg.q_rad[1] = q
        msg.qd_rad_s[0], msg.qd_rad_s[1] = qd
        flags = 0
        if not all(math.isfinite(v) for v in q + qd):
            flags |= FAULT_SENSOR
        if self.s.clock == "lockstep":
            flags |= LOCKSTEP
        if self.saturated:
            flags |= SATURATED_COMMAND
        if self.tripped:
            flags |= FAULT_WATCHDOG
        if self.held is not None and not self.answers_last():
            flags |= STALE_COMMAND
        msg.status_flags = flags
        msg.publish_time_ns = monotonic_ns()
        self.ports.publish_state(msg)
        self.report.states_published += 1
        self.last = msg

    def republish(self) -> None:
        if self.last is not None:
            self.last.publish_time_ns = monotonic_ns()
            self.ports.publish_state(self.last)

    def answers_last(self) -> bool:
        return self.held is not None and self.last is not None and self.held.state_sequence == self.last.sequence

    def accept(self, cmd: TorqueCommand, arrival_ns: int) -> None:
        last = self.last
        if last is None or cmd.state_sequence > last.sequence:
            self.report.unmatched_commands += 1
            return
        if cmd.state_sequence == last.sequence and cmd.state_publish_time_ns == last.publish_time_ns:
            self.report.rtt.append(arrival_ns - last.publish_time_ns)
        if self.fresh(last.sequence, cmd.state_sequence):
            self.last_fresh_ns = arrival_ns
        tau = [cmd.tau_nm[0], cmd.tau_nm[1]]
        if self.bound(tau) != tau:
            self.report.out_of_bounds_commands += 1
            self.saturated = True
        self.held = cmd
        if cmd.state_sequence == last.sequence:
            verdict = self.check(last.sequence, cmd.state_sequence)
            if verdict == "recovered":
                self.report.watchdog_recoveries += 1
            if verdict in ("command", "recovered"):
                self.arm.write_torque(self.bound(tau))

    def take_queued(self) -> None:
        for c in self.ports.drain_torque():
            self.accept(c, monotonic_ns())

    def wait_answer(self, until_ns: int | None) -> bool:
        resend_at = monotonic_ns() + int(RESEND_INTERVAL_S * 1e9)
        while True:
            if self.answers_last():
                return True
            if STOP:
                return False
            now = monotonic_ns()
            if until_ns is not None and now >= until_ns:
                return False
            if self.s.wait == "busy-poll":
                got = self.ports.drain_torque()
            elif until_ns is None:
                got = self.ports.wait_torque(RESEND_INTERVAL_S)
            else:
                # Before a deadline: the listener's timed wait is a socket
                # timeout, rounded up to whole scheduler ticks (several ms),
                # so poll the subscriber and sleep in short slices instead.
                got = self.ports.drain_torque()
                if not got:
                    time.sleep(min(POLL_SLICE_S, (until_ns - now) / 1e9))
            for c in got:
                self.accept(c, monotonic_ns())
            if not got and until_ns is None and monotonic_ns() >= resend_at:
                self.republish()
                resend_at = monotonic_ns() + int(RESEND_INTERVAL_S * 1e9)

    def step_period(self) -> None:
        latest = self.last.sequence if self.last is not None else 0
        verdict = self.check(latest, None if self.held is None else self.held.state_sequence)
        if verdict in ("tripped", "safe"):
            self.report.watchdog_periods += 1
            tau = self.safe_torque()
        else:
            if verdict == "recovered":
                self.report.watchdog_recoveries += 1
            tau = [0.0, 0.0] if self.held is None else self.bound([self.held.tau_nm[0], self.held.tau_nm[1]])
        self.arm.write_torque(tau)
        if verdict == "tripped":
            self.report.watchdog_trips += 1
            self.report.trip_latency.append(monotonic_ns() - self.last_fresh_ns)
        if self.held is None:
            self.report.periods_without_command += 1
        elif not self.answers_last():
            self.report.late_commands += 1
        self.arm.advance()
        self.report.periods += 1

    def sleep_until(self, deadline_ns: int) -> None:
        spin_ns = int(self.s.spin_finish_s * 1e9)
        coarse = deadline_ns - max(spin_ns, 200_000)  # Python wakes late: spin the last 0.2 ms
        now = monotonic_ns()
        if now < coarse:
            time.sleep((coarse - now) / 1e9)
        while monotonic_ns() < deadline_ns:
            pass

    def run(self) -> str:
        s = self.s
        period_ns = round(s.control_period_s * 1e9)
        spin_ns = round(s.spin_finish_s * 1e9)
        next_deadline = monotonic_ns()
        k = 0
        while True:
            if k > 0:
                if s.clock == "realtime":
                    self.take_queued()
                    self.sleep_until(next_deadline)
                    now = monotonic_ns()
                    next_deadline += period_ns
                    if now >= next_deadline:
                        behind = (now - next_deadline) // period_ns + 1
                        self.report.missed_deadlines += behind
                        next_deadline += behind * period_ns
                self.step_period()
            if STOP:
                return "signal"
            self.publish(k)
            is_last = k >= s.steps
            if s.clock == "realtime" and k == 0:
                answered = self.wait_answer(None)
                next_deadline = monotonic_ns() + period_ns
            elif s.clock == "lockstep" and not is_last:
                answered = self.wait_answer(None)
            elif s.clock == "realtime" and not is_last:
                answered = self.wait_answer(next_deadline - spin_ns)
            else:
                answered = self.wait_answer(monotonic_ns() + int(FINAL_ANSWER_WAIT_S * 1e9))
            if not answered and STOP:
                return "signal"
            if is_last:
                return "end-of-path"
            k += 1


def apply_realtime(s: Settings, report: Report) -> None:
    """Pinning, SCHED_FIFO and mlockall as asked; each falls back with a warning."""
    if s.plant_core is not None:
        try:
            os.sched_setaffinity(0, {s.plant_core})
            report.pinned_core = s.plant_core
        except OSError as e:
            print(f"mujoco-plant: warning: cannot pin to core {s.plant_core}: {e}", file=sys.stderr)
    if s.fifo_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(s.fifo_priority))
            report.sched_fifo = True
        except OSError as e:
            print(f"mujoco-plant: warning: SCHED_FIFO refused ({e}); normal scheduler", file=sys.stderr)
    if s.lock_memory:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(3) != 0:  # MCL_CURRENT | MCL_FUTURE
            print("mujoco-plant: warning: mlockall refused; memory may page", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, required=True, help="pointwise scenario TOML")
    ap.add_argument("--prefix", help="service-name prefix (overrides ipc.prefix)")
    ap.add_argument("--clock", choices=["realtime", "lockstep"], help="overrides ipc.clock")
    ap.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="MJCF model (default config/scara.xml)")
    ap.add_argument("--report", type=Path, help="write the plant report (JSON) here when stopping")
    ap.add_argument("--node-name", default="pointwise-mujoco-plant", help="iceoryx2 node name")
    args = ap.parse_args(argv)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    try:
        s = load_settings(args.config, args.prefix, args.clock)
        arm = MujocoArm(args.model, s)
        ports = PlantPorts(s, args.node_name)
    except PlantError as e:
        print(f"mujoco-plant: error: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # iceoryx2 errors are exceptions of their own types
        print(f"mujoco-plant: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    report = Report(clock=s.clock)
    apply_realtime(s, report)
    print(
        f"mujoco-plant: {s.clock}, {s.steps} steps of {s.control_period_s} s, "
        f"{s.substeps} RK4 substeps each, on {s.prefix}pointwise/{s.robot}/joint_state",
        file=sys.stderr,
    )
    runner = Runner(arm, ports, s, report)
    try:
        report.stop_reason = runner.run()
    except Exception as e:
        print(f"mujoco-plant: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    finally:
        arm.write_torque([0.0, 0.0])
    report.watchdog_tripped_at_end = runner.tripped
    if args.report is not None:
        args.report.write_text(json.dumps(report.to_json(), indent=2) + "\n")
    print(
        f"mujoco-plant: stopped ({report.stop_reason}) after {report.periods} periods, "
        f"{report.late_commands} late commands, {report.watchdog_trips} watchdog trips",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
