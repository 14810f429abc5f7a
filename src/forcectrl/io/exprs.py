"""Angles written as expressions of pi (``pi/2``, ``-pi``, ``3*pi/4``): one evaluator for
the robot specs (:mod:`modelgen.spec`), the scenarios and every command-line angle.

Only numbers, ``pi``, ``+ - * / **`` and parentheses are allowed: the text is parsed by
:mod:`ast` and walked, never evaluated by Python, and is at most 200 characters.

Examples
--------
>>> eval_expr("pi/2") == math.pi / 2, eval_expr("-3*pi/4") == -3 * math.pi / 4
(True, True)
>>> angle_arg("1.5708"), angle_arg("pi") == math.pi
(1.5708, True)
>>> negative_angles(["--rpy", "pi", "0", "-pi/2", "-q"])
['--rpy', 'pi', '0', ' -pi/2', '-q']
"""

from __future__ import annotations

import argparse
import ast
import math
import operator
from collections.abc import Sequence

from forcectrl.io.safeyaml import show

__all__ = ["MAX_EXPR", "angle_arg", "eval_expr", "negative_angles"]

#: the longest expression read
MAX_EXPR = 200
_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNOPS = {ast.UAdd: operator.pos, ast.USub: operator.neg}


def eval_expr(text: str) -> float:
    """Evaluate an arithmetic expression of numbers and ``pi`` (no names, no calls).

    Raises
    ------
    ValueError
        Anything else, with the reason.
    """

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
            return _UNOPS[type(node.op)](ev(node.operand))
        raise ValueError("only numbers, pi, + - * / ** and parentheses are allowed")

    if len(text) > MAX_EXPR:
        raise ValueError(f"longer than {MAX_EXPR} characters")
    try:
        value = ev(ast.parse(text.strip(), mode="eval"))
    except SyntaxError as exc:
        raise ValueError(f"cannot parse {show(text)}") from exc
    except ZeroDivisionError as exc:
        raise ValueError(f"division by zero in {show(text)}") from exc
    except OverflowError as exc:
        raise ValueError(f"{show(text)} overflows") from exc
    except (RecursionError, MemoryError) as exc:
        raise ValueError(f"{show(text)} is nested too deeply") from exc
    if not isinstance(value, float):  # (-1) ** 0.5 is complex
        raise ValueError(f"{show(text)} is not a real number")
    return value


def angle_arg(text: str) -> float:
    """An argparse type: an angle in radians, a number or an expression of pi (``pi/2``).
    Its range (and finiteness) is the command's to check, naming the field."""
    try:
        x = float(text)
    except ValueError:
        try:
            x = eval_expr(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{text[:80]!r} is not an angle (a number of "
                                             f"radians or an expression of pi such as "
                                             f"pi/2): {exc}") from None
    return x


def negative_angles(argv: Sequence[str]) -> list[str]:
    """``argv`` with each negative expression of pi (``-pi/2``, ``-3*pi/4``) and each
    negative number argparse would take for an option (``-9.6e-05``, ``-inf``; it takes
    ``-1.57`` for a value by itself) led by a space, so that it is read as a value; the
    evaluators strip the space. No option of the tools is spelled so."""
    out = []
    for a in argv:
        if a.startswith("-") and not a.startswith("--"):
            try:
                float(a) if "pi" not in a else eval_expr(a)
            except ValueError:
                pass
            else:
                a = " " + a
        out.append(a)
    return out
