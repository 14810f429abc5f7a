"""The plant of eq. (1) in contact with the plane of eq. (7).

Each plant comes in two forms: its state derivative ``(z, u, ...) -> zdot`` for the
explicit RK4 and the CVODES reference, and its mechanics ``(z, u, ...) -> (M, h, D, K)``
for the linearly implicit Rosenbrock step (:mod:`forcectrl.closedloop.integrators`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from forcectrl.closedloop.environment import contact_force, friction_force
from forcectrl.model.loader import RobotModel
from forcectrl.symbolic.linalg import ldl, ldl_solve, spd_det, spd_solve

__all__ = ["environment_size", "friction_slopes", "ldl", "ldl_solve",
           "mismatched_plant_dynamics", "mismatched_plant_mechanics", "plant_dynamics",
           "plant_mechanics", "spd_det", "spd_solve"]


def environment_size(friction: bool) -> int:
    """Entries of the plant's ``env``: k, n (3), p0 (3), and with friction mu, v_s."""
    return 9 if friction else 7


def _contact(J: ca.SX, p: ca.SX, qd: ca.SX, env: ca.SX, friction: bool
             ) -> tuple[ca.SX, ca.SX | None]:
    """The force on the environment (eq. (7), plus the friction at the tool velocity J qd)
    and the friction's slope in joint space, ``d(J^T f_t)/d qd`` (None without friction):
    the stiff damping the implicit integrator holds."""
    f = contact_force(p, env[1:4], env[4:7], env[0])
    if not friction:
        return f, None
    f_t = friction_force(f, J @ qd, env[1:4], env[7], env[8])
    return f + f_t, ca.jacobian(J.T @ f_t, qd)


def _stops(q: ca.SX, qd: ca.SX, sp: ca.SX, joints: tuple[int, ...]
           ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The joint stops' torques, and their stiffness and damping while engaged (n each):
    per stopped joint ``[lower, upper, k, d]`` in ``sp``, a one-sided spring-damper that
    only ever pushes the joint back (``min(0, -k (q - upper) - d qd)`` past the upper
    limit, the mirror image below the lower one)."""
    n = q.shape[0]
    tau, kk, dd = ca.SX.zeros(n), ca.SX.zeros(n), ca.SX.zeros(n)
    for j, i in enumerate(joints):
        lo, hi, k, d = sp[4 * j], sp[4 * j + 1], sp[4 * j + 2], sp[4 * j + 3]
        over, under = q[i] - hi, q[i] - lo
        push = (ca.if_else(over > 0, ca.fmin(0, -k * over - d * qd[i]), 0)
                + ca.if_else(under < 0, ca.fmax(0, -k * under - d * qd[i]), 0))
        engaged = ca.logic_or(over > 0, under < 0)
        tau[i], kk[i], dd[i] = push, ca.if_else(engaged, k, 0), ca.if_else(engaged, d, 0)
    return tau, kk, dd


def _inputs(model: RobotModel, friction: bool, stops: tuple[int, ...], mismatch: bool
            ) -> tuple[list[ca.SX], list[str]]:
    """The plant function's inputs: ``z, u, env`` and, as they apply, ``pp`` (a plant
    section) and ``sp`` (joint stops: 4 per stopped joint)."""
    n = model.n
    ins = [ca.SX.sym("z", 2 * n), ca.SX.sym("u", n), ca.SX.sym("env", environment_size(friction))]
    names = ["z", "u", "env"]
    if mismatch:
        ins.append(ca.SX.sym("pp", 6))
        names.append("pp")
    if stops:
        ins.append(ca.SX.sym("sp", 4 * len(stops)))
        names.append("sp")
    return ins, names


def plant_dynamics(model: RobotModel, friction: bool = False,
                   stops: tuple[int, ...] = ()) -> ca.Function:
    """State derivative of eq. (1): B qdd + C qd + d + g = u - J^T f (+ stop torques), f
    from eq. (7) (with friction at the contact,
    :func:`forcectrl.closedloop.environment.friction_force`).

    Parameters
    ----------
    model : RobotModel
        Its generated ``fk``, ``J``, ``friction`` and ``fd`` (forward dynamics, friction
        excluded: B, in its cheaper form, and C qd + g with an LDL^T solve) are used.
    friction : bool
        Coulomb friction at the contact: ``env`` holds mu and v_s after p0.
    stops : tuple of int
        Joints with stops at their position limits (:func:`_stops`): an input ``sp``.

    Returns
    -------
    casadi.Function
        ``(z, u, env[, sp]) -> zdot`` with ``z = [q; qd]`` and ``env = [k, n (3), p0 (3)[,
        mu, v_s]]``.
    """
    fk, jac, fric, fd = (model.functions[k] for k in ("fk", "J", "friction", "fd"))
    n = model.n
    ins, names = _inputs(model, friction, stops, False)
    z, u, env = ins[:3]
    q, qd = z[:n], z[n:]
    J = jac(q)
    f, _ = _contact(J, fk(q), qd, env, friction)
    tau = u if not stops else u + _stops(q, qd, ins[-1], stops)[0]
    qdd = fd(q, qd, tau - J.T @ f - fric(qd))
    return ca.Function("plant", ins, [ca.vertcat(qd, qdd)], names, ["zdot"])


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0])


def friction_slopes(model: RobotModel, qd: ca.SX) -> ca.SX:
    """The friction's slopes ``diag(d'(qd))`` (n), symbolic: each joint's friction
    depends on its own velocity only, so this is its whole Jacobian, but behind a coupled
    transmission (:mod:`modelgen.transmission`), whose motor friction ``R^T f_m(R qd)``
    has off-diagonal slopes that the implicit step's matrix then leaves out."""
    return ca.diag(ca.jacobian(model.functions["friction"](qd), qd))


def _contact_stiffness(J: ca.SX, p: ca.SX, env: ca.SX) -> ca.SX:
    """``K = k J^T n n^T J`` while in contact (eq. (7)), else 0: the Jacobian of the joint
    forces ``J^T f`` in q, but for the term of dJ/dq (f is small where K is large)."""
    depth = ca.dot(env[1:4], p - env[4:7])
    c = J.T @ env[1:4]
    return ca.if_else(depth < 0, env[0], 0) * (c @ c.T)


def _stiff_parts(D: ca.SX, K: ca.SX, Dc: ca.SX | None, q: ca.SX, qd: ca.SX, ins: list,
                 stops: tuple[int, ...]) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The damping (n x n: the friction slopes, the contact friction's) and stiffness
    (contact, stops) the implicit step holds, and the stops' torques."""
    D = ca.diag(D) if Dc is None else ca.diag(D) + Dc
    if not stops:
        return D, K, ca.SX.zeros(q.shape[0])
    tau, kk, dd = _stops(q, qd, ins[-1], stops)
    return D + ca.diag(dd), K + ca.diag(kk), tau


def plant_mechanics(model: RobotModel, friction: bool = False,
                    stops: tuple[int, ...] = ()) -> ca.Function:
    """Eq. (1) as ``M qdd = h`` with the stiff part of its Jacobian.

    Returns
    -------
    casadi.Function
        ``(z, u, env[, sp]) -> (M, h, D, K)`` with ``M = B(q)``, ``h = u - J^T f - C qd - g
        - d`` (+ the stop torques), ``D`` the damping (n x n: the joints' friction slopes,
        :func:`friction_slopes`, the contact friction's ``J^T df/dpdot J``, the engaged
        stops') and ``K`` the stiffness (the contact's in joint space, the engaged stops');
        inputs as :func:`plant_dynamics`.
    """
    F = model.functions
    n = model.n
    ins, names = _inputs(model, friction, stops, False)
    z, u, env = ins[:3]
    q, qd = z[:n], z[n:]
    p, J = F["fk"](q), F["J"](q)
    f, Dc = _contact(J, p, qd, env, friction)
    D, K, tau = _stiff_parts(friction_slopes(model, qd), _contact_stiffness(J, p, env), Dc, q,
                             qd, ins, stops)
    h = (u if not stops else u + tau) - J.T @ f - F["nle"](q, qd) - F["friction"](qd)
    return ca.Function("plant_mechanics", ins, [F["B"](q), h, D, K], names,
                       ["M", "h", "D", "K"])


def mismatched_plant_mechanics(model: RobotModel, gravity: np.ndarray, friction: bool = False,
                               stops: tuple[int, ...] = ()) -> ca.Function:
    """Eq. (1) of a plant that differs from the model at run time (robustness studies), as
    ``M qdd = h`` with the stiff part of its Jacobian.

    ``(z, u, env, pp[, sp]) -> (M, h, D, K)`` with ``pp = [s_i, s_f, m, c (3)]``: the
    rigid-body terms scaled by ``s_i`` (every mass and inertia), friction by ``s_f``, and a
    point payload of mass m at ``c`` in the tool frame: with ``r = R c``, ``J_c = J - [r]x
    J_o`` and the point's acceleration at qdd = 0, ``a_0 = a_p + alpha x r + omega x (omega
    x r)``, ``M = s_i B + m J_c^T J_c`` and ``h = u - J^T f - s_i (C qd + g) - s_f d - m
    J_c^T (a_0 - g)``; ``D``, ``K`` as in :func:`plant_mechanics` (the joints' friction
    slopes scaled by ``s_f``).
    """
    F = model.functions
    n = model.n
    ins, names = _inputs(model, friction, stops, True)
    z, u, env, pp = ins[:4]
    q, qd = z[:n], z[n:]
    out = F["terms"](q=q, qd=qd)
    p, J, R, Jg, drift = out["p"], out["J"], out["R"], out["Jg"], out["Jg_drift"]
    f, Dc = _contact(J, p, qd, env, friction)
    s_i, s_f, m, c = pp[0], pp[1], pp[2], pp[3:6]
    r = R @ c
    Jo = Jg[3:, :]
    rx = ca.vertcat(ca.horzcat(0, -r[2], r[1]), ca.horzcat(r[2], 0, -r[0]),
                    ca.horzcat(-r[1], r[0], 0))
    Jc = J - rx @ Jo
    w = Jo @ qd
    a0 = drift[:3] + _cross(drift[3:], r) + _cross(w, _cross(w, r))
    B = s_i * F["B"](q) + m * (Jc.T @ Jc)
    D, K, tau = _stiff_parts(s_f * friction_slopes(model, qd), _contact_stiffness(J, p, env),
                             Dc, q, qd, ins, stops)
    rhs = ((u if not stops else u + tau) - J.T @ f - s_i * F["nle"](q, qd)
           - s_f * F["friction"](qd) - m * (Jc.T @ (a0 - ca.DM(gravity))))
    return ca.Function("plant_mismatch_mechanics", ins, [B, rhs, D, K], names,
                       ["M", "h", "D", "K"])


def mismatched_plant_dynamics(model: RobotModel, gravity: np.ndarray, friction: bool = False,
                              stops: tuple[int, ...] = ()) -> ca.Function:
    """State derivative of :func:`mismatched_plant_mechanics`: ``qdd = M^-1 h`` by
    :func:`spd_solve`, ``(z, u, env, pp[, sp]) -> zdot``."""
    mech = mismatched_plant_mechanics(model, gravity, friction, stops)
    ins = mech.sx_in()
    M, h, _, _ = mech(*ins)
    qdd = spd_solve(M, h)
    return ca.Function("plant_mismatch", ins, [ca.vertcat(ins[0][model.n:], qdd)],
                       [mech.name_in(i) for i in range(mech.n_in())], ["zdot"])
