"""Mission speed: simulated seconds per wall second, 5 robots on paper-150-dynamic, per controller.

Each case builds the mission (not timed), then times ``Mission.step`` over a fixed stretch of
simulated time (or until the mission ends); the end-of-mission products (coverage, fusion) and
the outputs are not part of the loop and are not timed. ``realtime_factor`` = simulated seconds /
wall seconds of the stepping.
"""

from __future__ import annotations

import time

CASES = (("dwa", 40.0), ("dwa-classic", 40.0), ("mpc", 15.0))


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="a few simulated seconds per case")
    parser.add_argument("--scenario", default="paper-150-dynamic", help="scenario name or file")
    parser.add_argument("--seed", type=int, default=0)


def run(args) -> list[dict]:
    from chainscout.simulation.benchmarking import result
    from chainscout.simulation.mission import Mission

    rows = []
    for controller, sim_s in CASES:
        horizon = 3.0 if args.quick else sim_s
        m = Mission(args.scenario, controller=controller, seed=args.seed, record_frames=False)
        m.reset()
        steps = 0
        t0 = time.perf_counter()
        while not m.done and m.t < horizon - 1e-9:
            m.step()
            steps += 1
        wall = time.perf_counter() - t0
        rows.append(
            result(
                controller,
                "realtime_factor",
                m.t / wall if wall > 0 else None,
                "x",
                simulated_s=m.t,
                wall_s=wall,
                step_ms=1000.0 * wall / max(steps, 1),
                status=m.status,
                robots=m.n,
            )
        )
    return rows
