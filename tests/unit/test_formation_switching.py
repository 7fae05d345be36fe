"""The switch between the rigid formation (Eq. 2) and the column: room on the known map and the
hysteresis."""

import numpy as np
import pytest

from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.formation.switching import (
    RIGID,
    TRAIL,
    SwitchParams,
    SwitchState,
    blended_virtual,
    has_room,
    next_state,
)
from chainscout.formation.virtual import staggered_offsets, virtual_pose_of

RES = 0.1
PARAMS = SwitchParams(clearance=0.25, corridor=0.15, hold_time=1.0)


def corridor_into_room() -> OccupancyGrid:
    """A 0.6 m wide corridor along x (y in [2.7, 3.3], x in [0, 3]) opening into a free 3 x 6 m
    room (x in [3, 6]), all known; walls elsewhere."""
    data = np.full((60, 60), OCCUPIED, np.int8)
    data[27:33, 0:30] = FREE  # rows are y / RES
    data[:, 30:60] = FREE
    return OccupancyGrid(data, RES)


def drive(room_seq, dt=0.1, hold=1.0, state=None, blend=1.0):
    state = state or SwitchState()
    params = SwitchParams(hold_time=hold, blend_time=blend)
    modes = []
    for room in room_seq:
        state = next_state(state, room, dt, params)
        modes.append(state.mode)
    return modes, state


def offset_of_leader_heading_east():
    # the first follower's offset: behind-left of its predecessor
    return staggered_offsets(2, 0.7, 0.5)[0]


def test_narrow_passage_means_column_open_room_means_rigid():
    grid = corridor_into_room()
    off = offset_of_leader_heading_east()
    # in the corridor: the rigid virtual robot, 0.34 m to the left of the axis, is in the wall
    ref = np.array([2.0, 3.0, 0.0])
    virt = virtual_pose_of(ref, off)
    assert virt[1] - 3.0 == pytest.approx(0.7 * np.sin(0.5))
    assert not has_room(grid, ref[:2], virt[:2], PARAMS)
    modes, _ = drive([has_room(grid, ref[:2], virt[:2], PARAMS)] * 30)
    assert set(modes) == {TRAIL}
    # well inside the room: room for it, and rigid after the hold time (ten 0.1 s ticks)
    ref = np.array([4.5, 3.0, 0.0])
    virt = virtual_pose_of(ref, off)
    assert has_room(grid, ref[:2], virt[:2], PARAMS)
    modes, _ = drive([has_room(grid, ref[:2], virt[:2], PARAMS)] * 30)
    assert modes[:9] == [TRAIL] * 9 and modes[9:] == [RIGID] * 21


def test_virtual_robot_just_past_the_mouth_still_needs_its_clearance():
    grid = corridor_into_room()
    off = offset_of_leader_heading_east()
    # the virtual robot stands 0.61 m behind the reference robot, beside the corridor's mouth
    ref = np.array([3.3, 3.0, 0.0])
    virt = virtual_pose_of(ref, off)
    assert virt[0] < 3.0  # still beside the corridor, where the wall is
    assert not has_room(grid, ref[:2], virt[:2], PARAMS)
    ref = np.array([3.9, 3.0, 0.0])
    virt = virtual_pose_of(ref, off)  # x = 3.29: 0.29 m past the wall corner
    assert has_room(grid, ref[:2], virt[:2], PARAMS)


def test_unknown_space_blocks_but_a_lone_speck_does_not():
    data = np.full((40, 40), FREE, np.int8)
    grid = OccupancyGrid(data, RES)
    ref, virt = np.array([2.0, 2.0]), np.array([1.4, 2.3])
    assert has_room(grid, ref, virt, PARAMS)
    speck = data.copy()
    speck[23, 14] = UNKNOWN  # the virtual robot's own cell, its neighbours known
    assert has_room(OccupancyGrid(speck, RES), ref, virt, PARAMS)
    patch = data.copy()
    patch[22:25, 13:16] = UNKNOWN  # an unexplored patch there
    assert not has_room(OccupancyGrid(patch, RES), ref, virt, PARAMS)


def test_wall_across_the_segment_blocks_even_with_a_free_virtual_cell():
    data = np.full((40, 40), FREE, np.int8)
    data[:, 17] = OCCUPIED  # a thin wall at x in [1.7, 1.8] between reference and virtual robot
    grid = OccupancyGrid(data, RES)
    assert not has_room(grid, [2.2, 2.0], [1.2, 2.0], PARAMS)
    # the same virtual robot seen from this side of the wall has room
    assert has_room(grid, [0.6, 2.0], [1.2, 2.0], PARAMS)


def test_outside_the_map_is_no_room():
    grid = OccupancyGrid(np.full((20, 20), FREE, np.int8), RES)
    assert not has_room(grid, [1.0, 1.0], [0.1, 1.0], PARAMS)  # 0.1 m from the edge
    assert has_room(grid, [1.0, 1.0], [0.5, 1.0], PARAMS)


def test_hysteresis_waits_for_room_to_hold_and_leaves_at_once():
    # room flickers: never held for 1 s, so the column stays
    modes, st = drive([True, True, True, False] * 5)
    assert set(modes) == {TRAIL} and st.held == 0.0
    # held 1 s: rigid; a single tick without room: back to trail, and the timer starts afresh
    modes, st = drive([True] * 10 + [False] + [True] * 5)
    assert modes[9] == RIGID and modes[10] == TRAIL and set(modes[11:]) == {TRAIL}
    assert st.held == pytest.approx(0.5)
    # hold 0: rigid at the first tick with room
    modes, _ = drive([True, False, True], hold=0.0)
    assert modes == [RIGID, TRAIL, RIGID]


def test_the_virtual_robot_moves_between_its_places_over_the_blend_time():
    # rigid after 1 s, then the rigid share grows 0.2 per 0.1 s tick (blend 0.5 s)
    st, weights = SwitchState(), []
    params = SwitchParams(hold_time=1.0, blend_time=0.5)
    for room in [True] * 16 + [False] * 3:
        st = next_state(st, room, 0.1, params)
        weights.append(st.weight)
    np.testing.assert_allclose(weights[:9], 0.0)
    np.testing.assert_allclose(weights[9:14], [0.2, 0.4, 0.6, 0.8, 1.0])
    # it stays there while the room holds (it must not step back and forth)
    assert weights[13:16] == [1.0, 1.0, 1.0] and st.mode == TRAIL
    np.testing.assert_allclose(weights[16:], [0.8, 0.6, 0.4])
    # blend 0: the place jumps with the mode
    _, st = drive([True] * 10, blend=0.0)
    assert st.weight == 1.0
    trail, rigid = np.array([0.0, 0.0, 3.0]), np.array([1.0, 2.0, -3.0])
    np.testing.assert_allclose(blended_virtual(trail, rigid, 0.0), trail)
    np.testing.assert_allclose(blended_virtual(trail, rigid, 1.0), rigid, atol=1e-12)
    # half-way, and the heading turns the short way through pi
    mid = blended_virtual(trail, rigid, 0.5)
    np.testing.assert_allclose(mid[:2], [0.5, 1.0])
    assert abs(abs(mid[2]) - np.pi) < 1e-9


def test_staggered_offsets_alternate_sides_at_the_spacing():
    offs = staggered_offsets(4, 0.7, 0.5)
    assert [o.d_lv for o in offs] == [0.7] * 4
    np.testing.assert_allclose([o.phi_lv for o in offs], np.pi + np.array([-0.5, 0.5, -0.5, 0.5]))
    # a team heading east: positions of the followers one behind the other
    p = np.array([0.0, 0.0, 0.0])
    ys = []
    for o in offs:
        p = virtual_pose_of(p, o)
        ys.append(p[1])
    np.testing.assert_allclose(ys, 0.7 * np.sin(0.5) * np.array([1, 0, 1, 0]), atol=1e-12)
    assert all(o.phi_lv == np.pi for o in staggered_offsets(3, 0.7, 0.0))


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"clearance": 0.0}, "clearance"),
        ({"corridor": -0.1}, "corridor"),
        ({"hold_time": np.nan}, "hold_time"),
    ],
)
def test_bad_switch_params_name_the_field(kw, name):
    with pytest.raises(ValueError, match=name):
        SwitchParams(**kw)


def test_bad_offsets_are_refused():
    with pytest.raises(ValueError, match="angle"):
        staggered_offsets(2, 0.7, 2.0)
    with pytest.raises(ValueError, match="n_followers"):
        staggered_offsets(-1, 0.7, 0.5)
