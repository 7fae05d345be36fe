"""The reference the chain's coverage is compared with in E3: monitors placed greedily on the
TRUE map under the chain's line-of-sight rule."""

from __future__ import annotations

import numpy as np

from chainscout.core.errors import ConfigError


def greedy_chain_placement(
    grid,
    start_xy,
    n_monitors: int,
    max_range: float,
    link_range: float,
    los_margin: float = 0.0,
    robot_radius: float = 0.0,
    stride: int | None = None,
) -> np.ndarray:
    """Greedy monitor positions on a known (true) map under the chain's line-of-sight rule.

    The chain is anchored at the entrance ``start_xy``: each monitor is the candidate that adds
    the most newly seen reachable free cells among those within ``link_range`` of the previous
    monitor (of the entrance, for the first) and in line of sight of it (with ``los_margin``). It is an upper reference for a team that does not know the map: same
    number of monitors, same sensor and link constraints, full knowledge.

    Parameters
    ----------
    grid : OccupancyGrid
        The true map.
    start_xy : array_like
        Entrance ``(x, y)``, m.
    n_monitors : int
        Monitors to place (>= 0).
    max_range : float
        Sensor range, m.
    link_range : float
        Largest distance between consecutive monitors, m (``chain.d_robot``).
    los_margin : float
        Clearance of the line of sight from walls, m.
    robot_radius : float
        Candidates keep this clearance from walls, m.
    stride : int, optional
        Candidate spacing in cells (default: about 0.3 m).

    Returns
    -------
    numpy.ndarray
        ``(K, 2)`` positions, m, ``K <= n_monitors`` (fewer when the chain cannot be extended).
    """
    from chainscout.core.raycast import line_of_sight, visible_cells
    from chainscout.estimation.coverage import reachable_free

    if n_monitors < 0:
        raise ConfigError(f"n_monitors must be >= 0, got {n_monitors}")
    if n_monitors == 0:
        return np.zeros((0, 2))
    res = grid.resolution
    blocked = grid.occupied_mask | grid.unknown_mask
    reach = reachable_free(grid, start_xy)
    room = grid.distance_to_obstacles(unknown_is_obstacle=True) - 0.5 * res > robot_radius
    step = stride if stride is not None else max(1, int(round(0.3 / res)))
    cand = np.zeros_like(reach)
    cand[::step, ::step] = True
    cells = np.argwhere(cand & reach & room)
    if cells.size == 0:
        raise ConfigError("greedy placement: no reachable cell with room for a robot")
    xy = grid.cell_to_world(cells)
    flat_reach = reach.ravel()
    cache: dict[int, np.ndarray] = {}

    def seen_by(j: int) -> np.ndarray:
        if j not in cache:
            m = visible_cells(blocked, res, grid.origin, xy[j], max_range).ravel()
            cache[j] = np.flatnonzero(m & flat_reach)
        return cache[j]

    seen = np.zeros(reach.size, dtype=bool)
    chosen: list[int] = []
    last = np.asarray(start_xy, dtype=float).reshape(2)
    while len(chosen) < n_monitors:
        d = np.hypot(*(xy - last).T)
        best, best_gain = -1, -1
        for j in np.flatnonzero(d <= link_range):
            if j in chosen:
                continue
            gain = int(np.count_nonzero(~seen[seen_by(j)]))
            if gain > best_gain and line_of_sight(
                blocked, res, grid.origin, last, xy[j], los_margin
            ):
                best, best_gain = j, gain
        if best < 0:
            break
        chosen.append(best)
        seen[seen_by(best)] = True
        last = xy[best]
    return xy[chosen]
