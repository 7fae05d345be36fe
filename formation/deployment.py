"""Deployment by coverage gain: where on its way a robot should stop and become a monitor.

The chain's link rules (Eqs. 23-25 plus line of sight on the known map, :mod:`.chain`) say where a
robot MAY stop; this module says where it SHOULD: at the candidate point that adds the most
expected coverage to what the standing monitors already see.

Expected visibility on a partially known map
--------------------------------------------
From a candidate point, beams are marched (a third of a cell per sample) up to the LiDAR range on
the KNOWN map:

* a known-free cell is seen with the beam's transmission ``T`` (1 at the start);
* a known-occupied cell (or the map edge) stops the beam;
* an unknown cell is free with probability ``p_free`` (the fraction of free cells among the known
  cells of the map): it counts ``T * p_free`` and the beam goes on with ``T <- T * p_free``.

A cell's expected visibility from the point is the largest value any beam gives it. The monitors'
expected visibility is combined as independent views, ``s = 1 - prod(1 - v_i)``, and a
candidate's marginal gain is ``sum_c v_c (1 - s_c)`` in cells (only cells free or unknown count,
walls are not area). On a 45 % maze ``p_free`` is about 0.55, so three unknown cells in a row
already weigh less than 0.2: the score rewards what is known to be open and gives a room seen
through a doorway most of its weight, a wall of fog little.

Everything here is a pure function of the known grid and points, except the small
:class:`CoverageScorer` that caches per-candidate visibility and the monitors' union.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FREE, UNKNOWN, BLOCKED = 0, 1, 2
_UNSET = object()


def cell_codes(known) -> np.ndarray:
    """``(H, W)`` int8 codes of a known grid: 0 free, 1 unknown, 2 occupied."""
    codes = np.full(known.shape, UNKNOWN, dtype=np.int8)
    codes[known.free_mask] = FREE
    codes[known.occupied_mask] = BLOCKED
    return codes


def free_probability(codes: np.ndarray, floor: float = 0.05) -> float:
    """Fraction of free cells among the known cells (``floor`` when almost nothing is known)."""
    known = codes != UNKNOWN
    n = int(known.sum())
    if n == 0:
        return 0.5
    return float(max(floor, np.count_nonzero(codes[known] == FREE) / n))


def expected_visibility(
    codes: np.ndarray,
    resolution: float,
    origin,
    points,
    max_range: float,
    p_free: float,
    n_beams: int = 180,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Expected visibility of the cells around each point (see the module docstring).

    Parameters
    ----------
    codes : numpy.ndarray
        ``(H, W)`` codes of :func:`cell_codes`.
    resolution : float
        Cell size, m.
    origin : array_like
        Grid origin ``(x, y[, yaw])``, m and rad (yaw must be 0).
    points : array_like
        ``(K, 2)`` sensor positions, m.
    max_range : float
        Sensor range, m.
    p_free : float
        Probability that an unknown cell is free, in (0, 1].
    n_beams : int
        Beams per point.

    Returns
    -------
    list of (numpy.ndarray, numpy.ndarray)
        Per point, the flat cell indices ``row * W + col`` it may see and their expected
        visibility in (0, 1] (occupied cells are left out).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if not (0.0 < p_free <= 1.0):
        raise ValueError(f"p_free must be in (0, 1], got {p_free!r}")
    if not (math.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be > 0 m, got {max_range!r}")
    o = np.asarray(origin, dtype=float).ravel()
    if len(o) > 2 and abs(o[2]) > 1e-12:
        raise ValueError("expected_visibility: rotated grids are not supported")
    h, w = codes.shape
    k = len(pts)
    if k == 0:
        return []
    step = resolution / 3.0
    s = np.arange(1, int(math.ceil(max_range / step)) + 1) * step  # (S,)
    ang = np.arange(n_beams) * (2 * math.pi / n_beams)
    dx, dy = np.cos(ang), np.sin(ang)
    gx = (pts[:, 0, None, None] + dx[None, :, None] * s[None, None, :] - o[0]) / resolution
    gy = (pts[:, 1, None, None] + dy[None, :, None] * s[None, None, :] - o[1]) / resolution
    col, row = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)  # (K, B, S)
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    flat = np.where(inside, row * w + col, -1)
    code = np.where(inside, codes.ravel()[np.clip(flat, 0, h * w - 1)], BLOCKED)
    # a beam ends at its first blocking sample: everything from there on is unseen
    open_ = np.cumsum(code == BLOCKED, axis=2) == 0
    # the same cell is sampled about three times in a row: count each unknown cell once
    new_cell = np.ones_like(open_)
    new_cell[..., 1:] = flat[..., 1:] != flat[..., :-1]
    unk_new = (code == UNKNOWN) & new_cell
    before = np.cumsum(unk_new, axis=2) - unk_new  # unknown cells passed before this sample
    # a repeated sample of an unknown cell is worth as much as its first one
    before = np.where((code == UNKNOWN) & ~new_cell, before - 1, before)
    val = np.power(p_free, before) * np.where(code == UNKNOWN, p_free, 1.0)
    val = np.where(open_, val, 0.0)
    # the start cell is seen with certainty when it is not blocked
    c0 = np.floor((pts - o[:2]) / resolution).astype(np.int64)
    out = []
    for j in range(k):
        keep = open_[j]
        f, v = flat[j][keep], val[j][keep]
        r, c = c0[j, 1], c0[j, 0]
        if 0 <= r < h and 0 <= c < w and codes[r, c] != BLOCKED:
            f = np.concatenate([f, [r * w + c]])
            v = np.concatenate([v, [1.0]])
        if f.size == 0:
            out.append((np.zeros(0, np.int64), np.zeros(0)))
            continue
        order = np.lexsort((-v, f))
        f, v = f[order], v[order]
        first = np.ones(f.size, dtype=bool)
        first[1:] = f[1:] != f[:-1]
        out.append((f[first], v[first]))
    return out


@dataclass(frozen=True)
class Candidate:
    """A scored candidate point.

    Attributes
    ----------
    xy : tuple of float
        Position, m.
    gain : float
        Marginal expected coverage, cells.
    arc : float
        Position along the robot's route, m (negative: behind the robot, already passed).
    """

    xy: tuple[float, float]
    gain: float
    arc: float


class CoverageScorer:
    """Marginal expected coverage of candidate points against the monitors standing.

    Parameters
    ----------
    max_range : float
        LiDAR range, m.
    n_beams : int
        Beams per point (180 leaves no cell unvisited out to 5 m at 0.2 m/cell... nearly: the
        score is a sum over hundreds of cells and tolerates a missed one).
    quantum : float
        Candidate positions are cached on a lattice of this spacing, m.
    """

    def __init__(self, max_range: float, n_beams: int = 180, quantum: float = 0.05):
        self.max_range = float(max_range)
        self.n_beams = int(n_beams)
        self.quantum = float(quantum)
        self._cache: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._version: object = _UNSET
        self._seen: np.ndarray | None = None
        self._shape = None

    def _sync(self, known, version) -> None:
        if self._shape != known.shape:
            self._shape = known.shape
            self._seen = np.zeros(known.shape[0] * known.shape[1])
            self._cache.clear()
        if version is None or version != self._version:
            # a new map: every cached view may see further now
            self._cache.clear()
            self._version = version
            self._codes = cell_codes(known)
            self._p_free = free_probability(self._codes)

    def _views(self, known, pts: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        keys = [(int(round(x / self.quantum)), int(round(y / self.quantum))) for x, y in pts]
        missing = [j for j, key in enumerate(keys) if key not in self._cache]
        if missing:
            views = expected_visibility(
                self._codes,
                known.resolution,
                known.origin,
                pts[missing],
                self.max_range,
                self._p_free,
                self.n_beams,
            )
            for j, view in zip(missing, views, strict=True):
                self._cache[keys[j]] = view
        return [self._cache[key] for key in keys]

    def add_monitor(self, known, xy, version=None) -> None:
        """A monitor stands at ``xy`` (m): its expected view joins the union."""
        self._sync(known, version)
        ((f, v),) = self._views(known, np.asarray(xy, dtype=float).reshape(1, 2))
        self._seen[f] = 1.0 - (1.0 - self._seen[f]) * (1.0 - v)

    def gains(self, known, points, version=None) -> np.ndarray:
        """``(K,)`` marginal expected coverage of ``points`` (``(K, 2)``, m), cells.

        ``version`` identifies the known map (any hashable; the same value means the same map):
        the candidates' views are cached while it stays the same.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        self._sync(known, version)
        if len(pts) == 0:
            return np.zeros(0)
        return np.array(
            [float(np.sum(v * (1.0 - self._seen[f]))) for f, v in self._views(known, pts)]
        )

    @property
    def seen(self) -> np.ndarray | None:
        """``(H * W,)`` the monitors' combined expected visibility (``None`` before any map)."""
        return self._seen


def route_candidates(
    route, position, spacing: float, behind: float
) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` (m) along a polyline ``route`` (``(N, 2)``, m, oldest first, the
    robot's own recent positions and then the way ahead of it), from ``behind`` m before the
    point nearest to ``position`` to the end.

    Returns
    -------
    xy : numpy.ndarray
        ``(K, 2)`` candidate points, m.
    arc : numpy.ndarray
        ``(K,)`` arc length from the robot's nearest point, m (negative behind it).
    """
    r = np.asarray(route, dtype=float).reshape(-1, 2)
    if len(r) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    seg = np.hypot(*np.diff(r, axis=0).T) if len(r) > 1 else np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    p = np.asarray(position, dtype=float).reshape(2)
    if len(r) > 1:
        # the robot's place on the route: its projection on the nearest segment
        a, d = r[:-1], np.diff(r, axis=0)
        dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
        t = np.clip(np.einsum("ij,ij->i", p - a, d) / dd, 0.0, 1.0)
        j = int(np.argmin(np.hypot(*(a + t[:, None] * d - p).T)))
        s0 = cum[j] + t[j] * seg[j]
    else:
        s0 = 0.0
    lo = max(0.0, s0 - behind)
    if cum[-1] - lo <= 0:
        return r[-1:].copy(), np.zeros(1)
    s = np.arange(lo, cum[-1] + 1e-9, spacing)
    if cum[-1] - s[-1] > 0.25 * spacing:
        s = np.append(s, cum[-1])
    x = np.interp(s, cum, r[:, 0])
    y = np.interp(s, cum, r[:, 1])
    return np.column_stack([x, y]), s - s0


def choose_stop(
    candidates: list[Candidate],
    current_gain: float,
    *,
    min_gain: float,
    accept_fraction: float,
    reach: float,
    dist_to_best: float,
) -> bool:
    """Whether the robot stops now, given the best candidate seen so far.

    Parameters
    ----------
    candidates : list of Candidate
        The candidates that keep the link; the best is the one with the largest gain.
    current_gain : float
        Gain of the robot's current position, cells.
    min_gain : float
        A best gain below this does not make the robot stop early (it goes on to the link's
        end, as the link rule alone would), cells.
    accept_fraction : float
        Once the best point is behind the robot, it stops where its own gain is at least this
        fraction of the best, in (0, 1].
    reach : float
        The robot has arrived at the best point within this distance, m.
    dist_to_best : float
        Distance from the robot to the best candidate, m.
    """
    if not candidates:
        return False
    best = max(candidates, key=lambda c: c.gain)
    if best.gain < min_gain:
        return False
    if dist_to_best <= reach:
        return True
    return best.arc < 0 and current_gain >= accept_fraction * best.gain


__all__ = [
    "BLOCKED",
    "FREE",
    "UNKNOWN",
    "Candidate",
    "CoverageScorer",
    "cell_codes",
    "choose_stop",
    "expected_visibility",
    "free_probability",
    "route_candidates",
]
