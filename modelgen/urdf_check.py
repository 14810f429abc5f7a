"""The validation pass over a URDF document that names the element of every problem
(:class:`_Reader`): yourdfpy fills in defaults, such as ``ixx = 1`` for a missing moment,
and reports errors without saying where, so the document is first read here, element by
element, with the file, the element and the reason in each message."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcectrl.io.safeyaml import show
from modelgen.chain import (
    Piece,
    Rotation,
    Translation,
    piece_matrix,
    pieces_matrix,
)
from modelgen.floats import dot, matmul, norm
from modelgen.spec import (
    SpecError,
    _check_inertia,
    _Checker,
)

#: an angle or axis component this close to an exact value is taken as exact (rad)
SNAP_TOL = 1e-9
#: an angle this close to a multiple of pi/2 (but beyond SNAP_TOL) is reported
NEAR_TOL = 1e-4


@dataclass
class _Body:
    """Mass, centre of mass and inertia about it, in the frame of a moving link."""

    m: float
    c: np.ndarray
    I: np.ndarray
    links: list[str] = field(default_factory=list)
    """The other URDF links lumped into it (fixed to it, or locked branches)."""

    def add(self, other: _Body, link: str = "") -> None:
        if other.m == 0 and not other.I.any():
            return
        if link:
            self.links.append(link)
        m = self.m + other.m
        c = (self.m * self.c + other.m * other.c) / m if m > 0 else self.c
        out = np.zeros((3, 3))
        for b in (self, other):
            d = b.c - c
            out += b.I + b.m * (dot(d, d) * np.eye(3) - np.outer(d, d))
        self.m, self.c, self.I = m, c, out



_MOVING = ("revolute", "continuous", "prismatic")


_TYPES = (*_MOVING, "fixed", "floating", "planar")


_INERTIA = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def _negated(text: str) -> str:
    return "" if not text else text[1:] if text.startswith("-") else f"-{text}"


def _angle_text(k: int) -> str:
    return {0: "0", 1: "pi/2", 2: "pi", -1: "-pi/2", -2: "-pi"}.get(k, f"{k}*pi/2")


class _Reader:
    """Validation, with element-named errors, and the conversion to a chain."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.chk = _Checker(source)
        # dicts as ordered sets: the same element may be read more than once
        self.snapped: dict[str, None] = {}
        self.near: dict[str, None] = {}
        self.warnings: dict[str, None] = {}

    def fail(self, where: str, reason: str) -> SpecError:
        return SpecError(self.source, where, reason)

    # ------------------------------------------------------------ numbers of the XML
    def floats(self, elem: Any, attr: str, where: str, count: int,
               default: str | None = None) -> tuple[float, ...]:
        text = elem.get(attr, default) if elem is not None else default
        if text is None:
            raise self.fail(where, f"missing attribute {attr!r}")
        parts = text.split()
        if len(parts) != count:
            raise self.fail(where, f"{attr}={show(text, 60)}: expected {count} number"
                                   f"{'s' if count > 1 else ''}")
        out = []
        for p in parts:
            try:
                x = float(p)
            except ValueError:
                raise self.fail(where, f"{attr}={show(text, 60)}: {show(p, 30)} is not a "
                                       f"number") from None
            if not math.isfinite(x):
                raise self.fail(where, f"{attr}={show(text, 60)}: must be finite")
            out.append(x)
        return tuple(out)

    # ------------------------------------------------------------ exact rotations
    def snap_angle(self, x: float, what: str) -> tuple[float, str]:
        k = round(x / (math.pi / 2))
        exact = k * (math.pi / 2)
        off = abs(x - exact)
        if off <= SNAP_TOL:
            if x != exact:
                self.snapped[f"{what} = {x!r} taken as {_angle_text(k)} (off by {off:.2g})"] = None
            return exact, _angle_text(k)
        if off <= NEAR_TOL:
            self.near[f"{what} = {x!r} is {off:.2g} from {_angle_text(k)}, more than the "
                      f"{SNAP_TOL:g} taken as exact: used as written"] = None
        return x, ""

    def composed(self, pieces: tuple[Piece, ...], what: str) -> tuple[Piece, ...]:
        """The constant transform of several merged joints, composed in floating point
        before anything symbolic: every translation moved to the front and summed
        (``T(a) R T(b) = T(a + R b) R``), neighbouring rotations about one axis added, and a
        run of more than three rotations replaced by one ``Rz Ry Rx`` (angles snapped). A
        DH row written as fixed joints keeps its two rotations; 300 fixed joints of 0.001
        rad about x become one rotation of 0.3 rad, not 300 symbolic ones."""
        xyz, R, rots = np.zeros(3), np.eye(3), []
        for piece in pieces:
            if isinstance(piece, Translation):
                xyz = xyz + matmul(R, piece.xyz)
            else:
                rots.append(piece)
                R = matmul(R, piece_matrix(piece)[:3, :3])
        merged: list[Rotation] = []
        for r in rots:
            if merged and merged[-1].axis == r.axis:
                angle, text = self.snap_angle(merged[-1].angle + r.angle, what)
                merged[-1] = Rotation(r.axis, angle, text)
            else:
                merged.append(r)
        out: tuple[Piece, ...] = tuple(r for r in merged if r.angle != 0)
        if len(out) > 3:
            cp = math.hypot(R[0, 0], R[1, 0])
            pitch = math.atan2(-R[2, 0], cp)
            if cp > 1e-12:
                yaw, roll = math.atan2(R[1, 0], R[0, 0]), math.atan2(R[2, 1], R[2, 2])
            else:  # pitch = +-pi/2: only yaw -+ roll is defined; take roll = 0
                yaw, roll = math.atan2(-R[0, 1], R[1, 1]), 0.0
            out = self.rpy_pieces((roll, pitch, yaw), what)
        # rounding residue of the rotations (6e-17 m) is no offset
        xyz_t = tuple(0.0 if abs(x) < 1e-15 else float(x) for x in xyz)
        if xyz_t != (0.0, 0.0, 0.0):
            out = (Translation(xyz_t), *out)  # type: ignore[arg-type]
        T = pieces_matrix(pieces)
        if not np.allclose(pieces_matrix(out), T, rtol=0, atol=1e-9 * max(1.0, abs(T).max())):
            raise self.fail(what, "the merged fixed transforms could not be composed")
        return out

    def rpy_pieces(self, rpy: tuple[float, ...], what: str) -> tuple[Piece, ...]:
        """``Rz(yaw) Ry(pitch) Rx(roll)``, angles snapped, zero rotations dropped."""
        out: list[Piece] = []
        for axis, name in ((2, "yaw"), (1, "pitch"), (0, "roll")):
            angle, text = self.snap_angle(rpy[axis], f"{what} rpy {name}")
            if angle != 0:
                out.append(Rotation(axis, angle, text))
        return tuple(out)

    def origin(self, elem: Any, where: str) -> tuple[tuple[Piece, ...], np.ndarray]:
        """Pieces and 4x4 matrix of an ``<origin>`` (absent: the identity)."""
        o = elem.find("origin") if elem is not None else None
        if o is None:
            return (), np.eye(4)
        xyz = self.floats(o, "xyz", f"{where} <origin>", 3, "0 0 0")
        for x in xyz:
            self.chk.bounded(x, f"{where} <origin> xyz", "length")
        rpy = self.floats(o, "rpy", f"{where} <origin>", 3, "0 0 0")
        for x in rpy:
            self.chk.bounded(x, f"{where} <origin> rpy", "angle")
        pieces = (() if xyz == (0.0, 0.0, 0.0) else (Translation(xyz),))
        pieces += self.rpy_pieces(rpy, f"{where} <origin>")
        return pieces, pieces_matrix(pieces)

    def axis_pieces(self, axis: Sequence[float], where: str) -> tuple[Piece, ...]:
        """A constant rotation A with ``A z = axis`` (unit, snapped)."""
        a = np.array(axis, dtype=float)
        big = float(np.max(np.abs(a)))
        scale = big if big > 1e150 or 0 < big < 1e-150 else 1.0  # squares would overflow
        a = a / scale
        length = norm(a)
        if length * scale < 1e-12:
            raise self.fail(f"{where} <axis>", f"xyz={show(' '.join(map(str, axis)))}: a zero "
                                               f"axis has no direction")
        if abs(length * scale - 1) > SNAP_TOL:
            self.warnings[f"{where} <axis>: xyz {' '.join(f'{x:g}' for x in axis)} has length "
                          f"{length * scale:.6g}; normalized"] = None
        a = a / length
        for i in range(3):
            for exact in (0.0, 1.0, -1.0):
                if a[i] != exact and abs(a[i] - exact) <= SNAP_TOL:
                    self.snapped[f"{where} <axis> xyz[{i}] = {a[i]!r} taken as {exact:g}"] = None
                    a[i] = exact
        a = a / norm(a)
        if a[0] == 0:  # about x only: Rx(alpha) z = (0, -sin alpha, cos alpha)
            alpha, text = self.snap_angle(math.atan2(-a[1], a[2]), f"{where} <axis> angle")
            return (Rotation(0, alpha, text),) if alpha != 0 else ()
        phi, phi_text = self.snap_angle(math.atan2(a[1], a[0]), f"{where} <axis> azimuth")
        theta, theta_text = self.snap_angle(math.atan2(math.hypot(a[0], a[1]), a[2]),
                                            f"{where} <axis> inclination")
        out: list[Piece] = []
        if phi != 0:
            out.append(Rotation(2, phi, phi_text))
        if theta != 0:
            out.append(Rotation(1, theta, theta_text))
        return tuple(out)

    # ------------------------------------------------------------ links
    def body(self, link: Any, where: str, mode: str) -> _Body:
        """A link's inertia in its own frame (no ``<inertial>``: massless)."""
        inertial = link.find("inertial")
        if inertial is None:
            return _Body(0.0, np.zeros(3), np.zeros((3, 3)))
        mass_el = inertial.find("mass")
        if mass_el is None:
            raise self.fail(f"{where} <inertial>", "missing <mass>")
        (m,) = self.floats(mass_el, "value", f"{where} <inertial><mass>", 1)
        if m < 0:
            raise self.fail(f"{where} <inertial><mass>", f"must be >= 0, got {m:g}")
        self.chk.bounded(m, f"{where} <inertial><mass>", "mass")
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            raise self.fail(f"{where} <inertial>", "missing <inertia>")
        for key in _INERTIA:
            if inertia_el.get(key) is None:
                raise self.fail(f"{where} <inertial><inertia>", f"missing attribute {key!r}")
        mom = tuple(self.chk.bounded(self.floats(inertia_el, k, f"{where} <inertial><inertia>",
                                                 1)[0], f"{where} <inertial><inertia> {k}",
                                     "inertia") for k in _INERTIA)
        note = _check_inertia(self.chk, f"{where} <inertial><inertia>", mom, mode)
        if note:
            self.warnings[note] = None
        pieces, T = self.origin(inertial, f"{where} <inertial>")
        ixx, iyy, izz, ixy, ixz, iyz = mom
        Ic = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        R = T[:3, :3]
        return _Body(m, T[:3, 3].copy(), matmul(matmul(R, Ic), R.T) if pieces else Ic)
