"""Exact ray casting on occupancy grids (Amanatides-Woo grid traversal, compiled with numba).

Cells are closed squares: a ray that touches an occupied cell, even at a corner, hits it. All
functions take the boolean ``occupied`` array ``(H, W)`` (row grows with y, column with x), the
cell size ``resolution`` (m/cell) and the grid ``origin`` ``(x, y[, yaw])`` of the lower-left corner
of cell ``(0, 0)`` in the world, as :class:`core.grid.OccupancyGrid` does. Space outside the grid is
empty: a beam leaving the grid gets no return.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_TIE = 1e-12


def _origin3(origin) -> tuple[float, float, float]:
    o = tuple(float(v) for v in origin)
    if len(o) == 2:
        o = (*o, 0.0)
    if len(o) != 3 or not all(math.isfinite(v) for v in o):
        raise ValueError(f"origin must be finite (x, y[, yaw]), got {origin!r}")
    return o


def _check_grid(occupied, resolution) -> np.ndarray:
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.ndim != 2 or occ.size == 0:
        raise ValueError(f"occupied must be a non-empty 2-D bool array, got shape {occ.shape}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be > 0 m/cell, got {resolution!r}")
    return occ


def to_grid_units(xy, origin, resolution) -> np.ndarray:
    """World points ``(..., 2)`` (m) to continuous grid coordinates ``(..., 2)`` as ``(x, y)`` in
    cell units (cell ``(r, c)`` spans ``[c, c+1) x [r, r+1)``)."""
    gx, gy, _ = _to_grid_frame(np.asarray(xy, dtype=float), None, _origin3(origin), resolution)
    return np.stack([gx, gy], axis=-1)


def _to_grid_frame(xy: np.ndarray, angles: np.ndarray | None, origin3, resolution):
    """World points (m) and angles (rad) to grid-frame cell units and angles."""
    ox, oy, yaw = origin3
    dx, dy = xy[..., 0] - ox, xy[..., 1] - oy
    if yaw != 0.0:
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = c * dx + s * dy, -s * dx + c * dy
    gx, gy = dx / resolution, dy / resolution
    ga = None if angles is None else angles - yaw
    return gx, gy, ga


@numba.njit(cache=True, inline="always")
def _cell_occ(occ, r, c):
    h, w = occ.shape
    if r < 0 or c < 0 or r >= h or c >= w:
        return False
    return occ[r, c]


@numba.njit(cache=True)
def _entry(x0, y0, dx, dy, h, w):
    """Parameter t (cell units) at which the ray enters the box [0, w] x [0, h]; -1 if never."""
    t0, t1 = 0.0, np.inf
    if dx == 0.0:
        if x0 < 0.0 or x0 >= w:
            return -1.0
    else:
        a, b = -x0 / dx, (w - x0) / dx
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    if dy == 0.0:
        if y0 < 0.0 or y0 >= h:
            return -1.0
    else:
        a, b = -y0 / dy, (h - y0) / dy
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    if t0 >= t1:
        return -1.0
    return t0


@numba.njit(cache=True)
def _trace(occ, x0, y0, dx, dy, tlim, cells_out, k0):
    """Walk one ray from (x0, y0) (cell units) along unit (dx, dy) up to parameter ``tlim``.

    Returns ``(t_hit, n)``: the parameter of the first occupied cell touched (``inf`` if none
    before ``tlim``) and the number of visited cells written to ``cells_out[k0:]`` as flat indices
    (only when ``cells_out`` has room; it is sized by the caller). Visited cells are those entered at
    a parameter below ``min(t_hit, tlim)``.
    """
    h, w = occ.shape
    t = 0.0
    if x0 < 0.0 or y0 < 0.0 or x0 >= w or y0 >= h:
        t = _entry(x0, y0, dx, dy, h, w)
        if t < 0.0 or t >= tlim:
            return np.inf, 0
    px, py = x0 + t * dx, y0 + t * dy
    c = min(max(int(math.floor(px)), 0), w - 1)
    r = min(max(int(math.floor(py)), 0), h - 1)
    n = 0
    record = cells_out.shape[0] > 0
    if occ[r, c]:
        return t, 0
    if record:
        cells_out[k0 + n] = r * w + c
    n += 1
    stepx = 1 if dx > 0.0 else -1
    stepy = 1 if dy > 0.0 else -1
    tdx = 1.0 / abs(dx) if dx != 0.0 else np.inf
    tdy = 1.0 / abs(dy) if dy != 0.0 else np.inf
    if dx > 0.0:
        tmx = t + (c + 1 - px) / dx
    elif dx < 0.0:
        tmx = t + (px - c) / -dx
    else:
        tmx = np.inf
    if dy > 0.0:
        tmy = t + (r + 1 - py) / dy
    elif dy < 0.0:
        tmy = t + (py - r) / -dy
    else:
        tmy = np.inf
    while True:
        if abs(tmx - tmy) <= _TIE * max(1.0, tmx):
            # through a corner: the two side cells are touched too
            tn = tmx
            if tn >= tlim:
                return np.inf, n
            if _cell_occ(occ, r, c + stepx) or _cell_occ(occ, r + stepy, c):
                return tn, n
            c += stepx
            r += stepy
            tmx += tdx
            tmy += tdy
        elif tmx < tmy:
            tn = tmx
            if tn >= tlim:
                return np.inf, n
            c += stepx
            tmx += tdx
        else:
            tn = tmy
            if tn >= tlim:
                return np.inf, n
            r += stepy
            tmy += tdy
        if r < 0 or c < 0 or r >= h or c >= w:
            return np.inf, n
        if occ[r, c]:
            return tn, n
        if record:
            cells_out[k0 + n] = r * w + c
        n += 1


@numba.njit(cache=True)
def _cast_many(occ, gx, gy, ga, tlim):
    n = gx.shape[0]
    out = np.empty(n)
    empty = np.empty(0, np.int64)
    for b in range(n):
        th, _ = _trace(occ, gx[b], gy[b], math.cos(ga[b]), math.sin(ga[b]), tlim, empty, 0)
        out[b] = th if th < tlim else tlim
    return out


@numba.njit(cache=True)
def _cells_many(occ, gx, gy, ga, tlims, cap):
    n = gx.shape[0]
    buf = np.empty(n * cap, np.int64)
    k = 0
    for b in range(n):
        if not (tlims[b] > 0.0):
            continue
        _, m = _trace(occ, gx[b], gy[b], math.cos(ga[b]), math.sin(ga[b]), tlims[b], buf, k)
        k += m
    return buf[:k]


def _broadcast_origins(origins_xy, n: int) -> np.ndarray:
    o = np.asarray(origins_xy, dtype=float)
    if o.shape == (2,):
        o = np.broadcast_to(o, (n, 2))
    if o.shape != (n, 2):
        raise ValueError(f"origins_xy must be (2,) or ({n}, 2), got {o.shape}")
    if not np.isfinite(o).all():
        raise ValueError("origins_xy must be finite")
    return o


def cast_rays(occupied, resolution, origin, origins_xy, angles, max_range) -> np.ndarray:
    """Range to the first occupied cell along each ray.

    Parameters
    ----------
    occupied : numpy.ndarray
        ``(H, W)`` bool, True = occupied.
    resolution : float
        Cell size, m/cell.
    origin : tuple
        Grid origin ``(x, y[, yaw])``, m and rad.
    origins_xy : array_like
        Ray start points ``(B, 2)`` or one ``(2,)`` shared by all rays, world frame, m.
    angles : array_like
        ``(B,)`` ray directions in the world frame, rad.
    max_range : float
        Longest range, m (> 0).

    Returns
    -------
    numpy.ndarray
        ``(B,)`` ranges, m; ``max_range`` where nothing was hit within range, 0 for rays starting
        inside an occupied cell.
    """
    occ = _check_grid(occupied, resolution)
    o3 = _origin3(origin)
    if not (math.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be > 0 m, got {max_range!r}")
    ang = np.ascontiguousarray(np.asarray(angles, dtype=float).ravel())
    if not np.isfinite(ang).all():
        raise ValueError("angles must be finite")
    xy = _broadcast_origins(origins_xy, ang.shape[0])
    gx, gy, ga = _to_grid_frame(xy, ang, o3, resolution)
    t = _cast_many(
        occ, np.ascontiguousarray(gx), np.ascontiguousarray(gy), ga, max_range / resolution
    )
    return np.minimum(t * resolution, max_range)


def ray_cells(occupied, resolution, origin, origins_xy, angles, lengths) -> np.ndarray:
    """Flat indices ``row * W + col`` of the cells each ray passes before its length or a hit.

    A cell counts when the ray enters it at a distance strictly below the ray's ``lengths`` entry
    and before it touches an occupied cell; the start cell counts when it is free. Indices may repeat
    across rays. ``lengths`` is ``(B,)`` or a scalar, m; rays with length <= 0 or NaN are skipped.
    """
    occ = _check_grid(occupied, resolution)
    o3 = _origin3(origin)
    ang = np.ascontiguousarray(np.asarray(angles, dtype=float).ravel())
    lens = np.broadcast_to(np.asarray(lengths, dtype=float), ang.shape).astype(float)
    xy = _broadcast_origins(origins_xy, ang.shape[0])
    ok = np.isfinite(ang) & np.isfinite(lens) & (lens > 0)
    lens = np.where(ok, lens, 0.0)
    ang = np.where(ok, ang, 0.0)
    gx, gy, ga = _to_grid_frame(xy, ang, o3, resolution)
    tl = lens / resolution
    cap = int(2 * math.ceil(float(tl.max(initial=0.0))) + 4)
    return _cells_many(
        occ, np.ascontiguousarray(gx), np.ascontiguousarray(gy), ga, np.ascontiguousarray(tl), cap
    )


def ray_circle_ranges(origin_xy, dirs, centres, radii, max_range):
    """First intersection of rays from one point with circles (exact, vectorised).

    Parameters
    ----------
    origin_xy : array_like
        Ray start ``(2,)``, m.
    dirs : numpy.ndarray
        ``(B, 2)`` unit directions.
    centres, radii : numpy.ndarray
        ``(K, 2)`` circle centres and ``(K,)`` radii, m.
    max_range : float
        Longest range, m.

    Returns
    -------
    ranges : numpy.ndarray
        ``(B,)`` distance to the nearest circle (``inf`` if none within ``max_range``); 0 when the
        start lies inside a circle.
    index : numpy.ndarray
        ``(B,)`` index of that circle, ``-1`` for none.
    """
    dirs = np.asarray(dirs, dtype=float).reshape(-1, 2)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    b_n = dirs.shape[0]
    if centres.shape[0] == 0:
        return np.full(b_n, np.inf), np.full(b_n, -1, dtype=np.int64)
    f = np.asarray(origin_xy, dtype=float)[None, :] - centres  # (K, 2)
    b = dirs @ f.T  # (B, K): u . f
    c = np.einsum("kj,kj->k", f, f) - radii**2  # (K,)
    disc = b * b - c[None, :]
    sq = np.sqrt(np.maximum(disc, 0.0))
    t_near = -b - sq
    t_far = -b + sq
    t = np.where(t_near >= 0, t_near, np.where(t_far >= 0, 0.0, np.inf))
    t = np.where((disc >= 0) & (t <= max_range), t, np.inf)
    idx = np.argmin(t, axis=1)
    rng = t[np.arange(b_n), idx]
    return rng, np.where(np.isfinite(rng), idx, -1)


def default_beam_count(max_range: float, resolution: float, fov: float = 2 * math.pi) -> int:
    """Beams so that neighbouring beams are at most half a cell apart at ``max_range``."""
    return max(8, int(math.ceil(fov * max_range / resolution * 2.0)))


def visible_cells(
    occupied,
    resolution,
    origin,
    pose_xy,
    max_range,
    fov: float = 2 * math.pi,
    heading: float = 0.0,
    n_beams: int | None = None,
) -> np.ndarray:
    """Cells a sensor at ``pose_xy`` sees: free cells its beams cross plus the cells they hit.

    Parameters
    ----------
    occupied, resolution, origin
        The grid, as in :func:`cast_rays`.
    pose_xy : array_like
        Sensor position ``(x, y)``, m.
    max_range : float
        Sensor range, m.
    fov : float
        Field of view, rad, centred on ``heading``; ``2*pi`` for all around.
    heading : float
        Direction of the field-of-view centre in the world frame, rad.
    n_beams : int, optional
        Beams to cast; default :func:`default_beam_count` (dense enough to reach every cell in range).

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` bool mask.
    """
    occ = _check_grid(occupied, resolution)
    if not (math.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be > 0 m, got {max_range!r}")
    if not (0 < fov <= 2 * math.pi + 1e-12):
        raise ValueError(f"fov must be in (0, 2*pi] rad, got {fov!r}")
    nb = default_beam_count(max_range, resolution, fov) if n_beams is None else int(n_beams)
    if nb < 1:
        raise ValueError(f"n_beams must be >= 1, got {n_beams!r}")
    if fov >= 2 * math.pi - 1e-12:
        ang = heading + np.arange(nb) * (2 * math.pi / nb)
    else:
        ang = heading + np.linspace(-fov / 2, fov / 2, nb)
    p = np.asarray(pose_xy, dtype=float).reshape(2)
    rng = cast_rays(occ, resolution, origin, p, ang, max_range)
    seen = np.zeros(occ.size, dtype=bool)
    seen[ray_cells(occ, resolution, origin, p, ang, rng)] = True
    hit = rng < max_range
    if hit.any():
        o3 = _origin3(origin)
        eps = 1e-6 * resolution
        # the hit point sits on the hit cell's boundary; step just past it into the cell
        end = p + (rng[hit] + eps)[:, None] * np.column_stack([np.cos(ang[hit]), np.sin(ang[hit])])
        gx, gy, _ = _to_grid_frame(end, None, o3, resolution)
        r, c = np.floor(gy).astype(np.int64), np.floor(gx).astype(np.int64)
        h, w = occ.shape
        ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        seen[r[ok] * w + c[ok]] = True
    return seen.reshape(occ.shape)


def line_of_sight(occupied, resolution, origin, a_xy, b_xy, margin_m: float = 0.0) -> bool:
    """True when the segment from ``a_xy`` to ``b_xy`` (m) touches no occupied cell.

    With ``margin_m > 0`` the segment must also keep at least that clearance (m) from every
    occupied cell (exact segment-to-square distance). Segments leaving the grid are unobstructed
    outside it.
    """
    occ = _check_grid(occupied, resolution)
    o3 = _origin3(origin)
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise ValueError(f"margin_m must be >= 0 m, got {margin_m!r}")
    a = np.asarray(a_xy, dtype=float).reshape(2)
    b = np.asarray(b_xy, dtype=float).reshape(2)
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("line_of_sight: end points must be finite")
    d = b - a
    length = float(np.hypot(*d))
    if length > 0:
        ang = math.atan2(d[1], d[0])
        r = cast_rays(occ, resolution, o3, a, np.array([ang]), length + 1e-12)[0]
        if r < length:
            return False
    else:
        gx, gy, _ = _to_grid_frame(a, None, o3, resolution)
        rc = (int(math.floor(gy)), int(math.floor(gx)))
        h, w = occ.shape
        if 0 <= rc[0] < h and 0 <= rc[1] < w and occ[rc]:
            return False
    if margin_m == 0:
        return True
    return _segment_clearance(occ, resolution, o3, a, b, margin_m) >= margin_m


def _segment_clearance(occ, resolution, o3, a, b, margin_m) -> float:
    """Distance (m) from segment ``a``-``b`` to the nearest occupied cell square.

    Only cells within ``margin_m`` of the segment's bounding box are examined, so the answer is exact
    below ``margin_m`` and ``inf`` beyond it. The segment is assumed not to touch an occupied cell.
    The window is scanned by a compiled kernel with the same operations per cell as
    the array formulation it replaced (kept in its test; ``hypot`` is the C library's in both).
    """
    ga = np.array(_to_grid_frame(a, None, o3, resolution)[:2])
    gb = np.array(_to_grid_frame(b, None, o3, resolution)[:2])
    h, w = occ.shape
    pad = margin_m / resolution + 1.0
    c0, r0 = np.floor(np.minimum(ga, gb) - pad).astype(int)
    c1, r1 = np.floor(np.maximum(ga, gb) + pad).astype(int) + 1
    r0, c0 = max(r0, 0), max(c0, 0)
    r1, c1 = min(r1, h), min(c1, w)
    if r0 >= r1 or c0 >= c1:
        return math.inf
    d = gb - ga
    dd = float(d @ d)
    best = _window_clearance(
        occ, int(r0), int(r1), int(c0), int(c1), ga[0], ga[1], gb[0], gb[1], d[0], d[1], dd
    )
    return best * resolution if best < math.inf else math.inf


@numba.njit(cache=True)
def _window_clearance(occ, r0, r1, c0, c1, ax, ay, bx, by, dx, dy, dd):
    best = math.inf
    for r in range(r0, r1):
        for c in range(c0, c1):
            if not occ[r, c]:
                continue
            x0, y0 = float(c), float(r)  # lower-left corner, cells
            # distance from the end points to the square [x0, x0+1] x [y0, y0+1]
            for px, py in ((ax, ay), (bx, by)):
                ex = max(max(x0 - px, px - (x0 + 1)), 0.0)
                ey = max(max(y0 - py, py - (y0 + 1)), 0.0)
                best = min(best, math.hypot(ex, ey))
            # and from the square's corners to the segment
            for cx, cy in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)):
                px, py = x0 + cx, y0 + cy
                t = 0.0
                if dd > 0:
                    t = min(max(((px - ax) * dx + (py - ay) * dy) / dd, 0.0), 1.0)
                best = min(best, math.hypot(px - (ax + t * dx), py - (ay + t * dy)))
    return best
