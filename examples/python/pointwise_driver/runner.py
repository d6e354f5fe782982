"""The driver loop of docs/driver.md, in both clocks, for any `Arm`.

The runner owns the loop: publishing states, taking in commands, deadlines on
CLOCK_MONOTONIC (realtime) or waiting for each answer (lockstep), the command
watchdog and its safe action, the torque bound, and the report. An arm only
moves numbers between the runner and the device.
"""

from __future__ import annotations

import ctypes
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import NamedTuple

from .errors import DriverError
from .messages import (
    BRAKED,
    FAULT_SENSOR,
    FAULT_WATCHDOG,
    LAYOUT_VERSION,
    LOCKSTEP,
    SATURATED_COMMAND,
    STALE_COMMAND,
    JointState,
    TorqueCommand,
    command_refusal,
)
from .scenario import Scenario

#: An unanswered state is re-sent this often while the driver waits without a
#: deadline; blocking waits re-check for a stop request as often (s).
RESEND_INTERVAL_S = 0.050
#: Slice of the poll-and-sleep wait for a command before a deadline (s).
POLL_SLICE_S = 50e-6
#: How long the driver waits for the answer to the scenario's last state (s).
FINAL_ANSWER_WAIT_S = 0.200
#: Python wakes late from sleep: spin at least this long before a deadline (s).
MIN_SPIN_S = 200e-6


class ArmState(NamedTuple):
    """One reading of the arm."""

    #: Joint positions q1..qN (rad), N = the scenario's `joints`.
    q_rad: tuple
    #: Joint rates q̇1..q̇N (rad/s).
    qd_rad_s: tuple
    #: The device's own timestamp of the reading (ns); simulated time k·T in a simulator.
    time_ns: int


class Arm:
    """What a driver supplies: `read_state` and `write_torque`; the rest has defaults.

    `read_state`, `write_torque` and `advance` run inside the loop: keep them
    short and bounded (no logging, no blocking I/O beyond the device's own).
    `enable` and `disable` run outside it. Raise an exception for a device
    fault: the runner stops, writes zero torque and calls `disable`.

    A simulator integrates one control period in `advance` and sets
    `simulated = True`; only simulators can run in lockstep. On a real arm time
    passes by itself: keep the no-op `advance` and apply torques at once.
    """

    #: True for a simulator whose time only moves in `advance`.
    simulated = False

    def read_state(self) -> ArmState:
        """Reads the joint state now; called once per period, right before publishing."""
        raise NotImplementedError

    def write_torque(self, tau_nm: tuple) -> None:
        """Applies `tau_nm` (N·m, finite, inside the bound) until the next call."""
        raise NotImplementedError

    def advance(self, period_s: float) -> None:
        """A simulator integrates one control period under the last torque."""

    def enable(self) -> None:
        """Powers the drives before the loop starts."""

    def disable(self) -> None:
        """Powers the drives down after the loop (zero torque was just written)."""

    def status_flags(self) -> int:
        """Extra JointState status bits (e.g. FAULT_SENSOR, JOINT_LIMIT) of the device."""
        return 0

    def inverse_dynamics(self, q_rad: tuple, qd_rad_s: tuple, qdd_rad_s2: tuple) -> tuple:
        """The torque (N·m) that gives the arm `qdd_rad_s2` at `q_rad`, `qd_rad_s`,
        gravity included: what the `hold` safe action commands through. Needed
        only when the scenario's safe action is `hold` (a driver without it is
        refused at start); it runs inside the loop."""
        raise NotImplementedError

    def set_brakes(self, engaged: bool) -> bool:
        """Engages or releases the arm's own brakes, if it has any; returns whether
        they hold the arm now. While they do, the runner writes zero torque
        instead of its safe action and sets BRAKED. Default: no brakes."""
        return False


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC (ns), the clock every process on the machine shares."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def bound(tau, torque_max_nm) -> tuple:
    """Each component clipped to ±torque_max_nm; zero torque if any is non-finite."""
    n = len(torque_max_nm)
    if not all(math.isfinite(tau[i]) for i in range(n)):
        return (0.0,) * n
    return tuple(min(max(tau[i], -torque_max_nm[i]), torque_max_nm[i]) for i in range(n))


class Watchdog:
    """The command watchdog: pure logic, fed state sequences, no clock of its own.

    A command answering state `answered` is fresh while the latest published
    state is `latest` when `answered <= latest < answered + timeout`.
    """

    COMMAND, RECOVERED, TRIPPED, SAFE = "command", "recovered", "tripped", "safe"

    def __init__(self, timeout_periods: int, recovery: str):
        self.timeout = max(1, timeout_periods)
        self.on_fresh_input = recovery == "on-fresh-input"
        #: True while the safe action is in force.
        self.tripped = False

    def fresh(self, latest: int, answered: int) -> bool:
        """Whether a command answering `answered` is fresh after state `latest`."""
        return answered <= latest and latest - answered < self.timeout

    def check(self, latest: int, answered: int | None) -> str:
        """The verdict for the command held now (None: never any)."""
        ok = answered is not None and self.fresh(latest, answered)
        if not self.tripped:
            if ok:
                return self.COMMAND
            self.tripped = True
            return self.TRIPPED
        if ok and self.on_fresh_input:
            self.tripped = False
            return self.RECOVERED
        return self.SAFE


def percentiles(values: list) -> dict:
    """p50 … max and count of `values`, as in pointwise's reports."""
    if not values:
        return {"p50": 0.0, "p90": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "count": 0}
    v = sorted(values)
    n = len(v)

    def at(p: float) -> float:
        return float(v[min(max(math.ceil(p * n), 1), n) - 1])

    return {"p50": at(0.5), "p90": at(0.9), "p99": at(0.99), "p999": at(0.999), "max": float(v[-1]), "count": n}


@dataclass
class Report:
    """The plant report (keys as pointwise::daemon::PlantReport).

    `clock` is "realtime" or "lockstep" and `stop_reason` "end-of-path" or
    "signal" (None, written as null, until the run has ended): pointwise
    refuses a report with any other string as malformed.
    """

    clock: str
    periods: int = 0
    states_published: int = 0
    late_commands: int = 0
    periods_without_command: int = 0
    out_of_bounds_commands: int = 0
    unmatched_commands: int = 0
    #: Commands dropped for another layout version or joint count (or stray entries).
    refused_messages: int = 0
    watchdog_trips: int = 0
    watchdog_periods: int = 0
    watchdog_recoveries: int = 0
    missed_deadlines: int = 0
    sched_fifo: bool = False
    pinned_core: int | None = None
    stop_reason: str | None = None
    rtt: list = field(default_factory=list)
    trip_latency: list = field(default_factory=list)
    watchdog_tripped_at_end: bool = False

    def to_json(self) -> dict:
        """The report as a JSON object."""
        d = {k: v for k, v in self.__dict__.items() if k not in ("rtt", "trip_latency")}
        d["loop_rtt_ns"] = percentiles(self.rtt)
        d["watchdog_time_to_safe_ns"] = percentiles(self.trip_latency)
        return d


class StopFlag:
    """Set by SIGINT/SIGTERM once `install` ran; the loop checks it."""

    def __init__(self):
        self.stop = False

    def install(self) -> None:
        """Routes SIGINT and SIGTERM here."""
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, _signum, _frame) -> None:
        self.stop = True


class Runner:
    """Runs one arm on one set of ports for the scenario's N periods."""

    def __init__(self, arm: Arm, ports, s: Scenario, report: Report, stop: StopFlag):
        if s.clock == "lockstep" and not arm.simulated:
            raise DriverError("lockstep needs a simulated arm (on hardware, time passes by itself)")
        self.arm, self.ports, self.s, self.report, self.stop = arm, ports, s, report, stop
        self.watchdog = Watchdog(s.command_timeout_periods, s.recovery)
        self.held: TorqueCommand | None = None
        self.last: JointState | None = None
        #: N, the arm's joints: every state says so, commands for another N are refused.
        self.n = s.joints
        self.q = (0.0,) * self.n
        self.qd = (0.0,) * self.n
        #: The pose the hold keeps (set when a safe action begins).
        self.anchor: tuple | None = None
        #: The arm's own brakes hold it.
        self.braked = False
        if s.safe_action not in ("zero-torque", "damping", "hold"):
            raise DriverError(f"safe action {s.safe_action!r}: this kit knows zero-torque, damping and hold")
        if s.safe_action == "hold" and type(arm).inverse_dynamics is Arm.inverse_dynamics:
            raise DriverError(
                "the scenario's safe action is hold: the arm must implement inverse_dynamics "
                "(or choose safety.safe_action = \"damping\" or \"zero-torque\")"
            )
        self.saturated = False
        self.last_fresh_ns = monotonic_ns()

    # -- torques ----------------------------------------------------------------
    def bound(self, tau) -> tuple:
        """`tau` inside the scenario's torque bound."""
        return bound(tau, self.s.torque_max_nm)

    def safe_torque(self) -> tuple:
        """The safe action: zero, the damping brake −D q̇, or the hold — the
        computed torque M(q)(ω²(q₀ − q) − 2ζω q̇) + h(q, q̇) toward the pose q₀
        where the safe action began — clipped to the bound (zero if not finite)."""
        if self.s.safe_action == "zero-torque":
            return (0.0,) * self.n
        if self.s.safe_action == "damping":
            d = self.s.damping_nm_s_rad
            return self.bound([-d[i] * self.qd[i] for i in range(self.n)])
        if self.anchor is None:
            self.anchor = self.q
        w, z = self.s.hold_frequency_rad_s, self.s.hold_damping_ratio
        qdd = tuple(w * w * (self.anchor[i] - self.q[i]) - 2.0 * z * w * self.qd[i] for i in range(self.n))
        return self.bound(self.arm.inverse_dynamics(self.q, self.qd, qdd))

    # -- messages ---------------------------------------------------------------
    def publish(self, k: int) -> None:
        """Reads the arm and publishes state k."""
        q, qd, t_ns = self.arm.read_state()
        self.q, self.qd = q, qd
        msg = JointState()
        msg.layout_version = LAYOUT_VERSION
        msg.sequence = k
        msg.plant_time_ns = t_ns
        msg.joint_count = self.n
        for i in range(self.n):
            msg.q_rad[i] = q[i]
            msg.qd_rad_s[i] = qd[i]
        flags = self.arm.status_flags()
        if not all(math.isfinite(v) for v in (*q, *qd)):
            flags |= FAULT_SENSOR
        if self.s.clock == "lockstep":
            flags |= LOCKSTEP
        if self.saturated:
            flags |= SATURATED_COMMAND
        if self.watchdog.tripped:
            flags |= FAULT_WATCHDOG
        if self.braked:
            flags |= BRAKED
        if self.held is not None and not self.answers_last():
            flags |= STALE_COMMAND
        msg.status_flags = flags
        msg.publish_time_ns = monotonic_ns()
        self.ports.publish_state(msg)
        self.report.states_published += 1
        self.last = msg

    def republish(self) -> None:
        """Re-sends the last state with a new publish time."""
        if self.last is not None:
            self.last.publish_time_ns = monotonic_ns()
            self.ports.publish_state(self.last)

    def answers_last(self) -> bool:
        """Whether the held command answers the last published state."""
        return self.held is not None and self.last is not None and self.held.state_sequence == self.last.sequence

    def accept(self, cmd: TorqueCommand, arrival_ns: int) -> None:
        """Takes in one command; applies it at once when it answers the last state."""
        last = self.last
        if command_refusal(cmd, self.n) is not None:
            self.report.refused_messages += 1
            return
        if last is None or cmd.state_sequence > last.sequence:
            self.report.unmatched_commands += 1
            return
        if cmd.state_sequence == last.sequence and cmd.state_publish_time_ns == last.publish_time_ns:
            self.report.rtt.append(arrival_ns - last.publish_time_ns)
        if self.watchdog.fresh(last.sequence, cmd.state_sequence):
            self.last_fresh_ns = arrival_ns
        tau = tuple(cmd.tau_nm[i] for i in range(self.n))
        if self.bound(tau) != tau:
            self.report.out_of_bounds_commands += 1
            self.saturated = True
        self.held = cmd
        if cmd.state_sequence == last.sequence:
            verdict = self.watchdog.check(last.sequence, cmd.state_sequence)
            if verdict == Watchdog.RECOVERED:
                self.report.watchdog_recoveries += 1
            if verdict in (Watchdog.COMMAND, Watchdog.RECOVERED):
                self.arm.write_torque(self.bound(tau))

    def take_queued(self) -> None:
        """Takes in every queued command."""
        for c in self.ports.drain_torque():
            self.accept(c, monotonic_ns())

    def wait_answer(self, until_ns: int | None) -> bool:
        """Waits for the answer to the last state until `until_ns` (None: no
        deadline, re-sending the state every RESEND_INTERVAL_S)."""
        resend_at = monotonic_ns() + int(RESEND_INTERVAL_S * 1e9)
        while True:
            if self.answers_last():
                return True
            if self.stop.stop:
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

    # -- the period boundary ----------------------------------------------------
    def step_period(self) -> None:
        """Watchdog, torque, one period of the arm."""
        latest = self.last.sequence if self.last is not None else 0
        verdict = self.watchdog.check(latest, None if self.held is None else self.held.state_sequence)
        if verdict in (Watchdog.TRIPPED, Watchdog.SAFE):
            self.report.watchdog_periods += 1
            if not self.braked:
                self.braked = self.arm.set_brakes(True)
            tau = (0.0,) * self.n if self.braked else self.safe_torque()
        else:
            if verdict == Watchdog.RECOVERED:
                self.report.watchdog_recoveries += 1
            if self.braked:
                self.braked = self.arm.set_brakes(False)
            self.anchor = None
            tau = (0.0,) * self.n if self.held is None else self.bound(tuple(self.held.tau_nm))
        self.arm.write_torque(tau)
        if verdict == Watchdog.TRIPPED:
            self.report.watchdog_trips += 1
            self.report.trip_latency.append(monotonic_ns() - self.last_fresh_ns)
        if self.held is None:
            self.report.periods_without_command += 1
        elif not self.answers_last():
            self.report.late_commands += 1
        self.arm.advance(self.s.control_period_s)
        self.report.periods += 1

    def sleep_until(self, deadline_ns: int) -> None:
        """Sleeps, then spins, until the absolute deadline."""
        spin_ns = int(self.s.realtime["spin_finish_s"] * 1e9)
        coarse = deadline_ns - max(spin_ns, int(MIN_SPIN_S * 1e9))
        now = monotonic_ns()
        if now < coarse:
            time.sleep((coarse - now) / 1e9)
        while monotonic_ns() < deadline_ns:
            pass

    def run(self) -> str:
        """The loop; returns the stop reason, `end-of-path` or `signal`."""
        s = self.s
        realtime = s.clock == "realtime"
        period_ns = round(s.control_period_s * 1e9)
        spin_ns = round(s.realtime["spin_finish_s"] * 1e9)
        next_deadline = monotonic_ns()
        k = 0
        while True:
            if k > 0:
                if realtime:
                    self.take_queued()
                    self.sleep_until(next_deadline)
                    now = monotonic_ns()
                    next_deadline += period_ns
                    if now >= next_deadline:
                        behind = (now - next_deadline) // period_ns + 1
                        self.report.missed_deadlines += behind
                        next_deadline += behind * period_ns
                self.step_period()
            if self.stop.stop:
                return "signal"
            self.publish(k)
            is_last = k >= s.steps
            if realtime and k == 0:
                answered = self.wait_answer(None)
                next_deadline = monotonic_ns() + period_ns
            elif not realtime and not is_last:
                answered = self.wait_answer(None)
            elif realtime and not is_last:
                answered = self.wait_answer(next_deadline - spin_ns)
            else:
                answered = self.wait_answer(monotonic_ns() + int(FINAL_ANSWER_WAIT_S * 1e9))
            if not answered and self.stop.stop:
                return "signal"
            if is_last:
                return "end-of-path"
            k += 1


def apply_realtime(s: Scenario, report: Report, program: str) -> None:
    """Pinning, SCHED_FIFO and mlockall as the scenario asks; each falls back with a warning."""
    rt = s.realtime
    core = rt.get("plant_core")
    if core is not None:
        try:
            os.sched_setaffinity(0, {core})
            report.pinned_core = core
        except OSError as e:
            print(f"{program}: warning: cannot pin to core {core}: {e}", file=sys.stderr)
    if rt["fifo_priority"] > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt["fifo_priority"]))
            report.sched_fifo = True
        except OSError as e:
            print(f"{program}: warning: SCHED_FIFO refused ({e}); normal scheduler", file=sys.stderr)
    if rt["lock_memory"]:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(3) != 0:  # MCL_CURRENT | MCL_FUTURE
            print(f"{program}: warning: mlockall refused; memory may page", file=sys.stderr)
