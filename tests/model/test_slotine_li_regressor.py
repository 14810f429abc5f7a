"""Slotine and Li's regressor ``Y(q, qd, qd_r, qdd_r)`` (issue 35) against Pinocchio:
``Y theta = rnea`` at ``qd_r = qd`` and ``Y theta = B qdd_r + C(q, qd) qd_r + g`` with
Pinocchio's crba and computeCoriolisMatrix; the grouping ``C(q, qd) qd`` (or a plain
Newton-Euler at ``qd_r``) is told apart, and ``Bdot - 2C`` read off the regressor is skew."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from forcectrl import load_model
from tests.helpers import SHIPPED, SHIPPED_URDF
from tests.model.test_regressor import _pinocchio

ARMS = [r for r in SHIPPED if r != "planar2r"] + ["planar2r"]


def _friction(model, qd):
    return np.asarray(model.friction(qd))


def _states(n, count=8, seed=3):
    rng = np.random.default_rng(seed)
    return [tuple(rng.uniform(-2.5, 2.5, n) for _ in range(4)) for _ in range(count)]


def _pin_terms(pm, pd, q, qd):
    B = pin.crba(pm, pd, q)
    B = np.triu(B) + np.triu(B, 1).T
    return B, pin.computeCoriolisMatrix(pm, pd, q, qd).copy(), \
        pin.computeGeneralizedGravity(pm, pd, q).copy()


@pytest.mark.parametrize("robot", ARMS)
def test_slotine_li_regressor_against_pinocchio(robot):
    m = load_model(robot)
    pm, _ = _pinocchio(robot)
    pd = pm.createData()
    theta = m.parameters.values
    for q, qd, qd_r, qdd_r in _states(m.n):
        Y = m.regressor_sl(q, qd, qd_r, qdd_r)
        assert Y.shape == (m.n, 13 * m.n)
        fr = _friction(m, qd)
        # at qd_r = qd it is inverse dynamics, to 1e-12 of the torques (a URDF arm: its
        # generated model and Pinocchio's parse of the file differ by 1e-11, so 1e-9 there
        # and 1e-12 against the model's own rnea)
        rnea = pin.rnea(pm, pd, q, qd, qdd_r) + fr
        got = m.regressor_sl(q, qd, qd, qdd_r) @ theta
        scale = max(1.0, np.abs(rnea).max())
        assert np.abs(got - rnea).max() <= (1e-9 if robot in SHIPPED_URDF else 1e-12) * scale
        own = m.rnea(q, qd, qdd_r) + fr
        assert np.abs(got - own).max() <= 1e-12 * scale
        # B qdd_r + C(q, qd) qd_r + g with Pinocchio's Coriolis matrix, to 1e-9
        B, C, g = _pin_terms(pm, pd, q, qd)
        ref = B @ qdd_r + C @ qd_r + g + fr
        scale = max(1.0, np.abs(ref).max())
        assert np.abs(Y @ theta - ref).max() <= 1e-9 * scale
        # the wrong grouping C(q, qd) qd differs by far more than the tolerance
        wrong = B @ qdd_r + C @ qd + g + fr
        assert np.abs(wrong - ref).max() > 1e-3 * scale
        # and so does a plain Newton-Euler at the reference velocity, C(q, qd_r) qd_r
        plain = pin.rnea(pm, pd, q, qd_r, qdd_r) + fr
        assert np.abs(plain - ref).max() > 1e-3 * scale


@pytest.mark.parametrize("robot", ["smart3", "panda"])
def test_bdot_minus_2c_from_the_regressor_is_skew(robot):
    """C(q, qd) read column by column off the regressor (qd_r = e_j, qdd_r = 0, gravity
    removed) satisfies Bdot - 2C skew, Bdot by central differences of Pinocchio's crba."""
    m = load_model(robot)
    pm, _ = _pinocchio(robot)
    pd = pm.createData()
    theta = m.parameters.values
    n = m.n
    rng = np.random.default_rng(7)
    q, qd = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    zero = np.zeros(n)
    g = m.regressor_sl(q, qd, zero, zero) @ theta
    C = np.column_stack([m.regressor_sl(q, qd, e, zero) @ theta - g for e in np.eye(n)])
    h = 1e-6

    def B(x):
        b = pin.crba(pm, pd, x)
        return np.triu(b) + np.triu(b, 1).T

    Bdot = (B(q + h * qd) - B(q - h * qd)) / (2 * h)
    N = Bdot - 2 * C
    assert np.abs(N + N.T).max() <= 1e-6 * max(1.0, np.abs(Bdot).max())


@pytest.mark.parametrize("robot", ARMS)
def test_slotine_li_function_gives_y_theta_and_y_transpose_s(robot):
    """The generated slotine_li (either form) against the regressor: Y theta at random
    parameters, and Y^T s."""
    m = load_model(robot)
    f = m.functions["slotine_li"]
    rng = np.random.default_rng(8)
    for q, qd, qd_r, qdd_r in _states(m.n, 4):
        theta, s = rng.normal(size=13 * m.n), rng.normal(size=m.n)
        Y = m.regressor_sl(q, qd, qd_r, qdd_r)
        tau, grad = (np.array(v).ravel() for v in f(q, qd, qd_r, qdd_r, theta, s))
        np.testing.assert_allclose(tau, Y @ theta, rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(Y @ theta).max()))
        np.testing.assert_allclose(grad, Y.T @ s, rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(Y.T @ s).max()))
    assert m.manifest["functions"]["slotine_li"]["form"] in ("regressor", "parametric")
