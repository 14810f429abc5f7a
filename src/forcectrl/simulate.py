"""Closed-loop simulation: controller at Ts over the integrated plant, with contact-triggered
teeth.

The whole sample — force sensing, the contact trigger, the references, the controller
(:mod:`forcectrl.controller`) and the plant's integration (:mod:`forcectrl.plant`,
:mod:`forcectrl.integrators`) — is one
CasADi function of a closed-loop state, composed from the generated model functions. A
run is that function accumulated over all samples (``mapaccum``): one call. The plain
Python loop over the same per-sample functions (``engine="loop"``) is kept as the
reference the compiled run is tested against.

Examples
--------
>>> import forcectrl
>>> r = forcectrl.simulate("paper_adaptive", duration=0.5)
>>> r.q.shape
(500, 3)
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from forcectrl.analysis import analyze, gain_warnings
from forcectrl.cache import (
    CacheError,
    CacheWarning,
    CompileError,
    cache_root,
    compile_shared,
    compiler,
    load_library,
)
from forcectrl.controller import (
    N_PARAMS,
    N_STATE,
    PARAMS,
    REFERENCE_PARAMS,
    initial_state,
    reference_controller_step,
)
from forcectrl.environment import contact_force
from forcectrl.integrators import cvodes_step, rk4_step, rosenbrock_step
from forcectrl.limits import limit_events, limit_warning
from forcectrl.model import RobotModel, load_model
from forcectrl.orientation import orientation_error
from forcectrl.plant import (
    mismatched_plant_dynamics,
    mismatched_plant_mechanics,
    plant_dynamics,
    plant_mechanics,
    spd_det,
)
from forcectrl.scenario import Scenario, load_scenario
from forcectrl.stiffness import plant_integrator, plant_warnings

__all__ = [
    "LOG_FIELDS",
    "CompiledRun",
    "GainWarning",
    "Result",
    "RunWarning",
    "SimulationError",
    "VMRun",
    "closed_loop_step",
    "compiled_run",
    "compute_metrics",
    "controller_params",
    "initial_controller_state",
    "log_fields",
    "run_scenario",
    "run_structure",
    "simulate",
]


def log_fields(n: int) -> tuple[tuple[str, int], ...]:
    """Logged signals per sample of an n-joint run and their sizes."""
    return (("t", 1), ("q", n), ("qd", n), ("p", 3), ("p_d", 3), ("f", 3), ("f_d", 3),
            ("u", n), ("theta_hat", 1), ("xi", 3), ("e_o", 3))


#: logged signals per sample and their sizes for a 3-joint arm (see :func:`log_fields`)
LOG_FIELDS = log_fields(3)
_N_PARAMS = N_PARAMS + len(REFERENCE_PARAMS) + 7  # gains and Ts, references, plane


#: flags for the closed-loop library, tried in order. The library is a local cache, so it
#: may use this CPU's instruction set (FMA contraction included) and multiply by one
#: reciprocal where the LDL^T solves divide by the same pivot (-freciprocal-math, 2-3% of a
#: 6-joint run): the compiled run then differs from CasADi's virtual machine by rounding
#: only, ~1e-12 in q and f.
_RUN_CFLAGS = (["-O3", "-march=native", "-freciprocal-math", "-fPIC", "-shared"],
               ["-O2", "-fPIC", "-shared"])


class GainWarning(UserWarning):
    """Gains outside the region the paper's theorems prove stable (the run still goes on)."""


class RunWarning(UserWarning):
    """A run that finished without doing what the scenario is for (no contact with the
    plane), or in which a joint left its position, velocity or effort limit."""


class SimulationError(RuntimeError):
    """A run that cannot go on: singular Jacobian or a diverging (non-finite) state."""

    def __init__(self, message: str, kind: str = "diverged") -> None:
        super().__init__(message)
        self.kind = kind
        """``singular`` (cond(J) over the bound) or ``diverged``."""


def controller_params(sc: Scenario) -> list[float]:
    """Run-time parameters of :func:`~forcectrl.controller.reference_controller_step`."""
    return [*sc.gains.vector(sc.Ts), sc.contact_threshold, *sc.force.peak,
            *sc.motion.vector(), *sc.R_d.ravel().tolist()]


def _params(sc: Scenario) -> list[float]:
    return controller_params(sc) + sc.environment.vector() + _plant_params(sc, len(sc.q0))


def _buffer_size(sc: Scenario, n: int) -> int:
    ps = sc.plant
    return 0 if ps is None else 3 * ps.force_delay + 2 * n * ps.position_delay


def closed_loop_step(model: RobotModel, sc: Scenario, integrator: str | None = None
                     ) -> ca.Function:
    """One sample of the closed loop as a CasADi function ``(s, params) -> (s_next, log)``.

    The state is ``s = [q, qd, controller state, t_contact, k]`` (``t_contact = -1`` before
    the trigger, ``k`` the sample index), followed, with a ``plant`` section, by the delay
    buffers of the force and joint readings (oldest first); ``log`` holds
    :func:`log_fields` at sample k (``f`` the true contact force, ``u`` the torque the plant
    received). The controller part is
    :func:`~forcectrl.controller.reference_controller_step`, the same function
    ``forcectrl export-c`` emits for a board; with a ``plant`` section the plant is
    :func:`~forcectrl.plant.mismatched_plant_dynamics` of ``plant.robot`` (or the model).
    The plant goes over the sample by ``integrator`` (:mod:`forcectrl.integrators`:
    ``rk4``, ``rosenbrock`` or the reference ``cvodes``; by default the scenario's,
    :func:`forcectrl.stiffness.plant_integrator`).
    """
    ps = sc.plant
    plant_model = load_model(ps.robot) if ps is not None and ps.robot else model
    sample = _sample_function(model, plant_model, sc)
    plant = _plant_step(plant_model, sc, integrator or plant_integrator(sc))
    sx = plant.is_a("SXFunction")  # a few substeps: one graph, shared subexpressions
    s, prm = sample.sx_in() if sx else sample.mx_in()
    out = sample(s, prm)
    z_next = plant(*out[:plant.n_in()])
    return ca.Function("closed_loop_step", [s, prm], [ca.vertcat(z_next, out[-2]), out[-1]],
                       ["s", "params"], ["s_next", "log"], {"cse": True} if sx else {})


def _plant_step(plant_model: RobotModel, sc: Scenario, integrator: str) -> ca.Function:
    """The plant over one sample: ``(z, u, env) -> z_next``, with ``pp`` after ``env``
    for a scenario with a ``plant`` section."""
    if integrator == "rosenbrock":
        mech = (plant_mechanics(plant_model) if sc.plant is None else
                mismatched_plant_mechanics(plant_model, plant_model.gravity))
        return rosenbrock_step(mech, sc.Ts, sc.substeps)
    dyn = (plant_dynamics(plant_model) if sc.plant is None else
           mismatched_plant_dynamics(plant_model, plant_model.gravity))
    if integrator == "rk4":
        return rk4_step(dyn, sc.Ts, sc.substeps)
    if integrator == "cvodes":
        return cvodes_step(dyn, sc.Ts)
    raise ValueError(f"integrator must be 'rk4', 'rosenbrock' or 'cvodes', got {integrator!r}")


def _sample_function(model: RobotModel, plant_model: RobotModel, sc: Scenario
                     ) -> ca.Function:
    """Everything of a sample but the plant's integration, one SX function:
    ``(s, params) -> (z, u_plant, env[, pp], rest_next, log)`` with ``rest_next`` the
    controller state and the delay buffers after the sample."""
    n = model.n
    ps = sc.plant
    nb = _buffer_size(sc, n)
    ns = 2 * n + N_STATE + 2 + nb
    s = ca.SX.sym("s", ns)
    prm = ca.SX.sym("params", _N_PARAMS + len(_plant_params(sc, n)))
    nc = _N_PARAMS - 7
    env = prm[nc:_N_PARAMS]
    z, sc_state = s[:2 * n], s[2 * n:2 * n + N_STATE + 2]
    q, qd = z[:n], z[n:]
    out = plant_model.functions["terms"](q=q, qd=qd)
    p = out["p"]
    f = contact_force(p, env[1:4], env[4:7], env[0])              # the true force, eq. (7)
    ctrl = reference_controller_step(model, sc.gains.law, sc.force,
                                     orientation=sc.orientation)
    if ps is None:
        u, sc_next, p_d, f_d = ctrl(q, qd, f, sc_state, prm[:nc])
        u_plant = u
        consts = [env]
        buffers = ca.SX(0, 1)
    else:
        extra = prm[_N_PARAMS:]
        pp, limit, noise = extra[:6], extra[6:6 + n], extra[6 + n:9 + n]
        f_now, y_now = f + noise, ca.vertcat(q, qd)
        buf = s[2 * n + N_STATE + 2:]
        fb, yb = buf[:3 * ps.force_delay], buf[3 * ps.force_delay:]
        f_seen = fb[:3] if ps.force_delay else f_now
        y_seen = yb[:2 * n] if ps.position_delay else y_now
        buffers = ca.vertcat(fb[3:], f_now if ps.force_delay else ca.SX(0, 1),
                             yb[2 * n:], y_now if ps.position_delay else ca.SX(0, 1))
        u, sc_next, p_d, f_d = ctrl(y_seen[:n], y_seen[n:], f_seen, sc_state, prm[:nc])
        u_plant = ca.fmin(ca.fmax(u, -limit), limit)              # saturation
        consts = [env, pp]
    xc = sc_state[:N_STATE]
    t = sc_state[N_STATE + 1] * prm[PARAMS.index("Ts")]
    R_d = ca.reshape(prm[nc - 9:nc], 3, 3).T
    e_o = orientation_error(R_d=R_d, R_e=out["R"])
    J = out["J"] if sc.m == 3 else out["Jg"]
    M = J @ J.T
    log = ca.vertcat(t, q, qd, p, p_d, f, f_d, u_plant, xc[9], xc[0:3], e_o,  # log_fields
                     ca.trace(M), spd_det(M))                                 # _AUX
    names = ["z", "u", "env", "pp"][:2 + len(consts)]
    return ca.Function("closed_loop_sample", [s, prm],
                       [z, u_plant, *consts, ca.vertcat(sc_next, buffers), log],
                       ["s", "params"], [*names, "rest_next", "log"], {"cse": True})


#: columns logged after :func:`log_fields` for the singularity check: trace and determinant
#: of J J^T (m x m), which bound cond(J)^2 <= trace^m / det
_AUX = 2


def initial_controller_state(sc: Scenario) -> list[float]:
    """State ``[x, t_contact = -1, k = 0]`` of the reference controller step at t = 0."""
    return [*initial_state(sc.gains), -1.0, 0.0]


def _initial(sc: Scenario) -> np.ndarray:
    """The closed-loop state at t = 0: at rest at q0, the delay buffers full of the start
    readings."""
    y0 = [*sc.q0, *([0.0] * len(sc.q0))]
    out = [*y0, *initial_controller_state(sc)]
    ps = sc.plant
    if ps is not None:
        model = load_model(ps.robot or sc.robot)
        env = sc.environment
        f0 = np.asarray(contact_force(model.fk(sc.q0), np.array(env.normal),
                                      np.array(env.rest_point), env.stiffness)).ravel()
        out += [*f0] * ps.force_delay + y0 * ps.position_delay
    return np.array(out, dtype=float)


def _noise(sc: Scenario) -> Callable[[int], np.ndarray] | None:
    """The force-sensor noise of a run, sample after sample: ``draw(k)`` gives the next k
    samples (k x 3), from a generator seeded by ``plant.seed`` (None without noise)."""
    ps = sc.plant
    if ps is None or ps.force_noise_std == 0:
        return None
    rng = np.random.default_rng(ps.seed)
    std = ps.force_noise_std
    return lambda k: std * rng.standard_normal((k, 3))


def _plant_params(sc: Scenario, n: int) -> list[float]:
    """Parameter rows after :data:`_N_PARAMS` of a run with a ``plant`` section: scales and
    payload (6), torque limits (n) and the force noise of the sample (3, filled per
    sample); none without the section."""
    return [] if sc.plant is None else [*sc.plant.vector(n), 0.0, 0.0, 0.0]


def _compiled_run(make_step: Callable[[], ca.Function], steps: int, key: str
                  ) -> CompiledRun | VMRun:
    """``mapaccum`` of the step over all samples, compiled to C and cached by ``key``.

    The step and the accumulated graph are built only when the disk cache has no library
    for ``key``. Falls back to CasADi's virtual machine, with a warning, without a C
    compiler or a writable cache (:mod:`forcectrl.cache`).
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


#: the forcectrl modules whose code is in a compiled run
_RUN_SOURCES = ("controller", "environment", "integrators", "orientation", "plant", "references",
                "simulate", "stiffness")
_SOURCES_DIGEST: list[str] = []


def _sources_digest() -> str:
    if not _SOURCES_DIGEST:
        here = Path(__file__).resolve().parent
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
    integrator, the chunk length and the task orientation. Everything
    else (gains, stiffness, plane, start, tooth peak, threshold, segment, R_d) is a run-time
    value of the same compiled run."""
    f = sc.force
    manifest = run_structure_digest(model)
    ps = sc.plant
    plant = None if ps is None else (
        ps.force_delay, ps.position_delay,
        None if not ps.robot else run_structure_digest(load_model(ps.robot)))
    return (manifest, sc.gains.law, f.teeth, f.rise, f.hold, f.fall, f.rest, sc.Ts,
            sc.substeps, plant_integrator(sc), CHUNK, sc.orientation, plant)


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


@dataclass
class Result:
    """A simulated run: arrays per sample, metrics and figures."""

    scenario: Scenario
    """The scenario that was run (with overrides applied)."""
    t: np.ndarray
    """Sample times (s), shape (N,)."""
    q: np.ndarray
    """Joint positions (N, n)."""
    qd: np.ndarray
    """Joint velocities (N, n)."""
    p: np.ndarray
    """Tool position (N, 3)."""
    p_d: np.ndarray
    """Desired position (N, 3)."""
    f: np.ndarray
    """Measured force on the environment (N, 3)."""
    f_d: np.ndarray
    """Desired force (N, 3)."""
    u: np.ndarray
    """Joint torques (N, n)."""
    theta_hat: np.ndarray
    """Compliance estimate (N,) (m/N): theta_hat of eq. (24) for the adaptive law, the fixed
    1/k_hat for the known-stiffness law (eq. (15)), NaN for regulation (no estimate)."""
    xi: np.ndarray
    """Force-filter state xi (N, 3)."""
    e_o: np.ndarray
    """Orientation error e_O (N, 3): vector part of the quaternion of R_d R_e^T (rad, about
    half the rotation angle); for the position task R_d is the identity, so it only
    reports the tool's orientation."""
    metrics: dict[str, Any] = field(default_factory=dict)
    """See :func:`compute_metrics`."""

    def arrays(self) -> dict[str, np.ndarray]:
        """The logged arrays by name (as saved in trajectory.npz)."""
        return {k: getattr(self, k) for k, _ in log_fields(self.q.shape[1])}

    def plot(self, path: str | Path | None = None):
        """Figure in the paper's form, saved if ``path``: the path in the plane's own frame
        (along the motion in the plane, and the height above it), the normal force n^T f
        against its reference, theta_hat and, for the full pose, the orientation error."""
        from forcectrl.plots import plot_result

        return plot_result(self, path)


def compute_metrics(r: Result) -> dict[str, Any]:
    """Metrics on the normal components f_n = n^T f, f_d,n = n^T f_d (see the README)."""
    sc = r.scenario
    n = np.array(sc.environment.normal)
    fn, fdn = r.f @ n, r.f_d @ n
    hit = np.flatnonzero(np.linalg.norm(r.f, axis=1) >= sc.contact_threshold)
    out: dict[str, Any] = {"t_contact": None, "force_rms_error": None, "force_max_error": None,
                           "second_tooth_rms_error": None}
    if hit.size:
        tc = float(r.t[hit[0]])
        out["t_contact"] = tc
        e = fdn - fn
        w = (r.t >= tc - 1e-12) & (r.t <= tc + 6 + 1e-12)
        w2 = (r.t >= tc + 3 - 1e-12) & (r.t <= tc + 6 + 1e-12)
        out["force_rms_error"] = float(np.sqrt(np.mean(e[w] ** 2)))
        out["force_max_error"] = float(np.max(np.abs(e[w])))
        if w2.any():
            out["second_tooth_rms_error"] = float(np.sqrt(np.mean(e[w2] ** 2)))
    out["force_min"] = float(fn.min())
    out["theta_final"] = float(r.theta_hat[-1]) if sc.gains.law == "adaptive" else None
    # theta_hat estimates 1/k (eq. (26)): 1 when the estimate has reached the true stiffness
    out["theta_final_k"] = (out["theta_final"] * sc.environment.stiffness
                            if out["theta_final"] is not None else None)
    P = np.eye(3) - np.outer(n, n)
    tang = np.abs((r.p_d - r.p) @ P.T).max(axis=1)
    late = r.t >= 1.0
    out["tangential_max_error"] = float(tang[late].max()) if late.any() else None
    out["orientation_max_error"] = (float(np.linalg.norm(r.e_o, axis=1).max())
                                    if sc.orientation == "full" else None)
    return out


def _check_run(model: RobotModel, sc: Scenario, logs: np.ndarray, offset: int = 0) -> None:
    """Raise SimulationError on the first non-finite sample or singular J, naming the time.

    ``logs`` holds :func:`log_fields` and the :data:`_AUX` columns. cond(J) is computed
    exactly only where the logged bound ``trace(J J^T)^m / det(J J^T)`` on cond(J)^2 does
    not already prove it below ``max_condition`` (almost never on a sound run).
    """
    logs = logs.T  # rows: one signal over the samples (contiguous when logs is F-ordered)
    width = logs.shape[0] - _AUX
    fine = np.isfinite(logs[:width])
    bad = np.zeros(0, dtype=int) if fine.all() else np.flatnonzero(~fine.all(axis=0))
    last = bad[0] if bad.size else logs.shape[1]
    n, m = model.n, sc.m
    q = logs[1:1 + n, :last].T
    trace, det = logs[width, :last], logs[width + 1, :last]
    with np.errstate(all="ignore"):
        bound = trace ** m / det
    suspect = np.flatnonzero(~((det > 0) & (bound <= sc.max_condition ** 2)))
    if suspect.size:
        Jf = model.functions["J" if m == 3 else "Jg"].map(suspect.size)
        Js = np.array(Jf(q[suspect].T)).reshape(m, suspect.size, n).transpose(1, 0, 2)
        cond = np.linalg.cond(Js)
        over = np.flatnonzero(~(cond <= sc.max_condition))
        if over.size:
            i = suspect[over[0]]
            raise SimulationError(
                f"{sc.source}: singular Jacobian at t = {logs[0, i]:.3f} s "
                f"(cond(J) = {cond[over[0]]:.3g} > controller.max_condition = "
                f"{sc.max_condition:.3g}), q = {np.round(q[i], 6).tolist()}", "singular")
    if bad.size:
        i = bad[0]
        raise SimulationError(f"{sc.source}: the simulation diverged at t = "
                              f"{(offset + i) * sc.Ts:.3f} s (non-finite state); "
                              f"{divergence_cause(sc)}")


def divergence_cause(sc: Scenario) -> str:
    """The likely cause of a diverging run, in the order that decides it: a plant mode the
    integrator cannot follow (:mod:`forcectrl.stiffness`), a control loop unstable as
    sampled at Ts (:func:`forcectrl.analysis.analyze`), else the gains or the task."""
    plant = plant_warnings(sc)
    if plant:
        return "likely cause: " + plant[0]
    rep = analyze(sc, with_kyp=False)
    if sc.Ts > rep.Ts_max:
        return (f"likely cause: the control loops as sampled are unstable at Ts = {sc.Ts:g} s "
                f"(stable below {rep.Ts_max:.4g} s, forcectrl analyze): reduce Ts")
    plant = (" or the plant section (a payload, scale or delay far from the model)"
             if sc.plant is not None else "")
    return ("the plant's modes are resolved (or integrated implicitly) and the sampled loops "
            "stable at these settings, "
            "so look at the gains and the task (a start far from the reference, a plane the "
            f"path crosses steeply, a torque limit that saturates){plant}")


def simulate(scenario: Scenario | str | Path, engine: str = "compiled", log_every: int = 1,
             progress: Callable[[int, int], None] | None = None, **overrides: Any) -> Result:
    """Run a scenario and return its :class:`Result`.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A scenario, a scenario file, or the name of a shipped scenario.
    engine : {"compiled", "loop", "reference"}
        ``compiled`` runs the whole scenario as one compiled ``mapaccum`` call (cached in
        the per-user cache, :mod:`forcectrl.cache`); ``loop`` calls the per-sample function
        from Python; ``reference`` does so with the plant integrated by CVODES (BDF,
        tolerance 1e-10: :func:`forcectrl.integrators.cvodes_step`) instead of the
        scenario's fixed-step integrator, to check it (slow: seconds per simulated
        second).
    log_every : int
        Keep every ``log_every``-th sample in the result (the run is checked at every
        sample; the metrics are computed on the kept ones).
    progress : callable, optional
        Called as ``progress(samples_done, samples)`` after each chunk of the compiled run.
    **overrides
        Scenario fields (``duration``, ``Ts``, ...), gain fields (``kP``, ``gamma``,
        ``k_hat``, ``law``...) or environment fields (``stiffness``, ...).

    Raises
    ------
    SimulationError
        On a singular Jacobian or a diverging run; the message names the time.

    Warns
    -----
    GainWarning
        When the gains lie outside the region proven stable (:func:`forcectrl.analysis.analyze`);
        the warnings are also listed in ``Result.metrics["warnings"]``.
    """
    if isinstance(scenario, Scenario):
        sc = scenario.with_overrides(**overrides) if overrides else scenario
    else:  # the overrides join the file before it is validated (they may add a field)
        sc = load_scenario(scenario, overrides)
    # said before the run (a run they predict may diverge); gain_warnings remembers the
    # analysis, so the run's own metrics reuse it
    before = [w for w in gain_warnings(sc) if w.startswith("the plant's")]
    for w in before:
        warnings.warn(f"{sc.name}: {w}", RunWarning, stacklevel=2)
    r = run_scenario(sc, engine, log_every, progress)
    for w in r.metrics["warnings"]:
        if w in before:
            continue
        category = RunWarning if w.startswith(("no contact", "joint ")) else GainWarning
        warnings.warn(f"{sc.name}: {w}", category, stacklevel=2)
    return r


def run_scenario(sc: Scenario, engine: str = "compiled", log_every: int = 1,
                 progress: Callable[[int, int], None] | None = None) -> Result:
    """:func:`simulate` of a validated scenario without emitting warnings (they are in
    ``Result.metrics["warnings"]``): the building block of sweeps, safe on threads.

    The compiled run goes in chunks of :data:`CHUNK` samples, checked as they come (a
    diverging or singular run stops at its chunk), and keeps every ``log_every``-th sample.

    Raises
    ------
    SimulationError
        On a singular Jacobian or a diverging run; the message names the time.
    """
    if isinstance(log_every, bool) or not isinstance(log_every, int) or log_every < 1:
        raise ValueError(f"log_every must be a whole number >= 1, got {log_every!r}")
    model = load_model(sc.robot)
    steps = sc.steps
    s0, prm = _initial(sc), np.array(_params(sc))
    fields = log_fields(model.n)
    width = sum(k for _, k in fields) + _AUX
    kept = -(-steps // log_every)
    logs = np.empty((kept, width), order="F")  # each signal contiguous: fast field arrays
    if engine in ("loop", "reference"):
        step = closed_loop_step(model, sc, "cvodes" if engine == "reference" else None)
        full = np.empty((steps, width))
        s = s0
        noise = _noise(sc)
        with np.errstate(all="ignore"):
            for i in range(steps):
                if noise is not None:
                    prm[-3:] = noise(1)[0]
                s_next, log = step(s, prm)
                full[i] = np.asarray(log).ravel()
                s = np.asarray(s_next).ravel()
                if not np.all(np.isfinite(s)):
                    full[i + 1:] = np.nan
                    break
        _check_run(model, sc, np.asfortranarray(full))
        logs[:] = full[::log_every]
    elif engine == "compiled":
        run = compiled_run(model, sc)
        P = np.empty((prm.size, CHUNK), order="F")
        P[:] = prm[:, None]
        noise = _noise(sc)
        s, done = s0, 0
        while done < steps:
            if noise is not None:
                P[-3:] = noise(CHUNK).T
            S, L = run(s, P)
            take = min(CHUNK, steps - done)
            _check_run(model, sc, np.asfortranarray(L[:take]), done)
            first = -done % log_every  # the first sample of this chunk that is kept
            rows = L[first:take:log_every]
            at = -(-done // log_every)
            logs[at:at + rows.shape[0]] = rows
            s, done = S[take - 1], done + take
            if progress is not None:
                progress(done, steps)
    else:
        raise ValueError(f"engine must be 'compiled', 'loop' or 'reference', got {engine!r}")
    cols, i = {}, 0
    for name, size in fields:
        cols[name] = logs[:, i] if size == 1 else logs[:, i:i + size]
        i += size
    if sc.gains.law == "known_stiffness":
        cols["theta_hat"] = np.full(kept, 1.0 / sc.gains.k_hat)
    elif sc.gains.law == "regulation":
        cols["theta_hat"] = np.full(kept, np.nan)
    r = Result(sc, **cols)
    r.metrics = compute_metrics(r)
    r.metrics["contact"] = r.metrics["t_contact"] is not None
    r.metrics["warnings"] = gain_warnings(sc)
    # where the run started: the inverse kinematics' seed (start.seed, or the one found)
    r.metrics["start"] = {"seed": list(sc.ik_seed), "q": list(sc.q0)}
    arm = load_model(sc.plant.robot) if sc.plant is not None and sc.plant.robot else model
    r.metrics["limits"] = limit_events(arm.joint_limits, arm.joint_names, r.t, r.q, r.qd, r.u)
    r.metrics["warnings"] += [limit_warning(e) for e in r.metrics["limits"]]
    if not r.metrics["contact"]:
        r.metrics["warnings"].append(
            f"no contact: |f| never reached force.contact_threshold = "
            f"{sc.contact_threshold:g} N in {sc.duration:g} s, so the force teeth never "
            f"started and the force metrics are empty (does the motion reach the plane?)")
    return r
