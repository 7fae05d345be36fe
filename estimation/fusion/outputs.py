"""Explicit writers of a fusion result: point cloud (PLY / PCD) and top-down PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chainscout.core.atomic import atomic_path, atomic_savefig
from chainscout.estimation.fusion.types import FusionResult


def write_cloud(points: np.ndarray, path) -> Path:
    """Write ``(N, 3)`` points as PLY or PCD (chosen by the suffix) with Open3D, atomically."""
    import open3d as o3d

    path = Path(path)
    if path.suffix.lower() not in (".ply", ".pcd"):
        raise ValueError(f"write_cloud: suffix must be .ply or .pcd, got {path.name!r}")
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=float)))
    # Open3D writes by name: a temporary name with the same suffix, renamed once complete
    with atomic_path(path) as tmp:
        if not o3d.io.write_point_cloud(str(tmp), pc):
            raise OSError(f"Open3D could not write {path}")
    return path


def write_top_down_png(result: FusionResult, path, title: str = "", reference=None) -> Path:
    """Top-down plot of the cloud before and after registration, with the view poses."""
    # a bare Figure renders with Agg without touching pyplot's global backend
    from matplotlib.figure import Figure

    path = Path(path)
    fig = Figure(figsize=(12, 6))
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    for ax, cloud, poses, label in (
        (axes[0], result.cloud_initial, result.poses_initial, "estimated poses"),
        (axes[1], result.cloud, result.poses, f"registered ({result.status})"),
    ):
        ax.scatter(cloud[:, 0], cloud[:, 1], s=0.3, c="k", linewidths=0)
        ax.plot(poses[:, 0], poses[:, 1], "o-", ms=3, c="tab:red", lw=0.8, label="views")
        if reference is not None:
            ref = np.asarray(reference)
            ax.plot(ref[:, 0], ref[:, 1], "x", ms=4, c="tab:blue", label="reference")
        ax.set_title(label)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_ylabel("y [m]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return atomic_savefig(fig, path, dpi=120)


def write_outputs(result: FusionResult, out_dir, stem: str = "fused", reference=None) -> dict:
    """Write ``STEM.ply``, ``STEM.pcd`` and ``STEM.png`` into ``out_dir``; returns their paths.

    All three are written under temporary names first and renamed only once every one has been
    written, so a failure leaves no partial set of files behind.

    Raises
    ------
    OSError
        ``out_dir`` is not a directory or a file cannot be written.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(20, "not a directory", str(out))
    final = {k: out / f"{stem}.{k}" for k in ("ply", "pcd", "png")}
    tmp = {k: out / f".{stem}.partial.{k}" for k in final}
    try:
        write_cloud(result.cloud, tmp["ply"])
        write_cloud(result.cloud, tmp["pcd"])
        write_top_down_png(result, tmp["png"], stem, reference)
        for k in final:
            tmp[k].replace(final[k])
    finally:
        for t in tmp.values():
            t.unlink(missing_ok=True)
    return {k: str(v) for k, v in final.items()}
