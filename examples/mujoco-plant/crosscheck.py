#!/usr/bin/env python3
"""Cross-check of the MJCF arm against pointwise's closed-form model.

    python3 examples/mujoco-plant/crosscheck.py --pointwise target/release/pointwise \\
        [--config config/paper.toml] [--states 500] [--seed 1] [--tolerance 1e-9]

Asks `pointwise model --random N` for the Rust model's mass matrix M(q) and
bias torque c(q, qd) at N random states, evaluates MuJoCo's dense mass matrix
(mj_fullM) and bias forces (qfrc_bias) at the same states, and prints the
largest absolute differences as one JSON line. Exit status 1 when either
exceeds the tolerance (N·m, kg·m²), 2 on a usage or setup error.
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


def main() -> int:
    ap = argparse.ArgumentParser(description="MuJoCo vs pointwise model cross-check")
    ap.add_argument("--pointwise", required=True, help="the pointwise binary")
    ap.add_argument("--config", help="scenario TOML whose [arm] to use (default: the paper's)")
    ap.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="MJCF model")
    ap.add_argument("--states", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tolerance", type=float, default=1e-9)
    args = ap.parse_args()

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
