"""The pinned runs give the summaries recorded in tests/data/pinned_summaries.json."""

from __future__ import annotations

import json
import math

import pytest

from tests.scenario.pinned import CASES, PINNED, compute


def _diff(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}/{k}: missing" for k in a.keys() - b.keys()]
        out += [f"{path}/{k}: unexpected" for k in b.keys() - a.keys()]
        for k in a.keys() & b.keys():
            out += _diff(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(b)} != {len(a)}"]
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in _diff(x, y, f"{path}[{i}]")
        ]
    if isinstance(a, float) or isinstance(b, float):
        if isinstance(a, int | float) and isinstance(b, int | float):
            if math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
                return []
    elif a == b:
        return []
    return [f"{path}: {b!r} != pinned {a!r}"]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_pinned_summary(name):
    pinned = json.loads(PINNED.read_text())[name]
    got = json.loads(json.dumps(compute(name)))
    diffs = _diff(pinned, got)
    assert not diffs, "\n".join(diffs[:20])
