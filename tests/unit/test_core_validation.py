"""The shared field checks of the parameter dataclasses."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from chainscout.core.errors import ConfigError
from chainscout.core.validation import check_count, check_nonneg, check_positive


@dataclass
class P:
    a: float = 1.0
    b: float = 0.0
    n: float = 3


def test_checks_name_the_class_and_field_and_pick_the_error_type():
    check_positive(P(), "a")
    check_nonneg(P(), "a", "b")
    check_count(P(), "n", least=3)
    with pytest.raises(ValueError, match=r"P\.b must be > 0, got 0\.0"):
        check_positive(P(), "a", "b")
    with pytest.raises(ConfigError, match=r"P\.a must be >= 0"):
        check_nonneg(P(a=float("nan")), "a", error=ConfigError)
    with pytest.raises(ValueError, match=r"P\.n must be an integer >= 1, got 2\.5"):
        check_count(P(n=2.5), "n")
    with pytest.raises(ValueError, match="integer >= 4"):
        check_count(P(), "n", least=4)
    with pytest.raises(ValueError, match="P.a must be > 0"):
        check_positive(P(a=float("inf")), "a")
