"""Typed errors. Algorithms raise these; the CLI turns them into one line and exit code 2."""

from __future__ import annotations


class ChainscoutError(Exception):
    """Base class of every error the project raises on purpose."""


class PlanningError(ChainscoutError):
    """A planner could not answer the query."""


class StartOccupied(PlanningError):
    """The start cell is occupied (or unknown under a blocking policy)."""


class GoalOccupied(PlanningError):
    """The goal cell is occupied (or unknown under a blocking policy)."""


class OutsideMap(PlanningError):
    """A query point lies outside the grid."""


class NoPathFound(PlanningError):
    """Start and goal are not connected on the grid."""


class SolverFailed(ChainscoutError):
    """A numerical optimiser did not return a usable solution."""


class ConfigError(ChainscoutError, ValueError):
    """A parameter set or scenario is invalid; the message names the field (and file)."""


class MapFormatError(ChainscoutError):
    """A map file is malformed.

    Parameters
    ----------
    path : str
        The offending file.
    line : int or None
        1-based line number, when the problem sits on one line.
    message : str
        What is wrong.
    """

    def __init__(self, path: object, line: int | None, message: str):
        self.path = str(path)
        self.line = line
        self.reason = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class DatasetFormatError(MapFormatError):
    """A dataset file (MRCLAM, CARMEN, ...) is malformed; names file and line."""
