"""Coverage of the monitors: which cells of the TRUE map at least one monitor sees.

Coverage is the number of reachable free cells seen by at least one monitor (ray-cast
visibility, :func:`core.raycast.visible_cells`) over the number of reachable free cells. Reachable
means 4-connected through free cells to a start cell (the deployment entrance, or the first
monitor), found by flood fill (:func:`scipy.ndimage.label`): free pockets sealed off by walls are
not area a team could watch and do not count against it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from chainscout.core.atomic import atomic_savefig
from chainscout.core.errors import OutsideMap
from chainscout.core.grid import OccupancyGrid
from chainscout.core.raycast import visible_cells


@dataclass(frozen=True, eq=False)
class CoverageResult:
    """Output of :func:`coverage`.

    Attributes
    ----------
    fraction : float
        Seen reachable free cells over reachable free cells, in [0, 1].
    seen : numpy.ndarray
        ``(H, W)`` bool, cells seen by at least one monitor (free cells crossed and walls hit).
    reachable : numpy.ndarray
        ``(H, W)`` bool, free cells connected to the start cell.
    per_monitor : numpy.ndarray
        ``(K,)`` reachable free cells each monitor sees on its own.
    n_seen : int
        Reachable free cells seen.
    n_reachable : int
        Reachable free cells.
    area_seen_m2 : float
        ``n_seen`` times the cell area, m^2.
    """

    fraction: float
    seen: np.ndarray
    reachable: np.ndarray
    per_monitor: np.ndarray
    n_seen: int
    n_reachable: int
    area_seen_m2: float

    def summary(self) -> dict:
        """JSON-ready scalars (fraction, counts, area in m^2)."""
        return {
            "coverage": self.fraction,
            "reachable_free_cells": self.n_reachable,
            "seen_free_cells": self.n_seen,
            "area_seen_m2": self.area_seen_m2,
            "per_monitor_cells": [int(v) for v in self.per_monitor],
        }


def reachable_free(grid: OccupancyGrid, start_xy) -> np.ndarray:
    """``(H, W)`` bool: free cells 4-connected to the cell holding ``start_xy`` (m).

    Raises
    ------
    ValueError
        ``start_xy`` is not finite.
    OutsideMap
        ``start_xy`` lies outside the grid or on a cell that is not free.
    """
    p = np.asarray(start_xy, dtype=float).reshape(2)
    text = f"({p[0]:.3f}, {p[1]:.3f})"
    if not np.isfinite(p).all():
        raise ValueError(f"coverage start {text} m must be finite")
    cell = grid.world_to_cell(p)
    if not grid.in_bounds(cell):
        raise OutsideMap(f"coverage start {text} m is outside the map")
    free = grid.free_mask
    r, c = int(cell[0]), int(cell[1])
    if not free[r, c]:
        raise OutsideMap(f"coverage start {text} m is not on a free cell")
    labels, _ = ndimage.label(free)
    return labels == labels[r, c]


def visibility_map(
    grid: OccupancyGrid,
    monitors,
    max_range: float,
    fov: float = 2 * np.pi,
    n_beams: int | None = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Union of the cells seen by each monitor, and each monitor's own mask.

    Parameters
    ----------
    grid : OccupancyGrid
        The TRUE map (unknown cells block like walls: nothing is known to lie behind them).
    monitors : array_like
        ``(K, 2)`` positions or ``(K, 3)`` poses ``[x, y, theta]`` of the monitors, m and rad; the
        heading matters only when ``fov < 2 pi``.
    max_range : float
        Sensor range, m.
    fov : float
        Field of view, rad.
    n_beams : int, optional
        Beams per monitor; default dense enough to reach every cell in range.
    """
    m = np.asarray(monitors, dtype=float)
    m = m.reshape(-1, m.shape[-1]) if m.size else np.zeros((0, 3))
    if m.shape[1] not in (2, 3):
        raise ValueError(f"monitors must be (K, 2) or (K, 3), got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError("monitor poses must be finite")
    blocked = grid.occupied_mask | grid.unknown_mask
    masks = []
    for row in m:
        heading = float(row[2]) if len(row) == 3 else 0.0
        masks.append(
            visible_cells(
                blocked, grid.resolution, grid.origin, row[:2], max_range, fov, heading, n_beams
            )
        )
    seen = np.logical_or.reduce(masks) if masks else np.zeros(grid.shape, dtype=bool)
    return seen, masks


def coverage(
    grid: OccupancyGrid,
    monitors,
    max_range: float,
    start_xy=None,
    fov: float = 2 * np.pi,
    n_beams: int | None = None,
) -> CoverageResult:
    """Fraction of the reachable free area of the TRUE map that the monitors see.

    Parameters
    ----------
    grid : OccupancyGrid
        The true map.
    monitors : array_like
        ``(K, 2)`` or ``(K, 3)`` monitor positions / poses, m and rad (K may be 0).
    max_range : float
        Sensor range, m.
    start_xy : array_like, optional
        Where the reachable area is flooded from, m; default the first monitor.
    fov, n_beams
        As in :func:`visibility_map`.

    Raises
    ------
    ValueError
        No monitor and no ``start_xy``.
    OutsideMap
        The start lies outside the map or on a cell that is not free.
    """
    m = np.asarray(monitors, dtype=float)
    if start_xy is None:
        if m.size == 0:
            raise ValueError("coverage needs a start_xy when there are no monitors")
        start_xy = m.reshape(-1, m.shape[-1])[0, :2]
    reach = reachable_free(grid, start_xy)
    seen, masks = visibility_map(grid, m, max_range, fov, n_beams)
    n_reach = int(reach.sum())
    n_seen = int((seen & reach).sum())
    per = np.array([int((mk & reach).sum()) for mk in masks], dtype=np.int64)
    return CoverageResult(
        fraction=n_seen / n_reach if n_reach else 0.0,
        seen=seen,
        reachable=reach,
        per_monitor=per,
        n_seen=n_seen,
        n_reachable=n_reach,
        area_seen_m2=n_seen * grid.resolution**2,
    )


class CoverageTracker:
    """Coverage of a map by a changing set of monitors, kept incrementally.

    Each monitor's visible cells (:func:`core.raycast.visible_cells`, as :func:`visibility_map`)
    are cast once per place it stands at and cached under the key the caller gives it (e.g. the
    robot and its rounded pose); :meth:`fraction` unions the views of the keys it is given.

    Parameters
    ----------
    grid : OccupancyGrid
        The map seen (unknown cells block like walls).
    max_range : float
        Sensor range, m.
    fov : float
        Field of view, rad.
    """

    def __init__(self, grid: OccupancyGrid, max_range: float, fov: float = 2 * np.pi):
        self.grid = grid
        self.max_range = float(max_range)
        self.fov = float(fov)
        self._blocked = grid.occupied_mask | grid.unknown_mask
        self._views: dict = {}

    def view(self, key, pose) -> np.ndarray:
        """Flat indices of the cells a monitor at ``pose`` (``[x, y(, theta)]``, m, rad) sees."""
        if key not in self._views:
            p = np.asarray(pose, dtype=float).ravel()
            g = self.grid
            mask = visible_cells(
                self._blocked,
                g.resolution,
                g.origin,
                p[:2],
                self.max_range,
                self.fov,
                float(p[2]) if len(p) > 2 else 0.0,
            )
            self._views[key] = np.flatnonzero(mask)
        return self._views[key]

    def seen(self, items) -> np.ndarray:
        """``(H * W,)`` bool: cells seen by the monitors ``items`` (pairs ``(key, pose)``)."""
        out = np.zeros(self.grid.rows * self.grid.cols, dtype=bool)
        for key, pose in items:
            out[self.view(key, pose)] = True
        return out

    def fraction(self, items, area: np.ndarray) -> float:
        """Fraction of the cells of ``area`` (``(H, W)`` bool) seen by the monitors ``items``."""
        a = np.asarray(area, dtype=bool).ravel()
        n = int(a.sum())
        return float(np.count_nonzero(self.seen(items) & a) / n) if n else 0.0


def write_coverage_png(path, grid: OccupancyGrid, result: CoverageResult, monitors=None) -> Path:
    """PNG of the map: walls black, seen reachable cells green, unseen reachable cells red."""
    # a bare Figure renders with Agg without touching pyplot's global backend
    from matplotlib.figure import Figure

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img = np.ones((*grid.shape, 3))
    img[grid.occupied_mask] = (0.0, 0.0, 0.0)
    img[grid.unknown_mask] = (0.6, 0.6, 0.6)
    img[result.reachable & result.seen] = (0.55, 0.85, 0.55)
    img[result.reachable & ~result.seen] = (0.95, 0.55, 0.55)
    ox, oy, _ = grid.origin
    extent = (ox, ox + grid.width_m, oy, oy + grid.height_m)
    fig = Figure(figsize=(7, 7 * grid.rows / max(grid.cols, 1) + 0.5))
    ax = fig.subplots()
    ax.imshow(img, origin="lower", extent=extent, interpolation="nearest")
    if monitors is not None and np.size(monitors):
        m = np.asarray(monitors, dtype=float).reshape(-1, np.shape(monitors)[-1])
        ax.plot(m[:, 0], m[:, 1], "b^", ms=8, label="monitors")
        ax.legend(loc="upper right")
    ax.set_title(f"coverage {100 * result.fraction:.1f} % of the reachable free area")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    return atomic_savefig(fig, path, dpi=110)
