"""Mission status strings and the fixed tuning of the team's policy."""

from __future__ import annotations

STATUS_REACHED = "reached"
STATUS_EXPLORED = "explored"
STATUS_UNREACHABLE = "unreachable"
STATUS_CHAIN_LIMIT = "chain-limit"
STATUS_TIMEOUT = "timeout"
STATUS_RUNNING = "running"

ODOMETRY_NOISE = (0.02, 0.01)  # relative std of wheel-odometry speed, abs std of yaw rate (rad/s)
FOLLOWER_ROLLOUT_STEPS = 8  # steps of the follower-law safety rollout
TRAIL_SPACING = 0.1  # m between breadcrumbs of a robot's trail
FOLLOW_TOLERANCE = 0.15  # m from the virtual robot at which a follower counts as in place
PATH_WINDOW = 2.5  # m of the planned path handed to a local controller
TRAIL_KEEP = 400  # breadcrumbs kept per follower (40 m)
OBSTACLE_VOXEL = 0.05  # m, one obstacle point per square of this size for the controllers
TRACK_MATCH = 1.0  # m, a confirmed track this close to a true disc counts as tracking it
TRAIL_LOOKAHEAD = 0.3  # m, carrot distance when a follower pursues its predecessor's trail
SAFETY_MARGIN = 0.03  # m added to the robot radius by the local controllers
SURVEY_SIGMA = (0.01, 0.005)  # m, rad: std of the surveyed tail pose (the chain's world anchor)
