"""``chainscout plan``: single queries, whole .scen files, PNG output and one-line errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from chainscout.core.grid import FREE, OCCUPIED, OccupancyGrid
from chainscout.core.mapio import save_ros_map
from chainscout.simulation.cli import main
from tests.conftest import data_path

SQ2 = math.sqrt(2.0)


def _den():
    d = data_path("movingai", "den312d")
    return d / "den312d.map", d / "den312d-even-1.scen"


def _write_ros(tmp_path, data, resolution=0.5, origin=(-1.0, -2.0, 0.0)):
    grid = OccupancyGrid(np.asarray(data, np.int8), resolution, origin)
    yaml_path, _ = save_ros_map(grid, tmp_path / "m.yaml")
    return yaml_path


def _json(capsys):
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    return json.loads(out[0])


def test_single_movingai_query_matches_scenario_optimum(capsys):
    mp, _ = _den()
    # den312d-even-1.scen line 2: start (29, 54), goal (28, 8), optimal 47.24264069
    assert (
        main(["plan", "--map", str(mp), "--start", "29", "54", "--goal", "28", "8", "--json"]) == 0
    )
    out = _json(capsys)
    assert out["length_cells"] == pytest.approx(47.24264069, abs=1e-6)
    assert out["start_cell"] == [54, 29] and out["goal_cell"] == [8, 28]
    assert out["cells"][0] == [54, 29] and len(out["cells"]) == out["n_cells"]
    assert out["expanded"] > 0 and out["time_ms"] >= 0
    assert main(["plan", "--map", str(mp), "--start", "29", "54", "--goal", "28", "8"]) == 0
    text = capsys.readouterr().out
    assert "47.242641 cells" in text


def test_scen_json_reports_every_row(capsys):
    mp, scen = _den()
    n_rows = sum(1 for ln in scen.read_text().splitlines()[1:] if ln.strip())
    assert main(["plan", "--map", str(mp), "--scen", str(scen), "--json"]) == 0
    out = _json(capsys)
    for key in ("map", "queries", "mismatches", "max_abs_error", "median_ms", "total_s"):
        assert key in out
    assert out["queries"] == n_rows == 290
    assert out["mismatches"] == 0 and out["max_abs_error"] < 1e-6
    assert 0 < out["median_ms"] < 1000 and out["total_s"] > 0


def test_scen_mismatch_is_reported(tmp_path, capsys):
    mp, scen = _den()
    lines = scen.read_text().splitlines()[:3]
    f = lines[1].split("\t")
    f[8] = "1.0"  # a wrong optimum
    lines[1] = "\t".join(f)
    bad = tmp_path / "bad.scen"
    bad.write_text("\n".join(lines) + "\n")
    assert main(["plan", "--map", str(mp), "--scen", str(bad), "--json"]) == 1
    out = _json(capsys)
    assert out["queries"] == 2 and out["mismatches"] == 1
    assert out["mismatched_rows"][0]["line"] == 2
    assert out["max_abs_error"] == pytest.approx(47.24264069 - 1.0, abs=1e-6)
    f[8], f[6] = "47.24264069", "65"  # goal x one past the last column of the 65x81 map
    lines[1] = "\t".join(f)
    bad.write_text("\n".join(lines) + "\n")
    line = _err(capsys, ["plan", "--map", str(mp), "--scen", str(bad), "--json"])
    assert "bad.scen:2: goal_x 65 is outside the 65x81 map" in line


def test_yaml_query_in_metres_with_png(tmp_path, capsys):
    data = np.full((6, 8), FREE)
    data[1:5, 4] = OCCUPIED  # a wall with gaps at rows 0 and 5
    yaml_path = _write_ros(tmp_path, data)
    png = tmp_path / "out" / "p.png"
    png.parent.mkdir()
    # cell (2, 1) centre = (-1 + 1.5*0.5, -2 + 2.5*0.5) = (-0.25, -0.75); cell (2, 6) = (2.25, -0.75)
    args = ["plan", "--map", yaml_path, "--start", "-0.25", "-0.75", "--goal", "2.25", "-0.75"]
    assert main([*args, "--json", "--png", str(png)]) == 0
    out = _json(capsys)
    assert out["start_cell"] == [2, 1] and out["goal_cell"] == [2, 6]
    # round the wall end through (0, 4) (or (5, 4)): 2 diagonals to (0, 3), 2 straight steps along
    # row 0 (a diagonal past the wall's corner is not allowed), then one diagonal and one straight
    assert out["length_cells"] == pytest.approx(3 + 3 * SQ2, abs=1e-9)
    assert out["length_m"] == pytest.approx(0.5 * (3 + 3 * SQ2), abs=1e-9)
    np.testing.assert_allclose(out["points"][0], [-0.25, -0.75])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 2000
    # inflating by one cell (0.5 m) closes both gaps at the wall's ends
    assert main([*args, "--inflate", "0.5"]) == 2
    assert "no path" in capsys.readouterr().err


def test_real_ros_map_query(capsys):
    yaml_path = data_path("ros-maps", "turtlebot3_world", "map.yaml")
    args = ["plan", "--map", str(yaml_path), "--start", "1.125", "-0.675"]
    assert main([*args, "--goal", "-0.875", "0.675", "--json"]) == 0
    out = _json(capsys)
    assert 2.0 < out["length_m"] < 4.0
    assert out["length_m"] >= math.hypot(2.0, 1.35) - 0.1


def _err(capsys, argv) -> str:
    assert main(argv) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert "Traceback" not in cap.err and cap.out == ""
    assert lines[0].startswith("chainscout plan: error: ")
    return lines[0]


def test_bad_inputs_give_one_line_and_exit_2(tmp_path, capsys):
    mp, scen = _den()
    q = ["--start", "29", "54", "--goal", "28", "8"]
    assert "no such file" in _err(capsys, ["plan", "--map", str(tmp_path / "none.map"), *q])
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n")
    line = _err(capsys, ["plan", "--map", str(bad), "--start", "0", "0", "--goal", "2", "0"])
    assert "bad.map:6" in line and "terrain" in line
    assert "occupied" in _err(
        capsys, ["plan", "--map", str(mp), "--start", "0", "0", "--goal", "28", "8"]
    )
    assert "outside" in _err(
        capsys, ["plan", "--map", str(mp), "--start", "29", "54", "--goal", "65", "8"]
    )
    assert "integer" in _err(
        capsys, ["plan", "--map", str(mp), "--start", "29.5", "54", "--goal", "28", "8"]
    )
    line = _err(capsys, ["plan", "--map", str(mp), "--start", "nan", "54", "--goal", "28", "8"])
    assert "--start" in line and "finite" in line
    line = _err(capsys, ["plan", "--map", str(mp), "--start", "29", "54", "--goal", "28", "inf"])
    assert "--goal" in line and "finite" in line
    png_in_file = tmp_path / "bad.map" / "p.png"  # parent is a file, not a directory
    line = _err(capsys, ["plan", "--map", str(mp), *q, "--png", str(png_in_file)])
    assert "p.png" in line
    assert "--goal" in _err(capsys, ["plan", "--map", str(mp), "--start", "29", "54"])
    assert "--scen" in _err(capsys, ["plan", "--map", str(mp), "--scen", str(scen), *q])
    other = data_path("movingai", "maze-32-32-2", "maze-32-32-2-even-1.scen")
    assert "32x32" in _err(capsys, ["plan", "--map", str(mp), "--scen", str(other)])
    data = np.full((3, 5), FREE)
    data[:, 2] = OCCUPIED
    yaml_path = _write_ros(tmp_path, data, resolution=1.0, origin=(0.0, 0.0, 0.0))
    line = _err(
        capsys, ["plan", "--map", yaml_path, "--start", "0.5", "0.5", "--goal", "4.5", "0.5"]
    )
    assert "no path" in line
    line = _err(
        capsys, ["plan", "--map", yaml_path, "--start", "-0.5", "0.5", "--goal", "4.5", "0.5"]
    )
    assert "outside" in line and "(-0.500, 0.500)" in line
    line = _err(
        capsys, ["plan", "--map", yaml_path, "--start", "nan", "0.5", "--goal", "4.5", "0.5"]
    )
    assert "start point (nan, 0.500)" in line and "finite" in line
    assert ".map" in _err(capsys, ["plan", "--map", yaml_path, "--scen", str(scen)])
    assert "inflate" in _err(capsys, ["plan", "--map", str(mp), *q, "--inflate", "-1"])


def test_help_documents_coordinate_conventions(capsys):
    with pytest.raises(SystemExit) as e:
        main(["plan", "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "x = column, y = row" in text and "metres in the map frame" in text
