"""Kinematics of a DH chain: link transforms, tool-point position, Jacobians.

Conventions
-----------
Standard DH (``convention: standard``): the transform from frame i-1 to frame i is
``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; link i's frame is at its far end and
joint i moves about (or along) z_{i-1}.

Modified DH (Craig, ``convention: modified``): the transform is
``Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``; the row of joint i carries
``alpha_{i-1}`` and ``a_{i-1}``, link i's frame sits at joint i and z_i is the joint axis.

For a revolute joint the joint variable is added to ``theta``, for a prismatic one to ``d``.
All functions take a :class:`~modelgen.symbolic.Backend` so the same code yields
CasADi or SymPy expressions.
"""

from __future__ import annotations

from typing import Any

from modelgen.spec import JointSpec, RobotSpec
from modelgen.symbolic import Backend

__all__ = [
    "Frame",
    "forward_kinematics",
    "joint_axis_in_link",
    "link_transform",
    "tool_jacobian",
    "tool_jacobian_dot",
    "tool_position",
]

#: A rigid transform as (R, p): rotation matrix and origin, child frame in parent coordinates.
Frame = tuple[Any, Any]


def _joint_trig(bk: Backend, joint: JointSpec, qi: Any) -> tuple[Any, Any, Any, Any, Any]:
    """sin/cos of theta, sin/cos of alpha and the value of d for one joint."""
    sa, ca_ = bk.sincos_const(joint.alpha, joint.alpha_text)
    if joint.type == "revolute":
        theta = qi if joint.theta == 0 else qi + bk.angle(joint.theta, joint.theta_text)
        st, ct = bk.sin(theta), bk.cos(theta)
        d = bk.num(joint.d)
    else:
        st, ct = bk.sincos_const(joint.theta, joint.theta_text)
        d = qi + bk.num(joint.d)
    return st, ct, sa, ca_, d


def link_transform(bk: Backend, joint: JointSpec, convention: str, qi: Any) -> Frame:
    """Pose of link frame i in frame i-1 for joint value ``qi``.

    Parameters
    ----------
    bk : Backend
        Symbolic backend.
    joint : JointSpec
        The DH row.
    convention : {"standard", "modified"}
        DH convention of the row.
    qi : scalar expression
        Joint variable.

    Returns
    -------
    (R, p)
        Rotation (3x3) and origin (3x1) of frame i expressed in frame i-1.
    """
    st, ct, sa, ca_, d = _joint_trig(bk, joint, qi)
    a = bk.num(joint.a)
    if convention == "standard":
        R = bk.mat([[ct, -st * ca_, st * sa], [st, ct * ca_, -ct * sa], [0, sa, ca_]])
        p = bk.vec([a * ct, a * st, d])
    else:
        R = bk.mat([[ct, -st, 0], [st * ca_, ct * ca_, -sa], [st * sa, ct * sa, ca_]])
        p = bk.vec([a, -sa * d, ca_ * d])
    return R, p


def joint_axis_in_link(bk: Backend, joint: JointSpec, convention: str) -> tuple[Any, Any]:
    """Joint axis of joint i expressed in link frame i: unit direction and a point on it.

    Both are constant. Standard DH: the axis z_{i-1} has direction
    ``(0, sin alpha, cos alpha)`` and passes through ``(-a, 0, 0)`` in frame i.
    Modified DH: the axis is z_i through the origin.
    """
    if convention == "standard":
        sa, ca_ = bk.sincos_const(joint.alpha, joint.alpha_text)
        return bk.vec([0, sa, ca_]), bk.vec([-bk.num(joint.a), 0, 0])
    return bk.vec([0, 0, 1]), bk.vec([0, 0, 0])


def forward_kinematics(bk: Backend, spec: RobotSpec, q: Any) -> list[Frame]:
    """Poses of all link frames in the base frame.

    Returns
    -------
    list of (R_0i, p_0i)
        One pose per joint, base to tip.
    """
    frames = []
    R, p = None, None
    for i, joint in enumerate(spec.joints):
        Ri, pi = link_transform(bk, joint, spec.convention, q[i])
        if R is None:
            R, p = Ri, pi
        else:
            p = p + R @ pi
            R = R @ Ri
        frames.append((R, p))
    return frames


def tool_position(bk: Backend, spec: RobotSpec, q: Any) -> Any:
    """Tool-point position p(q) in the base frame (3x1)."""
    R, p = forward_kinematics(bk, spec, q)[-1]
    tool = bk.vec([bk.num(t) for t in spec.tool])
    return p + R @ tool


def tool_jacobian(bk: Backend, p: Any, q: Any) -> Any:
    """Translational Jacobian J(q) = dp/dq (3 x n) of eq. (2), pdot = J qdot."""
    return bk.jacobian(p, q)


def tool_jacobian_dot(bk: Backend, J: Any, q: Any, qd: Any) -> Any:
    """Time derivative of the Jacobian, Jdot(q, qd) = sum_k dJ/dq_k qd_k (3 x n)."""
    return bk.jtimes(J, q, qd)
