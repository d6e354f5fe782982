#!/usr/bin/env python3
"""A foreign plant for pointwise: a serial arm simulated by MuJoCo, speaking
the driver contract (docs/driver.md) through the kit in examples/python/
(pointwise_driver) over the iceoryx2 Python bindings.

    python3 examples/mujoco-plant/plant.py --config config/paper.toml \\
        [--pointwise target/release/pointwise] [--prefix P] [--clock lockstep] \\
        [--model config/scara.xml | --model ARM.urdf --tip TIP_LINK]

It builds the arm from a model file ([`load_arm_model`]): by default the
scenario's own arm, that is the URDF and tip link of an arm scenario
(`[robot] urdf = ...`, e.g. config/panda.toml) with its gravity, or the MJCF
model config/scara.xml for the SCARA format (checked against the scenario's
true SCARA arm). `--model` names another: an MJCF file, or any serial arm's
URDF (for example config/robots/panda/panda.urdf) with `--tip`. A URDF goes
through MuJoCo's URDF import, with the URDF's inertials as written, the
joints on the chain from the base to the tip (the others, a gripper's
fingers, held fixed), joint damping and friction off, one torque actuator
per joint limited to the URDF's effort, gravity on and contacts off. The
joint count comes from the model, and must be the scenario's. It starts the arm at the scenario's
initial state and steps MuJoCo's RK4 `timing.substeps` times per control
period. The scenario comes resolved from the `pointwise` binary; the kit
runs the loop.

Requires: pip install iceoryx2==0.10.0 mujoco
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "python"))

import xml.etree.ElementTree as ET  # noqa: E402

import mujoco  # noqa: E402

from pointwise_driver import Arm, ArmState, DriverError, Scenario, run_driver  # noqa: E402
from pointwise_driver.messages import JOINT_LIMIT  # noqa: E402

DEFAULT_MODEL = HERE.parent.parent / "config" / "scara.xml"


#: Gravity of a URDF arm unless the scenario gives its own (m/s², base frame).
STANDARD_GRAVITY_M_S2 = (0.0, 0.0, -9.81)

#: URDF joint types MuJoCo turns into a degree of freedom of the chain.
MOVABLE = ("revolute", "continuous", "prismatic")


def chain_joints(robot: ET.Element, tip: str) -> list:
    """The movable joints from the base to link `tip`, base first."""
    by_child = {j.find("child").get("link"): j for j in robot.iter("joint")}
    if tip not in {link.get("name") for link in robot.iter("link")}:
        raise DriverError(f"the URDF has no link {tip!r}")
    names, link = [], tip
    while link in by_child:
        joint = by_child[link]
        if joint.get("type") in MOVABLE:
            names.append(joint.get("name"))
        link = joint.find("parent").get("link")
    return names[::-1]


def load_urdf_arm(path: Path, tip: str, gravity_m_s2=STANDARD_GRAVITY_M_S2) -> mujoco.MjModel:
    """The serial arm of a URDF as a MuJoCo plant.

    The inertials exactly as written (no static fusing, no inertia
    balancing), visuals dropped; movable joints off the chain to `tip` made
    fixed; joint damping, friction and armature zero; a motor per chain
    joint (gear 1, so the control is the joint torque in N·m or force in
    N) whose control is limited to the URDF's `effort`; gravity
    `gravity_m_s2` in the base frame (default (0, 0, −9.81) m/s²); contacts
    off (the arm alone, no collisions); the URDF's joint ranges kept as
    MuJoCo's limit constraints (its end stops: soft, stiff and damped).
    """
    try:
        robot = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise DriverError(f"{path}: {e}") from e
    try:
        chain = chain_joints(robot, tip)
    except DriverError as e:
        raise DriverError(f"{path}: {e}") from e
    if not chain:
        raise DriverError(f"{path}: no movable joint between the base and {tip!r}")
    effort = {}
    limited = set()
    for joint in robot.iter("joint"):
        name = joint.get("name")
        if joint.get("type") in MOVABLE and name not in chain:
            joint.set("type", "fixed")
        for dynamics in joint.findall("dynamics"):
            joint.remove(dynamics)
        limit = joint.find("limit")
        if name in chain and joint.get("type") != "continuous" and limit is not None and "lower" in limit.attrib:
            limited.add(name)
        if name in chain:
            value = float(limit.get("effort", "nan")) if limit is not None else float("nan")
            if not value > 0:
                raise DriverError(f"{path}: joint {name} needs a positive <limit effort>")
            effort[name] = value
    compiler = ET.Element("mujoco")
    ET.SubElement(
        compiler,
        "compiler",
        {"fusestatic": "false", "discardvisual": "true", "balanceinertia": "false"},
    )
    robot.insert(0, compiler)
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(robot, encoding="unicode"))
    except ValueError as e:
        raise DriverError(f"{path}: {e}") from e
    for name in chain:
        motor = spec.add_actuator()
        motor.name = f"{name}_torque"
        motor.target = name
        motor.trntype = mujoco.mjtTrn.mjTRN_JOINT
        motor.set_to_motor()
        motor.gear[0] = 1.0
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.ctrlrange = [-effort[name], effort[name]]
    try:
        model = spec.compile()
    except ValueError as e:
        raise DriverError(f"{path}: {e}") from e
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = 0.0
    model.opt.gravity[:] = gravity_m_s2
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    # The end stops: MuJoCo's limit constraints on the URDF's joint ranges
    # (contacts off, limits on), so no fault spins a joint through them.
    for i in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i)
        if name in limited and not model.jnt_limited[i]:
            raise DriverError(f"{path}: MuJoCo did not limit joint {name} to its URDF range")
    return model


def load_arm_model(path: Path, tip: str | None = None, gravity_m_s2=STANDARD_GRAVITY_M_S2) -> mujoco.MjModel:
    """An MJCF model (`.xml`) as it is, or a URDF arm (`.urdf`, needs `tip`)
    through [`load_urdf_arm`]; either with one motor per degree of freedom."""
    if path.suffix.lower() == ".urdf":
        if not tip:
            raise DriverError(f"{path}: a URDF arm needs --tip LINK (the chain's last link)")
        model = load_urdf_arm(path, tip, gravity_m_s2)
    else:
        try:
            model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as e:
            raise DriverError(f"{path}: {e}") from e
    if model.nv == 0 or model.nu != model.nv or model.nq != model.nv:
        raise DriverError(
            f"{path}: expected one motor per joint of a serial arm, "
            f"got {model.nv} joints and {model.nu} motors"
        )
    return model


def is_scara_mjcf(model: mujoco.MjModel) -> bool:
    """True for the paper's SCARA MJCF (config/scara.xml: bodies link1, link2, tip)."""
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(model.nbody)}
    return model.nv == 2 and {"link1", "link2", "tip"} <= names


def scenario_model(s: Scenario, model_path: Path | None, tip: str | None) -> mujoco.MjModel:
    """The model to simulate: `model_path` (with `tip` for a URDF) when
    given, else the scenario's own arm (its URDF, tip link and gravity; the
    SCARA's MJCF for the SCARA format). A URDF model of an arm scenario must
    move the scenario's joints, by name and in order."""
    gravity = tuple(s.urdf["gravity_m_s2"]) if s.urdf else STANDARD_GRAVITY_M_S2
    if model_path is None:
        if s.urdf is None:
            return load_arm_model(DEFAULT_MODEL)
        model_path, tip = Path(s.urdf["path"]), tip or s.urdf["tip_link"]
    model = load_arm_model(model_path, tip, gravity)
    if s.urdf is not None and model_path.suffix.lower() == ".urdf":
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
        if names != list(s.urdf["joint_names"]):
            raise DriverError(
                f"{model_path}: MuJoCo moves the joints {names}, the scenario's arm {s.urdf['joint_names']}"
            )
    return model


class MujocoArm(Arm):
    """The arm: a model from [`scenario_model`], RK4 at the plant step."""

    simulated = True

    def __init__(self, model_path: Path | None, s: Scenario, tip: str | None = None):
        payload = s.plant.get("payload", {})
        if payload.get("mass_kg", 0.0) != 0.0:
            raise DriverError("plant.payload: the MuJoCo plant carries no payload (add it to the model)")
        effects = {k: v for k, v in s.plant.items() if k not in ("noise_seed", "payload")}
        for key, value in effects.items():
            if any(v != 0 for v in (value if isinstance(value, list) else [value])):
                raise DriverError(f"plant.{key}: the MuJoCo plant models no friction or sensor effects")
        self.model = scenario_model(s, model_path, tip)
        m = self.model
        #: Joints of the arm (the message structs' joint count).
        self.joint_count = m.nv
        m.opt.timestep = s.plant_step_s
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        if is_scara_mjcf(m) and {"l1_m", "l2_m"} <= set(s.arm):
            self._check_against(s.arm, model_path or DEFAULT_MODEL)
        if len(s.q0_rad) != m.nv or len(s.qd0_rad_s) != m.nv:
            raise DriverError(
                f"{model_path or 'the model'}: the model has {m.nv} joints, the scenario starts {len(s.q0_rad)}"
            )
        self.data = mujoco.MjData(m)
        #: Workspace of `inverse_dynamics`, apart from the simulated state.
        self.scratch = mujoco.MjData(m)
        self.data.qpos[:] = s.q0_rad
        self.data.qvel[:] = s.qd0_rad_s
        mujoco.mj_forward(m, self.data)
        self.substeps = s.substeps
        self.period_s = s.control_period_s
        self.periods = 0

    def _check_against(self, arm: dict, model_path: Path) -> None:
        m = self.model
        body = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i): i for i in range(m.nbody)}
        b1, b2, bt = body["link1"], body["link2"], body["tip"]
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

    def status_flags(self) -> int:
        """JOINT_LIMIT while MuJoCo's own joint range (the URDF's limits,
        enforced by its limit constraints) holds a joint."""
        d = self.data
        at_limit = any(d.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT for i in range(d.nefc))
        return JOINT_LIMIT if at_limit else 0

    def read_state(self) -> ArmState:
        d = self.data
        t_ns = round(self.periods * self.period_s * 1e9)
        return ArmState(tuple(float(v) for v in d.qpos), tuple(float(v) for v in d.qvel), t_ns)

    def write_torque(self, tau_nm) -> None:
        self.data.ctrl[:] = tau_nm[: self.joint_count]

    def advance(self, period_s: float) -> None:
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        self.periods += 1

    def inverse_dynamics(self, q_rad, qd_rad_s, qdd_rad_s2) -> tuple:
        """MuJoCo's own inverse dynamics (mj_inverse, gravity included) on a
        scratch copy of the data: the model the `hold` safe action uses."""
        d = self.scratch
        d.qpos[:] = q_rad
        d.qvel[:] = qd_rad_s
        d.qacc[:] = qdd_rad_s2
        mujoco.mj_inverse(self.model, d)
        return tuple(float(v) for v in d.qfrc_inverse)


def add_model_arguments(ap) -> None:
    """--model and --tip."""
    ap.add_argument(
        "--model",
        type=Path,
        default=None,
        help="MJCF model (.xml) or URDF arm (.urdf, with --tip); default: the scenario's arm "
        "(an arm scenario's URDF, else config/scara.xml)",
    )
    ap.add_argument("--tip", help="a URDF arm's last link (e.g. panda_hand_tcp); default: the scenario's")


def main(argv: list | None = None) -> int:
    return run_driver(
        lambda s, args: MujocoArm(args.model, s, args.tip),
        program="mujoco-plant",
        description="A serial arm in MuJoCo as a pointwise plant (docs/driver.md).",
        extra_arguments=add_model_arguments,
        argv=argv,
    )


if __name__ == "__main__":
    sys.exit(main())
