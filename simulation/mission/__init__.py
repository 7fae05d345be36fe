"""The team mission: convoy exploration, chain deployment and monitoring, as one seeded closed loop.

``Mission(scenario)`` is driven like a Gymnasium environment: ``reset(seed, options)`` builds the
world and returns ``(observation, info)``; ``step(action=None)`` advances one fixed step and returns
``(observation, reward, terminated, truncated, info)`` (``action=None``: the team's own policy;
``reward``: the increase of the explored fraction; ``terminated``: the mission ended by its own
status; ``truncated``: ``sim.max_time`` was hit); ``run()`` steps to the end and returns the
summary dict. One ``numpy.random.Generator`` is owned by the run and spawned into one child per
component (moving discs, LiDAR noise, odometry noise, detections), so the same seed gives the same
run bit for bit.

Set-up: the true map gets a one-cell wall ring (the LiDAR sees the area's edge); the team lines up
in single file along the route from the start (tail at the start, leader in front).

One tick (``sim.dt``)
---------------------
1. The leader's exploratory A* (or the frontier baseline) decides on the known map after each map
   update; it re-plans only when it asks to.
2. Every ``control.every_steps``, each robot gets a command (held in between):

   * a moving robot whose follower is more than ``control.max_gap`` behind, or out of its
     known-map line of sight, waits (the convoy stays compact and in mutual view);
   * leader: the local controller (classic DWA, improved DWA or NMPC) follows the planned path;
   * follower ``i`` follows robot ``i + 1``. Its virtual robot (Eq. 2, ``d_LV = team.spacing``
     straight behind) is placed on the trail of positions it has recorded of ``i + 1`` (from the
     relative EKF, or the truth in the ablation), so corners are turned, not cut. The follower law
     (Lyapunov, LQR or NMPC) tracks it; its command is used as it is when a short rollout keeps
     ``control.clearance`` from every perceived obstacle and teammate, otherwise the local
     controller drives to the virtual robot along that trail;
   * a monitor stays where it stopped and turns on the spot to face the robot it watches;
   * a last check turns a command whose next step would touch a perceived obstacle or teammate
     into a turn on the spot.

3. Kinematics move the robots; the discs move (a disc about to touch a robot turns back); collisions
   are counted from the true geometry (static, dynamic, robot-robot; each contact onset once).
4. Every ``lidar.every_steps`` each robot scans the TRUE world; every ``mapping.every_steps`` the
   scans enter the shared log-odds map (teammates' returns removed, returns pushed three noise
   deviations into the wall cell they hit). Monitors' detections are tracked.
5. Each follower's relative EKF predicts from both robots' noisy wheel odometry and, every
   ``control.detect_every`` scans, updates from LiDAR detections of its predecessor (also once
   both stand as monitors: a monitor turns to face its successor; mecanum robots' sideways
   odometry moves the link before each prediction). The chain's world poses are
   the tail's dead reckoning from its surveyed start composed through these links, refined as a
   pose graph with the ranges monitors measure to monitors two or more links away
   (:mod:`estimation.chain_poses`); each monitor's error and NEES are recorded.
6. The chain supervisor (:mod:`formation.chain`) turns robots into monitors.

Done when every robot is a monitor (status: the leader's exploration status, or ``chain-limit``)
or at ``sim.max_time`` (``timeout``). Then the monitors' coverage of the true free space is
measured and their views are fused into one point cloud at the chain's estimated poses.

Layout
------
:mod:`.core` the :class:`Mission` and its tick; :mod:`.setup` the world and components;
:mod:`.policy` the team's policy; :mod:`.controllers` its steering primitives; :mod:`.physics`
motion and contacts; :mod:`.sensing` scans, map and target tracks; :mod:`.estimate` the relative
EKFs; :mod:`.supervise` the chain and the end; :mod:`.telemetry` records, metrics and the
summary; :mod:`.outputs` the files.
"""

from chainscout.simulation.mission.constants import (
    STATUS_CHAIN_LIMIT,
    STATUS_EXPLORED,
    STATUS_EXPLORED_IN_REACH,
    STATUS_REACHED,
    STATUS_RUNNING,
    STATUS_TIMEOUT,
    STATUS_UNREACHABLE,
)
from chainscout.simulation.mission.controllers import (
    crop_points,
    make_local_controller,
    make_team_controllers,
    path_window,
    pursue,
    trail_virtual,
)
from chainscout.simulation.mission.core import ActionError, Mission
from chainscout.simulation.mission.setup import (
    MissionSetup,
    build_true_map,
    clearance_with_border,
    place_convoy,
    walled,
)

__all__ = [
    "STATUS_CHAIN_LIMIT",
    "STATUS_EXPLORED",
    "STATUS_EXPLORED_IN_REACH",
    "STATUS_REACHED",
    "STATUS_RUNNING",
    "STATUS_TIMEOUT",
    "STATUS_UNREACHABLE",
    "ActionError",
    "Mission",
    "MissionSetup",
    "build_true_map",
    "clearance_with_border",
    "crop_points",
    "make_local_controller",
    "make_team_controllers",
    "path_window",
    "place_convoy",
    "pursue",
    "trail_virtual",
    "walled",
]
