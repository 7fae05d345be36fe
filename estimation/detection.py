"""Detecting neighbour robots in a LiDAR scan and associating them with relative filters.

A neighbour is a cylinder of known radius: a scan sees it as a short arc of points. The detector

1. splits the scan's returns into clusters where consecutive points jump apart,
2. drops clusters explained by the static map (most points within ``map_clearance`` of an occupied
   cell, using the grid's distance field) and clusters too large or too small for a robot,
3. fits a circle of the known radius to each remaining cluster (Gauss-Newton least squares) and
   returns the range and bearing of its centre with a covariance from the fit.

:func:`associate` assigns detections to neighbours by global nearest neighbour on the Mahalanobis
distance to each filter's predicted measurement, gated by a chi-square quantile.
:func:`analytic_scan` is an exact ray caster for circles and wall segments, to exercise all this
without a full simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from chainscout.core.errors import ConfigError
from chainscout.core.raycast import ray_circle_ranges
from chainscout.core.types import LidarScan, Pose2D
from chainscout.core.validation import check_nonneg, check_positive


@dataclass(frozen=True)
class DetectorParams:
    """Parameters of the robot detector.

    Attributes
    ----------
    robot_radius : float
        Radius of the robots' round body, m.
    jump_threshold : float
        Consecutive returns farther apart than this start a new cluster, m.
    min_points : int
        Fewest returns for a cluster to be fitted.
    radius_margin : float
        A cluster may span at most ``2 robot_radius + radius_margin``, m.
    map_clearance : float
        Returns within this distance of an occupied map cell count as static, m.
    static_fraction : float
        A cluster with at least this fraction of static returns is the map, in (0, 1].
    scan_range_sigma : float
        Range noise of one beam, m.
    max_fit_rms : float
        Largest RMS residual of the circle fit for a robot, m.
    range_sigma_floor : float
        Least standard deviation of a detection's range (shape and calibration), m.
    bearing_sigma_floor : float
        Least standard deviation of a detection's bearing, rad.
    """

    robot_radius: float = 0.2
    jump_threshold: float = 0.15
    min_points: int = 3
    radius_margin: float = 0.05
    map_clearance: float = 0.1
    static_fraction: float = 0.5
    scan_range_sigma: float = 0.01
    max_fit_rms: float = 0.03
    range_sigma_floor: float = 0.01
    bearing_sigma_floor: float = 0.005

    def __post_init__(self):
        check_positive(
            self,
            "robot_radius",
            "jump_threshold",
            "scan_range_sigma",
            "max_fit_rms",
            "range_sigma_floor",
            "bearing_sigma_floor",
            error=ConfigError,
        )
        check_nonneg(self, "radius_margin", "map_clearance", error=ConfigError)
        if not (isinstance(self.min_points, int) and self.min_points >= 3):
            raise ConfigError(
                f"DetectorParams.min_points must be an int >= 3, got {self.min_points!r}"
            )
        if not (0 < self.static_fraction <= 1):
            raise ConfigError(
                f"DetectorParams.static_fraction must be in (0, 1], got {self.static_fraction!r}"
            )


@dataclass(frozen=True, eq=False)
class Detection:
    """One detected robot, in the sensor frame.

    Attributes
    ----------
    range : float
        Distance to the robot's centre, m.
    bearing : float
        Direction of the centre, rad.
    cov : numpy.ndarray
        ``(2, 2)`` covariance of ``(range, bearing)``.
    centre : numpy.ndarray
        ``(2,)`` fitted centre, m.
    n_points : int
        Returns in the cluster.
    fit_rms : float
        RMS residual of the circle fit, m.
    time : float
        Scan time, s.
    """

    range: float
    bearing: float
    cov: np.ndarray
    centre: np.ndarray
    n_points: int
    fit_rms: float
    time: float = 0.0

    @property
    def z(self) -> np.ndarray:
        """``[range, bearing]``."""
        return np.array([self.range, self.bearing])


def segment_scan(points: np.ndarray, jump_threshold: float, wrap: bool = False) -> list:
    """Split ordered scan points into clusters of consecutive, close returns.

    Parameters
    ----------
    points : numpy.ndarray
        ``(M, 2)`` returns in beam order, m.
    jump_threshold : float
        Largest gap inside a cluster, m.
    wrap : bool
        The scan is a full circle: the last and the first cluster may join.

    Returns
    -------
    list of numpy.ndarray
        Index arrays into ``points``.
    """
    m = len(points)
    if m == 0:
        return []
    gaps = np.linalg.norm(np.diff(points, axis=0), axis=1) > jump_threshold
    starts = np.concatenate([[0], np.flatnonzero(gaps) + 1])
    ends = np.concatenate([starts[1:], [m]])
    clusters = [np.arange(s, e) for s, e in zip(starts, ends, strict=True)]
    if wrap and len(clusters) > 1 and np.linalg.norm(points[-1] - points[0]) <= jump_threshold:
        clusters[0] = np.concatenate([clusters[-1], clusters[0]])
        clusters.pop()
    return clusters


def fit_circle_known_radius(points: np.ndarray, radius: float, iterations: int = 15):
    """Least-squares centre of a circle of known radius through an arc seen from the origin.

    Parameters
    ----------
    points : numpy.ndarray
        ``(M, 2)`` arc points, ``M >= 2``, sensor frame, m.
    radius : float
        Circle radius, m.
    iterations : int
        Gauss-Newton iterations.

    Returns
    -------
    centre : numpy.ndarray
        ``(2,)``, m.
    rms : float
        RMS of ``|p - c| - radius``, m.
    info : numpy.ndarray
        ``(2, 2)`` ``J^T J`` of the fit (covariance is ``sigma^2 inv(info)``).
    """
    p = np.asarray(points, dtype=float)
    mean = p.mean(axis=0)
    n = np.linalg.norm(mean)
    # the arc faces the sensor: the centre lies behind it, away from the origin
    c = mean + (mean / n if n > 0 else np.array([1.0, 0.0])) * radius * 0.7
    JtJ = np.eye(2)
    for _ in range(iterations):
        d = p - c
        # the row norms as np.linalg.norm(d, axis=1) computes them, without its dispatch
        dist = np.sqrt(np.add.reduce(d * d, axis=1))
        np.maximum(dist, 1e-12, out=dist)
        res = dist - radius
        J = -d / dist[:, None]
        JtJ = J.T @ J
        try:
            step = np.linalg.solve(JtJ + _TIKHONOV, -J.T @ res)
        except np.linalg.LinAlgError:
            break
        c = c + step
        # the norm of a vector is the root of its dot product (np.linalg.norm's own formula)
        if math.sqrt(step.dot(step)) < 1e-10:
            break
    d = p - c
    dist = np.sqrt(np.add.reduce(d * d, axis=1))
    res = dist - radius
    dist = np.maximum(dist, 1e-12)
    J = -d / dist[:, None]
    return c, float(np.sqrt(np.mean(res * res))), J.T @ J


#: The tiny ridge that keeps the circle fit's normal equations solvable.
_TIKHONOV = 1e-12 * np.eye(2)


def candidate_clusters(pts, static, clusters, min_points: int, static_fraction: float, limit):
    """Indices of the clusters that pass the detector's cheap tests, all clusters at once: at
    least ``min_points`` returns, a static fraction below ``static_fraction`` and no side of the
    bounding box longer than ``limit`` (m; a side never exceeds the cluster's extent, so walls
    go here). The same decisions as the tests cluster by cluster
    (:func:`candidate_clusters_loop`): counts and bounds are exact, and the fraction is the
    same count over the same length."""
    if not clusters:
        return []
    sizes = np.array([len(c) for c in clusters])
    order = np.concatenate(clusters)
    starts = np.concatenate([[0], np.cumsum(sizes[:-1])])
    q = pts[order]
    frac = np.add.reduceat(static[order].astype(float), starts) / sizes
    side = np.maximum.reduceat(q, starts, axis=0) - np.minimum.reduceat(q, starts, axis=0)
    ok = (sizes >= min_points) & ~(frac >= static_fraction) & ~(side.max(axis=1) > limit)
    return [int(k) for k in np.flatnonzero(ok)]


def candidate_clusters_loop(pts, static, clusters, min_points, static_fraction, limit):
    """The cluster-by-cluster formulation of :func:`candidate_clusters` (its test reference)."""
    out = []
    for k, idx in enumerate(clusters):
        if len(idx) < min_points:
            continue
        if np.mean(static[idx]) >= static_fraction:
            continue
        q = pts[idx]
        if np.max(q.max(axis=0) - q.min(axis=0)) > limit:
            continue
        out.append(k)
    return out


def detect_robots(
    scan: LidarScan,
    params: DetectorParams | None = None,
    grid=None,
    distance_field: np.ndarray | None = None,
) -> list:
    """Robots seen in one scan.

    Parameters
    ----------
    scan : LidarScan
        The scan; ``scan.pose`` places it on the map when ``grid`` is given.
    params : DetectorParams, optional
    grid : OccupancyGrid, optional
        Known static map; without it only the size and fit tests separate robots from walls.
    distance_field : numpy.ndarray, optional
        ``grid.distance_to_obstacles()`` computed once by the caller, m.

    Returns
    -------
    list of Detection
        Sorted by range.
    """
    prm = params if params is not None else DetectorParams()
    hits = np.asarray(scan.hits, dtype=bool) & np.isfinite(scan.ranges)
    order = np.argsort(scan.angles[hits], kind="stable")
    r = scan.ranges[hits][order]
    a = scan.angles[hits][order]
    pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
    span = (a[-1] - a[0]) if len(a) else 0.0
    full = len(a) > 1 and span + 2 * np.median(np.diff(a)) >= 2 * math.pi - 1e-9
    clusters = segment_scan(pts, prm.jump_threshold, wrap=full)
    static = np.zeros(len(pts), dtype=bool)
    if grid is not None and len(pts):
        dist = distance_field if distance_field is not None else grid.distance_to_obstacles()
        pose = scan.pose
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        world = np.column_stack(
            [pose.x + c * pts[:, 0] - s * pts[:, 1], pose.y + s * pts[:, 0] + c * pts[:, 1]]
        )
        rc = grid.world_to_cell(world)
        inside = grid.in_bounds(rc)
        d = np.full(len(pts), np.inf)
        d[inside] = dist[rc[inside, 0], rc[inside, 1]]
        # distances are between cell centres: allow half a cell of discretisation
        static = d <= prm.map_clearance + 0.5 * grid.resolution
    out = []
    R = prm.robot_radius
    sig2 = prm.scan_range_sigma**2
    limit = 2 * R + prm.radius_margin
    for k in candidate_clusters(pts, static, clusters, prm.min_points, prm.static_fraction, limit):
        idx = clusters[k]
        q = pts[idx]
        if np.max(np.linalg.norm(q[:, None, :] - q[None, :, :], axis=2)) > limit:
            continue
        centre, rms, info = fit_circle_known_radius(q, R)
        rng_c = float(np.hypot(centre[0], centre[1]))
        if rms > prm.max_fit_rms or rng_c <= float(np.min(np.hypot(q[:, 0], q[:, 1]))):
            continue
        try:
            cov_xy = sig2 * np.linalg.inv(info)
        except np.linalg.LinAlgError:
            continue
        b = math.atan2(centre[1], centre[0])
        T = np.array(
            [[centre[0] / rng_c, centre[1] / rng_c], [-centre[1] / rng_c**2, centre[0] / rng_c**2]]
        )
        cov = T @ cov_xy @ T.T + np.diag([prm.range_sigma_floor**2, prm.bearing_sigma_floor**2])
        out.append(Detection(rng_c, b, cov, centre, int(len(idx)), rms, float(scan.time)))
    out.sort(key=lambda d: d.range)
    return out


def associate(detections, predictions: dict, gate_probability: float = 0.997) -> list:
    """Assign detections to neighbours (global nearest neighbour, Mahalanobis, gated).

    Parameters
    ----------
    detections : sequence of Detection
    predictions : dict
        ``{neighbour_id: (zhat, Pz)}``: predicted ``(range, bearing)`` ``(2,)`` and its covariance
        from the state ``H P H^T`` ``(2, 2)``; each detection's own covariance is added.
    gate_probability : float
        Chi-square (2 dof) quantile of the gate; 1.0 accepts every pairing.

    Returns
    -------
    list of (int, object)
        ``(detection index, neighbour id)`` pairs, each side used at most once.
    """
    from chainscout.core.angles import wrap_angle

    ids = list(predictions)
    if not detections or not ids:
        return []
    gate = math.inf if gate_probability >= 1 else float(chi2.ppf(gate_probability, 2))
    cost = np.full((len(detections), len(ids)), np.inf)
    for k, det in enumerate(detections):
        for m, nid in enumerate(ids):
            zhat, Pz = predictions[nid]
            y = np.array([det.range - zhat[0], wrap_angle(det.bearing - zhat[1])])
            S = np.asarray(Pz) + det.cov
            d2 = float(y @ np.linalg.solve(S, y))
            if d2 <= gate:
                cost[k, m] = d2
    big = 1e12
    finite = np.where(np.isfinite(cost), cost, big)
    rows, cols = linear_sum_assignment(finite)
    return [(int(r), ids[c]) for r, c in zip(rows, cols, strict=True) if np.isfinite(cost[r, c])]


def analytic_scan(
    pose: Pose2D,
    circles=(),
    segments=(),
    angles=None,
    max_range: float = 8.0,
    range_sigma: float = 0.0,
    rng: np.random.Generator | None = None,
    time: float = 0.0,
) -> LidarScan:
    """Exact ray cast against circles (robots) and line segments (walls).

    Parameters
    ----------
    pose : Pose2D
        Sensor pose in the world, m and rad.
    circles : array_like
        ``(K, 3)`` ``x, y, radius`` in the world, m.
    segments : array_like
        ``(L, 4)`` ``x0, y0, x1, y1`` in the world, m.
    angles : numpy.ndarray, optional
        Beam angles in the sensor frame; default 360 beams over the full circle.
    max_range : float
        Sensor range, m.
    range_sigma : float
        Gaussian range noise, m (needs ``rng``).
    rng : numpy.random.Generator, optional
    time : float
        Scan time, s.

    Returns
    -------
    LidarScan
        ``labels`` hold the circle index for robot returns and -1 for walls and misses.
    """
    if angles is None:
        angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    angles = np.asarray(angles, dtype=float)
    d = np.column_stack([np.cos(angles + pose.theta), np.sin(angles + pose.theta)])
    o = np.array([pose.x, pose.y])
    circ = np.asarray(circles, dtype=float).reshape(-1, 3)
    best, label = ray_circle_ranges(o, d, circ[:, :2], circ[:, 2], np.inf)
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    for x0, y0, x1, y1 in seg:
        e = np.array([x1 - x0, y1 - y0])
        w = np.array([x0, y0]) - o
        den = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[0] * (-e[1]) - w[1] * (-e[0])) / den
            u = (d[:, 0] * w[1] - d[:, 1] * w[0]) / den
        ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
        t = np.where(ok, t, np.inf)
        closer = t < best
        best[closer] = t[closer]
        label[closer] = -1
    hits = best <= max_range
    ranges = np.where(hits, best, max_range)
    if range_sigma > 0:
        if rng is None:
            raise ValueError("analytic_scan: range_sigma > 0 needs a numpy Generator rng")
        ranges = np.where(hits, ranges + rng.normal(0.0, range_sigma, len(ranges)), ranges)
    label = np.where(hits, label, -1)
    return LidarScan(ranges, angles, hits, pose, float(max_range), float(time), label)
