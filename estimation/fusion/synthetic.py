"""Synthetic inputs for examples, tests and benchmarks: a known room, ray-cast scans of it,
perturbed poses."""

from __future__ import annotations

import numpy as np

from chainscout.core.angles import wrap_angle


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
