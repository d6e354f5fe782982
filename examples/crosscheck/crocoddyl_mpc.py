#!/usr/bin/env python3
"""pointwise's arm MPC against crocoddyl's box-FDDP MPC, same Panda task.

Needs a Python with crocoddyl and pinocchio, in a virtual environment of
their own (crocoddyl's wheels bring their own `pin`):

    python3 -m venv /tmp/croc
    /tmp/croc/bin/pip install crocoddyl==3.2.1 pin==4.0.0 libpinocchio==4.0.0
    # (numpy and example-robot-data come along; the latter is not used)

pin 4.0.0, not the newest: with pin 4.1.0 (what pip picks for crocoddyl
3.2.1 by itself) crocoddyl 3.2.1 segfaults in the derivatives of every
frame residual (ResidualModelFrameTranslation.calcDiff, also on
example-robot-data's own Panda): its wheel was built against an earlier
pinocchio.

Run it with that Python, or with any `python3` and the environment variable
CROCODDYL_PYTHON naming that Python (the script then re-runs itself under
it):

    CROCODDYL_PYTHON=/tmp/croc/bin/python \\
        python3 examples/crosscheck/crocoddyl_mpc.py --pointwise target/release/pointwise \\
        --bench --torque-boxes-only

The task is `config/panda.toml`'s (read from the file): the Franka Panda of
the repository's URDF (`config/robots/panda/panda.urdf`, the fingers held
at zero as pointwise folds them in), tip frame `panda_hand_tcp`, gravity
(0, 0, -9.81) m/s^2, the torque bound [87, 87, 87, 87, 12, 12, 12] N*m, the
tip position tracking the tilted 10 cm circle at 0.5 m/s (the circle as
pointwise builds it: centre = tip of the start posture minus the radius
along the start direction projected into the circle's plane), two laps
(`--laps` for fewer), from the ready posture at rest. The run is the same
number of control steps as pointwise's (floor(duration / 1 ms + 1e-9)).

Both MPCs run in closed loop on the same plant: classical RK4 in steps of
0.1 ms, the torque held for each 1 ms period, here with pinocchio's forward
dynamics (ABA) on the same URDF. pointwise's figures come from running the
pointwise binary (`pointwise sim --config ... --law mpc`); the script checks
that its own circle equals the desired path in pointwise's trace and that
its own plant, fed pointwise's torques, reproduces pointwise's trajectory.

crocoddyl's MPC, mirroring crates/core/src/arm/mpc.rs with the weights
below, which this script writes into the scenario it gives pointwise
(pointwise's `[law.mpc]` defaults until 2026-12-25; since then pointwise
damps a redundant arm's joint rates about the task's least-norm joint rate
J+(q) xd_dot, a residual crocoddyl's standard models do not have, with a
smaller velocity weight and some null-space damping):

Mirrored exactly
  * the horizon: 19 nodes, 10 x 1 ms then 9 x 10 ms; the costs sit at the
    ends of the intervals (nodes 1..19), each weighted by its interval's
    length in control periods (1 or 10);
  * the node cost, in mm: |e|^2 + w_v^2 |e_dot|^2 with e the desired minus
    the actual tip position at that node's time (the circle sampled
    t + ahead ahead), e_dot the desired tip velocity minus J q_dot, the axis
    weights 1, w_v = 0.01 s; the null-space damping 0.1 |q_dot|^2 and the
    posture term 1e-3 |q - q_ready|^2 (the Panda is redundant for a 3-D
    task); the joint-rate penalty 1e5 (|q_dot_i| - 0.99 v_i)^2 beyond 99 %
    of each URDF velocity limit v_i (a quadratic-barrier activation on the
    state's velocity part); no node cost after the run's end (pointwise's
    planner counts none there either);
  * the torque-rate penalty 1e-4 s |dz|^2 / h per interval, z = tau / tau_max:
    on the first interval against the torque commanded last cycle (exact),
    on the others against the previous interval of the shifted previous
    plan, a control residual with a fixed reference per node (pointwise's
    own decoupling, so that the recursion needs no torque in the state;
    pointwise's forward pass counts it against the trial plan's previous
    interval instead);
  * the cold start (first step): RMAC's torque at the measured state
    (kv = 40 /s, kp = 400 /s^2, the damped right inverse of the tip's
    Jacobian), clipped, on every interval;
  * the box constraints on every torque (box-FDDP), one iteration per
    control step, warm-started from the previous plan shifted by one
    period exactly as pointwise shifts it (each interval takes the torque of
    the old interval that held one period later); the regularisation
    carried from step to step as pointwise carries its Levenberg-Marquardt
    factor (crocoddyl's solve() would start each call from its smallest:
    then its one iteration fails the line search on most of the first 50
    steps and the tip falls 8.4 mm behind);
  * the same overall scale: crocoddyl's costs are pointwise's times a
    constant (1e-3), so the two solve the same problem up to the points
    below.

Approximated
  * the prediction: crocoddyl's Euler integrator (semi-implicit:
    v' = v + h a, q' = q + h v') over each interval; pointwise holds the
    interval's start acceleration (q' = q + h v + h^2/2 a, v' = v + h a).
    On the 10 ms intervals this is what costs crocoddyl most: after the
    start-up it tracks within ~0.07 mm where pointwise tracks within
    ~0.015 mm (with 100 intervals of 1 ms, Euler reaches ~0.013 mm). So
    crocoddyl runs twice: with its own Euler step (its timing is
    crocoddyl's) and with pointwise's step as a crocoddyl action model
    written in Python (`TaylorStep`: the prediction mirrored exactly, but
    its time includes Python callbacks on every node and is not
    crocoddyl's speed); (crocoddyl's Runge-Kutta steps are no way out: they
    integrate the cost over the interval's stages, not at its end);
  * the Gauss-Newton model: crocoddyl's frame-velocity residual keeps the
    dependence of J q_dot on q, which pointwise drops;
  * the solver: crocoddyl's box-FDDP (its line search accepts a step whose
    cost drop is at least a tenth of the predicted one, its regularisation
    is absolute and moves by 10x) against pointwise's box-DDP (a step is
    taken if it lowers the cost at all; its Levenberg-Marquardt factor is
    relative to each interval's torque Hessian and moves by 4x); a feasible
    warm start (crocoddyl rolls the shifted plan out from the measured
    state, and that rollout is inside the timed section).

Printed side by side: max and mean tip error (mm, over every sample of the
run as pointwise's summary counts them), the largest joint rate over its
URDF limit (a ratio; > 1 is a state pointwise's safety layer refuses) and
the per-step solve time (p50, p99, max). crocoddyl's time is the rollout
plus the solve call alone, single-threaded (problem.nthreads = 1 and
OMP_NUM_THREADS=1). pointwise's time is
its own measurement, `pointwise bench latency`'s "arm law compute" of mpc
at N = 7 on the Panda (one lap of the same circle, each cycle's task
linearisation plus the law step, 5 runs);
`--bench` runs it (about 20 s, with real-time threads), `--latency-json`
reads one written before by `pointwise bench latency --out DIR`; without
either, pointwise's time is not printed.

`--torque-boxes-only` runs crocoddyl without the joint-rate penalty (the
torque boxes alone), to show what it does with the velocity limits then.

`--json OUT` writes every figure; the short run a test can afford:
    python3 examples/crosscheck/crocoddyl_mpc.py --laps 0.1 --json F
"""

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time

# Before numpy and crocoddyl load their thread pools: single-threaded.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

try:
    import crocoddyl
    import pinocchio as pin
except ImportError:
    other = os.environ.get("CROCODDYL_PYTHON")
    if other and not os.environ.get("CROCODDYL_MPC_REEXEC"):
        os.environ["CROCODDYL_MPC_REEXEC"] = "1"
        os.execv(other, [other, os.path.abspath(__file__)] + sys.argv[1:])
    sys.exit("error: crocoddyl and pinocchio are not importable: run this with a Python "
             "that has crocoddyl 3.2.1 (pip install crocoddyl==3.2.1 pin==4.0.0 "
             "libpinocchio==4.0.0, in a virtual environment), or set "
             "CROCODDYL_PYTHON to one")

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

# pointwise's arm MPC (crates/core/src/arm/mpc.rs, ArmMpcSettings::default,
# crates/core/src/offline/arm.rs RATE_PENALTY and RATE_MARGIN).
INTERVAL_PERIODS = [1] * 10 + [10] * 9
STARTS = [sum(INTERVAL_PERIODS[:j]) for j in range(len(INTERVAL_PERIODS) + 1)]
COST_SCALE = 1e3  # task errors in mm
VELOCITY_WEIGHT_S = 0.01
TORQUE_RATE_WEIGHT_S = 1e-4
NULL_DAMPING_S2 = 0.1
POSTURE_WEIGHT = 1e-3
RATE_PENALTY = 1e5
RATE_MARGIN = 0.01
# crocoddyl's cost = this times pointwise's (any constant gives the same problem).
SCALE = 1e-3


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


class Circle3:
    """pointwise's Circle3 (crates/core/src/path/space.rs)."""

    def __init__(self, center, radius, speed, laps, normal, start_direction):
        n = unit(normal)
        d = np.asarray(start_direction, float)
        self.u = unit(d - n * n.dot(d))
        self.v = np.cross(n, self.u)
        self.center = np.asarray(center, float)
        self.r = radius
        self.omega = speed / radius
        self.duration = laps * 2.0 * math.pi / self.omega

    def sample(self, t):
        tc = min(max(t, 0.0), self.duration)
        w = self.omega if 0.0 <= t <= self.duration else 0.0
        s, c = math.sin(self.omega * tc), math.cos(self.omega * tc)
        position = self.center + (self.u * c + self.v * s) * self.r
        velocity = (self.v * c - self.u * s) * (self.r * w)
        acceleration = (self.u * c + self.v * s) * (-self.r * w * w)
        return position, velocity, acceleration


class Task:
    """config/panda.toml's task, read from the file."""

    def __init__(self, config_path, laps):
        with open(config_path, "rb") as f:
            cfg = tomllib.load(f)
        self.config_path = config_path
        self.cfg = cfg
        self.urdf = os.path.join(os.path.dirname(os.path.abspath(config_path)), cfg["robot"]["urdf"])
        full = pin.buildModelFromUrdf(self.urdf)
        # The joints off the chain to the tip (the fingers), held at zero.
        tip = cfg["robot"]["tip"]
        tip_frame = full.frames[full.getFrameId(tip)]
        chain = set()
        j = tip_frame.parentJoint
        while j > 0:
            chain.add(j)
            j = full.parents[j]
        lock = [j for j in range(1, full.njoints) if j not in chain]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        self.model.gravity.linear = np.array(cfg["robot"]["gravity_m_s2"], float)
        self.data = self.model.createData()
        self.tip_id = self.model.getFrameId(tip)
        self.n = self.model.nv
        self.tau_max = np.array(cfg["limits"]["torque_max_nm"], float)
        self.v_max = np.array(self.model.velocityLimit, float)
        st = cfg["start"]
        self.q0 = np.array(st["q_rad"], float)
        qd = st.get("qd_rad_s", 0.0)
        self.qd0 = np.full(self.n, qd, float) if np.isscalar(qd) else np.array(qd, float)
        self.posture = self.q0.copy()
        p = cfg["path"]
        assert p["kind"] == "circle" and "center_m" not in p, "the script mirrors a circle from the start tip"
        self.laps = p["laps"] if laps is None else laps
        normal, d = unit(p["normal"]), np.asarray(p["start_direction"], float)
        u = unit(d - normal * normal.dot(d))
        center = self.tip(self.q0) - u * p["radius_m"]
        self.circle = Circle3(center, p["radius_m"], p["speed_m_s"], self.laps, p["normal"], d)
        self.period = cfg["timing"]["control_period_s"]
        self.plant_step = cfg["timing"]["plant_step_s"]
        self.substeps = int(round(self.period / self.plant_step))
        self.steps = int(math.floor(self.circle.duration / self.period + 1e-9))
        self.run_end = self.steps * self.period

    def tip(self, q):
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.tip_id].translation.copy()

    def rmac(self, t, q, v, kv=40.0, kp=400.0, threshold=0.01, max_damping=0.01):
        """RMAC's torque (pointwise's cold start of its MPC): M J# (a - Jdot
        qdot) + h, a = xdd_d + kv e_dot + kp e, J# the damped right inverse
        (pointwise's SingularityDamping defaults), no posture term."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, v, np.zeros(self.n))
        pin.updateFramePlacements(m, d)
        frame = pin.LOCAL_WORLD_ALIGNED
        jac = pin.computeFrameJacobian(m, d, q, self.tip_id, frame)[:3]
        jdot_qdot = pin.getFrameClassicalAcceleration(m, d, self.tip_id, frame).linear
        x = d.oMf[self.tip_id].translation
        p, pv, pa = self.circle.sample(t)
        a = pa + kv * (pv - jac @ v) + kp * (p - x)
        jjt = jac @ jac.T
        ratio = math.sqrt(max(np.linalg.eigvalsh(jjt)[0], 0.0)) / threshold
        lambda2 = max_damping ** 2 * (1.0 - ratio ** 2) if ratio < 1.0 else 0.0
        j_inv = np.linalg.solve(jjt + lambda2 * np.eye(3), jac).T
        return pin.rnea(m, d, q, v, j_inv @ (a - jdot_qdot))

    def plant_period(self, q, v, tau):
        """One control period of the plant: RK4 sub-steps under held `tau`."""
        m, d, h = self.model, self.data, self.plant_step
        for _ in range(self.substeps):
            a1 = pin.aba(m, d, q, v, tau).copy()
            q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
            a2 = pin.aba(m, d, q2, v2, tau).copy()
            q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * a2
            a3 = pin.aba(m, d, q3, v3, tau).copy()
            q4, v4 = q + h * v3, v + h * a3
            a4 = pin.aba(m, d, q4, v4, tau).copy()
            q = q + (v + 2.0 * v2 + 2.0 * v3 + v4) * (h / 6.0)
            v = v + (a1 + 2.0 * a2 + 2.0 * a3 + a4) * (h / 6.0)
        return q, v


class TaylorStep(crocoddyl.ActionModelAbstract):
    """pointwise's prediction step as a crocoddyl action model (Python): the
    acceleration of the interval's start held over the interval,
    q' = q + h v + h^2/2 a, v' = v + h a, the cost h times the differential
    model's at the start (as crocoddyl's Euler step counts it; at h = 0 the
    terminal cost)."""

    def __init__(self, dam, dt):
        crocoddyl.ActionModelAbstract.__init__(self, dam.state, dam.nu, dam.nr)
        self.dam, self.dt = dam, dt
        self.u_lb, self.u_ub = dam.u_lb, dam.u_ub
        self.n = dam.state.nv

    def createData(self):
        data = crocoddyl.ActionModelAbstract.createData(self)
        data.dam = self.dam.createData()
        return data

    def calc(self, data, x, u=None):
        n, h = self.n, self.dt
        if u is None:
            self.dam.calc(data.dam, x)
            data.xnext[:] = x
            data.cost = data.dam.cost
            return
        self.dam.calc(data.dam, x, u)
        a = data.dam.xout
        data.xnext[:n] = x[:n] + h * x[n:] + 0.5 * h * h * a
        data.xnext[n:] = x[n:] + h * a
        data.cost = h * data.dam.cost

    def calcDiff(self, data, x, u=None):
        n, h = self.n, self.dt
        if u is None:
            self.dam.calcDiff(data.dam, x)
            data.Lx[:] = data.dam.Lx
            data.Lxx[:, :] = data.dam.Lxx
            return
        self.dam.calcDiff(data.dam, x, u)
        fx, fu = data.dam.Fx, data.dam.Fu
        eye = np.eye(n)
        data.Fx[:n, :n] = eye + 0.5 * h * h * fx[:, :n]
        data.Fx[:n, n:] = h * eye + 0.5 * h * h * fx[:, n:]
        data.Fx[n:, :n] = h * fx[:, :n]
        data.Fx[n:, n:] = eye + h * fx[:, n:]
        data.Fu[:n, :] = 0.5 * h * h * fu
        data.Fu[n:, :] = h * fu
        data.Lx[:] = h * data.dam.Lx
        data.Lu[:] = h * data.dam.Lu
        data.Lxx[:, :] = h * data.dam.Lxx
        data.Lxu[:, :] = h * data.dam.Lxu
        data.Luu[:, :] = h * data.dam.Luu


class CrocoddylMpc:
    """crocoddyl's box-FDDP MPC with pointwise's horizon and cost."""

    def __init__(self, task, rate_barrier=True, carry_reg=True, step="euler"):
        self.task = task
        n = task.n
        self.state = crocoddyl.StateMultibody(task.model)
        actuation = crocoddyl.ActuationModelFull(self.state)
        self.nodes = []  # per node: (costs, {name: residual}, {name: base weight})
        models = []
        z_weights = 1.0 / task.tau_max ** 2
        for k in range(len(INTERVAL_PERIODS) + 1):
            terminal = k == len(INTERVAL_PERIODS)
            dt = 0.0 if terminal else INTERVAL_PERIODS[k] * task.period
            costs = crocoddyl.CostModelSum(self.state, n)
            res, base = {}, {}

            def add(name, residual, activation, weight):
                costs.addCost(name, crocoddyl.CostModelResidual(self.state, activation, residual), weight)
                res[name], base[name] = residual, weight

            if k > 0:
                # pointwise's node cost at the end of interval k-1, weight
                # (its length in periods); crocoddyl multiplies a running
                # node's cost by its dt, not a terminal one's.
                node = SCALE * INTERVAL_PERIODS[k - 1] / (1.0 if terminal else dt)
                mm2 = COST_SCALE ** 2
                add("tip", crocoddyl.ResidualModelFrameTranslation(self.state, task.tip_id, np.zeros(3), n),
                    crocoddyl.ActivationModelQuad(3), 2.0 * mm2 * node)
                add("tip_rate",
                    crocoddyl.ResidualModelFrameVelocity(self.state, task.tip_id, pin.Motion.Zero(),
                                                         pin.LOCAL_WORLD_ALIGNED, n),
                    crocoddyl.ActivationModelWeightedQuad(np.array([1.0, 1, 1, 0, 0, 0])),
                    2.0 * mm2 * VELOCITY_WEIGHT_S ** 2 * node)
                xref = np.concatenate([task.posture, np.zeros(n)])
                add("posture_damping", crocoddyl.ResidualModelState(self.state, xref, n),
                    crocoddyl.ActivationModelWeightedQuad(
                        np.concatenate([np.full(n, POSTURE_WEIGHT), np.full(n, NULL_DAMPING_S2)])),
                    2.0 * node)
                if rate_barrier:
                    big = np.full(n, 1e6)
                    threshold = (1.0 - RATE_MARGIN) * task.v_max
                    bounds = crocoddyl.ActivationBounds(np.concatenate([-big, -threshold]),
                                                        np.concatenate([big, threshold]))
                    add("joint_rate", crocoddyl.ResidualModelState(self.state, np.zeros(2 * n), n),
                        crocoddyl.ActivationModelQuadraticBarrier(bounds), 2.0 * RATE_PENALTY * node)
            if not terminal:
                add("torque_rate", crocoddyl.ResidualModelControl(self.state, np.zeros(n)),
                    crocoddyl.ActivationModelWeightedQuad(z_weights),
                    2.0 * SCALE * TORQUE_RATE_WEIGHT_S / dt ** 2)
            dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(self.state, actuation, costs)
            dam.u_lb, dam.u_ub = -task.tau_max, task.tau_max
            if step == "taylor":
                models.append(TaylorStep(dam, dt))
            else:
                models.append(crocoddyl.IntegratedActionModelEuler(dam, dt))
            self.nodes.append((costs, res, base))
        x0 = np.concatenate([task.q0, task.qd0])
        self.problem = crocoddyl.ShootingProblem(x0, models[:-1], models[-1])
        # Single-threaded. (crocoddyl then warns that its multithreading is
        # not enabled, but its default of 2 threads does run otherwise: one
        # step took 34 ms at p50 instead of 1.5 ms on the 2 loaded cores.)
        self.problem.nthreads = 1
        self.solver = crocoddyl.SolverBoxFDDP(self.problem)
        self.us = None
        self.previous = None
        # crocoddyl's solve() starts from its smallest regularisation unless
        # given one; carried from step to step as pointwise carries its
        # Levenberg-Marquardt factor.
        self.carry_reg = carry_reg
        self.reg = math.nan

    def set_references(self, t):
        """The desired motion at every node's time, none after the run's end."""
        task = self.task
        remaining = task.run_end - t
        for k, (costs, res, base) in enumerate(self.nodes):
            if k > 0:
                ahead = STARTS[k] * task.period
                within = ahead <= remaining + 1e-9
                p, v, _ = task.circle.sample(t + ahead)
                res["tip"].reference = p
                res["tip_rate"].reference = pin.Motion(v, np.zeros(3))
                for name in base:
                    if name != "torque_rate":
                        costs.costs[name].weight = base[name] if within else 0.0
            if "torque_rate" in res:
                if k == 0:
                    ref = self.previous if self.previous is not None else self.us[0]
                else:
                    ref = self.us[k - 1]
                res["torque_rate"].reference = ref

    def shift(self):
        old = self.us
        self.us = []
        for j in range(len(INTERVAL_PERIODS)):
            t = STARTS[j] + 1
            i = max(i for i in range(len(INTERVAL_PERIODS)) if STARTS[i] <= t)
            self.us.append(old[i].copy())

    def step(self, t, q, v):
        """One control step: the torque and the time of rollout + solve (s)."""
        x0 = np.concatenate([q, v])
        if self.us is None:
            u = np.clip(self.task.rmac(t, q, v), -self.task.tau_max, self.task.tau_max)
            self.us = [u.copy() for _ in INTERVAL_PERIODS]
        else:
            self.shift()
        self.problem.x0 = x0
        self.set_references(t)
        t0 = time.perf_counter()
        xs = self.problem.rollout(self.us)
        self.solver.solve(xs, self.us, 1, True, self.reg)
        elapsed = time.perf_counter() - t0
        self.us = [u.copy() for u in self.solver.us]
        if self.carry_reg:
            self.reg = self.solver.preg
        tau = np.clip(self.us[0], -self.task.tau_max, self.task.tau_max)
        self.previous = tau.copy()
        return tau, elapsed


def run_crocoddyl(task, rate_barrier=True, step="euler"):
    mpc = CrocoddylMpc(task, rate_barrier, step=step)
    q, v = task.q0.copy(), task.qd0.copy()
    errors, times, rates = [], [], []

    def observe(k, q, v):
        p = task.circle.sample(k * task.period)[0]
        errors.append(np.linalg.norm(p - task.tip(q)))
        rates.append(np.max(np.abs(v) / task.v_max))

    for k in range(task.steps):
        observe(k, q, v)
        tau, elapsed = mpc.step(k * task.period, q, v)
        times.append(elapsed)
        q, v = task.plant_period(q, v, tau)
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(v)):
            out = figures(errors, rates, times)
            out["non_finite_at_step"] = k
            return out
    observe(task.steps, q, v)
    return figures(errors, rates, times)


def figures(errors, rates, times=None):
    e = np.array(errors) * 1e3
    out = {
        "max_tip_error_mm": float(e.max()),
        "mean_tip_error_mm": float(e.mean()),
        "max_joint_rate_over_limit": float(max(rates)),
        "samples": len(errors),
    }
    if times is not None:
        t = np.array(times) * 1e6
        out["solve_us"] = {"p50": float(np.percentile(t, 50)), "p99": float(np.percentile(t, 99)),
                           "max": float(t.max()), "count": len(t)}
    return out


def run(*command):
    """Runs a pointwise command; one error line if it fails."""
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        sys.exit(f"error: `{' '.join(command)}` exited {done.returncode}: {last}")


def run_pointwise(task, binary, work):
    """pointwise's MPC on the same task: its summary, and checks of this
    script's circle and plant against its trace."""
    # The same scenario (with this run's laps, the URDF path made
    # absolute) and the weights this script mirrors, written out (the
    # joint damping about rest at NULL_DAMPING_S2, not pointwise's default).
    with open(task.config_path) as f:
        lines = f.read().splitlines()
    out = []
    for line in lines:
        key = line.split("=")[0].strip()
        if key == "laps":
            line = f"laps = {task.laps!r}"
        elif key == "urdf":
            line = f"urdf = {json.dumps(task.urdf)}"
        out.append(line)
    out += [
        "",
        "[law.mpc]",
        f"velocity_weight_s = {VELOCITY_WEIGHT_S!r}",
        f"torque_rate_weight_s = {TORQUE_RATE_WEIGHT_S!r}",
        'null_damping_reference = "rest"',
        f"null_damping_s2 = {NULL_DAMPING_S2!r}",
        "null_space_damping_s2 = 0.0",
        f"posture_weight = {POSTURE_WEIGHT!r}",
        f"rate_margin = {RATE_MARGIN!r}",
    ]
    cfg_path = os.path.join(work, "panda.toml")
    with open(cfg_path, "w") as f:
        f.write("\n".join(out) + "\n")
    run_dir = os.path.join(work, "run")
    run(binary, "sim", "--config", cfg_path, "--law", "mpc", "--out", run_dir)
    with open(os.path.join(run_dir, "summary.json")) as f:
        summary = json.load(f)
    with open(os.path.join(run_dir, "trace.csv")) as f:
        rows = list(csv.DictReader(f))
    n = task.n
    path_diff, rates, errors = 0.0, [], []
    replay_diff = 0.0
    q, v = task.q0.copy(), task.qd0.copy()
    for k, row in enumerate(rows):
        t = float(row["time_s"])
        desired = np.array([float(row[c]) for c in ("xd_m", "yd_m", "zd_m")])
        path_diff = max(path_diff, np.abs(desired - task.circle.sample(t)[0]).max())
        qk = np.array([float(row[f"q{i + 1}_rad"]) for i in range(n)])
        vk = np.array([float(row[f"qd{i + 1}_rad_s"]) for i in range(n)])
        errors.append(np.linalg.norm([float(row[c]) for c in ("ex_m", "ey_m", "ez_m")]))
        rates.append(np.max(np.abs(vk) / task.v_max))
        replay_diff = max(replay_diff, np.abs(task.tip(q) - task.tip(qk)).max())
        if k + 1 < len(rows):
            tau = np.array([float(row[f"tau{i + 1}_nm"]) for i in range(n)])
            q, v = task.plant_period(q, v, tau)
    out = figures(errors, rates)
    out["summary_max_tip_error_mm"] = summary["max_tip_error_mm"]
    out["summary_mean_tip_error_mm"] = summary["mean_tip_error_mm"]
    out["tracking_lost"] = summary["tracking_lost"]
    out["fallbacks"] = summary["fallbacks"]
    checks = {
        "desired_path_max_difference_m": float(path_diff),
        "replay_max_tip_difference_m": float(replay_diff),
        "steps": len(rows) - 1,
    }
    return out, checks


def pointwise_timing(binary, latency_json, bench, work):
    """pointwise's own per-cycle figure of mpc at N = 7 (ns -> us)."""
    if latency_json is None and not bench:
        return None
    if latency_json is None:
        out = os.path.join(work, "bench")
        run(binary, "bench", "latency", "--duration", "1", "--out", out)
        latency_json = os.path.join(out, "latency.json")
    with open(latency_json) as f:
        data = json.load(f)
    for entry in data.get("arm_law_compute", []):
        if entry["joints"] == 7 and entry["law"] == "mpc":
            c = entry["compute_ns"]
            return {"p50": c["p50"] / 1e3, "p99": c["p99"] / 1e3, "max": c["max"] / 1e3,
                    "count": c["count"], "source": latency_json}
    raise SystemExit(f"error: {latency_json} has no arm law compute of mpc at N = 7")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pointwise", default=os.path.join(ROOT, "target", "release", "pointwise"),
                    help="the pointwise binary (default: target/release/pointwise)")
    ap.add_argument("--config", default=os.path.join(ROOT, "config", "panda.toml"))
    ap.add_argument("--laps", type=float, default=None, help="laps of the circle (default: the config's)")
    ap.add_argument("--json", help="write every figure to this file")
    ap.add_argument("--bench", action="store_true",
                    help="run `pointwise bench latency --duration 1` for pointwise's own per-cycle time")
    ap.add_argument("--latency-json", help="pointwise's per-cycle time from this latency.json")
    ap.add_argument("--torque-boxes-only", action="store_true",
                    help="also run crocoddyl without the joint-rate penalty (torque boxes alone)")
    args = ap.parse_args()
    if args.laps is not None and not args.laps > 0:
        sys.exit("error: --laps must be > 0")
    if not os.path.exists(args.pointwise):
        sys.exit(f"error: no pointwise binary at {args.pointwise} (--pointwise PATH)")

    started = time.perf_counter()
    task = Task(args.config, args.laps)
    with tempfile.TemporaryDirectory(prefix="crocoddyl-mpc-") as work:
        pw, checks = run_pointwise(task, args.pointwise, work)
        if checks["steps"] != task.steps:
            sys.exit(f"error: pointwise ran {checks['steps']} steps, this script {task.steps}")
        pw_time = pointwise_timing(args.pointwise, args.latency_json, args.bench, work)
        if pw_time is not None:
            pw["solve_us"] = pw_time
        croc = run_crocoddyl(task)
        taylor = run_crocoddyl(task, step="taylor")
        boxes = run_crocoddyl(task, rate_barrier=False) if args.torque_boxes_only else None

    print(f"Panda, {task.laps:g} laps ({task.steps} steps), mpc with 19 intervals "
          f"(10 x 1 ms + 9 x 10 ms), one iteration per step")
    print(f"checks: desired path vs pointwise's trace, max diff {checks['desired_path_max_difference_m']:.2e} m; "
          f"this plant fed pointwise's torques, max tip diff {checks['replay_max_tip_difference_m']:.2e} m")
    cols = [("pointwise", pw), (f"crocoddyl {crocoddyl.__version__} Euler", croc),
            ("crocoddyl, pointwise's step", taylor)]
    if boxes is not None:
        cols.append(("crocoddyl, torque boxes only", boxes))
    print(f"{'':34}" + "".join(f"{name:>30}" for name, _ in cols))
    rows = [("max tip error (mm)", lambda f: f"{f['max_tip_error_mm']:.4f}"),
            ("mean tip error (mm)", lambda f: f"{f['mean_tip_error_mm']:.5f}"),
            ("largest joint rate / its limit", lambda f: f"{f['max_joint_rate_over_limit']:.3f}")]
    for stat in ("p50", "p99", "max"):
        rows.append((f"solve time per step {stat} (us)",
                     lambda f, s=stat: f"{f['solve_us'][s]:.1f}" if "solve_us" in f else "n/a"))
    for label, fmt in rows:
        print(f"{label:34}" + "".join(f"{fmt(f):>30}" for _, f in cols))
    if pw_time is None:
        print("(pointwise's per-cycle time: --bench or --latency-json; or `cargo bench`)")
    else:
        print(f"(pointwise's time: `pointwise bench latency` arm law compute, mpc at N = 7, {pw_time['source']})")
    ratio = croc["mean_tip_error_mm"] / pw["mean_tip_error_mm"]
    ratio_taylor = taylor["mean_tip_error_mm"] / pw["mean_tip_error_mm"]
    print(f"mean tip error / pointwise's: crocoddyl Euler {ratio:.3f}, crocoddyl with pointwise's step "
          f"{ratio_taylor:.3f} (its time includes the Python step model: not crocoddyl's speed)")
    elapsed = time.perf_counter() - started
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"laps": task.laps, "steps": task.steps, "pointwise": pw, "crocoddyl": croc,
                       "crocoddyl_pointwise_step": taylor,
                       "crocoddyl_torque_boxes_only": boxes, "checks": checks,
                       "mean_error_ratio_crocoddyl_over_pointwise": ratio,
                       "mean_error_ratio_crocoddyl_pointwise_step_over_pointwise": ratio_taylor,
                       "crocoddyl_version": crocoddyl.__version__, "pinocchio_version": pin.__version__,
                       "script_s": elapsed}, f, indent=2)


if __name__ == "__main__":
    main()
