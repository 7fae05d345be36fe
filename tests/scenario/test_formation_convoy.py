"""Whole formations: a single-file convoy (each robot follows the one ahead) and shapes."""

import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits
from chainscout.formation.control import make_follower
from chainscout.formation.control.evaluation import LeaderProfile, run_formation
from chainscout.formation.topology import convoy, line, wedge

UNI = KinematicLimits("unicycle", v_max=1.0, v_min=-0.5, omega_max=1.5)
MEC = KinematicLimits("mecanum", v_max=1.0, v_min=-1.0, vy_max=1.0, omega_max=1.5)
S_CURVE = LeaderProfile("s_curve", v=0.5, omega=0.25, period=20.0)


@pytest.mark.parametrize(
    ("topology", "limits", "name"),
    [
        (convoy(5, 1.0), UNI, "lyapunov"),
        (convoy(5, 1.0), MEC, "lqr"),
        (wedge(5, 1.2), MEC, "lyapunov"),
        (line(5, 1.0), UNI, "lqr"),
    ],
    ids=["convoy-unicycle-lyapunov", "convoy-mecanum-lqr", "wedge-mecanum", "line-unicycle"],
)
def test_formation_settles(topology, limits, name):
    rng = np.random.default_rng(1)
    n_f = len(topology)
    e0 = np.column_stack([rng.uniform(-0.8, 0.8, (n_f, 2)), rng.uniform(-0.5, 0.5, n_f)])
    ctrls = [make_follower(name, limits) for _ in range(n_f)]
    out = run_formation(ctrls, topology, S_CURVE, 25.0, 0.1, e0)
    late = np.abs(out["errors"][out["t"] >= 18.0])  # (K, n_f, 3)
    assert late[..., :2].max() < 0.05
    assert late[..., 2].max() < 0.05
    # robots keep apart: no two closer than 0.5 m once settled
    p = out["poses"][out["t"] >= 18.0][..., :2]
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    d[:, np.arange(n_f + 1), np.arange(n_f + 1)] = np.inf
    assert d.min() > 0.5


def test_convoy_offtracking_grows_link_by_link():
    """In single file each robot drives inside its predecessor's track, as a trailer does: a rigid
    point ``d`` behind a robot turning with radius ``R`` off-tracks by ``R - sqrt(R^2 - d^2)``
    (0.27 m for the S-curve's tightest radius of 2 m and d = 1 m). The deviation from the leader's
    track grows along the convoy and stays within that bound per link."""
    ctrls = [make_follower("lyapunov", UNI) for _ in range(4)]
    out = run_formation(ctrls, convoy(5, 1.0), S_CURVE, 30.0, 0.1)
    leader = out["poses"][:, 0, :2]
    late = out["t"] >= 10.0
    dev = []
    for i in range(1, 5):
        track = out["poses"][late][:, i, :2]
        dev.append(np.min(np.linalg.norm(track[:, None] - leader[None], axis=-1), axis=1).max())
    per_link = 2.0 - np.sqrt(2.0**2 - 1.0**2)
    assert np.all(np.diff(dev) > 0), dev
    for k, d in enumerate(dev, start=1):
        assert d <= k * per_link + 0.05, (k, d)
