"""Value types shared by every layer. SI units and radians throughout."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chainscout.core.angles import wrap_angle


def filled(cls, **fields):
    """An instance of the plain dataclass ``cls`` with ``fields`` put straight into its instance
    dict: what the generated constructor makes (frozen or not), without its guarded attribute
    writes, for classes with no ``__post_init__`` and no slots that hot paths build by the
    thousand. The caller passes every field."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not np.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v!r}")


@dataclass(frozen=True)
class Pose2D:
    """A planar pose.

    Attributes
    ----------
    x, y : float
        Position, m.
    theta : float
        Heading, rad, wrapped to [-pi, pi).
    """

    x: float
    y: float
    theta: float = 0.0

    def __post_init__(self):
        _finite("Pose2D", self.x, self.y, self.theta)
        object.__setattr__(self, "x", float(self.x))
        object.__setattr__(self, "y", float(self.y))
        object.__setattr__(self, "theta", wrap_angle(self.theta))

    def as_array(self) -> np.ndarray:
        """``[x, y, theta]`` as a float array."""
        return np.array([self.x, self.y, self.theta])

    @classmethod
    def from_array(cls, a) -> Pose2D:
        """Pose from ``[x, y, theta]`` (m, m, rad)."""
        a = np.asarray(a, dtype=float).ravel()
        return cls(a[0], a[1], a[2])

    @property
    def xy(self) -> np.ndarray:
        """``[x, y]``, m."""
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class Command:
    """A velocity command in the body frame.

    Attributes
    ----------
    v : float
        Forward speed, m/s (``vx`` for mecanum robots).
    omega : float
        Yaw rate, rad/s.
    vy : float
        Lateral speed, m/s; always 0 for a unicycle.
    """

    v: float = 0.0
    omega: float = 0.0
    vy: float = 0.0

    def __post_init__(self):
        _finite("Command", self.v, self.omega, self.vy)

    def as_array(self) -> np.ndarray:
        """``[v, vy, omega]``."""
        return np.array([self.v, self.vy, self.omega])

    @classmethod
    def stop(cls) -> Command:
        """The zero command."""
        return cls(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class State:
    """Robot state: pose plus the body-frame velocities it is moving with.

    Attributes
    ----------
    pose : Pose2D
        Pose in the world frame.
    v : float
        Forward speed, m/s.
    omega : float
        Yaw rate, rad/s.
    vy : float
        Lateral speed, m/s (mecanum only).
    """

    pose: Pose2D
    v: float = 0.0
    omega: float = 0.0
    vy: float = 0.0

    def __post_init__(self):
        _finite("State", self.v, self.omega, self.vy)

    @property
    def command(self) -> Command:
        """The current velocities as a :class:`Command`."""
        return Command(self.v, self.omega, self.vy)

    def as_array(self) -> np.ndarray:
        """``[x, y, theta, v, vy, omega]``."""
        return np.array([self.pose.x, self.pose.y, self.pose.theta, self.v, self.vy, self.omega])


@dataclass(frozen=True, eq=False)
class Path:
    """A grid path and its metric form.

    Attributes
    ----------
    cells : numpy.ndarray
        ``(K, 2)`` int array of ``(row, col)`` cells, start first.
    points : numpy.ndarray
        ``(K, 2)`` float array of cell centres ``(x, y)``, m.
    length_cells : float
        Octile length in cell units (straight 1, diagonal sqrt 2).
    length_m : float
        ``length_cells`` times the grid resolution, m.
    expanded : int
        Nodes expanded by the search.
    time_s : float
        Wall time of the search, s.
    """

    cells: np.ndarray
    points: np.ndarray
    length_cells: float
    length_m: float
    expanded: int = 0
    time_s: float = 0.0

    def __len__(self) -> int:
        return int(self.cells.shape[0])


@dataclass(frozen=True, eq=False)
class LidarScan:
    """One planar LiDAR scan.

    Attributes
    ----------
    ranges : numpy.ndarray
        ``(B,)`` measured ranges, m; beams without a return hold ``max_range``.
    angles : numpy.ndarray
        ``(B,)`` beam angles in the sensor frame, rad.
    hits : numpy.ndarray
        ``(B,)`` bool, True where the beam returned (hit something within range).
    pose : Pose2D
        Sensor pose in the world frame the scan was taken from (true or estimated).
    max_range : float
        Sensor range, m.
    time : float
        Time stamp, s.
    """

    ranges: np.ndarray
    angles: np.ndarray
    hits: np.ndarray
    pose: Pose2D
    max_range: float
    time: float = 0.0
    labels: np.ndarray | None = field(default=None)
    """Optional ``(B,)`` int labels from the simulator (-1 static, >= 0 an object id); ground truth."""

    def __post_init__(self):
        if self.ranges.shape != self.angles.shape or self.ranges.shape != self.hits.shape:
            raise ValueError("LidarScan: ranges, angles and hits must have the same shape")
        if not (np.isfinite(self.max_range) and self.max_range > 0):
            raise ValueError(f"LidarScan: max_range must be > 0, got {self.max_range!r}")

    def points_sensor(self, hits_only: bool = True) -> np.ndarray:
        """End points ``(M, 2)`` in the sensor frame, m."""
        m = self.hits if hits_only else np.ones_like(self.hits, dtype=bool)
        r, a = self.ranges[m], self.angles[m]
        return np.column_stack([r * np.cos(a), r * np.sin(a)])

    def points_world(self, hits_only: bool = True) -> np.ndarray:
        """End points ``(M, 2)`` in the world frame, m, using ``pose``."""
        m = self.hits if hits_only else np.ones_like(self.hits, dtype=bool)
        r, a = self.ranges[m], self.angles[m] + self.pose.theta
        return np.column_stack([self.pose.x + r * np.cos(a), self.pose.y + r * np.sin(a)])
