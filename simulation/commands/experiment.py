"""``chainscout experiment NAME``: reproducible experiments from the paper, one per sub-command.

Experiments are registered in :data:`EXPERIMENTS` as ``name -> (help, add_arguments, run)``;
``run(args) -> dict`` returns the JSON-ready report. ``--json OUT.json`` writes it, a short table
goes to stdout.

``astar`` (paper section 3.1.1): on seeded block maps (default 300x300 cells, 25 % obstacles,
0.1 m/cell) compare full-map A* (omniscient), exploratory A* with the goal known (mode a),
exploratory A* with the goal unknown until the LiDAR sees it (mode b) and the frontier baseline
(goal unknown until seen). The explorers run closed loop with the simulated LiDAR and log-odds
mapping, moving ``--cells-per-step`` cells per scan.
"""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path as FsPath

from chainscout.core.atomic import atomic_write_text
from chainscout.simulation.astar_experiment import (
    METHODS,
    AstarExperimentParams,
    run_astar_experiment,
)

_D = AstarExperimentParams()


# ------------------------------------------------------------------------------------------------
# experiment: astar
# ------------------------------------------------------------------------------------------------


def _astar_args(p) -> None:
    p.add_argument(
        "--maps", type=int, default=_D.maps, help=f"number of seeded maps (default {_D.maps})"
    )
    p.add_argument(
        "--seed", type=int, default=_D.seed, help="seed of the first map; map i uses seed+i"
    )
    p.add_argument("--rows", type=int, default=_D.rows)
    p.add_argument("--cols", type=int, default=_D.cols)
    p.add_argument(
        "--coverage",
        type=float,
        default=_D.coverage,
        help=f"obstacle fraction (default {_D.coverage})",
    )
    p.add_argument(
        "--resolution", type=float, default=_D.resolution, help=f"m/cell (default {_D.resolution})"
    )
    p.add_argument(
        "--robot-radius", type=float, default=_D.robot_radius, help="m; 0 = point robot on cells"
    )
    p.add_argument("--range", type=float, default=_D.range, help="LiDAR range and scan radius R, m")
    p.add_argument("--beams", type=int, default=_D.beams)
    p.add_argument(
        "--cells-per-step", type=int, default=_D.cells_per_step, help="cells moved per scan"
    )
    p.add_argument("--max-steps", type=int, default=_D.max_steps, help="per run")
    p.add_argument("--methods", default=_D.methods, help=f"comma-separated subset of {METHODS}")


def _run_astar(args) -> dict:
    names = [f.name for f in fields(AstarExperimentParams)]
    return run_astar_experiment(AstarExperimentParams(**{k: getattr(args, k) for k in names}))


def _print_astar(rep: dict) -> None:
    cols = (
        ("success_rate", "succ", "{:.2f}"),
        ("length_ratio_median", "ratio_med", "{:.3f}"),
        ("length_ratio_p95", "ratio_p95", "{:.3f}"),
        ("planning_time_total_s", "plan_s", "{:.3f}"),
        ("planning_time_per_100m_s", "plan/100m_s", "{:.4f}"),
        ("overhead_per_100m_s", "ovh/100m_s", "{:.4f}"),
        ("replans_per_100m", "replans/100m", "{:.1f}"),
        ("replan_time_median_ms", "replan_ms_med", "{:.2f}"),
    )
    print(f"{'method':<16}" + "".join(f"{h:>15}" for _, h, _ in cols))
    for m, s in rep["summary"].items():
        cells = []
        for key, _, fmt in cols:
            v = s.get(key)
            cells.append(f"{'-' if v is None else fmt.format(v):>15}")
        print(f"{m:<16}" + "".join(cells))
    for k, t in rep["targets"].items():
        v = t["value"]
        print(f"target {k}: {'-' if v is None else f'{v:.4g}'} {'PASS' if t['pass'] else 'FAIL'}")
    print(f"wall time {rep['wall_time_s']:.1f} s")


# ------------------------------------------------------------------------------------------------
# registry and CLI
# ------------------------------------------------------------------------------------------------

EXPERIMENTS = {
    "astar": (
        "paper 3.1.1: full-map A* vs exploratory A* (goal known / unknown) vs frontier baseline",
        _astar_args,
        _run_astar,
        _print_astar,
    ),
}


def register(sub) -> None:
    p = sub.add_parser("experiment", help="run a paper experiment (JSON report with --json)")
    esub = p.add_subparsers(dest="experiment_name", metavar="NAME")
    for name, (help_, add_args, run, show) in EXPERIMENTS.items():
        ep = esub.add_parser(name, help=help_)
        ep.add_argument("--json", metavar="OUT.json", default=None, help="write the report here")
        add_args(ep)
        ep.set_defaults(func=_runner(run, show))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _runner(run, show):
    def main(args) -> int:
        rep = run(args)
        if args.json:
            atomic_write_text(FsPath(args.json), json.dumps(rep, indent=1))
        show(rep)
        return 0

    return main
