"""A scenario's values read one at a time: numbers with their bounds and units, vectors,
sections, flags and whole numbers, each refused with the file, the field and the reason."""

from __future__ import annotations

import contextlib
import contextvars
import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from forcectrl.closedloop.overrides import _OVERRIDDEN, _SCHEMA
from forcectrl.closedloop.settings import ScenarioError
from forcectrl.io.exprs import eval_expr
from forcectrl.io.safeyaml import show

#: magnitudes a scenario's numbers may take, as an arm's in SI units (larger ones are a
#: unit mistake and lose all precision: ``sin(1e300)`` keeps no digit of the angle), by
#: kind: (bound, unit); ``modelgen.spec.LIMITS`` bounds a robot spec's the same way
MAGNITUDES = {"length": (1e4, "m"), "angle": (100.0, "rad"), "force": (1e8, "N"),
              "stiffness": (1e15, "N/m"), "time": (1e6, "s"), "torque": (1e10, "N m")}


#: the shortest time of a reference segment or tooth phase (the shortest Ts)
MIN_TIME = 1e-6


#: the bounds of the numbers a validation reads, by field path, within
#: :func:`recording_bounds` (None outside it)
_BOUNDS: contextvars.ContextVar[dict | None] = contextvars.ContextVar("forcectrl_bounds",
                                                                     default=None)


@contextlib.contextmanager
def recording_bounds() -> Iterator[dict[str, tuple[float, float, bool]]]:
    """Within the block, every number a scenario's validation reads records the bounds it
    is checked against, by field path (``environment.stiffness``, ``start.point[2]``):
    ``(low, high, low_excluded)``, from ``> 0``, ``>= 0`` and the magnitude of its kind
    (:data:`MAGNITUDES`); the explorer's sliders keep within them.

    Examples
    --------
    >>> with recording_bounds() as seen:
    ...     _ = _num("demo", "environment.stiffness", 5000, positive=True, kind="stiffness")
    >>> seen["environment.stiffness"]
    (0.0, 1000000000000000.0, True)
    """
    seen: dict[str, tuple[float, float, bool]] = {}
    token = _BOUNDS.set(seen)
    try:
        yield seen
    finally:
        _BOUNDS.reset(token)


def _num(src: str, field: str, v: Any, positive: bool = False, nonneg: bool = False,
         kind: str | None = None) -> float:
    seen = _BOUNDS.get()
    if seen is not None:
        big = MAGNITUDES[kind][0] if kind is not None else math.inf
        seen[field] = (0.0 if positive or nonneg else -big, big, positive)
    if isinstance(v, bool) or not isinstance(v, int | float | str):
        raise ScenarioError(src, field, f"expected a number, got {show(v)}")
    if isinstance(v, str) and len(v) > 64:
        raise ScenarioError(src, field, f"expected a number, got {show(v)}")
    try:
        x = float(v)
    except ValueError:
        if kind != "angle":
            raise ScenarioError(src, field, f"expected a number, got {show(v)}") from None
        try:  # an angle may be an expression of pi, as in a robot spec
            x = eval_expr(v)
        except ValueError as exc:
            raise ScenarioError(src, field, f"expected a number or an expression of pi, "
                                            f"got {show(v)} ({exc})") from None
    except OverflowError:
        raise ScenarioError(src, field, f"too large: {show(v, 40)}") from None
    if not math.isfinite(x):
        raise ScenarioError(src, field, f"must be finite, got {x}")
    if positive and x <= 0:
        raise ScenarioError(src, field, f"must be > 0, got {x}")
    if nonneg and x < 0:
        raise ScenarioError(src, field, f"must be >= 0, got {x}")
    if kind is not None:
        bound, unit = MAGNITUDES[kind]
        if abs(x) > bound:
            raise ScenarioError(src, field, f"{x:g} {unit} is beyond the {bound:g} {unit} of "
                                            f"any arm's task (SI units are expected)")
        if kind == "time" and positive and x < MIN_TIME:
            raise ScenarioError(src, field, f"{x:g} s is shorter than {MIN_TIME:g} s, the "
                                            f"shortest sample time")
    return x


def _vec(src: str, field: str, v: Any, n: int | None = 3,
         kind: str | None = None) -> tuple[float, ...]:
    if not isinstance(v, list) or (n is not None and len(v) != n) or len(v) > 64:
        raise ScenarioError(src, field, f"expected a list of {n or 'joint'} numbers, "
                                        f"got {show(v)}")
    return tuple(_num(src, f"{field}[{i}]", x, kind=kind) for i, x in enumerate(v))


def _section(src: str, doc: Any, key: str) -> Mapping[str, Any]:
    node = doc if key == "" else doc[key]
    req, opt = _SCHEMA[key]
    if not isinstance(node, Mapping):
        raise ScenarioError(src, key, f"expected a mapping, got {type(node).__name__}")
    for k in node:
        if k not in req + opt:
            name = show(k, 40) if not isinstance(k, str) else show(k, 40)[1:-1]
            raise ScenarioError(src, f"{key}.{name}" if key else name,
                                f"unknown key (allowed: {', '.join(sorted(req + opt))})")
    for k in req:
        if k not in node:
            raise ScenarioError(src, f"{key}.{k}" if key else k, "missing required field")
    return node


def _unit(src: str, field: str, v: Any) -> tuple[float, float, float]:
    x = np.array(_vec(src, field, v))
    big = float(np.max(np.abs(x)))
    size = big * float(np.linalg.norm(x / big)) if big > 0 else 0.0  # no overflow at 1e300
    if abs(size - 1) > 1e-9:
        raise ScenarioError(src, field, f"must be a unit vector, has norm {size:.6g}")
    return tuple(float(c) for c in x)  # type: ignore[return-value]


def _mapping(src: str, field: str, v: Any, keys: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ScenarioError(src, field, f"expected a mapping, got {show(v)}")
    for k in v:
        if k not in keys:
            raise ScenarioError(src, f"{field}.{show(k, 40).strip(chr(39))}",
                                f"unknown key (allowed: {', '.join(sorted(keys))})")
    return v


def _flag(src: str, field: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ScenarioError(src, field, f"expected true or false, got {show(v)}")
    return v


def _bounded_num(src: str, field: str, v: Any) -> float:
    x = _num(src, field, v, positive=True)
    bound = _DYNAMICS_BOUNDS[field.rsplit(".", 1)[-1]]
    if x > bound:
        raise ScenarioError(src, field, f"{x:g} is beyond {bound:g}, more than any sampled "
                                        f"loop can hold (a unit mistake?)")
    return x


def _whole(src: str, field: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ScenarioError(src, field, f"must be a whole number {lo}..{hi}, got {show(v)}")
    return v


def _file_of(src: str) -> str:
    """The scenario file of a message's source (``src`` less :data:`_OVERRIDDEN`): the
    folder a relative path in it is read from, overrides or not."""
    return src[:-len(_OVERRIDDEN)] if src.endswith(_OVERRIDDEN) else src


#: bounds of ``controller.dynamics``' numbers: past them no sampled loop holds them (a rate
#: of 1e9 1/s is a nanosecond; the gains are dimensionless or per second)
_DYNAMICS_BOUNDS = {"gamma": 1e12, "lambda": 1e9, "kd": 1e9, "kappa": 1e12, "filter": 1e9}
