"""Benchmark support: discovery, result rows, timing, and the one JSON shape every benchmark prints.

Benchmarks are the files ``benchmarks/NAME.py`` of a checkout. Each defines ``run(args) ->
list[dict]`` (rows made with :func:`result`) and optionally ``add_arguments(parser)``. They are
loaded by path (the name ``benchmarks`` is taken by another distribution on PyPI).
"""

from __future__ import annotations

import importlib.util
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

BENCH_DIR = Path(__file__).resolve().parents[1] / "benchmarks"


def benchmark_names() -> list[str]:
    """Names of the benchmarks found in ``benchmarks/`` (empty outside a checkout)."""
    if not BENCH_DIR.is_dir():
        return []
    return sorted(p.stem for p in BENCH_DIR.glob("*.py") if not p.stem.startswith("_"))


def load_benchmark(name: str):
    """Import ``benchmarks/NAME.py`` as module ``chainscout_bench_NAME``."""
    path = BENCH_DIR / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"chainscout_bench_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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
