"""Sideways odometry of mecanum robots moves a link's relative estimate exactly as SE(2)
composition does, with the covariance a Monte-Carlo of the filter's noise model gives."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.se2 import compose, inverse
from chainscout.estimation.relative_ekf import RelativeLocalizer
from chainscout.simulation.mission.estimate import lateral_step


def _link(pose, cov):
    loc = RelativeLocalizer(lean=True)
    loc.add_neighbour(1, pose, cov, 0.0)
    return loc


def test_lateral_step_mean_and_covariance():
    s0 = np.array([0.8, -0.3, 0.7])
    P0 = np.diag([1e-4, 2e-4, 1e-3])
    m = SimpleNamespace(dt=0.1)
    vy_i, vy_j = 0.4, -0.3
    loc = _link(s0, P0)
    lateral_step(m, loc, 0, vy_i, vy_j)
    f = loc.filters[1]
    a = np.array([0.0, vy_i * m.dt, 0.0])
    b = np.array([0.0, vy_j * m.dt, 0.0])
    assert np.allclose(f.x, compose(inverse(a), compose(s0, b)), atol=1e-12)
    assert f.time == 0.0  # a motion, not a time step
    # Monte-Carlo: prior and the filter's per-metre noise on each robot's travel and turn
    prm = f.params
    rng = np.random.default_rng(2)
    n = 100000
    S = rng.multivariate_normal(s0, P0, n)
    di = a[1] + rng.normal(0, np.sqrt(prm.alpha1 * abs(a[1])), n)
    ei = rng.normal(0, np.sqrt(prm.alpha3 * abs(a[1])), n)
    dj = b[1] + rng.normal(0, np.sqrt(prm.alpha1 * abs(b[1])), n)
    ej = rng.normal(0, np.sqrt(prm.alpha3 * abs(b[1])), n)
    # s (+) (0, dj, ej), then (-)(0, di, ei) (+) that, vectorised
    c, sn = np.cos(S[:, 2]), np.sin(S[:, 2])
    cx, cy, cth = S[:, 0] - sn * dj, S[:, 1] + c * dj, S[:, 2] + ej
    ci, si = np.cos(ei), np.sin(ei)
    ux, uy = cx, cy - di
    out = np.stack([ci * ux + si * uy, -si * ux + ci * uy, cth - ei], axis=1)
    e = out - f.x
    e[:, 2] = wrap_angle(e[:, 2])
    C = np.cov(e.T)
    L = np.linalg.inv(np.linalg.cholesky(f.P))
    assert np.max(np.abs(np.linalg.eigvalsh(L @ C @ L.T) - 1.0)) < 0.05


def test_no_sideways_motion_leaves_the_link():
    s0 = np.array([0.8, -0.3, 0.7])
    loc = _link(s0, np.eye(3) * 1e-3)
    x0, P0 = loc.filters[1].x.copy(), loc.filters[1].P.copy()
    lateral_step(SimpleNamespace(dt=0.1), loc, 0, 0.0, 0.0)
    assert np.array_equal(loc.filters[1].x, x0) and np.array_equal(loc.filters[1].P, P0)
