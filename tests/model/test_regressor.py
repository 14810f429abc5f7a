"""The regressor and base parameters of issue 22 against independent references: the
model's own rnea and friction, Pinocchio's ``computeJointTorqueRegressor`` (its rank with
rotor, viscous and Coulomb columns) and its rnea at random physical parameters."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from forcectrl import load_model
from modelgen.base import BaseParameterError, base_parameters
from modelgen.robot import load_robot
from modelgen.spec import load_spec
from tests.helpers import SHIPPED, SHIPPED_URDF, spec_path
from tests.pinocchio_ref import PinocchioArm, urdf_model

QUICK_ARMS = [*SHIPPED, "rprr_modified", "arm7_standard", "dense3"]
SLOW_ARMS = ["dense5", "dense6", "dense7"]
#: issue 22's reference: SVD rank of Pinocchio's regressor (inertial), + rotor, + viscous and
#: Coulomb, all
TABLE = {"smart3": (15, 16, 21, 22), "puma560": (36, 40, 48, 52), "panda": (43, 48, 57, 62),
         "ur5": (36, 40, 48, 52)}


def _model(name, test_arms):
    return load_model(name if name in SHIPPED else test_arms(name))


def _states(n, count, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-np.pi, np.pi, (count, n)), rng.normal(0, 1.5, (count, n)),
            rng.normal(0, 3, (count, n)))


def _check_identity(m):
    Q, QD, QDD = _states(m.n, 100)
    Y = m.regressor(Q, QD, QDD)
    theta = m.parameters.values
    tau = m.rnea(Q, QD, QDD) + m.friction(QD)
    scale = np.abs(tau).max()
    np.testing.assert_allclose(Y @ theta, tau, rtol=0, atol=1e-10 * scale)
    rng = np.random.default_rng(1)
    b = m.base_parameters
    Yb = m.base_regressor(Q, QD, QDD)
    for _ in range(3):
        th = rng.normal(size=theta.size)
        ref = Y @ th
        np.testing.assert_allclose(Yb @ (b.map @ th), ref, rtol=0,
                                   atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize("robot", QUICK_ARMS)
def test_regressor_gives_rnea_plus_friction_and_the_base_regressor_the_same(robot, test_arms):
    _check_identity(_model(robot, test_arms))


@pytest.mark.slow
@pytest.mark.parametrize("robot", SLOW_ARMS)
def test_regressor_identities_dense(robot, test_arms):
    _check_identity(_model(robot, test_arms))


def _pinocchio(robot):
    """Pinocchio's model of the arm: its own URDF parser (reduced to the chain) for a URDF
    robot, tests/pinocchio_ref.py's for a DH spec."""
    chain = load_robot(spec_path(robot))
    if chain.front_end == "urdf":
        return urdf_model(chain), chain
    return PinocchioArm(load_spec(spec_path(robot))).model, chain


def _pinocchio_ranks(robot) -> tuple[int, ...]:
    """SVD ranks (1e-8 relative) of Pinocchio's regressor stacked at random states: inertial
    only, + rotor, + viscous and Coulomb, all."""
    model, chain = _pinocchio(robot)
    data, n = model.createData(), model.nv
    vc = [j.coulomb_velocity for j in chain.joints]
    blocks = {"inertial": [], "rotor": [], "friction": []}
    for q, qd, qdd in zip(*_states(n, max(30, 60 // n + 10), seed=5), strict=True):
        blocks["inertial"].append(pin.computeJointTorqueRegressor(model, data, q, qd, qdd).copy())
        blocks["rotor"].append(np.diag(qdd))
        blocks["friction"].append(np.hstack([np.diag(qd), np.diag(np.tanh(qd / vc))]))
    W = {k: np.vstack(v) for k, v in blocks.items()}

    def rank(*parts):
        A = np.hstack([W[p] for p in parts])
        s = np.linalg.svd(A, compute_uv=False)
        return int(np.sum(s > 1e-8 * s[0]))

    return (rank("inertial"), rank("inertial", "rotor"), rank("inertial", "friction"),
            rank("inertial", "rotor", "friction"))


@pytest.mark.parametrize("robot", [*SHIPPED, "rprr_modified", "arm7_standard", "dense3",
                                   "dense5"])
def test_base_parameter_count_is_pinocchios_rank(robot, test_arms):
    m = _model(robot, test_arms)
    ranks = _pinocchio_ranks(robot)
    if robot in TABLE:
        assert ranks == TABLE[robot]
    b = m.base_parameters
    assert len(b.names) == ranks[-1] == m.base_regressor(*(x[0] for x in _states(m.n, 1))
                                                         ).shape[1]
    assert b.singular_values[0] / max(b.singular_values[1], 1e-300) > 1e4  # a clear gap


def _random_physical(rng, joints):
    """Joints with random masses, centres of mass, inertias (triangle inequality) and
    friction."""
    out = []
    for j in joints:
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        d = rng.uniform(0.01, 0.2, 3)
        d[2] = rng.uniform(abs(d[0] - d[1]) + 1e-3, d[0] + d[1])  # principal moments
        Ic = R @ np.diag(d) @ R.T
        out.append(dataclasses.replace(
            j, mass=float(rng.uniform(0.5, 5)), com=tuple(rng.uniform(-0.2, 0.2, 3)),
            inertia=(Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2], Ic[1, 2]),
            rotor_inertia=float(rng.uniform(0, 1)), viscous=float(rng.uniform(0, 2)),
            coulomb=float(rng.uniform(0, 2))))
    return out


def _theta(joints) -> np.ndarray:
    """Standard parameters by hand: m, m c, I about the link origin (Ixx Ixy Iyy Ixz Iyz Izz),
    rotor, viscous, Coulomb."""
    out = []
    for j in joints:
        m, c = j.mass, np.array(j.com)
        A = j.inertia_matrix + m * (c @ c * np.eye(3) - np.outer(c, c))
        out += [m, *(m * c), A[0, 0], A[0, 1], A[1, 1], A[0, 2], A[1, 2], A[2, 2],
                j.rotor_inertia, j.viscous, j.coulomb]
    return np.array(out)


@pytest.mark.parametrize("robot", ["smart3", "puma560", "panda", "rprr_modified",
                                   "arm7_standard"])
def test_regressor_matches_pinocchio_at_random_parameters_dh(robot, test_arms):
    m = _model(robot, test_arms)
    spec = load_spec(spec_path(robot))
    rng = np.random.default_rng(3)
    joints = _random_physical(rng, spec.joints)
    arm = PinocchioArm(dataclasses.replace(spec, joints=tuple(joints)))
    th = _theta(joints)
    for q, qd, qdd in zip(*_states(m.n, 20, seed=4), strict=True):
        ref = pin.rnea(arm.model, arm.data, q, qd, qdd) + np.array(
            [j.viscous * v + j.coulomb * np.tanh(v / j.coulomb_velocity)
             for j, v in zip(joints, qd, strict=True)])
        np.testing.assert_allclose(m.regressor(q, qd, qdd) @ th, ref, rtol=0,
                                   atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize("robot", SHIPPED_URDF)
def test_regressor_matches_pinocchio_at_random_parameters_urdf(robot):
    """Pinocchio's joint frames are the URDF child links' frames, the link frames of the
    parameters."""
    m = load_model(robot)
    model, chain = _pinocchio(robot)
    rng = np.random.default_rng(6)
    joints = _random_physical(rng, chain.joints)
    for i, j in enumerate(joints):
        model.inertias[i + 1] = pin.Inertia(j.mass, np.array(j.com), j.inertia_matrix)
    model.armature = np.array([j.rotor_inertia for j in joints])
    data = model.createData()
    th = _theta(joints)
    for q, qd, qdd in zip(*_states(m.n, 20, seed=7), strict=True):
        ref = pin.rnea(model, data, q, qd, qdd) + np.array(
            [j.viscous * v + j.coulomb * np.tanh(v / j.coulomb_velocity)
             for j, v in zip(joints, qd, strict=True)])
        np.testing.assert_allclose(m.regressor(q, qd, qdd) @ th, ref, rtol=0,
                                   atol=1e-10 * np.abs(ref).max())


def _evaluate(expr: str, values: dict[str, float]) -> float:
    """A base parameter's expression (``Izz1 + 0.18645 m3 - 3/2 Ixx2 + 1/4 pi m2``)
    evaluated."""
    total = 0.0
    for term in expr.replace(" - ", " + -").split(" + "):
        sign = -1.0 if term.startswith("-") else 1.0
        *coef, name = term.lstrip("-").split(" ")
        c = 1.0
        if coef:
            num = coef[0]
            c = float(num.split("/")[0]) / float(num.split("/")[1]) if "/" in num else float(num)
            c *= np.pi if coef[-1] == "pi" else 1.0
        total += sign * c * values[name]
    return total


@pytest.mark.parametrize("robot", ["smart3", "puma560", "panda", "ur5"])
def test_expressions_read_as_the_map(robot):
    m = load_model(robot)
    p, b = m.parameters, m.base_parameters
    values = dict(zip(p.names, p.values, strict=True))
    for name, expr, beta in zip(b.names, b.expressions, b.values, strict=True):
        assert abs(_evaluate(expr, values) - beta) <= 1e-8 * max(1.0, abs(beta)), (name, expr)
    np.testing.assert_allclose(b.map[:, b.columns], np.eye(len(b.names)), atol=0)
    np.testing.assert_allclose(b.map @ p.values, b.values, rtol=1e-12, atol=1e-14)


def test_puma560_groups_are_khalils():
    """The wrist of the Puma 560 groups as Khalil's rules say (last link: XXR = XX - YY;
    a link's MZ into the one before it along a common axis)."""
    b = load_model("puma560").base_parameters
    ex = dict(zip(b.names, b.expressions, strict=True))
    assert ex["Ixx6R"] == "Ixx6 - Iyy6"
    assert ex["mz5R"] == "mz5 + mz6"
    assert ex["Ixx5R"] == "Ixx5 - Izz5 + Iyy6"
    assert "mx2R" in ex and ex["mx2R"].startswith("0.4318 m2 + mx2")  # a2 m2, exact
    # link 1 turns about the vertical: only its inertia about that axis is seen
    assert {"m1", "mx1", "my1", "mz1", "Ixx1", "Ixy1", "Ixz1", "Iyz1", "Izz1"} == set(
        b.no_effect)


def test_no_effect_parameters_move_no_torque():
    m = load_model("puma560")
    p, b = m.parameters, m.base_parameters
    Q, QD, QDD = _states(m.n, 30)
    Y = m.regressor(Q, QD, QDD)
    for name in b.no_effect:
        assert not np.any(Y[:, :, p.names.index(name)])
    assert np.all(b.map[:, [p.names.index(k) for k in b.no_effect]] == 0)


def test_an_unclear_rank_is_refused():
    """A column that is another plus 1e-7 of something independent: kept, but too close to
    the rank threshold to be told from noise."""
    x = ca.SX.sym("x", 2)
    f = ca.Function("Y", [x, x * 0 + ca.SX.sym("v", 2), ca.SX.sym("a", 2)],
                    [ca.horzcat(ca.vertcat(ca.sin(x[0]), x[1]),
                                ca.vertcat(ca.cos(x[0]), x[1] ** 2),
                                ca.vertcat(ca.sin(x[0]) + 1e-7 * ca.cos(2 * x[0]),
                                           x[1] + 1e-7 * x[1] ** 3))])
    with pytest.raises(BaseParameterError, match="no clear rank.*smallest kept"):
        base_parameters(f, ["a", "b", "c"], np.ones(3))


def test_the_puma560_regressor_gives_the_published_torques(tmp_path):
    """Y theta on the classic Puma 560 data gives Corke's published gravity, Coriolis and
    inertial torques (the values tests/modelgen/test_inertia_check.py checks B, C, g against)."""
    from modelgen.cli import main as modelgen_main
    from tests.modelgen.test_inertia_check import (
        C_PUBLISHED,
        G_PUBLISHED,
        ITORQUE_PUBLISHED,
        QD,
        QN,
        ROUNDING,
        _classic_text,
    )

    spec = tmp_path / "puma560_classic.yaml"
    spec.write_text(_classic_text("warn"))
    assert modelgen_main(["generate", str(spec), "--out", str(tmp_path / "m")]) == 0
    m = load_model(tmp_path / "m")
    th, z = m.parameters.values, np.zeros(6)
    fr = m.friction(QD)
    np.testing.assert_allclose(m.regressor(QN, z, z) @ th, G_PUBLISHED, atol=ROUNDING)
    np.testing.assert_allclose(m.regressor(QN, QD, z) @ th - fr - G_PUBLISHED,
                               np.array(C_PUBLISHED) @ QD, atol=20 * ROUNDING)
    np.testing.assert_allclose(m.regressor(QN, z, QD) @ th - m.regressor(QN, z, z) @ th,
                               ITORQUE_PUBLISHED, atol=ROUNDING)


def test_manifest_names_the_parameters_and_the_spec_values():
    m = load_model("smart3")
    spec = load_spec(spec_path("smart3"))
    np.testing.assert_allclose(m.parameters.values, _theta(spec.joints), rtol=1e-15)
    assert m.parameters.names[:13] == ["m1", "mx1", "my1", "mz1", "Ixx1", "Ixy1", "Iyy1",
                                       "Ixz1", "Iyz1", "Izz1", "Ia1", "fv1", "fc1"]
    assert m.manifest["parameters"]["base"]["names"] == m.base_parameters.names
