"""The plant's integrators over one control sample Ts, the torque held (zero-order hold).

Three schemes, all ``(z, u, *constants) -> z_next`` CasADi functions with ``z = [q; qd]``:

* :func:`rk4_step`: classic RK4 in ``substeps`` equal steps ``h = Ts / substeps``. Fourth
  order, explicit: stable only for ``h lambda < 2.785`` on the friction's real modes and
  ``h omega < 2.83`` on the contact's oscillation (:mod:`forcectrl.closedloop.stiffness`).
* :func:`rosenbrock_step`: the two-stage, second-order, L-stable linearly implicit method
  ROS2 of Verwer et al. (1999) in the same steps. Its matrix holds the stiff part of the
  plant's Jacobian only: the friction slopes ``D = diag(d'(qd))`` and the contact
  stiffness ``K = k J^T n n^T J`` (in contact), so each step solves one symmetric
  positive-definite system ``(M + g h D + g^2 h^2 K) x = b`` with ``g = 1 + 1/sqrt 2``.
  ROS2 keeps its second order for any such approximate matrix (it is a W-method), and
  with the stiff part exact it damps a friction mode of any rate as the true plant does
  (no step is too long for it): MuJoCo's implicit damping is its one-stage, first-order
  relative.
* :func:`cvodes_step`: SUNDIALS' variable-order BDF (CVODES) at tight tolerances, the
  stiff reference the fixed-step schemes are checked against (``engine="reference"``).

The substeps are a loop in the generated code (``fold``) over a body of at most
:data:`UNROLL` substeps written out: any ``substeps`` compiles in the time and memory of
four. The paper's four substeps are one body, inlined in the sample's graph.

References
----------
J. G. Verwer, E. J. Spee, J. G. Blom, W. Hundsdorfer, "A second-order Rosenbrock method
applied to photochemical dispersion problems", SIAM J. Sci. Comput. 20 (1999) 1456-1480.
"""

from __future__ import annotations

import math

import casadi as ca

from forcectrl.symbolic.linalg import ldl, ldl_solve

__all__ = ["INTEGRATORS", "ROS2_GAMMA", "UNROLL", "cvodes_step", "rk4_step", "rosenbrock_step",
           "unroll"]

#: the fixed-step schemes a scenario may choose (``simulation.integrator``)
INTEGRATORS = ("rk4", "rosenbrock")
#: most substeps written out in the generated code: more run as a loop over such a body
UNROLL = 4
#: ROS2's gamma, 1 + 1/sqrt(2) (L-stable)
ROS2_GAMMA = 1 + 1 / math.sqrt(2)


def _symbols(fn: ca.Function) -> tuple[ca.SX, ca.SX, list[ca.SX], list[str]]:
    """Symbols for ``fn``'s inputs ``(z, u, *constants)`` and the constants' names."""
    z, u = ca.SX.sym("z", fn.size1_in(0)), ca.SX.sym("u", fn.size1_in(1))
    names = [fn.name_in(i) for i in range(2, fn.n_in())]
    rest = [ca.SX.sym(name, fn.size1_in(i + 2)) for i, name in enumerate(names)]
    return z, u, rest, names


def unroll(substeps: int) -> int:
    """Substeps per loop body: the largest divisor of ``substeps`` up to :data:`UNROLL`."""
    return max(k for k in range(1, UNROLL + 1) if substeps % k == 0)


def _repeat(one: ca.Function, substeps: int, name: str) -> ca.Function:
    """``one`` (a substep) applied ``substeps`` times to its first input, the others held.

    A body of :func:`unroll` substeps, written out, runs in a loop (``fold``) of
    ``substeps / unroll`` turns. With one turn the result is an SX function (it inlines
    into the caller's graph, as the paper's four substeps do); else an MX function.
    """
    names = ["z", "u", *(one.name_in(i) for i in range(2, one.n_in()))]
    args = one.sx_in()
    x = args[0]
    for _ in range(unroll(substeps)):
        x = one(x, *args[1:])
    body = ca.Function(name, args, [x], names, ["z_next"], {"cse": True})
    turns = substeps // unroll(substeps)
    if turns == 1:
        return body
    mx = body.mx_in()
    return ca.Function(name, mx, [body.fold(turns)(*mx)], names, ["z_next"])


def rk4_step(dynamics: ca.Function, Ts: float, substeps: int) -> ca.Function:
    """Classic RK4 over one sample Ts in ``substeps`` equal steps, input held constant.

    Parameters
    ----------
    dynamics : casadi.Function
        ``(z, u, *constants) -> zdot``, e.g. :func:`forcectrl.closedloop.plant.plant_dynamics`.
    Ts : float
        The sample time (s).
    substeps : int
        Steps per sample: a loop of bodies of :func:`unroll` steps in the generated code.

    Returns
    -------
    casadi.Function
        ``(z, u, *constants) -> z_next`` with the same input names (``env``, and ``pp``
        for :func:`~forcectrl.closedloop.plant.mismatched_plant_dynamics`): an SX function for up to
        :data:`UNROLL` substeps, else MX.
    """
    z, u, rest, names = _symbols(dynamics)
    h = Ts / substeps
    k1 = dynamics(z, u, *rest)
    k2 = dynamics(z + h / 2 * k1, u, *rest)
    k3 = dynamics(z + h / 2 * k2, u, *rest)
    k4 = dynamics(z + h * k3, u, *rest)
    x = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    sub = ca.Function("rk4_substep", [z, u, *rest], [x], ["z", "u", *names], ["z_next"])
    return _repeat(sub, substeps, "rk4")


def rosenbrock_step(mechanics: ca.Function, Ts: float, substeps: int) -> ca.Function:
    """ROS2 over one sample Ts in ``substeps`` equal steps, input held constant.

    With ``f(z) = [qd; M^-1 h]`` and the stiff Jacobian ``[[0, I], [-M^-1 K, -M^-1 D]]``,
    a step solves, for ``r = [r_q; r_qd]`` (``W k = r``),
    ``(M + g h D + g^2 h^2 K) k_qd = M r_qd - g h K r_q`` and ``k_q = r_q + g h k_qd``,
    first for ``r = f(z)`` (``M r_qd = h(z)``: no solve), then for
    ``r = f(z + h k1) - 2 k1``, and takes ``z + h (3 k1 + k2) / 2``.

    Parameters
    ----------
    mechanics : casadi.Function
        ``(z, u, *constants) -> (M, h, D, K)``: the inertia ``M`` and the forces ``h`` of
        ``M qdd = h``, the damping ``D`` (n x n: the friction slopes, the contact
        friction's, the stops') and the stiffness ``K`` (n x n: the contact's, the stops'),
        e.g. :func:`forcectrl.closedloop.plant.plant_mechanics`.
    Ts : float
        The sample time (s).
    substeps : int
        Steps per sample: a loop of bodies of :func:`unroll` steps in the generated code.

    Returns
    -------
    casadi.Function
        ``(z, u, *constants) -> z_next``.
    """
    z, u, rest, names = _symbols(mechanics)
    n = z.shape[0] // 2
    h, g = Ts / substeps, ROS2_GAMMA
    M, f1, D, K = mechanics(z, u, *rest)
    W = M + g * h * D + (g * h) ** 2 * K
    L, P = ldl(W)

    def stage(r_q: ca.SX, Mr_qd: ca.SX) -> ca.SX:
        k_qd = ldl_solve(L, P, Mr_qd - g * h * (K @ r_q))
        return ca.vertcat(r_q + g * h * k_qd, k_qd)

    k1 = stage(z[n:], f1)
    z2 = z + h * k1
    M2, f2, _, _ = mechanics(z2, u, *rest)
    a2 = ldl_solve(*ldl(M2), f2)
    k2 = stage(z2[n:] - 2 * k1[:n], M @ (a2 - 2 * k1[n:]))
    x = z + h * (1.5 * k1 + 0.5 * k2)
    sub = ca.Function("ros2_substep", [z, u, *rest], [x], ["z", "u", *names], ["z_next"])
    return _repeat(sub, substeps, "rosenbrock")


def cvodes_step(dynamics: ca.Function, Ts: float, tol: float = 1e-10) -> ca.Function:
    """CVODES (BDF, Newton with a dense Jacobian) over one sample Ts, input held constant.

    Parameters
    ----------
    dynamics : casadi.Function
        ``(z, u, *constants) -> zdot``.
    Ts : float
        The sample time (s).
    tol : float
        Relative and absolute tolerance.

    Returns
    -------
    casadi.Function
        ``(z, u, *constants) -> z_next`` (an MX function; evaluate it numerically).
    """
    z, u, rest, names = _symbols(dynamics)
    p = ca.vertcat(u, *rest)
    ode = {"x": z, "p": p, "ode": dynamics(z, u, *rest)}
    F = ca.integrator("plant_cvodes", "cvodes", ode, 0.0, Ts,
                      {"abstol": tol, "reltol": tol, "max_num_steps": 1_000_000})
    args = dynamics.mx_in()
    out = F(x0=args[0], p=ca.vertcat(*args[1:]))["xf"]
    return ca.Function("cvodes", args, [out], ["z", "u", *names], ["z_next"])
