"""Seeded random maps built from rectangular blocks and thin walls, with a connected start and goal.

Obstacles are axis-aligned rectangles (square-ish blocks and long walls one or two cells thick)
dropped at random until the requested obstacle coverage is reached, so the free space is made of
rooms and corridors rather than salt noise. The start sits near the lower-left corner (cell
``(0, 0)``) and the goal near the opposite corner, both in the largest free region of the map
inflated by the robot radius. Connectivity comes from 4-connected labelling, which is exactly
reachability under 8-connected moves without corner cutting (every allowed diagonal can be replaced
by its two free orthogonal steps), so it needs no planner. When several draws fail, a corridor is
carved between the two corners.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from chainscout.core.grid import OccupancyGrid

__all__ = ["GeneratedMap", "paper_map_150", "paper_map_300", "random_block_map"]

COVERAGE_TOLERANCE = 0.02  # achieved coverage stays within +-2 % (absolute) of the target


@dataclass(frozen=True, eq=False)
class GeneratedMap:
    """A generated map and its query.

    Attributes
    ----------
    grid : OccupancyGrid
        Free / occupied cells (no unknown), ``resolution`` m/cell.
    start_cell, goal_cell : tuple of int
        ``(row, col)``; free and connected in ``grid`` inflated by ``robot_radius``.
    seed : int
        Seed of the ``numpy.random.Generator`` that built the map.
    coverage : float
        Fraction of occupied cells actually achieved, in [0, 1].
    target_coverage : float
        The requested fraction.
    robot_radius : float
        Radius used for the connectivity check, m.
    carved : bool
        True when a corridor had to be carved to connect start and goal.
    """

    grid: OccupancyGrid
    start_cell: tuple[int, int]
    goal_cell: tuple[int, int]
    seed: int
    coverage: float
    target_coverage: float
    robot_radius: float
    carved: bool = False

    @property
    def start_xy(self) -> np.ndarray:
        """Start cell centre ``(x, y)``, m."""
        return self.grid.cell_to_world(self.start_cell)

    @property
    def goal_xy(self) -> np.ndarray:
        """Goal cell centre ``(x, y)``, m."""
        return self.grid.cell_to_world(self.goal_cell)


def paper_map_300(seed: int, **kw) -> GeneratedMap:
    """The 300 x 300 map with 25 % obstacle coverage (0.1 m/cell unless overridden)."""
    return random_block_map(300, 300, 0.25, seed, **kw)


def paper_map_150(seed: int, **kw) -> GeneratedMap:
    """The 150 x 150 map with 45 % obstacle coverage (0.1 m/cell unless overridden)."""
    return random_block_map(150, 150, 0.45, seed, **kw)


def random_block_map(
    rows: int,
    cols: int,
    coverage: float,
    seed: int,
    resolution: float = 0.1,
    *,
    robot_radius: float = 0.0,
    min_block: int | None = None,
    max_block: int | None = None,
    wall_fraction: float = 0.3,
    min_separation: float = 0.5,
    max_attempts: int = 20,
    origin=(0.0, 0.0, 0.0),
) -> GeneratedMap:
    """A seeded map of rectangular blocks and walls with a connected start and goal.

    Parameters
    ----------
    rows, cols : int
        Grid size, cells (>= 8 each).
    coverage : float
        Target fraction of occupied cells, in [0, 0.7].
    seed : int
        Seed (>= 0); the same seed and arguments give the same map, bit for bit.
    resolution : float
        Cell size, m/cell.
    robot_radius : float
        The start-goal connection must survive inflating obstacles by this radius, m.
    min_block, max_block : int, optional
        Block side range, cells; default about 2 % and 8 % of the shorter side (at least 2 and 4).
    wall_fraction : float
        Probability that a rectangle is a wall (1-2 cells thick, 1-3 ``max_block`` long).
    min_separation : float
        Start and goal are at least this fraction of the corner-to-corner cell distance apart,
        in [0, 1] (1 forces the two corner cells).
    max_attempts : int
        Independent draws tried before carving a corridor (>= 1).
    origin : tuple of float
        Grid origin ``(x, y[, yaw])``, m and rad.
    """
    rows, cols, seed = _int("rows", rows, 8), _int("cols", cols, 8), _int("seed", seed, 0)
    if not (np.isfinite(coverage) and 0.0 <= coverage <= 0.7):
        raise ValueError(f"coverage must be in [0, 0.7], got {coverage!r}")
    if not (np.isfinite(robot_radius) and robot_radius >= 0):
        raise ValueError(f"robot_radius must be >= 0 m, got {robot_radius!r}")
    if not (0.0 <= wall_fraction <= 1.0):
        raise ValueError(f"wall_fraction must be in [0, 1], got {wall_fraction!r}")
    if not (0.0 <= min_separation <= 1.0):
        raise ValueError(f"min_separation must be in [0, 1], got {min_separation!r}")
    max_attempts = _int("max_attempts", max_attempts, 1)
    short = min(rows, cols)
    lo = _int("min_block", min_block, 1) if min_block is not None else max(2, round(0.02 * short))
    hi = _int("max_block", max_block, 1) if max_block is not None else max(4, round(0.08 * short))
    if lo > hi or hi > short:
        raise ValueError(f"need 1 <= min_block <= max_block <= {short}, got {lo}, {hi}")
    # A proto-grid validates resolution and origin once, and gives the inflation geometry.
    proto = OccupancyGrid(np.zeros((1, 1), np.int8), resolution, origin)
    rng = np.random.default_rng(seed)
    target = int(round(coverage * rows * cols))
    slack = int(math.floor(0.005 * rows * cols))  # overshoot allowed per rectangle
    min_sep = min_separation * math.hypot(rows - 1, cols - 1)

    occ = np.zeros((rows, cols), bool)
    for _ in range(max_attempts):
        occ = _fill(rng, rows, cols, target, slack, lo, hi, wall_fraction, None)
        pair = _pick_pair(occ, robot_radius / proto.resolution, min_sep)
        if pair is not None:
            return _finish(occ, pair, seed, coverage, robot_radius, proto, carved=False)

    # Fallback: keep a corridor clear from corner to corner and refill around it.
    keep = _corridor(rng, rows, cols, robot_radius / proto.resolution)
    occ = _fill(rng, rows, cols, target, slack, lo, hi, wall_fraction, keep)
    pair = _pick_pair(occ, robot_radius / proto.resolution, min_sep, anchor=(0, 0))
    if pair is None:  # the corridor guarantees a pair; this only trips on a broken invariant
        raise RuntimeError("random_block_map: carved corridor failed to connect start and goal")
    return _finish(occ, pair, seed, coverage, robot_radius, proto, carved=True)


# ------------------------------------------------------------------------------------------------


def _int(name: str, v, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {v!r}")
    return int(v)


def _fill(rng, rows, cols, target, slack, lo, hi, wall_fraction, keep) -> np.ndarray:
    """Drop rectangles until ``target`` cells are occupied (overshoot <= ``slack``)."""
    occ = np.zeros((rows, cols), bool)
    count = 0
    guard = 0
    max_tries = 50 * (target // max(lo * lo, 1) + 10)
    while count < target and guard < max_tries:
        guard += 1
        if rng.random() < wall_fraction:
            length = int(rng.integers(hi, 3 * hi + 1))
            thick = int(rng.integers(1, 3))
            h, w = (length, thick) if rng.random() < 0.5 else (thick, length)
        else:
            h, w = int(rng.integers(lo, hi + 1)), int(rng.integers(lo, hi + 1))
        h, w = min(h, rows), min(w, cols)
        r = int(rng.integers(0, rows - h + 1))
        c = int(rng.integers(0, cols - w + 1))
        while h > 0:
            patch = occ[r : r + h, c : c + w]
            blocked = keep[r : r + h, c : c + w] if keep is not None else None
            add = ~patch if blocked is None else (~patch & ~blocked)
            n_new = int(add.sum())
            if count + n_new <= target + slack:
                patch |= add
                count += n_new
                break
            h -= 1  # trim the last rectangle so coverage lands on target
    return occ


def _pick_pair(occ: np.ndarray, radius_cells: float, min_sep: float, anchor=None):
    """Start near cell (0, 0) and goal near the far corner, in one inflated free region.

    The region is the largest one, or the one holding ``anchor`` when given.
    """
    rows, cols = occ.shape
    free = ~occ
    if radius_cells > 0 and occ.any():
        free = ndimage.distance_transform_edt(free) > radius_cells + 1e-9
    # 4-connected components = reachability under 8-connected moves with no corner cutting
    labels, n = ndimage.label(free)
    if n == 0:
        return None
    if anchor is not None:
        pick = int(labels[anchor])
        if pick == 0:
            return None
    else:
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        pick = int(np.argmax(sizes))
    region = labels == pick
    rr, cc = np.nonzero(region)
    s = int(np.argmin(rr.astype(np.int64) ** 2 + cc.astype(np.int64) ** 2))
    g = int(
        np.argmin((rows - 1 - rr).astype(np.int64) ** 2 + (cols - 1 - cc).astype(np.int64) ** 2)
    )
    start, goal = (int(rr[s]), int(cc[s])), (int(rr[g]), int(cc[g]))
    if math.hypot(start[0] - goal[0], start[1] - goal[1]) < min_sep:
        return None
    return start, goal, free


def _corridor(rng, rows, cols, radius_cells: float) -> np.ndarray:
    """A random monotone staircase from (0, 0) to (rows-1, cols-1), widened to clear the radius."""
    keep = np.zeros((rows, cols), bool)
    r = c = 0
    keep[0, 0] = True
    seg = max(2, min(rows, cols) // 6)
    while r < rows - 1 or c < cols - 1:
        step = int(rng.integers(1, seg + 1))
        if c >= cols - 1 or (r < rows - 1 and rng.random() < 0.5):
            r2 = min(rows - 1, r + step)
            keep[r : r2 + 1, c] = True
            r = r2
        else:
            c2 = min(cols - 1, c + step)
            keep[r, c : c2 + 1] = True
            c = c2
    half = int(math.floor(radius_cells + 1e-9))
    if half > 0:
        keep = ndimage.binary_dilation(keep, np.ones((2 * half + 1, 2 * half + 1), bool))
    return keep


def _finish(occ, pair, seed, coverage, robot_radius, proto, carved) -> GeneratedMap:
    start, goal, _ = pair
    grid = OccupancyGrid.from_occupied(occ, proto.resolution, proto.origin)
    return GeneratedMap(
        grid=grid,
        start_cell=start,
        goal_cell=goal,
        seed=seed,
        coverage=float(occ.mean()),
        target_coverage=float(coverage),
        robot_radius=float(robot_radius),
        carved=carved,
    )
