"""The plant of eq. (1) in contact with the plane of eq. (7), integrated by fixed-step RK4."""

from __future__ import annotations

import casadi as ca

from forcectrl.environment import contact_force

__all__ = ["plant_dynamics", "rk4_step"]


def plant_dynamics(terms: ca.Function, friction: ca.Function) -> ca.Function:
    """State derivative of eq. (1): B qdd + C qd + d + g = u - J^T f, f from eq. (7).

    Returns
    -------
    casadi.Function
        ``(z, u, env) -> zdot`` with ``z = [q; qd]`` and ``env = [k, n (3), p0 (3)]``.
    """
    n = terms.size1_in(0)
    z, u, env = ca.SX.sym("z", 2 * n), ca.SX.sym("u", n), ca.SX.sym("env", 7)
    q, qd = z[:n], z[n:]
    p, J, _, B, C, g = terms(q, qd)
    f = contact_force(p, env[1:4], env[4:7], env[0])
    qdd = ca.solve(B, u - J.T @ f - C @ qd - friction(qd) - g)
    return ca.Function("plant", [z, u, env], [ca.vertcat(qd, qdd)], ["z", "u", "env"], ["zdot"])


def rk4_step(dynamics: ca.Function, Ts: float, substeps: int) -> ca.Function:
    """Classic RK4 over one sample Ts in ``substeps`` equal steps, input held constant.

    Returns ``(z, u, env) -> z_next``.
    """
    z, u = ca.SX.sym("z", dynamics.size1_in(0)), ca.SX.sym("u", dynamics.size1_in(1))
    env = ca.SX.sym("env", dynamics.size1_in(2))
    h = Ts / substeps
    x = z
    for _ in range(substeps):
        k1 = dynamics(x, u, env)
        k2 = dynamics(x + h / 2 * k1, u, env)
        k3 = dynamics(x + h / 2 * k2, u, env)
        k4 = dynamics(x + h * k3, u, env)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4", [z, u, env], [x], ["z", "u", "env"], ["z_next"])
