"""The one chain description every front end produces and every backend derives from.

A serial chain is a list of joints. Joint i carries three parts, child to parent::

    T_i(q_i) = before_i * M(q_i + offset_i) * after_i

``before_i`` and ``after_i`` are constant elementary transforms (:class:`Rotation` about x,
y or z by a constant angle, :class:`Translation`), and ``M`` is the joint motion, a rotation
about z (revolute) or a translation along z (prismatic). The frame right after ``M`` is the
joint's *joint frame*: z along the joint axis, fixed in the moving link. The frame after
``after_i`` is the *link frame* of link i, in which its inertia is given, and the parent of
joint i+1's ``before``. The tool frame is the last link frame moved by :attr:`Chain.tool`;
the controlled point is its origin.

Front ends:

* the DH spec (:func:`from_dh`): standard DH is ``Rz(q + theta) * Tz(d) Tx(a) Rx(alpha)``,
  modified DH ``Rx(alpha) Tx(a) * Rz(q + theta) * Tz(d)``;
* URDF (:mod:`modelgen.urdf`): ``T(xyz) Rz(yaw) Ry(pitch) Rx(roll) A * Rz(q) * A^T``, with A
  the constant rotation that takes z to the joint axis, fixed joints merged.

Because every piece is elementary and the constant angles are exact (multiples of pi/2 give
sines and cosines of exactly 0 and +-1), the derivations fold the structure away the same
way for both front ends.

Examples
--------
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> ch = from_dh(load_spec(shipped_spec_path("planar2r")))
>>> ch.n, ch.joints[0].after
(2, (Translation(xyz=(1.0, 0.0, 0.0)),))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from modelgen.floats import matmul
from modelgen.spec import RobotSpec
from modelgen.symbolic import _snap

__all__ = [
    "PLANES",
    "Chain",
    "ChainJoint",
    "InputFile",
    "Piece",
    "Rotation",
    "Translation",
    "as_chain",
    "from_dh",
    "piece_matrix",
    "pieces_matrix",
]


@dataclass(frozen=True)
class Rotation:
    """A constant rotation about a frame axis (child coordinates to parent ones)."""

    axis: int
    """0, 1 or 2: about x, y or z."""
    angle: float
    """The angle (rad); multiples of pi/2 are exact floats, so their sines are 0 or +-1."""
    text: str = ""
    """The angle as written, for exact symbolic display (``"pi/2"``); empty: the number."""


@dataclass(frozen=True)
class Translation:
    """A constant translation (child origin in parent coordinates, m)."""

    xyz: tuple[float, float, float]
    """The offset."""


#: an elementary constant transform
Piece = Rotation | Translation
#: the plane (i, j) a rotation about axis 0, 1, 2 turns, in the order of R = [[c, -s], [s, c]]
PLANES = ((1, 2), (2, 0), (0, 1))


@dataclass(frozen=True)
class ChainJoint:
    """One joint of the chain with the link it moves (see the module docstring)."""

    name: str
    """Joint name (URDF's, or ``j1``, ``j2``, ... for a DH row)."""
    type: str
    """``"revolute"`` or ``"prismatic"``."""
    before: tuple[Piece, ...]
    """Constant transforms from the parent link frame to the joint frame at q = 0."""
    offset: float
    """Added to q: the joint frame turns by ``q + offset`` about z (revolute) or moves by
    ``q + offset`` along z (prismatic)."""
    after: tuple[Piece, ...]
    """Constant transforms from the joint frame to the link frame."""
    mass: float
    """Link mass (kg)."""
    com: tuple[float, float, float]
    """Centre of mass in the link frame (m)."""
    inertia: tuple[float, float, float, float, float, float]
    """Ixx, Iyy, Izz, Ixy, Ixz, Iyz about the centre of mass, link-frame axes (kg m^2)."""
    rotor_inertia: float = 0.0
    """Motor inertia reflected to the joint side, added to the diagonal of B."""
    viscous: float = 0.0
    """Viscous friction coefficient."""
    coulomb: float = 0.0
    """Coulomb friction level."""
    coulomb_velocity: float = 0.01
    """Velocity scale of the smooth Coulomb law ``coulomb * tanh(qd / coulomb_velocity)``."""
    offset_text: str = ""
    """The offset as written, for exact symbolic display."""
    limits: dict[str, float] | None = None
    """``lower``, ``upper``, ``velocity``, ``effort`` where the source gives them."""

    @property
    def inertia_matrix(self) -> np.ndarray:
        """The 3x3 inertia tensor about the centre of mass."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


@dataclass(frozen=True)
class InputFile:
    """A file the chain was read from (recorded in the manifest, copied beside the model)."""

    role: str
    """``"spec"`` (the file given to modelgen) or ``"urdf"`` (the URDF a YAML spec names)."""
    path: str
    """Where it was read."""
    sha256: str
    """SHA-256 of its bytes."""
    copy: str
    """The name of its copy in the generated folder (``spec.yaml``, ``spec.urdf``,
    ``robot.urdf``)."""


@dataclass(frozen=True)
class Chain:
    """A robot as one serial chain, whatever it was described in."""

    name: str
    """Robot name: names the generated folder and prefixes the C symbols."""
    joints: tuple[ChainJoint, ...]
    """The joints, base to tip."""
    gravity: tuple[float, float, float]
    """Gravity acceleration in the base frame (m/s^2)."""
    tool: tuple[Piece, ...]
    """Constant transforms from the last link frame to the tool frame."""
    source: str
    """The file given to modelgen."""
    sha256: str
    """SHA-256 of that file."""
    front_end: str
    """``"dh"`` or ``"urdf"``."""
    convention: str
    """``"standard"`` or ``"modified"`` DH, or ``"urdf"``."""
    inputs: tuple[InputFile, ...] = ()
    """Every file read (the spec first)."""
    inertia_check: str = "strict"
    """How inertia tensors breaking the triangle inequality were treated (``strict``,
    ``warn``)."""
    warnings: tuple[str, ...] = ()
    """What the front end accepted but reports (recorded in the manifest)."""
    notes: tuple[str, ...] = ()
    """What the front end did to the description (fixed joints merged, branches locked,
    angles snapped), printed by modelgen and recorded in the manifest."""
    info: dict[str, Any] = field(default_factory=dict)
    """Front-end details recorded in the manifest (URDF: base, tip, locked joints, the
    options that regenerate it)."""
    transmission: Any = None
    """Motors behind gears and coupled joints (a :class:`modelgen.transmission.Transmission`),
    or None: the joints are driven directly (their ``rotor_inertia``, ``viscous`` and
    ``coulomb`` joint-side)."""

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def rotations(self) -> list[Rotation]:
        """Every constant rotation of the chain (joints, then tool)."""
        out = [p for j in self.joints for p in (*j.before, *j.after) if isinstance(p, Rotation)]
        return out + [p for p in self.tool if isinstance(p, Rotation)]


def _rot(axis: int, angle: float, text: str = "") -> tuple[Piece, ...]:
    return (Rotation(axis, float(angle), text),) if angle != 0 else ()


def _trans(x: float, y: float, z: float) -> tuple[Piece, ...]:
    return (Translation((float(x), float(y), float(z))),) if (x, y, z) != (0, 0, 0) else ()


def from_dh(spec: RobotSpec) -> Chain:
    """The chain of a DH spec (see the module docstring); joints are named ``j1`` ... ``jn``.

    Standard DH: the link frame of row i is at its far end, so ``after`` is
    ``Tz(d) Tx(a) Rx(alpha)`` (``Tz(d)`` commutes with the joint's ``Rz``). Modified DH:
    ``before`` is ``Rx(alpha) Tx(a)`` and the link frame is the joint frame moved by
    ``Tz(d)``. A prismatic row's ``Rz(theta)`` is constant and goes before the motion.
    """
    joints = []
    for i, j in enumerate(spec.joints):
        rx = _rot(0, j.alpha, j.alpha_text)
        if j.type == "revolute":
            if spec.convention == "standard":
                before, after = (), _trans(j.a, 0, j.d) + rx
            else:
                before, after = rx + _trans(j.a, 0, 0), _trans(0, 0, j.d)
            offset, text = j.theta, j.theta_text
        else:
            rz = _rot(2, j.theta, j.theta_text)
            if spec.convention == "standard":
                before, after = rz, _trans(j.a, 0, 0) + rx
            else:
                before, after = rx + _trans(j.a, 0, 0) + rz, ()
            offset, text = j.d, ""
        joints.append(ChainJoint(
            name=f"j{i + 1}", type=j.type, before=before, offset=float(offset), after=after,
            mass=j.mass, com=j.com, inertia=j.inertia, rotor_inertia=j.rotor_inertia,
            viscous=j.viscous, coulomb=j.coulomb, coulomb_velocity=j.coulomb_velocity,
            offset_text=text, limits=dict(j.limits) if j.limits else None))
    roll, pitch, yaw = spec.tool_rpy
    tool = _trans(*spec.tool) + _rot(2, yaw) + _rot(1, pitch) + _rot(0, roll)
    copy = InputFile("spec", spec.source, spec.sha256, "spec.yaml")
    return Chain(name=spec.name, joints=tuple(joints), gravity=spec.gravity, tool=tool,
                 source=spec.source, sha256=spec.sha256, front_end="dh",
                 convention=spec.convention,
                 inputs=(copy,) if Path(spec.source).is_file() else (),
                 inertia_check=spec.inertia_check, warnings=spec.warnings,
                 transmission=spec.transmission)


def as_chain(robot: RobotSpec | Chain) -> Chain:
    """The chain of a DH spec, or the chain itself."""
    if isinstance(robot, Chain):
        return robot
    if isinstance(robot, RobotSpec):
        return from_dh(robot)
    raise TypeError(f"expected a RobotSpec or a Chain, got {type(robot).__name__}")


def piece_matrix(piece: Piece) -> np.ndarray:
    """4x4 homogeneous matrix of a piece (sines and cosines of multiples of pi/2 exact)."""
    out = np.eye(4)
    if isinstance(piece, Translation):
        out[:3, 3] = piece.xyz
        return out
    c, s = _snap(math.cos(piece.angle)), _snap(math.sin(piece.angle))
    i, j = PLANES[piece.axis]
    out[i, i], out[i, j], out[j, i], out[j, j] = c, -s, s, c
    return out


def pieces_matrix(pieces: tuple[Piece, ...] | list[Piece]) -> np.ndarray:
    """4x4 homogeneous matrix of a product of pieces (left to right)."""
    out = np.eye(4)
    for p in pieces:
        out = matmul(out, piece_matrix(p))
    return out
