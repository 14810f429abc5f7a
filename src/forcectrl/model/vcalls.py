"""Vector libm calls inside one generated body: the joints' sin, cos and tanh four to a call.

Half of a compiled closed-loop sample is the libm: each Runge-Kutta stage takes the sine and
cosine of every joint angle and the tanh of every joint's friction, one scalar call each
(issue 39). The calls of one stage do not depend on each other, so they can go together
through glibc's vector libm (libmvec), which computes four arguments in one AVX2 call for
about the cost of one scalar call.

:func:`vector_calls` rewrites every straight-line ``casadi_fN`` of a CasADi-generated
source so that it does. Each statement gets its own variable (CasADi reuses them), and the
statements are put in *levels*: a call's level is one more than the highest level among its
inputs, any other statement's the highest level among its inputs. The calls of one level
are independent; at each level they go through libmvec four to a call (by function, a
padding lane taking 0), then the other statements of the level follow in their order. The
arguments are read first and the results written last, as CasADi's body does when the
input and output memory is the same. Every value is computed by the same operation on the
same operands as before, so the body's numbers change only by libmvec's results (within 4
ulp of the scalar libm's; each lane's result depends on its argument alone): a run built
this way equals a sweep's lanes on libmvec (:mod:`forcectrl.model.lanes`) bit for bit.

The vector form is compiled only where the build defines ``FC_LIBMVEC`` and targets AVX2
(``csrc/fc_vcalls.c``); elsewhere the same source compiles CasADi's body. The library's
``fc_vcalls_libmvec()`` says which.

Examples
--------
>>> sig = 'const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem'
>>> body = f'''static int casadi_f0({sig}) {{
...   a0=arg[0]? arg[0][0] : 0;
...   a1=sin(a0);
...   a2=arg[0]? arg[0][1] : 0;
...   a2=sin(a2);
...   a1=(a1+a2);
...   if (res[0]!=0) res[0][0]=a1;
... }}
... '''
>>> vector = vector_calls(body).split("#if FC_VCALLS")[1].splitlines()
>>> print(vector[4])
  { fc_vd4 x={v0, v2, 0., 0.}, y=_ZGVdN4v_sin(x); v1=y[0]; v3=y[1]; }
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from forcectrl.model.lanes import _DECL, _RES  # CasADi's declaration and output lines

__all__ = ["MINMAX_C", "VCALLS_C", "VECTOR_FUNCTIONS", "inline_minmax", "vector_calls"]

#: the functions called four arguments at a time (libmvec's AVX2 variants, ``_ZGVdN4v_``):
#: the ones a sweep's lanes call through libmvec too
VECTOR_FUNCTIONS = ("sin", "cos", "tanh")

#: the C put before the generated functions: the vector type, libmvec's declarations and
#: ``FC_VCALLS`` (whether the build takes the vector form)
VCALLS_C = (Path(__file__).resolve().parent / "csrc" / "fc_vcalls.c").read_text(encoding="utf-8")

#: fmax and fmin inline, the libm's results (``csrc/fc_minmax.c``): put before a source by
#: :func:`inline_minmax`
MINMAX_C = (Path(__file__).resolve().parent / "csrc" / "fc_minmax.c").read_text(encoding="utf-8")

_HEAD = re.compile(r"static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, "
                   r"casadi_int\* iw, casadi_real\* w, int mem\) \{\n")
_ASSIGN = re.compile(r"  (a\d+)=(.+);")
_ARG = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_VAR = re.compile(r"\ba\d+\b")
_NAME = re.compile(r"\b[A-Za-z_]\w*")
_CALL = re.compile(rf"({'|'.join(VECTOR_FUNCTIONS)})\((v\d+)\)")
#: the names a straight-line statement may hold besides its variables: CasADi's scalar
#: operations (anything else, a call of another function or a work array, keeps the body)
_SCALAR_NAMES = frozenset(
    "sin cos tan tanh sinh cosh asin acos atan atan2 asinh acosh atanh exp log log10 sqrt "
    "pow fabs floor ceil fmod erf copysign casadi_sq casadi_sign casadi_fmin casadi_fmax "
    "casadi_fabs casadi_log1p casadi_expm1 casadi_hypot casadi_printme".split())


@dataclass(frozen=True)
class _Statement:
    """One assignment in single-assignment form."""

    var: str
    """Its variable (``v<i>``, the i-th assignment)."""
    rhs: str
    """Its right-hand side, on single-assignment variables."""
    inputs: tuple[str, ...]
    """The variables it reads."""
    call: str | None
    """The vector function it calls on one variable (``sin``...), or None."""


def _statements(lines: list[str]) -> tuple[list[_Statement], list[str]] | None:
    """A body's assignments in single-assignment form and its output lines, or None when
    it holds a statement other than an assignment of a scalar operation or an output."""
    current: dict[str, str] = {}
    stmts: list[_Statement] = []
    outputs: list[str] = []
    for line in lines:
        if not line.strip() or _DECL.fullmatch(line) or line == "  return 0;":
            continue
        if m := _RES.fullmatch(line):
            if m.group(3) not in current:
                return None
            outputs.append(f"  if (res[{m.group(1)}]!=0) res[{m.group(1)}][{m.group(2)}]="
                           f"{current[m.group(3)]};")
            continue
        m = _ASSIGN.fullmatch(line)
        if m is None:
            return None
        rhs = m.group(2)
        if not _ARG.fullmatch(rhs):
            if "[" in rhs or any(n not in _SCALAR_NAMES and not _VAR.fullmatch(n)
                                 for n in _NAME.findall(rhs)):
                return None
            if any(v not in current for v in _VAR.findall(rhs)):
                return None  # read before written: not a body this rewrite knows
            rhs = _VAR.sub(lambda t: current[t.group(0)], rhs)
        var = f"v{len(stmts)}"
        current[m.group(1)] = var
        call = _CALL.fullmatch(rhs)
        stmts.append(_Statement(var, rhs, tuple(re.findall(r"\bv\d+\b", rhs)),
                                call.group(1) if call else None))
    return stmts, outputs


def _levels(stmts: list[_Statement]) -> dict[str, int]:
    """Each variable's level: a call's is one more than its input's, any other statement's
    the highest of its inputs' (0 for constants and arguments)."""
    level: dict[str, int] = {}
    for st in stmts:
        top = max((level[v] for v in st.inputs), default=0)
        level[st.var] = top + 1 if st.call else top
    return level


def _emit(stmts: list[_Statement], outputs: list[str]) -> list[str]:
    """The vector form's lines: the arguments, then per level its calls (four to a libmvec
    call, by function) and its other statements, then the outputs."""
    level = _levels(stmts)
    by_level: list[list[_Statement]] = [[] for _ in range(max(level.values(), default=0) + 1)]
    for st in stmts:
        by_level[level[st.var]].append(st)
    lines = []
    for group in by_level:
        calls: dict[str, list[_Statement]] = {}
        for st in group:
            if st.call:
                calls.setdefault(st.call, []).append(st)
        for fn, items in calls.items():
            for i in range(0, len(items), 4):
                chunk = items[i:i + 4]
                xs = [st.inputs[0] for st in chunk] + ["0."] * (4 - len(chunk))
                lines.append(f"  casadi_real {', '.join(st.var for st in chunk)};")
                lines.append(f"  {{ fc_vd4 x={{{', '.join(xs)}}}, y=_ZGVdN4v_{fn}(x); "
                             + " ".join(f"{st.var}=y[{k}];" for k, st in enumerate(chunk))
                             + " }")
        lines += [f"  casadi_real {st.var}={st.rhs};" for st in group if not st.call]
    return [*lines, *outputs, "  return 0;"]


def vector_calls(source: str) -> str:
    """``source`` (CasADi-generated C) with every straight-line ``casadi_fN`` body that
    calls a :data:`VECTOR_FUNCTIONS` function also written in its vector form, chosen when
    the build defines ``FC_LIBMVEC`` on an AVX2 target, and :data:`VCALLS_C` before the
    first such function (see the module docstring). A source without one comes back with
    :data:`VCALLS_C` only (``fc_vcalls_libmvec()`` then still answers)."""
    pieces, at = [], 0
    for head in _HEAD.finditer(source):
        start = head.end()
        end = source.find("\n}\n", start)
        parsed = _statements(source[start:end].split("\n")) if end >= 0 else None
        if parsed is None or not any(st.call for st in parsed[0]):
            continue
        vector = "\n".join(_emit(*parsed))
        pieces += [source[at:start], "#if FC_VCALLS\n", vector, "\n#else",
                   source[start - 1:end], "\n#endif"]  # CasADi's body, from its newline
        at = end
    first = _HEAD.search(source)
    text = "".join([*pieces, source[at:]])
    cut = first.start() if first else len(text)
    return text[:cut] + VCALLS_C + text[cut:]


def inline_minmax(source: str) -> str:
    """``source`` with :data:`MINMAX_C` before it: its ``fmax`` and ``fmin`` (CasADi's
    ``casadi_fmax``, a lanes kernel's per-lane ones) computed inline, with glibc's results,
    rather than called through the PLT."""
    return MINMAX_C + source
