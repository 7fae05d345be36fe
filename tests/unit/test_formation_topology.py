"""Convoy and shape topologies."""

import numpy as np
import pytest

from chainscout.formation.topology import convoy, line, make_topology, target_poses, wedge


def test_convoy_is_single_file():
    topo = convoy(4, spacing=1.5)
    assert [ref for ref, _ in topo] == [0, 1, 2]
    assert all(off.d_lv == 1.5 and off.phi_lv == pytest.approx(np.pi) for _, off in topo)
    poses = np.array([[0.0, 0.0, 0.0], [-1.5, 0.0, 0.0], [-3.0, 0.0, 0.0], [-4.5, 0.0, 0.0]])
    # robots already in single file sit exactly on their virtual robots
    np.testing.assert_allclose(target_poses(poses, topo), poses[1:], atol=1e-12)


def test_line_alternates_sides_of_the_leader():
    topo = line(5, spacing=1.0)
    assert all(ref == 0 for ref, _ in topo)
    xy = np.array([off.body_xy for _, off in topo])
    np.testing.assert_allclose(xy, [[0, 1], [0, -1], [0, 2], [0, -2]], atol=1e-12)


def test_wedge_is_a_v_behind_the_leader():
    topo = wedge(5, spacing=1.0, half_angle=np.pi / 4)
    xy = np.array([off.body_xy for _, off in topo])
    s = np.sqrt(0.5)
    np.testing.assert_allclose(xy, [[-s, s], [-s, -s], [-2 * s, 2 * s], [-2 * s, -2 * s]])
    # leader turned by 90 degrees: the V turns with it
    poses = np.zeros((5, 3))
    poses[0] = [1.0, 2.0, np.pi / 2]
    tp = target_poses(poses, topo)
    np.testing.assert_allclose(tp[0], [1.0 - s, 2.0 - s, np.pi / 2], atol=1e-12)


def test_topology_validation():
    assert convoy(1) == [] and line(1) == []
    with pytest.raises(ValueError, match="spacing"):
        convoy(3, spacing=-1.0)
    with pytest.raises(ValueError, match="n_robots"):
        line(0)
    with pytest.raises(ValueError, match="half_angle"):
        wedge(3, half_angle=2.0)
    with pytest.raises(ValueError, match="topology"):
        make_topology("circle", 3)
    assert len(make_topology("wedge", 4, 1.0, half_angle=0.5)) == 3
    with pytest.raises(ValueError, match="poses"):
        target_poses(np.zeros((2, 3)), convoy(4))
