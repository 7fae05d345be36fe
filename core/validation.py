"""Field checks shared by the parameter dataclasses (called from their ``__post_init__``).

Each raises ``error`` (``ValueError`` or a subclass such as :class:`core.errors.ConfigError`)
naming the class and the first offending field.
"""

from __future__ import annotations

import math


def check_positive(obj, *names: str, error: type[Exception] = ValueError) -> None:
    """Every field in ``names`` of ``obj`` must be finite and > 0."""
    for n in names:
        v = getattr(obj, n)
        if not (math.isfinite(v) and v > 0):
            raise error(f"{type(obj).__name__}.{n} must be > 0, got {v!r}")


def check_nonneg(obj, *names: str, error: type[Exception] = ValueError) -> None:
    """Every field in ``names`` of ``obj`` must be finite and >= 0."""
    for n in names:
        v = getattr(obj, n)
        if not (math.isfinite(v) and v >= 0):
            raise error(f"{type(obj).__name__}.{n} must be >= 0, got {v!r}")


def check_count(obj, *names: str, least: int = 1, error: type[Exception] = ValueError) -> None:
    """Every field in ``names`` of ``obj`` must be an integer value >= ``least``."""
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, int | float) and math.isfinite(v) and int(v) == v and v >= least):
            raise error(f"{type(obj).__name__}.{n} must be an integer >= {least}, got {v!r}")
