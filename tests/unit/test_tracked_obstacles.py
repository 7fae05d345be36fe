"""control.obstacles: tracked - the controllers get what the robot's own tracker estimates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.types import Command
from chainscout.simulation.mission import Mission, policy
from chainscout.simulation.scenario import resolve_scenario


def _watching(point_memory: bool = False, velocity_sigmas: float = 0.0) -> Mission:
    """A lone robot standing in the demo map, a disc walking towards it from 1.5 m ahead."""
    sc = resolve_scenario("demo").with_overrides(
        team={"n_robots": 1},
        chain={"deploy": False},
        dynamic={"count": 1, "behaviour": "indifferent", "speed": 0.2},
        control={
            "obstacles": "tracked",
            "point_memory": point_memory,
            "track_velocity_sigmas": velocity_sigmas,
        },
        sim={"max_time": 10.0},
    )
    m = Mission(sc, record_frames=False)
    m.reset()
    p = m.world.pose(0)
    u = np.array([math.cos(p.theta), math.sin(p.theta)])
    st = m.world.disc_states[0]
    st.xy = p.xy + 1.5 * u
    st.velocity = -0.2 * u
    return m


@pytest.mark.parametrize("point_memory", [False, True])
def test_controller_gets_the_tracks_not_the_truth(point_memory):
    m = _watching(point_memory)
    for _ in range(12):  # 1.2 s: six scans, a confirmed track
        m.step([Command.stop()])
    tracks = [t for t in m.own_trackers[0].tracks if t.confirmed]
    obs = policy.obstacles(m, 0)
    # no teammates: the discs are the confirmed tracks, in order (a stub of wall seen before
    # the map held it may be one too, standing), then the images of those about to bounce
    assert obs.n_discs >= len(tracks) >= 1
    st = m.world.disc_states[0]
    k = int(np.argmin([np.hypot(*(t.position - st.xy)) for t in tracks]))
    tr = tracks[k]
    age = m.t - m._own_track_time[0]
    np.testing.assert_allclose(obs.centers[k], tr.position + age * tr.velocity)
    np.testing.assert_allclose(obs.velocities[k], tr.velocity)
    sd = math.sqrt(np.linalg.eigvalsh(np.asarray(tr.kf.P)[:2, :2]).max())
    assert obs.radii[k] == pytest.approx(0.15 + 2.0 * sd) and obs.radii[k] > 0.15
    # the estimate, not the truth: close to the disc, but off by the estimation error
    err = float(np.hypot(*(obs.centers[k] - st.xy)))
    assert 1e-4 < err < 0.3
    assert float(np.hypot(*(obs.velocities[k] - st.velocity))) > 1e-4
    # the disc's returns are the track's, not walls
    if obs.n_points:
        assert np.min(np.hypot(*(obs.points - st.xy).T)) > 0.15
    s = m.summary()
    assert s["own_tracking_error_rms_m"] is not None and s["own_tracking_error_rms_m"] < 0.3


def test_a_tracks_velocity_uncertainty_grows_its_disc_over_time():
    m = _watching(velocity_sigmas=2.0)
    for _ in range(12):
        m.step([Command.stop()])
    tracks = [t for t in m.own_trackers[0].tracks if t.confirmed]
    obs = policy.obstacles(m, 0)
    assert obs.n_discs >= len(tracks) >= 1
    sd_v = [math.sqrt(np.linalg.eigvalsh(np.asarray(t.kf.P)[2:4, 2:4]).max()) for t in tracks]
    np.testing.assert_allclose(obs.growth[: len(tracks)], 2.0 * np.array(sd_v))
    # tracks confirmed from a few scans know their velocities poorly (measured: 1.0 and 0.5 m/s
    # of growth, two standard deviations)
    assert np.all(obs.growth > 0.1)
    radii_1s = obs.disc_radii_at([1.0], 0.0, 0.0)[0]
    np.testing.assert_allclose(radii_1s - obs.radii, obs.growth)
    assert len(obs.growth) == len(obs.radii) == obs.n_discs
    # off (the default): no growth of the tracks' own
    m0 = _watching()
    for _ in range(12):
        m0.step([Command.stop()])
    assert np.all(policy.obstacles(m0, 0).growth == 0.0)


def _walled(bounce_time: float = 2.0):
    """What :func:`sensing.bounce_images` reads: a 6 x 3 m known map (0.1 m cells) with a wall
    from x = 3 m on, discs of radius 0.2 m."""
    from types import SimpleNamespace

    from chainscout.core.grid import OccupancyGrid

    occ = np.zeros((30, 60), dtype=bool)
    occ[:, 30:] = True
    sc = SimpleNamespace(
        control=SimpleNamespace(track_bounce_time=bounce_time), dynamic=SimpleNamespace(radius=0.2)
    )
    return SimpleNamespace(
        scenario=sc, known=OccupancyGrid.from_occupied(occ, 0.1), _known_dist=None
    )


def test_a_disc_about_to_bounce_off_a_wall_gets_its_mirror_image():
    from chainscout.simulation.mission.sensing import bounce_images

    m = _walled()
    centres = np.array([[2.0, 1.0], [2.0, 2.0], [1.0, 1.5], [2.5, 0.5]])
    vel = np.array([[0.5, 0.2], [-0.3, 0.0], [0.5, 0.0], [0.0, 0.3]])
    idx, c2, v2 = bounce_images(m, centres, vel)
    # the first reaches the wall's surface (x = 3 m) with its edge after about 1.6 s; the
    # second moves away from it, the third is 3.6 s from it, the fourth runs along it
    assert idx.tolist() == [0]
    np.testing.assert_allclose(v2[0], [-0.5, 0.2], atol=1e-9)
    t_hit = (3.0 - 0.2 - 2.0) / 0.5
    for t in (t_hit + 0.1, t_hit + 1.0):
        # after the bounce the image is where the reflected disc is (to the sampling step)
        true = np.array([3.0 - 0.2 - 0.5 * (t - t_hit), 1.0 + 0.2 * t])
        assert np.hypot(*(c2[0] + t * v2[0] - true)) < 0.06
    # before it, the image is behind the wall
    assert (c2[0] + 0.5 * t_hit * v2[0])[0] > 3.0
    # a longer look ahead also mirrors the third; 0 mirrors none
    assert bounce_images(_walled(4.0), centres, vel)[0].tolist() == [0, 2]
    assert len(bounce_images(_walled(0.0), centres, vel)[0]) == 0


def test_tracked_mode_validated():
    from chainscout.core.errors import ConfigError

    with pytest.raises(ConfigError, match="control.obstacles"):
        resolve_scenario("demo").with_overrides(control={"obstacles": "psychic"})
    with pytest.raises(ConfigError, match="control.track_velocity_sigmas"):
        resolve_scenario("demo").with_overrides(control={"track_velocity_sigmas": -1.0})
    with pytest.raises(ConfigError, match="control.track_bounce_time"):
        resolve_scenario("demo").with_overrides(control={"track_bounce_time": -1.0})
    with pytest.raises(ConfigError, match="control.track_sigmas"):
        resolve_scenario("demo").with_overrides(control={"track_sigmas": -1.0})
    with pytest.raises(ConfigError, match="point_memory"):
        resolve_scenario("demo").with_overrides(control={"obstacles": "scan", "point_memory": True})
