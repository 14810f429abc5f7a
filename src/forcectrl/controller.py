"""Inverse-dynamics parallel force/position controller (sections 3-5) as a CasADi function.

One control sample (Ts) of eq. (8) with the parallel action (10)-(12), the force filter
(14) and one of three force laws:

* ``regulation``: f_c = f_tilde (eq. (13));
* ``known_stiffness``: f_c = phi / k_hat with phi = f_tilde + (fdd_d + lambda2 fd_d) / lambda1
  (eqs. (15)-(16));
* ``adaptive``: f_c = theta_hat phi + theta_hat' phibar, phibar' + lambda3 phibar = phi with
  phibar(0) = phi(0), theta_hat' = gamma phibar^T f_tilde (eqs. (24)-(26)).

The controller states (xi, xi', phibar, theta_hat) advance by forward Euler at Ts.
Equation (11) is implemented in its corrected form (``../shared/paper-errata.md``):
a_p = pdd_d + kD (pd_d - pdot) + kP (p_d - p).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

__all__ = ["LAWS", "N_PARAMS", "N_STATE", "Gains", "controller_step", "initial_state"]

LAWS = ("regulation", "known_stiffness", "adaptive")
#: controller state: xi (3), xi' (3), phibar (3), theta_hat (1), initialised flag (1)
N_STATE = 11
#: parameter vector: kP, kD, lambda1, lambda2, lambda3, gamma, k_hat
N_PARAMS = 7


@dataclass(frozen=True)
class Gains:
    """Controller gains and settings (paper section 6 values in the shipped scenarios)."""

    law: str
    """Force law: ``regulation``, ``known_stiffness`` or ``adaptive``."""
    kP: float
    """Position stiffness of eq. (11)-(12) (1/s^2)."""
    kD: float
    """Position damping of eq. (11)-(12) (1/s)."""
    lambda1: float
    """Force-filter gain of eq. (14)."""
    lambda2: float
    """Force-filter damping of eq. (14) (1/s)."""
    lambda3: float = 0.0
    """Filter pole of eq. (25) (1/s), adaptive law only."""
    gamma: float = 0.0
    """Adaptation gain of eq. (26), adaptive law only."""
    k_hat: float = 0.0
    """Stiffness estimate (N/m) for the known-stiffness law."""
    theta0: float = 0.0
    """Initial compliance estimate theta_hat(0) (m/N), adaptive law only."""

    def vector(self) -> list[float]:
        """The run-time parameter vector (kP, kD, lambda1, lambda2, lambda3, gamma, k_hat)."""
        return [self.kP, self.kD, self.lambda1, self.lambda2, self.lambda3, self.gamma,
                self.k_hat]


def initial_state(gains: Gains) -> list[float]:
    """Controller state at t = 0: xi = xi' = 0, phibar set at the first sample, theta_hat(0)."""
    return [0.0] * 9 + [gains.theta0, 0.0]


def controller_step(terms: ca.Function, friction: ca.Function, law: str, Ts: float,
                    name: str = "controller_step") -> ca.Function:
    """Build one control sample as a CasADi Function.

    Parameters
    ----------
    terms, friction : casadi.Function
        The generated model functions ``terms(q, qd) -> p, J, Jdot, B, C, g`` and
        ``friction(qd) -> d``.
    law : str
        One of :data:`LAWS`.
    Ts : float
        Sample time (s).

    Returns
    -------
    casadi.Function
        ``(q, qd, f, p_d, pd_d, pdd_d, f_d, fd_d, fdd_d, x, params) -> (u, x_next, a, f_c)``
        where ``f`` is the measured force on the environment, ``x`` the controller state
        (:data:`N_STATE`) and ``params`` the gain vector (:data:`N_PARAMS`).
    """
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    n = terms.size1_in(0)
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    f = ca.SX.sym("f", 3)
    p_d, pd_d, pdd_d = ca.SX.sym("p_d", 3), ca.SX.sym("pd_d", 3), ca.SX.sym("pdd_d", 3)
    f_d, fd_d, fdd_d = ca.SX.sym("f_d", 3), ca.SX.sym("fd_d", 3), ca.SX.sym("fdd_d", 3)
    x = ca.SX.sym("x", N_STATE)
    prm = ca.SX.sym("params", N_PARAMS)
    kP, kD, l1, l2, l3, gamma, k_hat = (prm[i] for i in range(N_PARAMS))
    xi, xid, phibar, theta, init = x[0:3], x[3:6], x[6:9], x[9], x[10]

    p, J, Jdot, B, C, g = terms(q, qd)
    d = friction(qd)
    f_t = f_d - f                                     # force error f_tilde
    phi = f_t + (fdd_d + l2 * fd_d) / l1              # eq. (16)
    theta_dot = ca.SX(0)
    phibar_dot = ca.SX.zeros(3)
    if law == "regulation":
        f_c = f_t                                     # eq. (13)
    elif law == "known_stiffness":
        f_c = phi / k_hat                             # eq. (15)
    else:
        phibar = ca.if_else(init > 0.5, phibar, phi)  # phibar(0) = phi(0)
        theta_dot = gamma * ca.dot(phibar, f_t)       # eq. (26)
        f_c = theta * phi + theta_dot * phibar        # eq. (24)
        phibar_dot = phi - l3 * phibar                # eq. (25)
    xidd = -l2 * xid + l1 * f_c                       # eq. (14)
    a_f = xidd + kD * xid + kP * xi                   # eq. (12)
    pdot = J @ qd
    a_p = pdd_d + kD * (pd_d - pdot) + kP * (p_d - p)  # eq. (11), corrected
    a = a_p + a_f                                     # eq. (10)
    # eq. (8): u = B J^-1 (a - Jdot qd) + C qd + d + g + J^T f
    u = B @ ca.solve(J, a - Jdot @ qd) + C @ qd + d + g + J.T @ f
    x_next = ca.vertcat(xi + Ts * xid, xid + Ts * xidd, phibar + Ts * phibar_dot,
                        theta + Ts * theta_dot, 1)
    return ca.Function(
        name, [q, qd, f, p_d, pd_d, pdd_d, f_d, fd_d, fdd_d, x, prm], [u, x_next, a, f_c],
        ["q", "qd", "f", "p_d", "pd_d", "pdd_d", "f_d", "fd_d", "fdd_d", "x", "params"],
        ["u", "x_next", "a", "f_c"], {"cse": True})
