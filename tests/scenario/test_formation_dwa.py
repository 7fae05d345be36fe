"""An improved-DWA follower with the formation critic follows its virtual robot around an obstacle."""

import numpy as np

from chainscout.core.kinematics import KinematicLimits
from chainscout.formation.control.evaluation import LeaderProfile, run_closed_loop
from chainscout.formation.critics import DWAFollower
from chainscout.formation.virtual import FormationOffset
from chainscout.planning.local import Obstacles
from chainscout.planning.local.dwa import ImprovedDWAParams


def test_dwa_follower_trades_formation_error_for_clearance():
    lim = KinematicLimits("unicycle", v_max=1.0, v_min=0.0, omega_max=1.5)
    off = FormationOffset(1.0, np.pi / 2)  # virtual robot 1 m left of the leader: y = 1
    obstacle = np.array([[4.0, 1.15]])  # 0.15 m from the virtual robot's track; robot radius 0.2
    follower = DWAFollower(ImprovedDWAParams(limits=lim, stuck=None, robot_radius=0.2), 2.0)
    run = run_closed_loop(
        follower, LeaderProfile("straight", v=0.5), off, (0.0, 0.0, 0.0), 18.0, 0.1,
        obstacles=Obstacles(points=obstacle),
    )  # fmt: skip
    dist = np.hypot(*(run["follower"][:, :2] - obstacle[0]).T)
    assert dist.min() > 0.2  # never touches the obstacle
    err = np.abs(run["errors"])
    near = (run["follower"][:, 0] > 3.0) & (run["follower"][:, 0] < 5.0)
    assert err[near, 1].max() > 0.1  # it did leave the virtual robot's track to get past
    assert err[-30:, :2].max() < 0.15  # and re-joined the formation afterwards
    assert err[-30:, 2].max() < 0.1
