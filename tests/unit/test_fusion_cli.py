"""``chainscout fuse`` and ``chainscout bench fusion`` end to end."""

from __future__ import annotations

import json

import pytest

from chainscout.simulation.cli import main
from tests.conftest import data_path


def test_fuse_command_json_and_files(tmp_path, capsys):
    log = data_path("carmen", "intel-corrected.log.gz")
    rc = main(
        ["fuse", "--carmen", str(log), "--views", "8", "--pose-noise", "0.2", "3"]
        + ["--seed", "0", "--json", "--out", str(tmp_path)]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "views",
        "translation_error_before_m",
        "translation_error_after_m",
        "rotation_error_before_rad",
        "rotation_error_after_rad",
        "points",
        "crispness_before_m",
        "crispness_after_m",
    ):
        assert key in out
    assert out["views"] == 8 and out["points"] > 500
    assert out["pose_noise"]["sigma_theta_rad"] == pytest.approx(0.05236, abs=1e-4)
    assert out["translation_error_after_m"] < out["translation_error_before_m"]
    assert len(out["corrections"]) == 8
    for ext in ("ply", "pcd", "png"):
        assert (tmp_path / f"fused.{ext}").stat().st_size > 0


def test_fuse_command_bad_inputs(tmp_path, capsys):
    bad = tmp_path / "bad.log"
    bad.write_text("FLASER 3 1 2\n")
    assert main(["fuse", "--carmen", str(bad), "--views", "2"]) == 2
    err = capsys.readouterr().err
    assert "bad.log:1" in err and len(err.strip().splitlines()) == 1
    assert main(["fuse", "--carmen", str(tmp_path / "missing.log")]) == 2
    log = data_path("carmen", "intel-corrected.log.gz")
    assert main(["fuse", "--carmen", str(log), "--pose-noise", "-1", "3"]) == 2
    assert "pose-noise" in capsys.readouterr().err
    for opt, value in (("--spacing", "nan"), ("--spacing", "-1"), ("--sensor-height", "inf")):
        assert main(["fuse", "--carmen", str(log), opt, value]) == 2
        err = capsys.readouterr().err
        assert opt in err and len(err.strip().splitlines()) == 1
    taken = tmp_path / "taken"
    taken.write_text("x")
    assert main(["fuse", "--carmen", str(log), "--views", "2", "--out", str(taken)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "not a directory" in err and len(err.strip().splitlines()) == 1
    assert taken.read_text() == "x"


def test_bench_fusion_quick(capsys):
    assert main(["bench", "fusion", "--quick", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    rows = {r["metric"]: r for r in rep["results"]}
    assert rows["fuse_ms_median"]["value"] > 0
    assert rows["fuse_ms_median"]["peer"] == "open3d_icp_chain"
    assert rows["fuse_ms_median"]["ratio"] is not None


def test_fuse_command_single_view_is_strict_json(capsys):
    log = data_path("carmen", "intel-corrected.log.gz")
    assert main(["fuse", "--carmen", str(log), "--views", "1", "--json"]) == 0
    raw = capsys.readouterr().out
    out = json.loads(raw, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert out["status"] == "single view: no registration"
    assert out["gauge"] == "none"
    assert out["translation_error_before_m"] == out["translation_error_after_m"] > 0
    assert out["crispness_after_m"] is None
