"""Simulated planar LiDAR: exact grid ray casting plus analytic ray-circle hits on robots and discs.

Labels of a scan (ground truth for detectors): ``-1`` (:data:`STATIC_LABEL`) the static map,
``0 .. R-1`` robots, ``R ..`` dynamic discs (the ids of :mod:`simulation.world`), ``-2``
(:data:`NO_RETURN_LABEL`) beams without a return.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chainscout.core.raycast import cast_rays, ray_circle_ranges
from chainscout.core.types import LidarScan

STATIC_LABEL = -1
NO_RETURN_LABEL = -2


@dataclass(frozen=True)
class LidarParams:
    """Sensor model.

    Attributes
    ----------
    range_max : float
        Maximum range, m (> 0).
    fov : float
        Field of view centred on the robot heading, rad, in (0, 2*pi].
    n_beams : int
        Beams per scan (>= 1), evenly spread; a full circle has no duplicate end beam.
    noise_std : float
        Standard deviation of Gaussian range noise on returns, m (>= 0).
    dropout_prob : float
        Probability that a beam returns nothing, in [0, 1).
    """

    range_max: float = 8.0
    fov: float = 2 * math.pi
    n_beams: int = 360
    noise_std: float = 0.0
    dropout_prob: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.range_max) and self.range_max > 0):
            raise ValueError(f"LidarParams.range_max must be > 0 m, got {self.range_max!r}")
        if not (math.isfinite(self.fov) and 0 < self.fov <= 2 * math.pi + 1e-12):
            raise ValueError(f"LidarParams.fov must be in (0, 2*pi] rad, got {self.fov!r}")
        if int(self.n_beams) != self.n_beams or self.n_beams < 1:
            raise ValueError(f"LidarParams.n_beams must be an integer >= 1, got {self.n_beams!r}")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ValueError(f"LidarParams.noise_std must be >= 0 m, got {self.noise_std!r}")
        if not (0 <= self.dropout_prob < 1):
            raise ValueError(
                f"LidarParams.dropout_prob must be in [0, 1), got {self.dropout_prob!r}"
            )

    def angles(self) -> np.ndarray:
        """Beam angles in the sensor frame, rad."""
        n = int(self.n_beams)
        if self.fov >= 2 * math.pi - 1e-12:
            return -math.pi + np.arange(n) * (2 * math.pi / n)
        if n == 1:
            return np.zeros(1)
        return np.linspace(-self.fov / 2, self.fov / 2, n)


class Lidar:
    """A LiDAR with fixed :class:`LidarParams`; :meth:`scan` reads the world's truth."""

    def __init__(self, params: LidarParams | None = None):
        self.params = params or LidarParams()
        self._angles = self.params.angles()

    def scan(self, world, robot_index: int, rng: np.random.Generator, time: float = 0.0):
        """Scan from robot ``robot_index``'s true pose (walls, discs and other robots).

        ``rng`` draws the noise and dropouts (one normal and one uniform per beam when enabled), so
        a seeded generator gives the same scan bit for bit.
        """
        p = self.params
        pose = world.pose(robot_index)
        world_ang = self._angles + pose.theta
        ranges = cast_rays(
            world.occupied,
            world.grid.resolution,
            world.grid.origin,
            pose.xy,
            world_ang,
            p.range_max,
        )
        return self._finish(pose, world_ang, ranges, *world.circles(robot_index), rng, time)

    def scan_all(self, world, rng: np.random.Generator, time: float = 0.0) -> list[LidarScan]:
        """Scans from every robot at once: ``[scan(world, i, rng, time) for i in robots]``, bit for
        bit (the same rays, the same draws from ``rng`` in the same order), with the grid rays of
        all robots cast in one call."""
        p = self.params
        poses = [world.pose(i) for i in range(world.n_robots)]
        if not poses:
            return []
        nb = self._angles.shape[0]
        world_ang = np.stack([self._angles + pose.theta for pose in poses])
        xy = np.repeat(np.array([pose.xy for pose in poses], dtype=float), nb, axis=0)
        ranges = cast_rays(
            world.occupied,
            world.grid.resolution,
            world.grid.origin,
            xy,
            world_ang.ravel(),
            p.range_max,
        ).reshape(len(poses), nb)
        centres, radii, ids = world.circles()
        out = []
        for i, pose in enumerate(poses):
            # what world.circles(exclude_robot=i) gives: the others, in the same order
            keep = ids != i
            out.append(
                self._finish(
                    pose,
                    world_ang[i],
                    ranges[i],
                    centres[keep],
                    radii[keep],
                    ids[keep],
                    rng,
                    time,
                )
            )
        return out

    def _finish(self, pose, world_ang, ranges, centres, radii, ids, rng, time) -> LidarScan:
        """The scan from the grid ranges of one pose: the circles' returns, then noise and
        dropouts drawn from ``rng``."""
        p = self.params
        hits = ranges < p.range_max
        labels = np.where(hits, STATIC_LABEL, NO_RETURN_LABEL).astype(np.int64)
        if ids.size:
            dirs = np.column_stack([np.cos(world_ang), np.sin(world_ang)])
            rc, k = ray_circle_ranges(pose.xy, dirs, centres, radii, p.range_max)
            closer = rc < np.where(hits, ranges, np.inf)
            closer &= rc < p.range_max
            ranges = np.where(closer, rc, ranges)
            labels = np.where(closer, ids[np.maximum(k, 0)], labels)
            hits = hits | closer
        if p.noise_std > 0:
            noise = rng.normal(0.0, p.noise_std, ranges.shape)
            ranges = np.where(hits, np.clip(ranges + noise, 0.0, p.range_max), ranges)
        if p.dropout_prob > 0:
            drop = rng.random(ranges.shape) < p.dropout_prob
            hits = hits & ~drop
            ranges = np.where(drop, p.range_max, ranges)
            labels = np.where(drop, NO_RETURN_LABEL, labels)
        return LidarScan(
            ranges=ranges,
            angles=self._angles.copy(),
            hits=hits,
            pose=pose,
            max_range=p.range_max,
            time=float(time),
            labels=labels,
        )


def scan(world, robot_index: int, rng: np.random.Generator, time: float = 0.0, params=None):
    """One scan with ``params`` (default :class:`LidarParams`); see :meth:`Lidar.scan`."""
    return Lidar(params).scan(world, robot_index, rng, time)
