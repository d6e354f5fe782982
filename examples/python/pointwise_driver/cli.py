"""The command line every kit driver shares, so `pointwise launch --plant
"python3 my_driver.py ..."` can run it (it appends `--config FILE --report FILE`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Callable

from .errors import DriverError
from .ports import DriverPorts, check_settings
from .runner import Arm, Report, Runner, StopFlag, apply_realtime
from .scenario import BINARY_ENV, Scenario, load_scenario


def add_driver_arguments(ap: argparse.ArgumentParser, program: str) -> None:
    """The options of every kit driver."""
    ap.add_argument("--config", type=Path, help="pointwise scenario TOML (default: the built-in paper scenario)")
    ap.add_argument("--report", type=Path, help="write the plant report (JSON) here when stopping")
    ap.add_argument(
        "--pointwise",
        help=f"the pointwise binary that resolves the scenario (default: ${BINARY_ENV}, "
        "then pointwise on the PATH, then this checkout's target/release/pointwise)",
    )
    ap.add_argument("--prefix", help="service-name prefix (overrides ipc.prefix)")
    ap.add_argument("--clock", choices=["realtime", "lockstep"], help="overrides ipc.clock")
    ap.add_argument("--node-name", default=f"pointwise-{program}", help="iceoryx2 node name")


def run_driver(
    make_arm: Callable[[Scenario, argparse.Namespace], Arm],
    *,
    program: str,
    description: str,
    extra_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
    argv: list | None = None,
) -> int:
    """Parses the command line, resolves the scenario, builds the arm with
    `make_arm(scenario, args)`, runs it and writes the report; returns the
    exit status (0, or 1 after one `program: error: ...` line)."""
    import iceoryx2 as iox2  # not needed to read a scenario: imported here

    ap = argparse.ArgumentParser(prog=program, description=description)
    add_driver_arguments(ap, program)
    if extra_arguments is not None:
        extra_arguments(ap)
    args = ap.parse_args(argv)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    stop = StopFlag()
    stop.install()
    try:
        s = load_scenario(args.pointwise, args.config, args.prefix, args.clock)
        check_settings(s.raw["wire"])
        arm = make_arm(s, args)
        ports = DriverPorts(s.services, args.node_name)
        report = Report(clock=s.clock)
        runner = Runner(arm, ports, s, report, stop)
    except DriverError as e:
        print(f"{program}: error: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # iceoryx2 errors are exceptions of their own types
        print(f"{program}: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    apply_realtime(s, report, program)
    print(
        f"{program}: {s.clock}, {s.steps} steps of {s.control_period_s} s, "
        f"{s.substeps} substeps each, on {s.services['joint_state']}",
        file=sys.stderr,
    )
    try:
        arm.enable()
        report.stop_reason = runner.run()
    except Exception as e:
        print(f"{program}: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    finally:
        try:
            arm.write_torque((0.0,) * s.joints)
            arm.disable()
        except Exception as e:
            print(f"{program}: error while stopping: {type(e).__name__}: {e}", file=sys.stderr)
    report.watchdog_tripped_at_end = runner.watchdog.tripped
    report.refused_messages += ports.refused
    if args.report is not None:
        args.report.write_text(json.dumps(report.to_json(), indent=2) + "\n")
    print(
        f"{program}: stopped ({report.stop_reason}) after {report.periods} periods, "
        f"{report.late_commands} late commands, {report.watchdog_trips} watchdog trips",
        file=sys.stderr,
    )
    return 0
