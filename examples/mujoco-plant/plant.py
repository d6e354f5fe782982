#!/usr/bin/env python3
"""A foreign plant for pointwise: the SCARA arm simulated by MuJoCo, speaking
the driver contract (docs/driver.md) through the kit in examples/python/
(pointwise_driver) over the iceoryx2 Python bindings.

    python3 examples/mujoco-plant/plant.py --config config/paper.toml \\
        [--pointwise target/release/pointwise] [--prefix P] [--clock lockstep]

It builds the arm from the MJCF model config/scara.xml, checked against the
scenario's true arm, starts it at the scenario's initial state, and steps
MuJoCo's RK4 `timing.substeps` times per control period. The scenario comes
resolved from the `pointwise` binary; the kit runs the loop.

Requires: pip install iceoryx2==0.10.0 mujoco
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "python"))

import mujoco  # noqa: E402

from pointwise_driver import Arm, ArmState, DriverError, Scenario, run_driver  # noqa: E402

DEFAULT_MODEL = HERE.parent.parent / "config" / "scara.xml"


class MujocoArm(Arm):
    """The arm: MJCF model checked against the scenario, RK4 at the plant step."""

    simulated = True

    def __init__(self, model_path: Path, s: Scenario):
        effects = {k: v for k, v in s.plant.items() if k != "noise_seed"}
        for key, value in effects.items():
            if any(v != 0 for v in (value if isinstance(value, list) else [value])):
                raise DriverError(f"plant.{key}: the MuJoCo plant models no friction or sensor effects")
        try:
            self.model = mujoco.MjModel.from_xml_path(str(model_path))
        except ValueError as e:
            raise DriverError(f"{model_path}: {e}") from e
        m = self.model
        if m.nv != 2 or m.nu != 2:
            raise DriverError(f"{model_path}: expected 2 joints and 2 motors")
        m.opt.timestep = s.plant_step_s
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self._check_against(s.arm, model_path)
        self.data = mujoco.MjData(m)
        self.data.qpos[:] = s.q0_rad
        self.data.qvel[:] = s.qd0_rad_s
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
            raise DriverError(f"{model_path}: missing body {e}") from e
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
                raise DriverError(f"{model_path}: {what} is {found}, the scenario's [arm] needs {want}")

    def read_state(self) -> ArmState:
        d = self.data
        t_ns = round(self.periods * self.period_s * 1e9)
        return ArmState((float(d.qpos[0]), float(d.qpos[1])), (float(d.qvel[0]), float(d.qvel[1])), t_ns)

    def write_torque(self, tau_nm) -> None:
        self.data.ctrl[0] = tau_nm[0]
        self.data.ctrl[1] = tau_nm[1]

    def advance(self, period_s: float) -> None:
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        self.periods += 1


def main(argv: list | None = None) -> int:
    return run_driver(
        lambda s, args: MujocoArm(args.model, s),
        program="mujoco-plant",
        description="The SCARA arm in MuJoCo as a pointwise plant (docs/driver.md).",
        extra_arguments=lambda ap: ap.add_argument(
            "--model", type=Path, default=DEFAULT_MODEL, help="MJCF model (default config/scara.xml)"
        ),
        argv=argv,
    )


if __name__ == "__main__":
    sys.exit(main())
