"""LiDAR scan speed: the vectorised simulator against a per-beam Python stepping ray caster.

Case: 360 beams, 8 m range, on the seeded 300x300 maps (25 % blocks, 0.1 m/cell) from random free
poses, with and without four moving discs. The peer walks each beam in steps of a tenth of a cell in
pure Python and checks the cell under each step (the straightforward way to write a ray caster);
both run in the same process on the same poses, after an untimed warm-up. Also timed: inserting one
scan into the log-odds map (``OccupancyMapper.update``) and the exact DDA ranges' agreement with the
stepping peer (median absolute difference, m; the peer's step bounds its error).
"""

from __future__ import annotations

import math


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="a tiny run (seconds)")
    parser.add_argument("--poses", type=int, default=20, help="random poses per map")
    parser.add_argument("--maps", type=int, default=3, help="seeded maps")


def _stepping_scan(occ, res, x, y, theta, angles, max_range):
    """Per-beam Python ray stepping (the peer)."""
    h, w = len(occ), len(occ[0])
    step = res / 10.0
    n = int(max_range / step)
    out = []
    for a in angles:
        c, s = math.cos(a + theta), math.sin(a + theta)
        r = max_range
        for k in range(1, n + 1):
            t = k * step
            col = int(math.floor((x + t * c) / res))
            row = int(math.floor((y + t * s) / res))
            if row < 0 or col < 0 or row >= h or col >= w:
                break
            if occ[row][col]:
                r = t
                break
        out.append(r)
    return out


def run(args) -> list[dict]:
    import numpy as np

    from chainscout.core.generators import paper_map_300
    from chainscout.core.types import Pose2D, State
    from chainscout.estimation.mapping import OccupancyMapper
    from chainscout.simulation.benchmarking import result, time_calls
    from chainscout.simulation.lidar import Lidar, LidarParams
    from chainscout.simulation.world import World

    quick = getattr(args, "quick", False)
    n_maps = 1 if quick else max(1, int(args.maps))
    n_poses = 3 if quick else max(1, int(args.poses))
    params = LidarParams(range_max=8.0, n_beams=360)
    lidar = Lidar(params)
    rng = np.random.default_rng(0)
    ours, ours_discs, peer, upd, diffs = [], [], [], [], []
    for seed in range(n_maps):
        gm = paper_map_300(seed)
        free = np.argwhere(gm.grid.free_mask)
        occ_list = gm.grid.occupied_mask.tolist()
        discs = World.random_discs(gm.grid, 4, 0.3, 0.5, np.random.default_rng(seed))
        for _ in range(n_poses):
            rc = free[rng.integers(free.shape[0])]
            x, y = gm.grid.cell_to_world(rc)
            theta = float(rng.uniform(-math.pi, math.pi))
            world = World(gm.grid, [State(Pose2D(x, y, theta))], 0.2)
            world_d = World(gm.grid, [State(Pose2D(x, y, theta))], 0.2, discs)
            g = np.random.default_rng(1)
            ours.append(np.median(time_calls(lambda w=world, g=g: lidar.scan(w, 0, g), 15, 2)))
            ours_discs.append(
                np.median(time_calls(lambda w=world_d, g=g: lidar.scan(w, 0, g), 15, 2))
            )
            ang = params.angles()
            reps = 1 if quick else 3
            res = gm.grid.resolution
            args_peer = (occ_list, res, x, y, theta, ang, params.range_max)
            peer.append(np.median(time_calls(lambda a=args_peer: _stepping_scan(*a), reps, 0)))
            scan = lidar.scan(world, 0, g)
            ref = np.array(
                _stepping_scan(occ_list, gm.grid.resolution, x, y, theta, ang, params.range_max)
            )
            diffs.append(float(np.median(np.abs(ref - scan.ranges))))
            mapper = OccupancyMapper(gm.grid)
            upd.append(np.median(time_calls(lambda m=mapper, s=scan: m.update(s), 15, 2)))
    ms = 1e3
    case = "360 beams, 8 m, 300x300"
    return [
        result(
            case,
            "scan_median",
            ms * float(np.median(ours)),
            "ms",
            peer="python per-beam stepping",
            peer_value=ms * float(np.median(peer)),
        ),
        result(case + " + 4 discs", "scan_median", ms * float(np.median(ours_discs)), "ms"),
        result(case, "map_update_median", ms * float(np.median(upd)), "ms"),
        result(case, "range_diff_vs_peer_median", float(np.median(diffs)), "m"),
        result(case, "scans_timed", len(ours), "count"),
    ]
