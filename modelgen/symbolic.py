"""Symbolic backends: one derivation, written once, runs on CasADi SX or on SymPy.

The kinematics and dynamics modules only use the small set of operations
defined here (matrix construction, ``@``, ``.T``, element access, ``sin``/``cos``
and derivatives), so the same algorithm produces the CasADi expressions that are
emitted as code and the SymPy expressions used for display and LaTeX.

Constant trigonometric values (``cos(pi/2)`` in a DH twist) are exact in both
backends: the CasADi backend snaps values within a few ulps of 0 and +-1, so
that structural zeros stay zeros and need no operations.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import sympy as sp

__all__ = ["Backend", "CasadiBackend", "SympyBackend"]


def _snap(x: float) -> float:
    """Round a sine or cosine of a constant angle to 0 or +-1 when it is one of them."""
    for exact in (0.0, 1.0, -1.0):
        if abs(x - exact) < 4e-16:
            return exact
    return x


class Backend:
    """Interface shared by the backends (documented on :class:`CasadiBackend`)."""

    name: str = ""

    def sym(self, name: str, n: int) -> Any:
        raise NotImplementedError

    def num(self, x: float) -> Any:
        raise NotImplementedError

    def sincos_const(self, value: float, text: str) -> tuple[Any, Any]:
        raise NotImplementedError

    def angle(self, value: float, text: str) -> Any:
        raise NotImplementedError

    def sin(self, x: Any) -> Any:
        raise NotImplementedError

    def cos(self, x: Any) -> Any:
        raise NotImplementedError

    def tanh(self, x: Any) -> Any:
        raise NotImplementedError

    def mat(self, rows: list[list[Any]]) -> Any:
        raise NotImplementedError

    def zeros(self, r: int, c: int = 1) -> Any:
        return self.mat([[0.0] * c for _ in range(r)])

    def jacobian(self, f: Any, x: Any) -> Any:
        raise NotImplementedError

    def jtimes(self, f: Any, x: Any, v: Any) -> Any:
        raise NotImplementedError

    def vec(self, items: list[Any]) -> Any:
        """Column vector from a list of scalars."""
        return self.mat([[e] for e in items])


class CasadiBackend(Backend):
    """CasADi SX backend: the expressions that are emitted as CasADi functions and C."""

    name = "casadi"

    def sym(self, name: str, n: int) -> ca.SX:
        """A column of ``n`` symbols."""
        return ca.SX.sym(name, n)

    def num(self, x: float) -> float:
        """A numeric constant."""
        return float(x)

    def sincos_const(self, value: float, text: str) -> tuple[float, float]:
        """Sine and cosine of a constant angle (exact 0 and +-1 are snapped)."""
        return _snap(math.sin(value)), _snap(math.cos(value))

    def angle(self, value: float, text: str) -> float:
        """A constant angle (the parsed value)."""
        return float(value)

    def sin(self, x: Any) -> Any:
        return ca.sin(x)

    def cos(self, x: Any) -> Any:
        return ca.cos(x)

    def tanh(self, x: Any) -> Any:
        return ca.tanh(x)

    def mat(self, rows: list[list[Any]]) -> ca.SX:
        """Dense matrix from nested rows of scalars."""
        return ca.vertcat(*[ca.horzcat(*[ca.SX(e) for e in row]) for row in rows])

    def jacobian(self, f: ca.SX, x: ca.SX) -> ca.SX:
        return ca.densify(ca.jacobian(f, x))

    def jtimes(self, f: ca.SX, x: ca.SX, v: ca.SX) -> ca.SX:
        """Directional derivative of a matrix expression: sum_k df/dx_k v_k (forward mode)."""
        return ca.densify(ca.jtimes(f, x, v))


class SympyBackend(Backend):
    """SymPy backend, for display: exact angles, symbols ``q1..qn``, ``qd1..qdn``."""

    name = "sympy"

    def sym(self, name: str, n: int) -> sp.Matrix:
        return sp.Matrix(sp.symbols(f"{name}1:{n + 1}", real=True))

    def num(self, x: float) -> Any:
        return sp.nsimplify(x, rational=True)

    def sincos_const(self, value: float, text: str) -> tuple[Any, Any]:
        expr = self.angle(value, text)
        return sp.sin(expr), sp.cos(expr)

    def angle(self, value: float, text: str) -> Any:
        """A constant angle, exact when written with pi."""
        if not text:  # a number: exact where it is a simple multiple of pi
            exact = sp.nsimplify(value, [sp.pi])
            return exact if exact.has(sp.pi) and abs(float(exact) - value) < 1e-15 \
                else self.num(value)
        try:
            return sp.nsimplify(sp.sympify(text, locals={"pi": sp.pi}), [sp.pi])
        except (sp.SympifyError, TypeError):
            return self.num(value)

    def sin(self, x: Any) -> Any:
        return sp.sin(x)

    def cos(self, x: Any) -> Any:
        return sp.cos(x)

    def tanh(self, x: Any) -> Any:
        return sp.tanh(x)

    def mat(self, rows: list[list[Any]]) -> sp.Matrix:
        return sp.Matrix([[sp.sympify(e) for e in row] for row in rows])

    def jacobian(self, f: sp.Matrix, x: sp.Matrix) -> sp.Matrix:
        return f.jacobian(x)

    def jtimes(self, f: sp.Matrix, x: sp.Matrix, v: sp.Matrix) -> sp.Matrix:
        out = sp.zeros(*f.shape)
        for k in range(x.shape[0]):
            out += f.diff(x[k]) * v[k]
        return out
