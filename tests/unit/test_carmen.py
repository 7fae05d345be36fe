"""CARMEN FLASER reader: parsing, gzip, malformed lines, max-range handling, a real log slice."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from chainscout.core.errors import DatasetFormatError
from chainscout.estimation.datasets.carmen import beam_angles, read_carmen, spread_indices
from tests.conftest import data_path


def _flaser(ranges, pose=(1.0, 2.0, 0.5), t=10.0):
    r = " ".join(f"{v:.3f}" for v in ranges)
    x, y, th = pose
    return f"FLASER {len(ranges)} {r} {x} {y} {th} {x} {y} {th} {t} host {t}\n"


def _write(tmp_path, text, gz=False, name="a.log"):
    p = tmp_path / (name + (".gz" if gz else ""))
    if gz:
        with gzip.open(p, "wt") as fh:
            fh.write(text)
    else:
        p.write_text(text)
    return p


def test_beam_angles_cover_180_degrees_from_the_right():
    a = beam_angles(180)
    assert a[0] == pytest.approx(-np.pi / 2)
    assert np.diff(a) == pytest.approx(np.full(179, np.pi / 180))
    assert a[-1] == pytest.approx(np.pi / 2 - np.pi / 180)


@pytest.mark.parametrize("gz", [False, True])
def test_reads_flaser_and_counts_other_messages(tmp_path, gz):
    text = (
        "# comment FLASER inside\nPARAM a 1 nohost 0\nODOM 0 0 0 0 0 0 0.1 h 0.1\n"
        + _flaser([1.0, 2.0, 90.0, 3.0], t=1.5)
        + "NEFF 3.2\n"
        + _flaser([4.0, 0.0, 5.0, 6.0], pose=(3.0, 4.0, -1.0), t=2.5)
    )
    log = read_carmen(_write(tmp_path, text, gz))
    assert len(log) == 2
    assert log.other_messages == {"PARAM": 1, "ODOM": 1, "NEFF": 1}
    assert log.poses[1] == pytest.approx([3.0, 4.0, -1.0])
    assert log.times == pytest.approx([1.5, 2.5])
    assert log.line_numbers.tolist() == [4, 6]
    # 90 m is a max-range reading, 0 m no return: both dropped
    assert log.hits(0).tolist() == [True, True, False, True]
    assert log.hits(1).tolist() == [True, False, True, True]
    p = log.points_sensor(0)
    assert p.shape == (3, 2)
    assert p[0] == pytest.approx([0.0, -1.0], abs=1e-9)  # first beam points right
    scan = log.scan(0)
    assert scan.ranges[2] == log.max_range and not scan.hits[2]
    assert scan.pose.x == 1.0


@pytest.mark.parametrize(
    "line, reason",
    [
        ("FLASER 3 1 2 3 0 0 0 0 0 0 1 host\n", "needs 14 fields"),
        ("FLASER x 1 2 3\n", "not an integer"),
        ("FLASER 0 0 0 0 0 0 0 1 host 1\n", ">= 1"),
        ("FLASER 2 1 abc 0 0 0 0 0 0 1 host 1\n", "not a number"),
        ("FLASER 2 1 2 nan 0 0 0 0 0 1 host 1\n", "not finite"),
    ],
)
def test_malformed_lines_name_file_and_line(tmp_path, line, reason):
    p = _write(tmp_path, _flaser([1.0, 2.0]) + line)
    with pytest.raises(DatasetFormatError) as ei:
        read_carmen(p)
    assert ei.value.line == 2
    assert reason in str(ei.value)
    assert str(p) in str(ei.value)


def test_truncated_gzip_is_a_format_error(tmp_path):
    p = _write(tmp_path, _flaser([1.0] * 50) * 200, gz=True)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetFormatError, match="decompress"):
        read_carmen(p)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_carmen(tmp_path / "nope.log")


def test_spread_indices_spacing_and_seed(tmp_path):
    text = "".join(_flaser([1.0, 2.0], pose=(0.1 * k, 0.0, 0.0), t=k) for k in range(200))
    log = read_carmen(_write(tmp_path, text))
    idx = spread_indices(log, 5, 1.0, np.random.default_rng(3))
    assert np.diff(log.poses[idx, 0]) == pytest.approx(np.full(4, 1.0), abs=0.11)
    assert idx.tolist() == spread_indices(log, 5, 1.0, np.random.default_rng(3)).tolist()
    with pytest.raises(ValueError, match="fewer"):
        spread_indices(log, 500, 1.0)


def test_real_intel_log_slice():
    log = read_carmen(data_path("carmen", "intel-corrected.log.gz"), max_scans=100)
    assert len(log) == 100
    assert set(log.n_beams.tolist()) == {180}
    assert log.other_messages["ODOM"] > 0
    frac = np.mean([log.hits(i).mean() for i in range(len(log))])
    assert 0.8 < frac <= 1.0
    # ranges of an indoor lab: returns are metres, not tens of metres
    assert 0.5 < np.median(np.concatenate([log.ranges[i][log.hits(i)] for i in range(10)])) < 10
    assert np.all(np.diff(log.times) >= 0)
