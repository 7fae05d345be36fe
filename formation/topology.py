"""Formation topologies: who follows whom, through which virtual-robot offset.

Robot 0 is the leader. A topology maps each follower ``i = 1..n-1`` to ``(reference index,
FormationOffset)``: the follower tracks the virtual robot of its reference robot.

* ``convoy`` (the paper's single file): robot ``i`` follows robot ``i - 1`` at ``spacing`` straight
  behind it.
* ``line`` (abreast): every follower is offset from the leader, alternately left and right at
  ``spacing, spacing, 2 spacing, 2 spacing, ...``.
* ``wedge`` (a V behind the leader): follower ``k``-th on each side at ``k * spacing`` along rays at
  ``+-half_angle`` from straight behind.
"""

from __future__ import annotations

import numpy as np

from chainscout.formation.virtual import FormationOffset

TOPOLOGIES = ("convoy", "line", "wedge")


def _check(n_robots: int, spacing: float) -> None:
    if int(n_robots) != n_robots or n_robots < 1:
        raise ValueError(f"n_robots must be an integer >= 1, got {n_robots!r}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be > 0, got {spacing!r}")


def convoy(n_robots: int, spacing: float = 1.0) -> list[tuple[int, FormationOffset]]:
    """Single file: follower ``i`` tracks a virtual robot ``spacing`` m behind robot ``i - 1``."""
    _check(n_robots, spacing)
    return [(i - 1, FormationOffset(spacing, np.pi)) for i in range(1, int(n_robots))]


def line(n_robots: int, spacing: float = 1.0) -> list[tuple[int, FormationOffset]]:
    """Abreast line through the leader: followers alternately left and right of it."""
    _check(n_robots, spacing)
    out = []
    for i in range(1, int(n_robots)):
        k = (i + 1) // 2
        phi = np.pi / 2 if i % 2 else -np.pi / 2
        out.append((0, FormationOffset(k * spacing, phi)))
    return out


def wedge(
    n_robots: int, spacing: float = 1.0, half_angle: float = np.pi / 4
) -> list[tuple[int, FormationOffset]]:
    """V behind the leader: rays at ``+-half_angle`` (rad, in (0, pi/2]) from straight behind."""
    _check(n_robots, spacing)
    if not (np.isfinite(half_angle) and 0 < half_angle <= np.pi / 2):
        raise ValueError(f"half_angle must be in (0, pi/2], got {half_angle!r}")
    out = []
    for i in range(1, int(n_robots)):
        k = (i + 1) // 2
        phi = np.pi - half_angle if i % 2 else -(np.pi - half_angle)
        out.append((0, FormationOffset(k * spacing, phi)))
    return out


def make_topology(kind: str, n_robots: int, spacing: float = 1.0, **kwargs):
    """Topology by name: ``"convoy"``, ``"line"`` or ``"wedge"`` (``half_angle`` for a wedge)."""
    if kind == "convoy":
        return convoy(n_robots, spacing, **kwargs)
    if kind == "line":
        return line(n_robots, spacing, **kwargs)
    if kind == "wedge":
        return wedge(n_robots, spacing, **kwargs)
    raise ValueError(f"topology must be one of {TOPOLOGIES}, got {kind!r}")


def target_poses(poses, topology) -> np.ndarray:
    """Virtual-robot pose ``(n-1, 3)`` of every follower given all robots' poses ``(n, 3)``."""
    from chainscout.formation.virtual import virtual_pose_of

    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != len(topology) + 1:
        raise ValueError(f"poses must be ({len(topology) + 1}, 3), got {p.shape}")
    return np.array([virtual_pose_of(p[ref], off) for ref, off in topology])
