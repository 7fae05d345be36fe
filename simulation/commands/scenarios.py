"""``chainscout scenarios``: list the built-in mission scenarios."""

from __future__ import annotations

import argparse
import json


def register(sub) -> None:
    p = sub.add_parser("scenarios", help="list the built-in mission scenarios")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from chainscout.simulation.scenario import builtin_scenarios, load_scenario

    rows = []
    for name, path in builtin_scenarios().items():
        sc = load_scenario(path)
        rows.append(
            {
                "name": name,
                "map": sc.map.kind,
                "robots": sc.team.n_robots,
                "dynamic": sc.dynamic.count,
                "description": sc.description,
                "path": str(path),
            }
        )
    if args.json:
        print(json.dumps({"scenarios": rows}))
        return 0
    for r in rows:
        print(
            f"{r['name']:<20} {r['map']:<10} {r['robots']} robots, {r['dynamic']} moving  "
            f"{r['description']}"
        )
    return 0
