"""Figures of a mission: ``map.png`` (as the paper's Fig. 8) and ``animation.gif``.

``map.png`` shows the final known map, every robot's path, the monitors, the chain links (dotted),
the area the monitors cover (shaded), the moving obstacles' tracks, the start and the goal.
``animation.gif`` is drawn without matplotlib: each frame is a small RGB array composed with numpy
(map snapshot, trails, robots, links, moving discs) so that a few hundred frames cost well under a
second; recorded frames are sub-sampled evenly to ``max_frames``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chainscout.core.atomic import atomic_open, atomic_savefig

ROBOT_COLOURS = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
        [57, 59, 121],
        [173, 73, 74],
    ],
    dtype=np.uint8,
)


def robot_colour(i: int) -> np.ndarray:
    return ROBOT_COLOURS[i % len(ROBOT_COLOURS)]


@dataclass(frozen=True, eq=False)
class Frame:
    """One recorded instant of a mission for the animation.

    Attributes
    ----------
    time : float
        Mission time, s.
    known : numpy.ndarray
        ``(H, W)`` int8 known-map snapshot (``-1`` unknown, ``0`` free, ``100`` occupied).
    poses : numpy.ndarray
        ``(N, 3)`` true robot poses, m and rad.
    monitors : numpy.ndarray
        ``(N,)`` bool, True where the robot is a monitor.
    discs : numpy.ndarray
        ``(K, 3)`` moving discs ``[x, y, radius]``, m.
    """

    time: float
    known: np.ndarray
    poses: np.ndarray
    monitors: np.ndarray
    discs: np.ndarray


def map_rgb(known: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 image of a known map, row 0 at the BOTTOM (flip for display)."""
    img = np.full(known.shape + (3,), 170, np.uint8)  # unknown: mid grey
    img[(known >= 0) & (known < 50)] = 250
    img[known >= 50] = 30
    return img


class _Canvas:
    """A y-up drawing surface over the grid's world extent, ``scale`` px per cell."""

    def __init__(self, base_rgb: np.ndarray, resolution: float, origin, scale: int):
        self.scale = scale
        self.res = resolution
        self.ox, self.oy = float(origin[0]), float(origin[1])
        big = np.repeat(np.repeat(base_rgb, scale, axis=0), scale, axis=1)
        self.img = np.ascontiguousarray(big[::-1])  # image row 0 = top = max y
        self.h, self.w = self.img.shape[:2]

    def px(self, xy) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        c = (p[:, 0] - self.ox) / self.res * self.scale
        r = self.h - 1 - (p[:, 1] - self.oy) / self.res * self.scale
        return np.round(r).astype(int), np.round(c).astype(int)

    def dots(self, xy, colour, size: int = 0) -> None:
        r, c = self.px(xy)
        for dr in range(-size, size + 1):
            for dc in range(-size, size + 1):
                rr, cc = r + dr, c + dc
                ok = (rr >= 0) & (rr < self.h) & (cc >= 0) & (cc < self.w)
                self.img[rr[ok], cc[ok]] = colour

    def disc(self, xy, radius_m: float, colour) -> None:
        rpx = max(1.0, radius_m / self.res * self.scale)
        r0, c0 = self.px(xy)
        r0, c0 = int(r0[0]), int(c0[0])
        k = int(np.ceil(rpx))
        rr, cc = np.mgrid[r0 - k : r0 + k + 1, c0 - k : c0 + k + 1]
        m = ((rr - r0) ** 2 + (cc - c0) ** 2 <= rpx**2) & (rr >= 0) & (rr < self.h)
        m &= (cc >= 0) & (cc < self.w)
        self.img[rr[m], cc[m]] = colour

    def dotted(self, a, b, colour, gap_px: int = 3) -> None:
        a, b = np.asarray(a, float), np.asarray(b, float)
        n_px = max(2, int(np.hypot(*(b - a)) / self.res * self.scale))
        t = np.linspace(0, 1, n_px)
        pts = a + t[:, None] * (b - a)
        keep = (np.arange(n_px) // gap_px) % 2 == 0
        self.dots(pts[keep], colour)


def frame_image(
    frame: Frame,
    trails: np.ndarray,
    resolution: float,
    origin,
    robot_radius: float,
    scale: int,
) -> np.ndarray:
    """RGB image ``(H*scale, W*scale, 3)`` of one frame.

    Parameters
    ----------
    trails : numpy.ndarray
        ``(T, N, 2)`` positions up to this frame, m.
    """
    cv = _Canvas(map_rgb(frame.known), resolution, origin, scale)
    n = frame.poses.shape[0]
    for i in range(n):
        cv.dots(trails[:, i], (0.55 * robot_colour(i) + 0.45 * 250).astype(np.uint8))
    for d in frame.discs:
        cv.disc(d[:2], d[2], (200, 0, 0))
    mon = np.flatnonzero(frame.monitors)
    for i in range(1, n):
        if frame.monitors[i - 1]:
            cv.dotted(frame.poses[i - 1, :2], frame.poses[i, :2], (20, 20, 20))
    for i in range(n):
        cv.disc(frame.poses[i, :2], robot_radius, robot_colour(i))
        if i in mon:
            cv.dots(frame.poses[i, :2], (255, 255, 255), size=0)
    return cv.img


def write_animation(
    path,
    frames: list[Frame],
    resolution: float,
    origin,
    robot_radius: float,
    frame_size: int = 240,
    max_frames: int = 120,
    fps: float = 10.0,
) -> Path:
    """Write ``animation.gif`` from recorded frames (sub-sampled evenly to ``max_frames``)."""
    import imageio.v2 as imageio

    if not frames:
        raise ValueError("write_animation: no frames recorded")
    h, w = frames[0].known.shape
    scale = max(1, int(frame_size // max(h, w)))
    idx = np.unique(
        np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int)
    )
    all_xy = np.stack([f.poses[:, :2] for f in frames])
    images = []
    for k in idx:
        img = frame_image(frames[k], all_xy[: k + 1], resolution, origin, robot_radius, scale)
        if max(img.shape[:2]) > frame_size:  # maps larger than frame_size px: shrink by striding
            step = int(np.ceil(max(img.shape[:2]) / frame_size))
            img = img[::step, ::step]
        images.append(img)
    with atomic_open(path, "wb") as f:
        imageio.mimsave(f, images, format="GIF", duration=1000.0 / fps, loop=0)
    return Path(path)


def write_map_png(
    path,
    known,
    trajectories: np.ndarray,
    monitor_poses: np.ndarray,
    monitor_ids: list[int],
    coverage: np.ndarray | None = None,
    disc_tracks: np.ndarray | None = None,
    start=None,
    goal=None,
    title: str = "",
    robot_radius: float = 0.15,
    disc_radius: float = 0.15,
) -> Path:
    """Write ``map.png`` like the paper's Fig. 8.

    Parameters
    ----------
    known : core.grid.OccupancyGrid
        Final known map.
    trajectories : numpy.ndarray
        ``(T, N, 2)`` robot positions, m.
    monitor_poses : numpy.ndarray
        ``(N, 3)`` final poses; the monitors among them are ``monitor_ids``.
    coverage : numpy.ndarray or None
        ``(H, W)`` bool, cells seen by at least one monitor (shaded).
    disc_tracks : numpy.ndarray or None
        ``(T, K, 2)`` moving obstacle positions, m.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    ox, oy = known.origin[0], known.origin[1]
    ext = (ox, ox + known.width_m, oy, oy + known.height_m)
    fig, ax = plt.subplots(figsize=(6.4, 6.4 * known.rows / max(known.cols, 1) + 0.4), dpi=110)
    ax.imshow(map_rgb(known.data), origin="lower", extent=ext, interpolation="nearest")
    if coverage is not None and coverage.any():
        shade = np.zeros(coverage.shape + (4,))
        shade[coverage] = (0.2, 0.75, 0.3, 0.35)
        ax.imshow(shade, origin="lower", extent=ext, interpolation="nearest")
    if disc_tracks is not None and disc_tracks.size:
        for k in range(disc_tracks.shape[1]):
            ax.plot(disc_tracks[:, k, 0], disc_tracks[:, k, 1], color="red", lw=0.6, alpha=0.6)
            ax.add_patch(Circle(disc_tracks[-1, k], disc_radius, color="red", alpha=0.8))
    n = trajectories.shape[1]
    for i in range(n):
        col = robot_colour(i) / 255.0
        label = "leader" if i == n - 1 else f"robot {i}"
        ax.plot(trajectories[:, i, 0], trajectories[:, i, 1], color=col, lw=1.2, label=label)
        ax.add_patch(Circle(monitor_poses[i, :2], robot_radius, color=col, zorder=5))
    mids = sorted(monitor_ids)
    for i in range(1, n):
        if i - 1 in mids:
            a, b = monitor_poses[i - 1, :2], monitor_poses[i, :2]
            ax.plot([a[0], b[0]], [a[1], b[1]], ls=":", color="k", lw=1.4, zorder=6)
    if mids:
        mp = monitor_poses[mids]
        ax.scatter(
            mp[:, 0],
            mp[:, 1],
            marker="^",
            s=40,
            facecolor="none",
            edgecolor="k",
            zorder=7,
            label="monitor",
        )
    if start is not None:
        ax.scatter(
            [start[0]], [start[1]], marker="s", s=40, color="tab:green", zorder=8, label="start"
        )
    if goal is not None:
        ax.scatter(
            [goal[0]],
            [goal[1]],
            marker="*",
            s=90,
            color="gold",
            edgecolor="k",
            zorder=8,
            label="goal",
        )
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(loc="best", fontsize=6, framealpha=0.8)
    fig.tight_layout()

    try:
        return atomic_savefig(fig, path, format="png")
    finally:
        plt.close(fig)
