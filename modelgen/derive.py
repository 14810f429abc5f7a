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

__all__ = ["SymbolicModel", "derive", "derive_casadi", "derive_sympy"]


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
    say("kinematics: tool position, J, Jdot")
    p = kinematics.tool_position(bk, spec, q)
    J = kinematics.tool_jacobian(bk, p, q)
    Jdot = kinematics.tool_jacobian_dot(bk, J, q, qd)
    say("dynamics: B (composite rigid body)")
    B = dynamics.inertia_matrix(bk, spec, q)
    say("dynamics: C (Christoffel form)")
    C = dynamics.coriolis_matrix(bk, B, q, qd)
    say("dynamics: g (Newton-Euler), friction")
    g = dynamics.gravity_torque(bk, spec, q)
    d = dynamics.friction(bk, spec, qd)
    return SymbolicModel(spec, bk.name, q, qd, p, J, Jdot, B, C, g, d)


def derive_casadi(spec: RobotSpec,
                  progress: Callable[[str], None] | None = None) -> SymbolicModel:
    """CasADi SX model: the form that is emitted as functions and C code."""
    return derive(spec, CasadiBackend(), progress)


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
