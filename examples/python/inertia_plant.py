#!/usr/bin/env python3
"""The smallest driver on the kit: two independent joint inertias, no MuJoCo,
no numpy — a template for a new arm and the kit's own test plant.

    python3 examples/python/inertia_plant.py --config FILE [--pointwise BIN] \\
        [--inertia-kg-m2 I1,I2]

Each joint is a rigid rotor, I_i q̈_i = τ_i, integrated with semi-implicit
Euler at the scenario's plant step (q̇ first, then q with the new q̇),
`timing.substeps` steps per control period, from the scenario's initial state.
It is not the SCARA (no coupling, no Coriolis terms), so the controller's
model is wrong for it; what it shows is the contract, not tracking.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pointwise_driver import Arm, ArmState, DriverError, Scenario, run_driver  # noqa: E402

#: Default inertias (kg·m²): about the diagonal of the paper arm's M(q) at its start.
DEFAULT_INERTIA_KG_M2 = (0.6, 0.1)


class InertiaArm(Arm):
    """Two decoupled rotors, I q̈ = τ, semi-implicit Euler."""

    simulated = True

    def __init__(self, s: Scenario, inertia_kg_m2: tuple):
        if not all(i > 0 for i in inertia_kg_m2):
            raise DriverError(f"--inertia-kg-m2: {inertia_kg_m2} must be positive")
        self.inertia = inertia_kg_m2
        self.q = list(s.q0_rad)
        self.qd = list(s.qd0_rad_s)
        self.tau = [0.0, 0.0]
        self.step_s = s.plant_step_s
        self.substeps = s.substeps
        self.period_ns = s.control_period_s * 1e9
        self.periods = 0

    def read_state(self) -> ArmState:
        return ArmState(tuple(self.q), tuple(self.qd), round(self.periods * self.period_ns))

    def write_torque(self, tau_nm) -> None:
        self.tau = [tau_nm[0], tau_nm[1]]

    def advance(self, period_s: float) -> None:
        h = self.step_s
        for _ in range(self.substeps):
            for i in range(2):
                self.qd[i] += self.tau[i] / self.inertia[i] * h
                self.q[i] += self.qd[i] * h
        self.periods += 1


def _pair(text: str) -> tuple:
    a, b = text.split(",")
    return (float(a), float(b))


if __name__ == "__main__":
    sys.exit(
        run_driver(
            lambda s, args: InertiaArm(s, args.inertia_kg_m2),
            program="inertia-plant",
            description="Two joint inertias as a pointwise plant, on the Python driver kit.",
            extra_arguments=lambda ap: ap.add_argument(
                "--inertia-kg-m2", type=_pair, default=DEFAULT_INERTIA_KG_M2, help="I1,I2 (kg·m²)"
            ),
        )
    )
