"""``chainscout validate FILE``: check a scenario file without running it."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("validate", help="check a scenario YAML file (or built-in name)")
    p.add_argument("file", help="scenario YAML file or built-in name")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from chainscout.simulation.mission import build_true_map
    from chainscout.simulation.scenario import resolve_scenario

    sc = resolve_scenario(args.file)
    grid, start, goal = build_true_map(sc)  # map files found, start free
    goal_s = "unknown" if goal is None else f"({goal[0]:.2f}, {goal[1]:.2f})"
    print(
        f"ok: {sc.name}: {sc.map.kind} map {grid.rows}x{grid.cols} at {grid.resolution} m, "
        f"{sc.team.n_robots} {sc.team.model} robots, start ({start[0]:.2f}, {start[1]:.2f}), "
        f"goal {goal_s}, {sc.control.local} / {sc.control.follower} / {sc.control.localisation}"
    )
    return 0
