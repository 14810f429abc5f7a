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

Arms of any size (n >= 3). The task is the tool point's position (``none``, m = 3), the
tool frame's pose (``full``, m = 6, n >= 6) or the position and the tool's approach axis,
its roll left free (``axis``, m = 5, n >= 5). For ``full`` the orientation action is
``a_o = -kD_o omega + kP_o e_O`` with ``omega = J_o qd`` and e_O the vector part (eta >= 0)
of the quaternion of ``R_d R_e^T`` for a constant R_d (:mod:`forcectrl.symbolic.orientation`); for
``axis`` it is ``S (kP_o e_a - kD_o omega)`` with ``e_a = z_e x z_d`` (the turn that takes
the tool's z axis onto R_d's) and S the tool frame's x and y rows, the two directions a
turn of z_e moves in (the rows ``S J_o`` and the drift ``S Jg_drift``: ``dS/dt omega`` is
zero). The force acts on the position part only (point contact). With ``a = [a_p; a_o]``
(or ``a_p``) and the matching m x n rows J, the joint acceleration of eq. (8) is
``qdd_c = J^-1 (a - Jdot qd)`` for n = m and, for n > m,
``qdd_c = J_B+ (a - Jdot qd) + (I - J_B+ J) z`` with the dynamically consistent inverse
``J_B+ = B^-1 J^T (J B^-1 J^T)^-1`` and the null-space term ``z = -kN qd + kq (q_post -
q)``: damping kN and a posture q_post of stiffness kq; the torque is
``u = B qdd_c + C qd + d + g + J_p^T f``. For n = 3 and ``none`` this is the paper's
controller exactly.

Examples
--------
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> from modelgen.derive import derive_casadi
>>> m = derive_casadi(load_spec(shipped_spec_path("smart3")))
>>> [d.name for d in declare_controllers(m)]
['controller_regulation', 'controller_known_stiffness', 'controller_adaptive']
>>> orientations(7)
('none', 'full', 'axis')
"""

from __future__ import annotations

import casadi as ca

from forcectrl.symbolic.forcelaw import force_filter, force_state_next
from forcectrl.symbolic.layout import (  # the layout the runtime loads is the runtime's own
    LAWS,
    ORIENTATIONS,
    PARAMS,
    STATE,
    controller_name,
    task_dimension,
)
from forcectrl.symbolic.linalg import spd_solve
from forcectrl.symbolic.orientation import axis_error, orientation_error
from modelgen.decl import FunctionDecl
from modelgen.derive import SymbolicModel

__all__ = ["INPUTS", "LAWS", "ORIENTATIONS", "PARAMS", "STATE", "controller_expressions",
           "controller_name", "declare_controllers", "orientations", "supports_controller"]

#: inputs of a controller step besides q, qd (name, shape)
INPUTS = (("f", (3, 1)), ("p_d", (3, 1)), ("pd_d", (3, 1)), ("pdd_d", (3, 1)), ("f_d", (3, 1)),
          ("fd_d", (3, 1)), ("fdd_d", (3, 1)), ("R_d", (3, 3)), ("x", (len(STATE), 1)),
          ("params", (len(PARAMS), 1)))


def supports_controller(model: SymbolicModel) -> bool:
    """The 3-D position task needs n >= 3 joints."""
    return model.chain.n >= 3


def orientations(n: int) -> tuple[str, ...]:
    """The orientation modes an n-joint arm supports: the task dimension m <= n."""
    return tuple(o for o in ORIENTATIONS if task_dimension(o) <= n)


def controller_expressions(model: SymbolicModel, law: str, orientation: str = "none"
                           ) -> tuple[dict[str, ca.SX], dict[str, ca.SX]]:
    """Inputs and outputs of one control sample of ``law`` (see the module docstring).

    Returns
    -------
    inputs, outputs : dict
        Inputs ``q, qd`` (the model's symbols), :data:`INPUTS` and ``q_post`` (n, the
        null-space posture); outputs ``u`` (joint torques of eq. (8)) and ``x_next``
        (controller state after one sample).
    """
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be one of {ORIENTATIONS}, got {orientation!r}")
    n = model.chain.n
    if orientation not in orientations(n):
        raise ValueError(f"{model.chain.name}: the task orientation {orientation!r} has "
                         f"m = {task_dimension(orientation)} dimensions, more than the "
                         f"arm's {n} joints")
    q, qd = model.q, model.qd
    ins = {"q": q, "qd": qd, **{name: ca.SX.sym(name, *shape) for name, shape in INPUTS},
           "q_post": ca.SX.sym("q_post", n)}
    f, p_d, pd_d, pdd_d = ins["f"], ins["p_d"], ins["pd_d"], ins["pdd_d"]
    f_d, fd_d, fdd_d, x, prm = ins["f_d"], ins["fd_d"], ins["fdd_d"], ins["x"], ins["params"]
    kP, kD, l1, l2, l3, gamma, k_hat, Ts, kP_o, kD_o, kN, kq = (prm[i]
                                                                for i in range(len(PARAMS)))
    # the force law and filter: eqs. (13)-(16), (24)-(26) and (14)
    ff = force_filter(law, f, f_d, fd_d, fdd_d, x, l1, l2, l3, gamma, k_hat)
    xi, xid, xidd = ff.xi, ff.xid, ff.xidd
    a_f = xidd + kD * xid + kP * xi                   # eq. (12)
    J_p = model.J
    a_p = pdd_d + kD * (pd_d - J_p @ qd) + kP * (p_d - model.p)  # eq. (11), corrected
    a = a_p + a_f                                     # eq. (10)
    J, drift = J_p, model.Jdot @ qd
    if orientation == "full":
        J_o = model.Jg[3:, :]
        e_O = orientation_error(R_d=ins["R_d"], R_e=model.R)
        a = ca.vertcat(a, -kD_o * (J_o @ qd) + kP_o * e_O)
        J, drift = ca.vertcat(J_p, J_o), ca.vertcat(drift, model.Jg_drift[3:])
    elif orientation == "axis":
        J_o, S = model.Jg[3:, :], model.R[:, :2].T
        e_a = axis_error(ins["R_d"], model.R)
        a = ca.vertcat(a, S @ (kP_o * e_a - kD_o * (J_o @ qd)))
        J, drift = ca.vertcat(J_p, S @ J_o), ca.vertcat(drift, S @ model.Jg_drift[3:])
    if J.shape[0] == n:
        qdd_c = ca.solve(J, a - drift)                # eq. (8): J^-1 (a - Jdot qd)
    else:
        # J_B+ (a - Jdot qd) + (I - J_B+ J) z with z = -kN qd + kq (q_post - q) and the
        # dynamically consistent inverse J_B+ = B^-1 J^T (J B^-1 J^T)^-1: one LDL^T solve
        # of B and one m x m solve
        z = -kN * qd + kq * (ins["q_post"] - q)
        Y = spd_solve(model.B, J.T)
        qdd_c = z + Y @ ca.solve(J @ Y, a - drift - J @ z)
    # u = B qdd_c + C qd + g + d + J_p^T f: the inverse dynamics term as one call of the
    # generated rnea (whichever form had fewer operations)
    # (densified: a structurally zero entry of qdd_c, as a joint that J does not move gives,
    # would not match the dense qdd it replaces)
    u = ca.substitute(model.rnea, model.qdd, ca.densify(qdd_c)) + model.d + J_p.T @ f
    return ins, {"u": u, "x_next": force_state_next(ff, Ts)}


def declare_controllers(model: SymbolicModel) -> list[FunctionDecl]:
    """One :class:`~modelgen.decl.FunctionDecl` per force law and supported orientation."""
    if not supports_controller(model):
        return []
    docs = {"regulation": "controller step, force regulation law eq. (13)",
            "known_stiffness": "controller step, known-stiffness law eqs. (15)-(16)",
            "adaptive": "controller step, adaptive law eqs. (24)-(26)"}
    tasks = {"none": "position task", "full": "full-pose task",
             "axis": "position and approach-axis task"}
    out = []
    for orientation in orientations(model.chain.n):
        for law in LAWS:
            ins, outs = controller_expressions(model, law, orientation)
            out.append(FunctionDecl(controller_name(law, orientation), tuple(ins.items()),
                                    tuple(outs.items()),
                                    f"{docs[law]}; eqs. (8), (10)-(12), (14); "
                                    f"{tasks[orientation]}"))
    return out
