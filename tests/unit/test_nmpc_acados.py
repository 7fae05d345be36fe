"""acados behind the NMPC (``solver="acados"``): a typed error naming the install when acados
is missing; where it is installed (``CHAINSCOUT_ACADOS_PATH``), a small closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from chainscout.core.kinematics import KinematicLimits, step
from chainscout.core.types import Pose2D, State
from chainscout.planning.local import Obstacles, Reference, make_controller
from chainscout.planning.local import acados_support as acs
from chainscout.planning.local.acados_support import AcadosUnavailable, acados_available

LIM = KinematicLimits(model="unicycle", v_max=1.0, v_min=0.0, omega_max=1.5, a_max=1.0)
DISCS = Obstacles(centers=[[1.2, 0.25]], radii=[0.3])


def test_missing_acados_is_a_typed_error_that_says_how_to_install(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_acados(name, *a, **k):
        if name == "acados" or name.startswith("acados."):
            raise ImportError("No module named 'acados'")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_acados)
    monkeypatch.setattr(acs, "_LOADED", {})
    monkeypatch.delenv(acs.ACADOS_ENV, raising=False)
    with pytest.raises(AcadosUnavailable, match="comma-deps-acados") as e:
        make_controller("mpc", LIM, horizon=3, solver="acados", stuck=None)
    assert isinstance(e.value, ImportError)  # also an ImportError for callers that expect one
    monkeypatch.setenv(acs.ACADOS_ENV, "/nonexistent/dir")
    with pytest.raises(AcadosUnavailable, match="holds no 'acados' package"):
        make_controller("mpc", LIM, horizon=3, solver="acados", stuck=None)


_OK, _WHY = acados_available()


@pytest.mark.skipif(not _OK, reason=f"acados not installed: {_WHY}")
def test_acados_solves_the_same_problem_as_fatrop(tmp_path):
    runs = {}
    for solver in ("acados", "fatrop"):
        ctrl = make_controller(
            "mpc", LIM, horizon=4, solver=solver, stuck=None, k_points=0, k_discs=1,
            cache_dir=str(tmp_path),
        )  # fmt: skip
        pose, u = np.zeros(3), np.zeros(3)
        cmds, statuses = [], []
        for _ in range(15):
            res = ctrl.command(State(Pose2D.from_array(pose), v=u[0], omega=u[2]),
                               Reference(goal=(3.0, 0.0)), DISCS)  # fmt: skip
            assert res.info["solver"] == solver
            statuses.append(res.status)
            u = res.command.as_array()
            cmds.append(u)
            pose = step(pose, u, ctrl.dt)
        runs[solver] = (np.array(cmds), pose, statuses)
    (ca, pa, sa), (cf, pf, sf) = runs["acados"], runs["fatrop"]
    assert sa == sf == ["ok"] * 15
    # SQP and the interior point method converge to the same optimum (to their tolerances)
    np.testing.assert_allclose(ca, cf, atol=5e-3)
    np.testing.assert_allclose(pa, pf, atol=5e-3)
    assert pf[0] > 0.3  # it moved: not a comparison of two standstills
