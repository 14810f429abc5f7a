"""The plant's integrators over one control sample Ts, the torque held (zero-order hold).

Four schemes, all ``(z, u, *constants) -> z_next`` CasADi functions with ``z = [q; qd]``
(with ``error=True`` a second output, the step's error estimate, below):

* :func:`dopri5_step`: the Dormand-Prince 5(4) pair (Dormand and Prince 1980) in
  ``substeps`` equal steps, propagating the fifth-order solution; its embedded
  fourth-order solution gives each step's local error estimate
  ``e = h sum_i (b_i - b*_i) k_i``. The default where an explicit scheme is stable: the
  run's plant step is chosen by these estimates (:mod:`forcectrl.simulate`);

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

**Error estimates.** A step's estimate is the scaled norm ``max_i |e_i| / max(1, |z_i|)``
(absolute on q in rad and qd in rad/s, relative where a value is larger than 1), summed
over the sample's substeps. Dormand-Prince's ``e`` is the error of its fourth-order
solution, so it bounds the propagated fifth-order one from above; ROS2's is the difference
to its embedded first-order solution ``z + h k1`` (Verwer et al. 1999), ``h (k1 + k2) / 2``
in its stage notation, likewise conservative. RK4 has no embedded pair: its estimate is 0
(``rk4`` is a fixed step, chosen by hand).

References
----------
J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta formulae", J. Comput.
Appl. Math. 6 (1980) 19-26.

J. G. Verwer, E. J. Spee, J. G. Blom, W. Hundsdorfer, "A second-order Rosenbrock method
applied to photochemical dispersion problems", SIAM J. Sci. Comput. 20 (1999) 1456-1480.
"""

from __future__ import annotations

import math

import casadi as ca

from forcectrl.symbolic.linalg import ldl, ldl_solve

__all__ = ["ESTIMATED", "INTEGRATORS", "ROS2_GAMMA", "UNROLL", "cvodes_step", "dopri5_step",
           "rk4_step", "rosenbrock_step", "unroll"]

#: the fixed-step schemes a scenario may choose (``simulation.integrator``)
INTEGRATORS = ("dopri5", "rk4", "rosenbrock")
#: the schemes whose steps carry an error estimate
ESTIMATED = ("dopri5", "rosenbrock")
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


def _scaled(e: ca.SX, z: ca.SX) -> ca.SX:
    """The scaled norm of an error estimate: ``max_i |e_i| / max(1, |z_i|)``."""
    return ca.mmax(ca.fabs(e) / ca.fmax(1, ca.fabs(z)))


def _repeat_with_error(one: ca.Function, substeps: int, name: str) -> ca.Function:
    """:func:`_repeat` of a substep ``(z, u, *c) -> (z_next, e)``: ``(z, u, *c) ->
    (z_next, error)``, the substeps' estimates summed (carried as one more state entry)."""
    names = ["z", "u", *(one.name_in(i) for i in range(2, one.n_in()))]
    args = one.sx_in()
    za = ca.SX.sym("za", args[0].numel() + 1)
    zn, e = one(za[:-1], *args[1:])
    aug = ca.Function(name + "_substep", [za, *args[1:]], [ca.vertcat(zn, za[-1] + e)],
                      names, ["z_next"])
    rep = _repeat(aug, substeps, name)
    sym = one.sx_in() if rep.is_a("SXFunction") else one.mx_in()
    out = rep(ca.vertcat(sym[0], 0), *sym[1:])
    n = args[0].numel()
    return ca.Function(name, sym, [out[:n], out[n]], names, ["z_next", "error"],
                       {"cse": True} if rep.is_a("SXFunction") else {})


#: Dormand-Prince 5(4): the nodes, the stages' coefficients, the fifth-order weights and
#: the difference to the embedded fourth-order ones (b - b*)
_DP_A = ((), (1 / 5,), (3 / 40, 9 / 40), (44 / 45, -56 / 15, 32 / 9),
         (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
         (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656))
_DP_B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84)
_DP_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


def dopri5_step(dynamics: ca.Function, Ts: float, substeps: int, error: bool = False
                ) -> ca.Function:
    """Dormand-Prince 5(4) over one sample Ts in ``substeps`` equal steps, input held.

    Per step ``k_i = f(z + h sum_j a_ij k_j)`` for the six stages, ``z_next = z + h sum_i
    b_i k_i`` (fifth order), and with ``k_7 = f(z_next)`` the local error estimate
    ``e = h sum_i (b_i - b*_i) k_i`` of the embedded fourth-order solution (see the module
    docstring).

    Parameters
    ----------
    dynamics : casadi.Function
        ``(z, u, *constants) -> zdot``.
    Ts : float
        The sample time (s).
    substeps : int
        Steps per sample.
    error : bool
        Return the error estimate as a second output (``error``).

    Returns
    -------
    casadi.Function
        ``(z, u, *constants) -> z_next`` (``, error``).
    """
    z, u, rest, names = _symbols(dynamics)
    h = Ts / substeps
    k = []
    for row in _DP_A:
        k.append(dynamics(z + h * sum((a * kj for a, kj in zip(row, k, strict=True)),
                                      ca.SX.zeros(z.shape)), u, *rest))
    x = z + h * sum((b * ki for b, ki in zip(_DP_B, k, strict=True)), ca.SX.zeros(z.shape))
    k.append(dynamics(x, u, *rest))
    e = h * sum((c * ki for c, ki in zip(_DP_E, k, strict=True)), ca.SX.zeros(z.shape))
    sub = ca.Function("dopri5_substep", [z, u, *rest], [x, _scaled(e, x)],
                      ["z", "u", *names], ["z_next", "error"])
    if error:
        return _repeat_with_error(sub, substeps, "dopri5")
    one = ca.Function("dopri5_substep", [z, u, *rest], [x], ["z", "u", *names], ["z_next"])
    return _repeat(one, substeps, "dopri5")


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


def rosenbrock_step(mechanics: ca.Function, Ts: float, substeps: int, error: bool = False
                    ) -> ca.Function:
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
    error : bool
        Return the error estimate against the embedded first-order solution as a second
        output (``error``; see the module docstring).

    Returns
    -------
    casadi.Function
        ``(z, u, *constants) -> z_next`` (``, error``).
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
    if error:  # against the embedded first-order z + h k1
        sub = ca.Function("ros2_substep", [z, u, *rest], [x, _scaled(h * 0.5 * (k1 + k2), x)],
                          ["z", "u", *names], ["z_next", "error"])
        return _repeat_with_error(sub, substeps, "rosenbrock")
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
