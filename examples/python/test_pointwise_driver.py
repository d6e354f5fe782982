#!/usr/bin/env python3
"""Tests of the driver kit that need neither iceoryx2 nor MuJoCo: the
watchdog, the bound, the resolved scenario from a real `pointwise` binary
(from $POINTWISE_BIN, the PATH or this checkout's build), and the runner's
lockstep loop against in-memory ports.

    POINTWISE_BIN=target/release/pointwise python3 examples/python/test_pointwise_driver.py

tests/python_kit.rs runs this file.
"""

from __future__ import annotations

import copy
import math
import sys
import tempfile
import unittest
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pointwise_driver import (  # noqa: E402
    Arm,
    ArmState,
    DriverError,
    Report,
    Runner,
    Scenario,
    TorqueCommand,
    Watchdog,
    bound,
    load_scenario,
)
from pointwise_driver import messages  # noqa: E402
from pointwise_driver.runner import StopFlag  # noqa: E402


def scenario_from(toml: str, **overrides) -> Scenario:
    with tempfile.NamedTemporaryFile("w", suffix=".toml") as f:
        f.write(toml)
        f.flush()
        return load_scenario(None, f.name, **overrides)


class WatchdogTest(unittest.TestCase):
    def test_a_command_is_fresh_for_timeout_periods(self):
        w = Watchdog(3, "on-fresh-input")
        self.assertTrue(w.fresh(5, 5))
        self.assertTrue(w.fresh(5, 3))
        self.assertFalse(w.fresh(5, 2))
        self.assertFalse(w.fresh(5, 6), "an answer to a state never published")

    def test_it_trips_stays_tripped_and_recovers_on_fresh_input(self):
        w = Watchdog(3, "on-fresh-input")
        self.assertEqual(w.check(0, None), Watchdog.TRIPPED, "no command yet")
        self.assertEqual(w.check(0, None), Watchdog.SAFE)
        self.assertEqual(w.check(4, 4), Watchdog.RECOVERED)
        self.assertFalse(w.tripped)
        self.assertEqual(w.check(6, 4), Watchdog.COMMAND)
        self.assertEqual(w.check(7, 4), Watchdog.TRIPPED)
        self.assertTrue(w.tripped)

    def test_explicit_reset_latches(self):
        w = Watchdog(3, "explicit-reset")
        self.assertEqual(w.check(9, 1), Watchdog.TRIPPED)
        self.assertEqual(w.check(10, 10), Watchdog.SAFE)
        self.assertTrue(w.tripped)


class BoundTest(unittest.TestCase):
    def test_clips_each_component(self):
        self.assertEqual(bound([5.0, -3.0], (4.0, 2.0)), (4.0, -2.0))
        self.assertEqual(bound([1.5, -0.5], (4.0, 2.0)), (1.5, -0.5))

    def test_a_non_finite_component_gives_zero_torque(self):
        self.assertEqual(bound([math.nan, 1.0], (4.0, 2.0)), (0.0, 0.0))
        self.assertEqual(bound([1.0, -math.inf], (4.0, 2.0)), (0.0, 0.0))


class ScenarioTest(unittest.TestCase):
    def test_the_paper_scenario(self):
        s = load_scenario(None, None)
        self.assertEqual((s.robot, s.clock, s.steps, s.substeps), ("scara", "realtime", 1982, 10))
        self.assertEqual(s.torque_max_nm, (4.0, 2.0))
        self.assertEqual(s.services["torque_cmd_event"], "pointwise/scara/torque_cmd/event")
        self.assertEqual(s.services["control"], "pointwise/scara/control")
        self.assertEqual(s.services["plant_control"], "pointwise/scara/plant_control")
        l1, l2 = s.arm["l1_m"], s.arm["l2_m"]
        q1, q2 = s.q0_rad
        tip = (l1 * math.cos(q1) + l2 * math.cos(q1 + q2), l1 * math.sin(q1) + l2 * math.sin(q1 + q2))
        self.assertAlmostEqual(tip[0], 0.48, places=12)
        self.assertAlmostEqual(tip[1], 0.13, places=12)
        self.assertEqual(s.qd0_rad_s, (0.0, 0.0))

    def test_overrides_reach_the_service_names(self):
        s = scenario_from('[robot]\nname = "arm2"\n', prefix="t-1/", clock="lockstep")
        self.assertEqual(s.clock, "lockstep")
        self.assertEqual(s.services["joint_state"], "t-1/pointwise/arm2/joint_state")

    def test_a_bad_config_is_pointwise_s_own_one_line_error(self):
        for text, needle in (
            ('[safety]\nsafe_action = "brake"\n', 'line 2 (safe_action = "brake"): unknown variant `brake`'),
            ("[safety]\ndamping_nm_s_rad = [0.5, -1.0]\n", "safety.damping_nm_s_rad[1]"),
        ):
            with self.assertRaises(DriverError) as e:
                scenario_from(text)
            self.assertIn(needle, str(e.exception))
            self.assertNotIn("\n", str(e.exception))

    def test_an_arm_scenario_has_its_urdf_and_one_value_per_joint(self):
        panda = Path(__file__).resolve().parents[2] / "config" / "panda.toml"
        s = load_scenario(None, panda, prefix="t-arm/", clock="lockstep")
        self.assertEqual((s.robot, s.joints, s.steps, s.clock), ("panda", 7, 2513, "lockstep"))
        self.assertEqual(s.torque_max_nm, (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0))
        self.assertEqual(len(s.q0_rad), 7)
        self.assertEqual(len(s.damping_nm_s_rad), 7)
        self.assertEqual(s.arm, {})
        self.assertTrue(Path(s.urdf["path"]).is_absolute() and Path(s.urdf["path"]).is_file())
        self.assertEqual(s.urdf["tip_link"], "panda_hand_tcp")
        self.assertEqual(s.urdf["joint_names"][6], "panda_joint7")
        self.assertEqual(s.services["torque_cmd"], "t-arm/pointwise/panda/torque_cmd")
        other = copy.deepcopy(s.raw)
        del other["urdf"]
        with self.assertRaisesRegex(DriverError, "urdf"):
            Scenario.from_json(other)

    def test_another_wire_or_schema_is_refused(self):
        doc = load_scenario(None, None).raw
        other = copy.deepcopy(doc)
        other["wire"]["messages"]["torque_cmd"]["type_name"] = "pointwise_TorqueCommand_v3"
        with self.assertRaisesRegex(DriverError, "torque_cmd"):
            Scenario.from_json(other)
        other = copy.deepcopy(doc)
        other["wire"]["messages"]["control_response"]["size_bytes"] = 4248
        with self.assertRaisesRegex(DriverError, "control_response"):
            Scenario.from_json(other)
        other = copy.deepcopy(doc)
        other["schema"] = "pointwise_scenario_v2"
        with self.assertRaisesRegex(DriverError, "schema"):
            Scenario.from_json(other)
        other = copy.deepcopy(doc)
        del other["safety"]["recovery"]
        with self.assertRaisesRegex(DriverError, "recovery"):
            Scenario.from_json(other)


class RecordingArm(Arm):
    """Holds still and records every torque written."""

    simulated = True

    def __init__(self, s: Scenario):
        self.q0 = s.q0_rad
        self.written = []
        self.advanced = 0

    def read_state(self) -> ArmState:
        return ArmState(self.q0, (0.0, 0.0), self.advanced)

    def write_torque(self, tau_nm) -> None:
        self.written.append(tuple(tau_nm))

    def advance(self, period_s: float) -> None:
        self.advanced += 1


class AnsweringPorts:
    """In-memory ports: every published state is answered at once with `tau(k)`."""

    def __init__(self, tau, joint_count=lambda k: 2):
        self.tau = tau
        self.joint_count = joint_count
        self.published = []
        self.queue = []

    def publish_state(self, msg) -> None:
        self.published.append((msg.sequence, msg.status_flags))
        cmd = TorqueCommand()
        cmd.layout_version = messages.LAYOUT_VERSION
        cmd.state_sequence = msg.sequence
        cmd.state_publish_time_ns = msg.publish_time_ns
        cmd.joint_count = self.joint_count(msg.sequence)
        cmd.tau_nm[0], cmd.tau_nm[1] = self.tau(msg.sequence)
        self.queue.append(cmd)

    def drain_torque(self):
        out, self.queue = self.queue, []
        return out

    def wait_torque(self, _timeout_s):
        return self.drain_torque()


class RunnerTest(unittest.TestCase):
    def test_lockstep_answers_every_state_and_clips_what_is_out_of_bounds(self):
        s = scenario_from("[timing]\nduration_s = 0.01\n", clock="lockstep")
        self.assertEqual(s.steps, 10)
        arm = RecordingArm(s)
        ports = AnsweringPorts(lambda k: (9.0, -1.0) if k == 4 else (0.1 * k, math.nan if k == 7 else -0.1))
        report = Report(clock=s.clock)
        self.assertEqual(Runner(arm, ports, s, report, StopFlag()).run(), "end-of-path")
        self.assertEqual([k for k, _ in ports.published], list(range(11)))
        self.assertEqual(arm.advanced, 10)
        self.assertEqual((report.periods, report.states_published, report.late_commands), (10, 11, 0))
        self.assertEqual(report.out_of_bounds_commands, 2, "k = 4 too large, k = 7 not finite")
        self.assertEqual(report.watchdog_trips, 0)
        self.assertTrue(all(flags & messages.LOCKSTEP for _, flags in ports.published))
        saturated = [bool(flags & messages.SATURATED_COMMAND) for _, flags in ports.published]
        self.assertEqual(saturated, [False] * 5 + [True] * 6, "sticky from the state after the clip")
        # Each answer is written when it arrives and again at the period boundary.
        self.assertIn((4.0, -1.0), arm.written)
        self.assertIn((0.0, 0.0), arm.written)
        self.assertTrue(all(abs(a) <= 4.0 and abs(b) <= 2.0 for a, b in arm.written))

    def test_a_command_for_another_joint_count_or_with_stray_entries_is_refused(self):
        s = scenario_from("", clock="lockstep")
        self.assertEqual(s.joints, 2)
        arm = RecordingArm(s)
        ports = AnsweringPorts(lambda k: (0.0, 0.0))
        report = Report(clock=s.clock)
        runner = Runner(arm, ports, s, report, StopFlag())
        runner.publish(0)
        self.assertEqual((runner.last.joint_count, runner.last.q_rad[2]), (2, 0.0))
        ports.drain_torque()
        for count, stray in ((7, 0.0), (0, 0.0), (2, math.nan), (2, 1.0)):
            cmd = TorqueCommand()
            cmd.layout_version = messages.LAYOUT_VERSION
            cmd.joint_count = count
            cmd.tau_nm[0], cmd.tau_nm[1], cmd.tau_nm[5] = 1.0, 1.0, stray
            self.assertIsNotNone(messages.command_refusal(cmd, 2))
            runner.accept(cmd, 0)
        self.assertEqual(report.refused_messages, 4)
        self.assertEqual(arm.written, [], "a refused command is never applied")
        self.assertIsNone(runner.held)
        self.assertEqual(
            messages.command_refusal(cmd, 2), "unused entry tau_nm[5] is not 0.0"
        )
        cmd.tau_nm[5] = 0.0
        self.assertIsNone(messages.command_refusal(cmd, 2))
        cmd.joint_count = 7
        self.assertEqual(messages.command_refusal(cmd, 2), "message for 7 joints, this arm has 2")

    def test_lockstep_refuses_an_arm_that_is_not_simulated(self):
        s = scenario_from("", clock="lockstep")
        arm = RecordingArm(s)
        arm.simulated = False
        with self.assertRaisesRegex(DriverError, "lockstep"):
            Runner(arm, AnsweringPorts(lambda k: (0.0, 0.0)), s, Report(clock=s.clock), StopFlag())


if __name__ == "__main__":
    unittest.main(verbosity=2)
