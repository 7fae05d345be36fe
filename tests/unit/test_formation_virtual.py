"""Virtual robot (Eq. 2) and state errors (Eqs. 3-6)."""

import numpy as np
import pytest

from chainscout.core.se2 import relative
from chainscout.formation.virtual import (
    FormationOffset,
    follower_errors,
    follower_errors_polar,
    virtual_pose,
    world_errors,
)


def test_virtual_pose_behind_and_left():
    vp = virtual_pose([1.0, 2.0, np.pi / 2], 1.5, np.pi)
    np.testing.assert_allclose(vp, [1.0, 0.5, np.pi / 2], atol=1e-12)
    vp = virtual_pose([0.0, 0.0, 0.0], 2.0, np.pi / 2)
    np.testing.assert_allclose(vp, [0.0, 2.0, 0.0], atol=1e-12)


def test_virtual_pose_batched_matches_single():
    rng = np.random.default_rng(0)
    poses = rng.uniform(-3, 3, (7, 3))
    batch = virtual_pose(poses, 0.8, 2.0)
    for p, b in zip(poses, batch, strict=True):
        np.testing.assert_allclose(virtual_pose(p, 0.8, 2.0), b)


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (([0, 0, 0], -1.0, 0.0), "d_lv"),
        (([0, np.nan, 0], 1.0, 0.0), "leader_pose"),
        (([0, 0, 0], 1.0, np.inf), "phi_lv"),
        (([0, 0], 1.0, 0.0), "leader_pose"),
    ],
)
def test_virtual_pose_rejects_bad_inputs(args, name):
    with pytest.raises(ValueError, match=name):
        virtual_pose(*args)


def test_offset_validation_names_field():
    with pytest.raises(ValueError, match="d_lv"):
        FormationOffset(-0.1, 0.0)
    with pytest.raises(ValueError, match="phi_lv"):
        FormationOffset(1.0, float("nan"))
    np.testing.assert_allclose(FormationOffset(2.0, np.pi / 2).body_xy, [0.0, 2.0], atol=1e-12)


def test_errors_world_and_follower_frame():
    ew = world_errors([3.0, 1.0, 0.5], [1.0, 1.0, -0.2])
    np.testing.assert_allclose(ew, [2.0, 0.0, 0.7])
    # follower facing +y: a virtual robot 2 m east is 2 m to its right
    e = follower_errors([3.0, 1.0, np.pi / 2], [1.0, 1.0, np.pi / 2])
    np.testing.assert_allclose(e, [0.0, -2.0, 0.0], atol=1e-12)
    # heading error wraps
    assert follower_errors([0, 0, 3.0], [0, 0, -3.0])[2] == pytest.approx(6.0 - 2 * np.pi)
    with pytest.raises(ValueError, match="follower"):
        follower_errors([0, 0, 0], [0, 0, np.nan])


def test_eq6_polar_form_equals_eq5():
    rng = np.random.default_rng(1)
    for _ in range(50):
        lp = rng.uniform(-5, 5, 3)
        fp = rng.uniform(-5, 5, 3)
        d, phi = rng.uniform(0, 3), rng.uniform(-np.pi, np.pi)
        e5 = follower_errors(virtual_pose(lp, d, phi), fp)
        e6 = follower_errors_polar(lp, fp, d, phi)
        np.testing.assert_allclose(e6, e5, atol=1e-10)
        np.testing.assert_allclose(e5, relative(fp, virtual_pose(lp, d, phi)), atol=1e-10)
