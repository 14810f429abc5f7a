"""The generated controller steps against an independent NumPy implementation of the paper's
equations on Pinocchio's dynamics, and the compiled C against the serialized functions."""

from __future__ import annotations

import numpy as np
import pytest

from forcectrl import ModelError, load_model
from forcectrl.controller import LAWS, N_PARAMS, N_STATE, controller_function
from modelgen.spec import load_spec
from tests.conftest import spec_path
from tests.pinocchio_ref import PinocchioArm


def reference_step(arm: PinocchioArm, spec, law, q, qd, f, p_d, pd_d, pdd_d, f_d, fd_d, fdd_d,
                   x, prm):
    """Eqs. (8), (10)-(16), (24)-(26) written out directly, forward Euler at Ts."""
    kP, kD, l1, l2, l3, gamma, k_hat, Ts = prm
    xi, xid, phibar, theta, init = x[0:3], x[3:6], x[6:9], x[9], x[10]
    t = arm.terms(q, qd)
    d = np.array([j.viscous * v + j.coulomb * np.tanh(v / j.coulomb_velocity)
                  for j, v in zip(spec.joints, qd, strict=True)])
    ft = f_d - f
    phi = ft + (fdd_d + l2 * fd_d) / l1
    theta_dot, phibar_dot = 0.0, np.zeros(3)
    if law == "regulation":
        fc = ft
    elif law == "known_stiffness":
        fc = phi / k_hat
    else:
        phibar = phibar if init > 0.5 else phi
        theta_dot = gamma * phibar @ ft
        fc = theta * phi + theta_dot * phibar
        phibar_dot = phi - l3 * phibar
    xidd = -l2 * xid + l1 * fc
    a = (pdd_d + kD * (pd_d - t["J"] @ qd) + kP * (p_d - t["fk"])
         + xidd + kD * xid + kP * xi)
    u = (t["B"] @ np.linalg.solve(t["J"], a - t["Jdot_qd"]) + t["C"] @ qd + d + t["g"]
         + t["J"].T @ f)
    x_next = np.concatenate([xi + Ts * xid, xid + Ts * xidd, phibar + Ts * phibar_dot,
                             [theta + Ts * theta_dot, 1.0]])
    return u, x_next


def _inputs(rng, model):
    while True:
        q = rng.uniform(-np.pi, np.pi, 3)
        if np.linalg.cond(model.J(q)) < 50:
            break
    vec = [rng.uniform(-1, 1, 3) for _ in range(8)]
    x = np.concatenate([rng.uniform(-1e-2, 1e-2, 9), [rng.uniform(1e-5, 1e-3)],
                        [float(rng.integers(0, 2))]])
    prm = np.array([2500, 90, 180, 30, 45, 4e-5, 1e4, 1e-3]) * rng.uniform(0.5, 2, N_PARAMS)
    return [q, vec[0], 40 * vec[1], *vec[2:5], 40 * vec[5], 40 * vec[6], 40 * vec[7], x, prm]


@pytest.mark.parametrize("robot", ["smart3", "puma3"])
@pytest.mark.parametrize("law", LAWS)
def test_generated_step_matches_equations(robot, law):
    model = load_model(robot)
    spec = load_spec(spec_path(robot))
    arm = PinocchioArm(spec)
    ser, comp = controller_function(model, law), controller_function(model, law, compiled=True)
    assert ser.size1_in(9) == N_STATE and ser.size1_in(10) == N_PARAMS
    rng = np.random.default_rng(3)
    for _ in range(40):
        args = _inputs(rng, model)
        u_ref, x_ref = reference_step(arm, spec, law, *args)
        for fn in (ser, comp):
            u, x_next = (np.asarray(v).ravel() for v in fn(*args))
            assert np.abs(u - u_ref).max() <= 1e-9 * max(1.0, np.abs(u_ref).max())
            assert np.abs(x_next - x_ref).max() <= 1e-12 * max(1.0, np.abs(x_ref).max())


def test_arm_without_controller_is_named():
    model = load_model("puma560")
    with pytest.raises(ModelError, match="needs a 3-joint arm"):
        controller_function(model, "adaptive")
