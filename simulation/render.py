"""Figures of a mission: ``map.png`` (as the paper's Fig. 8) and ``animation.gif``.

``map.png`` shows the final known map, every robot's path, the monitors, the chain links (dotted),
the area the monitors cover (shaded), the moving obstacles' tracks, the start and the goal.
``animation.gif`` is drawn without matplotlib: each frame is an array of palette indices composed
with numpy (a clock bar; the map panel with the known map, coverage, paths, scans, moving discs,
chain links, robots by role and contacts; a legend, with the tiny font of
:mod:`chainscout.simulation.font`) and written as a paletted GIF frame; recorded frames are
sub-sampled evenly to ``max_frames``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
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
    scans : tuple of numpy.ndarray
        Per robot the ``(M, 2)`` world points of its current scan, m (empty when none).
    links : numpy.ndarray
        ``(L, 2)`` int chain links ``[robot behind, robot in front]`` (monitor to the next
        chain member).
    link_ok : numpy.ndarray
        ``(L,)`` bool, True where the link holds (view angle, range and line of sight).
    covered : numpy.ndarray or None
        ``(H, W)`` bool, cells the monitors' scans have swept so far.
    contacts : numpy.ndarray
        ``(C, 3)`` contacts so far ``[time s, x m, y m]`` (where a robot touched something).
    leader : int or None
        Index of the leader (``N - 1`` when None).
    """

    time: float
    known: np.ndarray
    poses: np.ndarray
    monitors: np.ndarray
    discs: np.ndarray
    scans: tuple = ()
    links: np.ndarray = field(default_factory=lambda: np.empty((0, 2), int))
    link_ok: np.ndarray = field(default_factory=lambda: np.empty(0, bool))
    covered: np.ndarray | None = None
    contacts: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    leader: int | None = None

    def roles(self) -> list[str]:
        """``leader``, ``follower`` or ``monitor`` per robot."""
        n = len(self.poses)
        lead = n - 1 if self.leader is None else self.leader
        return [
            "monitor" if self.monitors[i] else "leader" if i == lead else "follower"
            for i in range(n)
        ]


def map_rgb(known: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 image of a known map, row 0 at the BOTTOM (flip for display)."""
    img = np.full(known.shape + (3,), 170, np.uint8)  # unknown: mid grey
    img[(known >= 0) & (known < 50)] = 250
    img[known >= 50] = 30
    return img


# The animation's fixed palette: frames are drawn as palette indices and written as paletted
# GIF frames, so no colour is quantised away and no frame needs a palette of its own.
PALETTE = {
    "background": (236, 236, 236),
    "unknown": (170, 170, 170),
    "free": (250, 250, 250),
    "occupied": (30, 30, 30),
    "covered": (190, 228, 178),
    "text": (0, 0, 0),
    "trail": (150, 170, 205),
    "leader": (255, 127, 14),
    "follower": (31, 119, 180),
    "monitor": (148, 103, 189),
    "scan": (230, 0, 180),
    "link ok": (0, 150, 0),
    "link lost": (200, 0, 0),
    "obstacle": (140, 80, 40),
    "contact": (255, 0, 0),
    "past contact": (255, 160, 160),
    "white": (255, 255, 255),
}
_IDX = {k: i for i, k in enumerate(PALETTE)}
PALETTE_RGB = np.array(list(PALETTE.values()), np.uint8)

MIN_SIDE = 480  # px, least short side of the map panel (and of the whole frame)
BAR_H = 30  # px, the clock bar above the map
LEGEND_W = 170  # px, the legend column right of the map
CONTACT_RECENT = 2.0  # s, a contact this recent is drawn bold
LEGEND = (
    "leader",
    "follower",
    "monitor",
    "scan",
    "link ok",
    "link lost",
    "covered",
    "obstacle",
    "contact",
)


class _Canvas:
    """A y-up drawing surface of palette indices over the grid's world extent, ``ppc`` px per
    cell (an integer scale, or ``1 / stride`` for maps larger than the frame)."""

    def __init__(self, base: np.ndarray, resolution: float, origin, ppc: float):
        self.ppc = ppc
        self.res = resolution
        self.ox, self.oy = float(origin[0]), float(origin[1])
        if ppc >= 1:
            k = int(round(ppc))
            big = np.repeat(np.repeat(base, k, axis=0), k, axis=1)
        else:
            step = int(round(1 / ppc))
            big = base[::step, ::step]
        self.img = np.ascontiguousarray(big[::-1])  # image row 0 = top = max y
        self.h, self.w = self.img.shape[:2]

    def px(self, xy) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        c = (p[:, 0] - self.ox) / self.res * self.ppc
        r = self.h - (p[:, 1] - self.oy) / self.res * self.ppc
        return r, c

    def _put(self, rr, cc, colour: int) -> None:
        rr, cc = np.asarray(rr, int).ravel(), np.asarray(cc, int).ravel()
        ok = (rr >= 0) & (rr < self.h) & (cc >= 0) & (cc < self.w)
        self.img[rr[ok], cc[ok]] = colour

    def dots(self, xy, colour: int, size: int = 1) -> None:
        """Squares of ``size`` px at the points."""
        r, c = self.px(xy)
        r0, c0 = np.floor(r).astype(int), np.floor(c).astype(int)
        d = np.arange(size) - (size - 1) // 2
        self._put(
            (r0[:, None, None] + d[None, :, None]) + 0 * d[None, None, :],
            (c0[:, None, None] + d[None, None, :]) + 0 * d[None, :, None],
            colour,
        )

    def ring(self, r0: float, c0: float, r_in: float, r_out: float, colour: int) -> None:
        k = int(np.ceil(r_out)) + 1
        rr, cc = np.mgrid[int(r0) - k : int(r0) + k + 1, int(c0) - k : int(c0) + k + 1]
        d2 = (rr + 0.5 - r0) ** 2 + (cc + 0.5 - c0) ** 2
        m = (d2 <= r_out**2) & (d2 >= r_in**2)
        self._put(rr[m], cc[m], colour)

    def disc_at(self, xy, radius_px: float, colour: int) -> None:
        r, c = self.px(xy)
        self.ring(float(r[0]), float(c[0]), -1.0, radius_px, colour)

    def square_at(self, xy, half_px: float, colour: int) -> None:
        r, c = self.px(xy)
        k = int(round(half_px))
        rr, cc = np.mgrid[-k : k + 1, -k : k + 1]
        self._put(rr + int(r[0]), cc + int(c[0]), colour)

    def line(self, a, b, colour: int, width: int = 1, dash_px: int = 0) -> None:
        """A segment between world points, ``width`` px, dashed every ``dash_px`` px if > 0."""
        (ra, rb), (ca, cb) = self.px(np.vstack([a, b]))
        n = max(2, int(np.ceil(2 * np.hypot(rb - ra, cb - ca))))
        t = np.linspace(0.0, 1.0, n)
        r, c = ra + t * (rb - ra), ca + t * (cb - ca)
        if dash_px > 0:
            keep = (np.arange(n) // (2 * dash_px)) % 2 == 0
            r, c = r[keep], c[keep]
        d = np.arange(width) - (width - 1) // 2
        rr = np.floor(r)[:, None, None] + d[None, :, None] + 0 * d[None, None, :]
        cc = np.floor(c)[:, None, None] + d[None, None, :] + 0 * d[None, :, None]
        self._put(rr, cc, colour)


def _text(img: np.ndarray, row: int, col: int, text: str, colour: int, scale: int = 2) -> None:
    from chainscout.simulation.font import text_mask

    m = text_mask(text, scale)
    h = min(m.shape[0], img.shape[0] - row)
    w = min(m.shape[1], img.shape[1] - col)
    if h <= 0 or w <= 0:
        return
    view = img[row : row + h, col : col + w]
    view[m[:h, :w]] = colour


def _scale(shape, frame_size: int) -> float:
    """Pixels per cell: the map's longest side near ``frame_size`` px, its shortest at least
    :data:`MIN_SIDE` px (no side beyond 2000 px); an integer, or ``1 / stride`` for maps with
    more cells than that."""
    short, long = min(shape), max(shape)
    if short <= MIN_SIDE or long <= frame_size:
        up = max(frame_size // long, -(-MIN_SIDE // short), 1)
        return float(max(1, min(up, 2000 // long)))
    return 1.0 / max(1, min(short // MIN_SIDE, -(-long // frame_size)))


def frame_indices(
    frame: Frame,
    trail_layer: np.ndarray | None,
    resolution: float,
    origin,
    robot_radius: float,
    ppc: float,
    title: str = "",
) -> np.ndarray:
    """Palette indices (:data:`PALETTE`) of one frame: a clock bar, the map panel and a legend.

    Parameters
    ----------
    trail_layer : numpy.ndarray or None
        ``(h, w)`` bool over the map panel, the robots' paths so far (drawn under the robots).
    ppc : float
        Map panel pixels per grid cell (see :func:`write_animation`).
    """
    known = frame.known
    base = np.full(known.shape, _IDX["unknown"], np.uint8)
    base[(known >= 0) & (known < 50)] = _IDX["free"]
    if frame.covered is not None:
        base[frame.covered & (known < 50)] = _IDX["covered"]
    base[known >= 50] = _IDX["occupied"]
    cv = _Canvas(base, resolution, origin, ppc)
    if trail_layer is not None:
        cv.img[trail_layer] = _IDX["trail"]
    body = max(4.0, robot_radius / resolution * ppc)
    dot = 2 if body >= 6 else 1
    for pts in frame.scans:
        if pts is not None and len(pts):
            cv.dots(pts, _IDX["scan"], dot)
    for d in frame.discs:
        cv.disc_at(d[:2], max(3.0, d[2] / resolution * ppc), _IDX["obstacle"])
    for (a, b), ok in zip(frame.links, frame.link_ok, strict=True):
        pa, pb = frame.poses[a, :2], frame.poses[b, :2]
        if ok:
            cv.line(pa, pb, _IDX["link ok"], width=2)
        else:
            cv.line(pa, pb, _IDX["link lost"], width=2, dash_px=4)
    roles = frame.roles()
    for i, role in enumerate(roles):
        p = frame.poses[i]
        if role == "monitor":
            cv.square_at(p[:2], body + 1, _IDX["white"])
            cv.square_at(p[:2], body, _IDX["monitor"])
        else:
            cv.disc_at(p[:2], body + 1.5, _IDX["white"])
            cv.disc_at(p[:2], body, _IDX[role])
        # heading tick
        tip = p[:2] + 1.6 * body / ppc * resolution * np.array([np.cos(p[2]), np.sin(p[2])])
        cv.line(p[:2], tip, _IDX["text"], width=2 if body >= 6 else 1)
        r, c = cv.px(p[:2])
        _text(cv.img, int(r[0] - body - 8), int(c[0] + body + 1), str(i), _IDX["text"], 1)
    for t, x, y in frame.contacts:
        r, c = cv.px([x, y])
        if frame.time - t <= CONTACT_RECENT:
            cv.ring(float(r[0]), float(c[0]), 2.2 * body, 2.2 * body + 3, _IDX["contact"])
        else:
            cv.ring(float(r[0]), float(c[0]), 2.2 * body, 2.2 * body + 1, _IDX["past contact"])
    mh, mw = cv.img.shape
    H = max(MIN_SIDE, BAR_H + mh)
    W = max(MIN_SIDE, mw + LEGEND_W)
    img = np.full((H, W), _IDX["background"], np.uint8)
    img[BAR_H : BAR_H + mh, :mw] = cv.img
    n_mon = int(np.sum(frame.monitors))
    clock = f"t = {frame.time:6.1f} s   monitors {n_mon}/{len(roles)}"
    _text(img, 8, 6, f"{title}   {clock}" if title else clock, _IDX["text"], 2)
    _legend(img, BAR_H + 6, mw + 10)
    return img


def _legend(img: np.ndarray, row: int, col: int) -> None:
    """The legend column: a swatch and a name per entry, 24 px apart."""
    for k, name in enumerate(LEGEND):
        r = row + 24 * k
        c = _IDX[name]
        if name in ("leader", "follower"):
            rr, cc = np.mgrid[-6:7, -6:7]
            m = rr**2 + cc**2 <= 36
            img[(r + 7 + rr)[m], (col + 7 + cc)[m]] = c
        elif name == "monitor":
            img[r + 1 : r + 14, col + 1 : col + 14] = c
        elif name == "scan":
            for dc in (0, 5, 10):
                img[r + 6 : r + 8, col + 2 + dc : col + 4 + dc] = c
        elif name in ("link ok", "link lost"):
            seg = np.arange(16) if name == "link ok" else np.r_[0:4, 8:12]
            img[r + 6 : r + 8, col + seg[:, None].ravel()] = c
        elif name == "contact":
            rr, cc = np.mgrid[-7:8, -7:8]
            d2 = rr**2 + cc**2
            m = (d2 <= 49) & (d2 >= 20)
            img[(r + 7 + rr)[m], (col + 7 + cc)[m]] = c
        else:
            img[r + 1 : r + 14, col + 1 : col + 14] = c
        _text(img, r, col + 22, name, _IDX["text"], 2)


def frame_image(
    frame: Frame,
    trails: np.ndarray,
    resolution: float,
    origin,
    robot_radius: float,
    scale: float,
    title: str = "",
) -> np.ndarray:
    """RGB image of one frame (clock bar, map panel, legend).

    Parameters
    ----------
    trails : numpy.ndarray
        ``(T, N, 2)`` positions up to this frame, m.
    scale : float
        Map panel pixels per grid cell.
    """
    layer = _trail_layer(frame.known.shape, trails, resolution, origin, scale)
    return PALETTE_RGB[frame_indices(frame, layer, resolution, origin, robot_radius, scale, title)]


def _trail_layer(shape, trails, resolution, origin, ppc, layer=None) -> np.ndarray:
    """The map panel's trail pixels: segments between consecutive positions of each robot."""
    cv = _Canvas(np.zeros(shape, np.uint8), resolution, origin, ppc)
    if layer is not None:
        cv.img = layer.astype(np.uint8)
    t = np.asarray(trails, dtype=float)
    for k in range(1, len(t)):
        for i in range(t.shape[1]):
            cv.line(t[k - 1, i], t[k, i], 1)
    return cv.img.astype(bool)


def write_animation(
    path,
    frames: list[Frame],
    resolution: float,
    origin,
    robot_radius: float,
    frame_size: int = 560,
    max_frames: int = 120,
    fps: float = 10.0,
    title: str = "",
) -> Path:
    """Write ``animation.gif`` from recorded frames (sub-sampled evenly to ``max_frames``).

    Each frame: the clock bar (``title``, mission time, monitors), the map panel (known map,
    coverage shaded, paths, current scans, moving obstacles, chain links green where they hold
    and dashed red where not, robots by role, contacts ringed in red, bold for 2 s) and the
    legend. The map panel's longest side is about ``frame_size`` px and its shortest at least
    480 px (an integer number of px per cell).
    """
    from PIL import Image

    if not frames:
        raise ValueError("write_animation: no frames recorded")
    ppc = _scale(frames[0].known.shape, frame_size)
    idx = np.unique(
        np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int)
    )
    palette = PALETTE_RGB.ravel().tolist()
    images = []
    layer = None
    prev = frames[0].poses[:, :2]
    k_next = 0
    for k, f in enumerate(frames):
        # the paths grow segment by segment from recorded frame to recorded frame
        xy = f.poses[:, :2]
        if k:
            layer = _trail_layer(
                f.known.shape, np.stack([prev, xy]), resolution, origin, ppc, layer
            )
        prev = xy
        if k_next < len(idx) and k == idx[k_next]:
            k_next += 1
            img = frame_indices(f, layer, resolution, origin, robot_radius, ppc, title)
            im = Image.frombytes("P", (img.shape[1], img.shape[0]), img.tobytes())
            im.putpalette(palette)
            images.append(im)
    with atomic_open(path, "wb") as fh:
        images[0].save(
            fh,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=int(round(1000.0 / fps)),
            loop=0,
        )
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
