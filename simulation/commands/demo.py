"""``chainscout demo``: the built-in demo mission, no files needed."""

from __future__ import annotations

import argparse

from chainscout.simulation.commands.run import add_mission_options


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the small built-in demo mission and print its summary")
    add_mission_options(p, default_out="demo-output")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from chainscout.simulation.commands.run import execute
    from chainscout.simulation.scenario import resolve_scenario

    return execute(resolve_scenario("demo"), args)
