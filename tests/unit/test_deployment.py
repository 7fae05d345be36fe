"""Deployment by coverage gain: expected visibility, candidate scoring, the stop rule, and the
supervisor's coverage stop and leader hold, on hand-made known maps."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.errors import ConfigError
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.formation.chain import (
    REASON_COVERAGE,
    REASON_VIEW,
    ChainParams,
    ChainSupervisor,
    within_reach,
)
from chainscout.formation.deployment import (
    Candidate,
    CoverageScorer,
    cell_codes,
    choose_stop,
    expected_visibility,
    free_probability,
    route_candidates,
)

RES = 0.1


def corridor_into_room(room: int = FREE) -> OccupancyGrid:
    """A corridor 0.6 m wide (y 2.7-3.3 m) from x = 0.2 m opening at x = 5 m into a 4 m x 4 m
    room (x 5-9 m, y 1-5 m); walls elsewhere. ``room``: what the map knows of the room beyond
    its first half metre."""
    d = np.full((60, 100), OCCUPIED, np.int8)
    d[27:33, 2:50] = FREE
    d[10:50, 50:90] = FREE
    d[10:50, 55:90] = room
    return OccupancyGrid(d, RES)


def test_one_beam_is_attenuated_by_p_free_per_unknown_cell_and_stops_at_a_wall():
    # one row: start cell free, two free cells, three unknown, a wall, free behind it
    row = np.array([[FREE, FREE, FREE, UNKNOWN, UNKNOWN, UNKNOWN, OCCUPIED, FREE, FREE]], np.int8)
    g = OccupancyGrid(row, 1.0)
    codes = cell_codes(g)
    ((f, v),) = expected_visibility(codes, 1.0, (0, 0, 0), [[0.5, 0.5]], 8.0, 0.5, n_beams=4)
    vis = dict(zip(f.tolist(), v.tolist(), strict=True))
    assert [vis.get(c, 0.0) for c in range(9)] == pytest.approx(
        [1.0, 1.0, 1.0, 0.5, 0.25, 0.125, 0.0, 0.0, 0.0]
    )


def test_free_probability_is_the_free_share_of_known_cells():
    codes = cell_codes(OccupancyGrid(np.array([[FREE, FREE, FREE, OCCUPIED, UNKNOWN]]), 1.0))
    assert free_probability(codes) == pytest.approx(0.75)
    assert free_probability(cell_codes(OccupancyGrid(np.full((2, 2), UNKNOWN), 1.0))) == 0.5


def test_monitor_is_placed_where_the_room_is_seen_not_in_the_corridor():
    g = corridor_into_room()
    sc = CoverageScorer(3.0)
    sc.add_monitor(g, [1.0, 3.0])
    xs = np.arange(1.5, 7.01, 0.5)
    pts = np.column_stack([xs, np.full_like(xs, 3.0)])
    gains = sc.gains(g, pts) * RES**2  # m^2
    best = xs[int(np.argmax(gains))]
    assert best >= 6.0  # inside the room
    # deep in the corridor a point adds little: the corridor the monitor does not see yet
    assert gains[xs <= 3.5].max() < 2.0
    assert gains.max() > 10.0  # most of the room (16 m^2 within 3 m of its middle)
    # the corridor mouth already beats any corridor point
    assert gains[xs == 5.5][0] > 2 * gains[xs <= 4.0].max()
    assert gains[xs == 6.5][0] == pytest.approx(gains.max(), rel=0.1)


def test_an_unknown_room_still_draws_the_monitor_to_the_opening():
    g = corridor_into_room(room=UNKNOWN)
    sc = CoverageScorer(3.0)
    sc.add_monitor(g, [1.0, 3.0])
    xs = np.arange(1.5, 5.41, 0.5)  # known free cells only
    pts = np.column_stack([xs, np.full_like(xs, 3.0)])
    gains = sc.gains(g, pts)
    assert xs[int(np.argmax(gains))] >= 5.0
    # what the monitors see adds nothing: a second monitor at the same place gains ~0
    sc.add_monitor(g, [5.0, 3.0])
    assert sc.gains(g, [[5.0, 3.0]])[0] < 0.05 * gains.max()


def test_scorer_caches_views_per_map_version():
    g = corridor_into_room()
    sc = CoverageScorer(3.0)
    a = sc.gains(g, [[6.0, 3.0]], version=1)
    # same version: the cached view is used even if the map object changed
    g2 = corridor_into_room(room=UNKNOWN)
    assert sc.gains(g2, [[6.0, 3.0]], version=1) == pytest.approx(a)
    assert sc.gains(g2, [[6.0, 3.0]], version=2)[0] < a[0]


def test_route_candidates_spacing_and_arc():
    route = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0]])
    xy, arc = route_candidates(route, [2.0, 0.1], 0.5, 1.0)
    assert arc[0] == pytest.approx(-1.0)  # one metre behind the robot's nearest route point
    assert np.diff(arc) == pytest.approx(np.full(len(arc) - 1, 0.5))
    assert xy[-1] == pytest.approx([4.0, 2.0])
    assert xy[np.argmin(np.abs(arc - 2.0))] == pytest.approx([4.0, 0.0])


def test_choose_stop_rules():
    ahead = [Candidate((1.0, 0.0), 100.0, 1.0)]
    behind = [Candidate((-1.0, 0.0), 100.0, -1.0)]
    kw = {"min_gain": 10.0, "accept_fraction": 0.8, "reach": 0.2}
    assert not choose_stop(ahead, 90.0, dist_to_best=1.0, **kw)  # go on to it
    assert choose_stop(ahead, 0.0, dist_to_best=0.1, **kw)  # arrived
    assert choose_stop(behind, 85.0, dist_to_best=1.0, **kw)  # passed it, this is close enough
    assert not choose_stop(behind, 70.0, dist_to_best=1.0, **kw)
    small = [Candidate((0.0, 0.0), 5.0, 0.0)]
    assert not choose_stop(small, 5.0, dist_to_best=0.0, **kw)  # not worth stopping early
    assert not choose_stop([], 5.0, dist_to_best=0.0, **kw)


def test_chain_params_validate_the_new_keys():
    # the defaults are the link rule alone (the coverage rule is opt-in)
    d = ChainParams()
    assert (d.placement, d.explore_in_reach, d.relay_distance) == ("link", False, 0.0)
    with pytest.raises(ConfigError, match="chain.placement"):
        ChainParams(placement="greedy")
    with pytest.raises(ConfigError, match="chain.accept_fraction"):
        ChainParams(accept_fraction=0.0)
    with pytest.raises(ConfigError, match="chain.candidate_spacing"):
        ChainParams(candidate_spacing=0.0)
    with pytest.raises(ConfigError, match="chain.reach_margin"):
        ChainParams(d_robot=1.0, reach_margin=0.9)


def clear(a, b):
    return True


def test_supervisor_coverage_stop_only_while_both_links_hold():
    p = ChainParams(d_robot=3.0, distance_margin=0.0, angle_margin=0.0, theta_view=3.0)
    ch = ChainSupervisor(3, p)
    ch._stop(0, 0.0, "tail-trigger", (0.0, 0.0, 0.0))
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.8, 0.0, 0.0]])
    still = [np.array([[x, y]]) for x, y, _ in poses]
    assert ch.update(1.0, poses, still, [2, 2, 2], clear) == []
    # the successor would leave robot 1's range next step: no coverage stop
    far = [still[0], still[1], np.array([[4.5, 0.0]])]
    assert ch.update(1.1, poses, far, [2, 2, 2], clear, stop_here=True) == []
    (ev,) = ch.update(1.2, poses, still, [2, 2, 2], clear, stop_here=True)
    assert (ev.robot, ev.reason) == (1, REASON_COVERAGE)


def test_supervisor_holds_the_leader_at_the_end_of_its_link_instead_of_stopping_it():
    p = ChainParams(d_robot=3.0, distance_margin=0.0, angle_margin=0.0, theta_view=3.0)
    ch = ChainSupervisor(2, p)
    ch._stop(0, 0.0, "tail-trigger", (0.0, 0.0, 0.0))
    poses = np.array([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0]])
    out_of_range = [poses[:1, :2], np.array([[3.2, 0.0]])]
    assert ch.update(1.0, poses, out_of_range, [2, 2], clear, hold_last=True) == []
    assert ch.held and ch.holds == 1 and not ch.is_monitor(1)
    (ev,) = ch.update(1.1, poses, out_of_range, [2, 2], clear)
    assert ev.reason == "chain-limit"
    # a follower is never held: it stops as the link rule says
    ch3 = ChainSupervisor(3, p)
    ch3._stop(0, 0.0, "tail-trigger", (0.0, 0.0, 0.0))
    p3 = np.array([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [3.0, 0.0, 0.0]])
    pr = [p3[:1, :2], np.array([[3.2, 0.0]]), p3[2:, :2]]
    (ev,) = ch3.update(1.0, p3, pr, [2, 2, 2], clear, hold_last=True)
    assert (ev.robot, ev.reason) == (1, REASON_VIEW)


def test_within_reach_is_distance_with_margins_and_line_of_sight():
    p = ChainParams(d_robot=5.0, distance_margin=0.2, reach_margin=0.3)

    def wall_at_x2(a, b):
        return not ((a[0] - 2.0) * (b[0] - 2.0) < 0)

    ok = within_reach([0.0, 0.0], [[1.0, 0.0], [-4.4, 0.0], [-4.6, 0.0], [3.0, 0.0]], p, wall_at_x2)
    assert ok.tolist() == [True, True, False, False]
