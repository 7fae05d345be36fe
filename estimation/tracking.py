"""Moving-target tracking by the monitor chain.

1. Detection: scan points in the world frame that the static map does not explain (farther than
   ``static_distance`` from every occupied cell of the known map) are clustered (single linkage
   within ``cluster_radius``); each cluster gives one detection at its centroid, pushed away from
   the sensor by ``2 r / pi`` when the targets' radius ``r`` is known (the centroid of the half
   circle a sensor sees of a disc lies that far in front of its centre). With ``disc_fit_rms``
   the clusters are judged by their shape instead: a circle of radius ``r`` is fitted to the
   returns (:func:`fit_disc`); one that fits within ``disc_fit_rms`` gives its fitted centre; one
   that no single disc fits (or wider than ``max_extent``) but two do, split between consecutive
   returns in bearing at one of its widest gaps (:func:`split_discs`), gives two: two discs
   close together are two targets, not one between them; three or more returns that neither
   fits are no target (a stretch of wall or a corner the map does not hold yet).
2. Fusion across monitors: detections of different monitors closer than ``merge_distance`` are one
   target and are averaged.
3. Tracking: one constant-velocity Kalman filter (filterpy) per target, state
   ``[x, y, vx, vy]``; global-nearest-neighbour association (Hungarian,
   :func:`scipy.optimize.linear_sum_assignment`) inside a Mahalanobis gate; tentative tracks are
   confirmed after ``confirm_m`` hits in their first ``confirm_n`` steps; a track dies after
   ``max_misses`` consecutive misses *while in view*. A track whose predicted position no monitor
   sees is flagged unobserved and not counted as missed (nothing is known about it), and is
   dropped after ``max_unobserved_s``.

:func:`simulate_scene` and :func:`evaluate_tracking` build and score a simulated scene (a known
map, static monitors, discs on straight lines).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from chainscout.core.errors import ConfigError
from chainscout.core.grid import OccupancyGrid
from chainscout.core.raycast import cast_rays, ray_circle_ranges, visible_cells
from chainscout.core.validation import check_count, check_nonneg, check_positive


@dataclass(frozen=True)
class TrackerParams:
    """Parameters of detection and tracking.

    Attributes
    ----------
    static_distance : float  # m
        Points farther than this from every occupied cell of the known map are unexplained.
    cluster_radius : float  # m
        Points closer than this belong to one cluster.
    min_cluster_points : int
        Smaller clusters are noise.
    target_radius : float  # m
        Radius of the targets, for the centroid correction; 0 disables it.
    merge_distance : float  # m
        Detections of different monitors closer than this are merged.
    accel_sigma : float  # m/s^2
        Standard deviation of the white acceleration of the constant-velocity model.
    meas_sigma : float  # m
        Standard deviation of a detection's position.
    init_speed_sigma : float  # m/s
        Standard deviation of a new track's velocity.
    gate_chi2 : float
        Mahalanobis gate of association (9.21: 99 % of chi-square with 2 degrees of freedom).
    confirm_m, confirm_n : int
        A track is confirmed after ``confirm_m`` hits within its first ``confirm_n`` steps, else it
        is dropped.
    max_misses : int
        Consecutive in-view misses that end a confirmed track.
    max_unobserved_s : float  # s
        A track out of every monitor's view for longer is dropped.
    max_extent : float  # m
        Clusters wider than this (twice the largest distance of a point from their centroid) are
        not detections: a stretch of wall the map does not hold yet, not a target. 0 accepts
        every size.
    disc_fit_rms : float  # m
        Largest rms residual of a fitted disc (radius ``target_radius``) that counts as a fit;
        > 0 (with ``target_radius`` > 0) judges clusters by their shape (see the module notes).
        About 1.5 range-noise standard deviations. 0: every cluster of an admissible size is
        one detection at its corrected centroid.
    """

    static_distance: float = 0.25
    cluster_radius: float = 0.3
    min_cluster_points: int = 2
    target_radius: float = 0.0
    merge_distance: float = 0.5
    accel_sigma: float = 1.0
    meas_sigma: float = 0.08
    init_speed_sigma: float = 1.5
    gate_chi2: float = 9.21
    confirm_m: int = 3
    confirm_n: int = 5
    max_misses: int = 5
    max_unobserved_s: float = 5.0
    max_extent: float = 0.0
    disc_fit_rms: float = 0.0

    def __post_init__(self):
        check_positive(
            self,
            *("static_distance", "cluster_radius", "merge_distance", "accel_sigma"),
            *("meas_sigma", "init_speed_sigma", "gate_chi2", "max_unobserved_s"),
            error=ConfigError,
        )
        check_nonneg(self, "target_radius", "max_extent", "disc_fit_rms", error=ConfigError)
        check_count(
            self, "min_cluster_points", "confirm_m", "confirm_n", "max_misses", error=ConfigError
        )
        if self.confirm_m > self.confirm_n:
            raise ConfigError(
                f"TrackerParams.confirm_m ({self.confirm_m}) must be <= confirm_n "
                f"({self.confirm_n})"
            )


# -- detection ---------------------------------------------------------------------------------
def unexplained_points(
    points_world, known: OccupancyGrid, static_distance: float, distance: np.ndarray | None = None
) -> np.ndarray:
    """Mask ``(M,)`` of the points farther than ``static_distance`` (m) from every occupied cell
    of ``known``; points outside the map are not judged (False). ``distance`` is
    ``known.distance_to_obstacles()`` when the caller has it already."""
    p = np.asarray(points_world, dtype=float).reshape(-1, 2)
    cells = known.world_to_cell(p)
    inside = known.in_bounds(cells)
    out = np.zeros(len(p), dtype=bool)
    if not inside.any():
        return out
    dist = known.distance_to_obstacles() if distance is None else distance
    rc = cells[inside]
    out[inside] = dist[rc[:, 0], rc[:, 1]] > static_distance
    return out


def cluster_points(points, radius: float, min_points: int) -> list[np.ndarray]:
    """Single-linkage clusters (index arrays) of points closer than ``radius`` (m)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        return []
    pairs = cKDTree(p).query_pairs(radius, output_type="ndarray")
    adj = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
    n, lab = connected_components(adj, directed=False)
    groups = [np.flatnonzero(lab == k) for k in range(n)]
    return [g for g in groups if len(g) >= min_points]


def detect(
    points_world,
    sensor_xy,
    known: OccupancyGrid,
    params: TrackerParams,
    distance: np.ndarray | None = None,
) -> np.ndarray:
    """Detections ``(D, 2)`` (m) of moving objects in one monitor's scan points (world frame).

    ``distance`` is ``known.distance_to_obstacles()`` when the caller has it already.
    """
    p = np.asarray(points_world, dtype=float).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    dyn = p[unexplained_points(p, known, params.static_distance, distance)]
    sensor = np.asarray(sensor_xy, dtype=float).reshape(2)
    r = params.target_radius
    tol = params.disc_fit_rms
    shaped = tol > 0 and r > 0
    out = []
    for g in cluster_points(dyn, params.cluster_radius, params.min_cluster_points):
        q = dyn[g]
        c = q.mean(axis=0)
        wide = params.max_extent > 0 and 2 * np.max(np.hypot(*(q - c).T)) > params.max_extent
        # a fit needs three returns (fewer leave no residual to judge it by), a split three a side
        if shaped and len(q) >= 3:
            fc = None if wide else disc_of(q, sensor, r, tol)
            if fc is not None:
                out.append(fc)
                continue
            pair = split_discs(q, sensor, r, tol) if len(q) >= 6 else None
            if pair is not None:
                out.extend(pair)
            continue
        if wide:
            continue
        if r > 0:
            u = c - sensor
            nu = np.hypot(*u)
            if nu > 0:
                c = c + (2.0 * r / np.pi) * u / nu
        out.append(c)
    return np.array(out).reshape(-1, 2)


def fit_disc(points, sensor_xy, radius: float, iters: int = 10) -> tuple[np.ndarray, float]:
    """Centre (m) of the circle of known ``radius`` (m) that best fits ``points`` ``(M, 2)`` seen
    from ``sensor_xy``, and the rms of the residuals ``|p - c| - radius`` (m).

    Gauss-Newton from the centroid pushed away from the sensor by ``2 radius / pi`` (the
    half-circle centroid offset), so the fit starts on the far side of the returns, where a disc
    seen from outside has its centre. A centre that ends nearer the sensor than the returns'
    centroid (a concave fit: a wall corner, not a disc) gets an infinite rms.
    """
    c, rms, _ = _fit(points, sensor_xy, radius, iters)
    return c, rms


def disc_of(points, sensor_xy, radius: float, max_rms: float) -> np.ndarray | None:
    """The fitted centre (m) when ``points`` are a disc's returns, else None.

    They are when a circle of ``radius`` fits them within ``max_rms`` (m) and better than a
    straight line does: a short stretch of wall is also close to an arc of a circle, but closer
    to a line, while the returns off a disc seen whole span its diameter and bulge towards the
    sensor by its radius.
    """
    c, rms, line = _fit(points, sensor_xy, radius)
    return c if rms <= max_rms and rms < line else None


def _fit(points, sensor_xy, radius: float, iters: int = 10) -> tuple[np.ndarray, float, float]:
    """:func:`fit_disc`'s centre and rms, and the rms distance of the returns from their best
    straight line (m)."""
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    s = np.asarray(sensor_xy, dtype=float).reshape(2)
    cx, cy, rms, line = _fit_disc(p, float(s[0]), float(s[1]), float(radius), int(iters))
    return np.array([cx, cy]), rms, line


@njit(cache=True)
def _fit_disc(p, sx, sy, radius, iters):
    """:func:`fit_disc` compiled: ``(cx, cy, rms, line_rms)`` with the rms distance of the
    returns from their best straight line (a few microseconds instead of a hundred and fifty in
    numpy, for every cluster of every scan)."""
    n = p.shape[0]
    mx = 0.0
    my = 0.0
    for i in range(n):
        mx += p[i, 0]
        my += p[i, 1]
    mx /= n
    my /= n
    ux, uy = mx - sx, my - sy
    nu = math.hypot(ux, uy)
    cx, cy = mx, my
    if nu > 0:
        cx += 2.0 * radius / math.pi * ux / nu
        cy += 2.0 * radius / math.pi * uy / nu
    for _ in range(iters):
        # normal equations of the residuals |p - c| - radius, Jacobian -(p - c) / |p - c|
        a11 = a12 = a22 = b1 = b2 = 0.0
        for i in range(n):
            dx, dy = p[i, 0] - cx, p[i, 1] - cy
            d = max(math.hypot(dx, dy), 1e-9)
            jx, jy = -dx / d, -dy / d
            res = d - radius
            a11 += jx * jx
            a12 += jx * jy
            a22 += jy * jy
            b1 -= jx * res
            b2 -= jy * res
        det = a11 * a22 - a12 * a12
        if abs(det) < 1e-12:
            break
        ex = (a22 * b1 - a12 * b2) / det
        ey = (a11 * b2 - a12 * b1) / det
        cx += ex
        cy += ey
        if math.hypot(ex, ey) < 1e-6:
            break
    ss = 0.0
    for i in range(n):
        e = math.hypot(p[i, 0] - cx, p[i, 1] - cy) - radius
        ss += e * e
    rms = math.sqrt(ss / n)
    if math.hypot(cx - sx, cy - sy) <= nu:
        rms = math.inf
    # rms distance of the returns from their best straight line: the smaller eigenvalue of
    # their covariance
    sxx = sxy = syy = 0.0
    for i in range(n):
        dx, dy = p[i, 0] - mx, p[i, 1] - my
        sxx += dx * dx
        sxy += dx * dy
        syy += dy * dy
    sxx /= n
    sxy /= n
    syy /= n
    lam = 0.5 * (sxx + syy) - math.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
    return cx, cy, rms, math.sqrt(max(lam, 0.0))


def split_discs(
    points, sensor_xy, radius: float, max_rms: float, min_points: int = 3, gaps: int = 3
):
    """Two disc centres ``[c1, c2]`` (m) explaining ``points`` ``(M, 2)``, or None.

    The returns are ordered by bearing from the sensor; the cluster is cut at each of its
    ``gaps`` widest steps between consecutive returns (where one disc's returns end and the
    next's begin), each side with at least ``min_points`` returns (three: a disc fit with two
    has no residual to judge). The cut whose worse side fits best is kept if both sides fit
    within ``max_rms`` and the two centres are at least ``1.5 radius`` apart (two discs of
    that radius do not overlap by more than that).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    s = np.asarray(sensor_xy, dtype=float).reshape(2)
    n = len(p)
    if n < 2 * min_points:
        return None
    m = p.mean(axis=0) - s
    ang = np.arctan2(p[:, 1] - s[1], p[:, 0] - s[0]) - math.atan2(m[1], m[0])
    ang = (ang + math.pi) % (2 * math.pi) - math.pi
    q = p[np.argsort(ang, kind="stable")]
    step = np.hypot(*np.diff(q, axis=0).T)
    cuts = [
        k + 1 for k in np.argsort(-step, kind="stable") if min_points <= k + 1 <= n - min_points
    ]
    best = None
    for k in cuts[:gaps]:
        sides = [_fit(q[:k], s, radius), _fit(q[k:], s, radius)]
        # both sides a disc by disc_of's rule, and the two apart
        if not all(rms <= max_rms and rms < line for _, rms, line in sides):
            continue
        (c1, e1, _), (c2, e2, _) = sides
        if float(np.hypot(*(c1 - c2))) < 1.5 * radius:
            continue
        if best is None or max(e1, e2) < best[0]:
            best = (max(e1, e2), [c1, c2])
    return None if best is None else best[1]


def fuse_detections(per_monitor: Sequence[np.ndarray], merge_distance: float) -> np.ndarray:
    """Merge detections of several monitors (each ``(D_i, 2)``, m) closer than
    ``merge_distance`` into one (their mean)."""
    arrs = [np.asarray(d, dtype=float).reshape(-1, 2) for d in per_monitor]
    allp = np.concatenate(arrs) if arrs else np.zeros((0, 2))
    if len(allp) <= 1:
        return allp
    groups = cluster_points(allp, merge_distance, 1)
    return np.array([allp[g].mean(axis=0) for g in groups])


# -- tracking ----------------------------------------------------------------------------------
@dataclass
class Track:
    """One tracked target.

    Attributes
    ----------
    id : int
        Unique, never reused.
    kf : filterpy.kalman.KalmanFilter
        State ``[x, y, vx, vy]`` (m, m/s).
    confirmed : bool
    observed : bool
        False while no monitor sees its predicted position.
    """

    id: int
    kf: object = field(repr=False)
    born: float
    hits: int = 1
    age: int = 1
    misses: int = 0
    confirmed: bool = False
    observed: bool = True
    last_seen: float = 0.0

    @property
    def position(self) -> np.ndarray:
        """``[x, y]`` estimate, m."""
        return np.asarray(self.kf.x[:2]).ravel().copy()

    @property
    def velocity(self) -> np.ndarray:
        """``[vx, vy]`` estimate, m/s."""
        return np.asarray(self.kf.x[2:4]).ravel().copy()


class MultiTargetTracker:
    """Constant-velocity Kalman tracks with gated GNN association, M-of-N birth, death by misses.

    Parameters
    ----------
    params : TrackerParams
    dt : float
        Step between calls of :meth:`step`, s.
    """

    def __init__(self, params: TrackerParams | None = None, dt: float = 0.1):
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"MultiTargetTracker: dt must be > 0 s, got {dt!r}")
        self.params = params or TrackerParams()
        self.dt = float(dt)
        self.tracks: list[Track] = []
        self.time = 0.0
        self._next_id = 0
        q = self.params.accel_sigma**2
        d = self.dt
        self._F = np.array([[1, 0, d, 0], [0, 1, 0, d], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
        g = np.array([[d * d / 2, 0], [0, d * d / 2], [d, 0], [0, d]])
        self._Q = g @ g.T * q
        self._H = np.array([[1, 0, 0, 0], [0, 1, 0, 0]], dtype=float)
        self._R = np.eye(2) * self.params.meas_sigma**2

    def _new_track(self, z: np.ndarray) -> Track:
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.F, kf.Q, kf.H, kf.R = self._F.copy(), self._Q.copy(), self._H.copy(), self._R.copy()
        kf.x = np.array([z[0], z[1], 0.0, 0.0]).reshape(4, 1)
        s2 = self.params.init_speed_sigma**2
        kf.P = np.diag([self.params.meas_sigma**2] * 2 + [s2, s2])
        t = Track(self._next_id, kf, born=self.time, last_seen=self.time)
        self._next_id += 1
        return t

    def step(self, detections, in_view: Callable[[np.ndarray], np.ndarray] | None = None) -> list:
        """Advance one step with this step's fused detections ``(D, 2)`` (m).

        Parameters
        ----------
        detections : array_like
            ``(D, 2)`` detections in the world frame.
        in_view : callable, optional
            ``in_view(xy (N, 2)) -> bool (N,)``: whether any monitor sees a point. Tracks
            predicted outside every view are flagged unobserved instead of missed. Default: all
            in view.

        Returns
        -------
        list of Track
            The confirmed tracks after the update.
        """
        z = np.asarray(detections, dtype=float).reshape(-1, 2)
        z = z[np.all(np.isfinite(z), axis=1)]
        self.time += self.dt
        p = self.params
        for tr in self.tracks:
            tr.kf.predict()
        matched_t, matched_d = [], []
        if self.tracks and len(z):
            cost = np.full((len(self.tracks), len(z)), 1e9)
            for i, tr in enumerate(self.tracks):
                S = self._H @ tr.kf.P @ self._H.T + self._R
                Si = np.linalg.inv(S)
                y = z - tr.position
                d2 = np.einsum("ni,ij,nj->n", y, Si, y)
                ok = d2 <= p.gate_chi2
                cost[i, ok] = d2[ok]
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] < 1e9:
                    matched_t.append(r)
                    matched_d.append(c)
        mt, md = set(matched_t), set(matched_d)
        for r, c in zip(matched_t, matched_d, strict=True):
            tr = self.tracks[r]
            tr.kf.update(z[c].reshape(2, 1))
            tr.hits += 1
            tr.misses = 0
            tr.observed = True
            tr.last_seen = self.time
        unmatched = [i for i in range(len(self.tracks)) if i not in mt]
        if unmatched:
            pos = np.array([self.tracks[i].position for i in unmatched])
            seen = np.ones(len(unmatched), bool) if in_view is None else np.asarray(in_view(pos))
            for i, s in zip(unmatched, seen, strict=True):
                tr = self.tracks[i]
                tr.observed = bool(s)
                if s:
                    tr.misses += 1
        keep = []
        for tr in self.tracks:
            tr.age += 1
            if not tr.confirmed:
                if tr.hits >= p.confirm_m:
                    tr.confirmed = True
                elif tr.age >= p.confirm_n or tr.misses > p.confirm_n - p.confirm_m:
                    continue
            elif tr.misses > p.max_misses:
                continue
            if self.time - tr.last_seen > p.max_unobserved_s:
                continue
            keep.append(tr)
        self.tracks = keep
        for c in range(len(z)):
            if c not in md:
                self.tracks.append(self._new_track(z[c]))
        return [t for t in self.tracks if t.confirmed]


# -- simulated scene ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MovingDisc:
    """A disc target moving on a straight line at constant velocity between two times.

    Attributes
    ----------
    start : tuple  # m
        Position at ``t0``.
    velocity : tuple  # m/s
    radius : float  # m
    t0, t1 : float  # s
        The disc exists in ``[t0, t1]``.
    """

    start: tuple
    velocity: tuple
    radius: float = 0.25
    t0: float = 0.0
    t1: float = np.inf

    def position(self, t: float) -> np.ndarray | None:
        """Centre ``(2,)`` at time ``t`` (s), m; ``None`` outside ``[t0, t1]`` (the disc is absent)."""
        if t < self.t0 or t > self.t1:
            return None
        return np.asarray(self.start, dtype=float) + (t - self.t0) * np.asarray(self.velocity)


@dataclass(frozen=True, eq=False)
class TrackingScene:
    """A known map, static monitors and moving discs.

    Attributes
    ----------
    grid : OccupancyGrid
        The static map (true and known).
    monitors : numpy.ndarray
        ``(K, 3)`` monitor poses, m and rad.
    targets : tuple of MovingDisc
    max_range : float  # m
    n_beams : int
        Beams per 360-degree scan.
    range_noise : float  # m
    """

    grid: OccupancyGrid
    monitors: np.ndarray
    targets: tuple
    max_range: float = 12.0
    n_beams: int = 720
    range_noise: float = 0.01

    def scan_points(self, k: int, t: float, rng: np.random.Generator) -> np.ndarray:
        """World-frame end points ``(M, 2)`` of monitor ``k``'s scan at time ``t``."""
        q = self.monitors[k]
        a = q[2] + np.arange(self.n_beams) * (2 * np.pi / self.n_beams)
        occ = self.grid.occupied_mask
        r = cast_rays(occ, self.grid.resolution, self.grid.origin, q[:2], a, self.max_range)
        d = np.column_stack([np.cos(a), np.sin(a)])
        live = [(tg.position(t), tg.radius) for tg in self.targets]
        live = [(c, rad) for c, rad in live if c is not None]
        if live:
            centres = np.array([c for c, _ in live], dtype=float)
            s, _ = ray_circle_ranges(q[:2], d, centres, np.array([rad for _, rad in live]), np.inf)
            r = np.minimum(r, s)
        ok = r < self.max_range
        r = r + rng.normal(0.0, self.range_noise, size=r.shape)
        return q[:2] + r[ok, None] * d[ok]

    def visibility(self) -> np.ndarray:
        """``(H, W)`` bool union of the monitors' visible cells on the static map."""
        occ = self.grid.occupied_mask
        masks = [
            visible_cells(occ, self.grid.resolution, self.grid.origin, m[:2], self.max_range)
            for m in self.monitors
        ]
        return np.logical_or.reduce(masks)

    def target_in_view(self, c: np.ndarray, vis: np.ndarray) -> bool:
        """Whether the cell holding ``c`` (m) is in the visibility mask ``vis``."""
        rc = self.grid.world_to_cell(c)
        return bool(self.grid.in_bounds(rc) and vis[rc[0], rc[1]])


def simulate_scene() -> TrackingScene:
    """A 20 m x 10 m hall with a partition, three monitors and three discs on straight lines.

    One disc walks behind the partition where no monitor sees it for part of its run.
    """
    res = 0.1
    occ = np.zeros((100, 200), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[0:60, 120:122] = True  # partition, open at the top
    occ[75:100, 60:62] = True  # a short wall hanging from the top
    occ[30:34, 40:44] = True  # a pillar
    grid = OccupancyGrid.from_occupied(occ, res)
    monitors = np.array([[2.0, 2.0, 0.0], [9.0, 5.0, 0.0], [6.0, 8.5, 0.0]])
    targets = (
        MovingDisc((1.5, 6.0), (0.8, 0.0), 0.25, 0.0, 12.0),
        MovingDisc((10.0, 1.0), (0.0, 0.6), 0.25, 1.0, 12.0),
        # behind the partition, out of every view until it rises above y of about 6 m
        MovingDisc((15.0, 0.8), (0.0, 0.5), 0.25, 0.0, 14.0),
    )
    return TrackingScene(grid, monitors, targets)


@dataclass(frozen=True)
class TrackingReport:
    """Scores of :func:`evaluate_tracking`.

    Attributes
    ----------
    rmse_m : float
        RMS position error of confirmed tracks assigned to visible targets, m.
    id_switches : int
        Times a target's assigned track id changed.
    time_to_first_detection_s : list
        Per target, first confirmed assignment minus first time in view, s (None if never).
    unobserved_steps : list
        Per target, steps it existed but no monitor saw it (reported unobserved, not scored).
    missed_steps : list
        Per target, steps it was in view but no confirmed track was assigned to it.
    false_track_steps : int
        Confirmed track-steps assigned to no target.
    steps : int
    """

    rmse_m: float
    id_switches: int
    time_to_first_detection_s: list
    unobserved_steps: list
    missed_steps: list
    false_track_steps: int
    steps: int

    def summary(self) -> dict:
        """JSON-ready scores."""
        return {
            "rmse_m": self.rmse_m,
            "id_switches": self.id_switches,
            "time_to_first_detection_s": self.time_to_first_detection_s,
            "unobserved_steps": self.unobserved_steps,
            "missed_steps": self.missed_steps,
            "false_track_steps": self.false_track_steps,
            "steps": self.steps,
        }


def evaluate_tracking(
    scene: TrackingScene,
    duration: float,
    dt: float,
    rng: np.random.Generator,
    params: TrackerParams | None = None,
    assign_distance: float = 1.0,
) -> TrackingReport:
    """Run detection, fusion and tracking over a simulated scene and score it against the truth.

    A target counts as in view when any monitor's visibility (on the static map) covers its
    centre; out of view it is reported unobserved and no error is scored for it.
    """
    params = params or TrackerParams(target_radius=scene.targets[0].radius if scene.targets else 0)
    tracker = MultiTargetTracker(params, dt)
    vis = scene.visibility()
    g = scene.grid
    dist = g.distance_to_obstacles()

    def in_view(xy):
        rc = g.world_to_cell(xy)
        ok = g.in_bounds(rc)
        out = np.zeros(len(xy), dtype=bool)
        out[ok] = vis[rc[ok, 0], rc[ok, 1]]
        return out

    n = len(scene.targets)
    sq, n_err, switches, false_steps = 0.0, 0, 0, 0
    first_view = [None] * n
    first_det = [None] * n
    last_id = [None] * n
    unobserved = [0] * n
    missed = [0] * n
    steps = int(round(duration / dt))
    for k in range(1, steps + 1):
        t = k * dt
        dets = [
            detect(scene.scan_points(m, t, rng), scene.monitors[m, :2], g, params, dist)
            for m in range(len(scene.monitors))
        ]
        tracks = tracker.step(fuse_detections(dets, params.merge_distance), in_view)
        truth = [tg.position(t) for tg in scene.targets]
        visible = [c is not None and scene.target_in_view(c, vis) for c in truth]
        for i, c in enumerate(truth):
            if c is not None and not visible[i]:
                unobserved[i] += 1
            if visible[i] and first_view[i] is None:
                first_view[i] = t
        idx = [i for i in range(n) if visible[i]]
        if tracks and idx:
            tp = np.array([tr.position for tr in tracks])
            tc = np.array([truth[i] for i in idx])
            d = np.linalg.norm(tc[:, None, :] - tp[None, :, :], axis=2)
            rows, cols = linear_sum_assignment(d)
            assigned = set()
            for r, c in zip(rows, cols, strict=True):
                if d[r, c] > assign_distance:
                    continue
                i = idx[r]
                assigned.add(i)
                sq += d[r, c] ** 2
                n_err += 1
                tid = tracks[c].id
                if last_id[i] is not None and last_id[i] != tid:
                    switches += 1
                last_id[i] = tid
                if first_det[i] is None:
                    first_det[i] = t
            used_tracks = {
                cols[j] for j in range(len(rows)) if d[rows[j], cols[j]] <= assign_distance
            }
            false_steps += len(tracks) - len(used_tracks)
            for i in idx:
                if i not in assigned:
                    missed[i] += 1
        else:
            false_steps += len(tracks)
            for i in idx:
                missed[i] += 1
    ttfd = [
        None if (f is None or v is None) else round(f - v, 6)
        for f, v in zip(first_det, first_view, strict=True)
    ]
    return TrackingReport(
        rmse_m=float(np.sqrt(sq / n_err)) if n_err else float("nan"),
        id_switches=switches,
        time_to_first_detection_s=ttfd,
        unobserved_steps=unobserved,
        missed_steps=missed,
        false_track_steps=false_steps,
        steps=steps,
    )
