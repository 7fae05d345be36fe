"""Seeded simulated scene: three monitors, three discs, one of them hidden behind a partition."""

from __future__ import annotations

import numpy as np

from chainscout.estimation.tracking import evaluate_tracking, simulate_scene


def test_tracking_scene_metrics():
    scene = simulate_scene()
    rep = evaluate_tracking(scene, 14.0, 0.1, np.random.default_rng(0))
    assert rep.steps == 140
    assert rep.rmse_m < 0.1
    assert rep.id_switches == 0
    ttfd = rep.time_to_first_detection_s
    assert all(v is not None and v <= 0.5 for v in ttfd), ttfd
    # the hidden disc is reported unobserved for most of the run, the others never
    assert rep.unobserved_steps[0] == 0 and rep.unobserved_steps[1] == 0
    assert rep.unobserved_steps[2] > 100
    assert max(rep.missed_steps) <= 5
    # confirmed tracks away from every target: only the coasting of tracks whose disc vanished
    assert rep.false_track_steps <= 2 * 6


def test_same_seed_same_report():
    scene = simulate_scene()
    a = evaluate_tracking(scene, 3.0, 0.1, np.random.default_rng(4))
    b = evaluate_tracking(scene, 3.0, 0.1, np.random.default_rng(4))
    assert a == b
