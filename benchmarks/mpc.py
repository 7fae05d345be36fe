"""NMPC solve time: unicycle, N = 20, five circular obstacles, 100-step closed loop with warm
start, fatrop and ipopt on the same problem in the same run.

Per solver (case ``fatrop`` / ``ipopt``): ``solve_ms_median`` and ``solve_ms_p99`` (wall time of
the NLP call alone), ``success_rate`` (solves the solver reported converged and whose prediction
is collision-free), ``iterations_mean``, ``fallbacks`` and the run's ``min_gap`` / ``progress``.
The fatrop rows carry ipopt as peer (ratio = fatrop / ipopt) and the targets (median <= 1.5 ms,
p99 <= 10 ms, success >= 0.99); a ``machine`` row gives the 1-minute load average.
"""

from __future__ import annotations

import os

import numpy as np

OBSTACLES = np.array([[2.0, 0.1], [3.5, -0.5], [5.0, 0.4], [6.5, -0.3], [8.0, 0.2]])
RADIUS = 0.3
GOAL = (12.0, 0.0)


def _target(solver: str, value: float) -> dict:
    """The issue's targets are fatrop's; ipopt is the reference it is compared with."""
    return {"target": value} if solver == "fatrop" else {}


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="20 steps instead of 100")
    parser.add_argument("--steps", type=int, default=100, help="closed-loop steps")


def closed_loop(solver: str, steps: int) -> dict:
    """Run the benchmark loop with one solver; returns raw per-step data."""
    from chainscout.core.kinematics import KinematicLimits, step
    from chainscout.core.types import Pose2D, State
    from chainscout.planning.local import Obstacles, Reference, make_controller

    lim = KinematicLimits(model="unicycle", v_max=1.0, v_min=0.0, omega_max=1.5, a_max=1.0)
    ctrl = make_controller("mpc", lim, horizon=20, dt=0.1, solver=solver, k_points=0, k_discs=5)
    obs = Obstacles(centers=OBSTACLES, radii=np.full(len(OBSTACLES), RADIUS))
    ref = Reference(goal=GOAL)
    pose = np.array([0.0, 0.0, 0.0])
    u = np.zeros(3)
    solve_s, iters, status = [], [], []
    min_gap = np.inf
    for _ in range(steps):
        st = State(Pose2D.from_array(pose), v=u[0], omega=u[2])
        res = ctrl.command(st, ref, obs)
        if "solve_s" in res.info:
            solve_s.append(res.info["solve_s"])
            iters.append(res.iterations)
            status.append(res.status)
        u = res.command.as_array()
        pose = step(pose, u, ctrl.dt)
        gap = float(np.min(np.hypot(*(OBSTACLES - pose[:2]).T)) - RADIUS - ctrl.params.robot_radius)
        min_gap = min(min_gap, gap)
    return {
        "solve_s": np.array(solve_s),
        "iters": np.array(iters),
        "status": status,
        "min_gap": min_gap,
        "progress": float(pose[0]),
    }


def run(args) -> list[dict]:
    from chainscout.simulation.benchmarking import result

    steps = 20 if getattr(args, "quick", False) else int(getattr(args, "steps", 100))
    data = {s: closed_loop(s, steps) for s in ("ipopt", "fatrop")}
    # wall times on a shared machine include preemption: report the load beside them
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows = [result("machine", "load_average_1min", load, "processes")]
    for s in ("fatrop", "ipopt"):
        d = data[s]
        ms = d["solve_s"] * 1e3
        ok = np.mean([x == "ok" for x in d["status"]]) if d["status"] else 0.0
        peer = {} if s == "ipopt" else {"peer": "ipopt"}
        med, p99 = float(np.median(ms)), float(np.percentile(ms, 99))
        pm = float(np.median(data["ipopt"]["solve_s"] * 1e3))
        pp = float(np.percentile(data["ipopt"]["solve_s"] * 1e3, 99))
        rows += [
            result(
                s,
                "solve_ms_median",
                med,
                "ms",
                peer_value=pm if peer else None,
                **peer,
                **_target(s, 1.5),
            ),
            result(
                s,
                "solve_ms_p99",
                p99,
                "ms",
                peer_value=pp if peer else None,
                **peer,
                **_target(s, 10.0),
            ),
            result(s, "success_rate", float(ok), "fraction", **_target(s, 0.99)),
            result(s, "iterations_mean", float(np.mean(d["iters"])), "iterations"),
            result(s, "solves", int(len(ms)), "solves"),
            result(s, "fallbacks", int(sum(x != "ok" for x in d["status"])), "steps"),
            result(s, "min_gap", d["min_gap"], "m"),
            result(s, "progress_x", d["progress"], "m"),
        ]
    return rows
