#!/usr/bin/env python3
"""Cross-check of the MuJoCo plant's arm against pointwise's model.

    python3 examples/mujoco-plant/crosscheck.py --pointwise target/release/pointwise \\
        [--config config/paper.toml] [--states 500] [--seed 1] [--tolerance 1e-9]
    python3 examples/mujoco-plant/crosscheck.py --pointwise target/release/pointwise \\
        --model config/robots/panda/panda.urdf --tip panda_hand_tcp [--states 1000]

The SCARA MJCF (the default model): asks `pointwise model --random N` for
the closed-form model's mass matrix M(q) and bias torque c(q, qd) at N
random states, evaluates MuJoCo's dense mass matrix (mj_fullM) and bias
forces (qfrc_bias) at the same states, and prints the largest absolute
differences as one JSON line.

A URDF arm: loads it exactly as the plant does (plant.py's
`load_arm_model`: URDF import, joint damping off, motors limited to the
URDF effort, gravity on), asks `pointwise dynamics --urdf --tip --random N`
(examples/crosscheck/rigid_body.py's reader) for our chain's mass matrix
and bias with gravity, compares them with MuJoCo's, checks the plant's
joints are the chain's in order with one motor each (gear 1, control range
± the URDF effort), checks that our chain's gravity torque as the motors'
control holds the arm at rest (joint speeds at most 1e-6 rad/s after
0.1 s), and prints the largest relative differences max|a − b| / max|b|
over the states as one JSON line.

Exit status 1 when a difference exceeds the tolerance, 2 on a usage or
setup error.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_MODEL = HERE.parent.parent / "config" / "scara.xml"
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "crosscheck"))


def check_urdf_plant(args) -> int:
    """The plant's URDF arm against `pointwise dynamics` (see the module doc)."""
    import xml.etree.ElementTree as ET

    from plant import load_arm_model
    from pointwise_driver import DriverError
    from rigid_body import pointwise_states, relative

    try:
        model = load_arm_model(args.model, args.tip)
        ours = pointwise_states(args.pointwise, str(args.model), args.tip, args.states, args.seed)
    except (DriverError, subprocess.CalledProcessError) as e:
        print(f"crosscheck: error: {e}", file=sys.stderr)
        return 2
    joints = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    effort = {
        j.get("name"): float(j.find("limit").get("effort"))
        for j in ET.parse(args.model).getroot().iter("joint")
        if j.find("limit") is not None
    }
    motors_ok = joints == ours["joints"] and model.nu == model.nv == len(joints)
    for a in range(model.nu):
        joint = joints[model.actuator_trnid[a][0]] if motors_ok else None
        motors_ok &= (
            joint == joints[a]
            and model.actuator_gear[a][0] == 1.0
            and list(model.actuator_ctrlrange[a]) == [-effort[joint], effort[joint]]
            and model.dof_damping[a] == 0.0
        )
    data = mujoco.MjData(model)
    full = np.zeros((model.nv, model.nv))
    worst_m = worst_c = 0.0
    for st in ours["states"]:
        data.qpos[:] = st["q"]
        data.qvel[:] = st["qd"]
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        worst_m = max(worst_m, relative(st["mass_matrix"], full))
        worst_c = max(worst_c, relative(st["bias"], data.qfrc_bias))
    # The motors drive the joints as torques: our chain's gravity torque, as
    # the control, holds the arm at rest (0.1 s of RK4 at 0.1 ms), at the
    # first 20 states whose gravity torque fits inside the effort limits.
    model.opt.timestep = 1e-4
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    held = [
        st for st in ours["states"]
        if all(abs(g) < e for g, e in zip(st["gravity_torque"], model.actuator_ctrlrange[:, 1]))
    ][:20]
    worst_speed = 0.0
    for st in held:
        mujoco.mj_resetData(model, data)
        data.qpos[:] = st["q"]
        data.ctrl[:] = st["gravity_torque"]
        mujoco.mj_step(model, data, nstep=1000)
        worst_speed = max(worst_speed, float(np.max(np.abs(data.qvel))))
    result = {
        "states": len(ours["states"]),
        "robot": ours["robot"],
        "joints": len(joints),
        "gravity_m_s2": list(model.opt.gravity),
        "motors_match_urdf": bool(motors_ok),
        "max_rel_mass_matrix_diff": worst_m,
        "max_rel_bias_diff": worst_c,
        "held_states": len(held),
        "max_speed_held_by_gravity_torque_rad_s": worst_speed,
        "tolerance": args.tolerance,
    }
    print(json.dumps(result))
    ok = (
        motors_ok
        and worst_m <= args.tolerance
        and worst_c <= args.tolerance
        and len(held) > 0
        and worst_speed <= 1e-6
    )
    return 0 if ok else 1


def main() -> int:
    ap = argparse.ArgumentParser(description="MuJoCo vs pointwise model cross-check")
    ap.add_argument("--pointwise", required=True, help="the pointwise binary")
    ap.add_argument("--config", help="scenario TOML whose [arm] to use (default: the paper's)")
    ap.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="MJCF model or URDF arm")
    ap.add_argument("--tip", help="a URDF arm's last link")
    ap.add_argument("--states", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tolerance", type=float, default=1e-9)
    args = ap.parse_args()
    if args.model.suffix.lower() == ".urdf":
        return check_urdf_plant(args)

    cmd = [args.pointwise, "model", "--random", str(args.states), "--seed", str(args.seed)]
    if args.config:
        cmd += ["--config", args.config]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        print(f"crosscheck: error: {' '.join(cmd)} failed: {run.stderr.strip()}", file=sys.stderr)
        return 2
    rust = json.loads(run.stdout)

    model = mujoco.MjModel.from_xml_path(str(args.model))
    data = mujoco.MjData(model)
    full = np.zeros((model.nv, model.nv))
    max_m = max_c = 0.0
    worst = None
    for st in rust["states"]:
        data.qpos[:] = st["q_rad"]
        data.qvel[:] = st["qd_rad_s"]
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        dm = float(np.max(np.abs(full - np.array(st["mass_matrix"]))))
        dc = float(np.max(np.abs(data.qfrc_bias - np.array(st["bias_nm"]))))
        if dm > max_m or dc > max_c:
            worst = st
        max_m, max_c = max(max_m, dm), max(max_c, dc)
    result = {
        "states": len(rust["states"]),
        "arm": rust["arm"],
        "max_abs_mass_matrix_diff_kg_m2": max_m,
        "max_abs_bias_diff_nm": max_c,
        "tolerance": args.tolerance,
        "worst_state": {"q_rad": worst["q_rad"], "qd_rad_s": worst["qd_rad_s"]} if worst else None,
    }
    print(json.dumps(result))
    return 0 if max_m <= args.tolerance and max_c <= args.tolerance else 1


if __name__ == "__main__":
    sys.exit(main())
