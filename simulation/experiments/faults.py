"""FAULTS: every fault kind on the team mission (``paper-150-dynamic``), one seeded mission per
kind and seed, beside the same mission without a fault (``none``).

Each kind is injected through the scenario's ``faults`` shorthand (:data:`FAULT_SETTINGS`: the
robot and start time per kind; durations and parameters are the shorthand's defaults,
:data:`chainscout.simulation.faults.SHORTHAND`). The map is ``map.seed = seed`` (or the next of
``seed + k * MAP_SEED_STRIDE`` with a passage), the run seed is ``seed``. A run that raises is
recorded as ``status: crash`` with its error, not lost.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Mapping
from typing import Any

from chainscout.core.errors import ConfigError
from chainscout.simulation.experiments.seeds import MAP_SEED_STRIDE, MAP_SEED_TRIES

# kind -> (robot, start s): a monitor lost as soon as it stands (robot 1: the chain has a
# monitor behind it and robots in front), a link inside the moving convoy, the leader's LiDAR
# and solver (the robot whose map and path the team follows), a mid-convoy robot's odometry
# and wheels
# (robot -1: the leader, the last robot)
FAULT_SETTINGS: dict[str, tuple[int, float]] = {
    "none": (1, 0.0),
    "robot-loss": (1, 0.0),
    "link-loss": (1, 3.0),
    "lidar-dropout": (-1, 8.0),
    "odometry-slip": (2, 8.0),
    "solver-failure": (-1, 8.0),
    "stall": (2, 8.0),
}
FAULT_METHODS = tuple(FAULT_SETTINGS)
NEES_WINDOW = 5.0
"""The NEES must be back in its bound within this long after a cut link returns, s."""


def fault_scenario(scenario: str, seed: int, params: Mapping[str, Any]):
    """The scenario of one run: ``scenario`` with the fault of ``params["method"]`` and the
    dotted keys of ``params``, on map ``seed`` (or a replacement seed with a passage)."""
    from chainscout.simulation.mission import build_true_map
    from chainscout.simulation.scenario import resolve_scenario, scenario_from_dict
    from chainscout.simulation.sweep import apply_overrides

    method = params.get("method", "none")
    if method not in FAULT_SETTINGS:
        raise ConfigError(
            f"faults method must be one of {', '.join(FAULT_SETTINGS)}, got {method!r}"
        )
    robot, at = FAULT_SETTINGS[method]
    base = resolve_scenario(scenario)
    robot = robot % base.team.n_robots
    dotted = {k: v for k, v in params.items() if k != "method"}
    data = apply_overrides(
        base.to_dict(), {"faults.kind": method, "faults.robot": robot, "faults.at": at, **dotted}
    )
    data["sim"]["seed"] = int(seed)
    last = None
    for k in range(MAP_SEED_TRIES):
        data["map"]["seed"] = int(seed) + k * MAP_SEED_STRIDE
        sc = scenario_from_dict(data, source=base.source)
        try:
            build_true_map(sc)
            return sc
        except ConfigError as e:
            last = e
    raise ConfigError(f"no usable map for seed {seed} in {MAP_SEED_TRIES} tries: {last}")


def run_faults(scenario: str, seed: int, params: Mapping[str, Any]) -> dict[str, Any]:
    """One run (a sweep runner). Returns the mission's status and contacts, whether the outputs
    were complete (the summary has every fault field), and per kind: ``links_restored`` and
    ``time_to_restore_s`` (robot-loss: from the loss to every chain link holding again),
    ``stale_during``, ``nees_back_s`` / ``nees_back_5s`` and ``fresh_back_s`` /
    ``fresh_back_5s`` (link-loss: the follower's estimate of the link flagged stale while cut;
    time after the return until its NEES is back in bound for a second, and until it is also
    fresh again), ``fallbacks`` (solver-failure)."""
    from chainscout.simulation.mission import Mission

    t0 = time.perf_counter()
    method = params.get("method", "none")
    sc = fault_scenario(scenario, seed, params)
    row: dict[str, Any] = {"method": method, "map_seed": int(sc.map.seed)}
    try:
        m = Mission(sc, record_frames=False)
        s = m.run()
    except Exception as e:  # a crash is a result of this experiment, with its error
        row.update(
            status="crash",
            crash=1,
            error=f"{type(e).__name__}: {e}",
            trace=traceback.format_exc()[-2000:],
            wall_s=time.perf_counter() - t0,
        )
        return row
    kinds = s["collisions_by_kind"]
    complete = all(k in s for k in ("faults", "chain_repairs", "stale_estimates", "fallbacks"))
    row.update(
        status=s["status"],
        crash=0,
        reached=s["status"] == "reached",
        outputs_complete=complete,
        contacts_active=int(s["contacts_active"]),
        contacts_passive=int(s["contacts_passive"]),
        collisions_static=int(kinds["static"]),
        sim_time_s=float(s["sim_time_s"]),
        monitors=len(s["monitors"]),
        los_link_fraction=s["los_link_fraction"],
        fallbacks=int(s["fallbacks"]),
        stale_episodes=int(s["stale_estimates"]["episodes"]),
        wall_s=time.perf_counter() - t0,
    )
    ev = s["faults"][0] if s["faults"] else {}
    row["fault_begun"] = ev.get("begun_s") is not None
    if method == "robot-loss":
        rep = ev.get("repair") or {}
        t = rep.get("time_to_repair_s")
        row.update(
            links_restored=t is not None,
            time_to_restore_s=t,
            noticed_after_s=None
            if ev.get("noticed_s") is None or ev.get("begun_s") is None
            else ev["noticed_s"] - ev["begun_s"],
            repair_note=rep.get("note"),
        )
    if method == "link-loss":
        back, fresh = ev.get("nees_back_s"), ev.get("fresh_back_s")
        row.update(
            link_returned=ev.get("ended_s") is not None,
            stale_during=ev.get("stale_during"),
            nees_back_s=back,
            nees_back_5s=back is not None and back <= NEES_WINDOW,
            fresh_back_s=fresh,
            fresh_back_5s=fresh is not None and fresh <= NEES_WINDOW,
            backlog_replayed=int(ev.get("backlog_replayed", 0)),
        )
    if method == "lidar-dropout":
        row.update(
            beams_missing=ev.get("beams_missing", 0), ranges_nan_inf=ev.get("ranges_nan_inf", 0)
        )
    return row


def faults_findings(rows) -> str:
    """The table of the targets per fault kind (the lidar-dropout goal status is compared with
    the ``none`` run of the same seed)."""
    by: dict[str, list] = {}
    for r in rows:
        by.setdefault(str(r.get("variant.method", r.get("method"))), []).append(r)
    base = {r["seed"]: r.get("status") for r in by.get("none", []) if "seed" in r}
    lines = [
        "| fault | runs | crashes | statuses | active contacts | target figures |",
        "|---|---|---|---|---|---|",
    ]
    for kind in FAULT_METHODS:
        rs = by.get(kind, [])
        if not rs:
            continue
        crashes = sum(int(r.get("crash", 0) or 0) for r in rs)
        statuses: dict[str, int] = {}
        for r in rs:
            statuses[str(r.get("status"))] = statuses.get(str(r.get("status")), 0) + 1
        active = sum(int(r.get("contacts_active") or 0) for r in rs)
        st = ", ".join(f"{k} {v}" for k, v in sorted(statuses.items()))
        lines.append(
            f"| {kind} | {len(rs)} | {crashes} | {st} | {active} | {_target(kind, rs, base)} |"
        )
    return "\n".join(lines)


def _frac(xs) -> str:
    xs = list(xs)
    return f"{sum(bool(x) for x in xs)}/{len(xs)}" if xs else "-"


def _median(xs) -> str:
    v = sorted(float(x) for x in xs if x not in (None, "") and math.isfinite(float(x)))
    if not v:
        return "-"
    k = len(v) // 2
    return f"{(v[k] if len(v) % 2 else (v[k - 1] + v[k]) / 2):.1f}"


def _target(kind: str, rs, base) -> str:
    ok = [r for r in rs if not r.get("crash")]
    if kind == "robot-loss":
        # the loss must have been noticed before the mission ended to be repairable
        begun = [r for r in ok if r.get("noticed_after_s") not in (None, "")]
        late = sum(1 for r in ok if r.get("fault_begun") and r not in begun)
        times = [r.get("time_to_restore_s") for r in begun]
        mx = max((float(t) for t in times if t not in (None, "")), default=None)
        return (
            f"links restored {_frac(r.get('links_restored') for r in begun)} of the runs that "
            f"lost a monitor and noticed it ({late} more lost it as the mission ended); time "
            f"to restore median {_median(times)} s, max {'-' if mx is None else f'{mx:.1f}'} s"
        )
    if kind == "link-loss":
        ret = [r for r in ok if r.get("link_returned")]
        return (
            f"stale during the cut {_frac(r.get('stale_during') for r in ok)}; NEES back in "
            f"bound within {NEES_WINDOW:.0f} s {_frac(r.get('nees_back_5s') for r in ret)} of "
            f"the runs whose link returned before the end "
            f"(median {_median(r.get('nees_back_s') for r in ret)} s); fresh again (a "
            f"detection accepted) and in bound within {NEES_WINDOW:.0f} s "
            f"{_frac(r.get('fresh_back_5s') for r in ret)}"
        )
    if kind == "lidar-dropout":
        same = [r.get("status") == base.get(r.get("seed")) for r in ok if r.get("seed") in base]
        return f"goal status as without the fault {_frac(same)}"
    if kind == "solver-failure":
        return f"fallbacks median {_median(r.get('fallbacks') for r in ok)} per run"
    return f"reached {_frac(r.get('reached') for r in ok)}"
