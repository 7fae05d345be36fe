"""Frontier-based exploration baseline (Yamauchi 1997) with explore_lite's frontier cost.

Frontier cells are known-free cells with an unknown 4-neighbour; reachable ones are grouped into
8-connected frontiers. Each frontier costs

``potential_scale * d - gain_scale * size``

with ``d`` the Euclidean distance (m) from the robot to the frontier's nearest cell and ``size`` its
length (cells times resolution, m), as in ROS explore_lite. The robot drives to the frontier cell
nearest the cheapest frontier's centroid, and re-plans when it gets there, when that cell stops
being a frontier, or when the path is cut. With a goal: once a known-free path to it exists the
robot takes it; until then it explores, and the goal is ``unreachable`` once no frontier is left. Same :class:`planning.exploration.Decision` interface as
:class:`planning.exploration.ExploratoryAStar`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from chainscout.core.validation import check_nonneg
from chainscout.planning.exploration import EXPLORED, ExplorationParams, GridExplorer, frontier_mask


@dataclass(frozen=True)
class FrontierCost:
    """explore_lite's weights (dimensionless, >= 0): ``potential_scale`` on distance (m),
    ``gain_scale`` on frontier size (m)."""

    potential_scale: float = 3.0
    gain_scale: float = 1.0

    def __post_init__(self):
        check_nonneg(self, "potential_scale", "gain_scale")


class FrontierExplorer(GridExplorer):
    """Nearest-cheapest-frontier exploration; see the module docstring."""

    def __init__(self, params: ExplorationParams | None = None, cost: FrontierCost | None = None):
        self.cost = cost or FrontierCost()
        super().__init__(params)

    def _plan_known_goal(self, known, cur, goal_cell):
        from chainscout.planning.astar import astar

        grid = self.planning_grid(known, cur)
        # a known-free path to the goal, or else keep exploring (the caller does that on error)
        return goal_cell, astar(grid, cur, goal_cell, unknown="blocked")

    def _select(self, known, cur, grid=None):
        from chainscout.planning.astar import astar

        grid = grid if grid is not None else self.planning_grid(known, cur)
        # reachable = 4-connected to the robot through free cells (the same relation as
        # 8-connected moves without corner cutting); distances are Euclidean, as in explore_lite
        free = (grid.data >= 0) & (grid.data < 50)
        lab, _ = ndimage.label(free)
        f = frontier_mask(known) & (lab == lab[cur]) & ~self._failed
        if f.any() and self.goal_filter is not None:
            fc = np.argwhere(f)
            f[tuple(fc[~np.asarray(self.goal_filter(fc), dtype=bool)].T)] = False
        if not f.any():
            return EXPLORED
        labels, n = ndimage.label(f, structure=np.ones((3, 3), dtype=bool))
        rr, cc = np.nonzero(labels)
        lab = labels[rr, cc] - 1
        res = known.resolution
        d = np.hypot(rr - cur[0], cc - cur[1]) * res
        size = np.bincount(lab, minlength=n).astype(float)
        dmin = np.full(n, np.inf)
        np.minimum.at(dmin, lab, d)
        cost = self.cost.potential_scale * dmin - self.cost.gain_scale * size * res
        best = int(np.argmin(cost))
        sel = lab == best
        r_s, c_s = rr[sel], cc[sel]
        j = int(np.argmin((r_s - r_s.mean()) ** 2 + (c_s - c_s.mean()) ** 2))
        target = (int(r_s[j]), int(c_s[j]))
        return target, astar(grid, cur, target, unknown="blocked")

    def _extra_replan_reason(self, known, cur) -> str:
        loc = self._local
        if loc is None or loc == self._goal:
            return ""
        r, c = loc
        h, w = known.shape
        if not (0 <= known.data[r, c] < 50):
            return "target no longer free"
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rn, cn = r + dr, c + dc
            if 0 <= rn < h and 0 <= cn < w and known.data[rn, cn] < 0:
                return ""
        return "target no longer a frontier"
