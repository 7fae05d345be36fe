"""The mission's files: summary, trajectories, map figure, fused cloud and animation, and the
animation's frames as the mission records them."""

from __future__ import annotations

import time as _time
from pathlib import Path

import numpy as np

from chainscout.simulation.mission import telemetry


def write_outputs(m, out_dir, animation: bool = True) -> dict[str, Path]:
    """Write ``summary.json``, ``trajectories.csv``, ``map.png``, ``cloud.ply`` and (unless
    ``animation`` is False or no frames were recorded) ``animation.gif`` into ``out_dir``."""
    from chainscout.simulation.outputs import write_summary, write_trajectories
    from chainscout.simulation.render import write_animation, write_map_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = _time.perf_counter()
    fin = telemetry.finish(m)
    files: dict[str, Path] = {}
    S = np.array(m.states)
    files["trajectories"] = write_trajectories(
        out / "trajectories.csv", np.array(m.times), S, m.roles
    )
    tracks = np.array(m.disc_tracks) if m.disc_tracks else None
    mons = m.chain.monitors
    files["map"] = write_map_png(
        out / "map.png",
        m.known,
        S[:, :, :2],
        S[-1, :, :3],
        mons,
        coverage=fin.get("coverage_mask"),
        disc_tracks=tracks,
        start=m.start_xy,
        goal=m.goal_xy,
        title=f"{m.scenario.name}: {m.status}, t = {m.t:.1f} s, {len(mons)} monitors"
        + telemetry.coverage_caption(m),
        robot_radius=m.scenario.team.radius,
        disc_radius=m.scenario.dynamic.radius,
    )
    fused = fin.get("fusion")
    if fused is not None:
        from chainscout.estimation.fusion import write_cloud

        files["cloud"] = write_cloud(fused.cloud, out / "cloud.ply")
    if animation and m.frames:
        o = m.scenario.output
        files["animation"] = write_animation(
            out / "animation.gif",
            m.frames,
            m.true_grid.resolution,
            m.true_grid.origin,
            m.scenario.team.radius,
            frame_size=o.frame_size,
            max_frames=o.max_frames,
            fps=o.fps,
            title=m.scenario.name,
        )
    m.output_time = _time.perf_counter() - t0
    m._wall += m.output_time
    files["summary"] = write_summary(out / "summary.json", telemetry.summary(m))
    return files


def reset_frames(m) -> None:
    """No frames, contacts or coverage recorded yet."""
    m.frames = []
    m._anim_contacts = set()
    m._anim_contact_marks = []
    m._anim_covered = np.zeros(m.true_grid.shape, bool)


def record_frame(m, S: np.ndarray, links) -> None:
    """Every step (with ``record_frames``): where new contacts happened; every
    ``output.frame_every_steps``: a :class:`~chainscout.simulation.render.Frame`.

    Parameters
    ----------
    S : numpy.ndarray
        ``(n, 6)`` true states of this step.
    links : list
        The chain's link states along ``m.chain.order`` (``None`` where the robot behind is not
        a monitor), as :meth:`~chainscout.formation.chain.ChainSupervisor.links` gives them.
    """
    from chainscout.simulation.render import Frame

    if not m.record_frames:
        return
    now = set(getattr(m, "_contacts", ()))
    for a, _ in sorted(now - m._anim_contacts):
        # the first of a key is the robot (the lower index of two robots)
        m._anim_contact_marks.append((m.t, float(S[a, 0]), float(S[a, 1])))
    m._anim_contacts = now
    if m.k % m.scenario.output.frame_every_steps:
        return
    for i in m.chain.monitors:
        if m.scans[i] is not None:
            _sweep(m._anim_covered, m.true_grid, m.scans[i])
    order = m.chain.order
    pairs = [
        (a, b, ls.ok)
        for a, b, ls in zip(order[:-1], order[1:], links, strict=True)
        if ls is not None
    ]
    discs = (
        np.array(
            [[*st.xy, d.radius] for st, d in zip(m.world.disc_states, m.world.discs, strict=True)]
        )
        if m.world.disc_states
        else np.empty((0, 3))
    )
    m.frames.append(
        Frame(
            m.t,
            m.known.data.copy(),
            S[:, :3].copy(),
            np.array([m.chain.is_monitor(i) for i in range(m.n)]),
            discs,
            scans=tuple(np.empty((0, 2)) if s is None else s.points_world() for s in m.scans),
            links=np.array([p[:2] for p in pairs], int).reshape(-1, 2),
            link_ok=np.array([p[2] for p in pairs], bool),
            covered=m._anim_covered.copy(),
            contacts=np.array(m._anim_contact_marks, float).reshape(-1, 3),
            leader=m.n - 1,
        )
    )


def _sweep(mask: np.ndarray, grid, scan) -> None:
    """Mark the cells a scan's beams crossed (up to their return, or their range), in place."""
    r = np.where(np.isfinite(scan.ranges), np.minimum(scan.ranges, scan.max_range), 0.0)
    a = scan.angles + scan.pose.theta
    t = np.arange(0.0, scan.max_range + 1e-9, 0.5 * grid.resolution)
    tt = np.minimum(t[None, :], r[:, None])  # samples beyond a return collapse onto it
    xy = np.stack(
        [scan.pose.x + tt * np.cos(a)[:, None], scan.pose.y + tt * np.sin(a)[:, None]], axis=-1
    )
    rc = grid.world_to_cell(xy.reshape(-1, 2))
    ok = grid.in_bounds(rc)
    mask[rc[ok, 0], rc[ok, 1]] = True
