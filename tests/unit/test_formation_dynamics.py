"""Error dynamics: closed form vs CasADi derivation vs finite differences; paper's Eq. 7 is off."""

import casadi as ca
import numpy as np
import pytest

from chainscout.core.kinematics import step
from chainscout.core.se2 import relative
from chainscout.formation.dynamics import (
    casadi_error_rates,
    derive_error_rates,
    error_rates,
    follower_errors_from,
    linearise,
    paper_eq7_rates,
    tracking_error_rates,
    tracking_reference,
    virtual_velocity,
)
from chainscout.formation.virtual import FormationOffset


@pytest.mark.parametrize("model", ["unicycle", "mecanum"])
def test_closed_form_equals_symbolic_derivation(model):
    f = derive_error_rates(model)
    rng = np.random.default_rng(2)
    for _ in range(100):
        ql, qf = rng.uniform(-4, 4, 3), rng.uniform(-4, 4, 3)
        ul, uf = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        off = FormationOffset(rng.uniform(0, 3), rng.uniform(-np.pi, np.pi))
        sym = np.asarray(f(ql, qf, ul, uf, off.d_lv, off.phi_lv)).ravel()
        e = follower_errors_from(ql, qf, off)
        closed = error_rates(e, uf, ul, off, model)
        np.testing.assert_allclose(closed, sym, atol=1e-10)
        cas = np.asarray(
            ca.DM(casadi_error_rates(ca.DM(e), ca.DM(uf), ca.DM(ul), off.d_lv, off.phi_lv, model))
        ).ravel()
        np.testing.assert_allclose(cas, closed, atol=1e-12)


def _simulate(model, off, h=5e-4, duration=1.5):
    """Leader and follower with time-varying commands; true error trajectory at step h."""
    n = int(duration / h)
    t = np.arange(n) * h
    ul = np.stack([0.6 + 0.2 * np.sin(t), 0.0 * t, 0.5 * np.cos(1.3 * t)], axis=1)
    uf = np.stack([0.4 + 0.3 * np.cos(2 * t), 0.3 * np.sin(t), -0.4 + 0.6 * np.sin(0.7 * t)], 1)
    lp, fp = np.array([0.0, 0.0, 0.3]), np.array([-1.0, 0.5, -0.4])
    errs, rates, paper = [], [], []
    for k in range(n):
        e = follower_errors_from(lp, fp, off)
        errs.append(e)
        rates.append(error_rates(e, uf[k], ul[k], off, model))
        paper.append(paper_eq7_rates(lp, fp, uf[k], ul[k], off))
        lp = step(lp, ul[k], h, "mecanum")  # leader with vy = 0: a unicycle
        fp = step(fp, uf[k], h, model)
    return t, np.unwrap(np.asarray(errs), axis=0), np.asarray(rates), np.asarray(paper)


@pytest.mark.parametrize("model", ["unicycle", "mecanum"])
def test_error_rates_match_finite_differences(model):
    off = FormationOffset(1.2, 2.5)
    t, e, rates, paper = _simulate(model, off)
    fd = np.gradient(e, t, axis=0)[5:-5]
    err = np.abs(fd - rates[5:-5]).max()
    assert err < 2e-3
    # the paper's Eq. 7 is off by O(omega_L d_LV) (only the heading row is right)
    paper_err = np.abs(fd - paper[5:-5]).max(axis=0)
    assert paper_err[0] > 0.2 and paper_err[1] > 0.02
    assert paper_err[2] < 2e-3


def test_paper_eq7_wrong_even_in_simplest_case():
    # leader on an arc, follower exactly on its virtual robot to the leader's left
    off = FormationOffset(1.0, np.pi / 2)  # virtual robot to the left
    lp = np.zeros(3)
    fp = np.array([0.0, 1.0, 0.0])
    ul = np.array([1.0, 0.0, 0.5])
    uf = np.array([0.0, 0.0, 0.0])
    e = follower_errors_from(lp, fp, off)
    np.testing.assert_allclose(e, 0.0, atol=1e-12)
    # the virtual robot on the inside of the turn moves slower: v_L - omega_L d_LV = 0.5 m/s
    np.testing.assert_allclose(error_rates(e, uf, ul, off)[0], 0.5)
    assert paper_eq7_rates(lp, fp, uf, ul, off)[0] == pytest.approx(1.5)


def test_virtual_velocity_and_course_reference():
    off = FormationOffset(1.0, np.pi)  # straight behind
    np.testing.assert_allclose(virtual_velocity([0.5, 0.0, 0.2], off), [0.5, -0.2, 0.2], atol=1e-12)
    ref = tracking_reference([0, 0, 0], [0.5, 0.0, 0.2], off, "unicycle")
    assert ref.v == pytest.approx(np.hypot(0.5, 0.2))
    assert ref.pose[2] == pytest.approx(np.arctan2(-0.2, 0.5))
    rev = tracking_reference([0, 0, 0], [-0.5, 0.0, 0.0], off, "unicycle")
    assert rev.v == pytest.approx(-0.5) and rev.direction == -1
    assert rev.pose[2] == pytest.approx(0.0)
    mec = tracking_reference([0, 0, 0], [0.5, 0.0, 0.2], off, "mecanum")
    assert (mec.v, mec.vy, mec.pose[2]) == pytest.approx((0.5, -0.2, 0.0))


def test_course_reference_errors_follow_classic_dynamics():
    """Along a leader arc the course-frame errors obey the unicycle tracking form."""
    off = FormationOffset(1.0, np.pi)
    h, n = 5e-4, 2000
    lp, fp = np.zeros(3), np.array([-2.0, 0.5, 0.4])
    ul = np.array([0.5, 0.0, 0.3])
    uf = np.array([0.6, 0.0, 0.1])
    es, rs = [], []
    for _ in range(n):
        ref = tracking_reference(lp, ul, off, "unicycle", leader_acc=np.zeros(3))
        e = relative(fp, ref.pose)
        es.append(e)
        rs.append(tracking_error_rates(e, uf, ref, "unicycle"))
        lp, fp = step(lp, ul, h), step(fp, uf, h)
    fd = np.gradient(np.unwrap(np.asarray(es), axis=0), h, axis=0)[5:-5]
    assert np.abs(fd - np.asarray(rs)[5:-5]).max() < 2e-3


def test_linearisation_is_jacobian_of_error_dynamics():
    v_r, w_r = 0.7, 0.3
    e, u = ca.SX.sym("e", 3), ca.SX.sym("u", 2)
    ref_v = v_r
    v = ref_v * ca.cos(e[2]) + u[0]
    w = w_r + u[1]
    f = ca.vertcat(ref_v * ca.cos(e[2]) - v + w * e[1], ref_v * ca.sin(e[2]) - w * e[0], w_r - w)
    a_sym = np.asarray(ca.Function("a", [e, u], [ca.jacobian(f, e)])(0, 0))
    b_sym = np.asarray(ca.Function("b", [e, u], [ca.jacobian(f, u)])(0, 0))
    a, b = linearise(v_r, w_r, "unicycle")
    np.testing.assert_allclose(a, a_sym, atol=1e-12)
    np.testing.assert_allclose(b, b_sym, atol=1e-12)
