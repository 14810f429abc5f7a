"""Batched kernels whose samples are the inner, vectorisable dimension.

A generated CasADi function is straight-line code on scalars (``a012=(a003*a001);``).
:func:`lanes_kernel` rewrites one such body so that every scalar holds :data:`LANES`
samples (a GCC vector of doubles): the same operations in the same order, each on four
samples at once, compiled for AVX2 where the CPU has it (``target_clones``, chosen when the
library loads) and for the baseline instruction set elsewhere. The elementary functions
(``sin``, ``cos``, ...) are called per lane, the libm's own, and nothing is contracted to
FMA (the model library is built as ISO C99, ``-ffp-contract=off``), so every sample's result
is the single call's, bit for bit.

The batch helper (``fc_batch.c``, after :data:`LANES_C`) gathers four samples' inputs into
lane order, calls the kernel and scatters its outputs; a body with any other statement (a
call of another function, a work array) gets no kernel and runs sample by sample as before.

Examples
--------
>>> sig = 'const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem'
>>> body = f'''static int casadi_f0({sig}) {{
...   a0=arg[0]? arg[0][0] : 0;
...   a1=sin(a0);
...   if (res[0]!=0) res[0][0]=a1;
... }}
... CASADI_SYMBOL_EXPORT int demo_f({sig}){{
...   return casadi_f0(arg, res, iw, w, mem);
... }}
... '''
>>> print(lanes_kernel(body, "demo_f").splitlines()[2])
  a1=fc_l_sin(a0);
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["LANES", "LANES_C", "lanes_kernel", "lanes_symbol"]

#: samples per kernel call (doubles per vector)
LANES = 4

#: the C of the vector type and the helpers the kernels call (``fc_lanes``, ``fc_l_load``,
#: ``fc_l_sin``, ...), put before the kernels
LANES_C = (Path(__file__).resolve().parent / "csrc" / "fc_lanes.c").read_text(encoding="utf-8")

_DECL = re.compile(r"  casadi_real ((?:a\d+, )*a\d+);")
_CONST = re.compile(r"  (a\d+)=([-+0-9.eE]+);")
_ARG = re.compile(r"  (a\d+)=arg\[(\d+)\]\? arg\[\2\]\[(\d+)\] : 0;")
_OP = re.compile(r"  a\d+=\((?:-?a\d+|a\d+[-+*/]a\d+)\);")
_FUN = re.compile(r"  (a\d+)=(sin|cos|tan|sqrt|exp|log|tanh|fabs|floor|casadi_sq|casadi_fabs)"
                  r"\((a\d+)\);")
#: a constant with a scalar (``(2.*a3)``): the vector operation takes the scalar as is
_SCALED = re.compile(r"  a\d+=\((?:[-+0-9.eE]+[-+*/]a\d+|a\d+[-+*/][-+0-9.eE]+)\);")
_CMP = re.compile(r"  (a\d+)=\((a\d+)(<=|<|==|!=|&&|\|\|)(a\d+)\);")
_CMP_NAMES = {"<": "lt", "<=": "le", "==": "eq", "!=": "ne", "&&": "and", "||": "or"}
_NOT = re.compile(r"  (a\d+)=\(!(a\d+)\);")
_IFZ = re.compile(r"  (a\d+)=\((a\d+)\?(a\d+):0\);")
_MINMAX = re.compile(r"  (a\d+)=casadi_(fmax|fmin)\((a\d+),(a\d+)\);")
_RES = re.compile(r"  if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=(a\d+);")


def lanes_symbol(symbol: str) -> str:
    """The C name of the lanes kernel of the generated function ``symbol``."""
    return f"fc_lanes_{symbol}"


def _body(source: str, symbol: str) -> list[str] | None:
    """The statement lines of the ``casadi_fN`` that the exported ``symbol`` calls."""
    m = re.search(rf"CASADI_SYMBOL_EXPORT int {re.escape(symbol)}\(const casadi_real\*\* arg, "
                  r"casadi_real\*\* res, casadi_int\* iw, casadi_real\* w, int mem\)\{\n"
                  r"  return (casadi_f\d+)\(arg, res, iw, w, mem\);\n\}", source)
    if m is None:
        return None
    head = (f"static int {m.group(1)}(const casadi_real** arg, casadi_real** res, "
            "casadi_int* iw, casadi_real* w, int mem) {\n")
    start = source.find(head)
    if start < 0:
        return None
    end = source.find("\n}\n", start)
    return source[start + len(head):end].split("\n")


def _line(line: str) -> str | None:
    """One statement in lane form, or None when it is not one the kernel handles."""
    if m := _DECL.fullmatch(line):
        return f"  fc_lanes {m.group(1)};"
    if m := _CONST.fullmatch(line):
        c = m.group(2)
        return f"  {m.group(1)}=(fc_lanes){{{', '.join([c] * LANES)}}};"
    if m := _ARG.fullmatch(line):
        return f"  {m.group(1)}=fc_l_load(in[{m.group(2)}] + {int(m.group(3)) * LANES});"
    if _OP.fullmatch(line) or _SCALED.fullmatch(line):
        return line
    if m := _FUN.fullmatch(line):
        name = m.group(2).removeprefix("casadi_")
        return f"  {m.group(1)}=fc_l_{name}({m.group(3)});"
    if m := _CMP.fullmatch(line):
        return f"  {m.group(1)}=fc_l_{_CMP_NAMES[m.group(3)]}({m.group(2)},{m.group(4)});"
    if m := _NOT.fullmatch(line):
        return f"  {m.group(1)}=fc_l_not({m.group(2)});"
    if m := _IFZ.fullmatch(line):
        return f"  {m.group(1)}=fc_l_ifz({m.group(2)},{m.group(3)});"
    if m := _MINMAX.fullmatch(line):
        return f"  {m.group(1)}=fc_l_{m.group(2)}({m.group(3)},{m.group(4)});"
    if m := _RES.fullmatch(line):
        return f"  fc_l_store(out[{m.group(1)}] + {int(m.group(2)) * LANES}, {m.group(3)});"
    if line == "  return 0;":
        return ""
    return None


def _sincos_pairs(lines: list[str]) -> dict[int, str]:
    """A ``sin`` and a ``cos`` of the same variable, not assigned between them, become one
    ``sincos`` per lane at the first of the two lines (the libm's sincos gives the two
    calls' results in one pass): line index -> its lane form."""
    out: dict[int, str] = {}
    pending: dict[str, tuple[int, str, str]] = {}  # argument -> (line, fn, result)
    for i, line in enumerate(lines):
        m = _FUN.fullmatch(line)
        trig = m is not None and m.group(2) in ("sin", "cos")
        if trig:
            res, fn, arg = m.group(1), m.group(2), m.group(3)
            first = pending.pop(arg, None)
            if first is not None and first[1] != fn:
                j, fn0, res0 = first
                t = f"fc_t{j}"
                out[j] = (f"  fc_lanes {t}s, {t}c; fc_l_sincos({arg}, &{t}s, &{t}c); "
                          f"{res0}={t}{fn0[0]};")
                out[i] = f"  {res}={t}{fn[0]};"
            elif res != arg:
                pending[arg] = (i, fn, res)
        assigned = re.match(r"  (a\d+)=", line)
        if assigned is not None:  # the calls pending on a variable now overwritten
            pending.pop(assigned.group(1), None)
    return out


def lanes_kernel(source: str, symbol: str) -> str | None:
    """C of the lanes kernel of the exported function ``symbol`` of a generated source,
    or None when its body holds a statement the kernel does not handle.

    The kernel is ``void fc_lanes_<symbol>(const double* const* in, double* const* out)``:
    input i's entry k of lane l at ``in[i][k * LANES + l]``, output j's non-zero k of lane l
    at ``out[j][k * LANES + l]``. It needs the helpers of :data:`LANES_C` (``fc_lanes``,
    ``fc_l_load``, ...) before it.
    """
    lines = _body(source, symbol)
    if lines is None:
        return None
    lines = [line for line in lines if line.strip()]
    paired = _sincos_pairs(lines)
    out = []
    for i, line in enumerate(lines):
        new = paired.get(i) or _line(line)
        if new is None:
            return None
        if new:
            out.append(new)
    return (f"FC_LANES_KERNEL void {lanes_symbol(symbol)}(const double* const* in, "
            "double* const* out) {\n" + "\n".join(out) + "\n}\n")
