"""The dynamic regressor: the joint torques of eq. (1) as a linear function of the arm's
standard parameters.

``tau = B(q) qdd + C(q, qd) qd + g(q) + d(qd) = Y(q, qd, qdd) theta`` holds exactly for the
spec's joint friction law ``d_i = F_v qd_i + F_c tanh(qd_i / v_c)`` (the velocity scale
``v_c`` fixed by the spec). Per joint i, 13 parameters, the first ten in Pinocchio's order
(``computeJointTorqueRegressor``), all in link i's frame (the frame the spec gives the
inertia in):

====== ==================================================================
m      link mass
mx..mz first moments m c (3)
Ixx..  the rotational inertia about the link frame's origin (6: Ixx, Ixy,
       Iyy, Ixz, Iyz, Izz)
Ia     rotor inertia reflected to the joint
fv     viscous friction coefficient
fc     Coulomb friction level
====== ==================================================================

Y is derived from the same chain and the same recursive Newton-Euler
(:func:`modelgen.recursive.rnea`) as ``rnea``, run over symbolic parameters: the torques are
linear in them, so ``Y = d tau / d theta`` has no parameter left in it, and its structural
zeros (a joint's torque never depends on the links before it) fold away.

Examples
--------
>>> import casadi as ca
>>> from modelgen.chain import from_dh
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> ch = from_dh(load_spec(shipped_spec_path("planar2r")))
>>> q, qd, qdd = (ca.SX.sym(s, 2) for s in ("q", "qd", "qdd"))
>>> regressor(ch, q, qd, qdd).shape
(2, 26)
>>> parameter_names(2)[:4]
['m1', 'mx1', 'my1', 'mz1']
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from modelgen import recursive, transmission
from modelgen.chain import Chain
from modelgen.floats import dot
from modelgen.transmission import MOTOR_KINDS

__all__ = ["KINDS", "PER_JOINT", "motor_count", "parameter_names", "parameter_values", "priority",
           "regressor", "slotine_li_terms"]

#: the standard parameters of one joint, in the regressor's column order
KINDS = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz", "Ia", "fv", "fc")
#: standard parameters per joint
PER_JOINT = len(KINDS)
#: the order a joint's parameters are offered to the base-parameter QR
#: (:func:`modelgen.base.base_parameters`): those Khalil's rules keep first, then Iyy, mz and
#: m, which they group into others, and the rotor inertia, grouped into the inertia about
#: the joint axis where that is identifiable
_PRIORITY = ("Ixx", "Ixy", "Ixz", "Iyz", "Izz", "mx", "my", "Iyy", "mz", "m", "Ia", "fv", "fc")
#: (row, column) of Ixx, Ixy, Iyy, Ixz, Iyz, Izz in the 3x3 tensor
_TENSOR = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))


def parameter_names(n: int, motors: int = 0) -> list[str]:
    """The regressor's column names, ``m1, mx1, ..., fc1, m2, ...`` (joint index from 1),
    and behind a transmission the motors' ``Im1, fvm1, fcm1, Im2, ...`` after them
    (:mod:`modelgen.transmission`)."""
    return ([f"{k}{i + 1}" for i in range(n) for k in KINDS]
            + [f"{k}{i + 1}" for i in range(motors) for k in MOTOR_KINDS])


def motor_count(chain: Chain) -> int:
    """The motors whose parameters follow the joints' (n behind a transmission, else 0)."""
    return chain.n if chain.transmission is not None else 0


def priority(n: int, motors: int = 0) -> list[int]:
    """Column indices in the order the base-parameter QR takes them: link by link from the
    base, each in the order of Khalil's grouping rules (kept parameters first), then the
    motors' (grouped into a joint's rotor inertia and friction where they are collinear,
    as an uncoupled motor's are)."""
    return ([i * PER_JOINT + KINDS.index(k) for i in range(n) for k in _PRIORITY]
            + list(range(PER_JOINT * n, PER_JOINT * n + len(MOTOR_KINDS) * motors)))


def parameter_values(chain: Chain) -> np.ndarray:
    """The spec's standard parameters theta (13 n), in the order of :func:`parameter_names`.

    The inertia is taken about the link frame's origin: ``I_o = I_c + m (|c|^2 1 - c c^T)``.
    """
    out = []
    for j in chain.joints:
        m, c = float(j.mass), np.array(j.com, dtype=float)
        A = j.inertia_matrix + m * (dot(c, c) * np.eye(3) - np.outer(c, c))
        out += [m, *(m * c), *(float(A[r, k]) for r, k in _TENSOR)]
        out += [j.rotor_inertia, j.viscous, j.coulomb]
    if chain.transmission is not None:
        out += chain.transmission.values()
    return np.array(out, dtype=float)


def _symbolic_bodies(theta: ca.SX, n: int) -> tuple[list, ca.SX]:
    bodies, rotors = [], []
    for i in range(n):
        t = theta[i * PER_JOINT:(i + 1) * PER_JOINT]
        A = [[None] * 3 for _ in range(3)]
        for k, (r, c) in enumerate(_TENSOR):
            A[r][c] = A[c][r] = t[4 + k]
        bodies.append((t[0], t[1:4], A))
        rotors.append(t[10])
    return bodies, ca.vertcat(*rotors)


def regressor(chain: Chain, q: ca.SX, qd: ca.SX, qdd: ca.SX, qd_r: ca.SX | None = None
              ) -> ca.SX:
    """Y(q, qd, qdd) (n x 13 n) with ``Y theta = rnea(q, qd, qdd) + friction(qd)``, eq. (1).

    With ``qd_r``, Slotine and Li's regressor ``Y(q, qd, qd_r, qdd_r)`` (``qdd`` standing
    for the reference acceleration ``qdd_r``): ``Y theta = B qdd_r + C(q, qd) qd_r + g +
    friction(qd)`` with C the Christoffel matrix (:func:`modelgen.recursive.rnea`), the
    regressor of an adaptive law whose ``Bdot - 2C`` is skew (Slotine and Li 1987).

    Parameters
    ----------
    chain : Chain
        The arm (any front end).
    q, qd, qdd : casadi.SX
        Joint positions, velocities and accelerations (n symbols each).
    qd_r : casadi.SX, optional
        The reference velocity (n symbols).
    """
    theta = ca.SX.sym("theta", len(parameter_names(chain.n, motor_count(chain))))
    Y = ca.jacobian(_torques(chain, q, qd, qdd, qd_r, theta), theta)
    if ca.depends_on(Y, theta):  # the torques are linear in theta by construction
        raise AssertionError("the regressor depends on the parameters")
    return _fold_zeros(Y, [q, qd, qdd] if qd_r is None else [q, qd, qd_r, qdd])


def _torques(chain: Chain, q: ca.SX, qd: ca.SX, qdd: ca.SX, qd_r: ca.SX | None,
             theta: ca.SX) -> ca.SX:
    """The torques of eq. (1) (Slotine and Li's with ``qd_r``) over symbolic standard
    parameters theta: Newton-Euler, the joints' friction and the motors' terms."""
    n = chain.n
    bodies, rotors = _symbolic_bodies(theta, n)
    tau = (recursive.rnea(chain, q, qd, qdd, bodies=bodies, rotors=rotors, qd_r=qd_r)
           + _friction(chain, theta, qd))
    t = chain.transmission
    if t is not None:
        motors = theta[PER_JOINT * n:]
        tau = (tau + transmission.motor_inertia_torque(t, qdd, motors)
               + transmission.motor_friction(t, qd, motors))
    return tau


def _friction(chain: Chain, theta: ca.SX, qd: ca.SX) -> ca.SX:
    """The spec's friction law, linear in the symbolic fv, fc of each joint."""
    return ca.vertcat(*(theta[i * PER_JOINT + 11] * qd[i] + theta[i * PER_JOINT + 12]
                        * ca.tanh(qd[i] / float(j.coulomb_velocity))
                        for i, j in enumerate(chain.joints)))


def _ops(outs: list[ca.SX], ins: list[ca.SX]) -> int:
    f = ca.Function("f", ins, [ca.densify(o) for o in outs], {"cse": True})
    return int(f.n_instructions() - f.nnz_in() - f.nnz_out())


def slotine_li_terms(chain: Chain, q: ca.SX, qd: ca.SX, qd_r: ca.SX, qdd_r: ca.SX,
                     theta: ca.SX, s: ca.SX, Y: ca.SX) -> tuple[ca.SX, ca.SX, str]:
    """What an adaptive law needs of the regressor at one sample: ``tau = Y theta`` and
    ``Y^T s`` (13 n), Y Slotine and Li's (:func:`regressor` with ``qd_r``), in the cheaper of
    two forms, and its name: ``regressor`` (the products with Y) or ``parametric`` (the
    symmetrised Newton-Euler over the parameters theta, and its gradient ``d(s^T tau) /
    d theta``, which CasADi forms in reverse mode: on the Panda half the operations).

    Parameters
    ----------
    chain : Chain
        The arm.
    q, qd, qd_r, qdd_r, theta, s : casadi.SX
        Symbols: the state, the reference velocity and acceleration, the 13 n standard
        parameters and the sliding variable.
    Y : casadi.SX
        The Slotine-Li regressor of these q, qd, qd_r, qdd_r.
    """
    tau = _torques(chain, q, qd, qdd_r, qd_r, theta)
    forms = {"regressor": (Y @ theta, Y.T @ s),
             "parametric": (tau, ca.gradient(ca.dot(s, tau), theta))}
    ins = [q, qd, qd_r, qdd_r, theta, s]
    cost = {k: _ops(list(v), ins) for k, v in forms.items()}
    best = min(cost, key=lambda k: (cost[k], k != "regressor"))  # ties: the products
    return *forms[best], best


def _fold_zeros(Y: ca.SX, inputs: list[ca.SX], states: int = 4) -> ca.SX:
    """Y without the entries that are zero at seeded random states: expressions that cancel
    to zero (a polynomial that vanishes at random points is zero with probability 1) are
    made structural zeros, so that they cost nothing."""
    f = ca.Function("Y", inputs, [Y])
    rng = np.random.default_rng(12345)
    live = np.zeros(Y.shape, dtype=bool)
    for _ in range(states):
        v = np.array(f(*(rng.uniform(-2, 2, x.numel()) for x in inputs)))
        live |= np.abs(v) > 1e-13 * max(1.0, float(np.abs(v).max()))
    out = ca.SX(*Y.shape)
    for r, c in zip(*np.nonzero(live), strict=True):
        out[int(r), int(c)] = Y[int(r), int(c)]
    return out
