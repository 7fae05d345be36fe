"""FormationCritic: numpy batch vs CasADi form, and what it prefers."""

import casadi as ca
import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits, rollout
from chainscout.core.types import Command
from chainscout.formation.critics import FormationCritic, predict_virtual
from chainscout.formation.virtual import FormationOffset, virtual_pose
from chainscout.planning.local.base import Obstacles
from chainscout.planning.local.critics import Critic, CriticContext, SymContext

LIM = KinematicLimits()


def _ctx(poses, controls):
    return CriticContext(
        poses=poses, controls=controls, u_current=np.zeros(2), start=np.zeros(3),
        goal=np.zeros(2), obstacles=Obstacles.empty(), dt=0.1, limits=LIM,
    )  # fmt: skip


def test_numpy_and_casadi_forms_agree():
    rng = np.random.default_rng(4)
    n, t = 16, 12
    controls = np.stack([rng.uniform(0, 1, (n, t)), rng.uniform(-1, 1, (n, t))], axis=2)
    poses = rollout([0.0, 0.0, 0.2], controls, 0.1)
    target = predict_virtual([1.0, 0.5, 0.1], Command(0.5, 0.3), FormationOffset(1.0, 2.5), 0.1, t)
    critic = FormationCritic(weight=2.5, target=target)
    assert isinstance(critic, Critic)
    num = critic.score(_ctx(poses, controls))
    assert num.shape == (n,)
    P, U = ca.SX.sym("P", t, 3), ca.SX.sym("U", t, 2)
    sym = SymContext(
        poses=P, controls=U, prev_controls=U, goal=ca.DM.zeros(2, 1),
        obstacles=ca.DM.zeros(1, 6), dt=0.1, limits=LIM,
    )  # fmt: skip
    f = ca.Function("f", [P, U], [critic.casadi(sym)])
    for i in range(n):
        assert float(f(poses[i], controls[i])) == pytest.approx(num[i], rel=1e-12, abs=1e-12)
    # the same with the target as a parameter of a problem built once
    critic.target_symbol = ca.SX.sym("target", t, 2)
    g = ca.Function("g", [P, U, critic.target_symbol], [critic.casadi(sym)])
    for i in range(n):
        got = float(g(poses[i], controls[i], target[:, :2]))
        assert got == pytest.approx(num[i], rel=1e-12, abs=1e-12)


def test_cost_is_mean_distance_to_moving_virtual_robot():
    off = FormationOffset(1.0, np.pi)
    target = predict_virtual([0.0, 0.0, 0.0], Command(1.0, 0.0), off, 0.1, 5)
    np.testing.assert_allclose(target[:, 0], np.arange(1, 6) * 0.1 - 1.0)
    critic = FormationCritic(1.0, target)
    on = target[None].copy()  # exactly on the virtual robot
    shifted = on + np.array([0.0, 0.3, 0.0])  # 0.3 m to the side at every step
    poses = np.concatenate([on, shifted])
    cost = critic.evaluate(_ctx(poses, np.zeros((2, 5, 2))))
    np.testing.assert_allclose(cost, [0.0, 0.3], atol=1e-5)
    # the virtual robot moves: standing still at its current spot is worse than moving with it
    still = np.broadcast_to(virtual_pose([0.0, 0.0, 0.0], 1.0, np.pi), (1, 5, 3))
    assert critic.evaluate(_ctx(np.ascontiguousarray(still), np.zeros((1, 5, 2))))[0] > 0.2


def test_target_validation():
    critic = FormationCritic()
    with pytest.raises(ValueError, match="no target"):
        critic.evaluate(_ctx(np.zeros((1, 4, 3)), np.zeros((1, 4, 2))))
    critic.set_target(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="steps"):
        critic.evaluate(_ctx(np.zeros((1, 4, 3)), np.zeros((1, 4, 2))))
    with pytest.raises(ValueError, match="finite"):
        critic.set_target(np.full((3, 2), np.nan))
    with pytest.raises(ValueError, match="weight"):
        FormationCritic(weight=-1.0)
