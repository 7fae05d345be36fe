"""Parameters, inputs and results of the multi-view fusion."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.errors import ChainscoutError, ConfigError
from chainscout.core.se2 import transform_points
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
    loop_icp_levels : int
        ICP levels (the finest ones of ``icp_distances``) of a loop pair whose views are joined
        by accepted, non-degenerate odometry registrations: its ICP starts from the relative
        pose those registrations compose to. ``0`` registers loops like odometry pairs, over
        every level from the estimated poses. One level captures chain drift up to about
        ``icp_distances[-1]`` at the scans' range; use more where the odometry chain drifts
        further (long loops through weak geometry).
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
    loop_icp_levels: int = 1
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
        lv = self.loop_icp_levels
        if int(lv) != lv or not 0 <= lv <= len(d):
            raise ConfigError(
                f"FusionParams.loop_icp_levels must be an integer in [0, {len(d)}] (the ICP "
                f"levels), got {self.loop_icp_levels!r}"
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
