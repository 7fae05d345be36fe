"""Multi-view LiDAR fusion: planar scans from several poses merged into one world-frame point cloud.

Each view is a 2-D scan (points in its sensor frame), the pose its robot believes it scanned from,
and the sensor height. The views are lifted to 3-D Open3D clouds, the poses are refined by
registration and the clouds are merged, voxel-downsampled and cleaned of outliers.

Registration
------------
1. Pairwise point-to-point ICP (Open3D) between overlapping views, initialised from the relative
   pose of the estimates and run coarse-to-fine over ``FusionParams.icp_distances``. Planar scans
   have no usable surface normals, hence point-to-point. Every ICP result is projected to SE(2).
   A pair is accepted when its fitness reaches ``min_fitness``, its inlier RMSE stays below
   ``max_inlier_rmse``, it has at least ``min_correspondences`` inlier matches (sparse planar
   views can "fit" on a handful of points), and its correction of the initial relative pose stays
   within ``max_correction_m`` / ``max_correction_rad``; a loop pair must also agree with the
   chain of odometry registrations between its views (``loop_gate_sigma``).
2. A pose graph over all views (Open3D ``PoseGraph`` + ``global_optimization``,
   Levenberg-Marquardt): consecutive views give odometry edges, other overlapping pairs give loop
   edges. Edge information matrices
   come from ``get_information_matrix_from_point_clouds``, normalised per correspondence and
   scaled to the pair uncertainty ``pair_sigma_xy`` (SI units), with the translation block
   reweighted by the spread of the matched wall normals (point-to-point information alone is
   isotropic and would trust a corridor match along the corridor). While the edge the solution
   contradicts most has a planar chi-square above ``max_edge_chi2``, it is dropped and the graph
   is solved again. (Open3D's own line process is not used: it weighs edges against the initial
   estimate, whose errors are the pose noise itself, and would switch good edges off.)
3. The gauge: an extra anchor node fixed at the world origin is linked to every view by a prior
   edge carrying the view's estimated pose with the information of its covariance
   (``View.covariance``, else ``diag(prior_sigma**2)``). The scans fix the views' relative
   geometry; the priors fix where the whole set sits in the world (their weighted least-squares
   average) and hold views whose registrations all failed at their estimates.
4. The acceptance guard (pose graph only): a view whose correction has a squared Mahalanobis norm under its prior
   covariance above ``max_correction_chi2`` (99 % of chi-square with 3 degrees of freedom by
   default) is not moved: registration cannot justify a correction its own estimate rules out.
   Such views keep their estimated poses and are reported in ``FusionResult.rejected``.

All registration happens in the scan plane (z = 0); sensor heights only lift the output cloud.
Results are projected back to ``(x, y, yaw)``. Algorithms here do no I/O; :func:`write_cloud`,
:func:`write_top_down_png` and :func:`write_outputs` are the explicit writers.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from chainscout.core.angles import wrap_angle
from chainscout.core.errors import ChainscoutError, ConfigError
from chainscout.core.se2 import compose, inverse, relative, transform_points
from chainscout.core.validation import check_count

OUTLIER_METHODS = ("statistical", "radius", "none")
ICP_METHODS = ("point_to_point", "point_to_line")
GAUGES = ("priors", "best-view")


class FusionInputError(ChainscoutError, ValueError):
    """The views given to the fusion cannot be fused (no usable points, bad shapes, bad poses)."""


@dataclass(frozen=True)
class FusionParams:
    """Parameters of :func:`fuse_views`.

    Attributes
    ----------
    voxel_size : float  # m
        Voxel edge of the downsampling of each view (registration) and of the merged cloud.
    icp_distances : tuple of float  # m
        Maximum correspondence distances of the coarse-to-fine ICP, decreasing. The first must
        exceed the expected relative-pose error of two views at typical range (translation plus
        range times heading error); the last is a few voxels.
    icp_max_iterations : int
        ICP iterations per level.
    icp_method : str
        ``"point_to_point"`` or ``"point_to_line"``: Open3D's point-to-plane ICP with in-plane
        normals (each point's normal is the perpendicular of the line fitted to its scan
        neighbours within ``normal_radius``; the walls a planar LiDAR sees are vertical planes).
    normal_radius : float  # m
        Neighbourhood of the in-plane normal fit (``point_to_line`` only).
    min_fitness : float
        Smallest fraction of a view's points with a correspondence (at the finest distance) for
        a pairwise registration to be accepted, in [0, 1].
    max_inlier_rmse : float  # m
        Largest RMS distance of the inlier correspondences (within ``fitness_distance``) for a
        pairwise registration to be accepted; uniform residuals over the whole inlier distance
        would give ``fitness_distance / sqrt(3)``.
    min_correspondences : int
        Fewest inlier correspondences a pairwise registration needs to be accepted.
    max_correction_chi2 : float
        Largest squared Mahalanobis norm of a view's correction under its prior covariance; above
        it the view keeps its estimated pose (11.34 is the 99 % point of chi-square with 3
        degrees of freedom).
    fitness_distance : float  # m
        Correspondence distance at which fitness and inlier RMSE are measured: scan noise plus
        the spacing of neighbouring beams' end points at typical range.
    max_correction_m : float  # m
        Largest accepted change of a pair's relative translation by ICP (guards false minima).
    max_correction_rad : float  # rad
        Largest accepted change of a pair's relative heading by ICP.
    pair_max_distance : float  # m
        Views whose estimated positions are closer than this are registered as a pair.
    max_pairs_per_view : int
        Loop pairs per view (nearest first), on top of the consecutive pair.
    pair_sigma_xy : float  # m
        Translation standard deviation of one accepted pairwise registration (its heading
        uncertainty is this over the RMS range of the matched points).
    max_edge_chi2 : float
        After the pose-graph solve, registration edges whose planar residual has a squared
        Mahalanobis norm above this are dropped and the graph is solved again (7.81 is the 95 %
        point of chi-square with 3 degrees of freedom).
    loop_gate_sigma : float
        A loop registration is accepted only within this many standard deviations of the
        relative pose predicted by the odometry registrations between its views (by the
        estimated poses where that chain is broken).
    degenerate_ratio : float
        A pair whose matched wall normals spread less than this (smaller over larger eigenvalue
        of their scatter) is degenerate, like a corridor: loops are then not checked against
        an odometry chain through it.
    prior_sigma_xy : float  # m
        Standard deviation of the estimated positions (anchor prior edges).
    prior_sigma_theta : float  # rad
        Standard deviation of the estimated headings (anchor prior edges).
    min_points : int
        Views with fewer finite points are skipped (reported, not fused).
    outlier_method : str
        ``"statistical"``, ``"radius"`` or ``"none"``: outlier removal of the merged cloud.
    outlier_neighbors : int
        Neighbours of the statistical filter.
    outlier_std_ratio : float
        Standard-deviation ratio of the statistical filter.
    radius_m : float  # m
        Radius of the radius filter.
    radius_min_points : int
        Neighbours within ``radius_m`` a point needs to survive the radius filter.
    edge_prune_threshold : float
        Line-process weight below which a loop edge is pruned, in [0, 1).
    register : bool
        False merges at the estimated poses without registration.
    use_pose_graph : bool
        False keeps only the pairwise ICP of consecutive views chained from the first view (the
        plain ICP chain, for comparison).
    gauge : str
        Where each connected set of registered views sits in the world: ``"priors"``, the
        weighted average of the views' independent priors (the anchor edges alone), or
        ``"best-view"``, the view with the smallest prior covariance of each set keeps its
        estimate and the others are placed relative to it by the registrations. Use
        ``best-view`` when the estimates are correlated, as poses chained link by link are: their
        average then double-counts the same errors and carries no more absolute information than
        the best-known view.
    threads : int
        Open3D worker threads during the call (restored afterwards). With 1 the result is
        bit-for-bit reproducible; parallel reductions reorder floating-point sums.
    """

    voxel_size: float = 0.05
    icp_distances: tuple = (1.0, 0.4, 0.15, 0.06)
    icp_max_iterations: int = 30
    icp_method: str = "point_to_point"
    normal_radius: float = 0.3
    min_fitness: float = 0.3
    max_inlier_rmse: float = 0.08
    min_correspondences: int = 30
    max_correction_chi2: float = 11.34
    fitness_distance: float = 0.15
    max_correction_m: float = 1.0
    max_correction_rad: float = 0.35
    pair_max_distance: float = 6.0
    max_pairs_per_view: int = 4
    pair_sigma_xy: float = 0.03
    max_edge_chi2: float = 7.81
    loop_gate_sigma: float = 3.0
    degenerate_ratio: float = 0.1
    prior_sigma_xy: float = 0.3
    prior_sigma_theta: float = 0.07
    min_points: int = 10
    outlier_method: str = "statistical"
    outlier_neighbors: int = 10
    outlier_std_ratio: float = 3.0
    radius_m: float = 0.2
    radius_min_points: int = 3
    edge_prune_threshold: float = 0.25
    register: bool = True
    use_pose_graph: bool = True
    gauge: str = "priors"
    threads: int = 1

    def __post_init__(self):
        pos = {
            "voxel_size": self.voxel_size,
            "max_correction_m": self.max_correction_m,
            "max_correction_rad": self.max_correction_rad,
            "pair_max_distance": self.pair_max_distance,
            "prior_sigma_xy": self.prior_sigma_xy,
            "pair_sigma_xy": self.pair_sigma_xy,
            "max_edge_chi2": self.max_edge_chi2,
            "loop_gate_sigma": self.loop_gate_sigma,
            "degenerate_ratio": self.degenerate_ratio,
            "prior_sigma_theta": self.prior_sigma_theta,
            "outlier_std_ratio": self.outlier_std_ratio,
            "radius_m": self.radius_m,
            "normal_radius": self.normal_radius,
            "fitness_distance": self.fitness_distance,
            "max_inlier_rmse": self.max_inlier_rmse,
            "max_correction_chi2": self.max_correction_chi2,
        }
        for name, v in pos.items():
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"FusionParams.{name} must be > 0, got {v!r}")
        d = tuple(float(x) for x in self.icp_distances)
        if not d or not all(np.isfinite(x) and x > 0 for x in d):
            raise ConfigError(f"FusionParams.icp_distances must be positive, got {d!r}")
        if any(b > a for a, b in zip(d, d[1:], strict=False)):
            raise ConfigError(f"FusionParams.icp_distances must not increase, got {d!r}")
        object.__setattr__(self, "icp_distances", d)
        check_count(
            self,
            *("icp_max_iterations", "min_points", "outlier_neighbors", "radius_min_points"),
            *("threads", "min_correspondences"),
            error=ConfigError,
        )
        if int(self.max_pairs_per_view) != self.max_pairs_per_view or self.max_pairs_per_view < 0:
            raise ConfigError(
                f"FusionParams.max_pairs_per_view must be an integer >= 0, "
                f"got {self.max_pairs_per_view!r}"
            )
        if not 0.0 <= self.min_fitness <= 1.0:
            raise ConfigError(f"FusionParams.min_fitness must be in [0, 1], got {self.min_fitness}")
        if not 0.0 <= self.edge_prune_threshold < 1.0:
            raise ConfigError(
                f"FusionParams.edge_prune_threshold must be in [0, 1), "
                f"got {self.edge_prune_threshold}"
            )
        if self.gauge not in GAUGES:
            raise ConfigError(f"FusionParams.gauge must be one of {GAUGES}, got {self.gauge!r}")
        if self.icp_method not in ICP_METHODS:
            raise ConfigError(
                f"FusionParams.icp_method must be one of {ICP_METHODS}, got {self.icp_method!r}"
            )
        if self.outlier_method not in OUTLIER_METHODS:
            raise ConfigError(
                f"FusionParams.outlier_method must be one of {OUTLIER_METHODS}, "
                f"got {self.outlier_method!r}"
            )


@dataclass(frozen=True, eq=False)
class View:
    """One monitor's scan.

    Attributes
    ----------
    points : numpy.ndarray
        ``(M, 2)`` scan end points in the sensor frame, m (rows with NaN/inf are dropped).
    pose : numpy.ndarray
        ``(3,)`` estimated sensor pose ``[x, y, theta]`` in the world frame, m and rad.
    sensor_height : float
        Height of the scan plane above the floor, m (lifts the output cloud).
    name : str
        Label used in reports.
    covariance : numpy.ndarray or None
        ``(3, 3)`` covariance of ``pose`` (m², rad²); ``None`` takes the fusion parameters'
        ``prior_sigma_xy`` / ``prior_sigma_theta``.
    """

    points: np.ndarray
    pose: np.ndarray
    sensor_height: float = 0.0
    name: str = ""
    covariance: np.ndarray | None = None

    def __post_init__(self):
        p = np.asarray(self.points, dtype=float)
        if p.size == 0:
            p = p.reshape(0, 2)
        if p.ndim != 2 or p.shape[1] != 2:
            raise FusionInputError(f"View {self.name!r}: points must be (M, 2), got {p.shape}")
        q = np.asarray(self.pose, dtype=float).ravel()
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise FusionInputError(f"View {self.name!r}: pose must be 3 finite numbers, got {q}")
        if not np.isfinite(self.sensor_height):
            raise FusionInputError(f"View {self.name!r}: sensor_height must be finite")
        if self.covariance is not None:
            c = np.asarray(self.covariance, dtype=float)
            if c.shape != (3, 3) or not np.all(np.isfinite(c)):
                raise FusionInputError(f"View {self.name!r}: covariance must be a finite (3, 3)")
            c = 0.5 * (c + c.T)
            if np.linalg.eigvalsh(c)[0] <= 0:
                raise FusionInputError(f"View {self.name!r}: covariance must be positive definite")
            object.__setattr__(self, "covariance", c)
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "pose", q)
        object.__setattr__(self, "sensor_height", float(self.sensor_height))

    @classmethod
    def from_scan(cls, scan, sensor_height: float = 0.0, name: str = "") -> View:
        """View from a :class:`core.types.LidarScan` (its returns, at its pose)."""
        return cls(scan.points_sensor(), scan.pose.as_array(), sensor_height, name)

    def finite_points(self) -> np.ndarray:
        """The rows of ``points`` that are finite, ``(M', 2)``."""
        return self.points[np.all(np.isfinite(self.points), axis=1)]


@dataclass(frozen=True)
class PairResult:
    """Outcome of one pairwise registration (``source`` registered onto ``target``).

    Attributes
    ----------
    source, target : int
        View indices.
    kind : str
        ``"odometry"`` (consecutive views) or ``"loop"``.
    fitness : float
        Fraction of source points with a correspondence at the finest distance.
    inlier_rmse : float
        RMS distance of those correspondences, m.
    accepted : bool
        Whether the pair entered the pose graph.
    relative : numpy.ndarray
        ``(3,)`` registered pose of ``source`` in ``target``'s frame, m and rad.
    reason : str
        Why a pair was rejected (empty when accepted).
    """

    source: int
    target: int
    kind: str
    fitness: float
    inlier_rmse: float
    accepted: bool
    relative: np.ndarray = field(repr=False)
    reason: str = ""


@dataclass(frozen=True, eq=False)
class FusionResult:
    """Output of :func:`fuse_views`.

    Attributes
    ----------
    poses_initial : numpy.ndarray
        ``(K, 3)`` the views' estimated poses as given.
    poses : numpy.ndarray
        ``(K, 3)`` poses after registration (equal to the initial ones for skipped views or when
        registration did not run).
    used : numpy.ndarray
        ``(K,)`` bool, views that had usable points.
    skipped : dict
        ``{view index: reason}`` of views left out.
    pairs : list of PairResult
        Every attempted pairwise registration.
    cloud : numpy.ndarray
        ``(N, 3)`` merged, downsampled, cleaned world-frame cloud at the registered poses, m.
    cloud_initial : numpy.ndarray
        ``(N0, 3)`` the same at the estimated poses (before registration), m.
    view_points : list of numpy.ndarray
        Per used view, its ``(M, 2)`` finite sensor-frame points (for diagnostics).
    status : str
        ``"registered"``, ``"single view: no registration"``, ``"registration disabled"`` or
        ``"no pair registered"``.
    timings : dict
        Wall times of the stages, s.
    rejected : dict
        ``{view index: reason}`` of views whose registered correction the acceptance guard
        refused (they keep their estimated poses).
    """

    poses_initial: np.ndarray
    poses: np.ndarray
    used: np.ndarray
    skipped: dict
    pairs: list
    cloud: np.ndarray
    cloud_initial: np.ndarray
    view_points: list = field(repr=False)
    status: str = "registered"
    timings: dict = field(default_factory=dict)
    rejected: dict = field(default_factory=dict)

    @property
    def corrections(self) -> np.ndarray:
        """``(K, 3)`` pose corrections ``poses - poses_initial`` (heading wrapped), m and rad."""
        d = self.poses - self.poses_initial
        d[:, 2] = wrap_angle(d[:, 2])
        return d

    def world_points(self, registered: bool = True) -> list[np.ndarray]:
        """Per used view, its points ``(M, 2)`` in the world frame at the chosen poses, m."""
        poses = self.poses if registered else self.poses_initial
        idx = np.flatnonzero(self.used)
        return [transform_points(poses[i], p) for i, p in zip(idx, self.view_points, strict=True)]

    def summary(self) -> dict:
        """JSON-ready digest: per-view corrections, pair fitness / RMSE, counts."""
        acc = [p for p in self.pairs if p.accepted]
        corr = self.corrections
        return {
            "status": self.status,
            "views": int(len(self.poses)),
            "views_used": int(self.used.sum()),
            "skipped": {str(k): v for k, v in self.skipped.items()},
            "corrections_rejected": {str(k): v for k, v in self.rejected.items()},
            "points": int(len(self.cloud)),
            "pairs_attempted": len(self.pairs),
            "pairs_accepted": len(acc),
            "pair_fitness_median": float(np.median([p.fitness for p in acc])) if acc else None,
            "pair_inlier_rmse_median_m": (
                float(np.median([p.inlier_rmse for p in acc])) if acc else None
            ),
            "corrections": [
                {"view": i, "dx_m": float(c[0]), "dy_m": float(c[1]), "dtheta_rad": float(c[2])}
                for i, c in enumerate(corr)
            ],
            "pairs": [
                {
                    "source": p.source,
                    "target": p.target,
                    "kind": p.kind,
                    "fitness": float(p.fitness),
                    "inlier_rmse_m": float(p.inlier_rmse),
                    "accepted": bool(p.accepted),
                    "reason": p.reason,
                }
                for p in self.pairs
            ],
            "timings_s": {k: float(v) for k, v in self.timings.items()},
        }


# -- SE(2) <-> 4x4 -----------------------------------------------------------------------------
def se2_to_matrix(pose) -> np.ndarray:
    """4x4 homogeneous matrix of a planar pose ``[x, y, theta]`` (z = 0)."""
    x, y, th = np.asarray(pose, dtype=float).ravel()
    c, s = np.cos(th), np.sin(th)
    T = np.eye(4)
    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = c, -s, s, c
    T[0, 3], T[1, 3] = x, y
    return T


def matrix_to_se2(T) -> np.ndarray:
    """Project a 4x4 rigid transform to ``[x, y, yaw]`` (drops z, roll and pitch)."""
    T = np.asarray(T, dtype=float)
    return np.array([T[0, 3], T[1, 3], np.arctan2(T[1, 0] - T[0, 1], T[0, 0] + T[1, 1])])


def _planar_info(sigma_xy: float, sigma_theta: float, tz_info: float) -> np.ndarray:
    # Open3D orders the 6-vector (rx, ry, rz, tx, ty, tz); roll and pitch get a stiff weight so
    # the graph stays planar, the in-plane entries the stated uncertainty. Open3D reads the
    # (tz, tz) entry as the edge's correspondence count when it scales its line process, so it is
    # set to the registration edges' value rather than to a stiff one (z never moves anyway: every
    # edge is planar).
    stiff = 1e6
    return np.diag(
        [stiff, stiff, 1.0 / sigma_theta**2, 1.0 / sigma_xy**2, 1.0 / sigma_xy**2, tz_info]
    )


# -- the algorithm -----------------------------------------------------------------------------
def fuse_views(views: Sequence[View], params: FusionParams | None = None) -> FusionResult:
    """Register and merge monitors' views into one world-frame point cloud.

    Parameters
    ----------
    views : sequence of View
        The views, in acquisition order (consecutive views are registered as odometry pairs).
    params : FusionParams, optional

    Returns
    -------
    FusionResult

    Raises
    ------
    FusionInputError
        No view given, or no view with at least ``params.min_points`` finite points.
    """
    import open3d as o3d

    params = params or FusionParams()
    views = list(views)
    if not views:
        raise FusionInputError("fusion needs at least one view, got none")
    for k, v in enumerate(views):
        if not isinstance(v, View):
            raise FusionInputError(f"view {k} is a {type(v).__name__}, expected View")
    t0 = time.perf_counter()
    K = len(views)
    init = np.array([v.pose for v in views])
    used = np.zeros(K, dtype=bool)
    skipped: dict[int, str] = {}
    pts: list[np.ndarray] = []
    for k, v in enumerate(views):
        p = v.finite_points()
        if len(v.points) == 0:
            skipped[k] = "empty scan"
        elif len(p) == 0:
            skipped[k] = "no finite points (all NaN/inf)"
        elif len(p) < params.min_points:
            skipped[k] = f"only {len(p)} finite points (< min_points {params.min_points})"
        else:
            used[k] = True
            pts.append(p)
    if not used.any():
        raise FusionInputError(
            "no view has usable points: "
            + "; ".join(f"view {k}: {r}" for k, r in sorted(skipped.items()))
        )
    idx = np.flatnonzero(used)

    default = np.diag([params.prior_sigma_xy**2] * 2 + [params.prior_sigma_theta**2])
    covs = np.array([default if v.covariance is None else v.covariance for v in views])
    threads = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(params.threads)
    try:
        return _fuse(views, init, covs, used, skipped, pts, idx, params, t0)
    finally:
        o3d.utility.set_max_threads(threads)


def fuse_scans(scans, sensor_height: float = 0.0, params: FusionParams | None = None):
    """Fuse monitors' :class:`core.types.LidarScan` objects (returns at each scan's ``pose``,
    the robot's estimate) with :func:`fuse_views`."""
    views = [View.from_scan(s, sensor_height, name=str(k)) for k, s in enumerate(scans)]
    return fuse_views(views, params)


def _fuse(
    views, init, covs, used, skipped, pts, idx, params: FusionParams, t0: float
) -> FusionResult:
    import open3d as o3d

    heights = np.array([views[k].sensor_height for k in idx])
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        down = [_cloud(p, 0.0, params.voxel_size) for p in pts]
        timings = {"prepare": time.perf_counter() - t0}
        poses = init.copy()
        pairs: list[PairResult] = []
        rejected: dict[int, str] = {}
        if not params.register:
            status = "registration disabled"
        elif len(idx) == 1:
            status = "single view: no registration"
        else:
            t1 = time.perf_counter()
            pairs, edges = _register_pairs(down, init[idx], params)
            timings["pairwise_icp"] = time.perf_counter() - t1
            t1 = time.perf_counter()
            if not edges:
                status = "no pair registered"
            elif params.use_pose_graph:
                poses[idx], keep = _optimise_graph(init[idx], edges, params, covs[idx])
                if params.gauge == "best-view":
                    poses[idx] = _best_view_gauge(
                        init[idx], poses[idx], covs[idx], [edges[i] for i in keep]
                    )
                dropped = {edges[i][5] for i in range(len(edges)) if i not in set(keep)}
                pairs = [
                    replace(p, accepted=False, reason="contradicted by the pose graph solution")
                    if k in dropped
                    else p
                    for k, p in enumerate(pairs)
                ]
                status = "registered"
            else:
                poses[idx] = _chain(init[idx], edges)
                status = "registered"
            timings["pose_graph"] = time.perf_counter() - t1
            if params.use_pose_graph:
                # (the plain ICP chain has no world anchor: its poses are relative to the first
                # view, so their differences from the priors are not corrections to judge)
                rejected = _guard_corrections(init, poses, covs, idx, params)
                poses[list(rejected)] = init[list(rejected)]
            pairs = [
                PairResult(
                    int(idx[p.source]),
                    int(idx[p.target]),
                    p.kind,
                    p.fitness,
                    p.inlier_rmse,
                    p.accepted,
                    p.relative,
                    p.reason,
                )
                for p in pairs
            ]
        t1 = time.perf_counter()
        cloud = _merge(pts, poses[idx], heights, params)
        cloud_initial = _merge(pts, init[idx], heights, params)
        timings["merge"] = time.perf_counter() - t1
    timings["total"] = time.perf_counter() - t0
    return FusionResult(
        poses_initial=init,
        poses=poses,
        used=used,
        skipped=skipped,
        pairs=pairs,
        cloud=cloud,
        cloud_initial=cloud_initial,
        view_points=pts,
        status=status,
        timings=timings,
        rejected=rejected,
    )


def _best_view_gauge(init, solved, covs, edges) -> np.ndarray:
    """Move each connected set of views (by registration edges) rigidly so that its view with
    the smallest prior covariance (trace) is back at its estimate."""
    n = len(init)
    parent = list(range(n))

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for e in edges:
        parent[root(e[0])] = root(e[1])
    out = solved.copy()
    comps: dict[int, list[int]] = {}
    for k in range(n):
        comps.setdefault(root(k), []).append(k)
    for members in comps.values():
        b = min(members, key=lambda k: float(np.trace(covs[k])))
        T = compose(init[b], inverse(solved[b]))
        for k in members:
            out[k] = compose(T, solved[k])
    return out


def _guard_corrections(init, poses, covs, idx, params: FusionParams) -> dict[int, str]:
    """Views whose correction ``poses - init`` has a squared Mahalanobis norm under their prior
    covariance above ``max_correction_chi2``: ``{view index: reason}``."""
    out: dict[int, str] = {}
    for k in idx:
        d = poses[k] - init[k]
        d[2] = wrap_angle(d[2])
        m2 = float(d @ np.linalg.solve(covs[k], d))
        if m2 > params.max_correction_chi2:
            out[int(k)] = (
                f"correction ({d[0]:.2f} m, {d[1]:.2f} m, {d[2]:.3f} rad) has Mahalanobis^2 "
                f"{m2:.1f} > {params.max_correction_chi2} under the pose's prior covariance"
            )
    return out


def _cloud(points2: np.ndarray, z: float, voxel: float | None):
    import open3d as o3d

    xyz = np.column_stack([points2, np.full(len(points2), z)])
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    return pc.voxel_down_sample(voxel) if voxel else pc


def _set_planar_normals(pc, radius: float) -> None:
    """Give each point of a planar cloud the in-plane normal of its local line fit (PCA)."""
    import open3d as o3d

    xy = np.asarray(pc.points)[:, :2]
    n = np.zeros((len(xy), 3))
    if len(xy) >= 2:
        tree = cKDTree(xy)
        nb = tree.query_ball_point(xy, radius)
        for i, js in enumerate(nb):
            if len(js) < 3:
                continue
            q = xy[js] - xy[js].mean(axis=0)
            w, v = np.linalg.eigh(q.T @ q)
            n[i, :2] = v[:, 0]
    pc.normals = o3d.utility.Vector3dVector(n)


def _planar_normals(xy: np.ndarray, radius: float, k: int = 8) -> np.ndarray:
    """``(M, 2)`` unit in-plane normals of the line through each point's neighbours (zero where
    fewer than three neighbours lie within ``radius``)."""
    n = np.zeros((len(xy), 2))
    if len(xy) < 3:
        return n
    k = min(k, len(xy))
    d, j = cKDTree(xy).query(xy, k=k, distance_upper_bound=radius)
    ok = np.isfinite(d)
    jj = np.where(ok, j, 0)
    q = xy[jj]  # (M, k, 2)
    cnt = ok.sum(axis=1)
    w = ok[..., None].astype(float)
    mean = (q * w).sum(axis=1) / np.maximum(cnt, 1)[:, None]
    r = (q - mean[:, None, :]) * w
    cov = np.einsum("mki,mkj->mij", r, r)
    _, vec = np.linalg.eigh(cov)
    n = vec[:, :, 0]
    n[cnt < 3] = 0.0
    return n


def _match_stats(src_xy, tree, T, normals, fit_dist: float, normal_dist: float):
    """Nearest-neighbour matches of the source under ``T`` in the target's KD-tree.

    Returns fitness and inlier RMSE within ``fit_dist`` (as Open3D's evaluate_registration),
    and the mean ``n n^T`` (2x2) of the target normals matched within ``normal_dist`` with the
    number of those matches.
    """
    c, s_ = T[0, 0], T[1, 0]
    p = src_xy @ np.array([[c, s_], [-s_, c]]) + T[:2, 3]
    d, j = tree.query(p, distance_upper_bound=max(fit_dist, normal_dist))
    inl = d <= fit_dist
    fitness = float(inl.mean()) if len(p) else 0.0
    rmse = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else 0.0
    n = normals[j[d <= normal_dist]]
    n = n[np.any(n != 0.0, axis=1)]
    N = n.T @ n / len(n) if len(n) else np.zeros((2, 2))
    return fitness, rmse, N, len(n)


def _candidate_pairs(poses: np.ndarray, params: FusionParams) -> list[tuple[int, int, str]]:
    n = len(poses)
    out = [(i + 1, i, "odometry") for i in range(n - 1)]
    if params.max_pairs_per_view == 0 or n < 3:
        return out
    d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2)
    seen = set()
    for i in range(n):
        near = [
            j for j in np.argsort(d[i]) if abs(j - i) > 1 and d[i, j] < params.pair_max_distance
        ]
        for j in near[: params.max_pairs_per_view]:
            a, b = (int(max(i, j)), int(min(i, j)))
            if (a, b) not in seen:
                seen.add((a, b))
                out.append((a, b, "loop"))
    return out


def _register_pairs(down, poses: np.ndarray, params: FusionParams):
    """Pairwise ICP; returns all pair results and the accepted edges (source, target, T, info)."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    p2p = (
        reg.TransformationEstimationPointToPlane()
        if params.icp_method == "point_to_line"
        else reg.TransformationEstimationPointToPoint()
    )
    crit = reg.ICPConvergenceCriteria(
        relative_fitness=1e-4, relative_rmse=1e-4, max_iteration=params.icp_max_iterations
    )
    # coarse levels match on coarser clouds (a voxel a quarter of the correspondence distance):
    # as accurate at that level and several times cheaper
    levels = {}
    for dist in params.icp_distances:
        vox = max(params.voxel_size, dist / 4.0)
        if vox not in levels:
            levels[vox] = [
                pc.voxel_down_sample(vox) if vox > params.voxel_size else pc for pc in down
            ]
            if params.icp_method == "point_to_line":
                for pc in levels[vox]:
                    _set_planar_normals(pc, max(params.normal_radius, 2.5 * vox))
    level_of = {dist: levels[max(params.voxel_size, dist / 4.0)] for dist in params.icp_distances}
    results, edges = [], []
    # accepted odometry: source -> (relative pose, heading sigma, degenerate geometry)
    odo: dict[int, tuple[np.ndarray, float, bool]] = {}
    xy = [np.asarray(pc.points)[:, :2] for pc in down]
    normals = [_planar_normals(q, params.normal_radius) for q in xy]
    trees = [cKDTree(q) for q in xy]
    for s, t, kind in _candidate_pairs(poses, params):
        rel0 = relative(poses[t], poses[s])
        if kind == "loop" and np.hypot(*rel0[:2]) >= params.pair_max_distance:
            continue
        T = se2_to_matrix(rel0)
        for dist in params.icp_distances:
            lv = level_of[dist]
            r = reg.registration_icp(lv[s], lv[t], dist, T, p2p, crit)
            T = se2_to_matrix(matrix_to_se2(r.transformation))
        fine = params.icp_distances[-1]
        fitness, rmse, N, n_ok = _match_stats(
            xy[s], trees[t], T, normals[t], params.fitness_distance, fine
        )
        rel = matrix_to_se2(T)
        dxy = float(np.hypot(*(rel[:2] - rel0[:2])))
        dth = abs(wrap_angle(rel[2] - rel0[2]))
        reason = ""
        n_inl = int(round(fitness * len(xy[s])))
        if fitness < params.min_fitness:
            reason = f"fitness {fitness:.2f} < {params.min_fitness}"
        elif rmse > params.max_inlier_rmse:
            reason = f"inlier RMSE {rmse:.3f} m > {params.max_inlier_rmse}"
        elif n_inl < params.min_correspondences:
            reason = f"{n_inl} correspondences < {params.min_correspondences}"
        elif dxy > params.max_correction_m:
            reason = f"translation correction {dxy:.2f} m > {params.max_correction_m}"
        elif dth > params.max_correction_rad:
            reason = f"heading correction {dth:.2f} rad > {params.max_correction_rad}"
        elif (why := _prior_check(rel, rel0, params)) != "":
            reason = why
        elif kind == "loop":
            reason = _loop_check(s, t, rel, rel0, odo, params)
        ok = not reason
        results.append(PairResult(s, t, kind, fitness, rmse, ok, rel, reason))
        if ok:
            info = reg.get_information_matrix_from_point_clouds(down[s], down[t], fine, T)
            # Open3D sums one unit-weight term per correspondence: its translation block is
            # n_corr * I. Correspondences of two scans share systematic errors, so n_corr-fold
            # confidence is far too much; normalise to one correspondence and give the pair the
            # translation uncertainty pair_sigma_xy (rotation follows from the points' spread).
            n_corr = max(float(info[3, 3]), 1.0)
            info = info / (n_corr * params.pair_sigma_xy**2)
            # Point-to-point information is isotropic in translation, blind to a corridor's
            # sliding direction. Reweight the translation coordinates by the distribution of the
            # matched wall normals (a congruence, so the matrix stays positive semi-definite).
            w, v = np.linalg.eigh(2.0 * N)
            degenerate = n_ok == 0 or w[0] < params.degenerate_ratio * w[1]
            if degenerate:
                # the few normals along a corridor come from clutter; the slide stays unknown
                w[0] = 0.0
            S = np.eye(6)
            S[3:5, 3:5] = v @ np.diag(np.sqrt(np.clip(w, 0.0, None))) @ v.T
            info = S.T @ info @ S
            edges.append((s, t, T, info, kind == "loop", len(results) - 1))
            if kind == "odometry":
                sub = np.linalg.pinv(info[np.ix_([3, 4, 2], [3, 4, 2])])
                odo[s] = (rel, float(np.sqrt(max(sub[2, 2], 0.0))), degenerate)
    return results, edges


def _prior_check(rel, rel0, params: FusionParams) -> str:
    """The registration's change of the estimated relative pose must be plausible under the
    estimates' own uncertainty (``loop_gate_sigma`` standard deviations): a match one door
    further along a corridor is not."""
    g = params.loop_gate_sigma
    var_th = 2.0 * params.prior_sigma_theta**2
    var_xy = 2.0 * params.prior_sigma_xy**2 + float(rel0[:2] @ rel0[:2]) * var_th
    dxy = float(np.hypot(*(rel[:2] - rel0[:2])))
    dth = abs(wrap_angle(rel[2] - rel0[2]))
    if dxy > g * np.sqrt(var_xy):
        return f"correction {dxy:.2f} m implausible under the pose estimates"
    if dth > g * np.sqrt(var_th):
        return f"correction {dth:.3f} rad implausible under the pose estimates"
    return ""


def _loop_check(s, t, rel, rel0, odo, params: FusionParams) -> str:
    """Verify a loop registration against the chain of odometry registrations between its views
    (or, where that chain is broken, against the estimated poses): 3-sigma gates on translation
    and heading. Aliased matches (a corridor slid by a door's width) fail it."""
    g = params.loop_gate_sigma
    if all(k in odo and not odo[k][2] for k in range(t + 1, s + 1)):
        pred = np.zeros(3)
        var_th = 0.0
        for k in range(t + 1, s + 1):
            pred = compose(pred, odo[k][0])
            var_th += odo[k][1] ** 2
        n = s - t
        var_xy = n * params.pair_sigma_xy**2 + float(pred[:2] @ pred[:2]) * var_th
        source = "odometry chain"
    else:
        pred = rel0
        var_th = 2.0 * params.prior_sigma_theta**2
        var_xy = 2.0 * params.prior_sigma_xy**2 + float(rel0[:2] @ rel0[:2]) * var_th
        source = "estimated poses"
    dxy = float(np.hypot(*(rel[:2] - pred[:2])))
    dth = abs(wrap_angle(rel[2] - pred[2]))
    if dxy > g * np.sqrt(var_xy):
        return f"loop disagrees with the {source} by {dxy:.2f} m"
    if dth > g * np.sqrt(var_th):
        return f"loop disagrees with the {source} by {dth:.3f} rad"
    return ""


def _optimise_graph(poses: np.ndarray, edges, params: FusionParams, covs=None, rounds: int = 10):
    """Solve the pose graph; while the worst registration edge contradicts the solution (planar
    chi-square above ``max_edge_chi2``), drop it and solve again (one edge per round, so a wrong
    edge cannot take good ones down with it).

    Returns the optimised poses and the indices (into ``edges``) of the edges kept.
    """
    keep = list(range(len(edges)))
    out = _solve_graph(poses, edges, params, covs)
    for _ in range(rounds):
        worst, worst_chi2 = None, params.max_edge_chi2
        for i in keep:
            s, t, T, info = edges[i][:4]
            r = relative(out[t], out[s]) - matrix_to_se2(T)
            r[2] = wrap_angle(r[2])
            # planar block of Open3D's (rx, ry, rz, tx, ty, tz) information: (tx, ty, rz)
            sub = info[np.ix_([3, 4, 2], [3, 4, 2])]
            chi2 = float(r @ sub @ r)
            if chi2 > worst_chi2:
                worst, worst_chi2 = i, chi2
        if worst is None:
            break
        keep.remove(worst)
        out = _solve_graph(poses, [edges[i] for i in keep], params, covs)
    return out, keep


def _solve_graph(poses: np.ndarray, edges, params: FusionParams, covs=None) -> np.ndarray:
    import open3d as o3d

    reg = o3d.pipelines.registration
    n = len(poses)
    graph = reg.PoseGraph()
    for p in poses:
        graph.nodes.append(reg.PoseGraphNode(se2_to_matrix(p)))
    anchor = n
    graph.nodes.append(reg.PoseGraphNode(np.eye(4)))
    tz = 1.0 / params.pair_sigma_xy**2
    prior = _planar_info(params.prior_sigma_xy, params.prior_sigma_theta, tz)
    for k, p in enumerate(poses):
        info = prior
        if covs is not None:
            # the prior's translation residual is not in the world frame for every solver
            # convention, so the position part is taken isotropic (mean of its two variances)
            c = covs[k]
            info = _planar_info(
                float(np.sqrt(0.5 * (c[0, 0] + c[1, 1]))), float(np.sqrt(c[2, 2])), tz
            )
        # edge convention: node_target^-1 * node_source == transformation
        graph.edges.append(reg.PoseGraphEdge(k, anchor, se2_to_matrix(p), info, uncertain=False))
    for s, t, T, info, _loop, _ in edges:
        # Open3D's line process judges "uncertain" edges against the initial estimate, whose
        # errors (the pose noise) exceed any good edge's scale, so it would switch off good
        # edges: all edges are certain and wrong ones are removed by _optimise_graph instead
        graph.edges.append(reg.PoseGraphEdge(s, t, T, info, uncertain=False))
    option = reg.GlobalOptimizationOption(
        max_correspondence_distance=params.icp_distances[-1],
        edge_prune_threshold=params.edge_prune_threshold,
        preference_loop_closure=1.0,
        reference_node=anchor,
    )
    reg.global_optimization(
        graph,
        reg.GlobalOptimizationLevenbergMarquardt(),
        reg.GlobalOptimizationConvergenceCriteria(),
        option,
    )
    ref = np.asarray(graph.nodes[anchor].pose)
    inv_ref = np.linalg.inv(ref)
    return np.array([matrix_to_se2(inv_ref @ np.asarray(graph.nodes[k].pose)) for k in range(n)])


def _chain(poses: np.ndarray, edges) -> np.ndarray:
    """Plain ICP chain: each view placed from its predecessor's registered pose (loop edges
    ignored); views after a failed link restart from their own estimate."""
    out = poses.copy()
    odo = {e[0]: e[2] for e in edges if not e[4] and e[0] == e[1] + 1}
    for k in range(1, len(poses)):
        if k in odo:
            out[k] = matrix_to_se2(se2_to_matrix(out[k - 1]) @ odo[k])
    return out


def _merge(pts, poses: np.ndarray, heights: np.ndarray, params: FusionParams) -> np.ndarray:
    import open3d as o3d

    world = [
        np.column_stack([transform_points(q, p), np.full(len(p), h)])
        for p, q, h in zip(pts, poses, heights, strict=True)
    ]
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(world)))
    pc = pc.voxel_down_sample(params.voxel_size)
    if params.outlier_method == "statistical" and len(pc.points) > params.outlier_neighbors:
        pc, _ = pc.remove_statistical_outlier(params.outlier_neighbors, params.outlier_std_ratio)
    elif params.outlier_method == "radius" and len(pc.points) > 0:
        pc, _ = pc.remove_radius_outlier(params.radius_min_points, params.radius_m)
    return np.asarray(pc.points).copy()


# -- evaluation helpers ------------------------------------------------------------------------
def crispness(world_points: Sequence[np.ndarray], cap: float = 0.5) -> float:
    """Mean distance from each point to the nearest point of ANY OTHER view, m.

    Only distances below ``cap`` count (points outside the views' overlap have no partner). A
    well-registered set of views of the same walls scores near the scan noise; misregistration
    doubles walls and raises it.

    Parameters
    ----------
    world_points : sequence of numpy.ndarray
        Per view, its ``(M, 2)`` points in the world frame, m.
    cap : float
        Overlap cut-off, m.
    """
    pts = [np.asarray(p, dtype=float).reshape(-1, 2) for p in world_points]
    if len(pts) < 2:
        return float("nan")
    dists = []
    for i, p in enumerate(pts):
        others = [q for j, q in enumerate(pts) if j != i and len(q)]
        if not len(p) or not others:
            continue
        d, _ = cKDTree(np.concatenate(others)).query(p, distance_upper_bound=cap)
        dists.append(d[np.isfinite(d)])
    d = np.concatenate(dists) if dists else np.zeros(0)
    return float(d.mean()) if len(d) else float("nan")


def best_fit_se2(src_xy: np.ndarray, dst_xy: np.ndarray) -> np.ndarray:
    """Rigid planar transform ``[x, y, theta]`` minimising ``sum |T(src) - dst|^2`` (Kabsch)."""
    a = np.asarray(src_xy, dtype=float).reshape(-1, 2)
    b = np.asarray(dst_xy, dtype=float).reshape(-1, 2)
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    if len(a) < 2:
        return np.array([*(cb - ca), 0.0])
    H = (a - ca).T @ (b - cb)
    th = np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
    c, s = np.cos(th), np.sin(th)
    t = cb - np.array([[c, -s], [s, c]]) @ ca
    return np.array([t[0], t[1], th])


def pose_errors(estimated, reference, align: str = "rigid") -> tuple[np.ndarray, np.ndarray]:
    """Per-view translation (m) and absolute heading (rad) errors of estimated poses.

    Parameters
    ----------
    estimated, reference : array_like
        ``(K, 3)`` poses.
    align : str
        How the gauge freedom is removed before comparing: ``"rigid"`` (best-fit planar rigid
        transform of the estimated positions onto the reference ones), ``"first"`` (the first
        view's estimate mapped onto its reference pose) or ``"none"``.
    """
    e = np.asarray(estimated, dtype=float).reshape(-1, 3)
    r = np.asarray(reference, dtype=float).reshape(-1, 3)
    if e.shape != r.shape:
        raise ValueError(f"pose_errors: shapes differ {e.shape} vs {r.shape}")
    if align == "rigid":
        T = best_fit_se2(e[:, :2], r[:, :2])
    elif align == "first":
        T = compose(r[0], inverse(e[0])) if len(e) else np.zeros(3)
    elif align == "none":
        T = np.zeros(3)
    else:
        raise ValueError(f"pose_errors: align must be 'rigid', 'first' or 'none', got {align!r}")
    a = compose(T, e)
    return np.linalg.norm(a[:, :2] - r[:, :2], axis=1), np.abs(wrap_angle(a[:, 2] - r[:, 2]))


# -- explicit I/O ------------------------------------------------------------------------------
def write_cloud(points: np.ndarray, path) -> Path:
    """Write ``(N, 3)`` points as PLY or PCD (chosen by the suffix) with Open3D."""
    import open3d as o3d

    path = Path(path)
    if path.suffix.lower() not in (".ply", ".pcd"):
        raise ValueError(f"write_cloud: suffix must be .ply or .pcd, got {path.name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=float)))
    if not o3d.io.write_point_cloud(str(path), pc):
        raise OSError(f"Open3D could not write {path}")
    return path


def write_top_down_png(result: FusionResult, path, title: str = "", reference=None) -> Path:
    """Top-down plot of the cloud before and after registration, with the view poses."""
    # a bare Figure renders with Agg without touching pyplot's global backend
    from matplotlib.figure import Figure

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(12, 6))
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    for ax, cloud, poses, label in (
        (axes[0], result.cloud_initial, result.poses_initial, "estimated poses"),
        (axes[1], result.cloud, result.poses, f"registered ({result.status})"),
    ):
        ax.scatter(cloud[:, 0], cloud[:, 1], s=0.3, c="k", linewidths=0)
        ax.plot(poses[:, 0], poses[:, 1], "o-", ms=3, c="tab:red", lw=0.8, label="views")
        if reference is not None:
            ref = np.asarray(reference)
            ax.plot(ref[:, 0], ref[:, 1], "x", ms=4, c="tab:blue", label="reference")
        ax.set_title(label)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_ylabel("y [m]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def write_outputs(result: FusionResult, out_dir, stem: str = "fused", reference=None) -> dict:
    """Write ``STEM.ply``, ``STEM.pcd`` and ``STEM.png`` into ``out_dir``; returns their paths.

    All three are written under temporary names first and renamed only once every one has been
    written, so a failure leaves no partial set of files behind.

    Raises
    ------
    OSError
        ``out_dir`` is not a directory or a file cannot be written.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(20, "not a directory", str(out))
    final = {k: out / f"{stem}.{k}" for k in ("ply", "pcd", "png")}
    tmp = {k: out / f".{stem}.partial.{k}" for k in final}
    try:
        write_cloud(result.cloud, tmp["ply"])
        write_cloud(result.cloud, tmp["pcd"])
        write_top_down_png(result, tmp["png"], stem, reference)
        for k in final:
            tmp[k].replace(final[k])
    finally:
        for t in tmp.values():
            t.unlink(missing_ok=True)
    return {k: str(v) for k, v in final.items()}


def perturb_poses(poses, sigma_xy: float, sigma_theta: float, rng: np.random.Generator):
    """Poses ``(K, 3)`` plus independent Gaussian noise: ``sigma_xy`` m per axis, ``sigma_theta``
    rad on the heading."""
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    if sigma_xy < 0 or sigma_theta < 0:
        raise ValueError(f"pose noise must be >= 0, got {sigma_xy}, {sigma_theta}")
    noise = rng.normal(size=p.shape) * np.array([sigma_xy, sigma_xy, sigma_theta])
    out = p + noise
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def registration_experiment(
    points: Sequence[np.ndarray],
    reference_poses,
    sigma_xy: float,
    sigma_theta: float,
    rng: np.random.Generator,
    params: FusionParams | None = None,
    sensor_height: float = 0.0,
) -> tuple[FusionResult, dict]:
    """Perturb reference poses, fuse, and measure what registration recovers.

    Pose errors are medians over the used views after removing the gauge freedom with the
    best-fit rigid transform of each estimated set onto the reference (``align="rigid"``); the
    ``*_unaligned_*`` keys compare in the world frame as they are. Crispness is
    :func:`crispness` of the views at the estimated, registered and reference poses.

    Returns
    -------
    FusionResult, dict
        The fusion and its metrics (JSON-ready).
    """
    ref = np.asarray(reference_poses, dtype=float).reshape(-1, 3)
    if len(points) != len(ref):
        raise ValueError(f"{len(points)} scans but {len(ref)} reference poses")
    noisy = perturb_poses(ref, sigma_xy, sigma_theta, rng)
    params = params or FusionParams(
        prior_sigma_xy=max(sigma_xy, 1e-3), prior_sigma_theta=max(sigma_theta, 1e-4)
    )
    views = [
        View(p, q, sensor_height, name=str(k))
        for k, (p, q) in enumerate(zip(points, noisy, strict=True))
    ]
    res = fuse_views(views, params)
    u = res.used
    # one view has no relative geometry to judge: compare it as it is
    align = "rigid" if u.sum() >= 2 else "none"
    tb, rb = pose_errors(res.poses_initial[u], ref[u], align)
    ta, ra = pose_errors(res.poses[u], ref[u], align)
    tbu, _ = pose_errors(res.poses_initial[u], ref[u], "none")
    tau, _ = pose_errors(res.poses[u], ref[u], "none")
    ref_world = [
        transform_points(ref[i], p) for i, p in zip(np.flatnonzero(u), res.view_points, strict=True)
    ]
    s = res.summary()
    metrics = {
        "views": int(u.sum()),
        "gauge": align,
        "translation_error_before_m": float(np.median(tb)),
        "translation_error_after_m": float(np.median(ta)),
        "rotation_error_before_rad": float(np.median(rb)),
        "rotation_error_after_rad": float(np.median(ra)),
        "translation_error_unaligned_before_m": float(np.median(tbu)),
        "translation_error_unaligned_after_m": float(np.median(tau)),
        "translation_reduction": float(1.0 - np.median(ta) / np.median(tb))
        if np.median(tb) > 0
        else None,
        "crispness_before_m": crispness(res.world_points(registered=False)),
        "crispness_after_m": crispness(res.world_points(registered=True)),
        "crispness_reference_m": crispness(ref_world),
        "points": int(len(res.cloud)),
        "status": res.status,
        "pairs_attempted": s["pairs_attempted"],
        "pairs_accepted": s["pairs_accepted"],
        "pair_fitness_median": s["pair_fitness_median"],
        "pair_inlier_rmse_median_m": s["pair_inlier_rmse_median_m"],
        "fuse_time_s": float(res.timings["total"]),
    }
    return res, metrics


def simulated_points(
    occupied,
    resolution: float,
    origin,
    poses,
    n_beams: int,
    max_range: float,
    range_noise: float,
    rng: np.random.Generator,
    fov: float = 2 * np.pi,
) -> list[np.ndarray]:
    """Sensor-frame scan points ``(M, 2)`` of a known grid seen from each pose (ray casting).

    Parameters
    ----------
    occupied : numpy.ndarray
        ``(H, W)`` bool grid, True = occupied.
    resolution : float
        m/cell.
    origin : tuple
        Grid origin ``(x, y[, yaw])``.
    poses : array_like
        ``(K, 3)`` true sensor poses, m and rad.
    n_beams : int
        Beams per scan, evenly over ``fov`` centred on the heading.
    max_range : float
        Sensor range, m; beams without a hit give no point.
    range_noise : float
        Standard deviation of Gaussian range noise, m.
    rng : numpy.random.Generator
    """
    from chainscout.core.raycast import cast_rays

    out = []
    for q in np.asarray(poses, dtype=float).reshape(-1, 3):
        if fov >= 2 * np.pi - 1e-12:
            a = np.arange(n_beams) * (2 * np.pi / n_beams) - np.pi
        else:
            a = np.linspace(-fov / 2, fov / 2, n_beams)
        r = cast_rays(occupied, resolution, origin, q[:2], a + q[2], max_range)
        hit = r < max_range
        r = r + rng.normal(0.0, range_noise, size=r.shape) if range_noise > 0 else r
        out.append(np.column_stack([r[hit] * np.cos(a[hit]), r[hit] * np.sin(a[hit])]))
    return out


def demo_room(resolution: float = 0.05) -> tuple[np.ndarray, float, tuple]:
    """A 12 m x 8 m room with a partition and a few pillars: ``(occupied, resolution, origin)``.

    A small known world for examples, tests and benchmarks of the fusion.
    """
    h, w = int(round(8.0 / resolution)), int(round(12.0 / resolution))
    occ = np.zeros((h, w), dtype=bool)
    t = max(1, int(round(0.1 / resolution)))
    occ[:t], occ[-t:], occ[:, :t], occ[:, -t:] = True, True, True, True

    def box(x0, y0, x1, y1):
        occ[
            int(y0 / resolution) : int(y1 / resolution), int(x0 / resolution) : int(x1 / resolution)
        ] = True

    box(5.9, 0.0, 6.1, 5.0)  # partition with a door-sized gap at the top
    box(2.0, 2.0, 2.5, 2.5)
    box(3.5, 5.5, 4.2, 5.9)
    box(8.0, 2.0, 8.3, 3.5)
    box(9.5, 5.5, 10.5, 6.0)
    box(1.0, 6.5, 1.3, 6.8)
    return occ, resolution, (0.0, 0.0, 0.0)
