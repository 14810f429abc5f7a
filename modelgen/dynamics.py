"""Lagrangian dynamics of eq. (1): B(q) qdd + C(q, qd) qd + d(qd) + g(q) = u - J^T f.

The terms are derived with spatial (6-D) algebra in the link frames, which keeps the
expressions short: the transform between neighbouring frames depends on one joint
only, so, for example, B(q) never depends on q_1 symbolically.

* B(q): composite-rigid-body algorithm (Featherstone, *Rigid Body Dynamics Algorithms*,
  sec. 6.2), plus the reflected rotor inertia on the diagonal.
* C(q, qd): Christoffel form, C_ij = sum_k c_ijk qd_k with
  c_ijk = (dB_ij/dq_k + dB_ik/dq_j - dB_jk/dq_i) / 2, computed as
  C = (Bdot + d(B qd)/dq - d(B qd)/dq^T) / 2 by forward-mode differentiation, so that
  Bdot - 2C is skew-symmetric.
* g(q): recursive Newton-Euler with zero velocity and a base acceleration of -gravity.
* d(qd): viscous plus smooth Coulomb friction, d_i = F_v qd_i + F_c tanh(qd_i / v_c).

Spatial vectors are ordered (angular; linear), as in Featherstone.
"""

from __future__ import annotations

from typing import Any

from modelgen.chain import Chain, ChainJoint
from modelgen.kinematics import joint_axis_in_link, link_transform
from modelgen.symbolic import Backend

__all__ = [
    "coriolis_matrix",
    "friction",
    "gravity_torque",
    "inertia_matrix",
    "joint_motion_subspace",
    "motion_transform",
    "spatial_inertia",
]


def _skew(bk: Backend, v: Any) -> Any:
    return bk.mat([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _blocks(bk: Backend, a: Any, b: Any, c: Any, d: Any) -> Any:
    """6x6 matrix [[a, b], [c, d]] from 3x3 blocks."""
    rows = []
    for top, bottom in ((a, b), (c, d)):
        for i in range(3):
            rows.append([top[i, j] for j in range(3)] + [bottom[i, j] for j in range(3)])
    return bk.mat(rows)


def spatial_inertia(bk: Backend, joint: ChainJoint) -> Any:
    """Spatial inertia (6x6) of a link about its frame origin, in link-frame coordinates.

    ``[[Ic + m cx cx^T, m cx], [m cx^T, m 1]]`` with ``cx`` the cross-product matrix of
    the centre of mass and ``Ic`` the inertia about the centre of mass.
    """
    m = bk.num(joint.mass)
    c = bk.vec([bk.num(x) for x in joint.com])
    cx = _skew(bk, c)
    ixx, iyy, izz, ixy, ixz, iyz = (bk.num(x) for x in joint.inertia)
    Ic = bk.mat([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    eye = bk.mat([[m, 0, 0], [0, m, 0], [0, 0, m]])
    return _blocks(bk, Ic + (cx @ cx.T) * m, cx * m, cx.T * m, eye)


def joint_motion_subspace(bk: Backend, joint: ChainJoint) -> Any:
    """Joint motion subspace S_i (6x1) in link frame i: the spatial velocity per unit qd_i."""
    u, r = joint_axis_in_link(bk, joint)
    if joint.type == "revolute":
        lin = _skew(bk, r) @ u  # velocity of the frame origin: r x u
        return bk.vec([u[0], u[1], u[2], lin[0], lin[1], lin[2]])
    return bk.vec([0, 0, 0, u[0], u[1], u[2]])


def motion_transform(bk: Backend, R: Any, p: Any) -> Any:
    """Spatial motion transform from parent to child coordinates.

    Parameters
    ----------
    R, p
        Rotation and origin of the child frame expressed in the parent frame.

    Returns
    -------
    X : 6x6
        ``[[E, 0], [-E px, E]]`` with ``E = R^T``.
    """
    E = R.T
    zero = bk.zeros(3, 3)
    return _blocks(bk, E, zero, -(E @ _skew(bk, p)), E)


def _transforms(bk: Backend, chain: Chain, q: Any) -> list[Any]:
    return [motion_transform(bk, *link_transform(bk, j, q[i]))
            for i, j in enumerate(chain.joints)]


def inertia_matrix(bk: Backend, chain: Chain, q: Any) -> Any:
    """Joint-space inertia matrix B(q) of eq. (1), rotor inertias included (n x n).

    Composite-rigid-body algorithm in link coordinates.
    """
    n = chain.n
    X = _transforms(bk, chain, q)
    S = [joint_motion_subspace(bk, j) for j in chain.joints]
    Ic = [spatial_inertia(bk, j) for j in chain.joints]
    for i in range(n - 1, 0, -1):
        Ic[i - 1] = Ic[i - 1] + X[i].T @ Ic[i] @ X[i]
    B = [[None] * n for _ in range(n)]
    for i in range(n):
        F = Ic[i] @ S[i]
        B[i][i] = (S[i].T @ F)[0, 0] + bk.num(chain.joints[i].rotor_inertia)
        for j in range(i - 1, -1, -1):
            F = X[j + 1].T @ F
            B[i][j] = B[j][i] = (F.T @ S[j])[0, 0]
    return bk.mat(B)


def coriolis_matrix(bk: Backend, B: Any, q: Any, qd: Any) -> Any:
    """Coriolis/centrifugal matrix C(q, qd) of eq. (1) in Christoffel form.

    ``C = (Bdot + d(B qd)/dq - (d(B qd)/dq)^T) / 2``, which equals
    ``C_ij = sum_k (dB_ij/dq_k + dB_ik/dq_j - dB_jk/dq_i) qd_k / 2`` and makes
    ``Bdot - 2C`` skew-symmetric.
    """
    Bdot = bk.jtimes(B, q, qd)
    dBqd = bk.jacobian(B @ qd, q)
    return 0.5 * (Bdot + dBqd - dBqd.T)


def gravity_torque(bk: Backend, chain: Chain, q: Any) -> Any:
    """Gravity torques g(q) of eq. (1) (n x 1): the torques that hold the arm at rest.

    Recursive Newton-Euler with zero joint velocity and acceleration and a base
    acceleration equal to minus the gravity vector.
    """
    n = chain.n
    X = _transforms(bk, chain, q)
    S = [joint_motion_subspace(bk, j) for j in chain.joints]
    g0 = [bk.num(-x) for x in chain.gravity]
    acc = bk.vec([0, 0, 0, *g0])
    forces = []
    for i in range(n):
        acc = X[i] @ acc
        forces.append(spatial_inertia(bk, chain.joints[i]) @ acc)
    tau = [None] * n
    for i in range(n - 1, -1, -1):
        tau[i] = (S[i].T @ forces[i])[0, 0]
        if i > 0:
            forces[i - 1] = forces[i - 1] + X[i].T @ forces[i]
    return bk.vec(tau)


def friction(bk: Backend, chain: Chain, qd: Any) -> Any:
    """Friction torques d(qd) of eq. (1).

    ``d_i = viscous qd_i + coulomb tanh(qd_i / coulomb_velocity)``.
    """
    out = []
    for i, j in enumerate(chain.joints):
        term = 0
        if j.viscous:
            term = bk.num(j.viscous) * qd[i]
        if j.coulomb:
            term = term + bk.num(j.coulomb) * bk.tanh(qd[i] / bk.num(j.coulomb_velocity))
        out.append(term)
    return bk.vec(out)
