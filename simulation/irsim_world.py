"""A mission's world as an ir-sim world: the true map as ir-sim's obstacle image and a world YAML
with the same robots, LiDAR and moving discs, for the peer rows of ``chainscout bench mission``.

ir-sim (PyPI ``ir-sim``) reads an obstacle image as a grey level per cell (``100 * (1 - grey)``
is the occupancy in percent; above 50 is an obstacle) with image row 0 at the top of the world
(largest ``y``) and spreads the image over ``world.width`` x ``world.height`` metres from
``world.offset``; so one pixel per cell at the grid's resolution reproduces the grid.

Nothing here imports ir-sim: the files are plain PNG and YAML; the benchmark loads them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from chainscout.core.atomic import atomic_path, atomic_write_text
from chainscout.core.grid import OccupancyGrid

#: Grey levels of the exported obstacle image: solid cells black, free cells white.
SOLID_GREY, FREE_GREY = 0, 255


def solid_mask(grid: OccupancyGrid) -> np.ndarray:
    """``(H, W)`` bool: the cells the simulator treats as solid (occupied or unknown, as in
    :class:`~chainscout.simulation.world.World`)."""
    return grid.occupied_mask | grid.unknown_mask


def obstacle_image(grid: OccupancyGrid) -> np.ndarray:
    """ir-sim's obstacle image of ``grid``: ``(H, W)`` uint8, one pixel per cell, solid cells
    :data:`SOLID_GREY`, free cells :data:`FREE_GREY`, image row 0 the grid's top row.

    Raises
    ------
    ValueError
        The grid is rotated (ir-sim's world has no yaw).
    """
    if abs(grid.origin[2]) > 1e-12:
        raise ValueError(f"obstacle_image: ir-sim has no rotated maps, origin {grid.origin}")
    img = np.where(solid_mask(grid), SOLID_GREY, FREE_GREY).astype(np.uint8)
    return img[::-1].copy()


def image_occupancy(img) -> np.ndarray:
    """The solid cells ``(H, W)`` bool (grid row order, row 0 at the bottom) that ir-sim reads
    from an obstacle image: ``100 * (1 - grey / 255) > 50``, bottom row first."""
    a = np.asarray(img)
    grey = a[..., :3] @ np.array([0.2989, 0.5870, 0.1140]) if a.ndim == 3 else a
    scale = np.iinfo(a.dtype).max if np.issubdtype(a.dtype, np.integer) else 1.0
    return (100.0 * (1.0 - np.asarray(grey, dtype=float) / scale) > 50.0)[::-1]


def write_world(
    folder,
    grid: OccupancyGrid,
    poses,
    radius: float,
    v_max: float,
    omega_max: float,
    lidar_range: float,
    lidar_beams: int,
    dt: float,
    discs=(),
    model: str = "unicycle",
    name: str = "chainscout",
) -> Path:
    """Write ``NAME.png`` (:func:`obstacle_image`) and ``NAME.yaml`` (ir-sim's world file) into
    ``folder``; returns the YAML's path.

    Parameters
    ----------
    folder : path-like
        An existing folder.
    grid : OccupancyGrid
        The true map (not rotated).
    poses : array_like
        ``(R, 3)`` robot start poses ``[x, y, theta]``, m and rad.
    radius, v_max, omega_max : float
        Robot disc radius (m), speed limit (m/s) and yaw-rate limit (rad/s).
    lidar_range : float
        LiDAR range, m.
    lidar_beams : int
        Beams per scan over the full circle (ir-sim spreads ``number`` beams over
        ``angle_range`` end to end, so the range is one beam short of a circle: the same beam
        spacing as ours, without a duplicate end beam).
    dt : float
        Step, s (ir-sim's ``step_time``; its LiDAR scans every step).
    discs : sequence of (xy, radius, velocity)
        Moving discs: centre (m), radius (m) and velocity (m/s); ir-sim obstacles with ``omni``
        kinematics, driven by the caller's actions.
    model : {"unicycle", "mecanum"}
        ``diff`` or ``omni`` kinematics in ir-sim.

    Notes
    -----
    ``collision_mode: unobstructed``: the robots report collisions but are not stopped, so
    commands replayed from a mission keep the same paths. There is no ``plot`` or ``behavior``
    section: the caller drives every object and runs the environment headless.
    """
    folder = Path(folder)
    image = folder / f"{name}.png"
    with atomic_path(image) as tmp:
        Image.fromarray(obstacle_image(grid), mode="L").save(tmp, format="PNG")
    rows, cols = grid.shape
    res = grid.resolution
    kin = {"unicycle": "diff", "mecanum": "omni"}[model]
    span = 2 * math.pi * (lidar_beams - 1) / lidar_beams
    lidar = {
        "type": "lidar2d",
        "range_min": 0.0,
        "range_max": float(lidar_range),
        "angle_range": float(span),
        "number": int(lidar_beams),
        "noise": False,
    }
    robots = [
        {
            "kinematics": {"name": kin},
            "shape": {"name": "circle", "radius": float(radius)},
            "state": [float(p[0]), float(p[1]), float(p[2])],
            "vel_max": [float(v_max), float(omega_max)],
            "vel_min": [-float(v_max), -float(omega_max)],
            "sensors": [dict(lidar)],
        }
        for p in np.asarray(poses, dtype=float).reshape(-1, 3)
    ]
    obstacles = [
        {
            "kinematics": {"name": "omni"},
            "shape": {"name": "circle", "radius": float(r)},
            "state": [float(xy[0]), float(xy[1]), 0.0],
            "vel_max": [float(np.hypot(*v)) + 1e-9] * 2,
            "vel_min": [-(float(np.hypot(*v)) + 1e-9)] * 2,
        }
        for xy, r, v in discs
    ]
    world = {
        "world": {
            "height": float(rows * res),
            "width": float(cols * res),
            "step_time": float(dt),
            "sample_time": float(dt),
            "offset": [float(grid.origin[0]), float(grid.origin[1])],
            "collision_mode": "unobstructed",
            "control_mode": "auto",
            "obstacle_map": str(image),
        },
        "robot": robots,
        "obstacle": obstacles,
    }
    path = folder / f"{name}.yaml"
    atomic_write_text(path, yaml.safe_dump(world, sort_keys=False))
    return path
