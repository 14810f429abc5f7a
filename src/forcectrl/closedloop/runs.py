"""Compiled runs: the closed-loop sample (:func:`forcectrl.closedloop.sample.closed_loop_step`)
accumulated over :data:`CHUNK` samples (``mapaccum``), compiled to C and kept in the
per-user cache (:mod:`forcectrl.model.cache`) by what its code depends on
(:func:`run_structure`), and called through ctypes on numpy memory.
"""

from __future__ import annotations

import contextlib
import contextvars
import ctypes
import hashlib
import json
import os
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import casadi as ca
import numpy as np

from forcectrl.closedloop.sample import closed_loop_step
from forcectrl.closedloop.scenario import Scenario
from forcectrl.closedloop.stiffness import plant_integrator
from forcectrl.io.errors import InputError
from forcectrl.model.cache import (
    CacheError,
    CacheWarning,
    CompileError,
    cache_root,
    compile_shared,
    compiler,
    load_library,
)
from forcectrl.model.loader import RobotModel

__all__ = ["CHUNK", "CompiledRun", "SimulationError", "VMRun", "compiled_run", "run_structure",
           "run_structure_digest"]


#: flags for the closed-loop library, tried in order. The library is a local cache, so it
#: may use this CPU's instruction set (FMA contraction included) and multiply by one
#: reciprocal where the LDL^T solves divide by the same pivot (-freciprocal-math, 2-3% of a
#: 6-joint run): the compiled run then differs from CasADi's virtual machine by rounding
#: only, ~1e-12 in q and f.
_RUN_CFLAGS = (["-O3", "-march=native", "-freciprocal-math", "-fPIC", "-shared"],
               ["-O2", "-fPIC", "-shared"])



class SimulationError(InputError, RuntimeError):
    """A run that cannot go on: singular Jacobian or a diverging (non-finite) state."""

    def __init__(self, message: str, kind: str = "diverged") -> None:
        super().__init__(message)
        self.kind = kind
        """``singular`` (cond(J) over the bound) or ``diverged``."""



def _compiled_run(make_step: Callable[[], ca.Function], steps: int, key: str
                  ) -> CompiledRun | VMRun:
    """``mapaccum`` of the step over all samples, compiled to C and cached by ``key``.

    The step and the accumulated graph are built only when the disk cache has no library
    for ``key``. Falls back to CasADi's virtual machine, with a warning, without a C
    compiler or a writable cache (:mod:`forcectrl.model.cache`).
    """
    def make_run() -> ca.Function:
        step = make_step()
        acc = step.mapaccum("run", steps, [0], [0])
        s0 = ca.MX.sym("s0", step.size1_in(0))
        prm = ca.MX.sym("params", step.size1_in(1), steps)
        return ca.Function("closed_loop_run", [s0, prm], acc(s0, prm), ["s0", "params"],
                           ["s", "log"])

    if compiler() is None:
        return VMRun(make_run())

    def build(work: Path) -> Path:
        tell = _ON_BUILD.get()
        if tell is not None:
            tell()
        cg = ca.CodeGenerator("run.c", {"casadi_int": "long long int"})
        cg.add(make_run())
        cg.generate(str(work) + os.sep)
        return compile_shared(work / "run.c", work / "run.so", _RUN_CFLAGS)

    try:
        lib, funcs = load_library("runs", "run", key, build, ["closed_loop_run"])
    except (CacheError, CompileError) as exc:
        warnings.warn(f"the closed loop runs in CasADi's virtual machine: {str(exc)[-2000:]}",
                      CacheWarning, stacklevel=3)
        return VMRun(make_run())
    return CompiledRun(lib, funcs["closed_loop_run"])


#: called (no arguments) when a compiled run is about to be generated and compiled, the
#: disk cache having none (a sweep's progress bar says so: :func:`announcing_builds`)
_ON_BUILD: contextvars.ContextVar[Callable[[], None] | None] = contextvars.ContextVar(
    "forcectrl_on_build", default=None)


@contextlib.contextmanager
def announcing_builds(tell: Callable[[], None]) -> Iterator[None]:
    """Within the block, ``tell()`` is called before a compiled run is built (generated
    and compiled because neither this process nor the disk cache holds it)."""
    token = _ON_BUILD.set(tell)
    try:
        yield
    finally:
        _ON_BUILD.reset(token)


class VMRun:
    """A run in CasADi's virtual machine with the call interface of :class:`CompiledRun`."""

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        """The run as a CasADi Function."""

    def __call__(self, s0: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Final-state history (steps x ns) and log (steps x nlog) from s0 and the
        per-sample parameter columns P (np x steps)."""
        s, log = self.fn(s0, P)
        return np.asarray(s).T, np.asarray(log).T


class CompiledRun:
    """The compiled run called through ctypes on numpy memory.

    No CasADi matrix is built for the inputs or the outputs (converting a 10,000-sample log
    to numpy costs as much as half the run), and the GIL is released during the call, so
    runs on several threads use several cores.
    """

    def __init__(self, lib: Path, fn: ca.Function, symbol: str = "closed_loop_run") -> None:
        self.fn = fn  # keeps CasADi's handle on the library open
        """The same run as a CasADi Function (``casadi.external``)."""
        self._dll = ctypes.CDLL(str(lib))
        self._f = getattr(self._dll, symbol)
        dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_longlong)
        self._f.argtypes = [ctypes.POINTER(dp), ctypes.POINTER(dp), ip, dp, ctypes.c_int]
        self._f.restype = ctypes.c_int
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work = getattr(self._dll, symbol + "_work")
        work.argtypes = [ip] * 4
        if work(*(ctypes.byref(x) for x in sizes)) != 0:
            raise CompileError(f"{lib}: {symbol}_work failed")
        self._sz = [x.value for x in sizes]
        self.ns, self.nprm, self.steps = fn.size1_in(0), fn.size1_in(1), fn.size2_in(1)
        self.nlog = fn.size1_out(1)

    def __call__(self, s0: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Final-state history (steps x ns) and log (steps x nlog) from s0 and the
        per-sample parameter columns P (np x steps)."""
        s0 = np.ascontiguousarray(s0, dtype=float).ravel()
        P = np.asfortranarray(P, dtype=float)
        if s0.size != self.ns or P.shape != (self.nprm, self.steps):
            raise ValueError(f"expected s0 of {self.ns} and params {self.nprm} x {self.steps}, "
                             f"got {s0.size} and {P.shape}")
        S = np.empty((self.steps, self.ns))  # column-major ns x steps
        L = np.empty((self.steps, self.nlog))
        dp = ctypes.POINTER(ctypes.c_double)
        sz_arg, sz_res, sz_iw, sz_w = self._sz
        arg = (dp * max(sz_arg, 2))(s0.ctypes.data_as(dp), P.ctypes.data_as(dp))
        res = (dp * max(sz_res, 2))(S.ctypes.data_as(dp), L.ctypes.data_as(dp))
        iw = (ctypes.c_longlong * max(sz_iw, 1))()
        w = np.empty(max(sz_w, 1))
        if self._f(arg, res, iw, w.ctypes.data_as(dp), 0) != 0:
            raise SimulationError("the compiled run reported an evaluation error")
        return S, L


#: the forcectrl modules (paths in the package, no suffix) whose code is in a compiled run
#: (the modules that build its expression; tests/model/test_compiled_cache.py traces the
#: build and checks the list)
_RUN_SOURCES = ("closedloop/sample", "closedloop/controller", "closedloop/dynamics",
                "closedloop/environment",
                "closedloop/integrators", "closedloop/plant", "closedloop/references",
                "closedloop/runs", "closedloop/settings", "closedloop/stiffness",
                "closedloop/surface", "closedloop/layout",
                "model/parameters",  # the adaptation's metric constants (pseudo_inertia)
                "symbolic/forcelaw", "symbolic/layout", "symbolic/linalg",
                "symbolic/orientation")
_SOURCES_DIGEST: list[str] = []


def _sources_digest() -> str:
    if not _SOURCES_DIGEST:
        here = Path(__file__).resolve().parents[1]  # forcectrl/
        h = hashlib.sha256()
        for name in _RUN_SOURCES:
            h.update((here / f"{name}.py").read_bytes())
        _SOURCES_DIGEST.append(h.hexdigest())
    return _SOURCES_DIGEST[0]


_MANIFEST_DIGESTS: dict[int, tuple[RobotModel, str]] = {}
#: samples per call of a compiled run: one compiled chunk serves every duration, long runs
#: are checked and reported as they go and stay in bounded memory
CHUNK = 1000


def run_structure(model: RobotModel, sc: Scenario) -> tuple:
    """What the code of a compiled run depends on: the model (its manifest, which hashes
    every generated file), the force law, the tooth timing, Ts, substeps and the plant's
    integrator, the chunk length, the task orientation, where the force loop acts, whether
    the contact has friction, which joints have stops and the adaptation's law and
    adapted set (:meth:`~forcectrl.closedloop.dynamics.DynamicsSettings.structure`).
    Everything else (gains, stiffness, plane, friction coefficient, start, tooth peak,
    threshold, segment, R_d, the normal and its estimator's gains, the stops' limits, the
    adaptation's gains) is a run-time value of the same compiled run."""
    f = sc.force
    manifest = run_structure_digest(model)
    ps = sc.plant
    plant = None if ps is None else (
        ps.force_delay, ps.position_delay,
        None if not ps.robot else run_structure_digest(sc.arm))
    return (manifest, sc.gains.law, f.teeth, f.rise, f.hold, f.fall, f.rest, sc.Ts,
            sc.substeps, plant_integrator(sc), CHUNK, sc.orientation, plant,
            sc.force_axes.mode, sc.environment.friction is not None,
            tuple(st.joint for st in sc.joint_stops),
            None if sc.dynamics is None else sc.dynamics.structure())


def run_structure_digest(model: RobotModel) -> str:
    """sha256 of a loaded model's manifest (remembered per model object)."""
    memo = _MANIFEST_DIGESTS.get(id(model))
    if memo is None or memo[0] is not model:
        digest = hashlib.sha256(json.dumps(model.manifest, sort_keys=True).encode()).hexdigest()
        memo = _MANIFEST_DIGESTS[id(model)] = (model, digest)
    return memo[1]


def _key(structure: tuple) -> str:
    """Disk-cache key of a compiled run: its structure, the code that builds it (the
    forcectrl modules of :data:`_RUN_SOURCES`), the compiler flags and the CasADi version."""
    h = hashlib.sha256(json.dumps([list(structure), _sources_digest(), _RUN_CFLAGS,
                                   ca.__version__]).encode())
    return h.hexdigest()[:20]


#: compiled runs of this process by :func:`run_structure` (a repeated simulate() with other
#: run-time values builds no graph and loads no library)
_RUNS: dict[tuple, CompiledRun | VMRun] = {}
_RUNS_LOCK = threading.Lock()


def compiled_run(model: RobotModel, sc: Scenario) -> CompiledRun | VMRun:
    """The compiled run of ``sc``: ``(s0, params) -> (s, log)`` over all samples, from this
    process's runs, the disk cache, or built and compiled now."""
    structure = run_structure(model, sc)
    here = (structure, str(cache_root()), compiler())  # a run comes from one cache
    run = _RUNS.get(here)
    if run is None:
        with _RUNS_LOCK:  # sweep threads needing the same new run build it once
            run = _RUNS.get(here)
            if run is None:
                run = _compiled_run(lambda: closed_loop_step(model, sc), CHUNK,
                                    _key(structure))
                if len(_RUNS) >= 32:
                    _RUNS.pop(next(iter(_RUNS)))
                _RUNS[here] = run
    return run


