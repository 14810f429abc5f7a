"""Structural properties of the generated model at random states (shipped and test arms)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from modelgen.derive import derive_casadi
from tests.helpers import random_states

ROBOTS = ["planar2r", "puma3", "puma560", "smart3", "rprr_modified", "arm7_standard",
          "dense3", "dense7"]


@pytest.fixture(scope="module")
def funcs(specs):
    out = {}
    for robot in ROBOTS:
        m = derive_casadi(specs[robot])
        # Bdot by exact forward-mode differentiation of the generated B expression
        Bdot = ca.jtimes(m.B, m.q, m.qd)
        out[robot] = ca.Function("f", [m.q, m.qd], [m.B, m.C, Bdot, m.p, m.J])
    return out


@pytest.mark.parametrize("robot", ROBOTS)
def test_inertia_symmetric_positive_definite(robot, funcs, specs):
    for q, qd in random_states(specs[robot].n, 100, seed=1):
        B = np.array(funcs[robot](q, qd)[0])
        np.testing.assert_allclose(B, B.T, rtol=0, atol=1e-14 * np.abs(B).max())
        assert np.linalg.eigvalsh(B).min() > 0


@pytest.mark.parametrize("robot", ROBOTS)
def test_bdot_minus_2c_is_skew(robot, funcs, specs):
    for q, qd in random_states(specs[robot].n, 100, seed=2):
        _, C, Bdot, _, _ = (np.array(x) for x in funcs[robot](q, qd))
        N = Bdot - 2 * C
        assert np.abs(N + N.T).max() < 1e-11 * max(1.0, np.abs(N).max())
        x = np.random.default_rng(0).normal(size=specs[robot].n)
        assert abs(x @ N @ x) < 1e-11 * max(1.0, np.abs(N).max()) * (x @ x)


@pytest.mark.parametrize("robot", ROBOTS)
def test_jacobian_is_derivative_of_fk(robot, funcs, specs):
    n, h = specs[robot].n, 1e-6
    for q, qd in random_states(n, 100, seed=3):
        J = np.array(funcs[robot](q, qd)[4])
        fd = np.zeros((3, n))
        for k in range(n):
            e = np.zeros(n)
            e[k] = h
            fd[:, k] = (np.array(funcs[robot](q + e, qd)[3]) -
                        np.array(funcs[robot](q - e, qd)[3])).ravel() / (2 * h)
        np.testing.assert_allclose(J, fd, rtol=0, atol=1e-8)
