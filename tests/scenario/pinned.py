"""Pinned behaviour: the summaries of a few seeded runs, recorded before a refactor and compared
after it. Regenerate with ``python -m tests.scenario.pinned`` only in a commit that says why the
behaviour changed."""

from __future__ import annotations

import json
import math
from pathlib import Path

PINNED = Path(__file__).resolve().parents[1] / "data" / "pinned_summaries.json"

# wall-clock figures differ from run to run; everything else must not
_TIMING = ("wall_time", "control_time", "planning_time", "realtime_factor", "solve_time")


def _clean(value):
    if isinstance(value, dict):
        return {
            str(k): _clean(v)
            for k, v in value.items()
            if not any(str(k).startswith(t) for t in _TIMING)
        }
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist"):
        return _clean(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def _mission(name: str, seed: int | None) -> dict:
    from chainscout.simulation.mission import Mission

    return Mission(name, seed=seed, record_frames=False).run()


def _e2(method: str, seed: int, max_time: float) -> dict:
    from chainscout.simulation.experiments import run_e2

    return run_e2("paper-150-dynamic", seed, {"method": method, "sim.max_time": max_time})


CASES = {
    "demo": lambda: _mission("demo", None),
    "paper-150-dynamic/3": lambda: _mission("paper-150-dynamic", 3),
    "paper-150-dynamic/7": lambda: _mission("paper-150-dynamic", 7),
    "e2/fused/3": lambda: _e2("fused", 3, 40.0),
    "e2/astar-only/7": lambda: _e2("astar-only", 7, 80.0),
}


def compute(name: str) -> dict:
    """The cleaned summary of one pinned case."""
    return _clean(CASES[name]())


if __name__ == "__main__":
    PINNED.write_text(json.dumps({k: compute(k) for k in CASES}, indent=1, sort_keys=True) + "\n")
