"""Robot specification: parsing and strict validation of the YAML robot files.

A spec describes a serial chain by its Denavit-Hartenberg table (standard or
modified convention) together with the inertial and friction data of each link.
Every error names the file, the field path (for instance ``joints[2].inertia``)
and the reason, so that a user can fix the file without reading this code.

Examples
--------
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> spec = load_spec(shipped_spec_path("planar2r"))
>>> spec.n, spec.convention
(2, 'standard')
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from forcectrl.io.errors import InputError
from forcectrl.io.exprs import eval_expr
from forcectrl.io.safeyaml import MAX_BYTES, YamlError, load_yaml, read_limited, show
from modelgen.transmission import Transmission, parse_transmission

__all__ = [
    "LIMITS",
    "MAX_JOINTS",
    "MAX_NAME",
    "ROBOTS_DIR",
    "JointSpec",
    "RobotSpec",
    "SpecError",
    "load_spec",
    "name_problem",
    "parse_spec",
    "read_spec_bytes",
    "shipped_robots",
    "shipped_spec_path",
]

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"

_TOP_REQUIRED = ("name", "convention", "gravity", "tool", "joints")
_TOP_OPTIONAL = ("inertia_check", "tool_rpy", "transmission")
#: longest robot name (it prefixes C symbols and names a folder)
MAX_NAME = 64
#: a numeric angle this close to a multiple of pi/12 (but not equal) is reported
_SNAP_TOL = 1e-4
_INERTIA_KEYS = ("xx", "yy", "zz", "xy", "xz", "yz")
_JOINT_REQUIRED = ("type", "a", "alpha", "d", "theta", "mass", "com", "inertia")
_JOINT_DEFAULTS = {"rotor_inertia": 0.0, "viscous": 0.0, "coulomb": 0.0, "coulomb_velocity": 0.01}
_NAME_RE = re.compile(r"[a-z][a-z0-9_]*")
#: most joints a spec may have
MAX_JOINTS = 32
_FLOAT_RE = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
#: relative tolerance of the physical-consistency checks on inertia tensors
_INERTIA_TOL = 1e-12
#: largest magnitudes accepted (an arm's numbers in SI units; larger ones are a unit mistake
#: or an attack, and lose all precision in the model): lengths (m), masses (kg), moments of
#: inertia (kg m^2), gravity (m/s^2), and constant angles (rad: DH alpha and theta, rpy
#: angles, joint offsets; about 16 turns, far past any angle an arm's description needs;
#: beyond, q + theta keeps fewer digits of q, and at 1e16 none)
LIMITS = {"length": 1e4, "mass": 1e7, "inertia": 1e10, "gravity": 1e3, "angle": 100.0}


class SpecError(InputError):
    """A robot spec that cannot be used, with the file, field path and reason.

    Parameters
    ----------
    source : str
        The file (or ``"<string>"``) the spec came from.
    field : str
        Field path inside the spec, e.g. ``joints[2].inertia``; empty for the whole file.
    reason : str
        Human-readable reason.
    """

    def __init__(self, source: str, field: str, reason: str) -> None:
        self.source = source
        self.field = field
        self.reason = reason
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {reason}")


@dataclass(frozen=True)
class JointSpec:
    """One row of the DH table with the data of the link it moves.

    Angles are in radians, lengths in metres, masses in kg, inertias in kg m^2.
    """

    type: str
    """``"revolute"`` or ``"prismatic"``."""
    a: float
    """DH link length (standard: along x_i; modified: along x_{i-1})."""
    alpha: float
    """DH link twist (standard: about x_i; modified: about x_{i-1})."""
    d: float
    """DH offset along the joint axis; for a prismatic joint, added to the joint variable."""
    theta: float
    """DH angle about the joint axis; for a revolute joint, added to the joint variable."""
    mass: float
    """Link mass."""
    com: tuple[float, float, float]
    """Centre of mass in the link frame."""
    inertia: tuple[float, float, float, float, float, float]
    """Ixx, Iyy, Izz, Ixy, Ixz, Iyz about the centre of mass, link-frame axes."""
    rotor_inertia: float
    """Motor inertia reflected to the joint side, added to the diagonal of B."""
    viscous: float
    """Viscous friction coefficient (N m s/rad or N s/m)."""
    coulomb: float
    """Coulomb friction level (N m or N)."""
    coulomb_velocity: float
    """Velocity scale of the smooth Coulomb law ``coulomb * tanh(qd / coulomb_velocity)``."""
    alpha_text: str
    """The alpha value as written in the file (kept for exact symbolic display)."""
    theta_text: str
    """The theta value as written in the file (kept for exact symbolic display)."""
    limits: dict[str, float] | None = None
    """Optional ``lower``, ``upper`` (rad or m), ``velocity`` (rad/s or m/s) and ``effort``
    (N m or N), as a URDF's ``<limit>``: a run warns when the joint leaves them, and
    ``plant.torque_limit: model`` saturates at the efforts."""

    @property
    def inertia_matrix(self) -> np.ndarray:
        """The 3x3 inertia tensor about the centre of mass."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot specification (see ``modelgen/robots/*.yaml``)."""

    name: str
    """Robot name: names the generated folder and prefixes the C symbols."""
    convention: str
    """``"standard"`` (Denavit-Hartenberg) or ``"modified"`` (Craig)."""
    gravity: tuple[float, float, float]
    """Gravity acceleration in the base frame (m/s^2)."""
    tool: tuple[float, float, float]
    """The controlled point in the last link frame (m)."""
    joints: tuple[JointSpec, ...]
    """The joints, base to tip."""
    source: str
    """Where the spec came from (a path or ``"<string>"``)."""
    sha256: str
    """SHA-256 of the spec file's bytes, recorded in the manifest to detect stale output."""
    tool_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Roll, pitch, yaw (rad) of the tool frame in the last link frame, URDF's convention
    R = Rz(yaw) Ry(pitch) Rx(roll); the tool frame's axes are the last link frame's when 0."""
    inertia_check: str = "strict"
    """``strict``: an inertia tensor breaking the triangle inequality is an error; ``warn``:
    it is accepted with a warning (positive semi-definiteness is always required)."""
    warnings: tuple[str, ...] = ()
    """What the validator accepted but reports (recorded in the manifest)."""
    transmission: Transmission | None = None
    """Motors behind gears and coupled joints (:mod:`modelgen.transmission`), or None."""

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)


class _Checker:
    """Field-by-field validation helpers that raise :class:`SpecError` with the path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, reason: str) -> SpecError:
        return SpecError(self.source, field, reason)

    def mapping(self, value: Any, field: str, required: tuple[str, ...],
                optional: tuple[str, ...] = ()) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(field, f"expected a mapping, got {type(value).__name__}")
        for key in value:
            if not isinstance(key, str):
                raise self.fail(_join(field, show(key, 40)), "keys must be text")
        allowed = set(required) | set(optional)
        for key in value:
            if key not in allowed:
                raise self.fail(_join(field, str(key)),
                                f"unknown key (allowed: {', '.join(sorted(allowed))})")
        for key in required:
            if key not in value:
                raise self.fail(_join(field, key), "missing required field")
        return value

    def number(self, value: Any, field: str, *, angle: bool = False) -> float:
        if isinstance(value, bool):
            raise self.fail(field, f"expected a number, got {show(value)}")
        if isinstance(value, int | float):
            try:
                x = float(value)
            except OverflowError:
                raise self.fail(field, f"too large: {show(value, 40)}") from None
        elif isinstance(value, str) and _FLOAT_RE.match(value.strip()):
            # PyYAML (YAML 1.1) reads exponent notation without a dot, e.g. 1e-3, as a string
            x = float(value)
        elif angle and isinstance(value, str):
            try:
                x = eval_expr(value)
            except ValueError as exc:
                raise self.fail(field, f"invalid angle expression: {exc}") from None
        else:
            kind = "a number or an expression of pi" if angle else "a number"
            raise self.fail(field, f"expected {kind}, got {show(value)}")
        if not math.isfinite(x):
            raise self.fail(field, f"must be finite, got {x}")
        return x

    def bounded(self, x: float, field: str, kind: str) -> float:
        """``x`` if its magnitude is within :data:`LIMITS` for ``kind``."""
        if abs(x) > LIMITS[kind]:
            unit = {"length": "m", "mass": "kg", "inertia": "kg m^2", "gravity": "m/s^2",
                    "angle": "rad"}[kind]
            raise self.fail(field, f"{x:g} {unit} is beyond the {LIMITS[kind]:g} {unit} of any "
                                   f"arm (SI units are expected)")
        return x

    def bounded_vector(self, value: Any, field: str, kind: str) -> tuple[float, ...]:
        """Three numbers, each within :data:`LIMITS` for ``kind``."""
        return tuple(self.bounded(x, f"{field}[{i}]", kind)
                     for i, x in enumerate(self.vector(value, field, 3)))

    def rpy(self, value: Any, field: str) -> tuple[float, ...]:
        """``[roll, pitch, yaw]``: three angles (numbers or expressions of pi)."""
        if not isinstance(value, list | tuple) or len(value) != 3:
            raise self.fail(field, f"expected [roll, pitch, yaw], got {show(value)}")
        return tuple(self.angle(v, f"{field}[{i}]") for i, v in enumerate(value))

    def angle(self, value: Any, field: str) -> float:
        """A constant angle (a number or an expression of pi) within :data:`LIMITS`."""
        return self.bounded(self.number(value, field, angle=True), field, "angle")

    def inertia_mode(self, value: Any, field: str = "inertia_check") -> str:
        """``strict`` or ``warn`` (see :attr:`RobotSpec.inertia_check`)."""
        if value not in ("strict", "warn"):
            raise self.fail(field, f"must be 'strict' or 'warn', got {show(value)}")
        return value

    def nonneg(self, value: Any, field: str) -> float:
        x = self.number(value, field)
        if x < 0:
            raise self.fail(field, f"must be >= 0, got {x}")
        return x

    def vector(self, value: Any, field: str, length: int) -> tuple[float, ...]:
        if not isinstance(value, list | tuple):
            raise self.fail(field, f"expected a list of {length} numbers, got {show(value)}")
        if len(value) != length:
            raise self.fail(field, f"expected {length} numbers, got {len(value)}")
        return tuple(self.number(v, f"{field}[{i}]") for i, v in enumerate(value))


def _limits(chk: _Checker, value: Any, field: str, jtype: str) -> dict[str, float] | None:
    """A joint's optional ``limits`` mapping: lower <= upper (bounded as an angle or a
    length), velocity and effort > 0; every key optional."""
    if value is None:
        return None
    row = chk.mapping(value, field, (), ("lower", "upper", "velocity", "effort"))
    kind = "angle" if jtype == "revolute" else "length"
    out: dict[str, float] = {}
    for key in ("lower", "upper"):
        if key in row:
            out[key] = chk.bounded(chk.number(row[key], f"{field}.{key}"), f"{field}.{key}",
                                   kind)
    if out.get("lower", -math.inf) > out.get("upper", math.inf):
        raise chk.fail(f"{field}.lower", f"must be <= upper ({out['upper']:g}), got "
                                         f"{out['lower']:g}")
    for key in ("velocity", "effort"):
        if key in row:
            out[key] = chk.number(row[key], f"{field}.{key}")
            if out[key] <= 0:
                raise chk.fail(f"{field}.{key}", f"must be > 0, got {out[key]:g}")
    return out or None


def _join(field: str, key: str) -> str:
    return f"{field}.{key}" if field else key


def _moments(values, scale: float) -> str:
    """Principal moments for a message: 4 significant digits, those below the round-off of
    the eigenvalue solver (1e-12 of the tensor's scale) shown as 0."""
    shown = [0.0 if abs(x) < 1e-12 * scale else float(f"{x:.4g}") for x in values]
    return "[" + ", ".join(f"{x:g}" for x in shown) + "]"


def _check_inertia(chk: _Checker, field: str, inertia: tuple[float, ...],
                   mode: str = "strict") -> str | None:
    """Refuse a non-physical tensor; with ``mode="warn"`` return the triangle-inequality
    breach as a warning instead (a tensor that is not positive semi-definite is always
    refused)."""
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    scale = max(float(np.max(np.abs(tensor))), 1e-300)
    eig = np.linalg.eigvalsh(tensor)
    if eig[0] < -_INERTIA_TOL * scale:
        raise chk.fail(field, f"inertia tensor is not positive semi-definite "
                              f"(eigenvalues {_moments(eig, scale)})")
    # principal moments of a rigid body satisfy I1 + I2 >= I3 for every permutation
    for k in range(3):
        others = eig.sum() - eig[k]
        if others < eig[k] - _INERTIA_TOL * scale:
            # the text goes into the manifest (a warning): 4 digits, round-off as 0, so
            # that it does not depend on the machine's LAPACK
            what = ("inertia tensor breaks the triangle inequality: principal "
                    f"moments {_moments(eig, scale)} have "
                    f"{_moments([others], scale)[1:-1]} < {_moments([eig[k]], scale)[1:-1]}; "
                    f"no rigid body has it")
            if mode == "warn":
                return f"{field}: {what} (accepted: inertia_check is warn)"
            raise chk.fail(field, what + " (inertia_check: warn accepts such published data)")
    return None


def _inertia(chk: _Checker, value: Any, field: str) -> tuple[float, ...]:
    """The six moments from a list ``[xx, yy, zz, xy, xz, yz]`` or a mapping of those keys."""
    if isinstance(value, Mapping):
        chk.mapping(value, field, _INERTIA_KEYS)
        return tuple(chk.number(value[k], f"{field}.{k}") for k in _INERTIA_KEYS)
    return chk.vector(value, field, 6)


def _snap_warning(field: str, value: Any, x: float) -> str | None:
    """A numeric DH angle within _SNAP_TOL of a multiple of pi/12, but not equal to it."""
    if isinstance(value, str) and "pi" in value:
        return None
    k = round(x / (math.pi / 12))
    exact = k * math.pi / 12
    if x == exact or abs(x - exact) > _SNAP_TOL:
        return None
    num, den = k, 12
    g = math.gcd(num, den)
    num, den = num // g, den // g
    expr = "0" if num == 0 else ("pi" if num == 1 else "-pi" if num == -1 else f"{num}*pi")
    expr += "" if den == 1 or num == 0 else f"/{den}"
    return (f"{field}: {x!r} is within {_SNAP_TOL:g} of {expr} but not equal to it; it is used "
            f"as written, which spoils the exact trigonometric cancellation (write {expr})")


def parse_spec(text: str | bytes, source: str = "<string>") -> RobotSpec:
    """Parse and validate a robot spec given as YAML text.

    Parameters
    ----------
    text : str or bytes
        The YAML document.
    source : str
        Name used in error messages and recorded in the result.

    Returns
    -------
    RobotSpec

    Raises
    ------
    SpecError
        On any schema or physical-consistency violation.
    """
    try:
        raw = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    except UnicodeEncodeError as exc:
        raise SpecError(source, "", f"not UTF-8 text ({exc.reason})") from None
    chk = _Checker(source)
    try:
        doc = load_yaml(raw)
    except YamlError as exc:
        raise chk.fail("", str(exc)) from None
    if isinstance(doc, Mapping) and "urdf" in doc:
        raise chk.fail("urdf", "this spec names a URDF: read it with modelgen.robot.load_robot "
                               "(modelgen generate and validate do)")
    top = chk.mapping(doc, "", _TOP_REQUIRED, _TOP_OPTIONAL)

    name = top["name"]
    problem = name_problem(name)
    if problem:
        raise chk.fail("name", f"{problem}, got {show(name)}")
    convention = top["convention"]
    if convention not in ("standard", "modified"):
        raise chk.fail("convention", f"must be 'standard' or 'modified', got {show(convention)}")
    mode = chk.inertia_mode(top.get("inertia_check", "strict"))
    notes: list[str] = []
    gravity = chk.bounded_vector(top["gravity"], "gravity", "gravity")
    tool = chk.bounded_vector(top["tool"], "tool", "length")
    tool_rpy = chk.rpy(top.get("tool_rpy", [0, 0, 0]), "tool_rpy")

    rows = top["joints"]
    if not isinstance(rows, list):
        raise chk.fail("joints", f"expected a list of joints, got {type(rows).__name__}")
    if not rows:
        raise chk.fail("joints", "a robot needs at least one joint")
    if len(rows) > MAX_JOINTS:
        raise chk.fail("joints", f"at most {MAX_JOINTS} joints are supported, got {len(rows)}")
    joints = [_parse_joint(chk, row, f"joints[{i}]", mode, notes) for i, row in enumerate(rows)]
    trans = (parse_transmission(chk, top["transmission"], len(joints),
                                [j.coulomb_velocity for j in joints])
             if top.get("transmission") is not None else None)
    return RobotSpec(name=name, convention=convention, gravity=gravity,  # type: ignore[arg-type]
                     tool=tool, joints=tuple(joints), source=source,  # type: ignore[arg-type]
                     sha256=hashlib.sha256(raw).hexdigest(), tool_rpy=tool_rpy,
                     inertia_check=mode,
                     warnings=tuple(notes), transmission=trans)


def _parse_joint(chk: _Checker, row: Any, f: str, mode: str, notes: list[str]) -> JointSpec:
    """One row of ``joints``, checked (field names ``f.<key>`` in the errors); warnings of
    snapped angles and of the inertia check go to ``notes``."""
    row = chk.mapping(row, f, _JOINT_REQUIRED, (*_JOINT_DEFAULTS, "limits"))
    jtype = row["type"]
    if jtype not in ("revolute", "prismatic"):
        raise chk.fail(f"{f}.type", f"must be 'revolute' or 'prismatic', got {show(jtype)}")
    inertia = tuple(chk.bounded(x, f"{f}.inertia", "inertia")
                    for x in _inertia(chk, row["inertia"], f"{f}.inertia"))
    note = _check_inertia(chk, f"{f}.inertia", inertia, mode)
    if note:
        notes.append(note)
    extra = {k: chk.nonneg(row.get(k, v), f"{f}.{k}") for k, v in _JOINT_DEFAULTS.items()}
    if extra["coulomb_velocity"] <= 0:
        raise chk.fail(f"{f}.coulomb_velocity",
                       f"must be > 0, got {extra['coulomb_velocity']}")
    angles = {k: chk.angle(row[k], f"{f}.{k}") for k in ("alpha", "theta")}
    for k, x in angles.items():
        note = _snap_warning(f"{f}.{k}", row[k], x)
        if note:
            notes.append(note)
    return JointSpec(
        type=jtype,
        a=chk.bounded(chk.number(row["a"], f"{f}.a"), f"{f}.a", "length"),
        alpha=angles["alpha"],
        d=chk.bounded(chk.number(row["d"], f"{f}.d"), f"{f}.d", "length"),
        theta=angles["theta"],
        mass=chk.bounded(chk.nonneg(row["mass"], f"{f}.mass"), f"{f}.mass", "mass"),
        com=tuple(chk.bounded(x, f"{f}.com[{k}]", "length")  # type: ignore[arg-type]
                  for k, x in enumerate(chk.vector(row["com"], f"{f}.com", 3))),
        inertia=inertia,  # type: ignore[arg-type]
        alpha_text=str(row["alpha"]),
        theta_text=str(row["theta"]),
        limits=_limits(chk, row.get("limits"), f"{f}.limits", jtype),
        **extra,
    )


def name_problem(name: Any) -> str | None:
    """Why ``name`` cannot name a robot, or None.

    The rules come from where it is used: C symbols and CasADi function names
    (``[a-z][a-z0-9_]*``, no double or trailing underscore) and a folder name (at most
    :data:`MAX_NAME` characters).
    """
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        return "must match [a-z][a-z0-9_]* (it names C symbols and a folder)"
    if "__" in name or name.endswith("_"):
        return "must not contain a double underscore or end with one (CasADi's rule)"
    if len(name) > MAX_NAME:
        return f"must be at most {MAX_NAME} characters"
    return None


def load_spec(path: str | Path) -> RobotSpec:
    """Read and validate a robot spec file.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Raises
    ------
    SpecError
        If the file cannot be read or is not a valid spec.
    """
    path = Path(path)
    return parse_spec(read_spec_bytes(path), source=str(path))


def read_spec_bytes(path: str | Path, limit: int = MAX_BYTES) -> bytes:
    """The bytes of a spec file (a regular file of at most ``limit`` bytes, 1 MiB by
    default), or a SpecError saying why not."""
    try:
        return read_limited(path, limit)
    except YamlError as exc:
        raise SpecError(str(path), "", str(exc)) from None
    except OSError as exc:
        raise SpecError(str(path), "", f"cannot read file ({exc.strerror or exc})") from None


def shipped_robots() -> list[str]:
    """Names of the robot specs shipped in ``modelgen/robots/``."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.yaml"))


def shipped_spec_path(name: str) -> Path:
    """Path of a shipped robot spec by name."""
    path = ROBOTS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no shipped robot {name!r} (have: {', '.join(shipped_robots())})")
    return path
