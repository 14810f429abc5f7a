"""Derivation of the full symbolic model of a robot spec.

Examples
--------
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> from modelgen.derive import derive_sympy
>>> m = derive_sympy(load_spec(shipped_spec_path("planar2r")))
>>> m.B.shape
(2, 2)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from modelgen import dynamics, kinematics
from modelgen.spec import RobotSpec
from modelgen.symbolic import Backend, CasadiBackend, SympyBackend
from modelgen.trigpoly import PolyBackend

__all__ = [
    "METHODS",
    "PolynomialModel",
    "SymbolicModel",
    "derive",
    "derive_casadi",
    "derive_polynomial",
    "derive_sympy",
]


@dataclass(frozen=True)
class SymbolicModel:
    """The symbolic terms of eqs. (1)-(2) for one robot, in one backend."""

    spec: RobotSpec
    """The spec the model was derived from."""
    backend: str
    """``"casadi"`` or ``"sympy"``."""
    q: Any
    """Joint positions (n x 1 symbols)."""
    qd: Any
    """Joint velocities (n x 1 symbols)."""
    p: Any
    """Tool-point position in the base frame (3 x 1)."""
    J: Any
    """Translational Jacobian of the tool point (3 x n), eq. (2)."""
    Jdot: Any
    """Time derivative of J (3 x n)."""
    B: Any
    """Inertia matrix (n x n), rotor inertia included."""
    C: Any
    """Coriolis/centrifugal matrix in Christoffel form (n x n)."""
    g: Any
    """Gravity torques (n x 1)."""
    d: Any
    """Friction torques (n x 1)."""
    nle: Any
    """Nonlinear effects C qd + g (n x 1), expanded on its own (fewer operations)."""


def _rigid_body_terms(spec: RobotSpec, bk: Backend, q: Any, qd: Any,
                      say: Callable[[str], None]) -> tuple[Any, ...]:
    """p, J, Jdot, B, C, g: every term of eqs. (1)-(2) but friction."""
    say("kinematics: tool position, J, Jdot")
    p = kinematics.tool_position(bk, spec, q)
    J = kinematics.tool_jacobian(bk, p, q)
    Jdot = kinematics.tool_jacobian_dot(bk, J, q, qd)
    say("dynamics: B (composite rigid body), C (Christoffel form), g (Newton-Euler)")
    B = dynamics.inertia_matrix(bk, spec, q)
    C = dynamics.coriolis_matrix(bk, B, q, qd)
    g = dynamics.gravity_torque(bk, spec, q)
    return p, J, Jdot, B, C, g


def derive(spec: RobotSpec, bk: Backend,
           progress: Callable[[str], None] | None = None) -> SymbolicModel:
    """Derive p, J, Jdot, B, C, g, d for ``spec`` with backend ``bk``.

    Parameters
    ----------
    spec : RobotSpec
        Validated robot spec.
    bk : Backend
        :class:`~modelgen.symbolic.CasadiBackend` or :class:`~modelgen.symbolic.SympyBackend`.
    progress : callable, optional
        Called with a short message before each stage.
    """
    say = progress or (lambda _msg: None)
    q, qd = bk.sym("q", spec.n), bk.sym("qd", spec.n)
    p, J, Jdot, B, C, g = _rigid_body_terms(spec, bk, q, qd, say)
    d = dynamics.friction(bk, spec, qd)
    return SymbolicModel(spec, bk.name, q, qd, p, J, Jdot, B, C, g, d, C @ qd + g)


METHODS = ("trigpoly", "spatial")


def derive_casadi(spec: RobotSpec, progress: Callable[[str], None] | None = None,
                  method: str = "trigpoly") -> SymbolicModel:
    """CasADi SX model: the form that is emitted as functions and C code.

    Parameters
    ----------
    spec : RobotSpec
        Validated robot spec.
    progress : callable, optional
        Called with a short message before each stage.
    method : {"trigpoly", "spatial"}
        ``trigpoly`` (default) runs the derivation over exact polynomials in the sines and
        cosines of the joint angles (:mod:`modelgen.trigpoly`) and converts the canonical
        result to CasADi in Horner form; ``spatial`` keeps the expression trees of the
        spatial recursions as they are. Both are exact; ``trigpoly`` needs far fewer
        operations.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    direct = derive(spec, CasadiBackend(), progress)
    if method == "spatial":
        return direct
    say = progress or (lambda _msg: None)
    say("trigonometric polynomials: canonical forms of p, J, Jdot, B, C, g")
    poly = derive_polynomial(spec)
    say("converting to CasADi (Horner form)")
    bk = poly.backend_obj
    nle = poly.C @ bk.sym("qd", spec.n) + poly.g
    p, J, Jdot, B, C, g, nle = bk.to_casadi(
        [poly.p, poly.J, poly.Jdot, poly.B, poly.C, poly.g, nle], direct.q, direct.qd)
    return SymbolicModel(spec, "casadi", direct.q, direct.qd, p, J, Jdot, B, C, g, direct.d,
                         nle)


@dataclass(frozen=True)
class PolynomialModel:
    """p, J, Jdot, B, C, g as exact polynomials (see :mod:`modelgen.trigpoly`)."""

    backend_obj: PolyBackend
    """The backend, whose ring and generators the polynomials live in."""
    p: Any
    """Tool-point position."""
    J: Any
    """Translational Jacobian."""
    Jdot: Any
    """Its time derivative."""
    B: Any
    """Inertia matrix."""
    C: Any
    """Coriolis matrix (Christoffel form)."""
    g: Any
    """Gravity torques."""


def derive_polynomial(spec: RobotSpec) -> PolynomialModel:
    """Run the derivation (friction excepted) over exact trigonometric polynomials."""
    bk = PolyBackend(spec)
    q, qd = bk.sym("q", spec.n), bk.sym("qd", spec.n)
    return PolynomialModel(bk, *_rigid_body_terms(spec, bk, q, qd, lambda _msg: None))


def derive_sympy(spec: RobotSpec) -> SymbolicModel:
    """SymPy model for display and LaTeX (unsimplified; apply ``sympy.trigsimp`` per entry).

    Examples
    --------
    >>> import sympy as sp
    >>> from modelgen.spec import load_spec, shipped_spec_path
    >>> m = derive_sympy(load_spec(shipped_spec_path("planar2r")))
    >>> sp.trigsimp(m.g[1]).has(m.q[0])
    True
    """
    return derive(spec, SympyBackend())
