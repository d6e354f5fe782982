#!/usr/bin/env python3
"""pointwise's rigid-body algorithms against two independent engines.

Runs `pointwise dynamics` on a URDF arm at random states (positions within
the joint limits) and evaluates the same states with Pinocchio (PyPI `pin`)
and MuJoCo (PyPI `mujoco`):

* Pinocchio: mass matrix (CRBA), bias torque with gravity (RNEA), gravity
  torque, tip position and orientation, the tip's Jacobian and J-dot q-dot
  (classical acceleration at zero joint acceleration), all in the base frame;
  forward dynamics under a random torque within the effort limits (ABA) and
  its derivatives by q, q-dot and the torque (`computeABADerivatives`:
  ddq_dq, ddq_dv, Minv);
* MuJoCo: mass matrix (`mj_fullM`), bias torque with gravity (`qfrc_bias`),
  tip position and orientation (`xpos`, `xmat` of the tip body), linear and
  angular tip Jacobian (`mj_jacBody`).

Joints off the chain to the tip (a gripper's fingers) are held at zero in
both engines, as pointwise folds them in: Pinocchio's reduced model, and in
MuJoCo the arm's block of the full model with the fingers at rest.

Prints, per engine and quantity, the largest relative difference
max|a - b| / max|b| over the states, and exits 1 if one exceeds --tolerance
(--derivative-tolerance for the three derivatives).
"""

import argparse
import json
import re
import subprocess
import sys

import numpy as np


def pointwise_states(binary, urdf, tip, count, seed):
    out = subprocess.run(
        [binary, "dynamics", "--urdf", urdf, "--tip", tip,
         "--random", str(count), "--seed", str(seed), "--derivatives"],
        check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out)


# The quantities held to --derivative-tolerance instead of --tolerance.
DERIVATIVES = ("ddq/dq", "ddq/dv", "ddq/dtau (Minv)")


def relative(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.abs(b).max(), 1e-300)
    return float(np.abs(a - b).max() / scale)


class Worst:
    """The largest relative difference per quantity."""

    def __init__(self):
        self.by_quantity = {}

    def add(self, name, ours, theirs):
        d = relative(ours, theirs)
        self.by_quantity[name] = max(self.by_quantity.get(name, 0.0), d)


def check_pinocchio(urdf, result):
    import pinocchio as pin

    full = pin.buildModelFromUrdf(urdf)
    locked = [full.getJointId(n) for n in list(full.names)[1:] if n not in result["joints"]]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    names = list(model.names)[1:]
    assert names == result["joints"], f"joint order {names} != {result['joints']}"
    model.gravity.linear = np.array(result["gravity_m_s2"])
    data = model.createData()
    frame = model.getFrameId(result["tip_link"])
    worst = Worst()
    zero = np.zeros(model.nv)
    for s in result["states"]:
        q, v = np.array(s["q"]), np.array(s["qd"])
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        worst.add("mass matrix", s["mass_matrix"], m)
        worst.add("bias with gravity", s["bias"], pin.rnea(model, data, q, v, zero))
        worst.add("gravity torque", s["gravity_torque"], pin.computeGeneralizedGravity(model, data, q))
        pin.forwardKinematics(model, data, q, v, zero)
        pin.updateFramePlacements(model, data)
        pose = data.oMf[frame]
        worst.add("tip position", s["tip_position_m"], pose.translation)
        worst.add("tip orientation", s["tip_rotation"], pose.rotation)
        jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        worst.add("jacobian, linear", s["jacobian_linear"], jac[:3])
        worst.add("jacobian, angular", s["jacobian_angular"], jac[3:])
        acc = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        worst.add("jdot qdot, linear", s["jdot_qdot_linear"], acc.linear)
        worst.add("jdot qdot, angular", s["jdot_qdot_angular"], acc.angular)
        fd = s["forward_dynamics"]
        tau = np.array(fd["tau"])
        worst.add("forward dynamics", fd["qdd"], pin.aba(model, data, q, v, tau))
        ddq_dq, ddq_dv, minv = pin.computeABADerivatives(model, data, q, v, tau)
        worst.add("ddq/dq", fd["d_qdd_d_q"], ddq_dq)
        worst.add("ddq/dv", fd["d_qdd_d_qd"], ddq_dv)
        worst.add("ddq/dtau (Minv)", fd["d_qdd_d_tau"], minv)
    return worst


def check_mujoco(urdf, result):
    import mujoco

    text = open(urdf).read()
    # Keep every link a body (the tip link is one), drop meshes, and take
    # the inertias exactly as written.
    text = re.sub(
        r"(<robot[^>]*>)",
        r'\1<mujoco><compiler fusestatic="false" discardvisual="true" '
        r'balanceinertia="false"/></mujoco>',
        text, count=1,
    )
    model = mujoco.MjModel.from_xml_string(text)
    model.opt.gravity[:] = result["gravity_m_s2"]
    data = mujoco.MjData(model)
    dofs = [model.jnt_dofadr[model.joint(n).id] for n in result["joints"]]
    qpos = [model.jnt_qposadr[model.joint(n).id] for n in result["joints"]]
    tip = model.body(result["tip_link"]).id
    worst = Worst()
    full = np.zeros((model.nv, model.nv))
    jac_linear = np.zeros((3, model.nv))
    jac_angular = np.zeros((3, model.nv))
    for s in result["states"]:
        data.qpos[:] = 0.0
        data.qvel[:] = 0.0
        data.qpos[qpos] = s["q"]
        data.qvel[dofs] = s["qd"]
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        worst.add("mass matrix", s["mass_matrix"], full[np.ix_(dofs, dofs)])
        worst.add("bias with gravity", s["bias"], data.qfrc_bias[dofs])
        worst.add("tip position", s["tip_position_m"], data.xpos[tip])
        worst.add("tip orientation", s["tip_rotation"], data.xmat[tip].reshape(3, 3))
        mujoco.mj_jacBody(model, data, jac_linear, jac_angular, tip)
        worst.add("jacobian, linear", s["jacobian_linear"], jac_linear[:, dofs])
        worst.add("jacobian, angular", s["jacobian_angular"], jac_angular[:, dofs])
    return worst


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pointwise", default="target/release/pointwise")
    p.add_argument("--urdf", required=True)
    p.add_argument("--tip", required=True)
    p.add_argument("--states", type=int, default=1000)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--tolerance", type=float, default=1e-9)
    p.add_argument("--derivative-tolerance", type=float, default=1e-8)
    p.add_argument("--engines", default="pinocchio,mujoco")
    args = p.parse_args()

    result = pointwise_states(args.pointwise, args.urdf, args.tip, args.states, args.seed)
    checks = {"pinocchio": check_pinocchio, "mujoco": check_mujoco}
    failed = False
    print(f"{result['robot']}: {len(result['joints'])} joints to {result['tip_link']}, "
          f"{len(result['states'])} random states")
    for engine in args.engines.split(","):
        worst = checks[engine](args.urdf, result)
        for name, d in worst.by_quantity.items():
            tolerance = args.derivative_tolerance if name in DERIVATIVES else args.tolerance
            ok = d <= tolerance
            failed |= not ok
            print(f"  {engine:<9} {name:<20} max relative difference {d:.2e}"
                  f"{'' if ok else '  > ' + format(tolerance, '.0e')}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
