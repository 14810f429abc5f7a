"""The plant of eq. (1) in contact with the plane of eq. (7).

Each plant comes in two forms: its state derivative ``(z, u, ...) -> zdot`` for the
explicit RK4 and the CVODES reference, and its mechanics ``(z, u, ...) -> (M, h, D, K)``
for the linearly implicit Rosenbrock step (:mod:`forcectrl.integrators`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from forcectrl.environment import contact_force
from forcectrl.model import RobotModel

__all__ = ["friction_slopes", "ldl", "ldl_solve", "mismatched_plant_dynamics",
           "mismatched_plant_mechanics", "plant_dynamics", "plant_mechanics", "spd_det",
           "spd_solve"]


def ldl(A: ca.SX) -> tuple[list[list[ca.SX]], list[ca.SX]]:
    """Unpivoted ``A = L D L^T`` of a symmetric matrix, entry by entry: the strictly lower
    part of L (``L[i][j]``, i > j) and the pivots D."""
    n = A.shape[0]
    L: list[list[ca.SX]] = [[None] * n for _ in range(n)]  # type: ignore[list-item]
    D: list[ca.SX] = [None] * n  # type: ignore[list-item]
    for j in range(n):
        D[j] = A[j, j] - sum((L[j][k] ** 2 * D[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)),
                                     ca.SX(0))) / D[j]
    return L, D


def spd_det(A: ca.SX) -> ca.SX:
    """det A of a symmetric positive semi-definite A: the product of its LDL^T pivots (NaN
    or <= 0 when A is singular)."""
    _, D = ldl(A)
    det = D[0]
    for d in D[1:]:
        det = det * d
    return det


def ldl_solve(L: list[list[ca.SX]], D: list[ca.SX], b: ca.SX) -> ca.SX:
    """Solve ``L D L^T x = b`` by forward and back substitution (``L, D`` of :func:`ldl`);
    ``b`` may have several columns."""
    n = len(D)
    zero = ca.SX.zeros(1, b.shape[1])
    y = [None] * n
    for i in range(n):
        y[i] = b[i, :] - sum((L[i][k] * y[k] for k in range(i)), zero)
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), zero)
    return ca.vertcat(*x)


def spd_solve(A: ca.SX, b: ca.SX) -> ca.SX:
    """Solve A x = b for a symmetric positive-definite A by an unpivoted LDL^T factorization.

    Written out entry by entry: fewer operations than :func:`casadi.solve` (QR) for the
    small inertia matrices of eq. (1), which are positive definite at every q. ``b`` may
    have several columns (one factorization serves them all).
    """
    L, D = ldl(A)
    return ldl_solve(L, D, b)


def plant_dynamics(model: RobotModel) -> ca.Function:
    """State derivative of eq. (1): B qdd + C qd + d + g = u - J^T f, f from eq. (7).

    Parameters
    ----------
    model : RobotModel
        Its generated ``fk``, ``J``, ``friction`` and ``fd`` (forward dynamics, friction
        excluded: B, in its cheaper form, and C qd + g with an LDL^T solve) are used.

    Returns
    -------
    casadi.Function
        ``(z, u, env) -> zdot`` with ``z = [q; qd]`` and ``env = [k, n (3), p0 (3)]``.
    """
    fk, jac, friction, fd = (model.functions[k] for k in ("fk", "J", "friction", "fd"))
    n = model.n
    z, u, env = ca.SX.sym("z", 2 * n), ca.SX.sym("u", n), ca.SX.sym("env", 7)
    q, qd = z[:n], z[n:]
    f = contact_force(fk(q), env[1:4], env[4:7], env[0])
    qdd = fd(q, qd, u - jac(q).T @ f - friction(qd))
    return ca.Function("plant", [z, u, env], [ca.vertcat(qd, qdd)], ["z", "u", "env"], ["zdot"])


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0])


def friction_slopes(model: RobotModel, qd: ca.SX) -> ca.SX:
    """The friction's slopes ``diag(d'(qd))`` (n), symbolic: each joint's friction
    depends on its own velocity only, so this is its whole Jacobian."""
    return ca.diag(ca.jacobian(model.functions["friction"](qd), qd))


def _contact_stiffness(J: ca.SX, p: ca.SX, env: ca.SX) -> ca.SX:
    """``K = k J^T n n^T J`` while in contact (eq. (7)), else 0: the Jacobian of the joint
    forces ``J^T f`` in q, but for the term of dJ/dq (f is small where K is large)."""
    depth = ca.dot(env[1:4], p - env[4:7])
    c = J.T @ env[1:4]
    return ca.if_else(depth < 0, env[0], 0) * (c @ c.T)


def plant_mechanics(model: RobotModel) -> ca.Function:
    """Eq. (1) as ``M qdd = h`` with the stiff part of its Jacobian.

    Returns
    -------
    casadi.Function
        ``(z, u, env) -> (M, h, D, K)`` with ``M = B(q)``, ``h = u - J^T f - C qd - g -
        d``, ``D`` the friction slopes (:func:`friction_slopes`) and ``K`` the contact
        stiffness in joint space; inputs as :func:`plant_dynamics`.
    """
    F = model.functions
    n = model.n
    z, u, env = ca.SX.sym("z", 2 * n), ca.SX.sym("u", n), ca.SX.sym("env", 7)
    q, qd = z[:n], z[n:]
    p, J = F["fk"](q), F["J"](q)
    f = contact_force(p, env[1:4], env[4:7], env[0])
    h = u - J.T @ f - F["nle"](q, qd) - F["friction"](qd)
    return ca.Function("plant_mechanics", [z, u, env],
                       [F["B"](q), h, friction_slopes(model, qd), _contact_stiffness(J, p, env)],
                       ["z", "u", "env"], ["M", "h", "D", "K"])


def mismatched_plant_mechanics(model: RobotModel, gravity: np.ndarray) -> ca.Function:
    """Eq. (1) of a plant that differs from the model at run time (robustness studies), as
    ``M qdd = h`` with the stiff part of its Jacobian.

    ``(z, u, env, pp) -> (M, h, D, K)`` with ``pp = [s_i, s_f, m, c (3)]``: the rigid-body
    terms scaled by ``s_i`` (every mass and inertia), friction by ``s_f``, and a point
    payload of mass m at ``c`` in the tool frame: with ``r = R c``, ``J_c = J - [r]x J_o``
    and the point's acceleration at qdd = 0, ``a_0 = a_p + alpha x r + omega x (omega x
    r)``, ``M = s_i B + m J_c^T J_c`` and ``h = u - J^T f - s_i (C qd + g) - s_f d - m J_c^T
    (a_0 - g)``; ``D = s_f d'(qd)`` and ``K`` as in :func:`plant_mechanics`.
    """
    F = model.functions
    n = model.n
    z, u = ca.SX.sym("z", 2 * n), ca.SX.sym("u", n)
    env, pp = ca.SX.sym("env", 7), ca.SX.sym("pp", 6)
    q, qd = z[:n], z[n:]
    out = F["terms"](q=q, qd=qd)
    p, J, R, Jg, drift = out["p"], out["J"], out["R"], out["Jg"], out["Jg_drift"]
    f = contact_force(p, env[1:4], env[4:7], env[0])
    s_i, s_f, m, c = pp[0], pp[1], pp[2], pp[3:6]
    r = R @ c
    Jo = Jg[3:, :]
    rx = ca.vertcat(ca.horzcat(0, -r[2], r[1]), ca.horzcat(r[2], 0, -r[0]),
                    ca.horzcat(-r[1], r[0], 0))
    Jc = J - rx @ Jo
    w = Jo @ qd
    a0 = drift[:3] + _cross(drift[3:], r) + _cross(w, _cross(w, r))
    B = s_i * F["B"](q) + m * (Jc.T @ Jc)
    rhs = (u - J.T @ f - s_i * F["nle"](q, qd) - s_f * F["friction"](qd)
           - m * (Jc.T @ (a0 - ca.DM(gravity))))
    return ca.Function("plant_mismatch_mechanics", [z, u, env, pp],
                       [B, rhs, s_f * friction_slopes(model, qd), _contact_stiffness(J, p, env)],
                       ["z", "u", "env", "pp"], ["M", "h", "D", "K"])


def mismatched_plant_dynamics(model: RobotModel, gravity: np.ndarray) -> ca.Function:
    """State derivative of :func:`mismatched_plant_mechanics`: ``qdd = M^-1 h`` by
    :func:`spd_solve`, ``(z, u, env, pp) -> zdot``."""
    mech = mismatched_plant_mechanics(model, gravity)
    z, u, env, pp = mech.sx_in()
    M, h, _, _ = mech(z, u, env, pp)
    qdd = spd_solve(M, h)
    return ca.Function("plant_mismatch", [z, u, env, pp], [ca.vertcat(z[model.n:], qdd)],
                       ["z", "u", "env", "pp"], ["zdot"])
