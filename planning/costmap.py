"""Incremental inflation costmap: the obstacles of a known occupancy grid grown by a disc
footprint, kept current from map updates instead of re-inflating the whole grid each step.

:class:`InflationCostmap` holds three grids of the map's shape: the raw obstacle mask (occupied
cells plus :attr:`InflationCostmap.extra_obstacles`), the inflated mask, and the planning grid
(the known map with inflated cells occupied), plus the padded passability that a search with
unknown cells free reads (:meth:`~InflationCostmap.passability`), kept current with the planning
grid so that no search has to rebuild it. Map updates are queued (:meth:`~InflationCostmap.
queue`) and applied in one batch when a query needs them (:meth:`~InflationCostmap.sync`): new
obstacles stamp their footprint, cells that stop being obstacles re-inflate only the box around
them. :meth:`~InflationCostmap.refresh` diffs the whole map instead, for callers without updates.

Usage::

    cm = InflationCostmap(known.shape, robot_radius / known.resolution)
    cm.rebuild(known)
    cm.queue(mapper.update(scan))  # cheap: nothing is applied yet
    grid = cm.planning_grid(known, robot_cell)  # applies the queued updates first
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import ndimage

from chainscout.core.grid import FREE, OCCUPIED, OccupancyGrid
from chainscout.planning.astar import _bits_of, _put_pas, pas_bits_size

_I64 = np.dtype(np.int64)


def as_cells(a) -> np.ndarray:
    """``(K, 2)`` C-ordered int64 cell array (what the compiled kernels take; one layout, so a
    kernel given several never meets a mix of C and Fortran order, e.g. from ``np.argwhere``)."""
    if type(a) is np.ndarray and a.dtype is _I64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(np.asarray(a, dtype=np.int64).reshape(-1, 2))


def inflation_radius(clearance_m: float, resolution: float) -> float:
    """The :attr:`ExplorationParams.robot_radius` that keeps ``clearance_m`` (m) between every
    path cell centre and the wall *surfaces*.

    Inflation compares cell-centre distances; a wall cell's surface lies up to half a cell nearer
    than its centre, so without the half cell a diagonal step passes a wall corner at
    ``0.71 * resolution`` from the corner cell's centre line (0.14 m at 0.2 m/cell).
    """
    if not (math.isfinite(clearance_m) and clearance_m >= 0):
        raise ValueError(f"clearance_m must be finite and >= 0, got {clearance_m!r}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be finite and > 0, got {resolution!r}")
    return clearance_m + 0.5 * resolution


_FOOTPRINTS: dict[float, np.ndarray] = {}


def _align(n: int) -> int:
    return (n + 63) & ~63


def _buffer_size(h: int, w: int) -> int:
    """Bytes of :class:`InflationCostmap`'s buffer for an ``h x w`` map (see :func:`_grid_views`)."""
    n = _align(h * w)
    return 3 * n + _align((h + 2) * (w + 2)) + 8 * pas_bits_size(h, w)


@njit(cache=True)
def _grid_views(buf, h, w):
    """The costmap's grids as views into its uint8 buffer ``buf``: raw obstacles (bool), inflated
    mask (bool), planning grid (int8), each ``(h, w)``; padded passability (uint8) and its bit
    words (uint64), each 64-byte aligned in that order."""
    n = (h * w + 63) & ~63
    m = ((h + 2) * (w + 2) + 63) & ~63
    nb = (((w + 2 + 63) >> 6) * (h + 2) + ((h + 2 + 63) >> 6) * (w + 2)) * 8
    occ = buf[0 : h * w].view(np.bool_).reshape((h, w))
    mask = buf[n : n + h * w].view(np.bool_).reshape((h, w))
    plan = buf[2 * n : 2 * n + h * w].view(np.int8).reshape((h, w))
    pas = buf[3 * n : 3 * n + (h + 2) * (w + 2)]
    bits = buf[3 * n + m : 3 * n + m + nb].view(np.uint64)
    return occ, mask, plan, pas, bits


def _numpy_views(buf, h, w):
    """:func:`_grid_views` in numpy (the same layout)."""
    n, m = _align(h * w), _align((h + 2) * (w + 2))
    occ = buf[: h * w].view(np.bool_).reshape(h, w)
    mask = buf[n : n + h * w].view(np.bool_).reshape(h, w)
    plan = buf[2 * n : 2 * n + h * w].view(np.int8).reshape(h, w)
    pas = buf[3 * n : 3 * n + (h + 2) * (w + 2)]
    bits = buf[3 * n + m :].view(np.uint64)
    return occ, mask, plan, pas, bits


def footprint_offsets(radius_cells: float) -> np.ndarray:
    """``(K, 2)`` cell offsets whose centres lie within ``radius_cells`` of the origin cell centre."""
    fp = _FOOTPRINTS.get(radius_cells)
    if fp is None:
        r = int(math.floor(radius_cells + 1e-9))
        dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
        keep = dr * dr + dc * dc <= radius_cells * radius_cells + 1e-9
        fp = np.column_stack([dr[keep], dc[keep]])
        if len(_FOOTPRINTS) < 64:  # every planner of a run asks for the same few radii
            _FOOTPRINTS[radius_cells] = fp
    return fp.copy()


def stamp(mask: np.ndarray, cells: np.ndarray, offsets: np.ndarray) -> None:
    """Set ``mask`` True at every ``cells + offsets`` inside the grid (in place)."""
    if len(cells) == 0:
        return
    h, w = mask.shape
    rc = (np.asarray(cells).reshape(-1, 1, 2) + offsets[None, :, :]).reshape(-1, 2)
    ok = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
    mask[rc[ok, 0], rc[ok, 1]] = True


@njit(cache=True)
def _sync_cells(plan, known, infl, cells, pas, bits):
    """``plan = OCCUPIED if infl else known`` at ``cells`` (the cached planning grid), and the
    padded passability ``pas`` of those cells (``plan < 50``; row stride ``W + 2``) with its
    bit rows and columns ``bits``.

    ``cells`` are cells of a map update that turned free or unknown and are no obstacle cells
    (the caller clears those first), so only a cell that reads blocked now can change ``pas``.
    """
    h2 = plan.shape[0] + 2
    w = plan.shape[1] + 2
    for i in range(cells.shape[0]):
        r, c = cells[i, 0], cells[i, 1]
        v = 100 if infl[r, c] else known[r, c]
        plan[r, c] = v
        if v >= 50:
            k = (r + 1) * w + c + 1
            if pas[k] != 0:
                _put_pas(pas, bits, w, h2, k, 0)
        # else the cell was passable and stays so: not inflated, it was no obstacle either (the
        # caller has re-inflated any it clears), so it was free or unknown, as it is now


@njit(cache=True)
def _passable(plan, pas, bits):
    """Padded passability of the planning grid for a search with unknown cells free: 1 where
    ``plan < 50``, 0 elsewhere and on the one-cell border (the layout the search reads), and
    its bit rows and columns ``bits`` (:func:`planning.astar.pas_bits_size` words)."""
    h, w0 = plan.shape
    w = w0 + 2
    pas[:] = 0
    for r in range(h):
        base = (r + 1) * w + 1
        for c in range(w0):
            pas[base + c] = 1 if plan[r, c] < 50 else 0
    _bits_of(pas, bits, h + 2, w)


@njit(cache=True)
def _obstacles(data, extra, occ):
    """The raw obstacle mask ``occ``: cells of ``data`` that read occupied (>= 50) or are set in
    ``extra`` (``known.occupied_mask | extra`` in one pass)."""
    h, w = data.shape
    for r in range(h):
        for c in range(w):
            occ[r, c] = data[r, c] >= 50 or extra[r, c]


@njit(cache=True)
def _plan_of(mask, data, plan, pas, bits):
    """The planning grid ``plan`` (``OCCUPIED`` where ``mask``, else ``data``), its padded
    passability ``pas`` and the bit words ``bits`` in one pass (``np.where`` and
    :func:`_passable` together)."""
    h, w0 = data.shape
    w = w0 + 2
    pas[:] = 0
    for r in range(h):
        base = (r + 1) * w + 1
        for c in range(w0):
            v = 100 if mask[r, c] else data[r, c]
            plan[r, c] = v
            pas[base + c] = 1 if v < 50 else 0
    _bits_of(pas, bits, h + 2, w)


@njit(cache=True)
def _passable_box(plan, pas, bits, r0, r1, c0, c1):
    """:func:`_passable` for the cells ``[r0, r1) x [c0, c1)`` only."""
    h2 = plan.shape[0] + 2
    w = plan.shape[1] + 2
    for r in range(r0, r1):
        for c in range(c0, c1):
            _put_pas(pas, bits, w, h2, (r + 1) * w + c + 1, 1 if plan[r, c] < 50 else 0)


@njit(cache=True)
def _apply_update(occ, infl, plan, known, fp, free, unk, new, check, pas, bits):
    """Apply one map update to the raw/inflated obstacle masks, the cached planning grid and
    its padded passability ``pas`` (with its bit rows and columns ``bits``).

    ``free``/``unk``/``new``: ``(K, 2)`` cells that turned free / unknown / occupied. With
    ``check``, a former obstacle among ``free``/``unk`` stops the kernel before any change and
    False is returned: removing obstacles re-inflates a box (done by the caller). One compiled
    pass instead of a dozen small numpy calls per update.
    """
    if check:
        # an obstacle cell is always inflated (the footprint holds its own cell): test the
        # inflated mask first, which the sync below reads anyway, and the raw one only there
        for cells in (free, unk):
            for i in range(cells.shape[0]):
                r, c = cells[i, 0], cells[i, 1]
                if infl[r, c] and occ[r, c]:
                    return False
    _sync_cells(plan, known, infl, free, pas, bits)
    _sync_cells(plan, known, infl, unk, pas, bits)
    h, w = occ.shape
    pw = w + 2
    for i in range(new.shape[0]):
        r, c = new[i, 0], new[i, 1]
        occ[r, c] = True
        for j in range(fp.shape[0]):
            rr, cc = r + fp[j, 0], c + fp[j, 1]
            if rr < 0 or rr >= h or cc < 0 or cc >= w or infl[rr, cc]:
                continue
            infl[rr, cc] = True
            plan[rr, cc] = 100
            _put_pas(pas, bits, pw, h + 2, (rr + 1) * pw + cc + 1, 0)
    return True


class InflationCostmap:
    """Obstacles of a known map inflated by a disc footprint, updated incrementally.

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)`` of the maps it will be given.
    radius_cells : float
        Footprint radius in cells (the robot radius over the resolution), >= 0.
    on_new_obstacles : callable, optional
        Called with the ``(K, 2)`` obstacle cells each change adds to the inflated mask, or with
        ``None`` after a full rebuild (any cell may have changed); lets an owner check what it
        keeps (a path) against new obstacles only.

    Attributes
    ----------
    footprint : numpy.ndarray
        ``(K, 2)`` cell offsets of the footprint (:func:`footprint_offsets`).
    reach : int
        Largest footprint offset, cells.
    extra_obstacles : numpy.ndarray
        Bool mask of cells treated as obstacles although the map does not hold them occupied
        (e.g. unknown cells a robot stalled at); call :meth:`rebuild` after changing it.
    mask : numpy.ndarray or None
        The inflated obstacle mask as last brought up to date (``None`` before the first
        :meth:`rebuild`); :meth:`inflated` applies the queued updates first.
    relaxations : int
        How many times cells may have stopped being blocked: incremented by every
        :meth:`rebuild` and every applied change that removed obstacles. While it stays the
        same, cells only ever turned blocked, so a path that is still open is still as short as
        any other (a kept route needs no new search to stay optimal).
    """

    def __init__(self, shape, radius_cells: float, on_new_obstacles=None):
        if not (math.isfinite(radius_cells) and radius_cells >= 0):
            raise ValueError(f"radius_cells must be finite and >= 0, got {radius_cells!r}")
        self.shape = tuple(int(n) for n in shape)
        self.footprint = footprint_offsets(radius_cells)
        self.reach = int(np.abs(self.footprint).max())
        self.extra_obstacles = np.zeros(self.shape, dtype=bool)
        self._on_new = on_new_obstacles
        # one buffer holds every grid below (views into it, see _grid_views), so that a compiled
        # step takes it as one argument instead of five
        self._buf = np.zeros(_buffer_size(*self.shape), dtype=np.uint8)
        occ, mask, plan, pas, bits = _numpy_views(self._buf, *self.shape)
        self._grids = (occ, mask, plan)
        self._occ: np.ndarray | None = None  # raw obstacles (occupied | extra)
        self.mask: np.ndarray | None = None
        self._plan: np.ndarray | None = None  # planning grid, None until a query rebuilds it
        # padded passability of _plan (unknown cells free), kept with it: what the search reads
        self._pas = pas
        # its bit rows and columns, kept with it: the search's straight scans read these
        self._bits = bits
        self._pending: list = []
        self.relaxations = 0

    # -- state -------------------------------------------------------------------------------------
    @property
    def built(self) -> bool:
        """True once :meth:`rebuild` has run."""
        return self._occ is not None

    @property
    def incremental(self) -> bool:
        """True when queued updates can be applied in place: the planning grid is current
        (after :meth:`refresh` it is dropped until :meth:`planning_grid` rebuilds it)."""
        return self._plan is not None

    def _notify(self, new) -> None:
        if self._on_new is not None:
            self._on_new(new)

    # -- changes -----------------------------------------------------------------------------------
    def rebuild(self, known: OccupancyGrid) -> None:
        """Inflate the whole of ``known`` (drops the queued updates: ``known`` holds them)."""
        self._pending.clear()
        self.relaxations += 1
        self._notify(None)
        occ, mask, plan = self._grids
        _obstacles(known.data, self.extra_obstacles, occ)
        self._occ = occ
        if len(self.footprint) == 1:
            mask[...] = occ
        else:
            mask[...] = self._dilate(occ)
        self.mask = mask
        _plan_of(mask, known.data, plan, self._pas, self._bits)
        self._plan = plan

    def _set_plan(self, plan: np.ndarray) -> None:
        view = self._grids[2]
        view[...] = plan
        self._plan = view
        _passable(view, self._pas, self._bits)

    def passability(self, known: OccupancyGrid, robot_cell=None) -> np.ndarray | None:
        """Padded passability of the planning grid for a search with unknown cells free
        (:func:`planning.astar.astar_on_passable`), with all updates applied.

        ``(H + 2) * (W + 2)`` uint8, 1 where the planning grid is below 50 (free or unknown), 0
        elsewhere and on a one-cell border; the same array :func:`planning.astar.astar` builds
        from :meth:`planning_view` for every query, here kept current by every change instead.
        None when a robot inside the inflated band gets a lifted grid (search that instead).
        Read-only and only for immediate use: the next change edits it in place.
        """
        if not self.built:
            self.rebuild(known)
        self.sync(known)
        if self._plan is None:
            self._set_plan(np.where(self.mask, np.int8(OCCUPIED), known.data))
        if robot_cell is not None and self.mask[robot_cell]:
            return None
        return self._pas

    @property
    def passability_bits(self) -> np.ndarray:
        """Bit rows and columns of the padded passability (:func:`planning.astar.pas_bits_size`
        uint64 words), current whenever :meth:`passability` is: the form of it the search's
        straight scans read (:func:`planning.astar.astar_on_passable`). Read-only."""
        return self._bits

    def queue(self, update) -> np.ndarray:
        """Queue one map update (``MapUpdate``) or a list of them; applied by :meth:`sync`.

        Returns
        -------
        numpy.ndarray
            ``(K, 2)`` cells the updates turned occupied (for a caller's own checks).
        """
        if isinstance(update, (list, tuple)):
            self._pending.extend(update)
            return np.concatenate([as_cells(u.newly_occupied) for u in update])
        self._pending.append(update)
        return as_cells(update.newly_occupied)

    def sync(self, known: OccupancyGrid) -> None:
        """Apply the queued map updates to the inflated mask and the planning grid, as one batch.

        Concatenating them is exact: cells take their class from the current ``known`` map, which
        holds every queued update, and new obstacles are filtered by it, so a cell freed and
        re-occupied (or the reverse) within the batch ends as the map has it.
        """
        ups = self._pending
        if not ups:
            return
        if len(ups) == 1:
            u = ups[0]
            free, unk, new = u.newly_free, u.newly_unknown, u.newly_occupied
        else:
            free = np.concatenate([u.newly_free for u in ups])
            unk = np.concatenate([u.newly_unknown for u in ups])
            new = np.concatenate([u.newly_occupied for u in ups])
            if len(new):
                new = new[known.data[new[:, 0], new[:, 1]] >= 50]
        ups.clear()
        self._apply(known, as_cells(free), as_cells(unk), as_cells(new))

    def refresh(self, known: OccupancyGrid) -> np.ndarray:
        """Bring the masks up to date by diffing the whole of ``known`` (no updates at hand).

        Drops the planning grid (rebuilt by the next :meth:`planning_grid`). Returns the
        ``(K, 2)`` cells that became obstacles.
        """
        self.sync(known)
        occ = known.occupied_mask | self.extra_obstacles
        gone = np.argwhere(self._occ & ~occ)
        if len(gone):
            self._clear_cells(gone, known)
        new = np.argwhere(occ & ~self._occ)
        self._occ[new[:, 0], new[:, 1]] = True
        stamp(self.mask, new, self.footprint)
        if len(new):
            self._notify(new)
        self._plan = None
        return new

    def _apply(self, known, free, unk, new) -> None:
        args = (self._occ, self.mask, self._plan, known.data, self.footprint)
        if not _apply_update(*args, free, unk, new, True, self._pas, self._bits):
            for gone in (free, unk):
                was = self._occ[gone[:, 0], gone[:, 1]]
                if was.any():
                    self._clear_cells(gone[was], known)
            _apply_update(*args, free, unk, new, False, self._pas, self._bits)
        if len(new):
            self._notify(new)

    def _dilate(self, occ: np.ndarray) -> np.ndarray:
        fp = self.footprint
        if len(fp) == 1:
            return occ.copy()
        c = self.reach
        st = np.zeros((2 * c + 1, 2 * c + 1), dtype=bool)
        st[fp[:, 0] + c, fp[:, 1] + c] = True
        return ndimage.binary_dilation(occ, structure=st)

    def _clear_cells(self, gone: np.ndarray, known: OccupancyGrid) -> None:
        """Obstacle cells that are no longer occupied: re-inflate only the box around them."""
        self.relaxations += 1
        self._occ[gone[:, 0], gone[:, 1]] = False
        self._occ[self.extra_obstacles] = True
        c = self.reach
        h, w = self._occ.shape
        r0, c0 = np.maximum(gone.min(axis=0) - c, 0)
        r1, c1 = np.minimum(gone.max(axis=0) + c + 1, (h, w))
        # dilate a box padded by one more footprint radius, keep its inner part
        pr0, pc0 = max(r0 - c, 0), max(c0 - c, 0)
        pr1, pc1 = min(r1 + c, h), min(c1 + c, w)
        sub = self._dilate(self._occ[pr0:pr1, pc0:pc1])
        box = sub[r0 - pr0 : r1 - pr0, c0 - pc0 : c1 - pc0]
        self.mask[r0:r1, c0:c1] = box
        if self._plan is not None:
            b = np.where(box, OCCUPIED, known.data[r0:r1, c0:c1])
            self._plan[r0:r1, c0:c1] = b
            _passable_box(self._plan, self._pas, self._bits, int(r0), int(r1), int(c0), int(c1))

    # -- queries -----------------------------------------------------------------------------------
    def inflated(self, known: OccupancyGrid) -> np.ndarray:
        """Current inflated obstacle mask (bool, map shape), with all updates applied."""
        if not self.built:
            self.rebuild(known)
        self.sync(known)
        return self.mask

    def blocked(self, known: OccupancyGrid, cells: np.ndarray, robot_cell) -> np.ndarray:
        """Which ``cells`` are blocked for planning (inflated obstacles), bool per cell.

        Cells in the robot's own footprint that the known map holds free are not blocked, so a
        robot that a newly seen wall has put inside the inflated band can drive out of it.
        """
        self.sync(known)
        b = self.mask[cells[:, 0], cells[:, 1]]
        if b.any():
            near = np.abs(cells - np.asarray(robot_cell)).max(axis=1) <= self.reach
            raw = known.data[cells[:, 0], cells[:, 1]]
            b &= ~(near & (raw >= 0) & (raw < 50))
        return b

    def planning_grid(self, known: OccupancyGrid, robot_cell=None) -> OccupancyGrid:
        """The known map with inflated cells occupied (unknown cells stay unknown).

        Inflation inside the footprint around ``robot_cell`` is lifted where the known map is
        free (see :meth:`blocked`).
        """
        if not self.built:
            self.rebuild(known)
        self.sync(known)
        if self._plan is None:
            self._set_plan(np.where(self.mask, np.int8(OCCUPIED), known.data))
        data = self._plan.copy()
        if robot_cell is not None and self.mask[robot_cell]:
            near = np.asarray(robot_cell)[None, :] + self.footprint
            h, w = known.shape
            ok = (near[:, 0] >= 0) & (near[:, 0] < h) & (near[:, 1] >= 0) & (near[:, 1] < w)
            near = near[ok]
            raw = known.data[near[:, 0], near[:, 1]]
            keep = (raw >= 0) & (raw < 50)
            data[near[keep, 0], near[keep, 1]] = FREE
        return known.with_data(data)

    def planning_view(self, known: OccupancyGrid, robot_cell=None) -> OccupancyGrid:
        """:meth:`planning_grid` without its copy when nothing around ``robot_cell`` is lifted.

        The grid then shares the cached planning grid: it is only for a caller that reads it at
        once (a search) and must not be written or kept, since the next change edits it in place.
        A robot inside the inflated band gets the lifted copy of :meth:`planning_grid`.
        """
        if not self.built:
            self.rebuild(known)
        self.sync(known)
        if self._plan is None or (robot_cell is not None and self.mask[robot_cell]):
            return self.planning_grid(known, robot_cell)
        return known.with_data(self._plan)


def warm_up() -> None:
    """Load (or compile, once per machine) the compiled kernel."""
    occ = np.zeros((3, 3), dtype=bool)
    plan = np.zeros((3, 3), dtype=np.int8)
    one = np.zeros((1, 2), dtype=np.int64)
    pas = np.zeros(25, dtype=np.uint8)
    bits = np.zeros(pas_bits_size(3, 3), dtype=np.uint64)
    _apply_update(occ, occ.copy(), plan, plan.copy(), one, one, one, one, True, pas, bits)
    _passable(plan, pas, bits)
    _passable_box(plan, pas, bits, 0, 1, 0, 1)
    _obstacles(plan, occ, occ.copy())
    _plan_of(occ, plan, plan.copy(), pas, bits)
    _grid_views(np.zeros(_buffer_size(3, 3), np.uint8), 3, 3)


__all__ = [
    "InflationCostmap",
    "as_cells",
    "footprint_offsets",
    "inflation_radius",
    "stamp",
    "warm_up",
]
