"""Closed-loop convergence of the three follower controllers (seeded, both kinematic models).

Leader at 0.5 m/s on a straight line, a circle (radius 5 m) and an S-curve (yaw rate
0.25 sin(2 pi t / 20) rad/s); follower's virtual robot 1 m behind the leader. Initial errors up to
2 m and 90 degrees. Claim: |e_x|, |e_y| < 0.05 m and |e_theta| < 0.05 rad from SETTLE_S seconds on.
"""

import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits
from chainscout.formation.control import make_follower
from chainscout.formation.control.evaluation import (
    LeaderProfile,
    NoiseModel,
    run_closed_loop,
    settling_time,
)
from chainscout.formation.virtual import FormationOffset

UNI = KinematicLimits("unicycle", v_max=1.0, v_min=-0.5, omega_max=1.5)
MEC = KinematicLimits("mecanum", v_max=1.0, v_min=-1.0, vy_max=1.0, omega_max=1.5)
MODELS = {"unicycle": UNI, "mecanum": MEC}
PROFILES = {
    "straight": LeaderProfile("straight", v=0.5),
    "circle": LeaderProfile("circle", v=0.5, omega=0.1),
    "s_curve": LeaderProfile("s_curve", v=0.5, omega=0.25, period=20.0),
}
H = np.pi / 2
INITIAL = [
    (-2.0, 0.0, 0.0),
    (0.0, -2.0, H),
    (1.4, 1.4, H),
    (-1.4, 1.4, -H),
    (0.0, 0.0, H),
]
NMPC_INITIAL = [(-1.4, 1.4, -H), (1.4, -1.4, H)]
OFF = FormationOffset(1.0, np.pi)
SETTLE_S = 12.0


@pytest.mark.parametrize("name", ["lyapunov", "lqr"])
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("profile", PROFILES)
def test_converges_from_large_errors(name, model, profile):
    ctrl = make_follower(name, MODELS[model])
    worst = 0.0
    for e0 in INITIAL:
        run = run_closed_loop(ctrl, PROFILES[profile], OFF, e0, duration=16.0, dt=0.1)
        ts = settling_time(run["t"], run["errors"])
        assert ts <= SETTLE_S, (e0, ts, np.abs(run["errors"][-1]))
        worst = max(worst, ts)
    assert worst > 1.0  # the runs did start far away


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("profile", PROFILES)
def test_nmpc_converges(model, profile):
    ctrl = make_follower("mpc", MODELS[model])
    for e0 in NMPC_INITIAL:
        run = run_closed_loop(ctrl, PROFILES[profile], OFF, e0, duration=13.0, dt=0.1)
        assert settling_time(run["t"], run["errors"]) <= SETTLE_S, e0
        assert "fallback-lyapunov" not in run["status"]


@pytest.mark.parametrize("name", ["lyapunov", "lqr", "mpc"])
def test_wedge_offset_on_circle(name):
    """A follower on the side of a turning leader (wedge slot) converges too."""
    off = FormationOffset(1.5, 3 * np.pi / 4)
    run = run_closed_loop(
        make_follower(name, UNI), PROFILES["circle"], off, (1.0, -1.0, 0.5), 16.0, 0.1
    )
    assert settling_time(run["t"], run["errors"]) <= SETTLE_S


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("profile", PROFILES)
def test_lyapunov_function_decreases_monotonically(model, profile):
    """Continuous-time law (no saturation, no acceleration limits), dt = 5 ms."""
    m = MODELS[model]
    wide = KinematicLimits(
        model, v_max=10.0, v_min=-10.0, vy_max=10.0 if model == "mecanum" else 0.0,
        omega_max=50.0, a_max=100.0, alpha_max=100.0,
    )  # fmt: skip
    assert m.model == wide.model
    ctrl = make_follower("lyapunov", wide, accel_limits=False)
    for e0 in [(-1.4, 1.4, H), (0.0, -2.0, -H)]:
        run = run_closed_loop(ctrl, PROFILES[profile], OFF, e0, duration=5.0, dt=0.01)
        v = run["V"]
        assert np.all(np.diff(v) <= 1e-9), np.max(np.diff(v))
        assert v[-1] < 1e-2 * v[0]


def test_unicycle_that_cannot_reverse_still_converges():
    lim = KinematicLimits("unicycle", v_max=1.0, v_min=0.0, omega_max=1.5)
    for e0 in [(-2.0, 0.0, 0.0), (-1.4, 1.4, H)]:
        run = run_closed_loop(make_follower("lyapunov", lim), PROFILES["circle"], OFF, e0, 20.0)
        assert settling_time(run["t"], run["errors"]) <= SETTLE_S


@pytest.mark.parametrize("name", ["lyapunov", "lqr", "mpc"])
def test_reversing_leader(name):
    """Leader drives forward 10 s then backwards: the follower switches law and keeps formation."""
    prof = LeaderProfile("reverse", v=0.4, period=20.0)
    run = run_closed_loop(make_follower(name, UNI), prof, OFF, (0.5, 0.3, 0.2), 20.0, 0.1)
    after = run["t"] >= 17.0
    assert np.abs(run["errors"][after, :2]).max() < 0.05
    assert np.abs(run["errors"][after, 2]).max() < 0.05
    if name != "mpc":
        assert "reversing" in run["status"]


# measured steady-state errors under noise (RMS over t >= 12 s of a 25 s S-curve run)
NOISE = NoiseModel(sigma_v=0.05, sigma_omega=0.05, sigma_xy=0.02, sigma_theta=0.02)


@pytest.mark.parametrize("name", ["lyapunov", "lqr", "mpc"])
@pytest.mark.parametrize("model", MODELS)
def test_noise_gives_bounded_steady_state_error(name, model):
    ctrl = make_follower(name, MODELS[model], leader_filter_tau=0.5)
    run = run_closed_loop(
        ctrl, PROFILES["s_curve"], OFF, (1.0, 1.0, 0.5), 25.0, 0.1,
        noise=NOISE, rng=np.random.default_rng(7),
    )  # fmt: skip
    e = run["errors"][run["t"] >= 12.0]
    rms = np.sqrt(np.mean(e**2, axis=0))
    assert np.all(rms[:2] < 0.06), rms
    assert rms[2] < 0.08, rms
    assert np.abs(e).max() < 0.25


@pytest.mark.parametrize("model", MODELS)
def test_nmpc_follower_keeps_clearance_around_an_obstacle(model):
    """An obstacle point sits on the virtual robot's path (line formation, 1 m to the left). The
    Lyapunov law drives through it; the NMPC keeps its soft clearance, then re-joins."""
    from chainscout.planning.local import Obstacles

    off = FormationOffset(1.0, np.pi / 2)
    obstacle = np.array([[4.0, 1.0]])
    runs = {}
    for name in ("mpc", "lyapunov"):
        runs[name] = run_closed_loop(
            make_follower(name, MODELS[model]), PROFILES["straight"], off, (0.0, 0.0, 0.0),
            20.0, 0.1, obstacles=Obstacles(points=obstacle),
        )  # fmt: skip
    dist = {k: np.hypot(*(r["follower"][:, :2] - obstacle[0]).T).min() for k, r in runs.items()}
    assert dist["lyapunov"] < 0.05
    # desired centre distance 0.5 m (radius 0.2 + clearance 0.3); soft, so allow some slack
    assert dist["mpc"] > 0.35, dist
    assert settling_time(runs["mpc"]["t"], runs["mpc"]["errors"]) <= 19.0


def test_nmpc_follower_avoids_another_robot():
    """Another robot (a disc of radius 0.2 m) parked on the path counts as an obstacle."""
    from chainscout.planning.local import Obstacles

    off = FormationOffset(1.0, np.pi / 2)
    other = Obstacles(centers=[[4.0, 1.1]], velocities=[[0.0, 0.0]], radii=[0.2])
    run = run_closed_loop(
        make_follower("mpc", MEC), PROFILES["straight"], off, (0.0, 0.0, 0.0), 12.0, 0.1,
        obstacles=other,
    )  # fmt: skip
    gap = np.hypot(*(run["follower"][:, :2] - [4.0, 1.1]).T) - 0.2 - 0.2
    assert gap.min() > 0.1  # no contact (the 0.3 m clearance is soft)
