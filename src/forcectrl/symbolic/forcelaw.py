"""The force loop of the paper, one sample, symbolic: the force law and the filter that
turns it into the reference shift xi (sections 4-5).

Shared by the generated controller step (:mod:`modelgen.controller`, whose position loop
is the inverse dynamics of eqs. (8), (10)-(12)) and the Slotine-Li position loop
(:mod:`forcectrl.closedloop.dynamics`), which tracks ``p_c = p_d + xi`` instead: both shift
the position reference by the same xi.

* ``regulation``: f_c = f_tilde (eq. (13));
* ``known_stiffness``: f_c = phi / k_hat, phi = f_tilde + (fdd_d + lambda2 fd_d) / lambda1
  (eqs. (15)-(16));
* ``adaptive``: f_c = theta_hat phi + theta_hat' phibar, phibar' + lambda3 phibar = phi
  with phibar(0) = phi(0), theta_hat' = gamma phibar^T f_tilde (eqs. (24)-(26)).

Then xi'' + lambda2 xi' = lambda1 f_c (eq. (14)).

Examples
--------
>>> import casadi as ca
>>> x = ca.DM([0, 0, 0, 0, 0, 0, 0, 0, 0, 1e-4, 0])
>>> out = force_filter("regulation", ca.DM([0, 0, -10]), ca.DM([0, 0, -40]), ca.DM.zeros(3),
...                    ca.DM.zeros(3), x, 180.0, 30.0, 0.0, 0.0, 0.0)
>>> float(out.xidd[2])  # lambda1 (f_d - f) at rest
-5400.0
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi as ca

from forcectrl.symbolic.layout import LAWS

__all__ = ["ForceFilter", "force_filter", "force_state_next"]


class ForceFilter(NamedTuple):
    """One sample of the force loop."""

    xi: Any
    """The reference shift xi (3)."""
    xid: Any
    """Its rate xi' (3)."""
    xidd: Any
    """Its acceleration xi'' of eq. (14) (3)."""
    phibar: Any
    """The filtered phi of eq. (25) in use this sample (3; phi(0) at the first)."""
    phibar_dot: Any
    """phibar' (3; zero but for the adaptive law)."""
    theta: Any
    """The compliance estimate theta_hat (adaptive law; the state's entry otherwise)."""
    theta_dot: Any
    """theta_hat' of eq. (26) (zero but for the adaptive law)."""


def force_filter(law: str, f: Any, f_d: Any, fd_d: Any, fdd_d: Any, x: Any, l1: Any, l2: Any,
                 l3: Any, gamma: Any, k_hat: Any) -> ForceFilter:
    """The force law and the filter (14) at one sample.

    Parameters
    ----------
    law : str
        One of :data:`~forcectrl.symbolic.layout.LAWS`.
    f, f_d, fd_d, fdd_d : casadi.SX
        The measured force on the environment and the desired force with its first two
        derivatives (3 each).
    x : casadi.SX
        The controller state :data:`~forcectrl.symbolic.layout.STATE`.
    l1, l2, l3, gamma, k_hat
        lambda1, lambda2 (eq. (14)), lambda3 (eq. (25)), gamma (eq. (26)), k_hat (eq. (15)).
    """
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    xi, xid, phibar, theta, init = x[0:3], x[3:6], x[6:9], x[9], x[10]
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
    return ForceFilter(xi, xid, xidd, phibar, phibar_dot, theta, theta_dot)


def force_state_next(ff: ForceFilter, Ts: Any) -> Any:
    """The controller state after the sample: forward Euler of xi, xi', phibar and
    theta_hat over Ts, and ``phibar_set = 1``."""
    return ca.vertcat(ff.xi + Ts * ff.xid, ff.xid + Ts * ff.xidd,
                      ff.phibar + Ts * ff.phibar_dot, ff.theta + Ts * ff.theta_dot, 1)
