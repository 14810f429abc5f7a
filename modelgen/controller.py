"""The paper's inverse-dynamics parallel force/position controller, one sample, symbolic.

modelgen emits one control-step function per force law next to the model functions
(``controller_<law>`` in ``generated/<robot>/``), so that the simulation and an embedded
target run the same generated code. The laws (sections 3-5 of the paper):

* ``regulation``: f_c = f_tilde (eq. (13));
* ``known_stiffness``: f_c = phi / k_hat, phi = f_tilde + (fdd_d + lambda2 fd_d) / lambda1
  (eqs. (15)-(16));
* ``adaptive``: f_c = theta_hat phi + theta_hat' phibar, phibar' + lambda3 phibar = phi
  with phibar(0) = phi(0), theta_hat' = gamma phibar^T f_tilde (eqs. (24)-(26)).

Common to all: inverse dynamics (8), parallel action a = a_p + a_f (10), the corrected
position action a_p = pdd_d + kD (pd_d - pdot) + kP (p_d - p) (eq. (11), see
``../shared/paper-errata.md``), a_f = xi'' + kD xi' + kP xi (12) and the force filter
xi'' + lambda2 xi' = lambda1 f_c (14). The controller states advance by forward Euler
over the sample time, which is a run-time parameter like the gains.

Examples
--------
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> from modelgen.derive import derive_casadi
>>> m = derive_casadi(load_spec(shipped_spec_path("smart3")))
>>> [d.name for d in declare_controllers(m)]
['controller_regulation', 'controller_known_stiffness', 'controller_adaptive']
"""

from __future__ import annotations

import casadi as ca

from modelgen.derive import SymbolicModel

__all__ = ["INPUTS", "LAWS", "PARAMS", "STATE", "controller_expressions", "declare_controllers",
           "supports_controller"]

LAWS = ("regulation", "known_stiffness", "adaptive")
#: controller state entries, in order (``phibar_set`` is 0 before the first sample)
STATE = ("xi_x", "xi_y", "xi_z", "xid_x", "xid_y", "xid_z", "phibar_x", "phibar_y",
         "phibar_z", "theta_hat", "phibar_set")
#: run-time parameters, in order
PARAMS = ("kP", "kD", "lambda1", "lambda2", "lambda3", "gamma", "k_hat", "Ts")
#: inputs of a controller step besides q, qd (name, size)
INPUTS = (("f", 3), ("p_d", 3), ("pd_d", 3), ("pdd_d", 3), ("f_d", 3), ("fd_d", 3),
          ("fdd_d", 3), ("x", len(STATE)), ("params", len(PARAMS)))


def supports_controller(model: SymbolicModel) -> bool:
    """Eq. (8) inverts the 3 x n translational Jacobian: the arm needs n = 3 joints."""
    return model.spec.n == 3


def controller_expressions(model: SymbolicModel, law: str) -> tuple[dict[str, ca.SX],
                                                                     dict[str, ca.SX]]:
    """Inputs and outputs of one control sample of ``law`` (see the module docstring).

    Returns
    -------
    inputs, outputs : dict
        Inputs ``q, qd`` (the model's symbols) and :data:`INPUTS`; outputs ``u`` (joint
        torques of eq. (8)) and ``x_next`` (controller state after one sample).
    """
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    if not supports_controller(model):
        raise ValueError(f"{model.spec.name}: the controller of eq. (8) needs n = 3 joints "
                         f"(a square translational Jacobian), this arm has {model.spec.n}")
    q, qd = model.q, model.qd
    ins = {"q": q, "qd": qd, **{name: ca.SX.sym(name, size) for name, size in INPUTS}}
    f, p_d, pd_d, pdd_d = ins["f"], ins["p_d"], ins["pd_d"], ins["pdd_d"]
    f_d, fd_d, fdd_d, x, prm = ins["f_d"], ins["fd_d"], ins["fdd_d"], ins["x"], ins["params"]
    kP, kD, l1, l2, l3, gamma, k_hat, Ts = (prm[i] for i in range(len(PARAMS)))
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
    a_f = xidd + kD * xid + kP * xi                   # eq. (12)
    J = model.J
    a_p = pdd_d + kD * (pd_d - J @ qd) + kP * (p_d - model.p)  # eq. (11), corrected
    a = a_p + a_f                                     # eq. (10)
    # eq. (8): u = B qdd_c + C qd + g + d + J^T f with qdd_c = J^-1 (a - Jdot qd): the inverse
    # dynamics term as one call of the generated rnea (whichever form had fewer operations)
    qdd_c = ca.solve(J, a - model.Jdot @ qd)
    u = ca.substitute(model.rnea, model.qdd, qdd_c) + model.d + J.T @ f
    x_next = ca.vertcat(xi + Ts * xid, xid + Ts * xidd, phibar + Ts * phibar_dot,
                        theta + Ts * theta_dot, 1)
    return ins, {"u": u, "x_next": x_next}


def declare_controllers(model: SymbolicModel) -> list:
    """One :class:`~modelgen.emit.FunctionDecl` per force law (empty if unsupported)."""
    from modelgen.emit import FunctionDecl

    if not supports_controller(model):
        return []
    docs = {"regulation": "controller step, force regulation law eq. (13)",
            "known_stiffness": "controller step, known-stiffness law eqs. (15)-(16)",
            "adaptive": "controller step, adaptive law eqs. (24)-(26)"}
    out = []
    for law in LAWS:
        ins, outs = controller_expressions(model, law)
        out.append(FunctionDecl(f"controller_{law}", tuple(ins.items()), tuple(outs.items()),
                                docs[law] + "; eqs. (8), (10)-(12), (14)"))
    return out
