"""Shared types and maths: poses, commands, paths, scans, occupancy grids, map I/O, SE(2), kinematics.

``core`` imports nothing else of the project.
"""

from chainscout.core.angles import angle_diff, wrap_angle
from chainscout.core.errors import (
    ChainscoutError,
    ConfigError,
    DatasetFormatError,
    GoalOccupied,
    MapFormatError,
    NoPathFound,
    OutsideMap,
    PlanningError,
    SolverFailed,
    StartOccupied,
)
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.core.types import Command, LidarScan, Path, Pose2D, State

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "ChainscoutError",
    "Command",
    "ConfigError",
    "DatasetFormatError",
    "GoalOccupied",
    "LidarScan",
    "MapFormatError",
    "NoPathFound",
    "OccupancyGrid",
    "OutsideMap",
    "Path",
    "PlanningError",
    "Pose2D",
    "SolverFailed",
    "StartOccupied",
    "State",
    "angle_diff",
    "wrap_angle",
]
