"""The benchmark baseline: a straightforward CasADi Lagrangian of the same robot.

B from base-frame link Jacobians, C from the Christoffel symbols of B, g from the
link Jacobians, J and Jdot by differentiation, all five in one CasADi Function with cse.
This is what one writes first from a textbook (Siciliano et al., sec. 7.2); modelgen's
derivation is measured against it.
"""

from __future__ import annotations

import casadi as ca

from modelgen.chain import Chain, as_chain
from modelgen.kinematics import forward_kinematics, joint_axis_in_link, tool_position
from modelgen.spec import RobotSpec
from modelgen.symbolic import CasadiBackend


def baseline_function(robot: RobotSpec | Chain) -> ca.Function:
    """(q, qd) -> (B, C, g, J, Jdot), textbook Lagrangian, one Function with cse."""
    bk = CasadiBackend()
    spec = as_chain(robot)
    n = spec.n
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    frames = forward_kinematics(bk, spec, q)
    B = ca.SX.zeros(n, n)
    gvec = ca.SX.zeros(n, 1)
    g0 = ca.DM(spec.gravity)
    for i, j in enumerate(spec.joints):
        R, p = frames[i]
        pc = p + R @ ca.DM(j.com)
        Jv = ca.jacobian(pc, q)
        # angular Jacobian: column k is joint k's axis (revolute joints), in the base frame
        Jw = ca.SX.zeros(3, n)
        for k in range(i + 1):
            jk = spec.joints[k]
            if jk.type == "revolute":
                Jw[:, k] = frames[k][0] @ joint_axis_in_link(bk, jk)[0]
        Ib = R @ ca.DM(j.inertia_matrix) @ R.T
        B += j.mass * (Jv.T @ Jv) + Jw.T @ Ib @ Jw
        gvec -= j.mass * (Jv.T @ g0)
    B += ca.diag(ca.DM([j.rotor_inertia for j in spec.joints]))
    dB = [ca.jacobian(B[:, k], q) for k in range(n)]  # dB[k][i, m] = dB_ik/dq_m
    C = ca.SX.zeros(n, n)
    for i in range(n):
        for jj in range(n):
            for k in range(n):
                c = 0.5 * (dB[jj][i, k] + dB[k][i, jj] - dB[k][jj, i])
                C[i, jj] += c * qd[k]
    p = tool_position(bk, spec, q)
    J = ca.jacobian(p, q)
    Jdot = ca.jtimes(J, q, qd)
    return ca.Function("baseline", [q, qd], [B, C, gvec, J, Jdot], {"cse": True})


__all__ = ["baseline_function"]
