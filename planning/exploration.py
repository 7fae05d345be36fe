"""Exploratory A* (paper Eqs. 20-22): local goals inside the scan range, A* on the known map.

A planner is stepped once per map update with the known grid, the robot pose and the goal (or
``None`` when the goal is unknown) and answers with a :class:`Decision`: a status, the local goal,
the path to follow (:class:`core.types.Path`) and whether it re-planned. Any driver can follow the
path: the kinematic cell stepper :func:`follow_path` here, or a DWA/NMPC controller.

Local goal selection
--------------------
* Goal known (mode a). An A* route to the goal is planned on the known map with unknown cells
  optimistic (``unknown="free"`` or ``"penalised"``). The local goal is the farthest cell of that
  route that is known free, reachable and inside the scan range ``R``: Eq. 21's farthest reachable
  point in ``scan(P_current, R)``, weighted fully by progress to the goal. The robot is only ever
  sent through known-free cells. If even the optimistic route does not exist, every way to the goal
  crosses known obstacles; the robot then explores as in mode b (a noisy or incomplete map may
  still open up) and retries the goal at each new local goal. With no frontier left the goal is
  ``unreachable``.
* Goal unknown (mode b). Among the reachable known-free cells inside ``R`` that still see frontier
  cells (free cells next to unknown ones) within ``gain_radius``, pick the maximiser of Eq. 21's
  distance term plus an information-gain term, minus a penalty on visited places (and, with a
  heading hint, plus progress along that heading). With no candidate in range the nearest reachable
  such cell anywhere is taken; with none at all the status is ``explored``.

Re-planning happens only when needed: no path yet, local goal reached, the rest of the path is cut
by a map update (checked against every update), the robot left its path, or the goal changed.
Failed local goals are remembered and excluded; frontier cells that stayed unknown after the robot
stood next to them are retired, so exploration always terminates. All searches run on the known
map inflated by the robot radius.
"""

from __future__ import annotations

import abc
import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import ndimage

from chainscout.core.errors import GoalOccupied, NoPathFound, OutsideMap, StartOccupied
from chainscout.core.grid import OccupancyGrid
from chainscout.core.types import Path, Pose2D, filled
from chainscout.core.validation import check_nonneg, check_positive
from chainscout.planning.astar import _make_path, astar, astar_on_passable, cost_to_go
from chainscout.planning.costmap import (
    InflationCostmap,
    _apply_update,
    _grid_views,
    as_cells,
    footprint_offsets,
    inflation_radius,
    stamp,
)

MOVING = "moving"
REACHED = "reached"
EXPLORED = "explored"
UNREACHABLE = "unreachable"
TIMEOUT = "timeout"
STATUSES = (MOVING, REACHED, EXPLORED, UNREACHABLE, TIMEOUT)
TERMINAL = frozenset({REACHED, EXPLORED, UNREACHABLE, TIMEOUT})
SQRT2 = math.sqrt(2.0)
_F64 = np.dtype(np.float64)
_NO_CELLS = np.zeros((0, 2), dtype=np.int64)


@njit(cache=True)
def _path_hits_after(pidx, fp, new, idx):
    """Path cells after index ``idx`` (``pidx > idx``) within the footprint offsets ``fp`` of
    the ``new`` cells: the only cells a map update can cut the rest of the path at."""
    h, w = pidx.shape
    out = np.empty((new.shape[0] * fp.shape[0], 2), dtype=np.int64)
    k = 0
    for i in range(new.shape[0]):
        for j in range(fp.shape[0]):
            rr, cc = new[i, 0] + fp[j, 0], new[i, 1] + fp[j, 1]
            if 0 <= rr < h and 0 <= cc < w and pidx[rr, cc] > idx:
                out[k, 0], out[k, 1] = rr, cc
                k += 1
    return out[:k]


@njit(cache=True)
def _step_counts(cells):
    """Straight and diagonal steps along consecutive 8-neighbour ``cells``."""
    diag = 0
    for i in range(cells.shape[0] - 1):
        if cells[i + 1, 0] != cells[i, 0] and cells[i + 1, 1] != cells[i, 1]:
            diag += 1
    return max(cells.shape[0] - 1, 0) - diag, diag


@njit(cache=True)
def _reindex(idx, old, new, mask):
    """Move the index map ``idx`` from the cells ``old`` (reset to -1) to ``new`` (``idx`` = the
    position along ``new``); True when a ``new`` cell is set in ``mask``."""
    for i in range(old.shape[0]):
        idx[old[i, 0], old[i, 1]] = -1
    hit = False
    for i in range(new.shape[0]):
        r, c = new[i, 0], new[i, 1]
        idx[r, c] = i
        hit |= mask[r, c]
    return hit


@njit(cache=True)
def _move_index(idx, old, new):
    """:func:`_reindex` without the mask test (for an index whose caller needs no answer)."""
    for i in range(old.shape[0]):
        idx[old[i, 0], old[i, 1]] = -1
    for i in range(new.shape[0]):
        idx[new[i, 0], new[i, 1]] = i


@njit(cache=True, inline="always")
def _cell_blocked(mask, data, r, c, cr, cc, reach):
    """``InflationCostmap.blocked`` for one cell: inflated, unless it lies in the robot's own
    footprint box and the known map holds it free (the lift that lets a robot drive out)."""
    if not mask[r, c]:
        return False
    if max(abs(r - cr), abs(c - cc)) <= reach:
        v = data[r, c]
        if 0 <= v < 50:
            return False
    return True


@njit(cache=True)
def _route_state(mask, data, cells, j, cr, cc, reach, lim2):
    """One pass over a kept route from its index ``j``: is it still open, and where does its
    usable prefix end.

    Returns ``(open, bad)``: ``open`` is False when a cell from ``j`` on is blocked or a diagonal
    step cuts a blocked corner (a diagonal move needs both orthogonal neighbours passable);
    ``bad`` is the index, counted from ``j``, of the first cell that is not known free, is
    blocked, or lies farther than ``sqrt(lim2)`` cells from the robot cell ``(cr, cc)`` (-1: none).
    The rules of :meth:`GridExplorer._blocked` and of the search's no-corner-cutting moves, in one
    compiled loop instead of a dozen array calls.
    """
    n = cells.shape[0]
    is_open = True
    bad = -1
    for i in range(j, n):
        r, c = cells[i, 0], cells[i, 1]
        blk = _cell_blocked(mask, data, r, c, cr, cc, reach)
        if blk:
            is_open = False
        if bad < 0:
            v = data[r, c]
            dr, dc = r - cr, c - cc
            if blk or v < 0 or v >= 50 or dr * dr + dc * dc > lim2:
                bad = i - j
        if is_open and i + 1 < n:
            r2, c2 = cells[i + 1, 0], cells[i + 1, 1]
            if (
                r2 != r
                and c2 != c
                and (
                    _cell_blocked(mask, data, r2, c, cr, cc, reach)
                    or _cell_blocked(mask, data, r, c2, cr, cc, reach)
                )
            ):
                is_open = False
        if not is_open and bad >= 0:
            break
    return is_open, bad


@njit(cache=True)
def _route_bad(mask, data, cells, j, cr, cc, reach, lim2):
    """The ``bad`` of :func:`_route_state` alone: it stops at that cell instead of also
    checking the rest of the route for cuts (what only the ``open`` answer needs)."""
    for i in range(j, cells.shape[0]):
        r, c = cells[i, 0], cells[i, 1]
        v = data[r, c]
        dr, dc = r - cr, c - cc
        if (
            _cell_blocked(mask, data, r, c, cr, cc, reach)
            or v < 0
            or v >= 50
            or dr * dr + dc * dc > lim2
        ):
            return i - j
    return -1


@njit(cache=True)
def _quiet_step(pidx, data, fp, new, goal, px, py, ox, oy, res, qf, qi, index, apply, buf, free,
                unk):  # fmt: skip
    """The checks of a step that keeps its path, in one compiled call (grid yaw 0).

    ``qf`` is ``(gx, gy, tol2)`` and ``qi`` is ``(gr, gc, n, lr, lc, reach)``: what stays the
    same while the path and the goal do (see :meth:`ExploratoryAStar._quiet_state`), packed so
    that the call takes fewer arguments.

    Returns ``(j, row, col, applied)``: the robot's cell and its index ``j`` on the path when
    the step certainly needs no re-plan, else ``j = -1`` (the caller then takes the full path,
    which decides exactly, and nothing was changed). With ``apply`` (nothing else queued) and
    ``j >= 0``, the map update (``free``/``unk``/``new`` cells) is also applied to the costmap's
    grids (``occ``, ``infl``, ``plan``, ``pas``, ``bits``, views into its buffer ``buf``) as
    :meth:`InflationCostmap.sync` would apply it alone (``applied`` True), unless it clears an obstacle (the costmap re-inflates a box for
    that: the caller queues the update instead). ``j >= 0`` needs: the robot cell (as :func:`_cell_of` computes it) inside
    the map and not occupied; ``goal`` equal to the remembered goal ``(gx, gy)`` (cell
    ``(gr, gc)``) and the robot clearly farther than the goal tolerance (``tol2``, a squared
    bound a little above it, so the exact test is left to the full path near the boundary); the
    robot on the path at or after ``index`` and before the local goal ``(lr, lc)``; and no path
    cell after it within the footprint ``fp`` of the ``new`` obstacle cells blocked, that is
    outside the lift (within ``reach`` of the robot and known free). The last is what
    :meth:`GridExplorer._needs_replan` checks against the inflated map, where every such cell
    is inflated; answering only "not blocked" when no such cell is outside the lift, it never
    keeps a path that the full check would cut.
    """
    gx, gy, tol2 = qf[0], qf[1], qf[2]
    gr, gc, n, lr, lc, reach = qi[0], qi[1], qi[2], qi[3], qi[4], qi[5]
    h, w = data.shape
    col = math.floor((px - ox) / res)
    row = math.floor((py - oy) / res)
    if not (0 <= row < h and 0 <= col < w) or data[row, col] >= 50:
        return -1, 0, 0, False
    if goal[0] != gx or goal[1] != gy or (row == gr and col == gc):
        return -1, 0, 0, False
    dx, dy = px - gx, py - gy
    if dx * dx + dy * dy <= tol2:
        return -1, 0, 0, False
    j = pidx[row, col]
    if j < index or j >= n - 1 or (row == lr and col == lc):
        return -1, 0, 0, False
    for i in range(new.shape[0]):
        for k in range(fp.shape[0]):
            rr, cc = new[i, 0] + fp[k, 0], new[i, 1] + fp[k, 1]
            if 0 <= rr < h and 0 <= cc < w and pidx[rr, cc] > j:
                v = data[rr, cc]
                if not (max(abs(rr - row), abs(cc - col)) <= reach and 0 <= v < 50):
                    return -1, 0, 0, False
    if not apply:
        return j, row, col, False
    occ, infl, plan, pas, bits = _grid_views(buf, h, w)
    applied = _apply_update(occ, infl, plan, data, fp, free, unk, new, True, pas, bits)
    return j, row, col, applied


@dataclass(frozen=True)
class ExplorationParams:
    """Parameters shared by the exploratory A* and the frontier baseline.

    Attributes
    ----------
    scan_range : float
        Radius ``R`` of the set of local-goal candidates (Eq. 21), m (> 0); the LiDAR range.
    robot_radius : float
        Obstacles are inflated by it before planning, m (>= 0).
    goal_tolerance : float
        The goal counts as reached within this distance, m (>= 0).
    local_tolerance : float
        A local goal counts as reached within this distance, m (>= 0).
    unknown : {"free", "penalised"}
        How the route to a known goal treats unknown cells (mode a).
    unknown_cost : float
        Extra cost multiplier of an unknown cell when ``unknown="penalised"`` (>= 0).
    gain_radius : float
        Frontier cells within this distance of a candidate count as its information gain, m (> 0).
    min_gain : int
        Candidates inside the scan range need at least this many frontier cells within
        ``gain_radius`` (>= 1; the default 8 at 0.1 m/cell is about explore_lite's 0.75 m minimum
        frontier size); smaller specks are visited only when nothing bigger is left.
    min_frontier : float or None
        Frontier length below which a patch is a sliver, m (>= 0; ``None``: one and a half robot
        diameters, ``3 robot_radius``, so a point robot visits every frontier cell). With no patch
        of ``min_gain`` cells left, the robot still visits patches with at least
        ``ceil(min_frontier / resolution)`` frontier cells within ``gain_radius`` (one cell at
        least); once only slivers are left (cracks the robot cannot pass, grazing-angle specks
        behind walls) the status is ``explored``. Being in metres, the rule is the same at any
        map resolution.
    retire_radius : float
        On reaching a local goal, frontier cells within this distance and in line of sight stay
        frontier only if they cannot be resolved from there: they are retired, m (>= 0; capped at
        half the scan range, where 360 beams at 8 m are still less than a 0.1 m cell apart).
    gain_weight : float
        Weight of the normalised gain against the normalised distance of Eq. 21 (>= 0).
    heading_weight : float
        Weight of progress along a heading hint (mode b with an approximate goal direction, >= 0).
    visited_radius : float
        Cells within it of the robot's past positions count as visited, m (>= 0).
    visited_penalty : float
        Score penalty for a visited candidate (>= 0).
    failed_radius : float
        Candidates within it of a failed local goal are excluded, m (>= 0).
    max_decisions : int
        Steps before the status becomes ``timeout`` (>= 1).
    """

    scan_range: float = 8.0
    robot_radius: float = 0.2
    goal_tolerance: float = 0.15
    local_tolerance: float = 0.15
    unknown: str = "free"
    unknown_cost: float = 1.0
    gain_radius: float = 0.5
    min_gain: int = 8
    min_frontier: float | None = None
    retire_radius: float = 4.0
    gain_weight: float = 0.5
    heading_weight: float = 1.0
    visited_radius: float = 1.0
    visited_penalty: float = 0.5
    failed_radius: float = 0.5
    max_decisions: int = 200_000

    def __post_init__(self):
        check_positive(self, "scan_range", "gain_radius")
        check_nonneg(
            self,
            *("robot_radius", "goal_tolerance", "local_tolerance", "unknown_cost", "gain_weight"),
            *("heading_weight", "visited_radius", "visited_penalty", "failed_radius"),
            "retire_radius",
        )
        if self.unknown not in ("free", "penalised"):
            raise ValueError(
                f"ExplorationParams.unknown must be 'free' or 'penalised', got {self.unknown!r}"
            )
        if self.min_frontier is not None and not (
            math.isfinite(self.min_frontier) and self.min_frontier >= 0
        ):
            raise ValueError(
                f"ExplorationParams.min_frontier must be >= 0 m or None, got {self.min_frontier!r}"
            )
        if int(self.min_gain) != self.min_gain or self.min_gain < 1:
            raise ValueError(
                f"ExplorationParams.min_gain must be an integer >= 1, got {self.min_gain!r}"
            )
        if int(self.max_decisions) != self.max_decisions or self.max_decisions < 1:
            raise ValueError("ExplorationParams.max_decisions must be an integer >= 1")


@dataclass(frozen=True, eq=False)
class Decision:
    """One planner step.

    Attributes
    ----------
    status : str
        ``moving`` or a terminal status: ``reached``, ``explored``, ``unreachable``, ``timeout``.
    local_goal : tuple of int or None
        Current local goal cell ``(row, col)``.
    local_goal_xy : numpy.ndarray or None
        Its centre, m.
    path : Path or None
        Path from the robot's cell to the local goal (the part still ahead is ``path.cells[index:]``).
    index : int
        Index of the robot's cell on ``path``.
    replanned : bool
        True when this step computed a new local goal and path.
    planning_time : float
        Wall time of this step, s.
    reason : str
        Why the planner re-planned or stopped.
    """

    status: str
    local_goal: tuple[int, int] | None
    local_goal_xy: np.ndarray | None
    path: Path | None
    index: int
    replanned: bool
    planning_time: float
    reason: str = ""

    @property
    def done(self) -> bool:
        return self.status in TERMINAL


def _decision_of(status, local_goal, local_goal_xy, path, index, replanned, planning_time, reason):
    """A :class:`Decision` built by filling its instance dict (:func:`core.types.filled`): the
    object the generated constructor makes in half the time, which counts on the tens of
    thousands of steps that keep their path."""
    return filled(
        Decision,
        status=status,
        local_goal=local_goal,
        local_goal_xy=local_goal_xy,
        path=path,
        index=index,
        replanned=replanned,
        planning_time=planning_time,
        reason=reason,
    )


def make_path(grid: OccupancyGrid, cells: np.ndarray, expanded: int = 0, t: float = 0.0) -> Path:
    """A :class:`Path` over consecutive 8-neighbour ``cells`` of ``grid`` (octile length)."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    length = _octile_length(cells)
    return Path(
        cells,
        grid.cell_to_world(cells),
        float(length),
        float(length * grid.resolution),
        expanded,
        t,
    )


def _octile_length(cells: np.ndarray) -> float:
    """Octile length of a sequence of 8-neighbour cells, cells."""
    d = np.abs(np.diff(cells, axis=0))
    diag = int(np.count_nonzero((d[:, 0] == 1) & (d[:, 1] == 1))) if len(d) else 0
    return (len(d) - diag) + SQRT2 * diag


def follow_path(path: Path, index: int, n_cells: int) -> tuple[int, float]:
    """Kinematic stepper: advance ``n_cells`` cells along ``path`` from ``index``.

    Returns the new index and the distance covered, m (octile steps times resolution are given by
    the path's own points).
    """
    k = min(index + max(int(n_cells), 0), len(path) - 1)
    seg = path.points[index : k + 1]
    dist = float(np.hypot(*np.diff(seg, axis=0).T).sum()) if k > index else 0.0
    return k, dist


class GridExplorer(abc.ABC):
    """Shared machinery: inflation (a :class:`planning.costmap.InflationCostmap`), path tracking
    and checks, visited/failed memory, statuses.

    Subclasses implement :meth:`_plan_known_goal` and :meth:`_select`.
    """

    def __init__(self, params: ExplorationParams | None = None, heading_hint: float | None = None):
        self.params = params or ExplorationParams()
        if heading_hint is not None and not math.isfinite(heading_hint):
            raise ValueError(f"heading_hint must be finite rad, got {heading_hint!r}")
        self.heading_hint = heading_hint
        self.goal_filter = None
        self.path_filter = None
        self.reset()

    def restrict(self, goal_filter=None, path_filter=None) -> None:
        """Restrict exploration (goal unknown) to some local goals and paths.

        Parameters
        ----------
        goal_filter : callable, optional
            ``goal_filter(cells) -> mask``: ``cells`` ``(K, 2)`` candidate local goals
            ``(row, col)``, ``mask`` ``(K,)`` bool, True where a goal is admissible.
        path_filter : callable, optional
            ``path_filter(path) -> bool``: False refuses a planned :class:`Path` (its local goal is
            then marked failed and another is chosen).

        ``None`` for both lifts the restriction. With no admissible goal left the status is
        ``explored`` (everything in the restricted set is explored). The current path is
        dropped, so the next :meth:`step` chooses under the new rule.
        """
        self.goal_filter = goal_filter
        self.path_filter = path_filter
        self._path = None

    def reset(self) -> None:
        """Forget the path, the goal and the visited/failed memory."""
        self._shape = None
        self._path: Path | None = None
        self._path_flat: np.ndarray | None = None
        self._index = 0
        self._local: tuple[int, int] | None = None
        self._goal: tuple[int, int] | None = None
        self._status = MOVING
        self._decisions = 0
        self.replans = 0
        self._costmap: InflationCostmap | None = None
        self._trail: list[tuple[int, int]] = []
        self._exploring = False
        self._pidx: np.ndarray | None = None
        self._path_lifted = False
        self._goal_key = None
        self._goal_key_cell = None
        self.extensions = 0
        self._keep_out: np.ndarray | None = None

    # -- map preparation --------------------------------------------------------------------------
    def _setup(self, known: OccupancyGrid) -> None:
        if self._shape == known.shape:
            return
        self._shape = known.shape
        res = known.resolution
        self._costmap = InflationCostmap(
            known.shape, self.params.robot_radius / res, on_new_obstacles=self._new_obstacles
        )
        self._fp = self._costmap.footprint
        self._fp_visit = footprint_offsets(self.params.visited_radius / res)
        self._fp_failed = footprint_offsets(self.params.failed_radius / res)
        self._visited = np.zeros(known.shape, dtype=bool)
        self._failed = np.zeros(known.shape, dtype=bool)
        # unknown cells blocked after stalls (the costmap's extra obstacles are these plus the
        # keep-out zone)
        self._stalled = np.zeros(known.shape, dtype=bool)
        self._keep_out = None
        self._retired = np.zeros(known.shape, dtype=bool)
        # path index of each cell (-1 off the path): map changes are checked against the path by
        # lookup instead of rescanning the path every step
        self._pidx = np.full(known.shape, -1, dtype=np.int32)
        self._path = None

    def _new_obstacles(self, new: np.ndarray) -> None:
        """Hook: obstacle cells ``new`` were just added to the inflated map (None: many)."""
        return None

    def _update_inflation(self, known: OccupancyGrid, update=None):
        """Take in the map change of this step.

        With ``update`` the change is only queued (applied by the costmap when a check or a
        search needs the inflated map): returns ``(changed, new)`` with the cells the update
        turned occupied (:meth:`_needs_replan` looks them up against the path). Without it the
        whole grid is diffed now and ``new`` is ``None`` (check the whole path).
        """
        cm = self._costmap
        if not cm.built or (not cm.incremental and update is not None):
            cm.rebuild(known)
            return True, None
        if update is None:
            return len(cm.refresh(known)) > 0, None
        new = cm.queue(update)
        return len(new) > 0, new

    def _ready_costmap(self, known: OccupancyGrid) -> InflationCostmap:
        if self._costmap is None or not self._costmap.built:
            self._setup(known)
        return self._costmap

    def inflated(self, known: OccupancyGrid) -> np.ndarray:
        """Current inflated obstacle mask (bool, map shape), with all updates applied."""
        return self._ready_costmap(known).inflated(known)

    def _blocked(self, known: OccupancyGrid, cells: np.ndarray, cur) -> np.ndarray:
        """Which ``cells`` are blocked for planning (see :meth:`InflationCostmap.blocked`)."""
        return self._costmap.blocked(known, cells, cur)

    def planning_grid(self, known: OccupancyGrid, robot_cell=None) -> OccupancyGrid:
        """The known map inflated by the robot radius (unknown cells stay unknown).

        Inflation inside the robot's own footprint is lifted where the known map is free (see
        :meth:`InflationCostmap.blocked`).
        """
        return self._ready_costmap(known).planning_grid(known, robot_cell)

    # -- the step ---------------------------------------------------------------------------------
    def step(self, known: OccupancyGrid, pose: Pose2D, goal=None, update=None) -> Decision:
        """Advance the planner with the latest known map.

        Parameters
        ----------
        known : OccupancyGrid
            The known map (free / occupied / unknown), e.g. ``OccupancyMapper.grid()``.
        pose : Pose2D
            Current robot pose, m, rad.
        goal : array_like or None
            Goal position ``(x, y)`` in m, or ``None`` when it is unknown.
        update : MapUpdate or sequence of MapUpdate, optional
            What the map updates since the previous step changed (``OccupancyMapper.update``
            returns one per scan); lets the planner update its inflated map incrementally instead
            of diffing the whole grid. Omit it to diff.

        Raises
        ------
        OutsideMap
            The robot or the goal is outside the map.
        StartOccupied
            The robot stands in a cell the known map holds occupied.
        """
        return self._step(known, pose, goal, update, time.perf_counter())

    def _step(self, known, pose, goal, update, t0) -> Decision:
        """:meth:`step` from its start time ``t0`` (the full path, any case)."""
        if self._shape != known.data.shape:
            self._setup(known)
        if self._status in TERMINAL:
            return self._decision(self._status, False, t0, "already finished")
        cur = _cell_of(known, pose.x, pose.y)
        if cur is None:
            raise OutsideMap(f"robot position ({pose.x:.3f}, {pose.y:.3f}) m is outside the map")
        if known.data.item(cur) >= 50:
            raise StartOccupied(f"robot cell {cur} is occupied in the known map")
        goal_cell = None
        if goal is not None:
            gx, gy = goal.tolist() if isinstance(goal, np.ndarray) else goal
            gx, gy = float(gx), float(gy)
            if self._goal_key == (gx, gy):
                goal_cell = self._goal_key_cell
            else:
                goal_cell = _cell_of(known, gx, gy) if math.isfinite(gx + gy) else None
                if goal_cell is None:
                    raise OutsideMap(f"goal ({gx:.3f}, {gy:.3f}) m is outside the map")
                self._goal_key, self._goal_key_cell = (gx, gy), goal_cell
            if math.hypot(pose.x - gx, pose.y - gy) <= self.params.goal_tolerance or (
                cur == goal_cell
            ):
                return self._finish(REACHED, t0, "goal reached")
        self._decisions += 1
        if self._decisions > self.params.max_decisions:
            return self._finish(TIMEOUT, t0, f"more than {self.params.max_decisions} steps")
        changed, nb = self._update_inflation(known, update)
        self._trail.append(cur)
        reason = self._needs_replan(known, cur, goal_cell, changed, nb)
        if not reason:
            return self._decision(MOVING, False, t0)
        if goal_cell is None or self._exploring:
            stamp(self._visited, np.array(self._trail), self._fp_visit)
            self._trail.clear()
            if reason == "local goal reached":
                self._retire_around(known, self._local)
        self._goal = goal_cell
        self.replans += 1
        status, why = self._replan(known, cur, goal_cell)
        if status in TERMINAL:
            return self._finish(status, t0, why)
        return self._decision(MOVING, True, t0, f"{reason}; {why}" if why else reason)

    def _replan(self, known, cur, goal_cell) -> tuple[str, str]:
        # every failed attempt excludes a disc of cells (or blocks unknown ones), so this ends
        for _ in range(256):
            self._exploring = False
            if goal_cell is None:
                out = self._select(known, cur)
            else:
                try:
                    out = self._plan_known_goal(known, cur, goal_cell)
                except (GoalOccupied, NoPathFound) as e:
                    # not provably unreachable while frontiers remain: the known map may still be
                    # wrong (noise) or incomplete, so explore and try the goal again later
                    self._exploring = True
                    out = self._select(known, cur)
                    if out == EXPLORED:
                        return UNREACHABLE, f"goal unreachable and no frontier left: {e}"
            if isinstance(out, str):
                return out, "nothing reachable left to explore" if out == EXPLORED else ""
            local, path = out
            refused = (
                self.path_filter is not None and local != goal_cell and not self.path_filter(path)
            )
            if refused or (len(path) <= 1 and local != goal_cell):
                # no progress possible towards this local goal: remember it and choose again
                self._mark_failed(local)
                if goal_cell is not None:
                    self._block_next_unknown(known, cur)
                    self._costmap.rebuild(known)
                continue
            self._set_path(known, path, local)
            return MOVING, ""
        if goal_cell is not None:
            return UNREACHABLE, "no progress towards the goal"
        return EXPLORED, "no reachable local goal makes progress"

    def _needs_replan(self, known, cur, goal_cell, changed: bool = True, nb=None) -> str:
        if self._path is None:
            return "no path"
        if goal_cell != self._goal:
            return "goal changed"
        idx = self._track(cur)
        if idx < 0:
            return "left the path"
        self._index = idx
        if idx >= len(self._path) - 1 or cur == self._local:
            return "local goal reached"
        if changed:
            if nb is None or self._path_lifted:
                ahead = self._path.cells[idx + 1 :]
            else:
                # only the path cells near the obstacles just seen can cut the rest of the path
                ahead = _path_hits_after(self._pidx, self._fp, nb, idx)
            if len(ahead) and self._blocked(known, ahead, cur).any():
                return "path cut by the map"
        return self._extra_replan_reason(known, cur)

    def _extra_replan_reason(self, known, cur) -> str:
        return ""

    def _track(self, cur) -> int:
        """Index of ``cur`` on the path at or after the last index, -1 if the robot left it."""
        j = int(self._pidx[cur])
        if j >= self._index:
            return j
        cells = self._path.cells
        d = np.abs(cells - np.asarray(cur)).max(axis=1)
        j = int(np.argmin(d))
        return j if d[j] <= 1 else -1

    def _set_path(self, known, path: Path, local) -> None:
        old = _NO_CELLS if self._path is None else as_cells(self._path.cells)
        self._path = path
        # a path through inflated cells lifted around the robot is re-checked in full (the lift
        # moves with the robot)
        self._path_lifted = bool(
            _reindex(self._pidx, old, as_cells(path.cells), self._costmap.mask)
        )
        self._local_xy = path.points[-1]
        self._index = 0
        self._local = (int(local[0]), int(local[1]))

    def abandon_local_goal(self) -> None:
        """The robot cannot get on along the path (its local controller gave up): forget the
        path, and unless it leads to the goal itself, mark its local goal failed, so that the
        next :meth:`step` plans again elsewhere."""
        if self._local is not None and self._local != self._goal:
            self._mark_failed(self._local)
        self._path = None

    def _mark_failed(self, cell) -> None:
        if cell is not None:
            stamp(self._failed, np.array([cell]), self._fp_failed)

    def _retire_around(self, known, cell) -> None:
        """Retire frontier cells that stayed frontier although the robot stood next to them.

        Cells within ``gain_radius`` of the reached local goal, and cells within ``retire_radius``
        in line of sight (close enough that the beams sample every cell), cannot be resolved from
        here; they no longer count as gain.
        """
        if cell is None:
            return
        from chainscout.core.raycast import visible_cells

        p = self.params
        res = known.resolution
        retire = min(p.retire_radius, 0.5 * p.scan_range)
        rad = max(int(math.ceil(max(p.gain_radius, retire) / res)), 1)
        r0, c0 = max(cell[0] - rad, 0), max(cell[1] - rad, 0)
        r1, c1 = min(cell[0] + rad + 1, known.rows), min(cell[1] + rad + 1, known.cols)
        sub = known.with_data(known.data[r0:r1, c0:c1])
        f = frontier_mask(sub)
        g = max(int(math.ceil(p.gain_radius / res)), 1)
        near = np.zeros_like(f)
        near[
            max(cell[0] - g - r0, 0) : cell[0] + g + 1 - r0,
            max(cell[1] - g - c0, 0) : cell[1] + g + 1 - c0,
        ] = True
        if retire > 0:
            xy = known.cell_to_world(cell)
            seen = visible_cells(
                sub.occupied_mask | sub.unknown_mask,
                res,
                (*sub_origin(known, r0, c0), known.origin[2]),
                xy,
                retire,
            )
            near |= seen
        self._retired[r0:r1, c0:c1] |= f & near

    def _block_next_unknown(self, known, cur) -> None:
        """After a stall, treat the unknown cells around the robot as blocked (they stay unseen)."""
        r, c = cur
        r0, r1 = max(r - 1, 0), min(r + 2, known.rows)
        c0, c1 = max(c - 1, 0), min(c + 2, known.cols)
        self._stalled[r0:r1, c0:c1] |= known.unknown_mask[r0:r1, c0:c1]
        self._costmap.extra_obstacles[r0:r1, c0:c1] |= known.unknown_mask[r0:r1, c0:c1]

    # -- keep-out zones ---------------------------------------------------------------------------
    @property
    def keep_out(self) -> np.ndarray | None:
        """The cells held blocked on top of the known map (:meth:`set_keep_out`), or None."""
        return self._keep_out

    def route_avoiding(self, known: OccupancyGrid, pose: Pose2D, goal, keep_out) -> Path | None:
        """The route to ``goal`` that a search finds with the cells of ``keep_out`` blocked too.

        Parameters
        ----------
        known : OccupancyGrid
            The known map.
        pose : Pose2D
            Robot pose, m, rad.
        goal : array_like
            Goal ``(x, y)``, m.
        keep_out : numpy.ndarray
            Bool mask (map shape) of cells to block, inflated by the robot radius like any
            obstacle.

        Returns
        -------
        Path or None
            The route (on the map's unknown-cell policy), or None when there is none or the
            robot itself stands in the inflated zone. The planner's state is not changed.
        """
        cm = self._ready_costmap(known)
        cur = _cell_of(known, float(pose.x), float(pose.y))
        goal_cell = _cell_of(known, float(goal[0]), float(goal[1]))
        if cur is None or goal_cell is None:
            return None
        block = np.zeros(known.shape, dtype=bool)
        ks = np.argwhere(np.asarray(keep_out, dtype=bool))
        if len(ks):
            stamp(block, ks, self._fp)
        if block[cur] or block[goal_cell]:
            return None
        grid = cm.planning_grid(known, cur)
        data = grid.data.copy()
        data[block] = 100
        p = self.params
        try:
            return astar(
                known.with_data(data),
                cur,
                goal_cell,
                unknown=p.unknown,
                unknown_cost=p.unknown_cost,
            )
        except (GoalOccupied, NoPathFound, StartOccupied):
            return None

    def set_keep_out(self, known: OccupancyGrid, keep_out) -> None:
        """Hold the cells of ``keep_out`` (bool mask, map shape) blocked on top of the known map,
        e.g. where a moving obstacle blocks a passage; ``None`` lifts them. The inflation is
        rebuilt and the path dropped, so the next :meth:`step` plans under the new zone."""
        cm = self._ready_costmap(known)
        self._keep_out = None if keep_out is None else np.asarray(keep_out, dtype=bool).copy()
        np.copyto(cm.extra_obstacles, self._stalled)
        if self._keep_out is not None:
            cm.extra_obstacles |= self._keep_out
        cm.rebuild(known)
        self._path = None

    def _finish(self, status, t0, reason) -> Decision:
        self._status = status
        return self._decision(status, False, t0, reason)

    def _decision(self, status, replanned, t0, reason="") -> Decision:
        xy = None if self._path is None else self._local_xy
        dt = time.perf_counter() - t0
        return _decision_of(status, self._local, xy, self._path, self._index, replanned, dt, reason)

    # -- selection ------------------------------------------------------------------------------
    @abc.abstractmethod
    def _plan_known_goal(self, known, cur, goal_cell):
        """Local goal cell and path towards a known goal; raises GoalOccupied/NoPathFound."""

    @abc.abstractmethod
    def _select(self, known, cur):
        """Local goal cell and path when the goal is unknown, or the status ``EXPLORED``."""


def sub_origin(grid: OccupancyGrid, r0: int, c0: int) -> tuple[float, float]:
    """World ``(x, y)`` of the lower-left corner of cell ``(r0, c0)``: the origin of a sub-grid."""
    ox, oy, yaw = grid.origin
    gx, gy = c0 * grid.resolution, r0 * grid.resolution
    c, s = math.cos(yaw), math.sin(yaw)
    return (ox + c * gx - s * gy, oy + s * gx + c * gy)


def _cell_of(grid: OccupancyGrid, x: float, y: float):
    """Cell ``(row, col)`` of a world point, or None outside the grid."""
    ox, oy, yaw = grid.origin
    dx, dy = x - ox, y - oy
    if yaw != 0.0:
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = c * dx + s * dy, -s * dx + c * dy
    col, row = math.floor(dx / grid.resolution), math.floor(dy / grid.resolution)
    if 0 <= row < grid.rows and 0 <= col < grid.cols:
        return (int(row), int(col))
    return None


def frontier_mask(known: OccupancyGrid) -> np.ndarray:
    """Known-free cells with at least one 4-neighbour unknown (Yamauchi's frontier cells)."""
    unk = known.unknown_mask
    near = np.zeros_like(unk)
    near[1:, :] |= unk[:-1, :]
    near[:-1, :] |= unk[1:, :]
    near[:, 1:] |= unk[:, :-1]
    near[:, :-1] |= unk[:, 1:]
    return known.free_mask & near


def _box_count(mask: np.ndarray, rad: int) -> np.ndarray:
    """Number of True cells in the ``(2 rad + 1)^2`` window around each cell."""
    s = np.pad(mask.astype(np.int32), ((rad + 1, rad), (rad + 1, rad))).cumsum(0).cumsum(1)
    k = 2 * rad + 1
    return s[k:, k:] - s[:-k, k:] - s[k:, :-k] + s[:-k, :-k]


class ExploratoryAStar(GridExplorer):
    """The paper's exploratory A*: local goals within the scan range, A* on the known map.

    With a known goal the optimistic route is kept between local goals and re-searched only when a
    map update blocks it (incremental re-planning by reuse of the previous search). With
    ``unknown="free"`` a route that is still open stays optimal on the current map as long as
    cells only ever got more expensive (newly seen obstacles); when some cell may have become
    cheaper since the route was planned (an obstacle cleared by the mapper, a rebuilt costmap, or
    the robot inside the inflated band, where the footprint lift moves with it) the route is
    checked against a fresh search and kept only if it is still as short, so ties keep the old
    route. Every route the robot follows is therefore optimal on the map as known when it
    re-planned. (With ``unknown="penalised"`` unknown cells get cheaper as they are seen, and the
    kept route is a heuristic.)

    Parameters
    ----------
    params : ExplorationParams, optional
    heading_hint : float, optional
        Approximate goal direction (rad, world frame) for goal-unknown exploration.
    """

    def reset(self) -> None:
        super().reset()
        self._route: Path | None = None
        self._route_goal = None
        self._ridx: np.ndarray | None = None
        self._route_state: tuple[int, int] | None = None
        self._route_relax = -1
        # squared goal tolerance, cells of m^2, a little above the exact test's so that
        # _quiet_step leaves the boundary to the full path (math.hypot may round differently)
        tol = self.params.goal_tolerance
        self._tol2 = (tol * (1.0 + 1e-9) + 1e-12) ** 2
        # the compiled step stands for the full one only while its checks and hooks are these
        cls = type(self)
        self._quiet_ok = (
            cls._needs_replan is GridExplorer._needs_replan
            and cls._extra_replan_reason is GridExplorer._extra_replan_reason
            and cls._new_obstacles is GridExplorer._new_obstacles
            and cls._update_inflation is GridExplorer._update_inflation
        )
        self.searches = 0
        self.verified = 0
        self._quiet: tuple | None = None

    def step(self, known: OccupancyGrid, pose: Pose2D, goal=None, update=None) -> Decision:
        """See :meth:`GridExplorer.step`.

        Most steps keep their path (one re-plan in about twenty steps in E1): those with a known
        goal and one queued map update are decided by one compiled call (:func:`_quiet_step`)
        with the same outcome as the full path, which takes every other case and every step the
        call cannot clear.
        """
        t0 = time.perf_counter()
        q = self._quiet
        if q is None or q[0] is not self._path:
            q = self._quiet_state()
        if (
            q is not None
            and update is not None
            and type(goal) is np.ndarray
            and self._decisions < self.params.max_decisions
            and self._shape == known.data.shape
            and not isinstance(update, (list, tuple))
            and goal.shape == (2,)
            and goal.dtype is _F64  # the kernel's compiled signature (no compile mid-run)
        ):
            ox, oy, yaw = known.origin
            if yaw == 0.0:
                pending = q[1]
                j, row, col, applied = _quiet_step(
                    q[2], known.data, q[3], as_cells(update.newly_occupied), goal, pose.x,
                    pose.y, ox, oy, known.resolution, q[4], q[5], self._index, not pending,
                    q[6], as_cells(update.newly_free), as_cells(update.newly_unknown),
                )  # fmt: skip
                if j >= 0:
                    # what the full path does on such a step: count it, take in the update
                    # (applied now, as a sync of it alone would, or queued as
                    # InflationCostmap.queue does), keep the trail
                    self._decisions += 1
                    if not applied:
                        pending.append(update)
                    self._trail.append((row, col))
                    self._index = j
                    dt = time.perf_counter() - t0
                    return _decision_of(
                        MOVING, self._local, self._local_xy, self._path, j, False, dt, ""
                    )
        return self._step(known, pose, goal, update, t0)

    def _step(self, known, pose, goal, update, t0) -> Decision:
        self._quiet = None  # the full step may change anything the compiled one relies on
        return super()._step(known, pose, goal, update, t0)

    def _quiet_state(self) -> tuple | None:
        """What :func:`_quiet_step` takes that stays the same until the next full step, or None
        when the planner is not in a state it can decide (no path, a lifted path, exploring,
        finished, a goal that is not the planned one, overridden checks, a costmap without
        its planning grid).

        Kept until the next full step (:meth:`_step` drops it) or until the path object
        changes (:meth:`restrict`, :meth:`abandon_local_goal`): nothing else changes the
        state it was built from. ``(path, pending, pidx, fp, qf, qi, buf)`` with
        ``qf = (gx, gy, tol2)``, ``qi = (gr, gc, n, lr, lc, reach)`` and ``buf`` the costmap's
        buffer of grids.
        """
        self._quiet = None
        path = self._path
        cm = self._costmap
        if (
            path is None
            or self._path_lifted
            or self._exploring
            or self._status != MOVING
            or self._goal is None
            or self._goal_key_cell != self._goal
            or not self._quiet_ok
            or cm is None
            or cm._plan is None
        ):
            return None
        gx, gy = self._goal_key
        gr, gc = self._goal
        lr, lc = self._local
        qf = np.array([gx, gy, self._tol2], dtype=np.float64)
        qi = np.array([gr, gc, len(path.cells), lr, lc, cm.reach], dtype=np.int64)
        q = (path, cm._pending, self._pidx, self._fp, qf, qi, cm._buf)
        self._quiet = q
        return q

    @property
    def route(self) -> Path | None:
        """The kept route to the known goal (start = where it was planned), or None."""
        return self._route

    def _set_route(self, known, route: Path) -> None:
        old = _NO_CELLS
        if self._ridx is None or self._ridx.shape != known.shape:
            self._ridx = np.full(known.shape, -1, dtype=np.int32)
        elif self._route is not None:
            old = as_cells(self._route.cells)
        self._route = route
        _move_index(self._ridx, old, as_cells(route.cells))
        self._route_state = None

    def _scan_route(self, known, cur, j: int) -> tuple[bool, int]:
        """``(open, bad)`` of the kept route from its index ``j`` (see :func:`_route_state`)."""
        cm = self._costmap
        cm.sync(known)
        lim = self.params.scan_range / known.resolution
        return _route_state(
            cm.mask, known.data, self._route.cells, j, cur[0], cur[1], cm.reach, lim * lim
        )

    def _route_from(self, known, cur, goal_cell):
        """Index of ``cur`` on the kept route if the rest of it is still open, else -1.

        The whole rest of the route is checked against the current inflated map (every cell and
        every diagonal corner) in one compiled pass, so no record of which updates touched it is
        needed.
        """
        r = self._route
        self._route_state = None
        if r is None or self._route_goal != goal_cell or self._ridx.shape != known.shape:
            return -1
        j = int(self._ridx[cur])
        if j < 0:
            return -1
        is_open, bad = self._scan_route(known, cur, j)
        if not is_open:
            return -1
        self._route_state = (j, bad)
        return j

    def _plan_known_goal(self, known, cur, goal_cell):

        p = self.params
        cm = self._costmap
        j = self._route_from(known, cur, goal_cell)
        if j >= 0 and p.unknown == "free" and (cm.relaxations != self._route_relax or cm.mask[cur]):
            # some cell may have got cheaper: keep the open route only if no shorter one exists
            route = self._search_route(known, cur, goal_cell)
            self.searches += 1
            self.verified += 1
            kept = self._route.cells[j:]
            if route.length_cells < _octile_length(kept) - 1e-9:
                self._set_route(known, route)
                j = 0
            self._route_relax = cm.relaxations
        if j < 0:
            route = self._search_route(known, cur, goal_cell)
            self._set_route(known, route)
            self._route_goal = goal_cell
            self._route_relax = cm.relaxations
            self.searches += 1
            j = 0
        return self._route_prefix(known, cur, j)

    def _search_route(self, known, cur, goal_cell) -> Path:
        """A* route from ``cur`` to the goal on the planning grid (raises as :func:`astar`).

        With unknown cells free and nothing lifted around the robot the search reads the
        costmap's passability, kept current by its updates, instead of rebuilding it from the
        grid: the same search on the same passability, so the same route.
        """
        p = self.params
        cm = self._costmap
        if p.unknown == "free":
            pas = cm.passability(known, cur)
            if pas is not None:
                route = astar_on_passable(known, pas, cur, goal_cell, cm.passability_bits)
                if route is not None:
                    return route
        grid = cm.planning_view(known, cur)
        return astar(grid, cur, goal_cell, unknown=p.unknown, unknown_cost=p.unknown_cost)

    def _route_prefix(self, known, cur, j: int):
        """Local goal and path along the kept route from its index ``j`` (the robot's cell).

        The usable prefix is known free all the way and inside the scan range; it ends before the
        first cell that is not (:func:`_route_state`, reused from the open check when it ran on
        this route from ``j``).
        """
        route = self._route
        st = self._route_state
        if st is not None and st[0] == j:
            bad = st[1]
        else:
            cm = self._costmap
            cm.sync(known)
            lim = self.params.scan_range / known.resolution
            bad = _route_bad(
                cm.mask, known.data, route.cells, j, cur[0], cur[1], cm.reach, lim * lim
            )
        self._route_state = None
        cells = route.cells[j:]
        k = max(bad - 1, 0) if bad >= 0 else len(cells) - 1
        # the route's own cell centres (the numbers make_path would compute) and its octile
        # length counted the same way, without the array round trips
        pc = cells[: k + 1]
        straight, diag = _step_counts(pc)
        length = straight + SQRT2 * diag
        prefix = _make_path(
            pc,
            route.points[j : j + k + 1],
            float(length),
            float(length * known.resolution),
            route.expanded,
            route.time_s,
        )
        return (int(cells[k, 0]), int(cells[k, 1])), prefix

    def _select(self, known, cur):
        p = self.params
        grid = self.planning_grid(known, cur)
        rad_cells = p.scan_range / known.resolution
        # candidates live within R of the robot: score them on that window only
        m = int(math.ceil(rad_cells))
        r0, r1 = max(cur[0] - m, 0), min(cur[0] + m + 1, known.rows)
        c0, c1 = max(cur[1] - m, 0), min(cur[1] + m + 1, known.cols)
        # reachable = 4-connected to the robot through free cells of the window (the same
        # relation as 8-connected moves without corner cutting)
        win = grid.data[r0:r1, c0:c1]
        lab, _ = ndimage.label((win >= 0) & (win < 50))
        reach = lab == lab[cur[0] - r0, cur[1] - c0]
        gain = self._gain(known, (r0, r1, c0, c1))
        cand = reach & (gain >= p.min_gain) & ~self._failed[r0:r1, c0:c1]
        rr, cc = np.nonzero(cand)
        g = gain[rr, cc].astype(float)
        rr, cc = rr + r0, cc + c0
        d = np.hypot(rr - cur[0], cc - cur[1])
        inside = d <= rad_cells
        rr, cc, d, g = rr[inside], cc[inside], d[inside], g[inside]
        if rr.size and self.goal_filter is not None:
            ok = np.asarray(self.goal_filter(np.column_stack([rr, cc])), dtype=bool)
            rr, cc, d, g = rr[ok], cc[ok], d[ok], g[ok]
        if rr.size:
            score = d / rad_cells + p.gain_weight * g / g.max()
            score -= p.visited_penalty * self._visited[rr, cc]
            if self.heading_hint is not None:
                u_r, u_c = math.sin(self.heading_hint), math.cos(self.heading_hint)
                score += p.heading_weight * ((rr - cur[0]) * u_r + (cc - cur[1]) * u_c) / rad_cells
            j = int(np.argmax(score))
            target = (int(rr[j]), int(cc[j]))
        else:
            ctg = cost_to_go(grid, cur, unknown="blocked")
            gain = self._gain(known)
            open_ = np.isfinite(ctg) & ~self._failed
            far = open_ & (gain >= p.min_gain)
            if not far.any():
                # completeness, down to slivers: a patch with less frontier than min_frontier
                # (about the robot's width) is a crack or a grazing-angle speck, not a way on
                width = 3 * p.robot_radius if p.min_frontier is None else p.min_frontier
                trip = max(math.ceil(width / known.resolution - 1e-9), 1)
                far = open_ & (gain >= trip)
            if far.any() and self.goal_filter is not None:
                fc = np.argwhere(far)
                far[tuple(fc[~np.asarray(self.goal_filter(fc), dtype=bool)].T)] = False
            if not far.any():
                return EXPLORED
            j = int(np.argmin(np.where(far, ctg, np.inf)))
            target = (j // known.cols, j % known.cols)
        self.searches += 1
        return target, astar(grid, cur, target, unknown="blocked")

    def _gain(self, known, box=None) -> np.ndarray:
        """Frontier cells (not retired) within ``gain_radius`` of each cell of ``box`` (or all)."""
        rad = max(int(round(self.params.gain_radius / known.resolution)), 1)
        h, w = known.shape
        r0, r1, c0, c1 = box if box is not None else (0, h, 0, w)
        # frontier cells need their neighbours, the window count its radius: pad both
        pr0, pc0 = max(r0 - rad - 1, 0), max(c0 - rad - 1, 0)
        pr1, pc1 = min(r1 + rad + 1, h), min(c1 + rad + 1, w)
        sub = known.with_data(known.data[pr0:pr1, pc0:pc1])
        f = frontier_mask(sub) & ~self._retired[pr0:pr1, pc0:pc1]
        cnt = _box_count(f, rad)
        return cnt[r0 - pr0 : r1 - pr0, c0 - pc0 : c1 - pc0]


def warm_up() -> None:
    """Load (or compile, once per machine) the compiled kernels so later steps time only the work."""
    from chainscout.planning.astar import warm_up as astar_warm_up
    from chainscout.planning.costmap import warm_up as costmap_warm_up

    astar_warm_up()
    costmap_warm_up()
    pidx = np.full((3, 3), -1, dtype=np.int32)
    one = np.zeros((1, 2), dtype=np.int64)
    _path_hits_after(pidx, one, one, 0)
    _reindex(pidx, one, one, np.zeros((3, 3), bool))
    _step_counts(one)
    _step_counts(np.zeros((4, 2), np.int64)[1:3])
    _route_state(np.zeros((3, 3), bool), np.zeros((3, 3), np.int8), one, 0, 0, 0, 0, 1.0)
    _route_bad(np.zeros((3, 3), bool), np.zeros((3, 3), np.int8), one, 0, 0, 0, 0, 1.0)
    _move_index(pidx, one, one)
    g = np.zeros(2)
    d = np.zeros((3, 3), np.int8)
    qf, qi = np.zeros(3), np.array([0, 0, 1, 0, 0, 0], np.int64)
    cm = InflationCostmap((3, 3), 0.0)
    cm.rebuild(OccupancyGrid(d))
    _quiet_step(pidx, d, one, one, g, 0.5, 0.5, 0.0, 0.0, 1.0, qf, qi, 0, True, cm._buf, one,
                one)  # fmt: skip


def is_terminal(status: str) -> bool:
    """True for ``reached``, ``explored``, ``unreachable`` and ``timeout``."""
    return status in TERMINAL


__all__ = [
    "EXPLORED",
    "MOVING",
    "REACHED",
    "STATUSES",
    "TERMINAL",
    "TIMEOUT",
    "UNREACHABLE",
    "Decision",
    "ExplorationParams",
    "ExploratoryAStar",
    "GridExplorer",
    "follow_path",
    "footprint_offsets",
    "frontier_mask",
    "inflation_radius",
    "is_terminal",
    "make_path",
    "warm_up",
]
