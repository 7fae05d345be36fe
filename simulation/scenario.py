"""Mission scenarios: YAML files mapped onto frozen, validated parameter dataclasses.

A scenario file has one top-level mapping whose sections match the dataclasses below
(``map``, ``team``, ``lidar``, ``mapping``, ``dynamic``, ``exploration``, ``control``, ``follow``,
``evasion``, ``detour``, ``chain``, ``sim``, ``output``, ``faults``) plus ``name`` and
``description``; ``control`` nests one tuning section per local controller (``dwa``,
``dwa_classic``, ``mpc``) and an optional ``critics`` list. Every section is optional and falls back to its defaults. Unknown keys, wrong types and
out-of-range values raise :class:`ConfigError` naming the field and the file, e.g.
``demo.yaml: team.n_robots: must be >= 2, got 1``.

Rates. The simulation advances at ``sim.dt``; the expensive parts run on integer multiples of it
(``lidar.every_steps``, ``mapping.every_steps``, ``control.every_steps``) so long missions stay well
above real time. Commands are held between control ticks (zero-order hold).
"""

from __future__ import annotations

import importlib.resources
import os
import types
import typing
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path

import numpy as np

from chainscout.core.errors import ConfigError
from chainscout.formation.chain import ChainParams
from chainscout.simulation.faults import FaultEvent, FaultsConfig

SCENARIO_PACKAGE = "chainscout.scenarios"
# the source checkout, when the package runs from one (editable install): its parent holds shared/
_CHECKOUT = Path(__file__).resolve().parents[1]

LOCAL_CONTROLLERS = ("dwa", "dwa-classic", "mpc", "pure-pursuit")
OBSTACLE_SOURCES = ("scan", "truth", "tracked")
DISC_BEHAVIOURS = ("yield", "indifferent")
DISC_PLACEMENTS = ("random", "route")
FOLLOWERS = ("lyapunov", "lqr", "mpc")
LOCALISATIONS = ("ekf", "truth")
FORMATIONS = ("rigid", "trail", "auto")
MAP_KINDS = ("paper-300", "paper-150", "random", "file")
EXPLORATION_MODES = ("goal-known", "goal-unknown")
PLANNERS = ("exploratory", "frontier", "static")
MODELS = ("unicycle", "mecanum")
DYNAMIC_MODES = ("bounce", "waypoints")


def data_dir() -> Path:
    """The shared real-data folder.

    ``$CHAINSCOUT_DATA`` when set; otherwise, by default, ``shared/data`` beside the source
    checkout (when running from one), else ``../shared/data`` or ``shared/data`` from the current
    folder, the first that exists (the checkout's when none does).
    """
    env = os.environ.get("CHAINSCOUT_DATA")
    if env:
        return Path(env)
    candidates = []
    if (_CHECKOUT / "pyproject.toml").is_file():
        candidates.append(_CHECKOUT.parent / "shared" / "data")
    candidates += [Path.cwd().parent / "shared" / "data", Path.cwd() / "shared" / "data"]
    return next((c for c in candidates if c.is_dir()), candidates[0])


def _need(cond: bool, name: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"{name}: {msg}")


def _pos(name: str, v: float, zero_ok: bool = False) -> None:
    ok = np.isfinite(v) and (v >= 0 if zero_ok else v > 0)
    _need(ok, name, f"must be {'>= 0' if zero_ok else '> 0'}, got {v!r}")


def _choice(name: str, v: str, choices) -> None:
    _need(v in choices, name, f"must be one of {', '.join(choices)}; got {v!r}")


def _xy(name: str, v) -> None:
    if v is None:
        return
    _need(len(v) == 2 and all(np.isfinite(c) for c in v), name, f"must be [x, y] in m, got {v!r}")


@dataclass(frozen=True)
class MapConfig:
    """Where the true map comes from.

    Attributes
    ----------
    kind : str
        ``paper-300`` (300x300 cells, 25% blocks), ``paper-150`` (150x150, 45%), ``random``
        (``rows`` x ``cols`` at ``coverage``) or ``file`` (``file`` or ``data_file``).
    rows, cols : int
        Size of a ``random`` map, cells.
    coverage : float
        Obstacle fraction of a ``random`` map, in [0, 0.7].
    resolution : float
        Cell size of generated maps, m/cell.
    seed : int
        Map generator seed (independent of the run seed so one map can host many runs).
    file : str or None
        Map file (ROS ``.yaml`` or MovingAI ``.map``), relative to the scenario file.
    data_file : str or None
        Map file relative to the shared real-data folder (``$CHAINSCOUT_DATA``).
    start, goal : list of float or None
        Start / goal ``[x, y]``, m; required for ``file`` maps, optional overrides otherwise.
    """

    kind: str = "random"
    rows: int = 60
    cols: int = 60
    coverage: float = 0.15
    resolution: float = 0.1
    seed: int = 0
    file: str | None = None
    data_file: str | None = None
    start: tuple[float, float] | None = None
    goal: tuple[float, float] | None = None

    def __post_init__(self):
        _choice("map.kind", self.kind, MAP_KINDS)
        _need(10 <= self.rows <= 2000, "map.rows", f"must be in [10, 2000], got {self.rows}")
        _need(10 <= self.cols <= 2000, "map.cols", f"must be in [10, 2000], got {self.cols}")
        _need(
            0 <= self.coverage <= 0.7, "map.coverage", f"must be in [0, 0.7], got {self.coverage}"
        )
        _pos("map.resolution", self.resolution)
        _need(self.seed >= 0, "map.seed", f"must be >= 0, got {self.seed}")
        _xy("map.start", self.start)
        _xy("map.goal", self.goal)
        if self.kind == "file":
            _need(
                (self.file is None) != (self.data_file is None),
                "map.file",
                "a 'file' map needs exactly one of map.file or map.data_file",
            )
            _need(self.start is not None, "map.start", "a 'file' map needs a start [x, y]")


@dataclass(frozen=True)
class TeamConfig:
    """The robots.

    Attributes
    ----------
    n_robots : int
        Team size (index 0 is the tail, ``n_robots - 1`` the leader); a lone robot (1) needs
        ``chain.deploy: false``.
    model : str
        ``unicycle`` or ``mecanum``.
    radius : float
        Robot disc radius, m.
    v_max : float
        Max forward speed, m/s.
    v_min : float
        Min forward speed, m/s, in ``[-v_max, 0]``: negative lets a robot back away (the
        controllers sample reverse speeds down to it); 0 drives forward only.
    omega_max : float
        Max yaw rate, rad/s.
    vy_max : float
        Max lateral speed, m/s (mecanum only).
    a_max : float
        Max linear acceleration, m/s^2.
    alpha_max : float
        Max yaw acceleration, rad/s^2.
    spacing : float
        Convoy distance d_LV from a robot to its virtual robot behind the one it follows, m.
    safety_margin : float
        Added to the radius to give the body the local controllers protect, m; also the
        clearance a follower-law rollout keeps from teammates.
    passage_margin : float
        Added to ``radius + safety_margin`` for the clearance the set-up demands of passages
        (generated maps, the line-up route, the start-goal passage check), m.
    """

    n_robots: int = 5
    model: str = "unicycle"
    radius: float = 0.15
    v_max: float = 0.6
    v_min: float = 0.0
    omega_max: float = 1.5
    vy_max: float = 0.4
    a_max: float = 1.0
    alpha_max: float = 3.0
    spacing: float = 0.7
    safety_margin: float = 0.03
    passage_margin: float = 0.02

    def __post_init__(self):
        _need(1 <= self.n_robots <= 12, "team.n_robots", f"must be in [1, 12], got {self.n_robots}")
        _choice("team.model", self.model, MODELS)
        for n in ("radius", "v_max", "omega_max", "a_max", "alpha_max", "spacing"):
            _pos(f"team.{n}", getattr(self, n))
        _pos("team.vy_max", self.vy_max, zero_ok=True)
        _need(
            np.isfinite(self.v_min) and -self.v_max <= self.v_min <= 0,
            "team.v_min",
            f"must be in [-team.v_max, 0] = [{-self.v_max}, 0] m/s, got {self.v_min!r}",
        )
        _pos("team.safety_margin", self.safety_margin, zero_ok=True)
        _pos("team.passage_margin", self.passage_margin, zero_ok=True)
        _need(
            self.spacing > 2 * self.radius,
            "team.spacing",
            f"must exceed the robot diameter {2 * self.radius} m, got {self.spacing}",
        )

    def limits(self):
        """The :class:`core.kinematics.KinematicLimits` of one robot."""
        from chainscout.core.kinematics import KinematicLimits

        return KinematicLimits(
            model=self.model,
            v_max=self.v_max,
            v_min=self.v_min,
            vy_max=self.vy_max if self.model == "mecanum" else 0.0,
            omega_max=self.omega_max,
            a_max=self.a_max,
            alpha_max=self.alpha_max,
        )


@dataclass(frozen=True)
class LidarConfig:
    """Each robot's planar LiDAR.

    Attributes
    ----------
    max_range : float
        Range, m.
    fov : float
        Field of view, rad (2 pi = all round).
    beams : int
        Beams per scan.
    noise_std : float
        Range noise standard deviation, m.
    dropout : float
        Probability that a beam returns nothing, in [0, 1).
    every_steps : int
        Scan period in simulation steps (a scan every ``every_steps * dt`` s).
    """

    max_range: float = 4.0
    fov: float = 2 * np.pi
    beams: int = 180
    noise_std: float = 0.01
    dropout: float = 0.0
    every_steps: int = 2

    def __post_init__(self):
        _pos("lidar.max_range", self.max_range)
        _need(
            0 < self.fov <= 2 * np.pi + 1e-9, "lidar.fov", f"must be in (0, 2 pi], got {self.fov}"
        )
        _need(8 <= self.beams <= 4096, "lidar.beams", f"must be in [8, 4096], got {self.beams}")
        _pos("lidar.noise_std", self.noise_std, zero_ok=True)
        _need(0 <= self.dropout < 1, "lidar.dropout", f"must be in [0, 1), got {self.dropout}")
        _need(self.every_steps >= 1, "lidar.every_steps", f"must be >= 1, got {self.every_steps}")


@dataclass(frozen=True)
class MappingConfig:
    """The shared log-odds map.

    Attributes
    ----------
    every_steps : int
        Map update period in steps; scans taken in between are integrated together.
    teammate_margin : float
        Returns within ``team.radius`` plus this of a teammate's position are its body and stay
        out of the map, m.
    """

    every_steps: int = 2
    teammate_margin: float = 0.1

    def __post_init__(self):
        _need(self.every_steps >= 1, "mapping.every_steps", f"must be >= 1, got {self.every_steps}")
        _pos("mapping.teammate_margin", self.teammate_margin, zero_ok=True)


@dataclass(frozen=True)
class DynamicConfig:
    """Moving obstacles (discs).

    Attributes
    ----------
    count : int
        Number of moving discs.
    radius : float
        Disc radius, m.
    speed : float
        Disc speed, m/s.
    mode : str
        ``bounce`` (straight lines, reflected at walls) or ``waypoints``.
    track_match : float
        A confirmed track this close to a true disc counts as tracking it (scoring only), m.
    behaviour : str
        ``yield``: a disc about to come within ``yield_gap`` of a robot turns back (pedestrians
        who do not walk into people); ``indifferent``: discs keep their course and only bounce
        off walls.
    yield_gap : float
        Gap a yielding disc keeps from the robots, m.
    start_distance : float
        Randomly placed discs start at least this far from every robot, m.
    placement : str
        ``random``: anywhere free, 2.5 m or more from the robots; ``route``: on the shortest
        path from start to goal on the true map, at 25-75 % of its length (so every run meets
        them; needs a goal).
    """

    count: int = 0
    radius: float = 0.2
    speed: float = 0.3
    mode: str = "bounce"
    track_match: float = 1.0
    behaviour: str = "yield"
    placement: str = "random"
    yield_gap: float = 0.05
    start_distance: float = 2.5

    def __post_init__(self):
        _need(0 <= self.count <= 50, "dynamic.count", f"must be in [0, 50], got {self.count}")
        _pos("dynamic.radius", self.radius)
        _pos("dynamic.speed", self.speed, zero_ok=True)
        _choice("dynamic.mode", self.mode, DYNAMIC_MODES)
        _pos("dynamic.track_match", self.track_match)
        _choice("dynamic.behaviour", self.behaviour, DISC_BEHAVIOURS)
        _choice("dynamic.placement", self.placement, DISC_PLACEMENTS)
        _pos("dynamic.yield_gap", self.yield_gap, zero_ok=True)
        _pos("dynamic.start_distance", self.start_distance, zero_ok=True)


@dataclass(frozen=True)
class ExplorationConfig:
    """The leader's exploration.

    Attributes
    ----------
    mode : str
        ``goal-known`` (goal position given, map unknown) or ``goal-unknown`` (explore until the
        goal is seen or nothing reachable is left).
    planner : str
        ``exploratory`` (exploratory A*), ``frontier`` (frontier baseline) or ``static`` (one
        shortest path planned on the TRUE map at the start and followed to the goal: the
        omniscient A*-only baseline; needs a goal).
    inflation_margin : float
        Added to the robot radius when the planner inflates the known map, m.
    goal_tolerance : float
        The goal counts as reached within this distance, m.
    local_tolerance : float
        A local goal counts as reached within this distance, m.
    unknown : str
        How the route to a known goal treats unknown cells: ``free`` (optimistic) or
        ``penalised`` (each unknown cell costs ``1 + unknown_cost`` times a known free one).
    unknown_cost : float
        Extra cost of an unknown cell with ``unknown: penalised`` (>= 0).
    recoveries : int
        Among moving obstacles, how often the leader may recover from a planner that finds the
        goal unreachable (or nothing left to explore in ``goal-known`` mode) before the mission
        accepts it: the leader holds for ``recovery_wait``, the occupied cells within
        ``recovery_radius`` of it return to unknown (an obstacle mapped while it stood still,
        e.g. a disc pressed against a wall, may have sealed a passage) and the planner starts
        afresh (>= 0; 0 disables).
    recovery_wait : float
        Time the leader holds before the map is cleared, s (>= 0).
    recovery_radius : float
        Radius around the leader in which the map forgets its occupied cells, m (> 0).
    """

    mode: str = "goal-known"
    planner: str = "exploratory"
    inflation_margin: float = 0.0
    goal_tolerance: float = 0.3
    local_tolerance: float = 0.3
    unknown: str = "free"
    unknown_cost: float = 1.0
    recoveries: int = 3
    recovery_wait: float = 4.0
    recovery_radius: float = 3.0

    def __post_init__(self):
        _choice("exploration.mode", self.mode, EXPLORATION_MODES)
        _choice("exploration.planner", self.planner, PLANNERS)
        _pos("exploration.inflation_margin", self.inflation_margin, zero_ok=True)
        _pos("exploration.goal_tolerance", self.goal_tolerance)
        _pos("exploration.local_tolerance", self.local_tolerance)
        _choice("exploration.unknown", self.unknown, ("free", "penalised"))
        _pos("exploration.unknown_cost", self.unknown_cost, zero_ok=True)
        _int_least("exploration.recoveries", self.recoveries, 0)
        _pos("exploration.recovery_wait", self.recovery_wait, zero_ok=True)
        _pos("exploration.recovery_radius", self.recovery_radius)


def _int_least(name: str, v: int, least: int) -> None:
    _need(v >= least, name, f"must be >= {least}, got {v}")


@dataclass(frozen=True)
class LocalTuning:
    """Mission tuning of a local controller (``control.<controller>``), passed to
    :func:`chainscout.planning.local.make_controller` as keyword overrides; the fields left out
    keep the controller's defaults.

    Attributes
    ----------
    lookahead : float
        Carrot distance along the path, m.
    path_vertex_spacing : float
        The path reaches the controller thinned to about one vertex per this many metres (the
        critics' cost grows with the vertices); 0 keeps every vertex, m. Mission-side: not
        passed to the controller.
    """

    _where: typing.ClassVar[str] = "control"
    # the fields that may be 0 (weights and fractions); every other number must be > 0
    _zero_ok: typing.ClassVar[tuple[str, ...]] = (
        "gamma",
        "intrusion_fraction",
        "path_vertex_spacing",
        "path_gain",
        "obstacle_gain",
    )
    lookahead: float = 0.8
    path_vertex_spacing: float = 0.5

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float):
                _pos(
                    f"{self._where}.{f.name}",
                    v,
                    zero_ok=f.name in self._zero_ok,
                )
            else:
                _int_least(f"{self._where}.{f.name}", v, 1)
        frac = getattr(self, "intrusion_fraction", 0.0)
        _need(frac <= 1, f"{self._where}.intrusion_fraction", f"must be in [0, 1], got {frac}")

    def overrides(self, safety_margin: float) -> dict:
        """Keyword overrides for the controller; ``intrusion_fraction`` (of ``safety_margin``,
        m) becomes its ``max_intrusion``."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out.pop("path_vertex_spacing")
        frac = out.pop("intrusion_fraction", None)
        if frac is not None:
            out["max_intrusion"] = frac * safety_margin
        return out


@dataclass(frozen=True)
class ClassicDWATuning(LocalTuning):
    """``control.dwa_classic``: the classic DWA's mission tuning. The defaults of the sampling
    and the gains are the controller's own, as published (PythonRobotics' cost: heading, speed
    and inverse distance, no path term); E2's ``classic-dwa-tuned`` sets the path term and the
    lower obstacle gain with which it finishes a course.

    Attributes
    ----------
    intrusion_fraction : float
        A robot found inside its safety margin may go at most this fraction of
        ``team.safety_margin`` deeper while it moves on, in [0, 1].
    predict_time : float
        Rollout horizon, s.
    v_resolution : float
        Speed sampling step of the window, m/s.
    omega_resolution : float
        Yaw-rate sampling step of the window, rad/s.
    path_gain : float
        Weight of the distance to the planned path, 1/m (>= 0; 0 is the classic cost).
    obstacle_gain : float
        Weight of the inverse-distance term, m (>= 0).
    """

    _where: typing.ClassVar[str] = "control.dwa_classic"
    intrusion_fraction: float = 0.5
    predict_time: float = 2.0
    v_resolution: float = 0.05
    omega_resolution: float = 0.05
    path_gain: float = 0.0
    obstacle_gain: float = 1.0


@dataclass(frozen=True)
class CostTuning(LocalTuning):
    """The cost shape the NMPC and the improved DWA share in missions; the preferred gap ``mu``
    fits the 0.3-1 m corridors of the 45 % maps (the controllers' default 0.4 m does not).

    Attributes
    ----------
    mu : float
        Preferred clearance of the obstacle cost, m.
    lam : float
        Decay length of the obstacle cost, m.
    gamma : float
        Weight of the obstacle cost (>= 0).
    """

    mu: float = 0.05
    lam: float = 0.08
    gamma: float = 0.3


@dataclass(frozen=True)
class MPCTuning(CostTuning):
    """``control.mpc``: the NMPC's mission tuning (the shared cost shape plus its fallback's
    sampling).

    Attributes
    ----------
    fallback_predict_time : float
        Rollout of the improved DWA the NMPC falls back on and seeds from each step, s. The
        mission DWA's 1.5 s: the sampler runs every step, and at the NMPC's 2 s horizon with the
        DWA's default sampling it took three quarters of a step.
    fallback_n_v, fallback_n_omega : int
        Its speed / yaw-rate samples (the mission DWA's).
    """

    _where: typing.ClassVar[str] = "control.mpc"
    fallback_predict_time: float = 1.5
    fallback_n_v: int = 7
    fallback_n_omega: int = 15


@dataclass(frozen=True)
class DWATuning(CostTuning):
    """``control.dwa``: the improved DWA's mission tuning (the shared cost shape plus its
    sampling).

    Attributes
    ----------
    predict_time : float
        Rollout horizon, s.
    n_v, n_omega : int
        Speed / yaw-rate samples of the window.
    intrusion_fraction : float
        As :class:`ClassicDWATuning`.
    """

    _where: typing.ClassVar[str] = "control.dwa"
    predict_time: float = 1.5
    n_v: int = 7
    n_omega: int = 15
    intrusion_fraction: float = 0.5


@dataclass(frozen=True)
class PursuitTuning(LocalTuning):
    """``control.pursuit``: the pure pursuit of the A*-only baseline. It follows the path's
    polyline itself, so the path keeps every vertex (a thinned path's chords cut corners).

    Attributes
    ----------
    lookahead : float
        Carrot distance along the path, m.
    """

    _where: typing.ClassVar[str] = "control.pursuit"
    lookahead: float = 0.3
    path_vertex_spacing: float = 0.0


_CRITIC_VALUE = (bool, int, float, str)


@dataclass(frozen=True)
class CriticSpec:
    """One entry of ``control.critics``: a critic by name with its weight and parameters.

    Attributes
    ----------
    name : str
        Critic name (resolved by the local controller).
    weight : float
        Its weight in the total cost (>= 0).
    params : tuple of (str, value)
        Its other keys, in the order given (numbers, strings, booleans or lists of them).
    """

    name: str
    weight: float
    params: tuple = ()

    def __post_init__(self):
        _need(bool(self.name), "control.critics.name", "must be a non-empty string")
        _pos("control.critics.weight", self.weight, zero_ok=True)

    @classmethod
    def from_mapping(cls, data, where: str) -> CriticSpec:
        """Build from ``{name: str, weight: float, ...}``; errors name ``where``."""
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: must be a mapping {{name, weight, ...}}, got {data!r}")
        for key in ("name", "weight"):
            if key not in data:
                raise ConfigError(f"{where}.{key}: missing")
        name = _check_type(f"{where}.name", data["name"], str)
        weight = _check_type(f"{where}.weight", data["weight"], float)
        _pos(f"{where}.weight", weight, zero_ok=True)
        params = []
        for k, v in data.items():
            if k in ("name", "weight"):
                continue
            items = v if isinstance(v, list) else [v]
            if not all(isinstance(x, _CRITIC_VALUE) for x in items):
                raise ConfigError(
                    f"{where}.{k}: must be a number, string, boolean or a list of them, got {v!r}"
                )
            params.append((str(k), tuple(v) if isinstance(v, list) else v))
        _need(bool(name), f"{where}.name", "must be a non-empty string")
        return cls(name, weight, tuple(params))

    def as_dict(self) -> dict:
        """``{"name": ..., "weight": ..., **params}`` (lists for sequences)."""
        extra = {k: list(v) if isinstance(v, tuple) else v for k, v in self.params}
        return {"name": self.name, "weight": self.weight, **extra}


@dataclass(frozen=True)
class ControlConfig:
    """Controllers and localisation.

    Attributes
    ----------
    local : str
        Local controller: ``dwa`` (improved), ``dwa-classic``, ``mpc`` or ``pure-pursuit``
        (obstacle-blind, the A*-only baseline).
    follower : str
        Follower law: ``lyapunov``, ``lqr`` or ``mpc``.
    localisation : str
        ``ekf`` (relative poses estimated) or ``truth`` (ablation).
    every_steps : int
        Control period in steps (commands held in between).
    clearance : float
        Clearance a follower-law command must keep over its short rollout to be used as it is,
        m; closer than that the local controller takes over.
    max_gap : float
        A moving robot waits while its moving follower is farther behind than this, m.
    detect_every : int
        Neighbour detections feed the EKF from every this-many-th scan.
    path_window : float
        Length of the planned path (or trail) handed to a local controller, m.
    obstacle_voxel : float
        Obstacle points reach the controllers one per square of this side, m.
    brake_margin : float
        The last check turns a step that would bring a robot closer than ``team.radius`` plus
        this to a perceived obstacle or teammate into a turn on the spot, m.
    goal_tolerance : float
        Largest goal tolerance of the local controllers, m.
    goal_tolerance_cells : float
        Their goal tolerance in cells of the map, so that arriving puts the robot inside its local
        goal's cell (how the planner recognises arrival); the smaller of the two is used.
    reach_time, reach_margin : float
        Obstacles farther than ``team.v_max * reach_time + team.radius + reach_margin`` (s, m)
        cannot matter to a controller and are left out.
    crop_margin : float
        Obstacle points are cropped once per scan to the reach plus this, m, which covers the
        motion until the next scan.
    dwa, dwa_classic, mpc, pursuit : LocalTuning
        Tuning of each local controller (:class:`DWATuning`, :class:`ClassicDWATuning`,
        :class:`MPCTuning`, :class:`PursuitTuning`).
    critics : tuple of CriticSpec or None
        Critics by name for the local controller, passed to it as ``critics`` only when given.
    obstacles : str
        What the local controllers are told of moving discs: ``tracked`` (the default: each
        robot tracks what its own scans show that the known map does not explain,
        :mod:`chainscout.estimation.tracking`, and its controllers get the confirmed tracks as
        moving discs, predicted over time; the returns the tracks explain stay out of the
        static points and the map), ``scan`` (their LiDAR returns, as points like the walls':
        a disc is then judged standing, and passive safety does not cover it) or ``truth`` (the discs' true centres and velocities,
        the ablation of perfect tracking; their returns then also stay out of the map, as
        teammates' do).
    track_sigmas : float
        With ``tracked``, a track's disc is ``dynamic.radius`` plus this many standard
        deviations of its position (the square root of the largest eigenvalue of its position
        covariance): an uncertain track is given a wider berth.
    track_velocity_sigmas : float
        With ``tracked``, a track's disc also grows with the prediction time by this many
        standard deviations of its velocity (the square root of the largest eigenvalue of its
        velocity covariance, m/s), on top of the controllers' own ``disc_growth``: a track
        confirmed a moment ago, whose velocity rests on a few scans, is not trusted to move
        away. 0 turns it off.
    track_bounce_time : float
        With ``tracked``, a track whose disc would reach a wall of the known map within this
        time (s) at its velocity is also given to the controllers as its mirror image in that
        wall (the disc after a bounce, moving away from the wall as the walls reflect it):
        the tracker's constant-velocity estimate lags a bounce by a scan or two, and a disc
        that bounces back towards the robot must not be taken for one moving away. 0 turns it
        off.
    track_return_margin : float
        With ``tracked``, returns within a confirmed track's disc radius plus this of its
        centre are the track's, m (range noise and the centroid offset of a partly seen disc).
    track_static_speed : float
        With ``tracked``, a confirmed track slower than this stands: its returns enter the map
        (a disc-sized pillar seen for the first time is tracked until then), m/s.
    point_memory : bool
        Keep the static returns seen around each robot (a local point map) instead of the
        latest scan's alone, so a disc right at the robot cannot blind it; needs ``truth`` or
        ``tracked`` (static returns are told apart by knowing, or tracking, where the discs
        are).
    last_step_check : bool
        The last one-step check (see ``brake_margin``) runs; ``false`` leaves each robot to
        its controller alone (experiments on the controllers themselves).
    formation : str
        Where a moving follower's virtual robot is: ``rigid`` (Eq. 2, a fixed offset from its
        predecessor, a staggered column, see :func:`~chainscout.formation.virtual.staggered_offsets`),
        ``trail`` (``team.spacing`` back along the predecessor's trail, the column) or ``auto``
        (rigid where the known map leaves room, trail where it does not, see
        :mod:`chainscout.formation.switching`). ``trail`` is the default: on held-out seeds
        ``auto`` has not yet tracked better (docs/results.md, "Formation by Eq. 2").
    formation_angle : float
        Angle of the rigid offsets off the predecessor's backward axis, rad, in ``[0, pi/2]``
        (``d_LV = team.spacing``).
    formation_margin : float
        ``auto``: cells within ``team.radius`` plus this of the rigid virtual robot must be known
        free, m; the corridor from the predecessor to it is ``team.radius`` wide each side.
    formation_hold : float
        ``auto``: room must hold this long before a follower takes the rigid formation, s; it
        falls back to the trail at once when room is lost (room is tested for the predecessor
        now and ``formation_blend`` s ahead).
    formation_blend : float
        ``auto``: time the virtual robot takes to move between the trail and the rigid place, s.
    """

    local: str = "dwa"
    follower: str = "lyapunov"
    localisation: str = "ekf"
    every_steps: int = 1
    clearance: float = 0.08
    max_gap: float = 1.5
    detect_every: int = 1
    path_window: float = 2.5
    obstacle_voxel: float = 0.05
    brake_margin: float = 0.03
    goal_tolerance: float = 0.15
    goal_tolerance_cells: float = 0.35
    reach_time: float = 1.5
    reach_margin: float = 0.3
    crop_margin: float = 0.5
    dwa: DWATuning = field(default_factory=DWATuning)
    dwa_classic: ClassicDWATuning = field(default_factory=ClassicDWATuning)
    mpc: MPCTuning = field(default_factory=MPCTuning)
    pursuit: PursuitTuning = field(default_factory=PursuitTuning)
    critics: tuple[CriticSpec, ...] | None = None
    obstacles: str = "tracked"
    track_sigmas: float = 2.0
    track_velocity_sigmas: float = 0.0
    track_bounce_time: float = 2.0
    track_return_margin: float = 0.1
    track_static_speed: float = 0.05
    point_memory: bool = False
    last_step_check: bool = True
    formation: str = "trail"
    formation_angle: float = 0.35
    formation_margin: float = 0.1
    formation_hold: float = 2.0
    formation_blend: float = 1.0

    def __post_init__(self):
        _choice("control.local", self.local, LOCAL_CONTROLLERS)
        _choice("control.formation", self.formation, FORMATIONS)
        _need(
            np.isfinite(self.formation_angle) and 0 <= self.formation_angle <= np.pi / 2,
            "control.formation_angle",
            f"must be in [0, pi/2] rad, got {self.formation_angle!r}",
        )
        _pos("control.formation_margin", self.formation_margin, zero_ok=True)
        _pos("control.formation_hold", self.formation_hold, zero_ok=True)
        _pos("control.formation_blend", self.formation_blend, zero_ok=True)
        _choice("control.follower", self.follower, FOLLOWERS)
        _choice("control.localisation", self.localisation, LOCALISATIONS)
        _need(self.every_steps >= 1, "control.every_steps", f"must be >= 1, got {self.every_steps}")
        _pos("control.clearance", self.clearance, zero_ok=True)
        _pos("control.max_gap", self.max_gap)
        _need(
            self.detect_every >= 1, "control.detect_every", f"must be >= 1, got {self.detect_every}"
        )
        for n in ("path_window", "obstacle_voxel", "goal_tolerance", "goal_tolerance_cells"):
            _pos(f"control.{n}", getattr(self, n))
        for n in ("brake_margin", "reach_time", "reach_margin", "crop_margin"):
            _pos(f"control.{n}", getattr(self, n), zero_ok=True)
        _need(
            self.critics is None or len(self.critics) > 0,
            "control.critics",
            "must list at least one critic (leave it out for the controller's own)",
        )
        if self.critics is not None:
            _need(
                self.local != "pure-pursuit",
                "control.critics",
                "the pure pursuit scores nothing and takes no critics",
            )
            from chainscout.planning.local.critics import build_critics

            # the names, fields and weights are checked against the critic registry now, not
            # when a mission first builds its controllers
            try:
                build_critics([spec.as_dict() for spec in self.critics])
            except ConfigError as e:
                raise ConfigError(f"control.critics: {e}") from None
        _choice("control.obstacles", self.obstacles, OBSTACLE_SOURCES)
        _pos("control.track_sigmas", self.track_sigmas, zero_ok=True)
        _pos("control.track_velocity_sigmas", self.track_velocity_sigmas, zero_ok=True)
        _pos("control.track_bounce_time", self.track_bounce_time, zero_ok=True)
        _pos("control.track_return_margin", self.track_return_margin, zero_ok=True)
        _pos("control.track_static_speed", self.track_static_speed, zero_ok=True)
        _need(
            not self.point_memory or self.obstacles in ("truth", "tracked"),
            "control.point_memory",
            "needs control.obstacles: truth or tracked (static returns are told apart by where "
            "the discs are)",
        )

    def tuning(self, name: str | None = None) -> LocalTuning:
        """The tuning section of local controller ``name`` (default ``local``)."""
        name = self.local if name is None else name
        _choice("control.local", name, LOCAL_CONTROLLERS)
        return {
            "dwa": self.dwa,
            "dwa-classic": self.dwa_classic,
            "mpc": self.mpc,
            "pure-pursuit": self.pursuit,
        }[name]


@dataclass(frozen=True)
class FollowConfig:
    """Convoy following: the trails and the follower law's safety check.

    Attributes
    ----------
    rollout_steps : int
        Steps (of ``sim.dt``) of the rollout a follower-law command must keep clear.
    trail_spacing : float
        Distance between the breadcrumbs of a robot's trail, m.
    trail_keep : int
        Breadcrumbs kept per follower.
    tolerance : float
        A follower this close to its virtual robot counts as in place, m.
    trail_lookahead : float
        Carrot distance when a robot pursues a trail or path directly, m.
    """

    rollout_steps: int = 8
    trail_spacing: float = 0.1
    trail_keep: int = 400
    tolerance: float = 0.15
    trail_lookahead: float = 0.3

    def __post_init__(self):
        _int_least("follow.rollout_steps", self.rollout_steps, 1)
        _int_least("follow.trail_keep", self.trail_keep, 2)
        _pos("follow.trail_spacing", self.trail_spacing)
        _pos("follow.tolerance", self.tolerance, zero_ok=True)
        _pos("follow.trail_lookahead", self.trail_lookahead)


@dataclass(frozen=True)
class EvasionConfig:
    """Evasion of a disc that comes head-on in a passage too narrow to pass it: the moving
    robot retreats to the nearest pocket off the disc's way on the known map
    (:func:`chainscout.planning.evasion.find_pocket`), waits there until the disc has gone by,
    then resumes its route.

    Attributes
    ----------
    enabled : bool
        Evade at all.
    trigger_time : float
        A disc closing on the robot counts as a threat when it would come within its band of
        the robot within this time, s.
    margin : float
        Gap kept from walls and from the disc's swept band, m.
    time_margin : float
        The pocket must be reached this long before the disc, s.
    max_distance : float
        Farthest pocket looked for, m of path.
    max_time : float
        An evasion gives up (the route is resumed) after this long, s.
    """

    enabled: bool = True
    trigger_time: float = 8.0
    margin: float = 0.05
    time_margin: float = 1.0
    max_distance: float = 6.0
    max_time: float = 40.0

    def __post_init__(self):
        for n in ("trigger_time", "max_distance", "max_time"):
            _pos(f"evasion.{n}", getattr(self, n))
        _pos("evasion.margin", self.margin, zero_ok=True)
        _pos("evasion.time_margin", self.time_margin, zero_ok=True)


@dataclass(frozen=True)
class DetourConfig:
    """A detour around a moving obstacle that blocks the leader's route (the paper's change of
    channel, section 3.1.2): when the leader's remaining route to a known goal has not shortened
    by ``min_progress`` for ``block_time`` while a tracked disc stands on the route ahead, the
    cells around the disc are held blocked for the planner, which then routes around them
    (:mod:`chainscout.simulation.mission.detour`). A detour is only taken when such a route
    exists and is at most ``max_extra`` longer than the blocked one; otherwise the leader keeps
    waiting and asks again after another ``block_time``.

    Off by default: on E2's maps the discs that block a route for good mostly sit in dead ends
    or where the way round is long, and detours cost more goals than they won (docs/results.md).

    Attributes
    ----------
    enabled : bool
        Take detours at all (default False).
    block_time : float
        How long the route may not shorten before the leader counts as blocked, s.
    min_progress : float
        Shortening of the remaining route that counts as progress, m.
    look_ahead : float
        A disc blocks when it lies within its band of the next ``look_ahead`` m of the route, m.
    margin : float
        The zone held blocked is the disc's tracked radius plus this (the planner inflates it
        by the robot radius like any obstacle), m.
    max_extra : float
        Longest detour accepted, m more than the remaining route.
    max_radius : float
        Widest tracked disc (its radius as the controllers see it) that may stand for a
        blocker, m: a wider one is too uncertain to place a zone on.
    hold_time : float
        Shortest time the zone is held, s; it is held at least as long as the detour takes at
        half the top speed.
    """

    enabled: bool = False
    block_time: float = 30.0
    min_progress: float = 1.0
    look_ahead: float = 3.0
    margin: float = 0.25
    max_extra: float = 15.0
    max_radius: float = 0.5
    hold_time: float = 60.0

    def __post_init__(self):
        names = ("block_time", "min_progress", "look_ahead", "max_extra", "max_radius", "hold_time")
        for n in names:
            _pos(f"detour.{n}", getattr(self, n))
        _pos("detour.margin", self.margin, zero_ok=True)


@dataclass(frozen=True)
class SimConfig:
    """Time and seeding.

    Attributes
    ----------
    dt : float
        Fixed step, s.
    max_time : float
        Time limit, s (status ``timeout`` when hit).
    seed : int
        Run seed; one Generator is made from it and spawned per component.
    settle_time : float
        After the leader stops, time the remaining followers get to close up before they
        stop, s.
    stall_time : float
        When no moving robot has got ``stall_distance`` away from where it stood this long ago,
        the convoy is deadlocked: its rearmost mover stops and becomes a monitor, s.
    stall_distance : float
        Displacement that counts as progress, m.
    odometry_noise : list of float
        Wheel-odometry noise fed to the relative EKFs: relative std of the speed, std of the yaw
        rate (rad/s).
    survey_sigma : list of float
        Std of the surveyed start pose of the tail (robot 0), the chain's world anchor, from
        which the tail dead-reckons: position (m), heading (rad).
    contact_window : float
        A contact with a disc or a teammate counts as ``active`` when the robot closed on it
        during this long before the contact began, s (see
        :func:`~chainscout.simulation.mission.physics.classify_contact`).
    contact_speed : float
        Speed towards the obstacle above which the robot counts as closing on it, m/s; also
        the speed below which a robot counts as standing for the time to collision.
    """

    dt: float = 0.1
    max_time: float = 120.0
    seed: int = 0
    settle_time: float = 3.0
    stall_time: float = 15.0
    stall_distance: float = 0.2
    odometry_noise: tuple[float, float] = (0.02, 0.01)
    survey_sigma: tuple[float, float] = (0.01, 0.005)
    contact_window: float = 0.3
    contact_speed: float = 0.02

    def __post_init__(self):
        _need(0 < self.dt <= 1.0, "sim.dt", f"must be in (0, 1] s, got {self.dt}")
        _pos("sim.max_time", self.max_time)
        _need(self.seed >= 0, "sim.seed", f"must be >= 0, got {self.seed}")
        _pos("sim.settle_time", self.settle_time, zero_ok=True)
        _pos("sim.stall_time", self.stall_time)
        _pos("sim.stall_distance", self.stall_distance)
        for i, v in enumerate(self.odometry_noise):
            _pos(f"sim.odometry_noise[{i}]", v, zero_ok=True)
        for i, v in enumerate(self.survey_sigma):
            _pos(f"sim.survey_sigma[{i}]", v)
        _pos("sim.contact_window", self.contact_window, zero_ok=True)
        _pos("sim.contact_speed", self.contact_speed, zero_ok=True)


@dataclass(frozen=True)
class OutputConfig:
    """Rendering.

    Attributes
    ----------
    animation : bool
        Write ``animation.gif``.
    frame_every_steps : int
        Record a GIF frame every this many steps.
    max_frames : int
        Cap on GIF frames; recorded frames are sub-sampled evenly to fit.
    frame_size : int
        Longest side of the GIF's map panel, about, px; its shortest side is at least 480 px
        (the frame adds a clock bar and a legend).
    fps : float
        GIF frame rate, frames/s.
    """

    animation: bool = True
    frame_every_steps: int = 5
    max_frames: int = 120
    frame_size: int = 560
    fps: float = 10.0

    def __post_init__(self):
        _need(
            self.frame_every_steps >= 1,
            "output.frame_every_steps",
            f"must be >= 1, got {self.frame_every_steps}",
        )
        _need(self.max_frames >= 2, "output.max_frames", f"must be >= 2, got {self.max_frames}")
        _need(
            480 <= self.frame_size <= 2000,
            "output.frame_size",
            f"must be in [480, 2000] px, got {self.frame_size}",
        )
        _pos("output.fps", self.fps)


@dataclass(frozen=True)
class Scenario:
    """A whole mission description (see the module docstring)."""

    name: str = "custom"
    description: str = ""
    map: MapConfig = field(default_factory=MapConfig)
    team: TeamConfig = field(default_factory=TeamConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    dynamic: DynamicConfig = field(default_factory=DynamicConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    follow: FollowConfig = field(default_factory=FollowConfig)
    evasion: EvasionConfig = field(default_factory=EvasionConfig)
    detour: DetourConfig = field(default_factory=DetourConfig)
    chain: ChainParams = field(default_factory=ChainParams)
    sim: SimConfig = field(default_factory=SimConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    source: str | None = field(default=None, compare=False)
    """The file the scenario was read from (for relative paths and messages)."""

    def __post_init__(self):
        # checks that join sections
        _need(
            self.team.n_robots >= 2 or not self.chain.deploy,
            "team.n_robots",
            "a lone robot cannot deploy a chain: set chain.deploy: false",
        )
        needs_goal = self.exploration.planner == "static" or (
            self.dynamic.count > 0 and self.dynamic.placement == "route"
        )
        _need(
            not needs_goal or self.exploration.mode == "goal-known",
            "exploration.mode",
            "a static plan and discs placed on the route need a known goal (goal-known)",
        )
        self.faults.check_robots(self.team.n_robots)

    def with_overrides(self, **sections) -> Scenario:
        """A copy with fields of sections replaced: ``s.with_overrides(sim={"seed": 3})``."""
        new = {}
        for sec, values in sections.items():
            if sec not in _SECTIONS:
                raise ConfigError(f"{sec}: unknown section (known: {', '.join(_SECTIONS)})")
            if not values:
                continue
            merged = _merge(_asdict(getattr(self, sec)), values)
            new[sec] = _build(type(getattr(self, sec)), merged, sec)
        return replace(self, **new)

    def to_dict(self) -> dict:
        """Plain nested dict (YAML/JSON-friendly)."""
        return {
            "name": self.name,
            "description": self.description,
            **{f.name: _asdict(getattr(self, f.name)) for f in fields(self) if _is_section(f)},
        }


def _is_section(f) -> bool:
    return f.name not in ("name", "description", "source")


def _asdict(obj) -> dict:
    return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}


def _plain(v):
    """A field value as YAML/JSON-friendly data: nested sections as dicts, tuples as lists."""
    if isinstance(v, (CriticSpec, FaultEvent)):
        return v.as_dict()
    if is_dataclass(v):
        return _asdict(v)
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def _merge(base: dict, over: dict) -> dict:
    """``base`` updated by ``over``, nested mappings merged key by key (a nested section given in
    part keeps its other fields)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


_SECTIONS = {f.name: f for f in fields(Scenario) if _is_section(f)}


def _section_types() -> dict[str, type]:
    hints = typing.get_type_hints(Scenario)
    return {name: hints[name] for name in _SECTIONS}


def _check_type(name: str, value, hint):
    """Convert ``value`` to ``hint`` or raise a ConfigError naming ``name``."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _check_type(name, value, inner[0])
    if hint is CriticSpec:
        return value if isinstance(value, CriticSpec) else CriticSpec.from_mapping(value, name)
    if hint is FaultEvent:
        return value if isinstance(value, FaultEvent) else FaultEvent.from_mapping(value, name)
    if isinstance(hint, type) and is_dataclass(hint):
        return value if isinstance(value, hint) else _build(hint, value, name)
    if origin is tuple and typing.get_args(hint)[1:] == (Ellipsis,):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name}: must be a list, got {value!r}")
        item = typing.get_args(hint)[0]
        return tuple(_check_type(f"{name}[{i}]", v, item) for i, v in enumerate(value))
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ConfigError(f"{name}: must be a list of {len(args)} numbers, got {value!r}")
        return tuple(
            _check_type(f"{name}[{i}]", v, a)
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name}: must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: must be a string, got {value!r}")
        return value
    raise ConfigError(f"{name}: unsupported field type {hint!r}")


def _build(cls, data, section: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{section}: must be a mapping of fields, got {data!r}")
    hints = typing.get_type_hints(cls)
    known = {f.name for f in fields(cls)}
    for key in data:
        if key not in known:
            raise ConfigError(f"{section}.{key}: unknown key (known: {', '.join(sorted(known))})")
    kwargs = {k: _check_type(f"{section}.{k}", v, hints[k]) for k, v in data.items()}
    return cls(**kwargs)


def scenario_from_dict(data, source: str | None = None) -> Scenario:
    """Build a :class:`Scenario` from a nested dict; errors name the field (and ``source``)."""
    try:
        if not isinstance(data, dict):
            raise ConfigError(
                f"the file must hold a mapping of sections, got {type(data).__name__}"
            )
        kwargs = {}
        types_ = _section_types()
        for key, value in data.items():
            if key in ("name", "description"):
                kwargs[key] = _check_type(key, value, str)
            elif key in _SECTIONS:
                if key == "faults" and isinstance(value, list):
                    value = {"events": value}  # a bare list of events
                kwargs[key] = _build(types_[key], value if value is not None else {}, key)
            else:
                allowed = ", ".join(["name", "description", *_SECTIONS])
                raise ConfigError(f"{key}: unknown key (known: {allowed})")
        return Scenario(**kwargs, source=source)
    except ConfigError as e:
        if source is None:
            raise
        raise ConfigError(f"{source}: {e}") from None
    except (TypeError, ValueError) as e:  # a parameter class below raised a plain ValueError
        raise ConfigError(f"{source or 'scenario'}: {e}") from None


def load_scenario(path) -> Scenario:
    """Read and validate a scenario YAML file.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ConfigError
        Malformed YAML, unknown key, wrong type or value out of range (message names field and file).
    """
    import yaml

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"scenario file not found: {p}")
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise ConfigError(f"{p}:{line}: not UTF-8 text (byte {raw[e.start]:#04x})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not valid YAML: {' '.join(str(e).split())}") from None
    if data is None:
        data = {}
    sc = scenario_from_dict(data, source=str(p))
    if "name" not in data:
        sc = replace(sc, name=p.stem)
    return sc


def builtin_scenarios() -> dict[str, Path]:
    """Built-in scenario names -> their YAML files (package data of :mod:`chainscout.scenarios`)."""
    root = importlib.resources.files(SCENARIO_PACKAGE)
    found = sorted((e.name, e) for e in root.iterdir() if e.name.endswith(".yaml"))
    return {name[: -len(".yaml")]: Path(str(entry)) for name, entry in found}


def resolve_scenario(name_or_path) -> Scenario:
    """Load a built-in scenario by name (``demo``) or a YAML file by path."""
    s = str(name_or_path)
    builtins = builtin_scenarios()
    if s in builtins and not Path(s).is_file():
        return load_scenario(builtins[s])
    p = Path(s)
    if p.is_file():
        return load_scenario(p)
    raise FileNotFoundError(
        f"{s}: no such scenario file or built-in (built-ins: {', '.join(builtins) or 'none'})"
    )


def map_file_path(sc: Scenario) -> Path:
    """Absolute path of a ``file`` map, checked to exist (ConfigError naming field and file)."""
    m = sc.map
    where = f"{sc.source}: " if sc.source else ""
    if m.data_file is not None:
        p = data_dir() / m.data_file
        if not p.is_file():
            raise ConfigError(
                f"{where}map.data_file: real map not found at {p}; this scenario needs the shared "
                "data folder (set CHAINSCOUT_DATA to its location)"
            )
        return p
    base = Path(sc.source).parent if sc.source else Path.cwd()
    p = (base / m.file).resolve()
    if not p.is_file():
        raise ConfigError(f"{where}map.file: map file not found: {p}")
    return p


__all__ = [
    "ChainParams",
    "ClassicDWATuning",
    "CostTuning",
    "ControlConfig",
    "CriticSpec",
    "DWATuning",
    "DynamicConfig",
    "EvasionConfig",
    "DetourConfig",
    "ExplorationConfig",
    "FollowConfig",
    "LocalTuning",
    "MPCTuning",
    "LidarConfig",
    "MapConfig",
    "MappingConfig",
    "OutputConfig",
    "Scenario",
    "SimConfig",
    "TeamConfig",
    "builtin_scenarios",
    "data_dir",
    "load_scenario",
    "map_file_path",
    "resolve_scenario",
    "scenario_from_dict",
]
