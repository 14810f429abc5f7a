"""Kinematics of a chain (:mod:`modelgen.chain`): link transforms, tool point, Jacobians.

Joint i's transform is ``before_i * M(q_i + offset_i) * after_i`` with constant elementary
pieces and the joint motion M, a rotation about z (revolute) or a translation along z
(prismatic); see :mod:`modelgen.chain` for how the DH and URDF front ends fill it. All
functions take a :class:`~modelgen.symbolic.Backend` so the same code yields CasADi,
SymPy or exact-polynomial expressions.
"""

from __future__ import annotations

from typing import Any

from modelgen.chain import PLANES, Chain, ChainJoint, Piece, Rotation
from modelgen.symbolic import Backend

__all__ = [
    "Frame",
    "axis_rotation",
    "compose",
    "forward_kinematics",
    "joint_axis_in_link",
    "link_transform",
    "piece_transform",
    "tool_jacobian",
    "tool_jacobian_dot",
    "tool_position",
    "tool_transform",
]

#: A rigid transform as (R, p): rotation matrix and origin, child frame in parent coordinates;
#: None for the identity (so that products with it cost nothing in any backend).
Frame = tuple[Any, Any] | None


def axis_rotation(bk: Backend, axis: int, c: Any, s: Any) -> Any:
    """The rotation about x, y or z (axis 0, 1, 2) with cosine c and sine s."""
    rows = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    i, j = PLANES[axis]
    rows[i][i], rows[i][j], rows[j][i], rows[j][j] = c, -s, s, c
    return bk.mat(rows)


def piece_transform(bk: Backend, piece: Piece) -> tuple[Any, Any]:
    """(R, p) of one constant piece; R is None for a translation."""
    if isinstance(piece, Rotation):
        s, c = bk.sincos_const(piece.angle, piece.text)
        return axis_rotation(bk, piece.axis, c, s), None
    return None, bk.vec([bk.num(x) for x in piece.xyz])


def compose(bk: Backend, a: Frame, b: tuple[Any, Any] | None) -> Frame:
    """The product a * b of two transforms (either may be None, the identity; either part
    of ``b`` may be None: no rotation, no translation)."""
    if b is None:
        return a
    Rb, pb = b
    if a is None:
        if Rb is None:
            return bk.mat([[1, 0, 0], [0, 1, 0], [0, 0, 1]]), pb
        return Rb, pb if pb is not None else bk.vec([0, 0, 0])
    Ra, pa = a
    R = Ra if Rb is None else Ra @ Rb
    p = pa if pb is None else pa + Ra @ pb
    return R, p


def _motion(bk: Backend, joint: ChainJoint, qi: Any) -> tuple[Any, Any]:
    if joint.type == "revolute":
        theta = qi if joint.offset == 0 else qi + bk.angle(joint.offset, joint.offset_text)
        return axis_rotation(bk, 2, bk.cos(theta), bk.sin(theta)), None
    d = qi if joint.offset == 0 else qi + bk.num(joint.offset)
    return None, bk.vec([0, 0, d])


def _product(bk: Backend, pieces: tuple[Piece, ...], start: Frame = None) -> Frame:
    out = start
    for piece in pieces:
        out = compose(bk, out, piece_transform(bk, piece))
    return out


def link_transform(bk: Backend, joint: ChainJoint, qi: Any) -> tuple[Any, Any]:
    """Pose of link frame i in link frame i-1 for joint value ``qi``.

    Returns
    -------
    (R, p)
        Rotation (3x3) and origin (3x1) of link frame i expressed in frame i-1.
    """
    frame = _product(bk, joint.before)
    frame = compose(bk, frame, _motion(bk, joint, qi))
    frame = _product(bk, joint.after, frame)
    assert frame is not None  # the motion is never the identity
    return frame


def joint_axis_in_link(bk: Backend, joint: ChainJoint) -> tuple[Any, Any]:
    """Joint axis of joint i expressed in link frame i: unit direction and a point on it.

    Both are constant: with ``(A, a)`` the transform ``after_i`` from the joint frame to the
    link frame, the axis (z of the joint frame) has direction ``A^T z`` and passes through
    ``-A^T a``.
    """
    frame = _product(bk, joint.after)
    if frame is None:
        return bk.vec([0, 0, 1]), bk.vec([0, 0, 0])
    A, a = frame
    u = bk.vec([A[2, 0], A[2, 1], A[2, 2]])
    return u, -(A.T @ a)


def tool_transform(bk: Backend, chain: Chain) -> Frame:
    """The tool frame in the last link frame (None: the same frame)."""
    return _product(bk, chain.tool)


def forward_kinematics(bk: Backend, chain: Chain, q: Any) -> list[tuple[Any, Any]]:
    """Poses of all link frames in the base frame.

    Returns
    -------
    list of (R_0i, p_0i)
        One pose per joint, base to tip.
    """
    frames = []
    R, p = None, None
    for i, joint in enumerate(chain.joints):
        Ri, pi = link_transform(bk, joint, q[i])
        if R is None:
            R, p = Ri, pi
        else:
            p = p + R @ pi
            R = R @ Ri
        frames.append((R, p))
    return frames


def tool_position(bk: Backend, chain: Chain, q: Any) -> Any:
    """Tool-point position p(q) in the base frame (3x1): the tool frame's origin."""
    R, p = forward_kinematics(bk, chain, q)[-1]
    tool = tool_transform(bk, chain)
    return p if tool is None else p + R @ tool[1]


def tool_jacobian(bk: Backend, p: Any, q: Any) -> Any:
    """Translational Jacobian J(q) = dp/dq (3 x n) of eq. (2), pdot = J qdot."""
    return bk.jacobian(p, q)


def tool_jacobian_dot(bk: Backend, J: Any, q: Any, qd: Any) -> Any:
    """Time derivative of the Jacobian, Jdot(q, qd) = sum_k dJ/dq_k qd_k (3 x n)."""
    return bk.jtimes(J, q, qd)
