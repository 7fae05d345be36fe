"""A* speed and path quality: chainscout's exact octile A* against pyastar2d on the same queries.

Cases: the seeded 300x300 maps with 25 % block coverage and the 150x150 maps with 45 % (start and
goal from the generator), and the MovingAI maps' scenario rows. Both planners are timed in the same
process through their public Python calls, after an untimed warm-up (numba's compiled kernel is
loaded from its on-disk cache before any timing). pyastar2d is given float32 weights with ``inf`` on
obstacles and ``allow_diagonal=True``; it costs a diagonal like a straight step and lets paths cut
corners, so its lengths are measured here in octile units and checked for corner cuts.

Case ``explore300_cov25``: the exploratory A* with the goal known, closed loop with the simulated
LiDAR on the E1 maps (``chainscout experiment astar``), against full-map A* in the same process;
both planning times are divided by the same length, the map's optimal one (E1's same-length
normalisation), and the difference is the explorer's overhead per 100 m.
"""

from __future__ import annotations

import math

SQ2 = math.sqrt(2.0)


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="a tiny run (seconds)")
    parser.add_argument("--seeds", type=int, default=8, help="generator seeds per map size")
    parser.add_argument("--repeats", type=int, default=7, help="timed calls per query")
    parser.add_argument(
        "--scen-rows", type=int, default=200, help="scenario rows per MovingAI map (0 = all)"
    )
    parser.add_argument(
        "--explore-maps", type=int, default=4, help="E1 maps (seeds 0..N-1) for explore300_cov25"
    )


def run(args) -> list[dict]:
    import numpy as np
    import pyastar2d

    from chainscout.core.generators import paper_map_150, paper_map_300
    from chainscout.planning.astar import astar, warm_up
    from chainscout.simulation.benchmarking import result, time_calls

    quick = getattr(args, "quick", False)
    seeds = 2 if quick else max(1, int(getattr(args, "seeds", 8)))
    repeats = 3 if quick else max(1, int(getattr(args, "repeats", 7)))
    scen_rows = 15 if quick else int(getattr(args, "scen_rows", 200))

    warm_up()
    rows: list[dict] = []
    ratios: list[float] = []

    def weights_of(grid):
        return np.where(grid.occupied_mask, np.inf, 1.0).astype(np.float32)

    def peer_path(w, s, g):
        return pyastar2d.astar_path(w, s, g, allow_diagonal=True)

    def case_rows(case, queries):
        """queries: list of (grid, weights, start, goal, optimal or None)."""
        ours_t, theirs_t, ours_len, theirs_len, expanded = [], [], [], [], []
        ours_opt = theirs_opt = n_opt = cuts = 0
        for grid, w, s, g, optimal in queries:
            p = astar(grid, s, g)
            q = peer_path(w, s, g)
            ours_t.append(np.median(time_calls(lambda: astar(grid, s, g), repeats, 1)))  # noqa: B023
            theirs_t.append(np.median(time_calls(lambda: peer_path(w, s, g), repeats, 1)))  # noqa: B023
            ours_len.append(p.length_cells)
            expanded.append(p.expanded)
            lq, cut = _octile_length(q, grid.occupied_mask)
            theirs_len.append(lq)
            cuts += cut
            if optimal is not None:
                n_opt += 1
                ours_opt += abs(p.length_cells - optimal) <= 1e-6
                theirs_opt += abs(lq - optimal) <= 1e-6
        ours_ms = float(np.median(ours_t) * 1e3)
        theirs_ms = float(np.median(theirs_t) * 1e3)
        ratios.append(ours_ms / theirs_ms)
        extra = {"queries": len(queries), "repeats": repeats}
        rows.append(result(case, "time_ms_median", ours_ms, "ms", "pyastar2d", theirs_ms, **extra))
        rows.append(
            result(
                case,
                "path_length_cells_mean",
                float(np.mean(ours_len)),
                "cells",
                "pyastar2d",
                float(np.mean(theirs_len)),
            )
        )
        if n_opt:
            rows.append(
                result(
                    case,
                    "optimal_fraction",
                    ours_opt / n_opt,
                    "fraction",
                    "pyastar2d",
                    theirs_opt / n_opt,
                )
            )
        rows.append(result(case, "expanded_median", float(np.median(expanded)), "cells"))
        rows.append(result(case, "peer_corner_cut_paths", cuts, "paths", queries=len(queries)))

    for case, make in (("grid300_cov25", paper_map_300), ("grid150_cov45", paper_map_150)):
        queries = []
        for seed in range(seeds):
            m = make(seed)
            queries.append((m.grid, weights_of(m.grid), m.start_cell, m.goal_cell, None))
        case_rows(case, queries)

    from chainscout.simulation.scenario import data_dir

    data = data_dir() / "movingai"
    if data.is_dir():
        from chainscout.core.mapio import load_movingai_map, load_movingai_scen

        for folder in sorted(p for p in data.iterdir() if p.is_dir()):
            maps = sorted(folder.glob("*.map"))
            scens = sorted(folder.glob("*.scen"))
            if not maps or not scens:
                continue
            grid = load_movingai_map(maps[0])
            w = weights_of(grid)
            qs = [q for scen in scens for q in load_movingai_scen(scen)]
            if scen_rows > 0 and len(qs) > scen_rows:
                pick = np.linspace(0, len(qs) - 1, scen_rows).round().astype(int)
                qs = [qs[i] for i in pick]
            case_rows(
                f"movingai_{folder.name}",
                [(grid, w, q.start_cell, q.goal_cell, q.optimal_length) for q in qs],
            )

    rows.extend(_explore_rows(quick, max(1, int(getattr(args, "explore_maps", 4)))))

    geo = float(np.exp(np.mean(np.log(ratios))))
    rows.append(result("all", "time_ratio_geomean", geo, "ours/pyastar2d", cases=len(ratios)))
    rows.append(result("all", "time_ratio_max", float(max(ratios)), "ours/pyastar2d"))
    return rows


def _explore_rows(quick: bool, maps: int) -> list[dict]:
    """Exploratory A* (goal known) against full-map A*, per 100 m of the optimal length."""
    from chainscout.simulation.astar_experiment import AstarExperimentParams, run_astar_experiment
    from chainscout.simulation.benchmarking import result

    small = {"rows": 60, "cols": 60, "range": 4.0, "beams": 90} if quick else {}
    rep = run_astar_experiment(
        AstarExperimentParams(
            maps=1 if quick else maps, seed=0, methods="full_astar,explore_known", **small
        )
    )
    s = rep["summary"]
    ours, full = s["explore_known"], s["full_astar"]
    extra = {"maps": ours["runs"], "optimal_m": ours["optimal_m"]}
    case = f"explore{rep['config']['rows']}_cov25"  # explore60_cov25 in quick mode
    return [
        result(
            case,
            "planning_per_100m_optimal_s",
            ours["planning_time_per_100m_optimal_s"],
            "s",
            "full_astar",
            full["planning_time_per_100m_optimal_s"],
            **extra,
        ),
        result(
            case,
            "overhead_per_100m_optimal_s",
            ours["overhead_per_100m_optimal_s"],
            "s",
            **extra,
        ),
        result(case, "replans_per_100m", ours["replans_per_100m"], "per 100 m driven"),
    ]


def _octile_length(path, occupied) -> tuple[float, int]:
    """Octile length of a ``(K, 2)`` cell path and 1 if it cuts an obstacle corner, else 0."""
    import numpy as np

    if path is None or len(path) < 2:
        return (math.inf if path is None else 0.0), 0
    d = np.abs(np.diff(path, axis=0))
    diag = (d[:, 0] == 1) & (d[:, 1] == 1)
    a, b = path[:-1][diag], path[1:][diag]
    cut = bool((occupied[a[:, 0], b[:, 1]] | occupied[b[:, 0], a[:, 1]]).any())
    return float((~diag).sum() + SQ2 * diag.sum()), int(cut)
