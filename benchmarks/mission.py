"""Mission speed: simulated seconds per wall second, 5 robots on paper-150-dynamic, per controller;
the cost of a step against ir-sim's ``env.step`` on the same world; how the cost grows with the
team and the map.

Per controller (``CASES``) the mission is built (not timed) and ``Mission.step`` is timed step by
step over a fixed stretch of simulated time (or until the mission ends); the end-of-mission
products (coverage, fusion) and the outputs are not part of the loop. Rows:

- ``realtime_factor``: simulated seconds / wall seconds of the stepping.
- ``realtime_factor_same_stretch`` against ``dwa``: each other controller's real-time factor
  and the improved DWA's over the same first simulated seconds (as long as the shorter run),
  medians of ``--repeats`` alternating runs, with each pair's ratio in ``pair_ratios``.
- ``step_ms`` against ``ir-sim``: our mean ``Mission.step`` (world, scans every
  ``lidar.every_steps``, mapping, planning, control, EKF, chain) against ir-sim's ``env.step``
  on the same world, replaying the commands our robots took and the discs' velocities. The
  world is exported as ir-sim's obstacle image and world YAML into a temporary folder
  (:mod:`chainscout.simulation.irsim_world`): the same true map, 5 robots of the same radius and
  limits (``diff`` kinematics for unicycles, ``omni`` for mecanum), the same LiDAR (beams,
  range; ir-sim scans every step) and the 3 discs as ``omni`` obstacles. ir-sim runs headless
  (``irsim.make(..., headless=True)``: no figure, no window, no keyboard; ``env.render`` is never
  called) with ``log_level="ERROR"`` (no per-step collision log lines), so its timed loop is
  ``env.step`` alone. ``peer_final_position_gap_m``: how far ir-sim's robots ended from ours
  after the replay (0 when both integrate the same commands the same way).
- case ``world+scans``, ``step_ms`` against ``ir-sim``: what ir-sim's step does, on our side:
  robots and discs move, contacts are counted and every robot scans, every step.
- with ``--scaling``: ``wall_per_sim_s`` of ``Mission.step`` (``SCALING_CONTROLLER``) for
  ``SCALING_ROBOTS`` robots on paper-150-dynamic and for 5 robots on square maps of
  ``SCALING_MAPS`` cells a side (the same generator, 45 % obstacles, 0.2 m/cell), after one
  simulated second of warm-up; and ``loglog_slope`` of cost against robot count and against map
  cells (least squares on the logs: 1 is linear growth), from the mean step and
  (``median_loglog_slope``) from the median step, the typical tick without replanning bursts.

ir-sim is an optional peer (``pip install chainscout[bench]``); without it the peer rows carry
``peer_value`` None and a ``skipped`` reason.
"""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
import time

import numpy as np

CASES = (("dwa", 40.0), ("dwa-classic", 40.0), ("mpc", 15.0))
QUICK_S = 3.0
IRSIM = "ir-sim"
SCALING_CONTROLLER = "dwa-classic"
SCALING_ROBOTS = (2, 5, 8, 12)
SCALING_MAPS = (150, 300, 600)
SCALING_S, SCALING_QUICK_S, WARMUP_S = 10.0, 2.0, 1.0


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="a few simulated seconds per case")
    parser.add_argument("--scenario", default="paper-150-dynamic", help="scenario name or file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--scaling", action="store_true", help="also the cost against robot count and map size"
    )
    parser.add_argument(
        "--no-peer", action="store_true", help="skip the ir-sim rows (as when it is not installed)"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=5,
        help="alternating runs of each controller and the DWA for the same-stretch rows",
    )


def load_irsim():
    """``(irsim module, None)``, or ``(None, reason)`` when it cannot be imported. ir-sim picks
    a matplotlib backend at import and prints what fails on a headless machine: that goes to a
    buffer, not into the benchmark's JSON."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import irsim
    except ImportError as e:
        return None, f"ir-sim is not installed ({e}); pip install 'chainscout[bench]'"
    return irsim, None


def run_mission(m, horizon: float):
    """Step ``m`` until ``horizon`` s or its end. Returns the wall time (s) of each step and
    per step the robots' commands ``(R, 3)`` ``[v, omega, vy]`` and the discs' velocities
    ``(D, 2)`` over it (read outside the timed calls)."""
    walls, cmds, disc_vel = [], [], []
    while not m.done and m.t < horizon - 1e-9:
        before = np.array([st.xy for st in m.world.disc_states]).reshape(-1, 2)
        t0 = time.perf_counter()
        m.step()
        walls.append(time.perf_counter() - t0)
        cmds.append(np.array([[c.v, c.omega, c.vy] for c in m.cmds]))
        after = np.array([st.xy for st in m.world.disc_states]).reshape(-1, 2)
        disc_vel.append((after - before) / m.dt)
    return np.array(walls), cmds, disc_vel


def irsim_world(m, folder):
    """Write the ir-sim world of mission ``m`` (as built, before its first step) into
    ``folder``; returns the YAML path."""
    from chainscout.simulation.irsim_world import write_world

    sc = m.scenario
    discs = [
        (st.xy, d.radius, st.velocity)
        for st, d in zip(m.world.disc_states, m.world.discs, strict=True)
    ]
    return write_world(
        folder,
        m.world.grid,
        m.true_poses(),
        sc.team.radius,
        sc.team.v_max,
        sc.team.omega_max,
        sc.lidar.max_range,
        sc.lidar.beams,
        m.dt,
        discs,
        sc.team.model,
    )


def irsim_actions(model: str, poses: np.ndarray, cmds: np.ndarray, disc_vel: np.ndarray) -> list:
    """ir-sim actions of one step: robots ``[v, omega]`` (diff) or world ``[vx, vy]`` (omni),
    then the discs' ``[vx, vy]``; column vectors as ir-sim keeps its states."""
    out = []
    for p, c in zip(poses, cmds, strict=True):
        if model == "mecanum":
            ct, st = math.cos(p[2]), math.sin(p[2])
            out.append(np.array([[ct * c[0] - st * c[2]], [st * c[0] + ct * c[2]]]))
        else:
            out.append(np.array([[c[0]], [c[1]]]))
    out.extend(np.c_[v] for v in disc_vel)
    return out


def time_irsim(irsim, m0, cmds, disc_vel) -> tuple[np.ndarray, np.ndarray]:
    """Wall times (s) of ir-sim's ``env.step`` replaying ``cmds`` / ``disc_vel`` on the world of
    the freshly built mission ``m0``, and ir-sim's robot positions ``(R, 2)`` (m) at the end
    (to check that the replay drove its robots where ours went)."""
    with tempfile.TemporaryDirectory() as folder:
        path = irsim_world(m0, folder)
        env = irsim.make(str(path), headless=True, log_level="ERROR")
        n = m0.n
        ids = list(range(n + len(m0.world.discs)))
        model = m0.scenario.team.model
        out = np.empty(len(cmds))
        for k, (c, dv) in enumerate(zip(cmds, disc_vel, strict=True)):
            poses = np.array([r.state[:3, 0] for r in env.robot_list])
            act = irsim_actions(model, poses, c, dv)
            t0 = time.perf_counter()
            env.step(act, action_id=ids)
            out[k] = time.perf_counter() - t0
        final = np.array([r.state[:2, 0] for r in env.robot_list])
        env.end(0.0)
    return out, final


def time_world_and_scans(m, cmds) -> np.ndarray:
    """Wall times (s) per step of what ir-sim's step does, on our side, replaying ``cmds``:
    robots and discs move (:func:`~chainscout.simulation.mission.physics.move`), contacts and
    clearances are counted and every robot scans."""
    from chainscout.core.types import Command
    from chainscout.simulation.mission import physics

    out = np.empty(len(cmds))
    rng = np.random.default_rng(0)
    for k, c in enumerate(cmds):
        m.cmds = [Command(float(v), float(w), float(vy)) for v, w, vy in c]
        t0 = time.perf_counter()
        m.k += 1
        physics.move(m)
        m.t = m.k * m.dt
        physics.count_contacts(m)
        m.lidar.scan_all(m.world, rng, m.t)
        out[k] = time.perf_counter() - t0
    return out


def same_stretch_rows(result, args, stepped: dict) -> list[dict]:
    """``realtime_factor_same_stretch`` of each controller against the improved DWA's over the
    same simulated stretch: the first steps of the DWA's mission, as many as the other ran (the
    cases run for different spans, and a mission that has ended costs less per step). With
    ``--repeats R`` both missions run R times in alternation (the first pair is the main rows'
    runs); value and peer value are the medians of the real-time factors, ``pair_ratios`` the
    ratio of each pair (timing on a shared machine drifts between runs)."""
    from chainscout.simulation.mission import Mission

    if "dwa" not in stepped:
        return []
    ref, dt = stepped["dwa"]
    repeats = 1 if args.quick else max(1, int(args.repeats))
    rows = []
    for controller, (walls, _) in stepped.items():
        if controller == "dwa" or len(walls) == 0:
            continue
        k = min(len(walls), len(ref))
        ours = [k * dt / float(walls[:k].sum())]
        peer = [k * dt / float(ref[:k].sum())]
        for _ in range(repeats - 1):
            for name, out in (("dwa", peer), (controller, ours)):
                m = Mission(args.scenario, controller=name, seed=args.seed, record_frames=False)
                m.reset()
                w, _, _ = run_mission(m, k * dt)
                out.append(len(w) * dt / float(w.sum()))
        rows.append(
            result(
                controller,
                "realtime_factor_same_stretch",
                float(np.median(ours)),
                "x",
                "dwa",
                float(np.median(peer)),
                simulated_s=k * dt,
                steps=k,
                repeats=repeats,
                pair_ratios=[a / b for a, b in zip(ours, peer, strict=True)],
            )
        )
    return rows


def _peer_row(result, case, ours_s, peer_s, skipped, **extra):
    ours = 1000.0 * float(np.mean(ours_s))
    if skipped:
        return result(case, "step_ms", ours, "ms", IRSIM, None, skipped=skipped, **extra)
    return result(
        case,
        "step_ms",
        ours,
        "ms",
        f"{IRSIM} env.step",
        1000.0 * float(np.mean(peer_s)),
        median_ms=1000.0 * float(np.median(ours_s)),
        peer_median_ms=1000.0 * float(np.median(peer_s)),
        steps=len(ours_s),
        **extra,
    )


def run(args) -> list[dict]:
    from chainscout.simulation.benchmarking import result
    from chainscout.simulation.mission import Mission

    irsim, skipped = (None, "--no-peer") if args.no_peer else load_irsim()
    if irsim is not None:
        from importlib.metadata import version

        peer_version = version("ir-sim")
    rows = []
    replay = None
    stepped = {}
    for controller, sim_s in CASES:
        horizon = QUICK_S if args.quick else sim_s
        m = Mission(args.scenario, controller=controller, seed=args.seed, record_frames=False)
        m.reset()
        walls, cmds, disc_vel = run_mission(m, horizon)
        stepped[controller] = (walls, m.dt)
        wall = float(walls.sum())
        rows.append(
            result(
                controller,
                "realtime_factor",
                m.t / wall if wall > 0 else None,
                "x",
                simulated_s=m.t,
                wall_s=wall,
                step_ms=1000.0 * wall / max(len(walls), 1),
                status=m.status,
                robots=m.n,
            )
        )
        peer, extra = None, {}
        if irsim is not None:
            m0 = Mission(args.scenario, controller=controller, seed=args.seed, record_frames=False)
            m0.reset()
            peer, final = time_irsim(irsim, m0, cmds, disc_vel)
            # the same commands drove ir-sim's robots to where ours ended (m)
            gap = float(np.max(np.hypot(*(final - m.true_poses()[:, :2]).T)))
            extra = {"peer_version": peer_version, "peer_final_position_gap_m": gap}
        rows.append(_peer_row(result, controller, walls, peer, skipped, **extra))
        if replay is None or controller == SCALING_CONTROLLER:
            replay = (controller, cmds, peer)
    rows += same_stretch_rows(result, args, stepped)
    controller, cmds, peer = replay
    m = Mission(args.scenario, controller=controller, seed=args.seed, record_frames=False)
    m.reset()
    ws = time_world_and_scans(m, cmds)
    extra = {"peer_version": peer_version} if irsim is not None else {}
    rows.append(_peer_row(result, "world+scans", ws, peer, skipped, commands=controller, **extra))
    if args.scaling:
        rows += scaling_rows(args, result)
    return rows


def scaling_scenarios(name: str):
    """``[(label, robots, cells a side, scenario)]``: ``SCALING_ROBOTS`` robots on ``name``, then
    5 robots (``name``'s team) on ``SCALING_MAPS``-cell maps from the same generator at the same
    obstacle fraction and cell size (the first map seed from ``name``'s whose start and goal
    are joined, so each size has a usable map)."""
    from chainscout.core.errors import ConfigError
    from chainscout.simulation.mission.setup import build_true_map
    from chainscout.simulation.scenario import resolve_scenario

    base = resolve_scenario(name)
    cells = base.map.rows if base.map.kind == "random" else int(base.map.kind.split("-")[1])
    coverage = {"paper-150": 0.45, "paper-300": 0.25}.get(base.map.kind, base.map.coverage)
    out = [
        (f"robots-{n}", n, cells, base.with_overrides(team={"n_robots": n})) for n in SCALING_ROBOTS
    ]
    for size in SCALING_MAPS:
        for seed in range(base.map.seed, base.map.seed + 20):
            sc = base.with_overrides(
                map={
                    "kind": "random",
                    "rows": size,
                    "cols": size,
                    "coverage": coverage,
                    "seed": seed,
                }
            )
            try:
                build_true_map(sc)
            except ConfigError:
                continue
            out.append((f"map-{size}", base.team.n_robots, size, sc))
            break
    return out


def loglog_slope(x, y) -> float:
    """Least-squares slope of ``log y`` against ``log x`` (1: linear growth)."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def scaling_rows(args, result) -> list[dict]:
    from chainscout.simulation.mission import Mission

    horizon = SCALING_QUICK_S if args.quick else SCALING_S
    rows, robots, maps = [], [], []
    for label, n, size, sc in scaling_scenarios(args.scenario):
        m = Mission(sc, controller=SCALING_CONTROLLER, seed=args.seed, record_frames=False)
        m.reset()
        run_mission(m, WARMUP_S)
        t_start = m.t
        walls, _, _ = run_mission(m, WARMUP_S + horizon)
        sim = m.t - t_start
        cost = float(walls.sum()) / sim if sim > 0 else None
        rows.append(
            result(
                label,
                "wall_per_sim_s",
                cost,
                "s/s",
                robots=n,
                cells=size * size,
                side_cells=size,
                simulated_s=sim,
                status=m.status,
                controller=SCALING_CONTROLLER,
                step_ms=1000.0 * float(np.mean(walls)) if len(walls) else None,
                median_step_ms=1000.0 * float(np.median(walls)) if len(walls) else None,
            )
        )
        if cost is not None:
            med = float(np.median(walls)) / m.dt
            if label.startswith("robots"):
                robots.append((n, cost, med))
            else:
                maps.append((size * size, cost, med))
    for case, pts, what in (("scaling-robots", robots, "robots"), ("scaling-map", maps, "cells")):
        if len(pts) >= 2:
            x, y, med = zip(*pts, strict=True)
            rows.append(
                result(
                    case,
                    "loglog_slope",
                    loglog_slope(x, y),
                    "1",
                    against=what,
                    x=list(map(float, x)),
                    cost=list(y),
                    cost_ratio=float(y[-1] / y[0]),
                    size_ratio=float(x[-1] / x[0]),
                    # the same from the median step (s per simulated s): the typical tick,
                    # without the replanning bursts
                    median_loglog_slope=loglog_slope(x, med),
                    median_cost_ratio=float(med[-1] / med[0]),
                )
            )
    return rows
