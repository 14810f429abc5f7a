"""The arguments of a model's calls: each input checked to be real numbers of the right
length, single or batched, broadcast as numpy does (a broadcast input kept as a view with a
step of 0), the memory a batch needs checked before anything is allocated, and ``out=``
checked to be the result's arrays. :mod:`forcectrl.model.calls` evaluates what passes."""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["Arguments", "out_shape"]


#: dtype kinds that are no real numbers, by what they hold
_NOT_REAL = {"c": "complex numbers", "U": "text", "S": "text", "M": "dates",
             "m": "durations", "b": "booleans", "V": "records"}


def _numbers(a: Any, what: str, name: str) -> np.ndarray:
    """``a`` as an array of real numbers, of its own dtype (converted later, once its size
    is known); complex, text, dates, durations, booleans and records are refused (numpy
    would drop an imaginary part, parse "1.5", count nanoseconds)."""
    try:
        v = a if isinstance(a, np.ndarray) else np.asarray(a)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what}: {name} is not an array of numbers ({exc})") from None
    kind = v.dtype.kind
    if kind in _NOT_REAL:
        raise ValueError(f"{what}: {name} holds {_NOT_REAL[kind]} ({v.dtype}), not real "
                         f"numbers")
    if kind == "O":  # a list of mixed objects: every element must be a real number
        odd = next(((x,) for x in v.flat if isinstance(x, bool)
                    or not isinstance(x, numbers.Real)), None)
        if odd is not None:
            (odd,) = odd
            raise ValueError(f"{what}: {name} is not an array of real numbers (it holds "
                             f"{type(odd).__name__} {str(odd)[:40]!r})")
        v = v.astype(float)
    return v


def _float64(v: np.ndarray) -> np.ndarray:
    return v if v.dtype == np.float64 and v.dtype.isnative else v.astype(np.float64)


def _sample_rows(v: np.ndarray, shape: tuple[int, ...], count: int) -> np.ndarray | None:
    """``v`` broadcast to the batch ``shape`` as a (count, size) view with a whole-element
    step between samples and each sample contiguous (0 for a broadcast input), or None
    where that needs a copy (another dtype, samples not contiguous, a broadcast between
    batch dimensions)."""
    if v.dtype != np.float64 or not v.dtype.isnative or not v.flags.aligned:
        return None
    full = np.broadcast_to(v, (*shape, v.shape[-1]))
    rows = full.view()
    try:
        rows.shape = (count, v.shape[-1])  # only where no copy is needed
    except AttributeError:
        return None
    if rows.shape[1] > 1 and rows.strides[1] != 8:
        return None
    if count > 1 and rows.strides[0] % 8:
        return None
    return rows


def _check_memory(what: str, shape: tuple[int, ...], need: int) -> None:
    """Refuse a batch whose outputs and input copies need more memory than the machine
    has, before anything is allocated."""
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return
    if need > have:
        raise ValueError(f"{what}: a batch of shape {shape} needs {need / 2**30:.3g} GiB for "
                         f"its results and copies, more than this machine's "
                         f"{have / 2**30:.3g} GiB; pass it in parts")


def out_shape(sp: ca.Sparsity, transposed: bool = False) -> tuple[int, ...]:
    """The numpy shape of an output of CasADi sparsity ``sp``: (rows,) for a column,
    else (rows, cols), or (cols, rows) when ``transposed``."""
    rows, cols = sp.size1(), sp.size2()
    if transposed:
        return (cols, rows)
    return (rows,) if cols == 1 else (rows, cols)


class Arguments:
    """The argument checks of one model's functions.

    Parameters
    ----------
    robot : str
        The model's name (for messages).
    functions : dict
        The CasADi Functions by short name (input sizes and names, output shapes).
    transposed : dict
        Short name -> per output, whether it is given transposed.
    """

    def __init__(self, robot: str, functions: dict[str, ca.Function],
                 transposed: dict[str, Sequence[bool]]) -> None:
        self.robot, self.functions, self.transposed = robot, functions, transposed
        self._meta: dict[str, tuple] = {}

    def meta(self, name: str) -> tuple[tuple[int, ...], tuple[str, ...], list[tuple[int, ...]]]:
        """Input sizes, input names and output shapes (one sample) of ``name``."""
        m = self._meta.get(name)
        if m is None:
            f = self.functions[name]
            flips = list(self.transposed.get(name, ())) + [False] * f.n_out()
            m = (tuple(int(f.nnz_in(i)) for i in range(f.n_in())),
                 tuple(f.name_in(i) for i in range(f.n_in())),
                 [out_shape(f.sparsity_out(j), flips[j]) for j in range(f.n_out())])
            self._meta[name] = m
        return m

    def inputs(self, name: str, args: Sequence[Any]
                ) -> tuple[list[np.ndarray], list[bool], tuple[int, ...]]:
        """The inputs as float64 arrays: one sample (size,) or a batch (count, size), each
        sample contiguous (a broadcast batch input stays a view with a step of 0: it is
        never copied to full size); the broadcast batch shape (() for a single call).

        Raises
        ------
        ValueError
            An argument that is not real numbers (complex, text, dates, booleans,
            records), of the wrong length, batch shapes that do not broadcast, or a batch
            whose outputs and copies need more memory than the machine has (checked
            before anything is copied).
        """
        sizes, names, _ = self.meta(name)
        what = f"{self.robot}.{name}"
        if len(args) != len(sizes):
            raise TypeError(f"{what} takes {len(sizes)} arguments "
                            f"({', '.join(names)}), got {len(args)}")
        arrs, batched, shapes = [], [], []
        for i, a in enumerate(args):
            size = sizes[i]
            v = _numbers(a, what, names[i])
            if v.ndim >= 2 and v.shape[-1] == size:
                batched.append(True)
                shapes.append(v.shape[:-1])
            elif v.size == size and v.ndim <= 2:
                v = v.reshape(size)
                batched.append(False)
            else:
                raise ValueError(f"{what}: {names[i]} must have {size} "
                                 f"entries, or shape (..., {size}) for a batch; got shape "
                                 f"{v.shape}")
            arrs.append(v)
        if not any(batched):
            return [_float64(v) for v in arrs], batched, ()
        try:
            shape = np.broadcast_shapes(*shapes)
        except ValueError:
            given = ", ".join(f"{names[i]} {arrs[i].shape}" for i in range(len(arrs))
                              if batched[i])
            raise ValueError(f"{what}: the batch shapes do not broadcast: {given}") from None
        count = math.prod(shape)
        views = [_sample_rows(v, shape, count) if b else None
                 for v, b in zip(arrs, batched, strict=True)]
        copies = sum(count * v.shape[-1] * 8 for v, view in zip(arrs, views, strict=True)
                     if view is None and v.ndim >= 2)
        outputs = sum(count * math.prod(s) * 8 for s in self.shapes(name))
        _check_memory(what, shape, copies + outputs)
        for i, v in enumerate(arrs):
            if not batched[i]:
                arrs[i] = _float64(v)
            elif views[i] is not None:
                arrs[i] = views[i]
            else:
                full = np.broadcast_to(v, (*shape, v.shape[-1]))
                arrs[i] = np.ascontiguousarray(full.reshape(count, v.shape[-1]), dtype=float)
        return arrs, batched, shape

    def shapes(self, name: str) -> list[tuple[int, ...]]:
        """Output shapes of one sample of ``name``."""
        return self.meta(name)[2]

    def out_arrays(self, name: str, shape: tuple[int, ...], out: Any) -> list[np.ndarray]:
        """New output arrays of batch ``shape``, or ``out`` checked to be them."""
        want = [(*shape, *s) for s in self.shapes(name)]
        if out is None:
            return [np.empty(w) for w in want]
        outs = list(out) if isinstance(out, (list, tuple)) else [out]
        faults = [f for o, w in zip(outs, want, strict=False) if (f := _out_fault(o, w))]
        if len(outs) != len(want) or faults:
            fault = (faults[0] if faults else
                     f"{len(outs)} array{'s' if len(outs) != 1 else ''} given for {len(want)} "
                     f"outputs")
            raise ValueError(f"{self.robot}.{name}: out must be {'' if len(want) == 1 else 'a '}"
                             f"writable C-contiguous float64 array"
                             f"{'' if len(want) == 1 else 's'} of shape "
                             f"{want[0] if len(want) == 1 else want}; {fault}")
        return outs

    def fill(self, name: str, res: list[np.ndarray], out: Any) -> list[np.ndarray]:
        """``res`` of a single call written into ``out`` (checked)."""
        outs = self.out_arrays(name, (), out)
        for o, r in zip(outs, res, strict=True):
            o[...] = r
        return outs


def _out_fault(o: Any, want: tuple[int, ...]) -> str:
    """What is wrong with ``o`` as an output array of shape ``want`` (empty: nothing)."""
    if not isinstance(o, np.ndarray):
        return f"got a {type(o).__name__}, not an array"
    if o.shape != want:
        return f"got shape {o.shape}"
    if o.dtype != np.float64:
        return f"got dtype {o.dtype} (shape {o.shape} is right)"
    if not o.flags.c_contiguous:
        return f"got an array that is not C-contiguous (shape {o.shape} is right; a " \
               f"transposed or strided view)"
    if not o.flags.writeable:
        return f"got a read-only array (shape {o.shape} is right)"
    return ""
