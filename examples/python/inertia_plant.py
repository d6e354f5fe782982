#!/usr/bin/env python3
"""The smallest driver on the kit: one independent inertia per joint, no
MuJoCo, no numpy — a template for a new arm and the kit's own test plant.

    python3 examples/python/inertia_plant.py --config FILE [--pointwise BIN] \\
        [--inertia-kg-m2 I1,...,IN]

Each joint is a rigid rotor, I_i q̈_i = τ_i, integrated with semi-implicit
Euler at the scenario's plant step (q̇ first, then q with the new q̇),
`timing.substeps` steps per control period, from the scenario's initial state.
It runs any joint count the scenario has (the SCARA's 2, the Panda's 7, ...);
the inertias default per joint count (below) or come from --inertia-kg-m2.
It is not the arm (no coupling, no Coriolis terms, no gravity), so the
controller's model is wrong for it; what it shows is the contract, not
tracking.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pointwise_driver import Arm, ArmState, DriverError, Scenario, run_driver  # noqa: E402

#: Default inertias (kg·m²) per joint count: about the diagonal of the arm's
#: M(q) at its start (the paper's SCARA; the UR5 at home and the Panda at its
#: ready posture of config/ur5.toml and config/panda.toml, by Pinocchio's CRBA).
DEFAULT_INERTIA_KG_M2 = {
    2: (0.6, 0.1),
    6: (1.045, 2.621, 0.851, 0.241, 0.253, 0.017),
    7: (0.53, 1.554, 0.985, 0.956, 0.043, 0.054, 0.007),
}


class InertiaArm(Arm):
    """Decoupled rotors, I q̈ = τ, semi-implicit Euler."""

    simulated = True

    def __init__(self, s: Scenario, inertia_kg_m2: tuple | None):
        if inertia_kg_m2 is None:
            inertia_kg_m2 = DEFAULT_INERTIA_KG_M2.get(s.joints)
            if inertia_kg_m2 is None:
                raise DriverError(f"no default inertias for {s.joints} joints: give --inertia-kg-m2")
        if len(inertia_kg_m2) != s.joints:
            raise DriverError(f"--inertia-kg-m2: {len(inertia_kg_m2)} values for {s.joints} joints")
        if not all(i > 0 for i in inertia_kg_m2):
            raise DriverError(f"--inertia-kg-m2: {inertia_kg_m2} must be positive")
        self.inertia = inertia_kg_m2
        self.n = s.joints
        self.q = list(s.q0_rad)
        self.qd = list(s.qd0_rad_s)
        self.tau = [0.0] * self.n
        self.step_s = s.plant_step_s
        self.substeps = s.substeps
        self.period_ns = s.control_period_s * 1e9
        self.periods = 0

    def read_state(self) -> ArmState:
        return ArmState(tuple(self.q), tuple(self.qd), round(self.periods * self.period_ns))

    def write_torque(self, tau_nm) -> None:
        self.tau = list(tau_nm[: self.n])

    def advance(self, period_s: float) -> None:
        h = self.step_s
        for _ in range(self.substeps):
            for i in range(self.n):
                self.qd[i] += self.tau[i] / self.inertia[i] * h
                self.q[i] += self.qd[i] * h
        self.periods += 1

    def inverse_dynamics(self, q_rad, qd_rad_s, qdd_rad_s2) -> tuple:
        # The `hold` safe action's torque: no gravity, no coupling, τ = I q̈.
        return tuple(self.inertia[i] * qdd_rad_s2[i] for i in range(self.n))


def _values(text: str) -> tuple:
    return tuple(float(v) for v in text.split(","))


if __name__ == "__main__":
    sys.exit(
        run_driver(
            lambda s, args: InertiaArm(s, args.inertia_kg_m2),
            program="inertia-plant",
            description="One inertia per joint as a pointwise plant, on the Python driver kit.",
            extra_arguments=lambda ap: ap.add_argument(
                "--inertia-kg-m2",
                type=_values,
                default=None,
                help="I1,...,IN (kg·m²; default: by the scenario's joint count, "
                + ", ".join(f"{n}: {','.join(map(str, v))}" for n, v in DEFAULT_INERTIA_KG_M2.items())
                + ")",
            ),
        )
    )
