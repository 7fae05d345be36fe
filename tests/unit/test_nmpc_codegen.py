"""Compiled NMPC: the same solutions as the interpreted one, a disk cache keyed by the problem
(rebuilt when it changes, reused otherwise), and the interpreted path with a reason when no
compiler is there."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits, step
from chainscout.core.types import Pose2D, State
from chainscout.planning.local import Obstacles, Reference, make_controller
from chainscout.planning.local.codegen import CompileError, compiled_nlpsol

LIM = KinematicLimits(model="unicycle", v_max=1.0, v_min=0.0, omega_max=1.5, a_max=1.0)
DISCS = Obstacles(centers=[[1.2, 0.2], [2.2, -0.3]], radii=[0.3, 0.3])


@pytest.fixture(autouse=True)
def _auto_compiles(monkeypatch):
    """These tests are about building: "auto" means build (the suite's conftest turns it off)."""
    monkeypatch.delenv("CHAINSCOUT_COMPILE", raising=False)


def _mpc(tmp_path, horizon=4, **kw):
    return make_controller(
        "mpc", LIM, horizon=horizon, stuck=None, k_points=0, k_discs=2,
        cache_dir=str(tmp_path), **kw,
    )  # fmt: skip


def _loop(ctrl, steps=8):
    pose, u = np.zeros(3), np.zeros(3)
    out = []
    for _ in range(steps):
        res = ctrl.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]),
                           Reference(goal=(3.0, 0.0)), DISCS)  # fmt: skip
        out.append((res.command.as_array(), res.iterations, res.status, res.info["compiled"]))
        u = res.command.as_array()
        pose = step(pose, u, ctrl.dt)
    return out


def test_compiled_and_interpreted_give_the_same_solutions(tmp_path):
    comp = _mpc(tmp_path, compiled="on")
    interp = _mpc(tmp_path, compiled="off")
    assert comp.compile_reports[False].compiled and comp.compile_reports[False].reason == "built"
    assert not interp.compile_reports[False].compiled
    a, b = _loop(comp), _loop(interp)
    assert [r[3] for r in a] == [True] * 8 and [r[3] for r in b] == [False] * 8
    assert [r[2] for r in a] == [r[2] for r in b]
    assert [r[1] for r in a] == [r[1] for r in b]  # the same iterates: the same counts
    np.testing.assert_allclose([r[0] for r in a], [r[0] for r in b], atol=1e-9)
    assert a[-1][0][0] > 0.2  # moving: the comparison is not of two standstills


def test_cache_reused_for_the_same_problem_and_rebuilt_for_another(tmp_path):
    first = _mpc(tmp_path, compiled="on").compile_reports[False]
    again = _mpc(tmp_path, compiled="on").compile_reports[False]
    other = _mpc(tmp_path, horizon=5, compiled="on").compile_reports[False]
    assert first.reason == "built" and first.build_s > 0
    assert again.reason == "cached" and again.path == first.path and again.build_s == 0
    assert other.reason == "built" and other.path != first.path
    libs = sorted(p.name for p in (tmp_path / "nlp").iterdir())
    assert len(libs) == 2 and all(n.endswith(".so") for n in libs)  # no temporaries left


def test_no_compiler_falls_back_to_interpreted_with_a_reason(tmp_path, monkeypatch):
    import chainscout.planning.local.codegen as cg

    monkeypatch.setattr(cg, "find_compiler", lambda compiler=None: None)
    c = _mpc(tmp_path)  # "auto"
    rep = c.compile_reports[False]
    assert not rep.compiled and "no C compiler" in rep.reason
    res = c.command(State(Pose2D(0, 0, 0)), Reference(goal=(3.0, 0.0)), DISCS)
    assert res.status == "ok" and res.info["compiled"] is False
    assert "no C compiler" in res.info["compile_reason"]
    with pytest.raises(CompileError, match="no C compiler"):
        _mpc(tmp_path, compiled="on")


def test_build_failure_falls_back_and_leaves_no_library(tmp_path):
    import casadi as ca

    x = ca.SX.sym("x")
    nlp = {"x": x, "f": (x - 1) ** 2}
    opts = {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False}
    fn, rep = compiled_nlpsol("q", "ipopt", nlp, opts, "auto", ("-fno-such-option-here",),
                              tmp_path)  # fmt: skip
    assert not rep.compiled and "failed" in rep.reason
    assert float(fn(x0=0.0)["x"]) == pytest.approx(1.0)
    assert not list((tmp_path / "nlp").glob("*.so"))
    fn, rep = compiled_nlpsol("q", "ipopt", nlp, opts, "auto", ("-O1",), tmp_path)
    assert rep.compiled and float(fn(x0=0.0)["x"]) == pytest.approx(1.0)


_RACE = """
import sys
import casadi as ca
from chainscout.planning.local.codegen import compiled_nlpsol
x = ca.SX.sym("x", 2)
nlp = {"x": x, "f": (x[0] - 1) ** 2 + (x[1] + 2) ** 2 + x[0] * x[1]}
opts = {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False}
fn, rep = compiled_nlpsol("race", "ipopt", nlp, opts, "on", ("-O0",), sys.argv[1])
print(rep.reason, float(fn(x0=[0, 0])["f"]))
"""


def test_concurrent_builds_of_one_key_leave_one_complete_library(tmp_path):
    import subprocess
    import sys

    procs = [
        subprocess.Popen([sys.executable, "-c", _RACE, str(tmp_path)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]  # fmt: skip
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    values = {o[0].split()[1] for o in outs}
    assert len(values) == 1  # both loaded a working library with the same optimum
    assert {o[0].split()[0] for o in outs} <= {"built", "cached"}
    entries = sorted(p.name for p in (tmp_path / "nlp").iterdir())
    assert len(entries) == 1 and entries[0].startswith("race-") and entries[0].endswith(".so")


def test_cache_dir_precedence(tmp_path, monkeypatch):
    from pathlib import Path

    from chainscout.planning.local.codegen import cache_dir

    monkeypatch.delenv("CHAINSCOUT_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "chainscout"
    monkeypatch.setenv("CHAINSCOUT_CACHE_DIR", str(tmp_path / "own"))
    assert cache_dir() == tmp_path / "own"
    assert cache_dir(tmp_path / "param") == tmp_path / "param"
    monkeypatch.delenv("CHAINSCOUT_CACHE_DIR")
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_dir() == Path.home() / ".cache" / "chainscout"


def test_params_validate_the_compiled_fields():
    from chainscout.planning.local import NMPCParams

    assert NMPCParams().compiled == "auto" and NMPCParams().compile_flags == ("-O1",)
    assert NMPCParams(compile_flags="-O2 -fno-math-errno").compile_flags == (
        "-O2", "-fno-math-errno",
    )  # fmt: skip
    with pytest.raises(ValueError, match="compiled must be one of"):
        NMPCParams(compiled="yes")


def test_the_environment_decides_what_auto_means(tmp_path, monkeypatch):
    from chainscout.core.errors import ConfigError

    monkeypatch.setenv("CHAINSCOUT_COMPILE", "off")
    rep = _mpc(tmp_path).compile_reports[False]  # "auto"
    assert not rep.compiled and "CHAINSCOUT_COMPILE" in rep.reason
    assert _mpc(tmp_path, compiled="on").compile_reports[False].compiled  # explicit wins
    monkeypatch.setenv("CHAINSCOUT_COMPILE", "auto")
    assert _mpc(tmp_path).compile_reports[False].compiled
    monkeypatch.setenv("CHAINSCOUT_COMPILE", "sometimes")
    with pytest.raises(ConfigError, match="CHAINSCOUT_COMPILE"):
        _mpc(tmp_path)
