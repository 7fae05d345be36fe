"""Chain deployment: robots stop one by one and become monitors that keep each other in view.

The team enters in single file; index 0 is the last robot (the tail), ``n - 1`` the leader. When
the tail's trigger holds, and the robot in front of it is in its view, it stops and becomes the
first monitor. From then on the lowest-index
robot still moving, ``k``, is checked against the monitor behind it, ``k - 1``, every control tick:
over its predicted next steps it must stay

* inside the monitor's field of view, ``|theta_LF| < theta_view`` with
  ``theta_LF = atan2(y_k - y_{k-1}, x_k - x_{k-1}) - theta_{k-1}`` (paper Eqs. 23-24),
* closer than ``d_robot`` (Eq. 25),
* in unobstructed line of sight on the KNOWN map, keeping ``los_margin`` from known obstacles
  (unknown cells block the view: a monitor cannot vouch for space nobody has seen).

Each limit is tightened by a safety margin. As soon as any predicted step would violate one, robot
``k`` stops where it is, while the link still holds, and becomes a monitor; then ``k + 1`` is
checked against it, and so on. The leader stops when its exploration ends or when it is the last
mover and would break the chain. Because a robot only stops while its link holds and monitors do not
move, every monitor keeps its predecessor in view from then on (unless the known map later shows an
obstacle across the link, which :meth:`ChainSupervisor.links` reports).

With ``placement: coverage`` the caller may also stop robot ``k`` earlier, at the point of its
way with the best marginal coverage (:mod:`.deployment`), while its link and its successor's hold
(``stop_here``); and, when the leader is the last mover, hold it at the end of its link instead of
stopping it (``hold_last``) so that it explores what the link still reaches
(:func:`within_reach`).

Everything here is a pure function of poses and a line-of-sight predicate, except the small
:class:`ChainSupervisor` that remembers who has stopped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.errors import ConfigError

MOVING = "moving"
MONITOR = "monitor"

TRIGGERS = ("entered", "point", "time")
PLACEMENTS = ("coverage", "link")

REASON_TRIGGER = "tail-trigger"
REASON_VIEW = "leaving-view"
REASON_EXPLORATION = "exploration-ended"
REASON_CHAIN_LIMIT = "chain-limit"
REASON_SETTLED = "settled"
REASON_BLOCKED = "blocked"
REASON_REPAIR = "repair"
REASON_COVERAGE = "coverage-best"

MAX_HOLDS = 50
"""Holds of the leader exploring in reach before it stops for good (``chain-limit``)."""

LineOfSight = Callable[[np.ndarray, np.ndarray], bool]
"""``los(a_xy, b_xy) -> bool``: True when the segment a-b is unobstructed (with margin)."""


def _need(cond: bool, name: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"chain.{name}: {msg}")


@dataclass(frozen=True)
class ChainParams:
    """Chain deployment parameters (paper Eqs. 23-25 plus line of sight).

    Attributes
    ----------
    trigger : str
        When the tail stops: ``entered`` (it travelled ``entered_distance``), ``point`` (within
        ``point_radius`` of ``point``) or ``time`` (at ``time_s``).
    entered_distance : float
        Travel of the tail that counts as having entered the area, m.
    point : tuple of float or None
        Deployment point ``(x, y)``, m (``point`` trigger).
    point_radius : float
        Radius around the deployment point, m.
    time_s : float
        Trigger time, s (``time`` trigger).
    theta_view : float
        Half field of view of a monitor, rad (Eq. 23).
    d_robot : float
        Furthest distance at which a monitor sees its successor, m (Eq. 25).
    distance_margin : float
        Subtracted from ``d_robot`` when predicting, m.
    angle_margin : float
        Subtracted from ``theta_view`` when predicting, rad.
    los_margin : float
        Clearance the line of sight keeps from known obstacles, m.
    horizon_steps : int
        Predicted steps checked against the constraints.
    unknown_blocks : bool
        Unknown regions of the known map block the line of sight (conservative) or only known
        obstacles do.
    deploy : bool
        Robots become monitors by the rules above; ``False``: none does until the leader's
        exploration ends (a lone robot, or a convoy that only travels).
    placement : str
        ``coverage``: a robot other than the tail stops at the point of its way (its recent
        positions and the route ahead) with the best marginal expected coverage among those
        that keep the link (:mod:`.deployment`), never later than the link rule; ``link``:
        where its link is about to break (the rule alone, the default: on held-out E3 maps the
        coverage rule has not yet covered more, see docs/results.md).
    candidate_spacing : float
        Spacing of the candidate points along the way, m.
    candidates_behind : float
        How far back along its own trail a robot's past positions stay candidates, m.
    score_every : float
        Time between two scorings of the candidates, s.
    min_gain : float
        A best candidate adding less expected coverage than this does not stop a robot early, m^2.
    accept_fraction : float
        Once the best point is behind a robot, it stops where its own gain reaches this
        fraction of the best, in (0, 1].
    arrive_radius : float
        A robot has arrived at its best point within this distance, m.
    ahead_bonus : float
        Candidates ahead of a robot score ``1 + ahead_bonus`` times their gain: from there the
        chain still reaches further, and what lies beyond them is still unknown (>= 0).
    min_spacing : float
        Candidates closer than this to the monitor behind are not taken (a robot stopping right
        behind a monitor spends the chain's reach for the few cells the monitor does not see), m.
    explore_in_reach : bool
        When the leader is the last robot moving, it explores the frontiers it can reach
        without breaking its link to the last monitor (held when a step would break it) and
        ends ``explored-in-reach``; ``False``: it stops there (``chain-limit``).
    reach_margin : float
        Extra margin under ``d_robot`` for the leader's goals and paths in reach, m.
    relay_distance : float
        Once every robot stands, each monitor after the tail may move up to this far forward
        along the convoy's route to a place adding at least ``min_gain`` more expected coverage,
        keeping both its links (distance and line of sight on the known map), m; 0: no relay
        moves (the default).
    """

    trigger: str = "entered"
    entered_distance: float = 1.5
    point: tuple[float, float] | None = None
    point_radius: float = 0.5
    time_s: float = 10.0
    theta_view: float = 2.0
    d_robot: float = 3.5
    distance_margin: float = 0.2
    angle_margin: float = 0.05
    los_margin: float = 0.05
    horizon_steps: int = 10
    unknown_blocks: bool = True
    deploy: bool = True
    placement: str = "link"
    candidate_spacing: float = 0.3
    candidates_behind: float = 1.0
    score_every: float = 0.5
    min_gain: float = 1.0
    accept_fraction: float = 0.85
    arrive_radius: float = 0.25
    min_spacing: float = 1.5
    ahead_bonus: float = 0.25
    explore_in_reach: bool = False
    reach_margin: float = 0.3
    relay_distance: float = 0.0

    def __post_init__(self):
        _need(
            self.trigger in TRIGGERS,
            "trigger",
            f"must be one of {', '.join(TRIGGERS)}; got {self.trigger!r}",
        )
        for name in ("entered_distance", "time_s", "distance_margin", "angle_margin", "los_margin"):
            v = getattr(self, name)
            _need(bool(np.isfinite(v) and v >= 0), name, f"must be >= 0, got {v!r}")
        _need(
            self.placement in PLACEMENTS,
            "placement",
            f"must be one of {', '.join(PLACEMENTS)}; got {self.placement!r}",
        )
        for name in (
            "candidates_behind",
            "min_gain",
            "reach_margin",
            "min_spacing",
            "ahead_bonus",
            "relay_distance",
        ):
            v = getattr(self, name)
            _need(bool(np.isfinite(v) and v >= 0), name, f"must be >= 0, got {v!r}")
        for name in ("candidate_spacing", "score_every", "arrive_radius"):
            v = getattr(self, name)
            _need(bool(np.isfinite(v) and v > 0), name, f"must be > 0, got {v!r}")
        _need(
            bool(0 < self.accept_fraction <= 1),
            "accept_fraction",
            f"must be in (0, 1], got {self.accept_fraction!r}",
        )
        _need(
            self.reach_margin + self.distance_margin < self.d_robot,
            "reach_margin",
            f"plus chain.distance_margin must be < chain.d_robot ({self.d_robot})",
        )
        for name in ("point_radius", "d_robot"):
            v = getattr(self, name)
            _need(bool(np.isfinite(v) and v > 0), name, f"must be > 0, got {v!r}")
        if self.point is not None:
            _need(
                len(self.point) == 2 and bool(np.all(np.isfinite(self.point))),
                "point",
                f"must be [x, y] in m, got {self.point!r}",
            )
        if self.trigger == "point":
            _need(self.point is not None, "point", "the 'point' trigger needs chain.point")
        _need(
            bool(0 < self.theta_view <= np.pi),
            "theta_view",
            f"must be in (0, pi] rad, got {self.theta_view!r}",
        )
        _need(
            self.distance_margin < self.d_robot,
            "distance_margin",
            f"must be < chain.d_robot ({self.d_robot}), got {self.distance_margin}",
        )
        _need(
            self.angle_margin < self.theta_view,
            "angle_margin",
            f"must be < chain.theta_view ({self.theta_view}), got {self.angle_margin}",
        )
        _need(
            1 <= self.horizon_steps <= 200,
            "horizon_steps",
            f"must be in [1, 200], got {self.horizon_steps}",
        )


def relative_bearing(monitor_pose, xy) -> np.ndarray | float:
    """Bearing of points ``xy`` seen from ``monitor_pose``, relative to its heading (Eq. 24).

    Parameters
    ----------
    monitor_pose : array_like
        ``(3,)`` ``[x, y, theta]`` of the robot behind, m and rad.
    xy : array_like
        ``(..., 2)`` positions of the robot in front, m.

    Returns
    -------
    float or numpy.ndarray
        ``theta_LF`` in [-pi, pi), rad.
    """
    m = np.asarray(monitor_pose, dtype=float)
    p = np.asarray(xy, dtype=float)
    return wrap_angle(np.arctan2(p[..., 1] - m[1], p[..., 0] - m[0]) - m[2])


def in_view(monitor_pose, xy, theta_view: float, d_robot: float) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. 23 and 25 for points ``xy`` (``(..., 2)``, m) seen from ``monitor_pose``.

    Returns
    -------
    angle_ok, distance_ok : numpy.ndarray
        Bool arrays of shape ``xy.shape[:-1]``.
    """
    m = np.asarray(monitor_pose, dtype=float)
    p = np.asarray(xy, dtype=float)
    dist = np.hypot(p[..., 0] - m[0], p[..., 1] - m[1])
    ang = np.abs(relative_bearing(m, p))
    return np.asarray(ang < theta_view), np.asarray(dist < d_robot)


def link_holds(
    monitor_pose,
    predicted_xy,
    params: ChainParams,
    los: LineOfSight,
    *,
    with_margins: bool = True,
) -> bool:
    """True when every predicted position stays in view of the monitor (Eqs. 23-25 and LOS).

    Parameters
    ----------
    monitor_pose : array_like
        ``(3,)`` pose of the monitor behind, m and rad.
    predicted_xy : array_like
        ``(H, 2)`` current and predicted positions of the robot in front, m.
    params : ChainParams
        Limits and margins.
    los : callable
        ``los(a_xy, b_xy) -> bool`` on the known map (margin applied by the callable).
    with_margins : bool
        Tighten ``theta_view`` and ``d_robot`` by their margins (prediction) or not (reporting).
    """
    pts = np.asarray(predicted_xy, dtype=float).reshape(-1, 2)
    tv = params.theta_view - (params.angle_margin if with_margins else 0.0)
    dr = params.d_robot - (params.distance_margin if with_margins else 0.0)
    a_ok, d_ok = in_view(monitor_pose, pts, tv, dr)
    if not (a_ok.all() and d_ok.all()):
        return False
    origin = np.asarray(monitor_pose, dtype=float)[:2]
    return all(los(origin, p) for p in pts)


def within_reach(monitor_xy, xy, params: ChainParams, los: LineOfSight) -> np.ndarray:
    """Which points ``xy`` (``(K, 2)``, m) the last monitor at ``monitor_xy`` keeps in reach:
    closer than ``d_robot`` less ``distance_margin`` and ``reach_margin`` (Eq. 25) and in line of
    sight on the known map. The field of view (Eq. 23) is left out: a standing monitor turns to
    face its successor, and the supervisor's per-step check holds the leader while it turns.
    """
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    m = np.asarray(monitor_xy, dtype=float).reshape(-1)[:2]
    lim = params.d_robot - params.distance_margin - params.reach_margin
    ok = np.hypot(pts[:, 0] - m[0], pts[:, 1] - m[1]) < lim
    for j in np.flatnonzero(ok):
        ok[j] = los(m, pts[j])
    return ok


def tail_triggered(params: ChainParams, tail_xy, travelled_m: float, time_s: float) -> bool:
    """Whether the tail's deployment trigger holds.

    Parameters
    ----------
    tail_xy : array_like
        ``(2,)`` tail position, m.
    travelled_m : float
        Distance the tail has travelled since the start, m.
    time_s : float
        Mission time, s.
    """
    if params.trigger == "entered":
        return travelled_m >= params.entered_distance
    if params.trigger == "time":
        return time_s >= params.time_s
    p = np.asarray(tail_xy, dtype=float)
    return bool(np.hypot(*(p - np.asarray(params.point, dtype=float))) <= params.point_radius)


@dataclass(frozen=True)
class ChainEvent:
    """A robot turned into a monitor.

    Attributes
    ----------
    time : float
        Mission time, s.
    robot : int
        Robot index (0 = tail).
    reason : str
        ``tail-trigger``, ``leaving-view``, ``coverage-best`` (at its best point),
        ``exploration-ended``, ``chain-limit``, ``settled``, ``blocked`` (the convoy made no
        progress and the rearmost mover stopped where it stood) or ``repair``.
    pose : tuple of float
        Pose where it stopped ``(x, y, theta)``, m and rad.
    """

    time: float
    robot: int
    reason: str
    pose: tuple[float, float, float]


@dataclass(frozen=True)
class LinkState:
    """State of the link from monitor ``i - 1`` to robot ``i`` at one instant.

    Attributes
    ----------
    angle_ok, distance_ok, los_ok : bool
        Eq. 23, Eq. 25 and line of sight (without the prediction margins).
    distance : float
        Distance between the two robots, m.
    bearing : float
        ``theta_LF`` (Eq. 24), rad.
    """

    angle_ok: bool
    distance_ok: bool
    los_ok: bool
    distance: float
    bearing: float

    @property
    def ok(self) -> bool:
        return self.angle_ok and self.distance_ok and self.los_ok


class ChainSupervisor:
    """Decides, tick by tick, which robot stops and becomes a monitor.

    Parameters
    ----------
    n_robots : int
        Team size; index 0 is the tail, ``n_robots - 1`` the leader.
    params : ChainParams
        Deployment parameters.
    """

    def __init__(self, n_robots: int, params: ChainParams):
        if n_robots < 1:
            raise ValueError(f"ChainSupervisor: n_robots must be >= 1, got {n_robots}")
        self.n = int(n_robots)
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Everyone moving again, in index order."""
        self.roles = [MOVING] * self.n
        self.events: list[ChainEvent] = []
        # the chain from the tail: index order until a lost robot is dropped (:meth:`drop`)
        # or a robot is moved into another place (:meth:`move_to`)
        self.order = list(range(self.n))
        self.held = False
        self.holds = 0

    # -- queries ------------------------------------------------------------------------------
    @property
    def monitors(self) -> list[int]:
        return [i for i, r in enumerate(self.roles) if r == MONITOR]

    def is_monitor(self, i: int) -> bool:
        return self.roles[i] == MONITOR

    @property
    def lowest_moving(self) -> int | None:
        """Index of the rearmost robot of the chain still moving (``None`` when all stopped)."""
        for i in self.order:
            if self.roles[i] == MOVING:
                return i
        return None

    def predecessor(self, i: int) -> int | None:
        """The robot behind ``i`` in the chain (``None`` for the tail or a dropped robot)."""
        if i not in self.order:
            return None
        j = self.order.index(i)
        return self.order[j - 1] if j > 0 else None

    def successor(self, i: int) -> int | None:
        """The robot in front of ``i`` in the chain (``None`` for the last or a dropped one)."""
        if i not in self.order:
            return None
        j = self.order.index(i)
        return self.order[j + 1] if j + 1 < len(self.order) else None

    def drop(self, i: int) -> tuple[int | None, int | None]:
        """Take robot ``i`` out of the chain (it was lost): its predecessor and successor become
        neighbours. Returns them (``None`` where there is none)."""
        a, b = self.predecessor(i), self.successor(i)
        if i in self.order:
            self.order.remove(i)
        return a, b

    def move_to(self, i: int, after: int | None, time_s: float, pose) -> ChainEvent:
        """Robot ``i`` took the place behind ``after``'s successor (``None``: at the tail) and
        stands there as a monitor (a repair)."""
        if i in self.order:
            self.order.remove(i)
        j = 0 if after is None else self.order.index(after) + 1
        self.order.insert(j, i)
        return self._stop(i, time_s, REASON_REPAIR, pose)

    @property
    def all_stopped(self) -> bool:
        return self.lowest_moving is None

    def _stop(self, i: int, time_s: float, reason: str, pose) -> ChainEvent:
        self.roles[i] = MONITOR
        p = np.asarray(pose, dtype=float)
        ev = ChainEvent(float(time_s), int(i), reason, (float(p[0]), float(p[1]), float(p[2])))
        self.events.append(ev)
        return ev

    # -- the decision -------------------------------------------------------------------------
    def update(
        self,
        time_s: float,
        poses,
        predictions,
        travelled,
        los: LineOfSight,
        leader_done: bool = False,
        *,
        stop_here: bool = False,
        hold_last: bool = False,
    ) -> list[ChainEvent]:
        """One decision tick.

        Parameters
        ----------
        time_s : float
            Mission time, s.
        poses : array_like
            ``(n, 3)`` current poses, m and rad.
        predictions : sequence of array_like
            Per robot, ``(H, 2)`` predicted positions over its next planned steps, m (the current
            position is added here).
        travelled : array_like
            ``(n,)`` distance travelled by each robot so far, m.
        los : callable
            Line-of-sight predicate on the known map.
        leader_done : bool
            The leader's exploration has ended (it stops now).
        stop_here : bool
            The rearmost moving robot (not the tail) stands at its best point
            (``placement: coverage``): it stops now if its link holds and its successor's does
            from it, over their predicted steps.
        hold_last : bool
            When the leader is the last robot moving and its link is about to break, it is
            held (:attr:`held` is set; the caller stops it and plans again) instead of stopped.

        Returns
        -------
        list of ChainEvent
            The robots that stopped during this tick.
        """
        P = np.asarray(poses, dtype=float).reshape(self.n, 3)
        out: list[ChainEvent] = []
        self.held = False
        lead = self.n - 1
        if leader_done and self.roles[lead] == MOVING:
            out.append(self._stop(lead, time_s, REASON_EXPLORATION, P[lead]))
        k = self.lowest_moving
        if k is None or not self.params.deploy:
            return out
        behind = self.predecessor(k)
        if behind is None:
            # The tail stops when its trigger holds AND it would see the robot in front of it now
            # and over that robot's predicted steps; otherwise the first link would be born broken.
            if tail_triggered(self.params, P[k, :2], float(np.asarray(travelled)[k]), time_s):
                f = self.successor(k)
                nxt = (
                    np.vstack(
                        [P[f, :2][None], np.asarray(predictions[f], dtype=float).reshape(-1, 2)]
                    )
                    if f is not None
                    else None
                )
                if nxt is None or link_holds(P[k], nxt, self.params, los):
                    out.append(self._stop(k, time_s, REASON_TRIGGER, P[k]))
            return out
        pred = np.vstack([P[k, :2][None], np.asarray(predictions[k], dtype=float).reshape(-1, 2)])
        if not link_holds(P[behind], pred, self.params, los):
            if k == lead and hold_last and self.holds < MAX_HOLDS:
                self.held = True
                self.holds += 1
                return out
            reason = REASON_CHAIN_LIMIT if k == lead else REASON_VIEW
            out.append(self._stop(k, time_s, reason, P[k]))
        elif stop_here:
            f = self.successor(k)
            if f is None or link_holds(
                P[k],
                np.vstack([P[f, :2][None], np.asarray(predictions[f], dtype=float).reshape(-1, 2)]),
                self.params,
                los,
            ):
                out.append(self._stop(k, time_s, REASON_COVERAGE, P[k]))
        return out

    def stop_blocked(self, time_s: float, poses) -> ChainEvent | None:
        """The convoy is deadlocked: the rearmost robot still moving stops where it stands and
        becomes a monitor (its link held at the last tick, as the supervisor would otherwise have
        stopped it). Returns the event, or ``None`` when everyone already stands."""
        k = self.lowest_moving
        if k is None:
            return None
        P = np.asarray(poses, dtype=float).reshape(self.n, 3)
        return self._stop(k, time_s, REASON_BLOCKED, P[k])

    def stop_all(self, time_s: float, poses, reason: str = REASON_SETTLED) -> list[ChainEvent]:
        """Turn every robot still moving into a monitor (end of the mission)."""
        P = np.asarray(poses, dtype=float).reshape(self.n, 3)
        return [
            self._stop(i, time_s, reason, P[i]) for i in range(self.n) if not self.is_monitor(i)
        ]

    def links(self, poses, los: LineOfSight) -> list[LinkState | None]:
        """Link states ``monitor -> robot in front`` along the chain (``i - 1 -> i`` for
        ``i = 1..n-1`` until a robot is dropped or moved; ``None`` where the robot behind is
        not a monitor). Margins are not applied: this is what holds, not a forecast."""
        P = np.asarray(poses, dtype=float).reshape(self.n, 3)
        out: list[LinkState | None] = []
        for a, i in zip(self.order[:-1], self.order[1:], strict=True):
            if not self.is_monitor(a):
                out.append(None)
                continue
            a_ok, d_ok = in_view(P[a], P[i, :2], self.params.theta_view, self.params.d_robot)
            out.append(
                LinkState(
                    angle_ok=bool(a_ok),
                    distance_ok=bool(d_ok),
                    los_ok=bool(los(P[a, :2], P[i, :2])),
                    distance=float(np.hypot(*(P[i, :2] - P[a, :2]))),
                    bearing=float(relative_bearing(P[a], P[i, :2])),
                )
            )
        return out


def grid_line_of_sight(grid, margin_m: float, unknown_blocks: bool = True) -> LineOfSight:
    """A line-of-sight predicate on an occupancy grid (the known map).

    Parameters
    ----------
    grid : core.grid.OccupancyGrid
        The map the monitors know.
    margin_m : float
        Clearance the segment keeps from blocking cells, m.
    unknown_blocks : bool
        Unknown regions block the view (the safe choice on a partially known map). Single unknown
        cells between LiDAR beams (a cell wide, inside seen space) are specks of the sampling, not
        regions; an erosion by one cell removes them before the test.
    """
    from scipy import ndimage

    from chainscout.core.raycast import line_of_sight

    occ = grid.occupied_mask
    if unknown_blocks:
        occ = occ | ndimage.binary_erosion(grid.unknown_mask, border_value=1)
    res, origin = grid.resolution, grid.origin

    def los(a_xy, b_xy) -> bool:
        return bool(line_of_sight(occ, res, origin, a_xy, b_xy, margin_m))

    return los
