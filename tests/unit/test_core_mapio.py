"""chainscout.core.mapio: ROS map_server and MovingAI formats, real maps, and malformed files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from chainscout.core.errors import MapFormatError
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from chainscout.core.mapio import (
    load_map,
    load_movingai_map,
    load_movingai_scen,
    load_ros_map,
    read_pgm,
    save_ros_map,
    write_pgm,
)
from tests.conftest import data_path

YAML = """image: {image}
resolution: {res}
origin: [{ox}, {oy}, {yaw}]
negate: {negate}
occupied_thresh: 0.65
free_thresh: 0.196
"""


def _ros(tmp_path, img, negate=0, extra="", res=0.05, origin=(0.0, 0.0, 0.0), name="m"):
    write_pgm(tmp_path / f"{name}.pgm", np.asarray(img, np.uint8))
    text = YAML.format(
        image=f"{name}.pgm", res=res, ox=origin[0], oy=origin[1], yaw=origin[2], negate=negate
    )
    path = tmp_path / f"{name}.yaml"
    path.write_text(text + extra)
    return path


# -- ROS map_server -------------------------------------------------------------------------------


def test_ros_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    data = rng.choice([FREE, OCCUPIED, UNKNOWN], size=(17, 23)).astype(np.int8)
    g = OccupancyGrid(data, resolution=0.05, origin=(-3.5, 1.25, 0.3))
    yaml_path, pgm_path = save_ros_map(g, tmp_path / "sub" / "office.yaml")
    assert pgm_path.endswith("office.pgm")
    back = load_ros_map(yaml_path)
    np.testing.assert_array_equal(back.data, g.data)
    assert back.resolution == 0.05 and back.origin == pytest.approx(g.origin)
    # map_saver pixel convention: 254 free, 0 occupied, 205 unknown, image top row = last grid row
    img = read_pgm(pgm_path)
    assert set(np.unique(img)) <= {0, 205, 254}
    np.testing.assert_array_equal(img[0] == 0, data[-1] == OCCUPIED)
    assert not list(tmp_path.joinpath("sub").glob(".*"))  # no temporary files left behind


def test_trinary_thresholds_and_flip(tmp_path):
    # p = (255 - v) / 255: v = 89 -> 0.651 occupied, 90 -> 0.647 unknown,
    # 205 -> 0.1961 unknown, 206 -> 0.1922 free
    img = np.array([[89, 90, 205, 206], [0, 255, 254, 128]])
    g = load_ros_map(_ros(tmp_path, img))
    # the image's top row is the grid's last row (y grows upwards)
    np.testing.assert_array_equal(g.data[1], [OCCUPIED, UNKNOWN, UNKNOWN, FREE])
    np.testing.assert_array_equal(g.data[0], [OCCUPIED, FREE, FREE, UNKNOWN])


def test_negate(tmp_path):
    img = np.array([[0, 254, 205, 160]])
    g = load_ros_map(_ros(tmp_path, img, negate=1))
    # negate: p = v / 255 -> 0 free, 254 occupied, 205 (0.80) occupied, 160 (0.63) unknown
    np.testing.assert_array_equal(g.data[0], [FREE, OCCUPIED, OCCUPIED, UNKNOWN])


def test_scale_and_raw_modes(tmp_path):
    img = np.array([[0, 255, 128, 200, 100]])
    g = load_ros_map(_ros(tmp_path, img, extra="mode: scale\n"))
    assert g.data[0, 0] == OCCUPIED and g.data[0, 1] == FREE
    mid = g.data[0, 2:]
    assert ((mid >= 1) & (mid <= 99)).all()
    # darker pixels are more likely occupied: 100 > 128 > 200 in probability
    assert g.data[0, 4] > g.data[0, 2] > g.data[0, 3]
    p = (255 - 128) / 255
    assert g.data[0, 2] == round(99 * (p - 0.196) / (0.65 - 0.196))
    raw = load_ros_map(_ros(tmp_path, np.array([[0, 37, 100, 101, 255]]), extra="mode: raw\n"))
    np.testing.assert_array_equal(raw.data[0], [0, 37, 100, UNKNOWN, UNKNOWN])


def test_pgm_formats(tmp_path):
    p2 = tmp_path / "a.pgm"
    p2.write_text("P2\n# comment\n3 2\n255\n0 1 2\n3 4 255\n")
    np.testing.assert_array_equal(read_pgm(p2), [[0, 1, 2], [3, 4, 255]])
    p16 = tmp_path / "b.pgm"
    vals = np.array([[0, 65535], [32768, 257]], dtype=">u2")
    p16.write_bytes(b"P5\n2 2\n65535\n" + vals.tobytes())
    np.testing.assert_array_equal(read_pgm(p16), [[0, 255], [128, 1]])


def test_png_image(tmp_path):
    Image.fromarray(np.array([[0, 254]], np.uint8)).save(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 0.1\norigin: [0, 0, 0]\n")
    g = load_map(tmp_path / "m.yaml")
    np.testing.assert_array_equal(g.data, [[OCCUPIED, FREE]])


def _independent_trinary(pgm_path):
    img = np.asarray(Image.open(pgm_path).convert("L"), dtype=float)[::-1]
    p = (255 - img) / 255
    out = np.full(img.shape, UNKNOWN)
    out[p > 0.65] = OCCUPIED
    out[p < 0.196] = FREE
    return out


def test_willow_garage_real_map():
    y = data_path("ros-maps", "willow-garage", "willow-2010-02-18-0.10.yaml")
    g = load_map(y)
    assert g.shape == (608, 566) and g.resolution == 0.1 and g.origin == (0.0, 0.0, 0.0)
    assert g.width_m == pytest.approx(56.6) and g.height_m == pytest.approx(60.8)
    np.testing.assert_array_equal(g.data, _independent_trinary(y.with_name(y.stem + ".pgm")))
    assert int(g.free_mask.sum()) == 109207 and int(g.occupied_mask.sum()) == 544


def test_turtlebot3_real_map():
    y = data_path("ros-maps", "turtlebot3_world", "map.yaml")
    g = load_map(y)
    assert g.shape == (384, 384) and g.resolution == 0.05
    assert g.origin == (-10.0, -10.0, 0.0)
    np.testing.assert_array_equal(g.data, _independent_trinary(y.with_name("map.pgm")))
    assert int(g.free_mask.sum()) == 7939 and int(g.occupied_mask.sum()) == 795
    np.testing.assert_allclose(g.cell_to_world((0, 0)), [-9.975, -9.975])
    assert g.world_to_cell([0.0, 0.0]).tolist() == [200, 200]
    # the world centre is in the arena: free cells surround it
    assert g.free_mask[190:210, 190:210].mean() > 0.5


# -- MovingAI ---------------------------------------------------------------------------------------


def test_movingai_small_map(tmp_path):
    f = tmp_path / "t.map"
    f.write_text("type octile\nheight 3\nwidth 4\nmap\n.@T.\nGS..\n..W@\n")
    g = load_movingai_map(f)
    assert g.shape == (3, 4) and g.resolution == 1.0
    np.testing.assert_array_equal(
        g.occupied_mask, [[0, 1, 1, 0], [0, 0, 0, 0], [0, 0, 1, 1]]
    )  # row = y = file line, col = x = character, no flip
    assert load_movingai_map(f, resolution=0.5).resolution == 0.5


def test_movingai_real_map_and_scen():
    folder = data_path("movingai", "den312d")
    g = load_map(folder / "den312d.map")
    assert g.shape == (81, 65)  # height 81 rows, width 65 columns
    lines = (folder / "den312d.map").read_text().splitlines()
    body = lines[4:]
    expect = np.array([[ch in "@T" for ch in row] for row in body])
    np.testing.assert_array_equal(g.occupied_mask, expect)
    qs = load_movingai_scen(folder / "den312d-even-1.scen")
    assert len(qs) == 290
    q = qs[0]  # "11 den312d.map 65 81 29 54 28 8 47.24264069"
    assert (q.bucket, q.map_name, q.width, q.height) == (11, "den312d.map", 65, 81)
    assert q.start_cell == (54, 29) and q.goal_cell == (8, 28)
    assert q.optimal_length == pytest.approx(47.24264069) and q.line == 2
    assert all(g.is_free(x.start_cell) and g.is_free(x.goal_cell) for x in qs)


# -- malformed files --------------------------------------------------------------------------------


def _raises(path, line, match, loader=load_map):
    with pytest.raises(MapFormatError, match=match) as e:
        loader(path)
    assert e.value.path == str(path)
    assert e.value.line == line
    if line is not None:
        assert f"{path}:{line}:" in str(e.value)
    return e.value


@pytest.mark.parametrize(
    "text, line, match",
    [
        ("type octile\nheight 2\nwidth 2\nmap\n..\n.x\n", 6, "terrain"),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n...\n", 6, "3 characters"),
        ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", 6, "expected 3 map rows"),
        ("type octile\nheigth 2\nwidth 2\nmap\n..\n..\n", 2, "header"),
        ("type octile\nheight 2\nwidth 2\n", None, "'map'"),
        ("type octile\nheight two\nwidth 2\nmap\n..\n..\n", 2, "integer"),
        ("type octile\nheight 2\nwidth 0\nmap\n..\n..\n", 3, "'width' must be an integer > 0"),
        ("type octile\nheight 2\nheight 3\nwidth 2\nmap\n..\n..\n", 3, "repeated 'height'"),
        ("type octile\nwidth 2\nmap\n..\n..\n", None, "height"),
    ],
)
def test_malformed_movingai_map(tmp_path, text, line, match):
    f = tmp_path / "bad.map"
    f.write_text(text)
    _raises(f, line, match)


@pytest.mark.parametrize(
    "text, line, match",
    [
        ("version 1\n0\tm.map\t2\t2\t0\t0\t1\t1\n", 2, "9 fields"),
        (
            "version 1\n0\tm.map\t2\t2\t0\t0\t1\t1\t1.4\n0\tm.map\t2\t2\ta\t0\t1\t1\t1\n",
            3,
            "numeric",
        ),
        ("0\tm.map\t2\t2\t0\tx\t1\t1\t1\n", 1, "'start_y': 'x'"),
        ("0\tm.map\t2\t2\t0\t0\t1\t1\tnan\n", 1, "'optimal' must be a finite number"),
        ("0\tm.map\t2\t2\t0\t0\t1\t1\t-1\n", 1, "'optimal'"),
        ("0\tm.map\t2\t2\t0\t0\t1\t1\tabc\n", 1, "'optimal'"),
    ],
)
def test_malformed_scen(tmp_path, text, line, match):
    f = tmp_path / "bad.scen"
    f.write_text(text)
    _raises(f, line, match, loader=load_movingai_scen)


@pytest.mark.parametrize(
    "extra_or_text, line, match",
    [
        ("image: m.pgm\nresolution: [0.1\norigin: [0, 0, 0]\n", 3, "invalid YAML"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\ncolour: red\n", 4, "unknown key"),
        ("image: m.pgm\norigin: [0, 0, 0]\n", None, "resolution"),
        ("image: m.pgm\nresolution: -0.1\norigin: [0, 0, 0]\n", 2, "> 0"),
        ("image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\n", 2, "number"),
        ("image: m.pgm\nresolution: 0.1\norigin: 3\n", 3, "origin"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: 0.9\n", 4, "thresh"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: fancy\n", 4, "mode"),
        ("- 1\n- 2\n", None, "mapping"),
    ],
)
def test_malformed_ros_yaml(tmp_path, extra_or_text, line, match):
    write_pgm(tmp_path / "m.pgm", np.zeros((2, 2), np.uint8))
    f = tmp_path / "m.yaml"
    f.write_text(extra_or_text)
    _raises(f, line, match)


def test_malformed_images(tmp_path):
    (tmp_path / "m.yaml").write_text("image: gone.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFormatError, match="cannot read") as e:
        load_ros_map(tmp_path / "m.yaml")
    assert e.value.path == str(tmp_path / "gone.pgm")  # names the missing image, not the YAML
    bad = tmp_path / "bad.pgm"
    bad.write_bytes(b"P6\n2 2\n255\n" + bytes(12))
    _raises(bad, 1, "not a PGM", loader=read_pgm)
    short = tmp_path / "short.pgm"
    short.write_bytes(b"P5\n4 4\n255\n" + bytes(5))
    _raises(short, None, "truncated", loader=read_pgm)
    size = tmp_path / "size.pgm"
    size.write_bytes(b"P5\nfour 4\n255\n")
    _raises(size, 2, "integers", loader=read_pgm)


def test_load_map_dispatch_errors(tmp_path):
    _raises(tmp_path / "nothing.map", None, "no such file")
    other = tmp_path / "x.txt"
    other.write_text("hello")
    _raises(other, None, "unknown map type")


def test_real_maps_round_trip_through_save(tmp_path):
    g = load_map(data_path("ros-maps", "turtlebot3_world", "map.yaml"))
    y, _ = save_ros_map(g, tmp_path / "copy.yaml")
    back = load_map(y)
    np.testing.assert_array_equal(back.data, g.data)
    assert back.origin == g.origin and math.isclose(back.resolution, g.resolution)
