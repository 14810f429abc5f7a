"""A CasADi SX function evaluated in arbitrary precision: the same numbers on every machine.

Numbers that go into ``generated/`` must not depend on the CPU: LAPACK's and BLAS's kernels
(QR, SVD, dot products) and even libm's ``sin`` differ in the last bits between CPUs and
builds, so a manifest computed from them in double precision changes from machine to
machine (issue 27: the base-parameter map of every shipped robot differed in its last digit
on an AMD Zen machine). :func:`evaluate` runs the function's own instruction list (the same
expression graph the C code is generated from) with :mod:`mpmath` numbers at
:data:`DIGITS` significant digits: mpmath computes with Python integers, so its results
depend only on the inputs and the precision, and a value rounded to double from 40 correct
digits is the correctly rounded one.

Examples
--------
>>> import casadi as ca
>>> x = ca.SX.sym("x", 2)
>>> f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[0] / 3)])
>>> [float(v) for v in evaluate(f, [[0.5, 2.0]])[0]] == [2 * 0.479425538604203, 0.5 / 3]
True
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import mpmath

__all__ = ["DIGITS", "context", "evaluate"]

#: significant decimal digits of the evaluation (double precision has about 16)
DIGITS = 40


def context(digits: int = DIGITS) -> mpmath.ctx_mp.MPContext:
    """A private mpmath context of ``digits`` digits (the global one is left alone)."""
    ctx = mpmath.MPContext()
    ctx.dps = digits
    return ctx


def _operations(ctx: Any) -> tuple[dict[int, Callable], dict[int, Callable]]:
    unary = {ca.OP_ASSIGN: lambda x: x, ca.OP_NEG: lambda x: -x, ca.OP_SQ: lambda x: x * x,
             ca.OP_TWICE: lambda x: 2 * x, ca.OP_INV: lambda x: 1 / x, ca.OP_SIN: ctx.sin,
             ca.OP_COS: ctx.cos, ca.OP_TAN: ctx.tan, ca.OP_TANH: ctx.tanh,
             ca.OP_SQRT: ctx.sqrt, ca.OP_EXP: ctx.exp, ca.OP_LOG: ctx.log,
             ca.OP_FABS: abs, ca.OP_SIGN: ctx.sign, ca.OP_ASIN: ctx.asin,
             ca.OP_ACOS: ctx.acos, ca.OP_ATAN: ctx.atan}
    binary = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b,
              ca.OP_MUL: lambda a, b: a * b, ca.OP_DIV: lambda a, b: a / b,
              ca.OP_POW: lambda a, b: a ** b, ca.OP_CONSTPOW: lambda a, b: a ** b,
              ca.OP_ATAN2: ctx.atan2}
    return unary, binary


def evaluate(f: ca.Function, args: Sequence[Sequence[float]], ctx: Any = None) -> list[list]:
    """The structural non-zeros of every output of the SX function ``f`` at ``args``
    (one sequence of numbers per input, its non-zeros in CasADi's order), as mpmath
    numbers of ``ctx`` (default :func:`context`).

    Raises
    ------
    NotImplementedError
        For an operation the evaluator does not know (none of the model's functions
        uses one).
    """
    ctx = ctx or context()
    unary, binary = _operations(ctx)
    inputs = [[ctx.mpf(float(x)) if not isinstance(x, ctx.mpf) else x for x in a]
              for a in args]
    outs = [[ctx.zero] * f.nnz_out(j) for j in range(f.n_out())]
    w: dict[int, Any] = {}
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        o, i = f.instruction_output(k), f.instruction_input(k)
        if op == ca.OP_CONST:
            w[o[0]] = ctx.mpf(f.instruction_constant(k))
        elif op == ca.OP_INPUT:
            w[o[0]] = inputs[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = w[i[0]]
        elif op in unary:
            w[o[0]] = unary[op](w[i[0]])
        elif op in binary:
            w[o[0]] = binary[op](w[i[0]], w[i[1]])
        else:
            raise NotImplementedError(f"{f.name()}: CasADi operation {op} is not evaluated "
                                      f"in arbitrary precision")
    return outs
