"""Seeded simulated pairs: EKF consistency (NEES/NIS in 95% bounds), accuracy against noise, and a
closed loop where detections come from the detector on ray-cast scans with two neighbours."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chainscout.core.angles import wrap_angle
from chainscout.core.grid import OccupancyGrid
from chainscout.core.se2 import relative
from chainscout.core.types import Pose2D
from chainscout.estimation.datasets.mrclam import dead_reckon
from chainscout.estimation.detection import DetectorParams, analytic_scan, associate, detect_robots
from chainscout.estimation.relative_ekf import TARGET, LeanRelativeEKF, RelativeLocalizer
from chainscout.simulation.benchmarking import load_benchmark

bench = load_benchmark("ekf")


@pytest.mark.parametrize("lean", [True, False])
def test_same_seed_same_simulation_bit_for_bit(lean):
    a = bench.monte_carlo(bench.sim_params(), runs=3, seed=21, steps=60, lean=lean)
    b = bench.monte_carlo(bench.sim_params(), runs=3, seed=21, steps=60, lean=lean)
    assert a == b and a["ekf_position_rmse_m"] > 0
    c = bench.monte_carlo(bench.sim_params(), runs=3, seed=22, steps=60, lean=lean)
    assert c["ekf_position_rmse_m"] != a["ekf_position_rmse_m"]
    sims = [
        bench.simulate_pair(bench.sim_params(), np.random.default_rng(5), steps=60)
        for _ in range(2)
    ]
    x = [bench.run_filter(s, bench.sim_params(), lean=lean) for s in sims]
    assert np.array_equal(sims[0]["truth"], sims[1]["truth"])
    assert np.array_equal(x[0]["x"], x[1]["x"]) and np.array_equal(x[0]["P"], x[1]["P"])


def test_nees_and_nis_inside_95_percent_bounds():
    mc = bench.monte_carlo(bench.sim_params(), runs=50, seed=11, steps=200)
    lo, hi = mc["nees_bounds"]
    assert lo < mc["nees_mean"] < hi
    assert mc["nees_in_bounds"] >= 0.8
    lo, hi = mc["nis_bounds"]
    assert lo < mc["nis_mean"] < hi
    assert mc["nis_in_bounds"] >= 0.8


def test_rmse_scales_with_noise_and_beats_dead_reckoning():
    p = bench.sim_params()
    res = [bench.monte_carlo(p, runs=15, seed=3, steps=200, noise_scale=s) for s in (0.5, 1, 2)]
    rmse = [r["ekf_position_rmse_m"] for r in res]
    assert rmse[0] < rmse[1] < rmse[2]
    for r in res:
        assert r["ekf_position_rmse_m"] < r["odometry_position_rmse_m"] / 4
    # about the detection noise at ~2 m range, far below the odometry drift
    assert rmse[1] < 0.08


def test_reference_filter_is_consistent_too():
    mc = bench.monte_carlo(bench.sim_params(), runs=15, seed=5, steps=150, lean=False)
    assert 2.0 < mc["nees_mean"] < 4.5 and 1.4 < mc["nis_mean"] < 2.7


R_ROBOT = 0.2
WALLS = [(-3, -3, 7, -3), (7, -3, 7, 7), (7, 7, -3, 7), (-3, 7, -3, -3)]
PILLAR = (5.5, 1.0)


def world_grid():
    res = 0.1
    grid = OccupancyGrid.from_occupied(np.zeros((110, 110), bool), res, (-3.5, -3.5, 0.0))
    c = grid.cell_to_world(np.stack(np.indices(grid.shape), axis=-1))
    x, y = c[..., 0], c[..., 1]
    occ = (np.abs(x - 2.0) > 4.94) | (np.abs(y - 2.0) > 4.94)
    occ |= np.hypot(x - PILLAR[0], y - PILLAR[1]) <= R_ROBOT + 0.05
    return OccupancyGrid.from_occupied(occ, res, (-3.5, -3.5, 0.0))


@pytest.mark.parametrize("seed", [0, 1])
def test_closed_loop_with_detector_and_two_neighbours(seed):
    """Leader i tracks followers j and k from unlabelled detections of its scans; j and k's scans
    of i give the reverse detections. A robot-sized pillar on the map must be ignored."""
    rng = np.random.default_rng(seed)
    p = bench.sim_params()
    sim = bench.simulate_pair(
        p, rng, steps=300, start=(1.5, 0.6, 0.0), extra_starts=[(1.5, -0.6, 0.0)]
    )
    worlds = {"i": sim["world_i"], "j": sim["world_j"], "k": sim["world_extra"][0]}
    truths = {"j": sim["truth"], "k": sim["truth_extra"][0]}
    odos = {"j": sim["odometry"], "k": sim["odometry_extra"][0]}
    grid = world_grid()
    dist = grid.distance_to_obstacles()
    det_prm = DetectorParams(robot_radius=R_ROBOT, scan_range_sigma=0.01)
    bank = RelativeLocalizer(p, lean=True)
    for n in ("j", "k"):
        bank.add_neighbour(n, pose=truths[n][0], cov=np.diag([0.05**2, 0.05**2, 0.05**2]))
    dt = sim["dt"]
    T = len(sim["truth"])
    est = {n: np.empty((T, 3)) for n in truths}
    for n in truths:
        est[n][0] = truths[n][0]
    detections_per_scan = []
    wrong = 0
    for step in range(1, T):
        t = step * dt
        bank.predict(
            dt, tuple(odos["j"][step - 1, :2]), {n: tuple(odos[n][step - 1, 2:4]) for n in truths}
        )
        if step % 5 == 0:
            circles = {n: (*worlds[n][step, :2], R_ROBOT) for n in worlds}
            pillar = (*PILLAR, R_ROBOT)
            pose_i = Pose2D.from_array(worlds["i"][step])
            scan = analytic_scan(
                pose_i,
                [circles["j"], circles["k"], pillar],
                WALLS,
                range_sigma=0.01,
                rng=rng,
                time=t,
            )
            dets = detect_robots(scan, det_prm, grid, dist)
            detections_per_scan.append(len(dets))
            for n, r in bank.update_detections(dets, time=t).items():
                wrong += r.accepted and abs(bank.filters[n].x[0] - truths[n][step, 0]) > 0.5
            # each follower sees i (and the other follower): pick i by its own filter's prediction
            for n, other in (("j", "k"), ("k", "j")):
                f = bank.filters[n]
                scan = analytic_scan(
                    Pose2D.from_array(worlds[n][step]),
                    [circles["i"], circles[other], pillar],
                    WALLS,
                    range_sigma=0.01,
                    rng=rng,
                    time=t,
                )
                dets = detect_robots(scan, det_prm, grid, dist)
                zhat, _, H = f.predicted_measurement(TARGET, R=np.zeros((2, 2)))
                for d, _ in associate(dets, {"i": (zhat, H @ f.P @ H.T)}, p.gate_probability):
                    f.update_target_detection(dets[d].z, t, dets[d].cov)
        for n in truths:
            est[n][step] = bank.filters[n].x
    assert wrong == 0
    # both followers in view nearly always; the pillar never counts (occlusion may hide one)
    assert max(detections_per_scan) == 2 and np.mean(detections_per_scan) > 1.8
    step_dt = np.full(T - 1, dt)
    for n in truths:
        e = truths[n] - est[n]
        rmse = math.sqrt(np.mean(np.sum(e[:, :2] ** 2, axis=1)))
        head = math.sqrt(np.mean(wrap_angle(e[:, 2]) ** 2))
        di = dead_reckon(worlds["i"][0], odos[n][:, 0], odos[n][:, 1], step_dt)
        dn = dead_reckon(worlds[n][0], odos[n][:, 2], odos[n][:, 3], step_dt)
        dr = math.sqrt(np.mean(np.sum((truths[n][:, :2] - relative(di, dn)[:, :2]) ** 2, axis=1)))
        f = bank.filters[n]
        assert rmse < 0.06 and head < 0.06, (n, rmse, head)
        assert rmse < dr / 3, (n, rmse, dr)
        assert f.stats.gated <= 0.05 * (f.stats.accepted + f.stats.gated)


def test_filter_restarts_when_started_far_off():
    """A wrong prior is rejected by the gate, then the track restarts from the detections."""
    rng = np.random.default_rng(7)
    p = bench.sim_params()
    sim = bench.simulate_pair(p, rng, steps=200)
    from dataclasses import replace

    p = replace(p, gate_probability=0.997)
    wrong = sim["truth"][0] + np.array([3.0, -2.0, 0.0])
    f = LeanRelativeEKF(p, wrong, np.eye(3) * 0.01)
    out = bench.run_filter(sim, p, lean=True)  # the well-started reference run
    errs = []
    by_step = {}
    for k, kind, z in sim["meas"]:
        by_step.setdefault(k, []).append((kind, z))
    for k in range(1, len(sim["truth"])):
        f.predict_to(k * sim["dt"], *sim["odometry"][k - 1, :4])
        for kind, z in by_step.get(k, ()):
            f.update_measurement(kind, z, k * sim["dt"], None)
        errs.append(np.hypot(*(f.x[:2] - sim["truth"][k, :2])))
    assert f.stats.reinitialised == 1
    assert np.mean(errs[-50:]) < 0.1
    assert (
        np.mean(errs[-50:])
        < 2 * np.mean(np.hypot(*(out["x"][-50:, :2] - sim["truth"][-50:, :2]).T)) + 0.02
    )
