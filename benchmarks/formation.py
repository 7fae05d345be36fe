"""Follower controllers: per-step cost for 4 followers (Lyapunov, LQR, NMPC; unicycle, mecanum)."""

from __future__ import annotations

import os

import numpy as np


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="tiny run (a few steps)")
    parser.add_argument("--followers", type=int, default=4, help="followers in the convoy")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds per case")
    parser.add_argument(
        "--controllers", default="lyapunov,lqr,mpc", help="comma-separated follower controllers"
    )


def run(args) -> list[dict]:
    from chainscout.core.kinematics import KinematicLimits
    from chainscout.formation.control import CONTROLLERS, make_follower
    from chainscout.formation.control.evaluation import LeaderProfile, run_formation
    from chainscout.formation.topology import convoy
    from chainscout.simulation.benchmarking import result

    quick = getattr(args, "quick", False)
    n_f = int(getattr(args, "followers", 4))
    duration = 2.0 if quick else float(getattr(args, "duration", 20.0))
    limits = {
        "unicycle": KinematicLimits("unicycle", v_max=1.0, v_min=-0.5, omega_max=1.5),
        "mecanum": KinematicLimits("mecanum", v_max=1.0, v_min=-1.0, vy_max=1.0, omega_max=1.5),
    }
    profile = LeaderProfile("s_curve", v=0.5, omega=0.25, period=20.0)
    topo = convoy(n_f + 1, spacing=1.0)
    rng = np.random.default_rng(0)
    e0 = np.column_stack([rng.uniform(-0.5, 0.5, (n_f, 2)), rng.uniform(-0.3, 0.3, n_f)])
    rows = []
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows.append(result("machine", "load_average_1min", load, "processes"))
    names = [n for n in str(getattr(args, "controllers", ",".join(CONTROLLERS))).split(",") if n]
    unknown = sorted(set(names) - set(CONTROLLERS))
    if unknown:
        raise ValueError(f"--controllers: unknown {unknown}; known: {list(CONTROLLERS)}")
    for name in names:
        for model, lim in limits.items():
            ctrls = [make_follower(name, lim) for _ in range(n_f)]
            run_formation(ctrls, topo, profile, 0.3, 0.1)  # build solvers / gain tables
            out = run_formation(ctrls, topo, profile, duration, 0.1, e0)
            ms = out["step_s"] * 1e3  # (K, n_f)
            case = f"{name}/{model}/{n_f}-followers"
            tgt = {"target": 2.0} if name == "mpc" else {}
            rows.append(
                result(case, "step_ms_median", float(np.median(ms)), "ms/follower/step", **tgt)
            )
            cpu = out["cpu_s"] * 1e3
            rows.append(
                result(case, "step_cpu_ms_median", float(np.median(cpu)), "ms/follower/step")
            )
            rows.append(
                result(case, "step_ms_p95", float(np.percentile(ms, 95)), "ms/follower/step")
            )
            rows.append(
                result(case, "step_ms_all_followers", float(np.median(ms.sum(1))), "ms/step")
            )
            if name == "mpc":
                solve = out["solve_s"] * 1e3
                rows.append(
                    result(case, "solve_ms_median", float(np.median(solve)), "ms/follower/step")
                )
            err = np.abs(out["errors"][len(out["t"]) // 2 :])
            rows.append(result(case, "max_pos_error_2nd_half", float(err[..., :2].max()), "m"))
    return rows
