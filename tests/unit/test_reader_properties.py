"""Property tests of every file reader: start from a valid small file, mutate it at random (byte
flips, truncation, deleted/duplicated/swapped/inserted lines, numbers replaced by huge/NaN/negative/
text values, tokens and header fields edited), and check that reading either gives a valid object
or raises the reader's typed error naming the file (and the line, when it gives one) on one line;
never any other exception.

Derandomised with a fixed example budget, so CI runs the same cases every time.
"""

from __future__ import annotations

import gzip
import io
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chainscout.core.errors import ConfigError, DatasetFormatError, MapFormatError
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.core.mapio import (
    load_movingai_map,
    load_movingai_scen,
    load_ros_map,
    save_ros_map,
)
from chainscout.estimation.datasets.carmen import read_carmen
from chainscout.estimation.datasets.mrclam import load_mrclam
from chainscout.simulation.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
PROPS = settings(
    max_examples=80,
    deadline=None,  # file I/O on a loaded machine; the budget is the example count
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)

# ---------------------------------------------------------------------------------- mutations

REPLACEMENTS = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "-1",
    "0",
    "-0.0",
    "1e308",
    "1.0e999",
    "9" * 40,
    "-" + "9" * 40,
    "abc",
    "",
    "0x1F",
    "1_000",
    "True",
    "null",
    "[",
    "{a: 1}",
    "'",
    ":",
    "#",
    "\t",
    "\u00e9",
    "\x00",
    "- 1",
]
KINDS = [
    "flip",
    "truncate",
    "delete_line",
    "duplicate_line",
    "swap_lines",
    "insert_line",
    "number",
    "token",
]
NUMBER = re.compile(rb"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")
TOKEN = re.compile(rb"[^\s]+")

MUTATIONS = st.lists(
    st.tuples(
        st.sampled_from(KINDS),
        st.integers(0, 2**31),
        st.integers(0, 2**31),
        st.sampled_from(REPLACEMENTS),
        st.integers(1, 255),
    ),
    min_size=1,
    max_size=3,
)


def mutate(data: bytes, mutations) -> bytes:
    """Apply ``(kind, a, b, replacement, byte)`` mutations in turn (a, b pick the place)."""
    for kind, a, b, rep, byte in mutations:
        lines = data.split(b"\n")
        n = len(lines)
        if kind == "flip" and data:
            i = a % len(data)
            data = data[:i] + bytes([data[i] ^ byte]) + data[i + 1 :]
        elif kind == "truncate":
            data = data[: a % (len(data) + 1)]
        elif kind == "delete_line":
            del lines[a % n]
            data = b"\n".join(lines)
        elif kind == "duplicate_line":
            i = a % n
            lines.insert(b % (n + 1), lines[i])
            data = b"\n".join(lines)
        elif kind == "swap_lines":
            i, j = a % n, b % n
            lines[i], lines[j] = lines[j], lines[i]
            data = b"\n".join(lines)
        elif kind == "insert_line":
            lines.insert(a % (n + 1), rep.encode() + bytes([byte]))
            data = b"\n".join(lines)
        elif kind in ("number", "token"):
            found = list((NUMBER if kind == "number" else TOKEN).finditer(data))
            if found:
                m = found[a % len(found)]
                data = data[: m.start()] + rep.encode() + data[m.end() :]
    return data


def n_lines(data: bytes) -> int:
    return data.count(b"\n") + 1


def expect_typed(call, error, paths, max_line: int | None):
    """``call()``'s result, or None after checking the typed error it raised (others propagate)."""
    try:
        return call()
    except error as e:
        msg = str(e)
        assert "\n" not in msg, f"message spans lines: {msg!r}"
        names = [str(p) for p in paths]
        assert any(msg.startswith(p) for p in names), f"message does not name the file: {msg!r}"
        line = getattr(e, "line", None)
        if line is not None:
            assert msg.startswith(f"{e.path}:{line}: "), msg
            assert max_line is None or 1 <= line <= max_line, (line, max_line, msg)
        return None


@pytest.fixture(scope="module")
def workdir():
    with tempfile.TemporaryDirectory(prefix="chainscout-props-") as d:
        yield Path(d)


# ------------------------------------------------------------------------------------ MovingAI

MOVINGAI_MAP = b"type octile\nheight 4\nwidth 6\nmap\n......\n.@@..T\n..W..G\nS.....\n"
MOVINGAI_SCEN = (
    b"version 1\n"
    b"0\tsmall.map\t6\t4\t0\t0\t5\t3\t5.82842712\n"
    b"1\tsmall.map\t6\t4\t0\t3\t5\t0\t5.82842712\n"
)


def _valid_grid(g):
    assert isinstance(g, OccupancyGrid) and g.rows > 0 and g.cols > 0
    assert np.isfinite(g.resolution) and g.resolution > 0 and all(map(math.isfinite, g.origin))
    assert set(np.unique(g.data)) <= {FREE, OCCUPIED, UNKNOWN} | set(range(1, 100))


@PROPS
@given(MUTATIONS)
def test_movingai_map_mutations(workdir, mutations):
    data = mutate(MOVINGAI_MAP, mutations)
    p = workdir / "small.map"
    p.write_bytes(data)
    g = expect_typed(lambda: load_movingai_map(p), MapFormatError, [p], n_lines(data))
    if g is not None:
        _valid_grid(g)
        assert set(np.unique(g.data)) <= {FREE, OCCUPIED}


@PROPS
@given(MUTATIONS)
def test_movingai_scen_mutations(workdir, mutations):
    data = mutate(MOVINGAI_SCEN, mutations)
    p = workdir / "small.map.scen"
    p.write_bytes(data)
    qs = expect_typed(lambda: load_movingai_scen(p), MapFormatError, [p], n_lines(data))
    for q in qs or []:
        assert math.isfinite(q.optimal_length) and q.optimal_length >= 0
        assert 1 <= q.line <= n_lines(data)
        assert all(
            isinstance(v, int)
            for v in (q.bucket, q.width, q.height, q.start_x, q.start_y, q.goal_x, q.goal_y)
        )


# ------------------------------------------------------------------------------ ROS map_server


def _ros_fixture(folder: Path, image: str) -> tuple[bytes, bytes]:
    grid = OccupancyGrid(
        np.array([[0, 0, 100, -1], [0, 100, 0, 0], [-1, 0, 0, 0]], dtype=np.int8), 0.05
    )
    yaml_path, img_path = save_ros_map(grid, folder / "seed.yaml", image_name="seed.pgm")
    yaml_text = Path(yaml_path).read_bytes().replace(b"seed.pgm", image.encode())
    if image.endswith(".png"):
        from PIL import Image

        from chainscout.core.mapio import read_pgm

        buf = io.BytesIO()
        Image.fromarray(read_pgm(img_path).astype(np.uint8)).save(buf, format="PNG")
        return yaml_text, buf.getvalue()
    return yaml_text, Path(img_path).read_bytes()


@pytest.mark.parametrize("image", ["map.pgm", "map.png"])
@PROPS
@given(mutations=MUTATIONS, target=st.sampled_from(["yaml", "image", "both"]))
def test_ros_map_mutations(workdir, image, mutations, target):
    yaml_text, img = _ros_fixture(workdir, image)
    if target in ("yaml", "both"):
        yaml_text = mutate(yaml_text, mutations)
    if target in ("image", "both"):
        img = mutate(img, mutations)
    yp, ip = workdir / "map.yaml", workdir / image
    yp.write_bytes(yaml_text)
    ip.write_bytes(img)
    # an error in the image names the image (the one the mutated YAML points to, which may be
    # missing); its lines are not the YAML's, so no line bound
    g = expect_typed(lambda: load_ros_map(yp), MapFormatError, [yp, ip, workdir], None)
    if g is not None:
        _valid_grid(g)


# ------------------------------------------------------------------------------ scenario YAML


@PROPS
@given(MUTATIONS)
def test_scenario_yaml_mutations(workdir, mutations):
    data = mutate((REPO / "scenarios" / "demo.yaml").read_bytes(), mutations)
    p = workdir / "scenario.yaml"
    p.write_bytes(data)
    sc = expect_typed(lambda: load_scenario(p), ConfigError, [p], None)
    if sc is not None:
        assert sc.source == str(p) and sc.team.n_robots >= 1 and sc.sim.dt > 0


# ------------------------------------------------------------------------------------- MRCLAM

MRCLAM_HEADER = b"# UTIAS\n# Time [s] ...\n"
T0 = 1248444175.0


def _mrclam_files() -> dict[str, bytes]:
    files = {
        "Barcodes.dat": MRCLAM_HEADER + b"  1 \t 5\n  2 \t 14\n  6 \t 63\n",
        "Landmark_Groundtruth.dat": MRCLAM_HEADER + b"6 0.5 -4.2 0.0001 0.0002\n",
    }
    for r in (1, 2):
        gt = "".join(
            f"{T0 + 0.5 * k:.3f}\t{r + 0.1 * k:.5f}\t{0.2 * r:.5f}\t0.1\n" for k in range(6)
        )
        odo = "".join(f"{T0 + 0.5 * k:.3f}\t0.2\t0.0\n" for k in range(6))
        mea = f"{T0 + 1:.3f}\t{14 if r == 1 else 5}\t1.0\t0.05\n{T0 + 2:.3f}\t63\t3.0\t-0.2\n"
        files[f"Robot{r}_Groundtruth.dat"] = MRCLAM_HEADER + gt.encode()
        files[f"Robot{r}_Odometry.dat"] = MRCLAM_HEADER + odo.encode()
        files[f"Robot{r}_Measurement.dat"] = MRCLAM_HEADER + mea.encode()
    return files


MRCLAM_FILES = _mrclam_files()


@PROPS
@given(mutations=MUTATIONS, which=st.sampled_from(sorted(MRCLAM_FILES)))
def test_mrclam_mutations(workdir, mutations, which):
    folder = workdir / "mrclam"
    folder.mkdir(exist_ok=True)
    for name, data in MRCLAM_FILES.items():
        (folder / name).write_bytes(mutate(data, mutations) if name == which else data)
    target = folder / which
    max_line = n_lines(target.read_bytes())
    ds = expect_typed(
        lambda: load_mrclam(folder, robots=(1, 2)), DatasetFormatError, [target], max_line
    )
    if ds is not None:
        assert sorted(ds.robots) == [1, 2]
        for log in ds.robots.values():
            for arr, cols in ((log.odometry, 3), (log.measurements, 4), (log.groundtruth, 4)):
                assert arr.ndim == 2 and arr.shape[1] == cols and np.all(np.isfinite(arr))
                assert np.all(np.diff(arr[:, 0]) >= 0)
            assert np.all(log.measurements[:, 2] > 0)


# ------------------------------------------------------------------------------------- CARMEN


def _flaser(ranges, pose, t) -> str:
    r = " ".join(f"{v:.3f}" for v in ranges)
    x, y, th = pose
    return f"FLASER {len(ranges)} {r} {x} {y} {th} {x} {y} {th} {t} host {t}\n"


CARMEN_LOG = (
    "# CARMEN log\nPARAM robot_front_laser_max 50.0 nohost 0\n"
    "ODOM 0 0 0 0 0 0 0.1 h 0.1\n"
    + _flaser([1.0, 2.0, 3.5, 80.0, 0.5], (1.0, 2.0, 0.5), 10.0)
    + _flaser([1.1, 2.1, 3.4, 0.4, 9.0], (1.1, 2.0, 0.6), 10.2)
    + _flaser([1.2, 2.2, 3.3, 0.3, 8.0], (1.2, 2.1, 0.7), 10.4)
).encode()


@pytest.mark.parametrize("gz", [False, True])
@PROPS
@given(MUTATIONS)
def test_carmen_mutations(workdir, gz, mutations):
    if gz:  # mutate the compressed stream itself: broken CRCs, truncated members
        data = mutate(gzip.compress(CARMEN_LOG, mtime=0), mutations)
        max_line = None
    else:
        data = mutate(CARMEN_LOG, mutations)
        max_line = n_lines(data)
    p = workdir / ("a.log.gz" if gz else "a.log")
    p.write_bytes(data)
    log = expect_typed(lambda: read_carmen(p), DatasetFormatError, [p], max_line)
    if log is not None:
        assert len(log.ranges) == len(log.poses) == len(log.times) == len(log.line_numbers)
        assert np.all(np.isfinite(log.poses)) and np.all(np.isfinite(log.times))
        assert all(r.ndim == 1 and r.size >= 1 for r in log.ranges)


# ------------------------------------------------------------- the holes the properties found


def test_found_non_utf8_text_is_a_format_error_with_its_line(tmp_path):
    scen = tmp_path / "a.scen"
    scen.write_bytes(MOVINGAI_SCEN.replace(b"\t4\t0\t3", b"\t4\t0\xf6\t3"))
    with pytest.raises(MapFormatError, match=r"a\.scen:3: not UTF-8 text \(byte 0xf6\)"):
        load_movingai_scen(scen)
    sc = tmp_path / "s.yaml"
    sc.write_bytes(b"name: s\nteam:\n  n_robots: \xe9\n")
    with pytest.raises(ConfigError, match=r"s\.yaml:3: not UTF-8"):
        load_scenario(sc)


def test_found_ros_yaml_holes(tmp_path):
    yaml_text, img = _ros_fixture(tmp_path, "map.pgm")
    (tmp_path / "map.pgm").write_bytes(img)
    yp = tmp_path / "map.yaml"
    cases = [
        (yaml_text.replace(b"- 0.0\n", b"- .nan\n", 1), r"map\.yaml:3: 'origin' must be finite"),
        (yaml_text.replace(b"map.pgm", b"[lap.pgm]"), r"map\.yaml:1: 'image' must be a file name"),
        (b"image: map.pgm\n\x0c\n", r"map\.yaml: invalid YAML: special characters are not allowed"),
        (yaml_text.replace(b"resolution: 0.05", b"resolution: " + b"9" * 400), "a number"),
    ]
    for text, pattern in cases:
        yp.write_bytes(text)
        with pytest.raises(MapFormatError, match=pattern) as e:
            load_ros_map(yp)
        assert "\n" not in str(e.value)


def test_found_huge_movingai_width_is_a_row_error_not_an_allocation(tmp_path):
    p = tmp_path / "m.map"
    p.write_bytes(MOVINGAI_MAP.replace(b"width 6", b"width " + b"9" * 40))
    with pytest.raises(MapFormatError, match=r"m\.map:5: row has 6 characters"):
        load_movingai_map(p)


def test_found_corrupt_deflate_stream_is_a_format_error(tmp_path):
    gz = bytearray(gzip.compress(CARMEN_LOG, mtime=0))
    gz[12] ^= 0xFF  # inside the deflate data: zlib.error, not OSError
    p = tmp_path / "a.log.gz"
    p.write_bytes(bytes(gz))
    with pytest.raises(DatasetFormatError, match="cannot decompress"):
        read_carmen(p)


def test_line_numbers_count_newlines_only(tmp_path):
    # a form feed or a lone carriage return does not start a line for an editor
    p = tmp_path / "m.map"
    p.write_bytes(MOVINGAI_MAP.replace(b"..W..G", b".\x0cW..G").replace(b"S.....", b"S..\r.."))
    with pytest.raises(MapFormatError, match=r"m\.map:7: unknown terrain"):
        load_movingai_map(p)
    log = tmp_path / "a.log"
    log.write_bytes(b"# x\rstill the comment\nFLASER 2 1 abc 0 0 0 0 0 0 1 host 1\n")
    with pytest.raises(DatasetFormatError, match=r"a\.log:2: FLASER field is not a number"):
        read_carmen(log)
