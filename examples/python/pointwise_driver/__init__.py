"""pointwise_driver: the driver contract of pointwise (docs/driver.md) in Python.

A driver for a new arm supplies only the arm::

    import sys
    from pointwise_driver import Arm, ArmState, run_driver

    class MyArm(Arm):
        def __init__(self, scenario):          # the resolved scenario
            ...
        def read_state(self) -> ArmState:      # q (rad), qd (rad/s), time (ns)
            ...
        def write_torque(self, tau_nm):        # finite, inside the bound
            ...

    sys.exit(run_driver(lambda s, args: MyArm(s), program="my-arm", description="..."))

A simulator also sets `simulated = True` and integrates one control period in
`advance(period_s)`, which allows lockstep. The kit does the rest: it reads the
scenario from `pointwise scenario --resolved --json` (the binary from
`--pointwise`, `$POINTWISE_BIN`, the PATH or this checkout), opens the four
services with the contract's settings, runs the loop in either clock with the
command watchdog, its safe action and the torque bound, and writes the report.

Requires: pip install iceoryx2==0.10.0 (only `ports`, `cli` and `run_driver`
import it; `scenario`, `messages` and `runner` do not).
"""

from .errors import DriverError
from .messages import LAYOUT_VERSION, JointState, TorqueCommand
from .runner import Arm, ArmState, Report, Runner, Watchdog, bound
from .scenario import Scenario, find_pointwise, load_scenario


def run_driver(*args, **kwargs) -> int:
    """See `pointwise_driver.cli.run_driver` (imported on first use: it needs iceoryx2)."""
    from .cli import run_driver as run

    return run(*args, **kwargs)


__all__ = [
    "Arm",
    "ArmState",
    "DriverError",
    "JointState",
    "LAYOUT_VERSION",
    "Report",
    "Runner",
    "Scenario",
    "TorqueCommand",
    "Watchdog",
    "bound",
    "find_pointwise",
    "load_scenario",
    "run_driver",
]
