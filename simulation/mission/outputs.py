"""The mission's files: summary, trajectories, map figure, fused cloud and animation."""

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
        )
    m.output_time = _time.perf_counter() - t0
    m._wall += m.output_time
    files["summary"] = write_summary(out / "summary.json", telemetry.summary(m))
    return files
