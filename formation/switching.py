"""When a follower keeps the rigid formation of Eq. 2 and when it falls back to the column.

A follower in the rigid formation tracks its virtual robot at a fixed offset from its reference
robot (:func:`~chainscout.formation.virtual.virtual_pose`); in the column it tracks the point
``spacing`` back along the trail its reference robot left. The rigid formation needs room: its
virtual robot may stand beside the trail, where a wall or unexplored space can be.

Room (:func:`has_room`), on the KNOWN map:

- every cell within ``clearance`` (m) of the virtual robot's position is known free, and
- every cell within ``corridor`` (m) of the straight segment from the reference robot to the
  virtual robot is known free (the virtual robot is in plain sight of the reference robot, and a
  body can slide along that segment between the column and the formation).

The mission also tests the straight way from the follower to its rigid place the same way, and
counts a follower whose local controller finds no way there as without room.

Cells outside the map count as blocked. A lone unknown cell among known ones (a speck between
two LiDAR beams, whose 4-neighbours are all known) does not block, as in the chain's
line-of-sight test (:func:`~chainscout.formation.chain.grid_line_of_sight`).

Switching (:func:`next_state`), with hysteresis against chattering at a doorway:

- from the column to the rigid formation only once room has held for ``hold_time`` (s) without
  a break;
- back to the column at the first tick without room (a wall beside the trail must never be
  driven into while a timer runs out). The caller tests room both for the reference robot's pose
  now and for where it will be ``blend_time`` s ahead at its current velocity, so the way back
  begins before the wall is reached.

The virtual robot does not jump between the two places: its rigid share ``weight`` runs from 0
to 1 over ``blend_time`` s once the mode is rigid, and back to 0 over the same time once it is the
trail (:func:`blend`), so the follower is never handed a goal a third of a metre from where it was
a tick ago.

Everything here is a pure function of its arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RIGID = "rigid"
TRAIL = "trail"
MODES = (RIGID, TRAIL)


@dataclass(frozen=True)
class SwitchParams:
    """The room test and the hysteresis.

    Attributes
    ----------
    clearance : float
        Radius around the virtual robot in which every cell must be known free, m (> 0; the
        body radius plus a margin).
    corridor : float
        Half-width of the corridor along the segment from the reference robot to the virtual
        robot in which every cell must be known free, m (>= 0; 0 tests the segment itself).
    hold_time : float
        Time room must hold without a break before the rigid formation is taken, s (>= 0).
    blend_time : float
        Time the virtual robot takes to move between the trail and the rigid place, s (>= 0;
        0 jumps).
    """

    clearance: float = 0.25
    corridor: float = 0.15
    hold_time: float = 1.0
    blend_time: float = 1.0

    def __post_init__(self):
        for name in ("clearance", "corridor", "hold_time", "blend_time"):
            v = float(getattr(self, name))
            ok = math.isfinite(v) and (v > 0 if name == "clearance" else v >= 0)
            if not ok:
                rel = "> 0" if name == "clearance" else ">= 0"
                raise ValueError(f"SwitchParams.{name} must be {rel}, got {v!r}")
            object.__setattr__(self, name, v)


@dataclass(frozen=True)
class SwitchState:
    """A follower's formation mode and how long room has held without a break.

    Attributes
    ----------
    mode : str
        ``rigid`` or ``trail``.
    held : float
        Time room has held without a break, s.
    weight : float
        Rigid share of the virtual robot's place, in [0, 1] (0: on the trail, 1: rigid).
    """

    mode: str = TRAIL
    held: float = 0.0
    weight: float = 0.0


def next_state(state: SwitchState, room: bool, dt: float, params: SwitchParams) -> SwitchState:
    """The state after one tick of ``dt`` seconds with (``room``) or without room.

    Rigid once room has held for ``params.hold_time`` s (counting this tick); trail at once
    without room; the weight then moves towards the mode by ``dt / params.blend_time``.
    """
    if not room:
        return SwitchState(TRAIL, 0.0, blend(state.weight, TRAIL, dt, params.blend_time))
    held = state.held + dt
    # a tolerance against the rounding of summed ticks (ten 0.1 s ticks make 0.9999999999999999)
    mode = RIGID if state.mode == RIGID or held >= params.hold_time - 1e-9 else TRAIL
    return SwitchState(mode, held, blend(state.weight, mode, dt, params.blend_time))


def blend(weight: float, mode: str, dt: float, blend_time: float) -> float:
    """The rigid share after ``dt`` s moving towards ``mode`` (1 for rigid, 0 for trail) at
    ``1 / blend_time`` per second (at once with ``blend_time = 0``)."""
    target = 1.0 if mode == RIGID else 0.0
    if blend_time <= 0 or weight == target:
        return target
    step = dt / blend_time
    w = min(weight + step, 1.0) if target > weight else max(weight - step, 0.0)
    # a share within rounding of its end is the end (ten steps of 0.1 make 0.9999999999999999)
    return target if abs(w - target) < 1e-9 else w


def has_room(grid, ref_xy, virt_xy, params: SwitchParams) -> bool:
    """True when the known map leaves room for a virtual robot at ``virt_xy`` (see the module).

    Parameters
    ----------
    grid : core.grid.OccupancyGrid
        The known map.
    ref_xy, virt_xy : array_like
        Positions of the reference robot and of the virtual robot, m.
    params : SwitchParams
        The clearance around the virtual robot and the corridor to it.
    """
    a = np.asarray(ref_xy, dtype=float)[:2]
    b = np.asarray(virt_xy, dtype=float)[:2]
    res = grid.resolution
    reach = max(params.clearance, params.corridor)
    lo = np.minimum(a, b) - reach
    hi = np.maximum(a, b) + reach
    # the window of cells the test can touch, one cell wider for the speck rule
    (r0, c0), (r1, c1) = grid.world_to_cell(lo) - 1, grid.world_to_cell(hi) + 1
    rows = np.arange(r0 - 1, r1 + 2)
    cols = np.arange(c0 - 1, c1 + 2)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    vals = grid.value_at(np.stack([rr, cc], axis=-1))  # outside the map reads occupied
    unknown = vals < 0
    # a lone unknown cell (its 4-neighbours known) is a speck of the beam sampling
    nb = np.zeros_like(unknown)
    nb[1:-1, 1:-1] = unknown[:-2, 1:-1] | unknown[2:, 1:-1] | unknown[1:-1, :-2] | unknown[1:-1, 2:]
    blocked = (vals >= 50) | (unknown & nb)
    inner = (slice(1, -1), slice(1, -1))
    blocked, rr, cc = blocked[inner], rr[inner], cc[inner]
    if not blocked.any():
        return True
    centres = grid.cell_to_world(np.stack([rr[blocked], cc[blocked]], axis=-1))
    half = 0.5 * res
    if _square_distance(centres, b[None], half).min() <= params.clearance:
        return False
    # the segment, sampled at a quarter cell
    n = max(2, int(math.ceil(float(np.hypot(*(b - a))) / (0.25 * res))) + 1)
    seg = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return bool(_square_distance(centres, seg, half).min() > params.corridor)


def _square_distance(centres: np.ndarray, points: np.ndarray, half: float) -> np.ndarray:
    """``(M, P)`` distances (m) from ``points`` ``(P, 2)`` to the squares of half-side ``half``
    centred at ``centres`` ``(M, 2)``."""
    d = np.abs(centres[:, None, :] - points[None, :, :]) - half
    d = np.maximum(d, 0.0)
    return np.hypot(d[..., 0], d[..., 1])


def blended_virtual(trail_pose, rigid_pose, weight: float) -> np.ndarray:
    """The virtual robot ``weight`` of the way from its trail place to its rigid place.

    Positions are interpolated along the straight line, headings along the shorter turn; weight
    0 returns ``trail_pose`` and 1 ``rigid_pose`` (both ``[x, y, theta]``, m and rad).
    """
    a = np.asarray(trail_pose, dtype=float)
    b = np.asarray(rigid_pose, dtype=float)
    w = float(weight)
    dth = math.remainder(float(b[2] - a[2]), 2 * math.pi)
    xy = a[:2] + w * (b[:2] - a[:2])
    return np.array([xy[0], xy[1], math.remainder(float(a[2]) + w * dth, 2 * math.pi)])
