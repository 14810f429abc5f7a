"""Recursive algorithms over the chain, emitted as straight-line CasADi SX.

The expanded trigonometric polynomials (:mod:`modelgen.trigpoly`) are unbeatable for a few
joints, but their size grows like n^4-n^5. The recursive algorithms below cost O(n) or
O(n^2) and are written with 3-vector spatial algebra, so that the structure of the chain
folds away: CasADi SX simplifies products with the exact 0 and +-1 of the DH rotations,
with zero inertia entries and zero offsets when the expressions are built, and one sine
and cosine per joint are shared by everything.

* :func:`rnea`: inverse dynamics ``tau = B(q) qdd + C(q, qd) qd + g(q)`` by recursive
  Newton-Euler (rotor inertia included, friction not);
* :func:`crba`: B by composite rigid bodies.

  Both work in *joint frames* (z along the joint axis, fixed in the moving link) and
  carry vectors through the elementary rotations and translations of the DH rows, so that
  link inertias are constants and a joint's torque is one component: 15-35% fewer
  operations than the same algorithms over whole link transforms;
* :func:`coriolis`: the Christoffel-form C by the factorization of Echeandia and Wensing
  (2021), in base-frame spatial coordinates over composite inertias: with body velocity
  ``v_i``, spatial inertia ``I_i``, joint columns ``S_k`` and ``Sdot_k = v_k x S_k``,
  ``B_i = ((v_i x*) I_i - I_i (v_i x) + (I_i v_i) xbar*) / 2`` satisfies
  ``B_i + B_i^T = dI_i/dt`` and ``B_i v_i = v_i x* I_i v_i``, so that
  ``C_jk = S_j^T (Bc_m S_k + Ic_m Sdot_k)``, m = max(j, k), with ``Bc_m``, ``Ic_m`` the
  sums over the bodies m..n, gives ``C qd`` the Coriolis torques and ``Bdot - 2C``
  skew-symmetric;
* :func:`tool_kinematics`: the tool point's p, J and Jdot from the base-frame joint columns;
* :func:`tool_frame`: the tool frame's rotation, geometric Jacobian and its drift.

Examples
--------
>>> import casadi as ca
>>> from modelgen.chain import from_dh
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> ch = from_dh(load_spec(shipped_spec_path("planar2r")))
>>> q, qd, qdd = (ca.SX.sym(s, 2) for s in ("q", "qd", "qdd"))
>>> rnea(ch, q, qd, qdd).shape
(2, 1)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from modelgen.chain import PLANES, Chain, ChainJoint, Rotation
from modelgen.kinematics import axis_rotation
from modelgen.symbolic import CasadiBackend, _snap

__all__ = ["LinkBody", "Links", "coriolis", "crba", "link_bodies", "links", "rnea", "tool_frame",
           "tool_in_link", "tool_kinematics"]

_BK = CasadiBackend()


def _v(*xs) -> ca.SX:
    return ca.vertcat(*xs)


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return _v(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _skew(a: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -a[2], a[1]), ca.horzcat(a[2], 0, -a[0]),
                      ca.horzcat(-a[1], a[0], 0))


@dataclass(frozen=True)
class Body:
    """Inertial data of one link in a frame fixed to it."""

    m: float
    """Mass."""
    c: ca.SX
    """Centre of mass (3)."""
    Io: ca.SX
    """Rotational inertia about the frame origin (3x3)."""
    rotor: float
    """Reflected rotor inertia of the joint."""


@dataclass(frozen=True)
class Links:
    """The chain at joint positions q in its joint frames Z_i (z along joint i's axis,
    through the origin): poses and bodies."""

    R: list[ca.SX]
    """Rotation of joint frame i in frame i-1."""
    p: list[ca.SX]
    """Origin of joint frame i in frame i-1."""
    revolute: list[bool]
    """Joint types."""
    bodies: list[Body]
    """Inertial data."""


def _body(j: ChainJoint) -> Body:
    m = float(j.mass)
    c = _v(*(float(x) for x in j.com))
    ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in j.inertia)
    Ic = ca.SX(ca.DM([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    cx = _skew(c)
    return Body(m, c, Ic + m * (cx @ cx.T), float(j.rotor_inertia))


def _pieces_transform(pieces: list[Piece]) -> tuple[ca.SX | None, ca.SX | None]:
    """(R, p) of a product of pieces, parent to child order (None: identity parts)."""
    R = p = None
    for piece in pieces:
        if piece[0] == "r":
            rot = axis_rotation(_BK, *piece[1:])
            R = rot if R is None else R @ rot
        else:
            t = _v(*piece[1])
            t = t if R is None else R @ t
            p = t if p is None else p + t
    return R, p


def links(chain: Chain, q: ca.SX) -> Links:
    """The chain at q in its joint frames Z_i (:func:`_joint_pieces`): the transforms between
    them, the joint axes (z through the origin) and the links' inertias there (constants).

    Working in joint frames rather than link frames makes every joint column (z; 0) or (0; z)
    in its own frame, whatever the front end's link frames are (a standard DH row's axis
    is ``(0, sin alpha, cos alpha)`` off its link frame's origin; a URDF's is z already).
    """
    pieces = _joint_pieces(chain, q)
    R, p = [], []
    for hop in _hops(pieces):
        Ri, pi = _pieces_transform(hop[::-1])
        R.append(Ri if Ri is not None else ca.SX.eye(3))
        p.append(pi if pi is not None else ca.SX.zeros(3))
    bodies = []
    for j, (m, h, A) in zip(chain.joints, _joint_frame_bodies(chain, pieces), strict=True):
        c = h / m if m else ca.SX.zeros(3)
        bodies.append(Body(m, c, ca.blockcat(A), float(j.rotor_inertia)))
    return Links(R, p, [j.type == "revolute" for j in chain.joints], bodies)


def tool_in_link(chain: Chain) -> tuple[list[list[float]], list[float]]:
    """The tool frame in the last link's frame, ``(R, p)`` as numbers (row by row): where
    a payload given in the tool frame sits among the last link's parameters."""
    R, p = _pieces_transform([_piece(x) for x in chain.tool])
    R = ca.DM.eye(3) if R is None else ca.evalf(R)
    p = ca.DM.zeros(3) if p is None else ca.evalf(p)
    return ([[float(R[r, c]) for c in range(3)] for r in range(3)],
            [float(p[k]) for k in range(3)])


def _tool_pieces(chain: Chain) -> tuple[ca.SX | None, ca.SX | None]:
    """The tool frame in the last joint frame: the last joint's ``after`` and the tool."""
    return _pieces_transform([_piece(x) for x in (*chain.joints[-1].after, *chain.tool)])


def _S(ch: Links, i: int) -> tuple[ca.SX, ca.SX]:
    """Joint i's motion subspace in its joint frame: (angular, linear)."""
    z = _v(0, 0, 1)
    return (z, ca.SX.zeros(3)) if ch.revolute[i] else (ca.SX.zeros(3), z)


def _rot_sym(A: list[list[ca.SX]], axis: int, c: ca.SX, s: ca.SX) -> list[list[ca.SX]]:
    """R A R^T for symmetric A and a rotation about x, y or z (axis 0, 1, 2) by (c, s)."""
    i, j = PLANES[axis]
    k = 3 - i - j
    cc, ss, cs = c * c, s * s, c * s
    out = [row[:] for row in A]
    out[i][i] = cc * A[i][i] - 2 * cs * A[i][j] + ss * A[j][j]
    out[j][j] = ss * A[i][i] + 2 * cs * A[i][j] + cc * A[j][j]
    out[i][j] = out[j][i] = cs * (A[i][i] - A[j][j]) + (cc - ss) * A[i][j]
    out[i][k] = out[k][i] = c * A[i][k] - s * A[j][k]
    out[j][k] = out[k][j] = s * A[i][k] + c * A[j][k]
    return out


#: an elementary rigid transform: ("r", axis, cos, sin), a rotation about x, y or z (axis 0,
#: 1, 2), or ("t", (x, y, z)), a translation; each maps child coordinates to parent ones
Piece = tuple


def _piece(p) -> Piece:
    if isinstance(p, Rotation):
        return ("r", p.axis, _snap(math.cos(p.angle)), _snap(math.sin(p.angle)))
    return ("t", tuple(float(x) for x in p.xyz))


def _joint_pieces(chain: Chain, q: ca.SX) -> list[tuple[list[Piece], Piece, list[Piece]]]:
    """Each joint as elementary transforms ``(before, moving, after)`` (:mod:`modelgen.chain`).

    The frame right after joint i's moving piece (``Rz(q_i + offset)`` or ``Tz(q_i +
    offset)``) is its *joint frame* Z_i: fixed in link i, z along the joint axis through
    the origin.
    """
    out = []
    for i, j in enumerate(chain.joints):
        angle = q[i] if j.offset == 0 else q[i] + float(j.offset)
        moving: Piece = (("r", 2, ca.cos(angle), ca.sin(angle)) if j.type == "revolute"
                         else ("t", (0.0, 0.0, angle)))
        out.append(([_piece(p) for p in j.before], moving, [_piece(p) for p in j.after]))
    return out


def _rotate(axis: int, c, s, v: ca.SX) -> ca.SX:
    i, k = PLANES[axis]
    out = [v[0], v[1], v[2]]
    out[i], out[k] = c * v[i] - s * v[k], s * v[i] + c * v[k]
    return _v(*out)


def _force_to_parent(piece: Piece, n: ca.SX, f: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Force (n, f) in a piece's child coordinates, in its parent's."""
    if piece[0] == "r":
        _, axis, c, s = piece
        return _rotate(axis, c, s, n), _rotate(axis, c, s, f)
    return n + _cross(_v(*piece[1]), f), f


def _body_to_parent(piece: Piece, m, h: ca.SX, A: list[list[ca.SX]]):
    """A body (mass m, first moment h, rotational inertia A about the origin) in a piece's
    child coordinates, in its parent's: ``h' = R h``, ``A' = R A R^T`` for a rotation,
    ``h' = h + m t``, ``A' = A - [h]x [t]x - [t]x [h]x - m [t]x^2`` for a translation."""
    if piece[0] == "r":
        _, axis, c, s = piece
        return _rotate(axis, c, s, h), _rot_sym(A, axis, c, s)
    t = piece[1]
    out = [[None] * 3 for _ in range(3)]
    for a in range(3):
        others = [b for b in range(3) if b != a]
        out[a][a] = (A[a][a] + 2 * sum(t[b] * h[b] for b in others)
                     + m * sum(t[b] * t[b] for b in others))
        for b in range(a + 1, 3):
            out[a][b] = out[b][a] = A[a][b] - (t[a] * h[b] + h[a] * t[b]) - m * t[a] * t[b]
    return h + m * _v(*t), out


def _merged(pieces: list[Piece]) -> list[Piece]:
    """The same transform with consecutive translations added into one."""
    out: list[Piece] = []
    for piece in pieces:
        if piece[0] == "t" and out and out[-1][0] == "t":
            out[-1] = ("t", tuple(x + y for x, y in zip(out[-1][1], piece[1], strict=True)))
        else:
            out.append(piece)
    return out


def crba(chain: Chain, q: ca.SX) -> ca.SX:
    """B(q) by composite rigid bodies in joint frames (rotor inertia included), O(n^2).

    Everything is expressed in the joint frames Z_i of :func:`_joint_pieces`, where joint
    i's motion subspace is the z axis: link i's inertia is a constant there, and
    ``B_ij = S_j . F`` is one component of the force ``F = Ic_i S_i`` carried to Z_j. A
    composite body is carried as its mass m, first moment h = m c and rotational inertia
    about the origin, moved through the elementary rotations and translations between joint
    frames (3-D algebra instead of 6x6 congruences), so that the DH structure folds away.
    """
    n = chain.n
    pieces = _joint_pieces(chain, q)
    hops = _hops(pieces)
    comp = _joint_frame_bodies(chain, pieces)
    for i in range(n - 1, 0, -1):
        m, h, A = comp[i]
        for piece in hops[i]:
            h, A = _body_to_parent(piece, m, h, A)
        mp, hp, Ap = comp[i - 1]
        comp[i - 1] = (mp + m, hp + h, [[Ap[r][c] + A[r][c] for c in range(3)] for r in range(3)])
    revolute = [j.type == "revolute" for j in chain.joints]
    B = [[None] * n for _ in range(n)]
    for i in range(n):
        m, h, A = comp[i]
        if revolute[i]:  # F = Ic (z; 0) = (A z, z x h)
            fn, ff = _v(A[0][2], A[1][2], A[2][2]), _v(-h[1], h[0], 0)
        else:  # F = Ic (0; z) = (h x z, m z)
            fn, ff = _v(h[1], -h[0], 0), _v(0, 0, m)
        B[i][i] = (fn[2] if revolute[i] else ff[2]) + chain.joints[i].rotor_inertia
        for j in range(i - 1, -1, -1):
            for piece in hops[j + 1]:
                fn, ff = _force_to_parent(piece, fn, ff)
            B[i][j] = B[j][i] = fn[2] if revolute[j] else ff[2]
    return ca.blockcat(B)


def _motion_to_child(piece: Piece, w: ca.SX, v: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Motion (w, v at the origin) in a piece's parent coordinates, in its child's."""
    if piece[0] == "r":
        _, axis, c, s = piece
        return _rotate(axis, c, -s, w), _rotate(axis, c, -s, v)
    return w, v - _cross(_v(*piece[1]), w)


#: a link's inertial parameters in its link frame, ``(m, h = m c, A)``, A the 3x3 rotational
#: inertia about the link frame's origin as nested lists (numbers or SX symbols)
LinkBody = tuple


def link_bodies(chain: Chain) -> list[LinkBody]:
    """Each link's ``(m, m c, inertia about the link-frame origin)`` from the spec: the
    standard inertial parameters the regressor (:mod:`modelgen.regressor`) is linear in."""
    out = []
    for j in chain.joints:
        b = _body(j)
        out.append((float(b.m), b.m * b.c, [[b.Io[r, c] for c in range(3)] for r in range(3)]))
    return out


def _joint_frame_bodies(chain: Chain, pieces, bodies: list[LinkBody] | None = None
                        ) -> list[tuple[float, ca.SX, list]]:
    """Each link's (mass, first moment, rotational inertia about the origin) in its joint
    frame: constants, or expressions linear in symbolic ``bodies`` (link frames)."""
    out = []
    for _j, (_, _, after), body in zip(chain.joints, pieces, bodies or link_bodies(chain),
                                      strict=True):
        m, h, A = body
        for piece in _merged(after[::-1]):  # link frame i -> Z_i
            h, A = _body_to_parent(piece, m, h, A)
        out.append((m, h, A))
    return out


def _hops(pieces) -> list[list[Piece]]:
    """The pieces from Z_i to Z_{i-1} (the base for i = 0), child to parent."""
    return [_merged([pieces[i][1], *pieces[i][0][::-1], *(pieces[i - 1][2][::-1] if i else ())])
            for i in range(len(pieces))]


def _rnea_setup(chain: Chain, q: ca.SX, bodies: list[LinkBody] | None,
                rotors: ca.SX | None) -> tuple[list, list, list, list[bool]]:
    """What Newton-Euler walks: each link's inertia in its joint frame, the rotor inertias,
    the pieces between the joint frames, and which joints turn."""
    pieces = _joint_pieces(chain, q)
    frame_bodies = _joint_frame_bodies(chain, pieces, bodies)
    rotor = ([j.rotor_inertia for j in chain.joints] if rotors is None
             else [rotors[i] for i in range(chain.n)])
    return frame_bodies, rotor, _hops(pieces), [j.type == "revolute" for j in chain.joints]


def rnea(chain: Chain, q: ca.SX, qd: ca.SX, qdd: ca.SX,
         gravity: bool = True, bodies: list[LinkBody] | None = None,
         rotors: ca.SX | None = None, qd_r: ca.SX | None = None) -> ca.SX:
    """Inverse dynamics ``B qdd + C qd + g`` of eq. (1) (friction excluded), O(n).

    Recursive Newton-Euler in the joint frames of :func:`_joint_pieces`: the base
    accelerates at minus gravity, link i's velocity and acceleration follow from its
    parent's through the elementary transforms between the frames, and the forces of the
    links are carried back from the tip, joint i's torque being their z component (force
    for a prismatic joint); rotor inertia adds ``rotor_i qdd_i``.

    ``bodies`` and ``rotors`` replace the spec's inertial data (link frames, as
    :func:`link_bodies`) and rotor inertias, e.g. by symbols: the torques are linear in
    them, which is how :mod:`modelgen.regressor` derives the regressor.

    With ``qd_r`` (a reference velocity) the result is Slotine and Li's
    ``B qdd + C(q, qd) qd_r + g`` with C in Christoffel form: the velocity terms of
    Newton-Euler are a quadratic form ``C(q, v) v`` whose symmetric bilinear form is
    ``C(q, a) b`` (Christoffel symbols are symmetric in their last two indices), so every
    product of two velocity-linear factors ``x(v) y(v)`` becomes ``(x(qd) y(qd_r) +
    x(qd_r) y(qd)) / 2``. With ``qd_r = qd`` this is the plain recursion. (Grouping
    ``C(q, qd) qd`` instead, as a plain Newton-Euler at ``qd_r`` would, gives another matrix
    whose ``Bdot - 2C`` is not skew.)
    """
    if qd_r is not None:
        return _rnea_bilinear(chain, q, qd, qd_r, qdd, gravity, bodies, rotors)
    n = chain.n
    frame_bodies, rotor, hops, revolute = _rnea_setup(chain, q, bodies, rotors)
    zero, z = ca.SX.zeros(3), _v(0, 0, 1)
    w, v, aw = zero, zero, zero
    av = _v(*(-float(g) for g in chain.gravity)) if gravity else zero
    forces = []
    for i in range(n):
        for piece in reversed(hops[i]):
            w, v = _motion_to_child(piece, w, v)
            aw, av = _motion_to_child(piece, aw, av)
        # a_i = X a_{i-1} + S qdd + v_i x (S qd)
        if revolute[i]:
            w = w + z * qd[i]
            aw = aw + z * qdd[i] + _cross(w, z * qd[i])
            av = av + _cross(v, z * qd[i])
        else:
            v = v + z * qd[i]
            av = av + z * qdd[i] + _cross(w, z * qd[i])
        m, h, A = frame_bodies[i]
        A = ca.blockcat(A)
        hn, hf = A @ w + _cross(h, v), m * v - _cross(h, w)
        fn, ff = A @ aw + _cross(h, av), m * av - _cross(h, aw)
        # f = I a + v x* (I v),  v x* h = (w x hn + v x hf, w x hf)
        forces.append([fn + _cross(w, hn) + _cross(v, hf), ff + _cross(w, hf)])
    return _joint_torques(hops, forces, revolute, rotor, qdd)


def _joint_torques(hops: list, forces: list, revolute: list[bool], rotor: list,
                   qdd: ca.SX) -> ca.SX:
    """Newton-Euler's backward pass: the links' forces carried from the tip to the base,
    joint i's torque their z component (force for a prismatic joint) plus its rotor's."""
    n = len(forces)
    tau = [None] * n
    for i in range(n - 1, -1, -1):
        fn, ff = forces[i]
        tau[i] = (fn[2] if revolute[i] else ff[2]) + rotor[i] * qdd[i]
        if i > 0:
            for piece in hops[i]:
                fn, ff = _force_to_parent(piece, fn, ff)
            forces[i - 1][0] = forces[i - 1][0] + fn
            forces[i - 1][1] = forces[i - 1][1] + ff
    return ca.vertcat(*tau)


def _rnea_bilinear(chain: Chain, q: ca.SX, qd: ca.SX, qd_r: ca.SX, qdd: ca.SX,
                   gravity: bool, bodies: list[LinkBody] | None, rotors: ca.SX | None
                   ) -> ca.SX:
    """:func:`rnea` with each velocity product symmetrised between ``qd`` and ``qd_r``:
    ``B qdd + C(q, qd) qd_r + g``, C the Christoffel matrix (Slotine and Li 1987)."""
    n = chain.n
    frame_bodies, rotor, hops, revolute = _rnea_setup(chain, q, bodies, rotors)
    zero, z = ca.SX.zeros(3), _v(0, 0, 1)
    w, v, wr, vr, aw = zero, zero, zero, zero, zero
    av = _v(*(-float(g) for g in chain.gravity)) if gravity else zero
    forces = []
    for i in range(n):
        for piece in reversed(hops[i]):
            w, v = _motion_to_child(piece, w, v)
            wr, vr = _motion_to_child(piece, wr, vr)
            aw, av = _motion_to_child(piece, aw, av)
        s, sr = z * qd[i], z * qd_r[i]
        # a_i = X a_{i-1} + S qdd + (v_i x S qd_r + v_r,i x S qd) / 2
        if revolute[i]:
            aw = aw + z * qdd[i] + (_cross(w, sr) + _cross(wr, s)) / 2
            av = av + (_cross(v, sr) + _cross(vr, s)) / 2
            w, wr = w + s, wr + sr
        else:
            av = av + z * qdd[i] + (_cross(w, sr) + _cross(wr, s)) / 2
            v, vr = v + s, vr + sr
        m, h, A = frame_bodies[i]
        A = ca.blockcat(A)
        hn, hf = A @ w + _cross(h, v), m * v - _cross(h, w)        # I v
        hnr, hfr = A @ wr + _cross(h, vr), m * vr - _cross(h, wr)  # I v_r
        fn, ff = A @ aw + _cross(h, av), m * av - _cross(h, aw)
        # f = I a + (v x* I v_r + v_r x* I v) / 2
        fn = fn + (_cross(w, hnr) + _cross(v, hfr) + _cross(wr, hn) + _cross(vr, hf)) / 2
        ff = ff + (_cross(w, hfr) + _cross(wr, hf)) / 2
        forces.append([fn, ff])
    return _joint_torques(hops, forces, revolute, rotor, qdd)


def _base_frames(ch: Chain) -> list[tuple[ca.SX, ca.SX]]:
    out, R, p = [], ca.SX.eye(3), ca.SX.zeros(3)
    for i in range(len(ch.R)):
        p = p + R @ ch.p[i]
        R = R @ ch.R[i]
        out.append((R, p))
    return out


def _spatial_inertia_base(b: Body, R: ca.SX, p: ca.SX) -> ca.SX:
    """6x6 spatial inertia of a body about the base origin, base coordinates (w; v)."""
    c = p + R @ b.c
    cx = _skew(c)
    Ic = R @ (b.Io - b.m * (_skew(b.c) @ _skew(b.c).T)) @ R.T
    top = ca.horzcat(Ic + b.m * (cx @ cx.T), b.m * cx)
    bottom = ca.horzcat(b.m * cx.T, b.m * ca.SX.eye(3))
    return ca.vertcat(top, bottom)


def _motion_cross(v: ca.SX) -> ca.SX:
    """6x6 ``v x`` on motion vectors (w; v)."""
    wx, vx = _skew(v[:3]), _skew(v[3:])
    return ca.vertcat(ca.horzcat(wx, ca.SX.zeros(3, 3)), ca.horzcat(vx, wx))


def _force_cross_bar(f: ca.SX) -> ca.SX:
    """6x6 ``f xbar*`` with ``(f xbar*) v = v x* f`` for forces f = (n; f)."""
    nx, fx = _skew(f[:3]), _skew(f[3:])
    return ca.vertcat(ca.horzcat(-nx, -fx), ca.horzcat(-fx, ca.SX.zeros(3, 3)))


def _columns(ch: Chain, frames: list[tuple[ca.SX, ca.SX]]) -> list[ca.SX]:
    """Joint motion subspaces in base coordinates (6 each, (w; v) at the base origin)."""
    cols = []
    for i, (R, p) in enumerate(frames):
        sw, sv = _S(ch, i)
        w = R @ sw
        cols.append(ca.vertcat(w, R @ sv + _cross(p, w)))
    return cols


def coriolis(chain: Chain, q: ca.SX, qd: ca.SX) -> ca.SX:
    """The Christoffel-form C(q, qd), O(n^2) entries, over base-frame composite inertias.

    See the module docstring for the factorization.
    """
    n = chain.n
    ch = links(chain, q)
    frames = _base_frames(ch)
    S = _columns(ch, frames)
    I = [_spatial_inertia_base(b, R, p) for b, (R, p) in zip(ch.bodies, frames, strict=True)]
    Sdot, Bb = [], []
    v = ca.SX.zeros(6)
    for i in range(n):
        v = v + S[i] * qd[i]
        vx = _motion_cross(v)
        Sdot.append(vx @ S[i])
        # B_i = ((v x*) I - I (v x) + (I v) xbar*) / 2 with (v x*) I = -(I (v x))^T
        M = I[i] @ vx
        Bb.append(0.5 * (_force_cross_bar(I[i] @ v) - M - M.T))
    Ic, Bc = [None] * n, [None] * n
    acc_I, acc_B = ca.SX.zeros(6, 6), ca.SX.zeros(6, 6)
    for i in range(n - 1, -1, -1):
        acc_I = acc_I + I[i]
        acc_B = acc_B + Bb[i]
        Ic[i], Bc[i] = acc_I, acc_B
    # per index m: F_m = Ic_m S_m, H_m = Bc_m^T S_m, G_m = Bc_m S_m + Ic_m Sdot_m; then
    # C_jk = S_j . G_k (j <= k), H_j . S_k + F_j . Sdot_k (j > k)
    F = [Ic[m] @ S[m] for m in range(n)]
    H = [Bc[m].T @ S[m] for m in range(n)]
    G = [Bc[m] @ S[m] + Ic[m] @ Sdot[m] for m in range(n)]
    C = [[None] * n for _ in range(n)]
    for j in range(n):
        for k in range(n):
            C[j][k] = ca.dot(S[j], G[k]) if j <= k else ca.dot(H[j], S[k]) + ca.dot(F[j], Sdot[k])
    return ca.blockcat(C)


def _tool_columns(chain: Chain, q: ca.SX) -> tuple[ca.SX, ca.SX, list[ca.SX], ca.SX]:
    """Tool frame rotation R, tool point p, base-frame joint columns S and the linear
    rows of the tool Jacobian (column k: ``v_k + w_k x p``)."""
    ch = links(chain, q)
    frames = _base_frames(ch)
    R, o = frames[-1]
    Rt, pt = _tool_pieces(chain)
    p = o if pt is None else o + R @ pt
    S = _columns(ch, frames)
    return (R if Rt is None else R @ Rt), p, S, ca.horzcat(
        *[S[k][3:] + _cross(S[k][:3], p) for k in range(chain.n)])


def tool_frame(chain: Chain, q: ca.SX, qd: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Tool frame rotation R (3x3, base frame: the last link frame's axes turned by
    the rotation of :attr:`Chain.tool`), its geometric
    Jacobian Jg (6 x n, base frame, linear rows on top) and the drift ``Jg_dot qd`` (6).

    The linear rows are those of :func:`tool_kinematics`; the angular rows are the joint
    axes ``w_k``. The drift is the tool point's classical acceleration and the frame's
    angular acceleration at qdd = 0: ``sum_k (Sdot_k qd_k)`` projected as in J.
    """
    R, p, S, Jl = _tool_columns(chain, q)
    Jw = ca.horzcat(*[S[k][:3] for k in range(chain.n)])
    lin, ang = ca.SX.zeros(3), ca.SX.zeros(3)
    for k, (w_dot, col) in enumerate(_column_rates(S, qd, p, Jl @ qd)):
        lin = lin + col * qd[k]
        ang = ang + w_dot * qd[k]
    return R, ca.vertcat(Jl, Jw), ca.vertcat(lin, ang)


def _column_rates(S: list[ca.SX], qd: ca.SX, p: ca.SX, pd: ca.SX
                  ) -> list[tuple[ca.SX, ca.SX]]:
    """Per joint k: the rate of its axis ``w_k`` and column k of Jdot, from
    ``Sdot_k = v_k x S_k`` (v_k the velocity of the body k moves) and ``pdot``."""
    v = ca.SX.zeros(6)
    out = []
    for k in range(len(S)):
        v = v + S[k] * qd[k]
        Sd = _motion_cross(v) @ S[k]
        out.append((Sd[:3], Sd[3:] + _cross(Sd[:3], p) + _cross(S[k][:3], pd)))
    return out


def tool_kinematics(chain: Chain, q: ca.SX, qd: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Tool point p (3), translational J (3 x n) and Jdot (3 x n) from the joint columns.

    Column k of J is ``v_k + w_k x p`` for the base-frame joint column (w_k; v_k) at the
    base origin; its time derivative uses ``Sdot_k = v_k x S_k`` and ``pdot = J qd``.
    """
    _, p, S, J = _tool_columns(chain, q)
    return p, J, ca.horzcat(*[col for _, col in _column_rates(S, qd, p, J @ qd)])
