"""The scenario as the pointwise daemons run it, read from the `pointwise` binary.

`pointwise scenario --config FILE --resolved --json` prints the scenario with
every default applied and every derived value computed (service names, N,
substeps, the initial joint state from the inverse kinematics of the path's
start); docs/driver.md, "The resolved scenario", lists its keys. This module
runs it and keeps what a driver needs, so no driver re-implements the TOML
defaults or the kinematics.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from .errors import DriverError
from .messages import check_wire

#: The `schema` this kit reads for the SCARA format.
SCHEMA = "pointwise_scenario_v1"

#: The `schema` this kit reads for an arm scenario (`[robot] urdf = ...`).
ARM_SCHEMA = "pointwise_arm_scenario_v1"

#: Environment variable naming the `pointwise` binary when no path is given.
BINARY_ENV = "POINTWISE_BIN"

_REPO_BUILD = Path(__file__).resolve().parents[3] / "target" / "release" / "pointwise"


def find_pointwise(explicit: str | os.PathLike | None = None) -> Path:
    """The `pointwise` binary: `explicit`, else `$POINTWISE_BIN`, else `pointwise`
    on the PATH, else this checkout's `target/release/pointwise`."""
    if explicit is not None:
        if Path(explicit).is_file():
            return Path(explicit)
        raise DriverError(f"the pointwise binary {explicit} does not exist")
    for candidate in (os.environ.get(BINARY_ENV), shutil.which("pointwise"), _REPO_BUILD):
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    raise DriverError(
        f"cannot find the pointwise binary: pass --pointwise PATH or set {BINARY_ENV} "
        "(or build it: cargo build --release)"
    )


@dataclass(frozen=True)
class Scenario:
    """What a driver needs of one scenario (SI units, names as in the JSON)."""

    #: The whole `--resolved --json` document, for anything not copied below.
    raw: dict
    robot: str
    prefix: str
    #: `realtime` or `lockstep`.
    clock: str
    #: `event` or `busy-poll`.
    wait: str
    #: Full service names: joint_state, joint_state_event, torque_cmd, torque_cmd_event, telemetry.
    services: dict
    control_period_s: float
    plant_step_s: float
    substeps: int
    #: Joints of the arm (the scenario's model's); every message carries this joint_count.
    joints: int
    #: K: states k = 0..K are published, K periods integrated (docs/driver.md, "Timing").
    steps: int
    torque_max_nm: tuple
    command_timeout_periods: int
    #: `zero-torque`, `damping` or `hold` (gravity compensation and a damped
    #: joint hold of the pose where the safe action began; needs
    #: `Arm.inverse_dynamics`).
    safe_action: str
    damping_nm_s_rad: tuple
    #: The hold's natural frequency (rad/s) and damping ratio.
    hold_frequency_rad_s: float
    hold_damping_ratio: float
    #: `on-fresh-input` or `explicit-reset`.
    recovery: str
    #: Initial joint angles: the inverse kinematics of the path's start.
    q0_rad: tuple
    #: Initial joint rates (at rest).
    qd0_rad_s: tuple
    #: The true SCARA: m1_kg, m2_kg, mt_kg, l1_m, l2_m (empty for an arm scenario).
    arm: dict
    #: An arm scenario's URDF arm: path (absolute), base_link, tip_link,
    #: joint_names, gravity_m_s2; None for the SCARA format.
    urdf: dict | None
    #: Plant options (friction, encoder, noise); all zero in the paper scenario.
    plant: dict
    #: controller_core, plant_core (None: not pinned), fifo_priority, lock_memory, spin_finish_s.
    realtime: dict
    #: The controller's law: rmac, pointwise-optimal or pd-optimal.
    law: str

    @classmethod
    def from_json(cls, doc: dict) -> "Scenario":
        """Reads the document; a missing key or another schema is a DriverError."""
        schema = doc.get("schema")
        if schema not in (SCHEMA, ARM_SCHEMA):
            raise DriverError(
                f"the pointwise binary prints scenario schema {schema!r}, this kit reads {SCHEMA} and {ARM_SCHEMA}"
            )
        try:
            check_wire(doc["wire"])
            ipc, timing, safety, start = doc["ipc"], doc["timing"], doc["safety"], doc["initial_state"]
            return cls(
                raw=doc,
                robot=doc["robot"],
                prefix=ipc["prefix"],
                clock=ipc["clock"],
                wait=ipc["wait"],
                services=dict(ipc["services"]),
                control_period_s=float(timing["control_period_s"]),
                plant_step_s=float(timing["plant_step_s"]),
                substeps=int(timing["substeps"]),
                joints=int(doc["wire"]["joints"]),
                steps=int(timing["steps"]),
                torque_max_nm=tuple(float(v) for v in doc["limits"]["torque_max_nm"]),
                command_timeout_periods=int(safety["command_timeout_periods"]),
                safe_action=safety["safe_action"],
                damping_nm_s_rad=tuple(float(v) for v in safety["damping_nm_s_rad"]),
                hold_frequency_rad_s=float(safety["hold_frequency_rad_s"]),
                hold_damping_ratio=float(safety["hold_damping_ratio"]),
                recovery=safety["recovery"],
                q0_rad=tuple(float(v) for v in start["q_rad"]),
                qd0_rad_s=tuple(float(v) for v in start["qd_rad_s"]),
                arm=dict(doc["arm"]) if schema == SCHEMA else {},
                urdf=dict(doc["urdf"]) if schema == ARM_SCHEMA else None,
                plant=dict(doc["plant"]),
                realtime=dict(doc["realtime"]),
                law=doc["controller"]["law"],
            )
        except KeyError as e:
            raise DriverError(f"the pointwise scenario has no key {e}") from e


def load_scenario(
    pointwise: str | os.PathLike | None,
    config: str | os.PathLike | None,
    prefix: str | None = None,
    clock: str | None = None,
) -> Scenario:
    """Runs `pointwise scenario --resolved --json` on `config` (None: the
    built-in paper scenario) with the given overrides and reads its answer.
    A bad config is a DriverError carrying pointwise's own one-line message."""
    cmd = [str(find_pointwise(pointwise)), "scenario", "--resolved", "--json"]
    if config is not None:
        cmd += ["--config", str(config)]
    if prefix is not None:
        cmd += ["--prefix", prefix]
    if clock is not None:
        cmd += ["--clock", clock]
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as e:
        raise DriverError(f"cannot run {cmd[0]}: {e}") from e
    if run.returncode != 0:
        lines = [l.strip().removeprefix("error: ") for l in run.stderr.splitlines() if l.strip()]
        message = "; ".join(lines) or f"{cmd[0]} scenario: exit status {run.returncode}"
        raise DriverError(message)
    try:
        doc = json.loads(run.stdout)
    except json.JSONDecodeError as e:
        raise DriverError(f"{' '.join(cmd)} printed no JSON: {e}") from e
    return Scenario.from_json(doc)
