"""Reader of CARMEN laser logs (``FLASER`` messages), plain text or gzip.

A ``FLASER`` line reads ``FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta timestamp host
logger_timestamp``: ``n`` ranges (m) spread evenly over 180 degrees (-90 to +90 degrees from the
heading, right to left), the laser pose ``(x, y, theta)`` in the log's world frame (m, rad), the
odometry pose, and time stamps (s). Every other message type (``ODOM``, ``PARAM``, ``NEFF``, ...) is
skipped and counted; ``#`` lines are comments.
"""

from __future__ import annotations

import gzip
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from chainscout.core.errors import DatasetFormatError
from chainscout.core.types import LidarScan, Pose2D

#: Ranges at or beyond this are max-range readings (no return), m. SICK LMS logs saturate near 81.9.
DEFAULT_MAX_RANGE = 80.0
#: Fields of a FLASER line besides its ``n`` ranges: tag, n, pose (3), odometry (3), t, host, t.
_EXTRA_FIELDS = 11


def beam_angles(n_beams: int) -> np.ndarray:
    """Angles (rad) of ``n_beams`` beams over 180 degrees, sensor frame: ``-pi/2 + k pi / n``.

    The first beam points to the right (-90 degrees), the increment is ``pi / n`` (1 degree for
    180 beams, 0.5 for 360). On the Intel and Freiburg 079 logs this model gives crisper clouds at
    the reference poses than spreading the beams over the closed interval [-90, +90] degrees.
    """
    if n_beams < 1:
        raise ValueError(f"n_beams must be >= 1, got {n_beams}")
    return -np.pi / 2 + np.arange(n_beams) * (np.pi / n_beams)


@dataclass(frozen=True, eq=False)
class CarmenLog:
    """The laser scans of one CARMEN log, held as arrays.

    Attributes
    ----------
    path : str
        The file read.
    ranges : tuple of numpy.ndarray
        One ``(n_i,)`` range array per scan, m, as logged (max-range readings included).
    poses : numpy.ndarray
        ``(S, 3)`` laser poses ``[x, y, theta]``, m and rad (the reference poses of a corrected log).
    odometry : numpy.ndarray
        ``(S, 3)`` odometry poses, m and rad.
    times : numpy.ndarray
        ``(S,)`` time stamps of the scans, s.
    line_numbers : numpy.ndarray
        ``(S,)`` 1-based line of each scan in the file.
    max_range : float
        Readings ``>= max_range`` (or ``<= 0``) are treated as no return, m.
    other_messages : dict
        Count of each skipped message type, e.g. ``{"ODOM": 14541}``.
    """

    path: str
    ranges: tuple
    poses: np.ndarray
    odometry: np.ndarray
    times: np.ndarray
    line_numbers: np.ndarray
    max_range: float = DEFAULT_MAX_RANGE
    other_messages: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.ranges)

    @property
    def n_beams(self) -> np.ndarray:
        """``(S,)`` beam count of each scan."""
        return np.array([len(r) for r in self.ranges], dtype=np.int64)

    def hits(self, i: int) -> np.ndarray:
        """``(n_i,)`` bool, True where beam returned a usable range."""
        r = self.ranges[i]
        return np.isfinite(r) & (r > 0.0) & (r < self.max_range)

    def points_sensor(self, i: int) -> np.ndarray:
        """End points ``(M, 2)`` of scan ``i``'s returns in the laser frame, m."""
        r = self.ranges[i]
        a = beam_angles(len(r))
        m = self.hits(i)
        return np.column_stack([r[m] * np.cos(a[m]), r[m] * np.sin(a[m])])

    def scan(self, i: int) -> LidarScan:
        """Scan ``i`` as a :class:`core.types.LidarScan` at its logged pose."""
        r = np.asarray(self.ranges[i], dtype=float)
        hits = self.hits(i)
        return LidarScan(
            ranges=np.where(hits, r, self.max_range),
            angles=beam_angles(len(r)),
            hits=hits,
            pose=Pose2D.from_array(self.poses[i]),
            max_range=self.max_range,
            time=float(self.times[i]),
        )

    def path_length(self) -> np.ndarray:
        """``(S,)`` cumulative distance travelled along the poses, m (0 at the first scan)."""
        if len(self) == 0:
            return np.zeros(0)
        step = np.linalg.norm(np.diff(self.poses[:, :2], axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(step)])


def _open_text(path: Path):
    with open(path, "rb") as fh:
        magic = fh.read(2)
    if magic == b"\x1f\x8b":
        return gzip.open(path, "rt", encoding="ascii", errors="replace", newline="\n")
    # newline="\n": lines end at "\n" only, so line numbers are an editor's (a stray "\r" does
    # not start a line)
    return open(path, encoding="ascii", errors="replace", newline="\n")


def read_carmen(
    path, max_range: float = DEFAULT_MAX_RANGE, max_scans: int | None = None
) -> CarmenLog:
    """Read the ``FLASER`` scans of a CARMEN log (gzip detected from the file's magic bytes).

    Parameters
    ----------
    path : str or Path
        Log file (``.log`` or ``.log.gz``).
    max_range : float
        Readings at or beyond this distance are no returns, m.
    max_scans : int, optional
        Stop after this many scans (a slice of a long log).

    Returns
    -------
    CarmenLog

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    DatasetFormatError
        A ``FLASER`` line is malformed (wrong field count, non-numbers, non-finite pose); names file
        and line.
    """
    path = Path(path)
    if not (np.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be > 0 m, got {max_range!r}")
    if max_scans is not None and max_scans < 0:
        raise ValueError(f"max_scans must be >= 0, got {max_scans}")
    if not path.is_file():
        raise FileNotFoundError(2, "no such file", str(path))
    ranges: list[np.ndarray] = []
    nums: list[np.ndarray] = []
    lines: list[int] = []
    other: Counter = Counter()
    with _open_text(path) as fh:
        try:
            for lineno, line in enumerate(fh, start=1):
                if max_scans is not None and len(ranges) >= max_scans:
                    break
                parts = line.split()
                if not parts or parts[0].startswith("#"):
                    continue
                if parts[0] != "FLASER":
                    other[parts[0]] += 1
                    continue
                r, v = _parse_flaser(parts, path, lineno)
                ranges.append(r)
                nums.append(v)
                lines.append(lineno)
        # a truncated or corrupt gzip stream (bad header, CRC, length or deflate data)
        except (OSError, EOFError, zlib.error) as e:
            raise DatasetFormatError(path, None, f"cannot decompress: {e}") from e
    v = np.array(nums, dtype=float).reshape(-1, 7)
    return CarmenLog(
        path=str(path),
        ranges=tuple(ranges),
        poses=v[:, 0:3].copy(),
        odometry=v[:, 3:6].copy(),
        times=v[:, 6].copy(),
        line_numbers=np.array(lines, dtype=np.int64),
        max_range=float(max_range),
        other_messages=dict(other),
    )


def _parse_flaser(parts: list[str], path: Path, lineno: int) -> tuple[np.ndarray, np.ndarray]:
    if len(parts) < 2:
        raise DatasetFormatError(path, lineno, "FLASER line without a beam count")
    try:
        n = int(parts[1])
    except ValueError:
        raise DatasetFormatError(
            path, lineno, f"FLASER beam count is not an integer: {parts[1]!r}"
        ) from None
    if n < 1:
        raise DatasetFormatError(path, lineno, f"FLASER beam count must be >= 1, got {n}")
    if len(parts) != n + _EXTRA_FIELDS:
        raise DatasetFormatError(
            path,
            lineno,
            f"FLASER with {n} beams needs {n + _EXTRA_FIELDS} fields, got {len(parts)}",
        )
    try:
        r = np.array(parts[2 : 2 + n], dtype=float)
        # pose (3), odometry (3), timestamp; parts[-2] is the host name, parts[-1] the logger time
        v = np.array(parts[2 + n : 2 + n + 7], dtype=float)
    except ValueError as e:
        raise DatasetFormatError(path, lineno, f"FLASER field is not a number ({e})") from None
    if not np.all(np.isfinite(v)):
        raise DatasetFormatError(path, lineno, "FLASER pose, odometry or time is not finite")
    return r, v


def spread_indices(
    log: CarmenLog, k: int, spacing: float, rng: np.random.Generator | None = None
) -> np.ndarray:
    """Indices of ``k`` scans spaced ``spacing`` metres apart along the trajectory.

    The run of ``k`` views covers ``(k - 1) * spacing`` metres of path (or the whole path, evenly,
    when it is shorter), so consecutive views stand a few metres apart and overlap. Where the run
    starts is drawn from ``rng`` (uniform over the admissible start distances); without ``rng`` it
    is centred on the log.

    Raises
    ------
    ValueError
        ``k`` < 1, ``spacing`` <= 0, or the log holds fewer than ``k`` scans.
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be > 0 m, got {spacing!r}")
    if len(log) < k:
        raise ValueError(f"{log.path}: {len(log)} scans, fewer than the {k} views asked for")
    s = log.path_length()
    span = min((k - 1) * spacing, s[-1])
    free = s[-1] - span
    start = rng.uniform(0.0, free) if rng is not None else 0.5 * free
    targets = start + np.linspace(0.0, span, k)
    idx = np.searchsorted(s, targets).clip(0, len(log) - 1)
    # a robot standing still leaves many scans at one arc length: keep indices distinct
    for j in range(1, k):
        if idx[j] <= idx[j - 1]:
            idx[j] = idx[j - 1] + 1
    if idx[-1] >= len(log):
        idx = np.arange(len(log) - k, len(log))
    return idx
