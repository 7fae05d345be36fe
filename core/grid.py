"""Occupancy grids: cells ``(row, col)`` and world metres ``(x, y)`` kept apart.

Cell ``(r, c)`` covers ``x in [ox + c*res, ox + (c+1)*res)`` and ``y in [oy + r*res, oy + (r+1)*res)``
in the grid frame, whose origin ``(ox, oy, oyaw)`` is the pose of the lower-left corner of cell
``(0, 0)`` in the world (the ROS map_server convention). Row index grows with y.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

FREE = 0
OCCUPIED = 100
UNKNOWN = -1
OCCUPIED_AT = 50
"""Cell values from this one up are occupied (the ROS map_server ``occupied_thresh`` of 0.5)."""


class OccupancyGrid:
    """A 2-D grid of free / occupied / unknown cells.

    Parameters
    ----------
    data : array_like
        ``(H, W)`` int array of ``FREE`` (0), ``OCCUPIED`` (100) or ``UNKNOWN`` (-1); other values
        in 1..99 are occupancy probabilities in percent and count as occupied at >= 50.
    resolution : float
        Cell edge length, m/cell.
    origin : tuple of float
        ``(x, y)`` or ``(x, y, yaw)`` of the lower-left corner of cell (0, 0), m and rad.
    """

    __slots__ = ("data", "resolution", "origin")

    def __init__(self, data, resolution: float = 1.0, origin=(0.0, 0.0, 0.0)):
        arr = np.asarray(data)
        if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
            raise ValueError(f"OccupancyGrid: data must be a non-empty 2-D array, got {arr.shape}")
        if not (np.isfinite(resolution) and resolution > 0):
            raise ValueError(f"OccupancyGrid: resolution must be > 0 m/cell, got {resolution!r}")
        o = tuple(float(v) for v in origin)
        if len(o) == 2:
            o = (*o, 0.0)
        if len(o) != 3 or not all(np.isfinite(o)):
            raise ValueError(f"OccupancyGrid: origin must be (x, y[, yaw]) finite, got {origin!r}")
        self.data = np.ascontiguousarray(arr, dtype=np.int8)
        self.resolution = float(resolution)
        self.origin = o

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_occupied(cls, occupied, resolution: float = 1.0, origin=(0.0, 0.0, 0.0)):
        """Grid from a bool array, True = occupied, everything else free."""
        occ = np.asarray(occupied, dtype=bool)
        return cls(np.where(occ, OCCUPIED, FREE), resolution, origin)

    @classmethod
    def unknown_like(cls, other: OccupancyGrid) -> OccupancyGrid:
        """An all-unknown grid with ``other``'s geometry."""
        return cls(np.full(other.shape, UNKNOWN, np.int8), other.resolution, other.origin)

    def copy(self) -> OccupancyGrid:
        """A grid with its own copy of the data."""
        return OccupancyGrid(self.data.copy(), self.resolution, self.origin)

    def with_data(self, data) -> OccupancyGrid:
        """Same geometry, new cell values."""
        return OccupancyGrid(data, self.resolution, self.origin)

    # -- geometry -------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.data.shape  # type: ignore[return-value]

    @property
    def rows(self) -> int:
        """Number of rows (y direction)."""
        return self.data.shape[0]

    @property
    def cols(self) -> int:
        """Number of columns (x direction)."""
        return self.data.shape[1]

    @property
    def width_m(self) -> float:
        """Extent along x, m."""
        return self.cols * self.resolution

    @property
    def height_m(self) -> float:
        """Extent along y, m."""
        return self.rows * self.resolution

    def world_to_cell(self, xy) -> np.ndarray:
        """World points ``(..., 2)`` (m) to integer cells ``(..., 2)`` as ``(row, col)``.

        Points outside the grid map to cells outside ``[0, H) x [0, W)``; check with ``in_bounds``.
        """
        p = np.asarray(xy, dtype=float)
        ox, oy, yaw = self.origin
        dx, dy = p[..., 0] - ox, p[..., 1] - oy
        if yaw != 0.0:
            c, s = np.cos(yaw), np.sin(yaw)
            dx, dy = c * dx + s * dy, -s * dx + c * dy
        col = np.floor(dx / self.resolution).astype(np.int64)
        row = np.floor(dy / self.resolution).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def cell_to_world(self, rc) -> np.ndarray:
        """Cells ``(..., 2)`` as ``(row, col)`` to the world coordinates of their centres, m."""
        c_ = np.asarray(rc, dtype=float)
        ox, oy, yaw = self.origin
        gx = (c_[..., 1] + 0.5) * self.resolution
        gy = (c_[..., 0] + 0.5) * self.resolution
        if yaw != 0.0:
            c, s = np.cos(yaw), np.sin(yaw)
            gx, gy = c * gx - s * gy, s * gx + c * gy
        return np.stack([gx + ox, gy + oy], axis=-1)

    def in_bounds(self, rc) -> np.ndarray | bool:
        """True where cells ``(..., 2)`` lie inside the grid."""
        c = np.asarray(rc)
        ok = (c[..., 0] >= 0) & (c[..., 0] < self.rows) & (c[..., 1] >= 0) & (c[..., 1] < self.cols)
        return bool(ok) if np.ndim(ok) == 0 else ok

    def contains_world(self, xy) -> np.ndarray | bool:
        """True where world points ``(..., 2)`` lie inside the grid."""
        return self.in_bounds(self.world_to_cell(xy))

    # -- cell classes ---------------------------------------------------------------------------
    @property
    def occupied_mask(self) -> np.ndarray:
        """``(H, W)`` bool: cells with value >= 50."""
        return self.data >= OCCUPIED_AT

    @property
    def free_mask(self) -> np.ndarray:
        """``(H, W)`` bool: known cells with value < 50."""
        return (self.data >= 0) & (self.data < OCCUPIED_AT)

    @property
    def unknown_mask(self) -> np.ndarray:
        """``(H, W)`` bool: unknown cells (negative values)."""
        return self.data < 0

    def value_at(self, rc) -> np.ndarray:
        """Cell values at cells ``(..., 2)``; out-of-bounds cells read as ``OCCUPIED``."""
        c = np.asarray(rc, dtype=np.int64)
        ok = self.in_bounds(c)
        r = np.clip(c[..., 0], 0, self.rows - 1)
        k = np.clip(c[..., 1], 0, self.cols - 1)
        return np.where(ok, self.data[r, k], OCCUPIED)

    def is_free(self, rc) -> np.ndarray | bool:
        """True where cells are known free (out of bounds counts as not free)."""
        v = self.value_at(rc)
        out = (v >= 0) & (v < OCCUPIED_AT)
        return bool(out) if np.ndim(out) == 0 else out

    def is_occupied_world(self, xy) -> np.ndarray | bool:
        """True where world points fall in occupied or out-of-map cells."""
        out = self.value_at(self.world_to_cell(xy)) >= OCCUPIED_AT
        return bool(out) if np.ndim(out) == 0 else out

    # -- derived maps ---------------------------------------------------------------------------
    def distance_to_obstacles(self, unknown_is_obstacle: bool = False) -> np.ndarray:
        """Euclidean distance (m) from each cell centre to the nearest occupied cell centre.

        Occupied cells read 0. With no obstacle at all every cell reads ``inf``.
        """
        obst = self.occupied_mask | (self.unknown_mask if unknown_is_obstacle else False)
        if not obst.any():
            return np.full(self.shape, np.inf)
        return ndimage.distance_transform_edt(~obst) * self.resolution

    def inflate(self, radius_m: float, unknown_is_obstacle: bool = False) -> OccupancyGrid:
        """A copy with every cell whose centre is within ``radius_m`` of an obstacle occupied.

        Unknown cells stay unknown unless they are inflated over.
        """
        if not (np.isfinite(radius_m) and radius_m >= 0):
            raise ValueError(f"inflate: radius_m must be >= 0, got {radius_m!r}")
        if radius_m == 0:
            return self.copy()
        dist = self.distance_to_obstacles(unknown_is_obstacle=unknown_is_obstacle)
        out = self.data.copy()
        out[dist <= radius_m + 1e-9] = OCCUPIED
        return self.with_data(out)

    def __repr__(self) -> str:
        return (
            f"OccupancyGrid({self.rows}x{self.cols}, res={self.resolution} m, "
            f"origin={self.origin}, free={int(self.free_mask.sum())}, "
            f"occupied={int(self.occupied_mask.sum())}, unknown={int(self.unknown_mask.sum())})"
        )
