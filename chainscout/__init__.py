"""chainscout: leader-follower LiDAR robot teams that explore unknown indoor space and deploy as a
line-of-sight monitoring chain.

Subpackages: :mod:`chainscout.core` (types, maps, kinematics), :mod:`chainscout.planning` (A*,
exploration, local controllers), :mod:`chainscout.formation` (virtual leader, follower control,
chain), :mod:`chainscout.estimation` (mapping, EKF, fusion, tracking, datasets) and
:mod:`chainscout.simulation` (world, mission loop, experiments, CLI). Built-in scenarios ship in
:mod:`chainscout.scenarios`, benchmarks in :mod:`chainscout.benchmarks`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("chainscout")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0+unknown"
