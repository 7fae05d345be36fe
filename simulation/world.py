"""The simulated world: the TRUE occupancy grid, the robots' true states and moving discs.

Object ids (used by the LiDAR's labels and by collision reports): robots are ``0 .. R-1`` in the
order given, dynamic discs ``R .. R+D-1``; the static map is ``STATIC_ID = -1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from chainscout.core.grid import OCCUPIED, OccupancyGrid
from chainscout.core.raycast import to_grid_units
from chainscout.core.types import Pose2D, State

STATIC_ID = -1


def _pose_row(s: State) -> np.ndarray:
    return s.pose.as_array()


@njit(cache=True)
def _disc_hits_occupied(occ, gx, gy, rc):
    """A disc of centre ``(gx, gy)`` and radius ``rc`` (cell units, cell ``(r, c)`` spans
    ``[c, c+1) x [r, r+1)``) overlaps an occupied cell of ``occ`` or leaves the grid: the
    squared distance from the centre to the closest point of each occupied square in the disc's
    window against ``rc**2``, the same comparisons as the array formulation it replaced (kept
    in its test)."""
    h, w = occ.shape
    if gx - rc < 0 or gy - rc < 0 or gx + rc > w or gy + rc > h:
        return True
    c0, c1 = int(math.floor(gx - rc)), int(math.floor(gx + rc)) + 1
    r0, r1 = int(math.floor(gy - rc)), int(math.floor(gy + rc)) + 1
    r0, c0, r1, c1 = max(r0, 0), max(c0, 0), min(r1, h), min(c1, w)
    rr = rc * rc
    for r in range(r0, r1):
        for c in range(c0, c1):
            if occ[r, c]:
                ex = max(max(float(c) - gx, gx - float(c + 1)), 0.0)
                ey = max(max(float(r) - gy, gy - float(r + 1)), 0.0)
                if ex * ex + ey * ey < rr:
                    return True
    return False


DISC_MODES = ("bounce", "waypoints")


@dataclass(frozen=True)
class DiscParams:
    """A moving disc obstacle.

    Attributes
    ----------
    radius : float
        Disc radius, m (> 0).
    speed : float
        Speed, m/s (>= 0).
    start : tuple of float
        Initial centre ``(x, y)``, m.
    mode : {"bounce", "waypoints"}
        ``bounce``: straight motion reflected off walls and the map border; ``waypoints``: cycle
        through ``waypoints`` at ``speed``.
    heading : float
        Initial direction of motion for ``bounce``, rad.
    waypoints : tuple of (x, y)
        Visited in order and then again from the first, m (``waypoints`` mode, at least one).
    """

    radius: float
    speed: float
    start: tuple[float, float]
    mode: str = "bounce"
    heading: float = 0.0
    waypoints: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"DiscParams.radius must be > 0 m, got {self.radius!r}")
        if not (math.isfinite(self.speed) and self.speed >= 0):
            raise ValueError(f"DiscParams.speed must be >= 0 m/s, got {self.speed!r}")
        if self.mode not in DISC_MODES:
            raise ValueError(f"DiscParams.mode must be one of {DISC_MODES}, got {self.mode!r}")
        st = tuple(float(v) for v in self.start)
        if len(st) != 2 or not all(math.isfinite(v) for v in st):
            raise ValueError(f"DiscParams.start must be finite (x, y), got {self.start!r}")
        object.__setattr__(self, "start", st)
        wps = tuple(tuple(float(v) for v in w) for w in self.waypoints)
        if any(len(w) != 2 or not all(math.isfinite(v) for v in w) for w in wps):
            raise ValueError("DiscParams.waypoints must be finite (x, y) pairs")
        if self.mode == "waypoints" and not wps:
            raise ValueError("DiscParams.waypoints needs at least one point in 'waypoints' mode")
        object.__setattr__(self, "waypoints", wps)
        if not math.isfinite(self.heading):
            raise ValueError(f"DiscParams.heading must be finite, got {self.heading!r}")


@dataclass
class DiscState:
    """Mutable state of one disc: centre (m), velocity (m/s) and next waypoint index."""

    xy: np.ndarray
    velocity: np.ndarray
    waypoint: int = 0


@dataclass
class World:
    """Ground truth of a simulation.

    Parameters
    ----------
    grid : OccupancyGrid
        The true map. Unknown cells (a ROS map's grey pixels) count as solid.
    robots : list of State
        True robot states, world frame.
    robot_radius : float or sequence of float
        Robot footprint radius (one for all or one per robot), m.
    discs : sequence of DiscParams
        Dynamic obstacles.
    """

    grid: OccupancyGrid
    robots: list[State]
    robot_radius: float | list[float] = 0.2
    discs: list[DiscParams] = field(default_factory=list)
    time: float = 0.0

    def __post_init__(self):
        data = self.grid.data.copy()
        data[self.grid.unknown_mask | self.grid.occupied_mask] = OCCUPIED
        data[~(self.grid.unknown_mask | self.grid.occupied_mask)] = 0
        self.grid = self.grid.with_data(data)
        self.occupied = self.grid.occupied_mask
        self.robots = [s if isinstance(s, State) else State(s) for s in self.robots]
        # the robots' poses and states as arrays, with the (immutable) State objects they were
        # read from
        self._arrays: list[tuple[list, np.ndarray] | None] = [None, None]
        r = self.robot_radius
        radii = [float(r)] * len(self.robots) if np.isscalar(r) else [float(v) for v in r]
        if len(radii) != len(self.robots) or not all(math.isfinite(v) and v >= 0 for v in radii):
            raise ValueError("World.robot_radius must be >= 0 m, one value or one per robot")
        self.radii = np.array(radii)
        self.discs = list(self.discs)
        self.disc_states: list[DiscState] = []
        for k, d in enumerate(self.discs):
            xy = np.array(d.start)
            if self.disc_hits_static(xy, d.radius):
                raise ValueError(f"disc {k} starts inside a wall at {d.start}")
            if d.mode == "bounce":
                vel = d.speed * np.array([math.cos(d.heading), math.sin(d.heading)])
            else:
                vel = np.zeros(2)
            self.disc_states.append(DiscState(xy, vel, 0))

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_map_file(cls, path, robots, robot_radius=0.2, discs=()) -> World:
        """World from a ROS ``.yaml`` or MovingAI ``.map`` file (unknown cells become solid)."""
        from chainscout.core.mapio import load_map

        return cls(load_map(path), list(robots), robot_radius, list(discs))

    @staticmethod
    def random_discs(
        grid: OccupancyGrid, n: int, radius: float, speed: float, rng: np.random.Generator
    ) -> list[DiscParams]:
        """``n`` bouncing discs at random free places with random headings (seeded by ``rng``)."""
        free = np.argwhere(~(grid.occupied_mask | grid.unknown_mask))
        if free.size == 0:
            raise ValueError("random_discs: the map has no free cell")
        probe = World(grid, [], 0.0)
        out: list[DiscParams] = []
        for _ in range(100 * max(n, 1)):
            if len(out) == n:
                break
            rc = free[rng.integers(free.shape[0])]
            xy = grid.cell_to_world(rc)
            heading = float(rng.uniform(-math.pi, math.pi))
            if not probe.disc_hits_static(xy, radius):
                out.append(
                    DiscParams(radius, speed, (float(xy[0]), float(xy[1])), "bounce", heading)
                )
        if len(out) < n:
            raise ValueError(f"random_discs: could only place {len(out)} of {n} discs")
        return out

    # -- state ------------------------------------------------------------------------------------
    @property
    def n_robots(self) -> int:
        return len(self.robots)

    def pose(self, i: int) -> Pose2D:
        return self.robots[i].pose

    def set_pose(self, i: int, pose: Pose2D) -> None:
        s = self.robots[i]
        self.robots[i] = State(pose, s.v, s.omega, s.vy)

    def set_state(self, i: int, state: State) -> None:
        self.robots[i] = state

    def _cached(self, k: int, row) -> np.ndarray:
        # States are frozen, so the same objects (held here, so their ids are not reused) in
        # the list mean the same numbers: a tick reads the poses many times between moves
        c = self._arrays[k]
        if (
            c is None
            or len(c[0]) != len(self.robots)
            or any(a is not b for a, b in zip(c[0], self.robots, strict=True))
        ):
            arr = np.array([row(s) for s in self.robots])
            arr.flags.writeable = False
            c = self._arrays[k] = (list(self.robots), arr)
        return c[1]

    def poses_array(self) -> np.ndarray:
        """``(R, 3)`` true poses ``[x, y, theta]`` (m, rad); a new array each call."""
        return self._cached(0, _pose_row).copy()

    def states_array(self) -> np.ndarray:
        """``(R, 6)`` true states ``[x, y, theta, v, vy, omega]``; a new array each call."""
        return self._cached(1, State.as_array).copy()

    def disc_id(self, k: int) -> int:
        """Object id of disc ``k``."""
        return self.n_robots + k

    def circles(self, exclude_robot: int | None = None):
        """Centres ``(K, 2)`` m, radii ``(K,)`` m and ids ``(K,)`` of robots and discs."""
        xy, rad, ids = [], [], []
        for i, s in enumerate(self.robots):
            if i != exclude_robot and self.radii[i] > 0:
                xy.append((s.pose.x, s.pose.y))
                rad.append(self.radii[i])
                ids.append(i)
        for k, d in enumerate(self.disc_states):
            xy.append(tuple(d.xy))
            rad.append(self.discs[k].radius)
            ids.append(self.disc_id(k))
        return (
            np.array(xy, dtype=float).reshape(-1, 2),
            np.array(rad, dtype=float),
            np.array(ids, dtype=np.int64),
        )

    # -- dynamics ---------------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance the discs by ``dt`` seconds (robots are moved by their controllers)."""
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be >= 0 s, got {dt!r}")
        for k, st in enumerate(self.disc_states):
            p = self.discs[k]
            if p.mode == "waypoints":
                self._step_waypoints(p, st, dt)
            else:
                self._step_bounce(p, st, dt)
        self.time += dt

    def _step_waypoints(self, p: DiscParams, st: DiscState, dt: float) -> None:
        budget = p.speed * dt
        for _ in range(len(p.waypoints) + 1):
            target = np.array(p.waypoints[st.waypoint])
            d = target - st.xy
            dist = float(np.hypot(*d))
            if dist > budget:
                st.velocity = d / dist * p.speed if dist > 0 else np.zeros(2)
                st.xy = st.xy + d / dist * budget
                return
            st.xy = target
            budget -= dist
            st.waypoint = (st.waypoint + 1) % len(p.waypoints)
            if budget <= 0:
                return

    def _step_bounce(self, p: DiscParams, st: DiscState, dt: float) -> None:
        v = st.velocity
        for cand, flip in ((v, (1, 1)), (v * (-1, 1), (-1, 1)), (v * (1, -1), (1, -1))):
            nxt = st.xy + cand * dt
            if not self.disc_hits_static(nxt, p.radius):
                st.xy = nxt
                st.velocity = v * np.array(flip, dtype=float)
                return
        st.velocity = -v

    # -- collisions -------------------------------------------------------------------------------
    def disc_hits_static(self, xy, radius: float) -> bool:
        """True when a disc (m) overlaps an occupied cell or leaves the map."""
        res = self.grid.resolution
        g = to_grid_units(np.asarray(xy, dtype=float), self.grid.origin, res)
        # the window scan is compiled: the discs' bounces and every robot's contacts ask it
        # several times a step, and the small numpy arrays of the window cost more than the test
        return bool(_disc_hits_occupied(self.occupied, float(g[0]), float(g[1]), radius / res))

    def robot_hits_static(self, i: int) -> bool:
        """True when robot ``i``'s footprint overlaps the true static map (or leaves it)."""
        s = self.robots[i].pose
        if self.radii[i] == 0:
            return bool(self.grid.is_occupied_world(s.xy))
        return self.disc_hits_static(s.xy, self.radii[i])

    def collisions(self, i: int) -> list[int]:
        """Ids of everything robot ``i`` overlaps: ``STATIC_ID``, other robots, discs."""
        out = [STATIC_ID] if self.robot_hits_static(i) else []
        xy, rad, ids = self.circles(exclude_robot=i)
        if ids.size:
            p = self.robots[i].pose.xy
            d = np.hypot(*(xy - p).T)
            out.extend(int(k) for k in ids[d < rad + self.radii[i]])
        return out

    def all_collisions(self) -> list[list[int]]:
        """``[collisions(i) for i in robots]``, with the circles read once and the distances of
        every robot to every circle in one array operation."""
        xy, rad, ids = self.circles()
        out = []
        P = self._cached(0, _pose_row)
        if ids.size and len(P):
            d = np.hypot(xy[None, :, 0] - P[:, None, 0], xy[None, :, 1] - P[:, None, 1])
            near = d < rad[None, :] + self.radii[:, None]
        for i in range(self.n_robots):
            hit = [STATIC_ID] if self.robot_hits_static(i) else []
            if ids.size:
                hit.extend(int(k) for k in ids[near[i] & (ids != i)])
            out.append(hit)
        return out
