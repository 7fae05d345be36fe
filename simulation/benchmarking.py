"""Benchmark support: discovery, result rows, timing, and the one JSON shape every benchmark prints.

Benchmarks are the modules ``chainscout.benchmarks.NAME`` (the repository's ``benchmarks/``
folder, shipped in the wheel). Each defines ``run(args) -> list[dict]`` (rows made with
:func:`result`) and optionally ``add_arguments(parser)``.
"""

from __future__ import annotations

import importlib
import importlib.resources
import json
import platform
import sys
import time

import numpy as np

BENCH_PACKAGE = "chainscout.benchmarks"


def benchmark_names() -> list[str]:
    """Names of the installed benchmarks (modules of :mod:`chainscout.benchmarks`)."""
    root = importlib.resources.files(BENCH_PACKAGE)
    return sorted(
        e.name[:-3] for e in root.iterdir() if e.name.endswith(".py") and not e.name.startswith("_")
    )


def load_benchmark(name: str):
    """Import the benchmark module ``chainscout.benchmarks.NAME``."""
    if name not in benchmark_names():
        raise ValueError(f"unknown benchmark {name!r}; known: {', '.join(benchmark_names())}")
    return importlib.import_module(f"{BENCH_PACKAGE}.{name}")


def result(case, metric, value, unit, peer=None, peer_value=None, **extra) -> dict:
    """One result row. ``ratio`` is ``value / peer_value`` when a peer ran in the same process."""
    row = {"case": case, "metric": metric, "value": _num(value), "unit": unit}
    if peer is not None:
        row["peer"] = peer
        row["peer_value"] = _num(peer_value)
        if peer_value not in (None, 0) and np.isfinite(peer_value):
            row["ratio"] = float(value) / float(peer_value)
        else:
            row["ratio"] = None
    row.update(extra)
    return row


def _num(v):
    if v is None:
        return None
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    return float(v)


def time_calls(fn, repeats: int, warmup: int = 1) -> np.ndarray:
    """Wall times (s) of ``repeats`` calls of ``fn()`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    out = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def report(name: str, results: list[dict]) -> dict:
    """The JSON report of benchmark ``name``: environment and ``results`` rows."""
    return {
        "benchmark": name,
        "results": results,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }


def emit(name: str, results: list[dict], as_json: bool) -> None:
    """Print the report: one JSON object with ``--json``, else an aligned table."""
    rep = report(name, results)
    if as_json:
        print(json.dumps(rep))
        return
    print(f"benchmark {name}  (python {rep['python']}, {rep['platform']})")
    for r in results:
        line = f"  {r['case']:<28} {r['metric']:<20} {_fmt(r['value'])} {r['unit']}"
        if "peer" in r:
            line += f"   peer {r['peer']}: {_fmt(r['peer_value'])}  ratio {_fmt(r.get('ratio'))}"
        print(line)


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
