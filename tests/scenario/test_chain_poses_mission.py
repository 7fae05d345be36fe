"""A seeded small mission reports its monitors' chain poses: finite errors and NEES, per
monitor and by chain index, and the loop ranges between monitors refine them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from chainscout.simulation.mission import Mission
from tests.scenario.test_mission import open_room


def _chain_run():
    # four robots and short links: the chain stops at its limit with every monitor in view of
    # monitors two links away
    sc = open_room(
        team={"n_robots": 4},
        chain={"d_robot": 1.3, "distance_margin": 0.1},
        dynamic={"count": 0},
        sim={"max_time": 40.0},
    )
    m = Mission(sc, record_frames=False)
    return m, m.run()


def test_small_mission_reports_chain_poses():
    m, s = _chain_run()
    c = json.loads(json.dumps(s["chain_poses"]))  # JSON-ready
    mons = s["monitors"]
    assert [r["robot"] for r in c["monitors"]] == mons and len(mons) == 4
    for r in c["monitors"]:
        for k in (
            "position_error_m",
            "heading_error_rad",
            "position_error_rms_m",
            "heading_error_rms_rad",
            "nees_mean",
            "nees_inside_fraction",
        ):
            assert math.isfinite(r[k]) and r[k] >= 0, (r["robot"], k)
        assert r["steps"] > 0
        assert 0.0 <= r["nees_inside_fraction"] <= 1.0
        # centimetres, not metres: the chain knows where its monitors stand
        assert r["position_error_m"] < 0.2 and r["heading_error_rad"] < 0.1
    by = c["by_chain_index"]
    assert by["nees_mean"] == [r["nees_mean"] for r in c["monitors"]]
    assert len(by["position_error_m"]) == m.n
    assert c["nees_inside_fraction_min"] == min(by["nees_inside_fraction"])
    assert math.isclose(c["nees_bound"], 7.8147, rel_tol=1e-4)
    # the final chain poses (those the fusion gets) match the last recorded errors
    est, cov = m.chain_pose_estimates(with_covariance=True)
    P = m.true_poses()
    for r in c["monitors"]:
        i = r["robot"]
        assert math.isclose(np.hypot(*(est[i, :2] - P[i, :2])), r["position_error_m"])
        assert np.all(np.linalg.eigvalsh(cov[i]) > 0)


@pytest.mark.slow
def test_loop_ranges_refine_the_chain():
    """paper-150-dynamic, seed 16 (a tuning seed): monitors see monitors two links away; the pose
    graph with those ranges tightens the far monitors' covariances without moving them away
    from the truth."""
    from chainscout.estimation.chain_poses import compose_chain
    from chainscout.simulation.mission.estimate import chain_links

    m = Mission("paper-150-dynamic", seed=16, record_frames=False)
    s = m.run()
    assert s["chain_poses"]["loop_ranges"] > 0  # 2 measured
    est, refined = m.chain_pose_estimates(with_covariance=True)
    comp = compose_chain(m.tail_pose, m.tail_cov, *chain_links(m))
    P = m.true_poses()
    far = [j for i, j in m.loop_ranges if j > i]
    assert far
    for j in far:
        assert np.trace(refined[j][:2, :2]) < np.trace(comp.covs[j][:2, :2])
    err_ref = np.hypot(*(est[:, :2] - P[:, :2]).T)
    err_comp = np.hypot(*(comp.poses[:, :2] - P[:, :2]).T)
    assert np.all(err_ref <= err_comp + 0.01)
    assert s["chain_poses"]["nees_inside_fraction_min"] >= 0.9
