"""``chainscout plan``: one A* query on a map file, or every row of a MovingAI ``.scen`` file."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path as FsPath

EPILOG = """\
coordinates:
  .map  (MovingAI)        --start/--goal X Y are cell coordinates: x = column, y = row,
                          0-based from the top-left corner, as in .scen files
  .yaml (ROS map_server)  --start/--goal X Y are metres in the map frame (origin from the YAML)

examples:
  chainscout plan --map den312d.map --start 29 54 --goal 28 8 --png path.png
  chainscout plan --map office.yaml --start 1.5 2.0 --goal 12.0 7.5 --json
  chainscout plan --map den312d.map --scen den312d-even-1.scen --json
"""

TOLERANCE = 1e-6  # allowed |length - optimal| for a .scen row, cells


def register(sub) -> None:
    p = sub.add_parser(
        "plan",
        help="8-connected A* on a .map or .yaml map (one query, or a whole .scen file)",
        description="Plan an 8-connected, no-corner-cutting A* path on a map file.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--map", required=True, metavar="FILE", help="map file (.map or .yaml)")
    p.add_argument("--start", nargs=2, type=float, metavar=("X", "Y"), help="start point")
    p.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"), help="goal point")
    p.add_argument("--scen", metavar="FILE", help="MovingAI .scen file: run every row (.map only)")
    p.add_argument(
        "--unknown",
        choices=("blocked", "free", "penalised"),
        default="blocked",
        help="how unknown map cells are treated (default: blocked)",
    )
    p.add_argument(
        "--inflate",
        type=float,
        default=0.0,
        metavar="R",
        help="inflate obstacles by a robot radius R before planning (map units: m, or cells for .map)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--png", metavar="OUT", help="write a PNG of the map and the path")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from chainscout.core.mapio import load_map

    map_path = FsPath(args.map)
    suffix = map_path.suffix.lower()
    if args.scen is not None:
        if args.start is not None or args.goal is not None:
            raise ValueError(
                "--scen runs every scenario row; do not combine it with --start/--goal"
            )
        if suffix != ".map":
            raise ValueError("--scen needs a MovingAI .map file")
        if args.png:
            raise ValueError("--png draws one query; it cannot be combined with --scen")
    elif args.start is None or args.goal is None:
        raise ValueError("give --start X Y and --goal X Y, or --scen FILE")
    if not (args.inflate >= 0):
        raise ValueError(f"--inflate must be >= 0, got {args.inflate}")

    grid = load_map(map_path)
    if args.inflate > 0:
        grid = grid.inflate(args.inflate)
    if args.scen is not None:
        return _run_scen(grid, map_path, FsPath(args.scen), args)
    return _run_query(grid, map_path, suffix, args)


def _cell_arg(values, what: str) -> tuple[int, int]:
    x, y = values
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"--{what} X Y must be finite cell coordinates, got {x} {y}")
    if x != int(x) or y != int(y):
        raise ValueError(f"--{what} X Y must be integer cell coordinates for a .map, got {x} {y}")
    return int(y), int(x)  # MovingAI x = column, y = row


def _run_query(grid, map_path: FsPath, suffix: str, args) -> int:
    from chainscout.planning.astar import astar, astar_world, warm_up

    warm_up()
    kw = {"unknown": args.unknown}
    if suffix == ".map":
        start, goal = _cell_arg(args.start, "start"), _cell_arg(args.goal, "goal")
        path = astar(grid, start, goal, **kw)
    else:
        path = astar_world(grid, args.start, args.goal, **kw)
    if args.png:
        _draw(grid, path, args.png, movingai=suffix == ".map")
    if args.json:
        out = {
            "map": str(map_path),
            "start_cell": [int(v) for v in path.cells[0]],
            "goal_cell": [int(v) for v in path.cells[-1]],
            "length_cells": path.length_cells,
            "length_m": path.length_m,
            "n_cells": len(path),
            "expanded": path.expanded,
            "time_ms": path.time_s * 1e3,
            "cells": path.cells.tolist(),
            "points": [[round(float(x), 6), round(float(y), 6)] for x, y in path.points],
        }
        if args.png:
            out["png"] = args.png
        print(json.dumps(out))
    else:
        (r0, c0), (r1, c1) = path.cells[0], path.cells[-1]
        print(
            f"path (row {r0}, col {c0}) -> (row {r1}, col {c1}): {len(path)} cells, "
            f"length {path.length_cells:.6f} cells = {path.length_m:.3f} m, "
            f"{path.expanded} expanded, {path.time_s * 1e3:.3f} ms"
        )
        if args.png:
            print(f"wrote {args.png}")
    return 0


def _run_scen(grid, map_path: FsPath, scen_path: FsPath, args) -> int:
    import numpy as np

    from chainscout.core.errors import PlanningError
    from chainscout.core.mapio import load_movingai_scen
    from chainscout.planning.astar import astar, warm_up

    queries = load_movingai_scen(scen_path)
    if not queries:
        raise ValueError(f"{scen_path}: no scenario rows")
    for q in queries:
        if (q.width, q.height) != (grid.cols, grid.rows):
            raise ValueError(
                f"{scen_path}:{q.line}: scenario is for a {q.width}x{q.height} map, "
                f"but {map_path.name} is {grid.cols}x{grid.rows}"
            )
        for name, v, size in (
            ("start_x", q.start_x, q.width),
            ("start_y", q.start_y, q.height),
            ("goal_x", q.goal_x, q.width),
            ("goal_y", q.goal_y, q.height),
        ):
            if not 0 <= v < size:
                raise ValueError(
                    f"{scen_path}:{q.line}: {name} {v} is outside the {q.width}x{q.height} map"
                )
    warm_up()
    times = np.empty(len(queries))
    mismatches: list[dict] = []
    max_err = 0.0
    t_all = time.perf_counter()
    for i, q in enumerate(queries):
        t0 = time.perf_counter()
        try:
            path = astar(grid, q.start_cell, q.goal_cell, unknown=args.unknown)
            length = path.length_cells
            err = abs(length - q.optimal_length)
            failure = None
        except PlanningError as e:
            length, err, failure = None, None, f"{type(e).__name__}: {e}"
        times[i] = time.perf_counter() - t0
        if err is not None:
            max_err = max(max_err, err)
        if err is None or err > TOLERANCE:
            row = {"line": q.line, "optimal": q.optimal_length, "length": length}
            if failure:
                row["error"] = failure
            mismatches.append(row)
    total = time.perf_counter() - t_all
    out = {
        "map": str(map_path),
        "scen": str(scen_path),
        "queries": len(queries),
        "mismatches": len(mismatches),
        "max_abs_error": max_err,
        "median_ms": float(np.median(times) * 1e3),
        "total_s": total,
    }
    if mismatches:
        out["mismatched_rows"] = mismatches[:20]
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{scen_path.name}: {out['queries']} queries, {out['mismatches']} mismatches "
            f"(tolerance {TOLERANCE:g}), max |error| {max_err:.3g}, "
            f"median {out['median_ms']:.3f} ms, total {total:.3f} s"
        )
        for m in mismatches[:20]:
            print(
                f"  line {m['line']}: optimal {m['optimal']}, got {m['length']} {m.get('error', '')}"
            )
    return 0 if not mismatches else 1


def _draw(grid, path, out: str, movingai: bool) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from chainscout.core.atomic import atomic_savefig

    img = np.full(grid.shape, 1.0)
    img[grid.unknown_mask] = 0.6
    img[grid.occupied_mask] = 0.0
    ox, oy, _ = grid.origin
    extent = (ox, ox + grid.width_m, oy, oy + grid.height_m)
    fig, ax = plt.subplots(figsize=(6, 6 * grid.rows / max(grid.cols, 1) + 0.3), dpi=120)
    try:
        ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent)
        pts = path.points
        ax.plot(pts[:, 0], pts[:, 1], "-", color="tab:red", lw=1.5, label="A* path")
        ax.plot(*pts[0], "o", color="tab:green", ms=6, label="start")
        ax.plot(*pts[-1], "*", color="tab:blue", ms=10, label="goal")
        if movingai:
            ax.invert_yaxis()  # show the map the way the file is written (row 0 at the top)
            ax.set_xlabel("x (column)")
            ax.set_ylabel("y (row)")
        else:
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
        ax.set_title(f"length {path.length_m:.2f} m, {path.expanded} expanded")
        ax.legend(loc="upper right", fontsize=7)
        fig.tight_layout()
        atomic_savefig(fig, out)
    finally:
        plt.close(fig)
