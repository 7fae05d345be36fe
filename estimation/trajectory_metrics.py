"""Trajectory errors of planar pose sequences with ``evo`` (absolute and relative pose error).

SE(2) poses ``[x, y, theta]`` are lifted to SE(3) (``z = 0``, rotation about ``z``) as evo's
``PoseTrajectory3D`` and scored with ``evo.core.metrics``, with no alignment: the frame is fixed by
the prior, and aligning would hide the very error being measured.

- APE translation (``ape_trans_rmse_m``): evo's ``APE(translation_part)`` at every pose.
- APE rotation (``ape_rot_rmse_rad``): evo's ``APE(rotation_angle_rad)``, which for planar poses is
  ``|wrap(theta_est - theta_ref)|``; evo evaluates it pose by pose through a rotation-matrix
  logarithm (about 0.6 ms a pose, 10 s on a 16 000-pose run), so it is computed here in closed form
  (:func:`heading_errors`), and a unit test checks it against evo's to rounding.
- RPE (``rpe_trans_rmse_m``, ``rpe_rot_rmse_rad``): evo's ``RPE`` over consecutive pairs of poses
  ``delta_s`` seconds apart. evo counts its delta in frames, metres or radians, not seconds, so the
  poses are first taken at the first time and every ``delta_s`` after it (the nearest pose in time),
  and evo runs with a delta of one frame.

evo (and pandas behind it) takes about a second to import: it is imported on first use only.
"""

from __future__ import annotations

import numpy as np

from chainscout.core.angles import wrap_angle


def se2_trajectory(t, poses):
    """evo ``PoseTrajectory3D`` of planar poses ``(T, 3)`` at times ``t`` ``(T,)`` (s)."""
    from evo.core.trajectory import PoseTrajectory3D

    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    n = len(p)
    half = 0.5 * p[:, 2]
    quat = np.column_stack([np.cos(half), np.zeros(n), np.zeros(n), np.sin(half)])
    xyz = np.column_stack([p[:, 0], p[:, 1], np.zeros(n)])
    return PoseTrajectory3D(
        positions_xyz=xyz, orientations_quat_wxyz=quat, timestamps=np.asarray(t, dtype=float)
    )


def heading_errors(ref, est) -> np.ndarray:
    """``|wrap(theta_est - theta_ref)|`` per pose ``(T,)``: evo's APE rotation angle, rad."""
    ref = np.asarray(ref, dtype=float)
    est = np.asarray(est, dtype=float)
    return np.abs(wrap_angle(est[:, 2] - ref[:, 2]))


def sample_every(t, delta_s: float) -> np.ndarray:
    """Indices of the poses nearest to ``t[0] + k delta_s`` (unique, increasing)."""
    t = np.asarray(t, dtype=float)
    if not (np.isfinite(delta_s) and delta_s > 0):
        raise ValueError(f"sample_every: delta_s must be > 0, got {delta_s!r}")
    targets = t[0] + delta_s * np.arange(int(np.floor((t[-1] - t[0]) / delta_s + 1e-9)) + 1)
    k = np.clip(np.searchsorted(t, targets), 1, len(t) - 1)
    nearer_left = np.abs(t[k - 1] - targets) <= np.abs(t[k] - targets)
    return np.unique(np.where(nearer_left, k - 1, k))


def pose_errors(t, ref, est, rpe_delta_s: float = 1.0) -> dict:
    """evo APE and RPE of an estimated planar trajectory against a reference.

    Parameters
    ----------
    t : array_like
        ``(T,)`` increasing times, s.
    ref, est : array_like
        ``(T, 3)`` reference and estimated poses, m, m, rad.
    rpe_delta_s : float
        Time between the two poses of each RPE pair, s.

    Returns
    -------
    dict
        ``ape_trans_rmse_m``, ``ape_rot_rmse_rad``, ``rpe_trans_rmse_m``, ``rpe_rot_rmse_rad``
        (NaN when the run is shorter than one RPE delta) and ``rpe_pairs``.
    """
    from evo.core import metrics

    t = np.asarray(t, dtype=float)
    ref = np.asarray(ref, dtype=float).reshape(-1, 3)
    est = np.asarray(est, dtype=float).reshape(-1, 3)
    if not (len(t) == len(ref) == len(est)) or len(t) == 0:
        raise ValueError("pose_errors: t, ref and est must have the same non-zero length")
    rmse = metrics.StatisticsType.rmse
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((se2_trajectory(t, ref), se2_trajectory(t, est)))
    out = {
        "ape_trans_rmse_m": float(ape.get_statistic(rmse)),
        "ape_rot_rmse_rad": float(np.sqrt(np.mean(heading_errors(ref, est) ** 2))),
    }
    idx = sample_every(t, rpe_delta_s) if len(t) > 1 else np.array([0])
    if len(idx) < 2:
        out.update(rpe_trans_rmse_m=float("nan"), rpe_rot_rmse_rad=float("nan"), rpe_pairs=0)
        return out
    pair = (se2_trajectory(t[idx], ref[idx]), se2_trajectory(t[idx], est[idx]))
    for key, relation in (
        ("rpe_trans_rmse_m", metrics.PoseRelation.translation_part),
        ("rpe_rot_rmse_rad", metrics.PoseRelation.rotation_angle_rad),
    ):
        rpe = metrics.RPE(relation, delta=1, delta_unit=metrics.Unit.frames, all_pairs=False)
        rpe.process_data(pair)
        out[key] = float(rpe.get_statistic(rmse))
    out["rpe_pairs"] = int(len(idx) - 1)
    return out
