"""MRCLAM reader (synthetic folders with bad lines), evaluation helpers, and a slice of real data."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from chainscout.core.errors import DatasetFormatError
from chainscout.core.se2 import relative
from chainscout.estimation.datasets.mrclam import (
    MRCLAM_PARAMS,
    dead_reckon,
    groundtruth_at,
    hold_mean,
    load_mrclam,
    read_table,
    robot_pairs,
    run_pair,
)
from chainscout.estimation.relative_ekf import LeanRelativeEKF
from tests.conftest import data_path

HEADER = "# UTIAS\n# produced by\n# Data Format:\n# Time [s] ...\n"
T0 = 1248444175.0


def write_folder(tmp_path, measurement_rows=None, odometry_rows=None):
    (tmp_path / "Barcodes.dat").write_text(HEADER + "  1 \t 5\n  2 \t 14\n  6 \t 63\n")
    (tmp_path / "Landmark_Groundtruth.dat").write_text(HEADER + "6 0.5 -4.2 0.0001 0.0002\n")
    for r in (1, 2):
        gt = "".join(
            f"{T0 + 0.5 * k:.3f}\t{r + 0.1 * k:.5f}\t{0.2 * r:.5f}\t0.1\n" for k in range(21)
        )
        (tmp_path / f"Robot{r}_Groundtruth.dat").write_text(HEADER + gt)
        odo = (
            odometry_rows
            if (odometry_rows is not None and r == 1)
            else "".join(f"{T0 + 0.5 * k:.3f}\t0.2\t0.0\n" for k in range(21))
        )
        (tmp_path / f"Robot{r}_Odometry.dat").write_text(HEADER + odo)
        mea = (
            measurement_rows
            if (measurement_rows is not None and r == 1)
            else (f"{T0 + 1:.3f}\t{14 if r == 1 else 5}\t1.0\t0.05\n{T0 + 2:.3f}\t63\t3.0\t-0.2\n")
        )
        (tmp_path / f"Robot{r}_Measurement.dat").write_text(HEADER + mea)
    return tmp_path


def test_reader_maps_barcodes_to_subjects(tmp_path):
    ds = load_mrclam(write_folder(tmp_path), robots=(1, 2))
    r1 = ds.robots[1]
    assert r1.odometry.shape == (21, 3) and r1.groundtruth.shape == (21, 4)
    assert r1.measurements[:, 1].tolist() == [2.0, 6.0]  # barcodes 14 -> robot 2, 63 -> landmark 6
    assert r1.detections_of(2).tolist() == [[T0 + 1, 1.0, 0.05]]
    assert ds.barcodes == {5: 1, 14: 2, 63: 6} and ds.landmarks.shape == (1, 5)
    assert ds.skipped == {} and robot_pairs(ds) == [(1, 2), (2, 1)]


def test_bad_rows_are_skipped_and_counted(tmp_path):
    rows = (
        f"{T0 + 1:.3f}\t14\t1.0\t0.05\n"
        f"{T0 + 2:.3f}\t99\t1.0\t0.05\n"  # unknown barcode
        f"{T0 + 3:.3f}\t14\tnan\t0.05\n"  # NaN range
        f"{T0 + 4:.3f}\t14\t-0.5\t0.05\n"  # negative range
        f"{T0 + 3.5:.3f}\t14\t1.0\t0.05\n"  # time goes backwards
        f"{T0 + 5:.3f}\t14\t1.2\t0.1\n"
    )
    ds = load_mrclam(write_folder(tmp_path, measurement_rows=rows), robots=(1, 2))
    assert ds.robots[1].measurements[:, 0].tolist() == [T0 + 1, T0 + 5]
    assert ds.skipped == {
        "Robot1_Measurement.dat": {
            "unknown_barcode": 1,
            "non_finite": 1,
            "non_positive_range": 1,
            "time_backwards": 1,
        }
    }
    assert ds.total_skipped() == 4


@pytest.mark.parametrize(
    "bad, lineno, reason",
    [
        ("1248444176.0\t0.2\n", 6, "expected 3 columns, found 2"),
        ("1248444176.0\t0.2\tfast\n", 6, "not a number in column 3"),
    ],
)
def test_malformed_lines_name_file_and_line(tmp_path, bad, lineno, reason):
    odo = f"{T0:.3f}\t0.2\t0.0\n" + bad + f"{T0 + 2:.3f}\t0.2\t0.0\n"
    folder = write_folder(tmp_path, odometry_rows=odo)
    with pytest.raises(DatasetFormatError) as e:
        load_mrclam(folder, robots=(1, 2))
    assert e.value.line == lineno and e.value.path.endswith("Robot1_Odometry.dat")
    assert f"Robot1_Odometry.dat:{lineno}: {reason}" in str(e.value)


def test_missing_folder_or_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_mrclam(tmp_path / "nope")
    folder = write_folder(tmp_path)
    (folder / "Robot2_Odometry.dat").unlink()
    with pytest.raises(FileNotFoundError):
        load_mrclam(folder, robots=(1, 2))


def test_read_table_of_comments_only_is_empty(tmp_path):
    p = tmp_path / "x.dat"
    p.write_text(HEADER)
    assert read_table(p, 3).shape == (0, 3)


def test_hold_mean_is_exact_for_held_signals():
    samples = np.array([[0.0, 1.0], [1.0, 3.0], [3.0, 0.0]])
    t = np.array([-1.0, 0.5, 2.0, 4.0])
    # [-1, 0.5]: 0 for 1 s then 1 for 0.5 s; [0.5, 2]: 1 for 0.5 s, 3 for 1 s; [2, 4]: 3 then 0
    assert hold_mean(samples, t)[:, 0] == pytest.approx([0.5 / 1.5, 3.5 / 1.5, 3.0 / 2.0])


def test_groundtruth_heading_interpolates_across_the_wrap():
    g = np.array([[0.0, 0.0, 0.0, math.pi - 0.1], [1.0, 1.0, 0.0, -math.pi + 0.1]])
    p = groundtruth_at(g, np.array([0.5, 0.25]))
    assert abs(abs(p[0, 2]) - math.pi) < 1e-9
    assert p[1, 2] == pytest.approx(math.pi - 0.05)
    assert p[:, 0] == pytest.approx([0.5, 0.25])


def test_dead_reckoning_equals_the_filter_without_detections():
    rng = np.random.default_rng(2)
    T = 200
    dt = np.full(T - 1, 0.1)
    ui, uj = rng.normal(0.2, 0.1, (T - 1, 2)), rng.normal(0.2, 0.1, (T - 1, 2))
    gi, gj = np.array([1.0, 2.0, 0.3]), np.array([2.5, 1.5, -2.0])
    dr = relative(dead_reckon(gi, ui[:, 0], ui[:, 1], dt), dead_reckon(gj, uj[:, 0], uj[:, 1], dt))
    f = LeanRelativeEKF(MRCLAM_PARAMS, relative(gi, gj), np.eye(3) * 1e-4)
    for k in range(T - 1):
        f.propagate(ui[k, 0], ui[k, 1], uj[k, 0], uj[k, 1], dt[k])
    assert f.x == pytest.approx(dr[-1], abs=1e-9)


# --- real data -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dataset6():
    return load_mrclam(data_path("mrclam", "MRCLAM_Dataset6"))


def test_dataset6_counts(dataset6):
    # robot-robot detections per robot, as documented with the data
    counts = [
        sum(len(log.detections_of(j)) for j in range(1, 6) if j != i)
        for i, log in sorted(dataset6.robots.items())
    ]
    assert counts == [407, 792, 1277, 373, 1139]
    assert dataset6.skipped == {
        "Robot1_Measurement.dat": {"unknown_barcode": 1},
        "Robot3_Measurement.dat": {"unknown_barcode": 2},
        "Robot4_Measurement.dat": {"unknown_barcode": 3},
    }
    assert len(robot_pairs(dataset6)) == 20


@pytest.mark.parametrize(
    "pair, lean, ekf_bound",
    # measured on the first 300 s with the calibrated MRCLAM_PARAMS: (5, 2) EKF 0.45 m vs dead
    # reckoning 1.11 m; (1, 2) EKF 0.40 m vs 1.59 m
    [((5, 2), False, 0.55), ((1, 2), True, 0.50)],
)
def test_ekf_beats_dead_reckoning_on_a_real_slice(dataset6, pair, lean, ekf_bound):
    r = run_pair(dataset6, *pair, duration=300.0, lean=lean)
    assert r.detections > 30 and r.reverse_detections > 30
    assert r.ekf_position_rmse_m < ekf_bound < r.odometry_position_rmse_m
    assert r.gated_fraction < 0.1 and r.stale == 0
    # conservative on these slices (mean NEES 0.9 and 1.2 against 3 for 3 dof), not collapsed
    assert 0.5 < r.nees_mean < 10.0


def test_command_delay_makes_odometry_better(dataset6):
    """Commands act ~0.2 s after they are logged: shifting them cuts dead-reckoning error."""
    late = run_pair(dataset6, 5, 2, duration=300.0, lean=True)
    raw = run_pair(dataset6, 5, 2, duration=300.0, lean=True, odometry_delay=0.0)
    assert late.odometry_position_rmse_m < 0.95 * raw.odometry_position_rmse_m
    assert late.odometry_heading_rmse_rad < 0.95 * raw.odometry_heading_rmse_rad


def test_cli_runs_one_pair_as_json(capsys):
    from chainscout.simulation.cli import main

    folder = data_path("mrclam", "MRCLAM_Dataset6")
    assert (
        main(
            [
                "ekf",
                "--mrclam",
                str(folder),
                "--pair",
                "5",
                "2",
                "--duration",
                "60",
                "--lean",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["dataset"] == "MRCLAM_Dataset6" and len(out["pairs"]) == 1
    p = out["pairs"][0]
    for key in (
        "observer",
        "target",
        "detections",
        "ekf_position_rmse_m",
        "odometry_position_rmse_m",
        "ekf_heading_rmse_rad",
        "nees_mean",
        "gated_fraction",
    ):
        assert key in p
    assert (p["observer"], p["target"]) == (5, 2) and p["duration_s"] == pytest.approx(60.0)


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    from chainscout.simulation.cli import main

    assert main(["ekf", "--mrclam", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a directory" in err
    (tmp_path / "d").mkdir()
    folder = write_folder(tmp_path / "d")
    (folder / "Robot3_Odometry.dat").write_text("x")  # robots 3-5 are expected by default
    assert main(["ekf", "--mrclam", str(folder)]) == 2
    assert "Robot3" in capsys.readouterr().err
    for opt, value in (("--step", "inf"), ("--step", "0"), ("--duration", "nan")):
        assert main(["ekf", "--mrclam", str(folder), opt, value]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and opt in err, err


@pytest.mark.parametrize(
    "pair, duration",
    # measured with the calibrated MRCLAM_PARAMS: (1, 2) 300 s NEES inside 0.997, mean 0.9;
    # (5, 2) 300 s 1.00, 1.2; whole runs (3, 5) 0.997, 1.0; (5, 3) 0.997, 1.1; the pairs the
    # heading drift, second-order motion term and restart hypotheses closed: (2, 4) 0.943,
    # 3.2; (3, 1) 0.943, 2.5; (3, 2) 0.986, 1.8
    [
        ((1, 2), 300.0),
        ((5, 2), 300.0),
        ((3, 5), None),
        ((5, 3), None),
        ((2, 4), None),
        ((3, 1), None),
        ((3, 2), None),
    ],
)
def test_calibrated_ekf_is_consistent_on_real_slices(dataset6, pair, duration):
    r = run_pair(dataset6, *pair, duration=duration, lean=True)
    assert r.nees_in_95_fraction >= 0.90 and r.nees_mean <= 6.0
    assert r.ekf_position_rmse_m < r.odometry_position_rmse_m
    assert r.ekf_heading_rmse_rad < r.odometry_heading_rmse_rad


def test_misread_burst_is_undone_on_real_data(dataset6):
    """Pair 3-2: robot 3 reads robot 2 at 3.0 m where it is at 4.7 m three times in a row and
    the track restarts; kept as a second hypothesis the old track wins on robot 2's detections
    of robot 3. Replacing the track outright leaves it confidently wrong for two minutes."""
    from dataclasses import replace

    from chainscout.estimation.datasets.mrclam import MRCLAM_PARAMS

    r = run_pair(dataset6, 3, 2, lean=True)
    plain = run_pair(
        dataset6,
        3,
        2,
        lean=True,
        params=replace(MRCLAM_PARAMS, restart_misassociation_probability=0),
    )
    assert r.reinitialised >= 1 and plain.reinitialised >= 1
    assert r.nees_mean < 3.0 and plain.nees_mean > 50.0
    assert r.ekf_position_rmse_m < 0.7 * plain.ekf_position_rmse_m


def test_cli_calibrate_needs_an_output(capsys):
    from chainscout.simulation.cli import main

    folder = data_path("mrclam", "MRCLAM_Dataset6")
    assert main(["ekf", "--mrclam", str(folder), "--calibrate"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err
