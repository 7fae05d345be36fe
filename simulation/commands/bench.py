"""``chainscout bench NAME [--json]``: run one benchmark of :mod:`chainscout.benchmarks`."""

from __future__ import annotations

import argparse
import sys

from chainscout.simulation.benchmarking import benchmark_names, emit, load_benchmark


def register(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark (one JSON object with --json)")
    bsub = p.add_subparsers(dest="bench_name", metavar="NAME")
    for name in benchmark_names():
        mod = load_benchmark(name)
        doc = (mod.__doc__ or "").strip().splitlines()
        bp = bsub.add_parser(name, help=doc[0] if doc else None)
        bp.add_argument("--json", action="store_true", help="print one JSON object")
        if hasattr(mod, "add_arguments"):
            mod.add_arguments(bp)
        bp.set_defaults(func=_runner(name, mod))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _runner(name, mod):
    def run(args: argparse.Namespace) -> int:
        try:
            rows = mod.run(args)
        except ModuleNotFoundError as e:
            # a peer library of the optional 'bench' extra is missing
            print(
                f"error: bench {name}: needs the package {e.name!r} "
                "(pip install 'chainscout[bench]')",
                file=sys.stderr,
            )
            return 2
        emit(name, rows, args.json)
        return 0

    return run
