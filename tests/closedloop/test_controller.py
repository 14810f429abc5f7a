"""The generated controller steps against an independent NumPy implementation of the paper's
equations on Pinocchio's dynamics, and the compiled C against the serialized functions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from forcectrl import ModelError, load_model
from forcectrl.closedloop.controller import LAWS, N_PARAMS, N_STATE, controller_function
from modelgen.spec import load_spec
from tests.helpers import spec_path
from tests.pinocchio_ref import PinocchioArm


def _quaternion_error(R_d: np.ndarray, R_e: np.ndarray) -> np.ndarray:
    """Vector part of the unit quaternion of R_d R_e^T with eta >= 0 (SciPy's conversion)."""
    x, y, z, w = Rotation.from_matrix(R_d @ R_e.T).as_quat()
    return np.array([x, y, z]) * (1.0 if w >= 0 else -1.0)


def reference_step(arm: PinocchioArm, spec, law, orientation, q, qd, f, p_d, pd_d, pdd_d,
                   f_d, fd_d, fdd_d, R_d, x, prm, q_post):
    """Eqs. (8), (10)-(16), (24)-(26), the pose and approach-axis tasks and the null-space
    posture written out directly on Pinocchio's terms, forward Euler at Ts."""
    kP, kD, l1, l2, l3, gamma, k_hat, Ts, kP_o, kD_o, kN, kq = prm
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
    J, drift = t["J"], t["Jdot_qd"]
    if orientation == "full":
        J_o = t["Jg"][3:]
        a = np.concatenate([a, -kD_o * J_o @ qd + kP_o * _quaternion_error(R_d, t["R"])])
        J, drift = t["Jg"], t["Jg_drift"]
    elif orientation == "axis":  # the tool's x and y rows: the turns that move its z axis
        S, J_o = t["R"][:, :2].T, t["Jg"][3:]
        e_a = np.cross(t["R"][:, 2], R_d[:, 2])
        a = np.concatenate([a, S @ (kP_o * e_a - kD_o * J_o @ qd)])
        J = np.vstack([J, S @ J_o])
        drift = np.concatenate([drift, S @ t["Jg_drift"][3:]])
    n, m = len(q), J.shape[0]
    if n == m:
        qdd = np.linalg.solve(J, a - drift)
    else:
        Binv = np.linalg.inv(t["B"])
        JB = Binv @ J.T @ np.linalg.inv(J @ Binv @ J.T)
        qdd = JB @ (a - drift) + (np.eye(n) - JB @ J) @ (-kN * qd + kq * (q_post - q))
    u = t["B"] @ qdd + t["C"] @ qd + d + t["g"] + t["J"].T @ f
    x_next = np.concatenate([xi + Ts * xid, xid + Ts * xidd, phibar + Ts * phibar_dot,
                             [theta + Ts * theta_dot, 1.0]])
    return u, x_next


def _inputs(rng, model, orientation):
    n = model.n
    while True:
        q = rng.uniform(-np.pi, np.pi, n)
        J = model.J(q) if orientation == "none" else model.Jg(q)[:6 if orientation == "full"
                                                                      else 5]
        if np.linalg.cond(J) < 50:
            break
    vec = [rng.uniform(-1, 1, 3) for _ in range(7)]
    qd = rng.uniform(-1, 1, n)
    x = np.concatenate([rng.uniform(-1e-2, 1e-2, 9), [rng.uniform(1e-5, 1e-3)],
                        [float(rng.integers(0, 2))]])
    prm = np.array([2500, 90, 180, 30, 45, 4e-5, 1e4, 1e-3, 4050, 90, 20, 100]) \
        * rng.uniform(0.5, 2, N_PARAMS)
    R_d = Rotation.random(random_state=rng).as_matrix()
    return [q, qd, 40 * vec[0], *vec[1:4], 40 * vec[4], 40 * vec[5], 40 * vec[6], R_d, x, prm,
            rng.uniform(-np.pi, np.pi, n)]


@pytest.mark.parametrize(("robot", "orientation"),
                         [("smart3", "none"), ("puma3", "none"), ("puma560", "none"),
                          ("puma560", "full"), ("puma560", "axis"), ("panda", "none"),
                          ("panda", "full"), ("panda", "axis")])
@pytest.mark.parametrize("law", LAWS)
def test_generated_step_matches_equations(robot, orientation, law):
    """Square, redundant (dynamically consistent inverse, posture), full-pose and
    approach-axis steps, serialized and compiled, against the NumPy reference at random
    states, gains, postures and orientations."""
    model = load_model(robot)
    spec = load_spec(spec_path(robot))
    arm = PinocchioArm(spec)
    ser = controller_function(model, law, orientation=orientation)
    comp = controller_function(model, law, compiled=True, orientation=orientation)
    assert ser.size1_in(10) == N_STATE and ser.size1_in(11) == N_PARAMS
    rng = np.random.default_rng(3)
    for _ in range(40 if model.n == 3 else 15):
        args = _inputs(rng, model, orientation)
        u_ref, x_ref = reference_step(arm, spec, law, orientation, *args)
        for fn in (ser, comp):
            u, x_next = (np.asarray(v).ravel() for v in fn(*args))
            assert np.abs(u - u_ref).max() <= 1e-9 * max(1.0, np.abs(u_ref).max())
            assert np.abs(x_next - x_ref).max() <= 1e-12 * max(1.0, np.abs(x_ref).max())


def test_arm_without_controller_is_named():
    with pytest.raises(ModelError, match="needs an arm of 3 joints or more"):
        controller_function(load_model("planar2r"), "adaptive")
    with pytest.raises(ModelError, match="m = 6 dimensions and the arm 3 joints"):
        controller_function(load_model("puma3"), "adaptive", orientation="full")
