"""planar2r against the textbook closed form (Siciliano et al., Robotics, eq. 7.82)."""

from __future__ import annotations

import numpy as np
import sympy as sp

from forcectrl import load_model
from modelgen.derive import derive_sympy
from tests.helpers import random_states


def _params(spec):
    j1, j2 = spec.joints
    a1, a2 = j1.a, j2.a
    l1, l2 = a1 + j1.com[0], a2 + j2.com[0]  # com is given in the frame at the link's far end
    return dict(a1=a1, l1=l1, l2=l2, m1=j1.mass, m2=j2.mass, I1=j1.inertia[2], I2=j2.inertia[2],
                k1=j1.rotor_inertia, k2=j2.rotor_inertia, g=-spec.gravity[1])


def closed_form(p, q, qd):
    """B, C, g of the planar two-link arm with rotor inertia on the diagonal."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m2, l2, a1 = p["m2"], p["l2"], p["a1"]
    b11 = (p["I1"] + p["m1"] * p["l1"] ** 2 + p["k1"] + p["I2"]
           + m2 * (a1**2 + l2**2 + 2 * a1 * l2 * c2))
    b12 = p["I2"] + m2 * (l2**2 + a1 * l2 * c2)
    b22 = p["I2"] + m2 * l2**2 + p["k2"]
    h = -m2 * a1 * l2 * s2
    C = np.array([[h * qd[1], h * (qd[0] + qd[1])], [-h * qd[0], 0.0]])
    g2 = m2 * l2 * p["g"] * np.cos(q[0] + q[1])
    g1 = (p["m1"] * p["l1"] + m2 * a1) * p["g"] * np.cos(q[0]) + g2
    return np.array([[b11, b12], [b12, b22]]), C, np.array([g1, g2])


def test_generated_planar2r_matches_closed_form(specs):
    spec = specs["planar2r"]
    p = _params(spec)
    model = load_model("planar2r")
    for q, qd in random_states(2, 100, seed=7):
        B, C, g = closed_form(p, q, qd)
        np.testing.assert_allclose(model.B(q), B, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.C(q, qd), C, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.g(q), g, rtol=1e-12, atol=1e-12)
        d = [j.viscous * v + j.coulomb * np.tanh(v / j.coulomb_velocity)
             for j, v in zip(spec.joints, qd, strict=True)]
        np.testing.assert_allclose(model.friction(qd), d, rtol=1e-13, atol=1e-13)


def test_sympy_form_simplifies_to_closed_form(specs):
    """The SymPy derivation, simplified entry by entry, is the textbook expression exactly."""
    spec = specs["planar2r"]
    m = derive_sympy(spec)
    q1, q2 = m.q
    qd1, qd2 = m.qd
    p = {k: sp.nsimplify(v, rational=True) for k, v in _params(spec).items()}
    h = -p["m2"] * p["a1"] * p["l2"] * sp.sin(q2)
    expect_B12 = p["I2"] + p["m2"] * (p["l2"] ** 2 + p["a1"] * p["l2"] * sp.cos(q2))
    expect_C = sp.Matrix([[h * qd2, h * (qd1 + qd2)], [-h * qd1, 0]])
    expect_g2 = p["m2"] * p["l2"] * p["g"] * sp.cos(q1 + q2)
    assert sp.simplify(sp.trigsimp(m.B[0, 1]) - expect_B12) == 0
    assert sp.simplify(sp.trigsimp(m.g[1]) - expect_g2) == 0
    for i in range(2):
        for j in range(2):
            assert sp.simplify(sp.trigsimp(sp.expand(m.C[i, j] - expect_C[i, j]))) == 0
