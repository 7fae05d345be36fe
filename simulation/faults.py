"""Fault injection: the ``faults:`` section of a scenario, its events and their expansion.

A scenario may list fault events, each on one robot (or, for ``link-loss``, a pair) over an
interval ``[start, end)`` of mission time (s):

``robot-loss``
    The robot stops dead and goes silent: nothing it detects or reports reaches a teammate and no
    teammate's detection of it is used. It still blocks the way and the LiDARs still see it.
    ``once_monitor: true`` delays the loss until the robot stands as a monitor (from ``start``
    on), so a sweep can lose a monitor whatever the deployment times of the seed. A robot whose
    loss ends comes back where it stopped, out of the chain.
``link-loss``
    No detections or shared data (odometry, reported detections) between the two robots.
``lidar-dropout``
    The robot's scans lose bursts of beams (``missing``, fraction of the beams), carry NaN and
    +inf ranges (``nan_inf``, fraction) and spurious no-returns at the maximum range
    (``spurious``, fraction).
``odometry-slip``
    The robot's wheel odometry reads ``scale`` times its speeds plus ``bias_v`` (m/s) and
    ``bias_omega`` (rad/s).
``solver-failure``
    The robot's NMPC (``solver``: ``local``, ``follower`` or ``both``) reports failure at every
    solve; a controller that solves nothing has its command treated as a failed solve.
``stall``
    The robot's commands are ignored: its wheels are stuck and it does not move.

The shorthand ``kind`` (``none``, a kind or ``all``) with ``at`` (s) and ``robot`` expands to the
events of :data:`SHORTHAND` (see :meth:`FaultsConfig.expanded`), so a sweep can vary the kind
with ``--vary faults.kind=...``. How the team notices and handles each fault is set by the
section's other fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from chainscout.core.errors import ConfigError

ROBOT_LOSS = "robot-loss"
LINK_LOSS = "link-loss"
LIDAR_DROPOUT = "lidar-dropout"
ODOMETRY_SLIP = "odometry-slip"
SOLVER_FAILURE = "solver-failure"
STALL = "stall"

KINDS = (ROBOT_LOSS, LINK_LOSS, LIDAR_DROPOUT, ODOMETRY_SLIP, SOLVER_FAILURE, STALL)
SHORTHAND_KINDS = ("none", *KINDS, "all")
SOLVERS = ("local", "follower", "both")

PARAMS = {
    ROBOT_LOSS: ("once_monitor",),
    LINK_LOSS: (),
    LIDAR_DROPOUT: ("missing", "nan_inf", "spurious", "bursts"),
    ODOMETRY_SLIP: ("scale", "bias_v", "bias_omega"),
    SOLVER_FAILURE: ("solver",),
    STALL: (),
}
"""Kind-specific parameters of each fault kind (any other key is an error)."""

_COMMON = ("kind", "robots", "start", "end")


def _need(cond: bool, name: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"{name}: {msg}")


def _fraction(name: str, v: float) -> None:
    _need(math.isfinite(v) and 0.0 <= v <= 1.0, name, f"must be in [0, 1], got {v!r}")


@dataclass(frozen=True)
class FaultEvent:
    """One fault on one robot (or a pair) over ``[start, end)``.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    robots : tuple of int
        The robot (``link-loss``: the two robots of the link), 0 = tail.
    start, end : float
        Interval of mission time, s (``end`` may be ``.inf``: for good).
    once_monitor : bool
        ``robot-loss``: the loss begins at the first time >= ``start`` at which the robot is a
        monitor.
    missing, nan_inf, spurious : float
        ``lidar-dropout``: fractions of the beams of each scan missing (in ``bursts`` bursts of
        neighbouring beams), reported as NaN or +inf (half each), and turned into spurious
        no-returns at the maximum range.
    bursts : int
        ``lidar-dropout``: bursts the missing beams come in per scan.
    scale : float
        ``odometry-slip``: factor on the measured linear and angular speeds.
    bias_v, bias_omega : float
        ``odometry-slip``: added to the measured speeds, m/s and rad/s.
    solver : str
        ``solver-failure``: ``local``, ``follower`` or ``both`` controllers fail.
    """

    kind: str
    robots: tuple[int, ...]
    start: float
    end: float = math.inf
    once_monitor: bool = False
    missing: float = 0.3
    nan_inf: float = 0.01
    spurious: float = 0.01
    bursts: int = 3
    scale: float = 0.8
    bias_v: float = 0.0
    bias_omega: float = 0.05
    solver: str = "both"

    def __post_init__(self):
        self.check("faults.events")

    def check(self, where: str) -> None:
        """Validate; errors name ``where`` (e.g. ``faults.events[2]``)."""
        _need(
            self.kind in KINDS,
            f"{where}.kind",
            f"must be one of {', '.join(KINDS)}; got {self.kind!r}",
        )
        want = 2 if self.kind == LINK_LOSS else 1
        r = self.robots
        _need(
            len(r) == want and all(isinstance(x, int) and x >= 0 for x in r),
            f"{where}.robots",
            f"{self.kind} takes {want} robot id{'s' if want > 1 else ''} >= 0, got {list(r)!r}",
        )
        if want == 2:
            _need(r[0] != r[1], f"{where}.robots", f"a link joins two robots, got {list(r)!r}")
        _need(
            math.isfinite(self.start) and self.start >= 0,
            f"{where}.start",
            f"must be >= 0 s, got {self.start!r}",
        )
        _need(
            not math.isnan(self.end) and self.end > self.start,
            f"{where}.end",
            f"must be after start ({self.start} s), got {self.end!r}",
        )
        for name in ("missing", "nan_inf", "spurious"):
            _fraction(f"{where}.{name}", getattr(self, name))
        _need(
            self.missing + self.nan_inf + self.spurious <= 1.0,
            f"{where}.missing",
            "missing + nan_inf + spurious must be <= 1",
        )
        _need(self.bursts >= 1, f"{where}.bursts", f"must be >= 1, got {self.bursts!r}")
        _need(
            math.isfinite(self.scale) and self.scale >= 0,
            f"{where}.scale",
            f"must be >= 0, got {self.scale!r}",
        )
        for name in ("bias_v", "bias_omega"):
            v = getattr(self, name)
            _need(math.isfinite(v), f"{where}.{name}", f"must be a finite number, got {v!r}")
        _need(
            self.solver in SOLVERS,
            f"{where}.solver",
            f"must be one of {', '.join(SOLVERS)}; got {self.solver!r}",
        )

    def active(self, t: float) -> bool:
        """True while ``start <= t < end`` (``robot-loss`` with ``once_monitor``: see the
        mission, which decides when the loss begins)."""
        return self.start <= t < self.end

    @classmethod
    def from_mapping(cls, data, where: str) -> FaultEvent:
        """Build from a YAML mapping; a key that is not common nor a parameter of the event's
        kind is an error naming ``where``."""
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: must be a mapping {{kind, robots, start, end, ...}}")
        for key in ("kind", "robots", "start"):
            if key not in data:
                raise ConfigError(f"{where}.{key}: missing")
        kind = data["kind"]
        if kind not in KINDS:
            raise ConfigError(f"{where}.kind: must be one of {', '.join(KINDS)}; got {kind!r}")
        allowed = (*_COMMON, *PARAMS[kind])
        for key in data:
            if key not in allowed:
                raise ConfigError(
                    f"{where}.{key}: unknown key for {kind} (known: {', '.join(allowed)})"
                )
        hints = {f.name: f.type for f in fields(cls)}
        kw = {}
        for key, v in data.items():
            name = f"{where}.{key}"
            if key == "robots":
                v = [v] if isinstance(v, int) and not isinstance(v, bool) else v
                if not isinstance(v, (list, tuple)) or not all(
                    isinstance(x, int) and not isinstance(x, bool) for x in v
                ):
                    raise ConfigError(f"{name}: must be a robot id or a list of ids, got {v!r}")
                kw[key] = tuple(int(x) for x in v)
            else:
                kw[key] = _scalar(name, v, hints[key])
        try:
            return cls(**kw)
        except ConfigError as e:
            raise ConfigError(str(e).replace("faults.events", where, 1)) from None

    def as_dict(self) -> dict:
        """The YAML form: the common keys and the kind's own parameters."""
        out = {"kind": self.kind, "robots": list(self.robots), "start": self.start, "end": self.end}
        out.update({k: getattr(self, k) for k in PARAMS[self.kind]})
        return out


def _scalar(name: str, v, hint: str):
    if hint == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{name}: must be true or false, got {v!r}")
        return v
    if hint == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{name}: must be an integer, got {v!r}")
        return v
    if hint == "float":
        if isinstance(v, str) and v.strip().lower() in (".inf", "inf", "infinity"):
            return math.inf
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{name}: must be a number, got {v!r}")
        return float(v)
    if not isinstance(v, str):
        raise ConfigError(f"{name}: must be a string, got {v!r}")
    return v


SHORTHAND = {
    ROBOT_LOSS: {"duration": math.inf, "robots": 1, "once_monitor": True},
    LINK_LOSS: {"duration": 10.0, "robots": 2},
    LIDAR_DROPOUT: {"duration": 30.0, "robots": 1, "missing": 0.3, "nan_inf": 0.01},
    ODOMETRY_SLIP: {"duration": 20.0, "robots": 1, "scale": 0.8, "bias_omega": 0.05},
    SOLVER_FAILURE: {"duration": 5.0, "robots": 1},
    STALL: {"duration": 10.0, "robots": 1},
}
"""What ``faults.kind`` expands to: the event's duration (s) from ``faults.at``, on
``faults.robot`` (``link-loss``: the link from ``faults.robot`` to ``faults.robot + 1``), with the
listed parameters (the others at their :class:`FaultEvent` defaults). ``robot-loss`` is for good
and waits for the robot to stand as a monitor; ``lidar-dropout`` drops 30 % of the beams and turns
1 % into NaN/inf (and 1 % into spurious no-returns)."""


@dataclass(frozen=True)
class FaultsConfig:
    """``faults``: injected faults and how the team notices them.

    Attributes
    ----------
    events : tuple of FaultEvent
        Fault events (see the module docstring); a YAML list given as the whole section is
        read as this.
    kind : str
        Shorthand: ``none``, one of :data:`KINDS` or ``all``, expanded from ``at`` on ``robot``
        (:data:`SHORTHAND`) and added to ``events``.
    at : float
        Shorthand start time, s.
    robot : int
        Shorthand robot (0 = tail).
    lost_window : float
        A robot is noticed lost when no chain neighbour has detected it or heard a report
        from it for this long, s (several detection rounds: one missed detection is noise).
    stale_after : float
        A relative estimate is stale when its filter has gone this long without an accepted
        update while it was being predicted, s ...
    stale_trace : float
        ... or when the trace of its position covariance exceeds this, m^2.
    suspect_window : float
        A LiDAR that returned a NaN or inf range is suspect for this long, s: its no-returns
        are then not used to clear space.
    repair_timeout : float
        A chain repair not done after this long is given up, s.
    backlog : float
        Longest cut of a link over which each robot keeps the odometry it could not share, s:
        when the link returns within it, the odometry is sent and the follower's filter is
        predicted again over the cut from where it stood when the link went. ``0``: nothing is
        kept and the filter waits for a mutual detection to restart.
    """

    events: tuple[FaultEvent, ...] = ()
    kind: str = "none"
    at: float = 20.0
    robot: int = 1
    lost_window: float = 3.0
    stale_after: float = 2.0
    stale_trace: float = 0.08
    suspect_window: float = 5.0
    repair_timeout: float = 90.0
    backlog: float = 30.0

    def __post_init__(self):
        _need(
            self.kind in SHORTHAND_KINDS,
            "faults.kind",
            f"must be one of {', '.join(SHORTHAND_KINDS)}; got {self.kind!r}",
        )
        _need(
            math.isfinite(self.at) and self.at >= 0, "faults.at", f"must be >= 0 s, got {self.at}"
        )
        _need(self.robot >= 0, "faults.robot", f"must be >= 0, got {self.robot}")
        for name in (
            "lost_window",
            "stale_after",
            "stale_trace",
            "suspect_window",
            "repair_timeout",
        ):
            v = getattr(self, name)
            _need(math.isfinite(v) and v > 0, f"faults.{name}", f"must be > 0, got {v!r}")
        _need(
            math.isfinite(self.backlog) and self.backlog >= 0,
            "faults.backlog",
            f"must be >= 0 s, got {self.backlog!r}",
        )
        for i, ev in enumerate(self.events):
            ev.check(f"faults.events[{i}]")

    @property
    def enabled(self) -> bool:
        """Whether any fault is configured."""
        return bool(self.expanded())

    def expanded(self) -> tuple[FaultEvent, ...]:
        """``events`` plus what the shorthand ``kind`` stands for (:data:`SHORTHAND`)."""
        kinds = () if self.kind == "none" else KINDS if self.kind == "all" else (self.kind,)
        out = list(self.events)
        for k in kinds:
            spec = dict(SHORTHAND[k])
            dur = spec.pop("duration")
            n = spec.pop("robots")
            robots = tuple(self.robot + j for j in range(n))
            out.append(FaultEvent(k, robots, self.at, self.at + dur, **spec))
        return tuple(out)

    def check_robots(self, n_robots: int) -> None:
        """Every event names robots of a team of ``n_robots``."""
        for i, ev in enumerate(self.events):
            bad = [r for r in ev.robots if r >= n_robots]
            if bad:
                raise ConfigError(
                    f"faults.events[{i}].robots: robot {bad[0]} is not in the team "
                    f"(ids 0..{n_robots - 1})"
                )
        if self.kind != "none":
            top = self.robot + (1 if self.kind in (LINK_LOSS, "all") else 0)
            _need(
                top < n_robots,
                "faults.robot",
                f"robot {top} is not in the team (ids 0..{n_robots - 1})",
            )


def stale(age_s: float, trace_xy: float, cfg: FaultsConfig) -> bool:
    """The staleness rule: ``age_s`` (s since the last accepted update while predicted) above
    ``cfg.stale_after`` or ``trace_xy`` (m^2) above ``cfg.stale_trace``."""
    return age_s > cfg.stale_after or trace_xy > cfg.stale_trace


__all__ = [
    "KINDS",
    "PARAMS",
    "SHORTHAND",
    "SHORTHAND_KINDS",
    "FaultEvent",
    "FaultsConfig",
    "stale",
]
