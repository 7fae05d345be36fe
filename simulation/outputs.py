"""Mission outputs on disk: ``summary.json`` and ``trajectories.csv``, each written atomically.

A reader never sees a half-written file: every file goes to a temporary sibling first and is then
renamed over the target (``os.replace`` is atomic on one file system); see
:mod:`chainscout.core.atomic`.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from chainscout.core.atomic import atomic_write, atomic_write_text

__all__ = ["atomic_write", "read_trajectories", "write_summary", "write_trajectories"]

TRAJECTORY_COLUMNS = ("t", "robot", "x", "y", "theta", "v", "vy", "omega", "role")


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.bool_, bool)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        f = float(o)
        return f if math.isfinite(f) else None  # JSON has no inf/NaN
    return o


def write_summary(path, summary: dict) -> Path:
    """``summary.json``: the metrics dict, non-finite numbers as ``null``, keys in insertion order."""
    text = json.dumps(_jsonable(summary), indent=2)
    return atomic_write_text(path, text + "\n")


def write_trajectories(path, times, states, roles=None) -> Path:
    """``trajectories.csv``: one row per robot per recorded step.

    Parameters
    ----------
    times : array_like
        ``(T,)`` times, s.
    states : array_like
        ``(T, N, 6)`` ``[x, y, theta, v, vy, omega]`` per robot, m, rad, m/s, rad/s.
    roles : array_like or None
        ``(T, N)`` role strings (``moving`` / ``monitor``).
    """
    t = np.asarray(times, dtype=float)
    s = np.asarray(states, dtype=float)
    if s.ndim != 3 or s.shape[0] != t.shape[0] or s.shape[2] != 6:
        raise ValueError(f"write_trajectories: states must be (T, N, 6) with T = {t.shape[0]}")

    def write(f):
        w = csv.writer(f)
        w.writerow(TRAJECTORY_COLUMNS)
        n = s.shape[1]
        for k in range(t.shape[0]):
            for i in range(n):
                x, y, th, v, vy, om = s[k, i]
                role = roles[k][i] if roles is not None else ""
                w.writerow(
                    [
                        f"{t[k]:.3f}",
                        i,
                        f"{x:.4f}",
                        f"{y:.4f}",
                        f"{th:.4f}",
                        f"{v:.4f}",
                        f"{vy:.4f}",
                        f"{om:.4f}",
                        role,
                    ]
                )

    return atomic_write(path, write)


def read_trajectories(path) -> dict[str, np.ndarray]:
    """Read a ``trajectories.csv`` back into column arrays (numbers as float, role as str)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for c in TRAJECTORY_COLUMNS:
        vals = [r[c] for r in rows]
        out[c] = np.array(vals) if c == "role" else np.array(vals, dtype=float)
    return out
