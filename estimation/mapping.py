"""Log-odds occupancy mapping from planar scans; one map can take scans from many robots.

Each scan is inserted at its own ``pose`` (true or estimated): every cell a beam crosses before its
end point gets ``l_free`` once per scan, the cell of each return gets ``l_occ`` once per scan (a
return wins over a crossing in the same scan), and the sum is clamped to ``[l_min, l_max]``.
Beams without a return clear cells up to ``max_range``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.core.raycast import ray_cells, to_grid_units
from chainscout.core.types import LidarScan

NAN_POLICIES = ("mask", "raise")


@dataclass(frozen=True)
class MappingParams:
    """Log-odds sensor model and thresholds (all dimensionless log-odds).

    Attributes
    ----------
    l_occ : float
        Increment for a cell holding a return (> 0).
    l_free : float
        Increment for a cell crossed by a beam (< 0).
    l_min, l_max : float
        Clamp bounds, ``l_min < 0 < l_max``.
    occ_threshold : float
        Cells above it read occupied (> 0).
    free_threshold : float
        Cells below it read free (< 0).
    nan_policy : {"mask", "raise"}
        NaN ranges are dropped beams (``mask``) or a ``ValueError`` (``raise``).
    clear_no_return : bool
        Beams without a return clear cells up to their range (True) or are ignored (False, for
        sensors whose dropouts would otherwise erase walls).
    hit_offset : float
        Distance a return is carried on along its beam before its cell is marked occupied, m
        (>= 0), stopping early at a cell already held occupied. A return on a wall surface with
        range noise falls short of the wall cell about half the time, which thickens walls by a
        cell and closes narrow passages; :meth:`for_range_noise` picks a value from the noise.
    """

    l_occ: float = 0.85
    l_free: float = -0.4
    l_min: float = -2.0
    l_max: float = 3.5
    occ_threshold: float = 0.6
    free_threshold: float = -0.3
    nan_policy: str = "mask"
    clear_no_return: bool = True
    hit_offset: float = 0.0

    @classmethod
    def for_range_noise(cls, range_std: float, resolution: float, **kw) -> MappingParams:
        """Parameters whose :attr:`hit_offset` is three range deviations, at most half a cell.

        Three deviations put nearly every noisy wall return back inside its wall cell; more than
        half a cell would carry beams that graze a corner past it into free space.
        """
        if not (math.isfinite(range_std) and range_std >= 0):
            raise ValueError(f"range_std must be finite and >= 0, got {range_std!r}")
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be finite and > 0, got {resolution!r}")
        off = min(0.5 * resolution, 3.0 * range_std + 1e-3) if range_std > 0 else 0.0
        return cls(hit_offset=off, **kw)

    def __post_init__(self):
        for name in ("l_occ", "l_free", "l_min", "l_max", "occ_threshold", "free_threshold"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"MappingParams.{name} must be finite")
        if self.l_occ <= 0:
            raise ValueError(f"MappingParams.l_occ must be > 0, got {self.l_occ}")
        if self.l_free >= 0:
            raise ValueError(f"MappingParams.l_free must be < 0, got {self.l_free}")
        if not (self.l_min < 0 < self.l_max):
            raise ValueError("MappingParams.l_min < 0 < l_max is required")
        if not (self.l_min < self.free_threshold < 0):
            raise ValueError("MappingParams.free_threshold must lie in (l_min, 0)")
        if not (0 < self.occ_threshold < self.l_max):
            raise ValueError("MappingParams.occ_threshold must lie in (0, l_max)")
        if self.nan_policy not in NAN_POLICIES:
            raise ValueError(f"MappingParams.nan_policy must be one of {NAN_POLICIES}")
        if not (math.isfinite(self.hit_offset) and self.hit_offset >= 0):
            raise ValueError(
                f"MappingParams.hit_offset must be finite and >= 0, got {self.hit_offset}"
            )


@dataclass(frozen=True, eq=False)
class MapUpdate:
    """What one :meth:`OccupancyMapper.update` changed.

    Attributes
    ----------
    newly_occupied : numpy.ndarray
        ``(K, 2)`` cells ``(row, col)`` that read occupied now and did not before.
    newly_free : numpy.ndarray
        ``(K, 2)`` cells that read free now and did not before.
    newly_unknown : numpy.ndarray
        ``(K, 2)`` cells that drifted back to unknown.
    beams_used : int
        Beams inserted (NaN and zero-length beams are not).
    """

    newly_occupied: np.ndarray
    newly_free: np.ndarray
    newly_unknown: np.ndarray
    beams_used: int


@numba.njit(cache=True)
def _cell_class(v, occ_th, free_th):
    c = UNKNOWN
    if v > occ_th:
        c = OCCUPIED
    if v < free_th:
        c = FREE
    return c


@numba.njit(cache=True)
def _apply(flat, mark, free_idx, hit_idx, l_free, l_occ, l_min, l_max, occ_th, free_th):
    """One scan's log-odds update: every cell a return marks gains ``l_occ`` once, every other
    cell a beam crossed ``l_free`` once, then the touched cells are clipped to
    ``[l_min, l_max]``. Returns the cells whose class changed (ascending) and their new
    classes. ``mark`` is a zeroed scratch of ``flat``'s size and is left zeroed."""
    touched = np.empty(free_idx.shape[0] + hit_idx.shape[0], np.int64)
    n = 0
    for c in hit_idx:
        if mark[c] == 0:
            mark[c] = 2
            touched[n] = c
            n += 1
    for c in free_idx:
        if mark[c] == 0:
            mark[c] = 1
            touched[n] = c
            n += 1
    cells = np.sort(touched[:n])
    changed = np.empty(n, np.int64)
    classes = np.empty(n, np.int8)
    k = 0
    for c in cells:
        v = flat[c]
        before = _cell_class(v, occ_th, free_th)
        v = v + (l_occ if mark[c] == 2 else l_free)
        v = min(max(v, l_min), l_max)
        flat[c] = v
        mark[c] = 0
        after = _cell_class(v, occ_th, free_th)
        if after != before:
            changed[k] = c
            classes[k] = after
            k += 1
    return changed[:k], classes[:k]


class OccupancyMapper:
    """A log-odds grid with the geometry of ``like`` (resolution, origin, shape).

    Parameters
    ----------
    like : OccupancyGrid
        Geometry template; its cell values are ignored (the map starts unknown).
    params : MappingParams, optional
    """

    def __init__(self, like: OccupancyGrid, params: MappingParams | None = None):
        self.params = params or MappingParams()
        self.resolution = like.resolution
        self.origin = like.origin
        self.shape = like.shape
        self.log_odds = np.zeros(self.shape, dtype=np.float64)
        self._no_walls = np.zeros(self.shape, dtype=bool)
        self._mark = np.zeros(self.log_odds.size, dtype=np.int8)  # scratch of update()

    def _classes(self, lo: np.ndarray) -> np.ndarray:
        p = self.params
        out = np.full(lo.shape, UNKNOWN, dtype=np.int8)
        out[lo > p.occ_threshold] = OCCUPIED
        out[lo < p.free_threshold] = FREE
        return out

    def _hit_points(self, xy: np.ndarray, r: np.ndarray, ang: np.ndarray) -> np.ndarray:
        """Grid-unit points ``(K, 2)`` of the cells the returns mark.

        A return is carried on by ``hit_offset`` along its beam, but stops at the first cell on
        the way the map already holds occupied: a return near a wall corner would otherwise be
        carried through the wall cell into the free cell beside it.
        """
        d = np.column_stack([np.cos(ang), np.sin(ang)])
        base = r + 1e-6 * self.resolution
        off = self.params.hit_offset
        if off <= 0 or r.size == 0:
            return to_grid_units(xy + base[:, None] * d, self.origin, self.resolution)
        f = np.linspace(0.0, 1.0, 5)  # steps of at most an eighth of a cell
        pts = xy + (base[:, None] + off * f[None, :])[..., None] * d[:, None, :]
        g = to_grid_units(pts.reshape(-1, 2), self.origin, self.resolution).reshape(pts.shape)
        h, w = self.shape
        col = np.clip(np.floor(g[..., 0]).astype(np.int64), 0, w - 1)
        row = np.clip(np.floor(g[..., 1]).astype(np.int64), 0, h - 1)
        occ = self.log_odds[row, col] > self.params.occ_threshold
        k = np.where(occ.any(axis=1), np.argmax(occ, axis=1), f.size - 1)
        return g[np.arange(g.shape[0]), k]

    def update(self, scan: LidarScan) -> MapUpdate:
        """Insert one scan at ``scan.pose``. Returns the cells whose class changed."""
        p = self.params
        r = np.asarray(scan.ranges, dtype=float)
        bad = ~np.isfinite(r)
        if bad.any() and p.nan_policy == "raise":
            raise ValueError(f"scan has {int(bad.sum())} non-finite ranges (nan_policy='raise')")
        if (r[~bad] < 0).any():
            raise ValueError("scan has negative ranges")
        hits = np.asarray(scan.hits, dtype=bool) & ~bad & (r <= scan.max_range)
        use = ~bad & (r > 0)
        if not p.clear_no_return:
            use &= hits
        lens = np.where(use, np.minimum(r, scan.max_range), 0.0)
        pose = scan.pose
        ang = np.asarray(scan.angles, dtype=float) + pose.theta
        h, w = self.shape
        free_idx = ray_cells(self._no_walls, self.resolution, self.origin, pose.xy, ang, lens)
        g = self._hit_points(pose.xy, r[hits], ang[hits])
        col, row = np.floor(g[:, 0]).astype(np.int64), np.floor(g[:, 1]).astype(np.int64)
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        # a return exactly at a cell corner may come from either side cell: mark none of them
        fx, fy = g[:, 0] - np.rint(g[:, 0]), g[:, 1] - np.rint(g[:, 1])
        inside &= ~((np.abs(fx) < 1e-6) & (np.abs(fy) < 1e-6))
        hit_idx = row[inside] * w + col[inside]
        # each touched cell once, in index order, over the cells the scan touches only
        changed, cls = _apply(
            self.log_odds.reshape(-1),
            self._mark,
            np.asarray(free_idx, dtype=np.int64),
            np.asarray(hit_idx, dtype=np.int64),
            float(p.l_free),
            float(p.l_occ),
            float(p.l_min),
            float(p.l_max),
            float(p.occ_threshold),
            float(p.free_threshold),
        )
        no = changed[cls == OCCUPIED]
        nf = changed[cls == FREE]
        nu = changed[cls == UNKNOWN]
        return MapUpdate(
            np.column_stack([no // w, no % w]),
            np.column_stack([nf // w, nf % w]),
            np.column_stack([nu // w, nu % w]),
            int(use.sum()),
        )

    def forget_occupied(self, xy, radius: float) -> int:
        """Return the occupied cells within ``radius`` (m) of ``xy`` (m) to unknown, so that the
        next scans decide them afresh; a moving obstacle mapped while it stood still leaves no
        wall behind it. Returns how many cells were forgotten."""
        h, w = self.shape
        g = to_grid_units(np.asarray(xy, dtype=float).reshape(1, 2), self.origin, self.resolution)
        cx, cy = float(g[0, 0]), float(g[0, 1])
        rad = radius / self.resolution
        r0, r1 = max(int(math.floor(cy - rad)), 0), min(int(math.ceil(cy + rad)) + 1, h)
        c0, c1 = max(int(math.floor(cx - rad)), 0), min(int(math.ceil(cx + rad)) + 1, w)
        if r0 >= r1 or c0 >= c1:
            return 0
        rr, cc = np.mgrid[r0:r1, c0:c1]
        near = np.hypot(cc + 0.5 - cx, rr + 0.5 - cy) <= rad
        sub = self.log_odds[r0:r1, c0:c1]
        gone = near & (sub > self.params.occ_threshold)
        sub[gone] = 0.0
        return int(gone.sum())

    def grid(self) -> OccupancyGrid:
        """The known map: free / occupied / unknown by the thresholds."""
        return OccupancyGrid(self._classes(self.log_odds), self.resolution, self.origin)

    def known_fraction(self) -> float:
        """Share of cells that read free or occupied."""
        c = self._classes(self.log_odds)
        return float((c != UNKNOWN).mean())
