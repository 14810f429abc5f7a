"""Direct and batched calls of a model's compiled C from Python, on numpy memory.

A :class:`~forcectrl.model.loader.RobotModel` method such as ``m.rnea(q, qd, qdd)`` calls the
generated C symbol through ctypes, with no CasADi matrix on the way: a small C helper
(:data:`HELPER_C`, compiled into the model's library) runs a function over N samples,
checks every input for non-finite entries first, and writes each output densely in
numpy's row-major order (scattering the structural non-zeros of a sparse output). One
call of the helper serves a single evaluation (N = 1) and a whole trajectory: the loop
over the samples runs in C.

* **Single calls** use work arrays and input/output buffers preallocated per thread
  (``threading.local``): calls from several threads never share mutable memory.
* **Batched calls** take arrays with leading batch dimensions, broadcast as numpy does
  (one ``q`` with N ``qd``); ``workers`` > 1 splits the samples over threads (the GIL is
  released in the C call). Every sample is computed by the same code as a single call,
  so the results are identical, bit for bit, whatever the batch or the workers.

Without a compiler the model has no library, and its methods fall back to the serialized
CasADi functions (:mod:`forcectrl.model.loader`).
"""

from __future__ import annotations

import ctypes
import itertools
import math
import operator
import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Literal

import casadi as ca
import numpy as np

from forcectrl.model.arguments import Arguments, out_shape
from forcectrl.model.lanes import LANES, LANES_C, lanes_symbol

__all__ = ["AUTO_SAMPLES", "EXT_C", "HELPER_C", "MAX_IO", "MAX_WORKERS", "FunctionCaller",
           "ModelCalls", "Workers", "auto_workers", "extension", "out_shape"]

#: a batch's threads: a whole number >= 1, or ``"auto"`` (:func:`auto_workers`)
Workers = int | Literal["auto"]

#: most inputs or outputs of a function the helper calls
MAX_IO = 16
#: most threads a batched call uses, whatever ``workers`` asks (one per sample at most)
MAX_WORKERS = 64

#: the C helper compiled beside the generated functions (one translation unit): the
#: batch loops and the lanes kernels' helpers (``csrc/fc_batch.c``)
HELPER_C = LANES_C + (Path(__file__).resolve().parent / "csrc" / "fc_batch.c").read_text(
    encoding="utf-8")

_DP = ctypes.POINTER(ctypes.c_double)
_LLP = ctypes.POINTER(ctypes.c_longlong)


def _lanes_ok(dll: ctypes.CDLL) -> bool:
    """Whether this CPU runs the library's lanes kernels (x86-64: AVX2)."""
    ok = getattr(dll, "fc_lanes_ok", None)
    if ok is None:
        return False
    ok.restype = ctypes.c_int
    return bool(ok())


class _Plan(ctypes.Structure):
    _fields_ = [("f", ctypes.c_void_p), ("n_in", ctypes.c_longlong),
                ("n_out", ctypes.c_longlong),
                ("arg", ctypes.c_void_p * MAX_IO), ("in_size", ctypes.c_longlong * MAX_IO),
                ("in_stride", ctypes.c_longlong * MAX_IO), ("res", ctypes.c_void_p * MAX_IO),
                ("nnz", ctypes.c_longlong * MAX_IO), ("numel", ctypes.c_longlong * MAX_IO),
                ("dst", ctypes.c_void_p * MAX_IO), ("iw", ctypes.c_void_p),
                ("w", ctypes.c_void_p), ("nz", ctypes.c_void_p),
                ("bad_arg", ctypes.c_longlong), ("lanes", ctypes.c_void_p),
                ("lanebuf", ctypes.c_void_p)]


class _Thread:
    """One thread's plan of a single call, with the buffers it points at."""

    def __init__(self, caller: FunctionCaller) -> None:
        self.inbuf = np.zeros(max(sum(caller.in_sizes), 1))
        """Every input of the call, one after the other."""
        edges = np.cumsum([0, *caller.in_sizes])
        self.ins = [self.inbuf[a:b] for a, b in itertools.pairwise(edges)]
        self.outs = [np.zeros(shape) for shape in caller.out_shapes]
        self.plan, self.keep = caller.plan(self.ins, [0] * len(self.ins), self.outs)
        self.address = ctypes.addressof(self.plan)


class FunctionCaller:
    """One generated function of a compiled model library, called on numpy memory.

    Parameters
    ----------
    dll : ctypes.CDLL
        The model's library, with the helper's ``fc_run``.
    symbol : str
        The function's C symbol (``puma560_rnea``).
    fn : casadi.Function
        The same function (its input sizes and output sparsity).
    transposed : sequence of bool, optional
        Per output: give it as the transpose of CasADi's (rows, cols).
    """

    def __init__(self, dll: ctypes.CDLL, symbol: str, fn: ca.Function,
                 transposed: Sequence[bool] = ()) -> None:
        if fn.n_in() > MAX_IO or fn.n_out() > MAX_IO:
            raise ValueError(f"{symbol}: more than {MAX_IO} inputs or outputs")
        self.symbol = symbol
        self._f = ctypes.cast(getattr(dll, symbol), ctypes.c_void_p).value
        kernel = getattr(dll, lanes_symbol(symbol), None) if _lanes_ok(dll) else None
        self._lanes = None if kernel is None else ctypes.cast(kernel, ctypes.c_void_p).value
        """The lanes kernel (:mod:`forcectrl.model.lanes`) of a batch, or None."""
        self.run = dll.fc_run
        """The helper ``fc_run(plan, n)``."""
        self.check = dll.fc_check
        """The helper ``fc_check(plan, n)``: every input finite, before anything is written."""
        for helper in (self.run, self.check):
            helper.argtypes = [ctypes.c_void_p, ctypes.c_longlong]
            helper.restype = ctypes.c_longlong
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work = getattr(dll, symbol + "_work")
        work.argtypes = [_LLP] * 4
        if work(*(ctypes.byref(x) for x in sizes)) != 0:
            raise RuntimeError(f"{symbol}_work failed")
        self._sz_iw, self._sz_w = sizes[2].value, sizes[3].value
        self.in_names = [fn.name_in(i) for i in range(fn.n_in())]
        self.in_sizes = [int(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.in_shapes = [(k,) for k in self.in_sizes]
        """The shape of each input of a single call."""
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"{symbol}: input {self.in_names[i]} is not dense")
        self.out_names = [fn.name_out(j) for j in range(fn.n_out())]
        self.out_shapes: list[tuple[int, ...]] = []
        self._dst: list[np.ndarray | None] = []
        self._nnz: list[int] = []
        flips = list(transposed) + [False] * (fn.n_out() - len(transposed))
        for j in range(fn.n_out()):
            sp = fn.sparsity_out(j)
            rows, cols = sp.size1(), sp.size2()
            r, c = np.array(sp.get_triplet()[0], dtype=np.int64), \
                np.array(sp.get_triplet()[1], dtype=np.int64)
            if flips[j]:
                self.out_shapes.append((cols, rows))
                dst = c * rows + r
            else:
                self.out_shapes.append((rows,) if cols == 1 else (rows, cols))
                dst = r * cols + c
            dense_column = cols == 1 and sp.is_dense() and not flips[j]
            # at least one element: the helper takes a NULL map for "dense", never an empty one
            room = np.zeros(max(dst.size, 1), dtype=np.int64)
            room[:dst.size] = dst
            self._dst.append(None if dense_column else room)
            self._nnz.append(int(sp.nnz()))
        self._local = threading.local()

    def plan(self, ins: Sequence[np.ndarray], strides: Sequence[int],
             outs: Sequence[np.ndarray], lanes: bool = False) -> tuple[_Plan, list[Any]]:
        """A plan over the given memory (sample 0 of each input and output) with its own
        work arrays; returns it and the arrays it points at (keep them alive). ``lanes``:
        a batch's, through the lanes kernel where the function has one."""
        p = _Plan()
        p.f = self._f
        p.n_in, p.n_out = len(ins), len(outs)
        iw = np.zeros(max(self._sz_iw, 1), dtype=np.int64)
        w = np.zeros(max(self._sz_w, 1))
        nz = np.zeros(max(sum(self._nnz), 1))
        keep: list[Any] = [iw, w, nz, *ins, *outs]
        for i, (a, stride) in enumerate(zip(ins, strides, strict=True)):
            p.arg[i] = a.ctypes.data
            p.in_size[i] = self.in_sizes[i]
            p.in_stride[i] = stride
        for j, o in enumerate(outs):
            p.res[j] = o.ctypes.data
            p.nnz[j] = self._nnz[j]
            p.numel[j] = int(np.prod(self.out_shapes[j]))
            dst = self._dst[j]
            p.dst[j] = None if dst is None else dst.ctypes.data
        p.iw, p.w, p.nz = iw.ctypes.data, w.ctypes.data, nz.ctypes.data
        if lanes and self._lanes is not None:
            buf = np.zeros(LANES * (sum(self.in_sizes) + sum(self._nnz)))
            p.lanes, p.lanebuf = self._lanes, buf.ctypes.data
            keep.append(buf)
        return p, keep

    def extension_caller(self, ext: Any, what: str) -> Any:
        """The same function as an ``ext.Caller`` of :data:`EXT_C`."""
        dsts = tuple(None if d is None else d[:k].tobytes()
                     for d, k in zip(self._dst, self._nnz, strict=True))
        errors = tuple(f"{what}: {name} has a non-finite entry" for name in self.in_names)
        return ext.Caller(self._f, tuple(self.in_sizes), tuple(self.out_shapes), dsts,
                          self._sz_iw, self._sz_w, errors,
                          f"{what}: the generated function reported an error")

    def state(self) -> _Thread:
        """This thread's plan and buffers of a single call (made on first use)."""
        try:
            return self._local.state
        except AttributeError:
            self._local.state = _Thread(self)
            return self._local.state

    def failure(self, rc: int, p: _Plan, what: str, sample: int | None) -> ValueError:
        """The error of a helper's return code ``rc`` for plan ``p``."""
        if rc < 0:
            return ValueError(f"{what}: the generated function reported an error")
        at = "" if sample is None else f" at sample {sample}"
        return ValueError(f"{what}: {self.in_names[p.bad_arg]} has a non-finite entry{at}")

    def single(self, args: Sequence[np.ndarray], what: str) -> list[np.ndarray]:
        """One evaluation: ``args`` are float arrays of the input sizes (checked by the
        caller); returns new output arrays."""
        st = self.state()
        np.concatenate(args, out=st.inbuf)
        rc = self.run(st.address, 1)
        if rc:
            raise self.failure(rc, st.plan, what, None)
        return [o.copy() for o in st.outs]

    def batch(self, args: Sequence[np.ndarray], batched: Sequence[bool], count: int,
              what: str, workers: Workers = 1,
              out: Sequence[np.ndarray] | None = None) -> list[np.ndarray]:
        """``count`` evaluations. ``args[i]`` is (count, size) where ``batched[i]`` (float64,
        each sample contiguous, any whole-element step from one sample to the next, 0 for a
        broadcast one), else one sample (size,) used for all; returns (count, *shape)
        outputs, or fills ``out`` (C-contiguous float arrays of those shapes). Every input
        is checked to be finite; a given ``out`` is written only when every sample is."""
        strides = [a.strides[0] // 8 if b else 0 for a, b in zip(args, batched, strict=True)]
        if out is not None:  # a given out is left as it was by a refused batch
            p, keep = self.plan(args, strides, [np.empty((1, *s)) for s in self.out_shapes])
            rc = self.check(ctypes.addressof(p), count)
            del keep
            if rc:
                raise self.failure(rc, p, what, rc - 1)
        outs = list(out) if out is not None else [np.empty((count, *s))
                                                  for s in self.out_shapes]
        workers = (auto_workers(count) if isinstance(workers, str)
                   else max(1, min(int(workers), count, MAX_WORKERS)))
        edges = [count * k // workers for k in range(workers + 1)]

        def part(k: int) -> tuple[int, _Plan, int]:
            lo, hi = edges[k], edges[k + 1]
            ins = [a[lo:] if b else a for a, b in zip(args, batched, strict=True)]
            p, keep = self.plan(ins, strides, [o[lo:] for o in outs], lanes=True)
            rc = self.run(ctypes.addressof(p), hi - lo)
            del keep
            return rc, p, lo

        if workers == 1:
            results = [part(0)]
        else:
            with ThreadPoolExecutor(workers) as pool:
                results = list(pool.map(part, range(workers)))
        for rc, p, lo in results:
            if rc:
                raise self.failure(rc, p, what, lo + rc - 1 if rc > 0 else None)
        return outs


class ModelCalls:
    """The calls behind a model's methods: the arguments checked and broadcast by
    :class:`~forcectrl.model.arguments.Arguments`, then the evaluation through the
    extension (a single call), :class:`FunctionCaller` on the compiled library (a batch,
    ``workers``), or the serialized CasADi functions when there is none.

    Parameters
    ----------
    robot : str
        The model's name (for messages).
    functions : dict
        The CasADi Functions by short name (sizes, names, the fallback).
    evaluators : dict
        What evaluates each function without the library (externals or the serialized).
    dll : ctypes.CDLL or None
        The compiled library with the helper, or None.
    symbols : dict
        Short name -> C symbol.
    transposed : dict
        Short name -> per output, whether it is given transposed.
    """

    def __init__(self, robot: str, functions: dict[str, ca.Function],
                 evaluators: dict[str, ca.Function], dll: ctypes.CDLL | None,
                 symbols: dict[str, str], transposed: dict[str, Sequence[bool]]) -> None:
        self.robot, self.functions, self.evaluators = robot, functions, evaluators
        self.dll, self.symbols, self.transposed = dll, symbols, transposed
        self.args = Arguments(robot, functions, transposed)
        """The checks of the arguments and of ``out`` (:mod:`forcectrl.model.arguments`)."""
        self._callers: dict[str, FunctionCaller] = {}
        self._ext: dict[str, Any] = {}
        self._lock = threading.Lock()

    def meta(self, name: str) -> tuple[tuple[int, ...], tuple[str, ...], list[tuple[int, ...]]]:
        """Input sizes, input names and output shapes (one sample) of ``name``."""
        return self.args.meta(name)

    def shapes(self, name: str) -> list[tuple[int, ...]]:
        """Output shapes of one sample of ``name``."""
        return self.args.shapes(name)

    @property
    def direct(self) -> bool:
        """Whether calls go straight to the compiled C."""
        return self.dll is not None

    def caller(self, name: str) -> FunctionCaller | None:
        """The direct caller of ``name`` (None without a library)."""
        c = self._callers.get(name)
        if c is None and self.dll is not None:
            with self._lock:
                c = self._callers.get(name)
                if c is None:
                    c = FunctionCaller(self.dll, self.symbols[name], self.functions[name],
                                       self.transposed.get(name, ()))
                    self._callers[name] = c
        return c

    def call1(self, name: str, args: Sequence[Any], out: Any = None,
              workers: Workers = "auto") -> np.ndarray:
        """:meth:`call` of a one-output function: the output. A single call of 1-D float64
        arrays goes straight through the extension (:data:`EXT_C`)."""
        if out is None and ((type(workers) is str and workers == "auto")
                                or (type(workers) is int and workers == 1)):
            r = self._extension(name, args)
            if r is not NotImplemented:
                return r
        return self.call(name, args, out, workers)[0]

    def _extension(self, name: str, args: Sequence[Any]) -> Any:
        """The extension's result for ``args``, or ``NotImplemented`` (no extension, or
        arguments it does not take)."""
        f = self._ext.get(name)
        if f is None:
            f = self._extension_caller(name)
        return NotImplemented if f is False else f(*args)

    def _extension_caller(self, name: str) -> Any:
        """The extension's caller of ``name``, or False (no library or no extension)."""
        ext = extension() if self.dll is not None else None
        caller = self.caller(name) if ext is not None else None
        f = caller.extension_caller(ext, f"{self.robot}.{name}") if caller else False
        self._ext[name] = f
        return f

    def call(self, name: str, args: Sequence[Any], out: Any = None,
             workers: Workers = "auto") -> list[np.ndarray]:
        """Evaluate ``name`` on ``args`` (single or batched): its outputs as arrays."""
        if (out is None and ((type(workers) is str and workers == "auto")
                                or (type(workers) is int and workers == 1))
                and self.dll is not None):
            r = self._extension(name, args)
            if r is not NotImplemented:
                return list(r) if isinstance(r, tuple) else [r]
            res = self._quick(name, args)
            if res is not None:
                return res
        what = f"{self.robot}.{name}"
        workers = _workers(what, workers)
        arrs, batched, shape = self.args.inputs(name, args)
        caller = self.caller(name)
        if not shape and caller is not None:
            res = caller.single(arrs, what)
        else:
            count = math.prod(shape) if shape else 1
            outs = self.args.out_arrays(name, shape, out)
            if count == 0:
                return outs
            if out is not None:  # an input sharing memory with out is read before written
                arrs = [a.copy() if any(np.may_share_memory(a, o) for o in outs) else a
                        for a in arrs]
            flat = [o.reshape(count, *o.shape[len(shape):]) for o in outs]
            if caller is not None:
                caller.batch(arrs, batched, count, what, workers, flat)
            else:
                self._fallback(name, arrs, batched, count, flat, what)
            return outs
        if out is None:
            return res
        return self.args.fill(name, res, out)

    def _quick(self, name: str, args: Sequence[Any]) -> list[np.ndarray] | None:
        """A single call of 1-D float arrays of the right lengths, straight into the
        thread's buffers (None: anything else, for :meth:`call`'s general path)."""
        caller = self._callers.get(name) or self.caller(name)
        if len(args) != len(caller.in_shapes):
            return None
        for a, shape in zip(args, caller.in_shapes):  # noqa: B905 (lengths equal)
            if type(a) is not np.ndarray or a.shape != shape or a.dtype != np.float64:
                return None
        st = caller.state()
        np.concatenate(args, out=st.inbuf)
        rc = caller.run(st.address, 1)
        if rc:
            raise caller.failure(rc, st.plan, f"{self.robot}.{name}", None)
        return [o.copy() for o in st.outs]

    def _fallback(self, name: str, arrs: list[np.ndarray], batched: list[bool], count: int,
                  outs: list[np.ndarray], what: str) -> None:
        """The samples one by one through the serialized (or external) CasADi function."""
        f = self.evaluators[name]
        fn = self.functions[name]
        flips = list(self.transposed.get(name, ())) + [False] * fn.n_out()
        bad = [(int(np.argmax(~ok)), i) for i, (a, b) in enumerate(zip(arrs, batched,
                                                                         strict=True))
               for ok in [np.isfinite(a).all(axis=-1) if b else np.isfinite(a).all(keepdims=True)]
               if not ok.all()]
        if bad:  # every sample checked before anything is written
            s, i = min(bad)
            at = "" if not any(batched) else f" at sample {s if batched[i] else 0}"
            raise ValueError(f"{what}: {fn.name_in(i)} has a non-finite entry{at}")
        for s in range(count):
            vals = [a[s] if b else a for a, b in zip(arrs, batched, strict=True)]
            res = f(*vals)
            res = res if isinstance(res, (list, tuple)) else [res]
            for j, r in enumerate(res):
                dense = np.asarray(ca.DM(r).full())
                outs[j][s] = (dense.T if flips[j] else dense).reshape(outs[j].shape[1:])


def _workers(what: str, workers: Any) -> int | str:
    """``workers`` as an int >= 1 (any integer type: numpy's too; never a bool or a float),
    or ``"auto"`` (:func:`auto_workers`, resolved once the batch's size is known)."""
    if isinstance(workers, str) and workers == "auto":
        return "auto"
    try:
        k = operator.index(workers) if not isinstance(workers, bool) else None
    except TypeError:
        k = None
    if k is None or k < 1:
        raise ValueError(f"{what}: workers must be a whole number >= 1 or 'auto', got "
                         f"{workers!r}")
    return k


#: samples per thread below which ``workers="auto"`` adds no thread (a thread's start and
#: join cost about what a few hundred samples do)
AUTO_SAMPLES = 8192


def auto_workers(count: int) -> int:
    """Threads of a ``workers="auto"`` batch of ``count`` samples: the cores this process
    may run on that the rest of the machine leaves free (the last minute's load average,
    this call's own thread excepted), at most one per :data:`AUTO_SAMPLES` samples and
    :data:`MAX_WORKERS`; at least 1."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        busy = max(0, round(os.getloadavg()[0]) - 1)
    except OSError:
        busy = 0
    return max(1, min(cores - busy, count // AUTO_SAMPLES, MAX_WORKERS))


#: the Python extension behind the single calls: a callable per generated function that
#: takes numpy arrays straight from the call (no copy, no Python-level work), refuses a
#: non-finite entry, and returns new arrays (``NotImplemented`` for anything but 1-D
#: float64 arrays of the right lengths: the caller then takes its general path)
EXT_C = (Path(__file__).resolve().parent / "csrc" / "fc_ext.c").read_text(encoding="utf-8")

_EXT: list[Any] = []
_EXT_LOCK = threading.Lock()


def extension() -> Any:
    """The compiled extension module (built once into the cache), or None where it cannot
    be built: no C compiler, no Python headers, an unwritable cache. The calls then go
    through ctypes (same numbers, more overhead per call)."""
    if _EXT:
        return _EXT[0]
    with _EXT_LOCK:
        if not _EXT:
            _EXT.append(_build_extension())
    return _EXT[0]


def _build_extension() -> Any:
    import hashlib
    import importlib.machinery
    import importlib.util
    import sys
    import sysconfig
    from pathlib import Path

    from forcectrl.model.cache import (
        CacheError,
        CompileError,
        compile_shared,
        compiler,
        load_library,
    )

    include = Path(sysconfig.get_paths()["include"])
    cc = compiler()
    if cc is None or not (include / "Python.h").is_file():
        return None
    flags = ["-O2", "-fPIC", "-shared", "-std=c99", f"-I{include}", f"-I{np.get_include()}"]
    key = hashlib.sha256(json_text([EXT_C, flags, cc, sys.version, np.__version__]).encode())

    def build(work: Path) -> Path:
        src = work / "fcfast.c"
        src.write_text(EXT_C)
        return compile_shared(src, work / "fcfast.so", [flags])

    def load(lib: Path) -> Any:
        loader = importlib.machinery.ExtensionFileLoader("_fcfast", str(lib))
        spec = importlib.util.spec_from_file_location("_fcfast", str(lib), loader=loader)
        if spec is None:
            raise ImportError(f"{lib}: not an extension module")
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
        return mod

    try:
        return load_library("ext", "fcfast", key.hexdigest(), build, [], load)[1]
    except (CacheError, CompileError, ImportError, OSError):
        return None


def json_text(value: Any) -> str:
    """Canonical JSON of ``value`` (for cache keys)."""
    import json

    return json.dumps(value, sort_keys=True)
