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
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import casadi as ca
import numpy as np

from forcectrl.closedloop.layout import log_width
from forcectrl.closedloop.sample import closed_loop_step, initial_closed_loop_state, run_params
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
from forcectrl.model.lanes import LANES, LANES_C, lanes_kernel, lanes_symbol
from forcectrl.model.loader import RobotModel
from forcectrl.model.vcalls import MINMAX_C, VCALLS_C, inline_minmax, vector_calls

__all__ = ["CHUNK", "CompiledRun", "LanesRun", "SimulationError", "VMRun", "compiled_run",
           "has_compiled_run", "lanes_run", "run_structure", "run_structure_digest"]


#: the compiler flags of the closed-loop libraries. The library is a local cache, so it may
#: use this CPU's instruction set; nothing is contracted to FMA and no division becomes a
#: product by a reciprocal, so a run in a sweep's lanes (:class:`LanesRun`) and the single
#: run (:class:`CompiledRun`) give the same numbers bit for bit (with FMA contraction and
#: -freciprocal-math the two differed by ~1e-11 after 1000 samples, for 2-3% of a run's
#: time). The compiled run differs from CasADi's virtual machine by rounding only.
_NATIVE = ["-O3", "-march=native", "-ffp-contract=off", "-fPIC", "-shared"]
_BASELINE = ["-O2", "-ffp-contract=off", "-fPIC", "-shared"]
#: lets the compiler inline CasADi's helpers (``casadi_sq``, ``casadi_fmax``...: global
#: functions of a shared library, otherwise each a call through the PLT, 332 call sites in
#: the paper's run): 11-18 % off a sample, the same numbers bit for bit
_INLINE = ["-fno-semantic-interposition"]
#: with glibc's vector libm: sin, cos and tanh four arguments to a call (a single run's
#: joints, :mod:`forcectrl.model.vcalls`; a sweep's lanes); ``--no-undefined`` makes a libm
#: without those functions fail the build, which then takes the next flags
_LIBMVEC = ["-DFC_LIBMVEC", "-Wl,--no-undefined", "-lmvec"]
#: flags tried in order: this CPU with the vector libm, this CPU, the baseline (the helpers
#: inlined where the compiler takes the flag)
_RUN_CFLAGS = ([*_NATIVE, *_INLINE, *_LIBMVEC], [*_NATIVE, *_INLINE], _NATIVE, _BASELINE)
#: the same without the vector libm (the scalar libm's calls, one by one)
_SCALAR_CFLAGS = ([*_NATIVE, *_INLINE], _NATIVE, _BASELINE)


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
        (work / "run.c").write_text(inline_minmax(vector_calls(cg.dump())), encoding="utf-8")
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

    def buffers(self) -> None:
        """No memory to reuse (the virtual machine allocates its own)."""
        return None

    def __call__(self, s0: np.ndarray, P: np.ndarray, out: np.ndarray | None = None,
                 at: int = 0, buffers: None = None) -> tuple[np.ndarray, np.ndarray]:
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
        flavour = getattr(self._dll, "fc_vcalls_libmvec", None)
        if flavour is not None:
            flavour.restype = ctypes.c_int
        self.libmvec = flavour is not None and bool(flavour())
        """Whether the run calls sin, cos and tanh through glibc's vector libm, four joints
        to a call (:mod:`forcectrl.model.vcalls`), rather than the scalar libm."""

    def buffers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Memory for one call's state history, log and work (``buffers=`` of a call): a
        run of many chunks reuses it instead of touching fresh pages every chunk (the work
        alone is ~0.8 MB for the paper's arm)."""
        return (np.empty((self.steps, self.ns)), np.empty((self.steps, self.nlog)),
                np.empty(max(self._sz[3], 1)))

    def __call__(self, s0: np.ndarray, P: np.ndarray, out: np.ndarray | None = None,
                 at: int = 0, buffers: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Final-state history (steps x ns) and log (steps x nlog) from s0 and the
        per-sample parameter columns P (np x steps); with ``buffers`` (from
        :meth:`buffers`, not shared between threads) written into them, and s0 read before
        anything is written."""
        s0 = np.array(s0, dtype=float).ravel()  # a copy: s0 may be a row of the buffers
        P = np.asfortranarray(P, dtype=float)
        if s0.size != self.ns or P.shape != (self.nprm, self.steps):
            raise ValueError(f"expected s0 of {self.ns} and params {self.nprm} x {self.steps}, "
                             f"got {s0.size} and {P.shape}")
        S, L, w = buffers if buffers is not None else self.buffers()
        if not all(isinstance(b, np.ndarray) and b.dtype == float and b.flags.c_contiguous
                   and b.shape == want for b, want in zip(
                       (S, L, w), ((self.steps, self.ns), (self.steps, self.nlog),
                                   (max(self._sz[3], 1),)), strict=True)):
            raise ValueError("buffers must be the arrays CompiledRun.buffers() makes")
        dp = ctypes.POINTER(ctypes.c_double)
        sz_arg, sz_res, sz_iw = self._sz[:3]
        arg = (dp * max(sz_arg, 2))(s0.ctypes.data_as(dp), P.ctypes.data_as(dp))
        res = (dp * max(sz_res, 2))(S.ctypes.data_as(dp), L.ctypes.data_as(dp))
        iw = (ctypes.c_longlong * max(sz_iw, 1))()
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
                "model/vcalls",  # the rewrite of the run's C (vector libm calls)
                "symbolic/forcelaw", "symbolic/layout", "symbolic/linalg",
                "symbolic/orientation")
_SOURCES_DIGEST: list[str] = []


def _sources_digest() -> str:
    if not _SOURCES_DIGEST:
        here = Path(__file__).resolve().parents[1]  # forcectrl/
        h = hashlib.sha256()
        for name in _RUN_SOURCES:
            h.update((here / f"{name}.py").read_bytes())
        h.update((VCALLS_C + MINMAX_C).encode())  # the C put before the run's functions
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


def has_compiled_run(model: RobotModel, sc: Scenario) -> bool:
    """Whether this process holds the compiled run of ``sc`` (:func:`compiled_run` would
    build or load nothing)."""
    return (run_structure(model, sc), str(cache_root()), compiler()) in _RUNS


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




# ------------------------------------------------------------------ runs in lanes

#: the C loop of a lanes run (``model/csrc/fc_lanes_run.c``): LANES runs of one structure,
#: sample after sample, through the lanes kernel of the closed-loop step
_LANES_RUN_C = (Path(__file__).resolve().parents[1] / "model" / "csrc" / "fc_lanes_run.c"
                ).read_text(encoding="utf-8")


class LanesRun:
    """:data:`~forcectrl.model.lanes.LANES` runs of one compiled structure at once, each in
    a lane of the closed-loop step's lanes kernel, called through ctypes on numpy memory
    with the GIL released (the lanes of a sweep, :func:`forcectrl.simulate.run_lanes`).

    Each lane computes the arithmetic of the single run (:class:`CompiledRun`) in the same
    order; sin, cos and tanh go through glibc's vector libm where it links (four lanes a
    call, within 4 ulp of the scalar libm), else through the scalar libm, lane by lane. A
    lane equals its single run bit for bit where both call the same libm
    (:attr:`libmvec`, :attr:`CompiledRun.libmvec`), and to ~1e-13 relative where they do
    not. A lane that diverges computes non-finite numbers in its own lane only.
    """

    def __init__(self, lib: Path, ns: int, nprm: int, nlog: int, steps: int,
                 libmvec: bool = False) -> None:
        self.libmvec = libmvec
        """Whether the lanes call glibc's vector libm (four lanes to a call) rather than
        the scalar libm, lane by lane."""
        self._dll = ctypes.CDLL(str(lib))
        self._f = self._dll.fc_lanes_run
        dp = ctypes.POINTER(ctypes.c_double)
        self._f.argtypes = [dp, dp, ctypes.c_longlong, ctypes.c_longlong, dp, dp,
                            ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong]
        self._f.restype = ctypes.c_int
        self.ns, self.nprm, self.nlog, self.steps = ns, nprm, nlog, steps
        """State, parameter and log sizes of a sample; samples per call."""

    def __call__(self, s0: np.ndarray, P: np.ndarray, out: np.ndarray | None = None,
                 at: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Final states (LANES x ns) and logs (LANES x steps x nlog, each lane's a
        column-major array: its signals contiguous, as a single run's checks read them)
        from the start states ``s0`` (LANES x ns) and the parameters ``P``: LANES x np (the
        same every sample) or LANES x steps x np (a column per sample, the plant's
        noise). With ``out`` (LANES x nlog x total, C order) the logs are written into it
        at samples ``at`` ... ``at + steps - 1`` (each lane's ``out[l].T`` its whole log,
        nothing copied) and returned as views of it."""
        s0 = np.ascontiguousarray(s0, dtype=float)
        P = np.ascontiguousarray(P, dtype=float)
        per_sample = P.ndim == 3
        want = (LANES, self.steps, self.nprm) if per_sample else (LANES, self.nprm)
        if s0.shape != (LANES, self.ns) or P.shape != want:
            raise ValueError(f"expected s0 of {(LANES, self.ns)} and params {want}, got "
                             f"{s0.shape} and {P.shape}")
        S = np.empty((LANES, self.ns))
        L = np.empty((LANES, self.nlog, self.steps)) if out is None else out
        if (L.shape[:2] != (LANES, self.nlog) or not L.flags.c_contiguous or L.dtype != float
                or not 0 <= at <= L.shape[2] - self.steps):
            raise ValueError(f"out must be a C-ordered {(LANES, self.nlog)} x total array of "
                             f"float with room for {self.steps} samples at {at}")
        dp = ctypes.POINTER(ctypes.c_double)
        lane = self.steps * self.nprm if per_sample else self.nprm
        self._f(s0.ctypes.data_as(dp), P.ctypes.data_as(dp), lane,
                self.nprm if per_sample else 0, S.ctypes.data_as(dp), L.ctypes.data_as(dp),
                L.shape[2], at, self.steps)
        return S, L[:, :, at:at + self.steps].transpose(0, 2, 1)


def _lanes_step(step: ca.Function) -> ca.Function | None:
    """The closed-loop step with dense outputs (a lanes kernel writes every entry), or
    None when it is not one SX graph (many substeps: a kernel would not be straight-line
    code)."""
    if not step.is_a("SXFunction"):
        return None
    s, prm = step.sx_in()
    out = [ca.densify(x) for x in step(s, prm)]
    return ca.Function("closed_loop_step", [s, prm], out, ["s", "params"],
                       ["s_next", "log"], {"cse": True})


#: lanes runs of this process by :func:`run_structure` (None: the structure has no kernel)
_LANE_RUNS: dict[tuple, LanesRun | None] = {}


def lanes_run(model: RobotModel, sc: Scenario) -> LanesRun | None:
    """The lanes run of ``sc``'s structure: from this process, the disk cache, or built
    now; None without a C compiler or a usable cache, on a CPU without the lanes' vector
    instructions, or for a step that has no lanes kernel (the runs then go one by one)."""
    structure = run_structure(model, sc)
    here = (structure, str(cache_root()), compiler())
    if here in _LANE_RUNS:
        return _LANE_RUNS[here]
    with _RUNS_LOCK:
        if here not in _LANE_RUNS:
            _LANE_RUNS[here] = _build_lanes_run(model, sc, structure)
    return _LANE_RUNS[here]


def _build_lanes_run(model: RobotModel, sc: Scenario, structure: tuple) -> LanesRun | None:
    """:func:`lanes_run`'s build: the step's C, its lanes kernel and the loop over the
    samples, compiled as the single runs are (:data:`_RUN_CFLAGS`)."""
    if compiler() is None:
        return None
    made: dict[str, ca.Function | None] = {}

    def step() -> ca.Function | None:
        if "step" not in made:
            made["step"] = _lanes_step(closed_loop_step(model, sc))
        return made["step"]

    def build(work: Path) -> Path:
        fn = step()
        if fn is None:
            raise CompileError("the closed-loop step is not one SX graph")
        tell = _ON_BUILD.get()
        if tell is not None:
            tell()
        cg = ca.CodeGenerator("step.c", {"casadi_int": "long long int"})
        cg.add(fn)
        text = cg.dump()
        kernel = lanes_kernel(text, "closed_loop_step")
        if kernel is None:
            raise CompileError("the closed-loop step has a statement the lanes do not take")
        (work / "lanes.c").write_text(inline_minmax(
            text + LANES_C + kernel
            + f"#define FC_NS {fn.size1_in(0)}\n#define FC_NP {fn.size1_in(1)}\n"
            f"#define FC_NLOG {fn.size1_out(1)}\n"
            f"#define FC_LANES_STEP {lanes_symbol('closed_loop_step')}\n" + _LANES_RUN_C),
            encoding="utf-8")
        return compile_shared(work / "lanes.c", work / "lanes.so", _LANES_CFLAGS)

    def load(lib: Path) -> dict:
        dll = ctypes.CDLL(str(lib))
        ok = dll.fc_lanes_ok
        ok.restype = ctypes.c_int
        sizes = (ctypes.c_longlong * 3)()
        dll.fc_lanes_sizes(sizes)
        dll.fc_lanes_libmvec.restype = ctypes.c_int
        return {"ok": bool(ok()), "sizes": tuple(sizes),
                "libmvec": bool(dll.fc_lanes_libmvec())}

    key = hashlib.sha256((_key(structure) + _LANES_DIGEST).encode()).hexdigest()
    try:
        lib, got = load_library("runs", "lanes", key, build, ["fc_lanes_run"], loader=load)
    except (CacheError, CompileError):
        return None  # the runs go one by one, as without lanes
    ns = len(initial_closed_loop_state(sc))
    sizes = (ns, len(run_params(sc)), log_width(model.n, sc.dynamics is not None))
    if not got["ok"] or got["sizes"] != sizes:
        return None
    return LanesRun(lib, *sizes, CHUNK, libmvec=got["libmvec"])


#: flags of a lanes library, tried in order: the single runs' (:data:`_RUN_CFLAGS`), with
#: glibc's vector libm first (a lane then equals a single run on it bit for bit)
_LANES_CFLAGS = _RUN_CFLAGS

#: the code that turns the step into lanes (its kernel's rewriter and helpers, the flags):
#: in the key
_LANES_DIGEST = hashlib.sha256(
    LANES_C.encode() + _LANES_RUN_C.encode() + MINMAX_C.encode()
    + (Path(__file__).resolve().parents[1] / "model" / "lanes.py").read_bytes()
    + json.dumps(_LANES_CFLAGS).encode()).hexdigest()
