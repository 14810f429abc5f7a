"""Closed-loop simulation: controller at Ts over the RK4 plant, with contact-triggered teeth.

The whole sample — force sensing, the contact trigger, the references, the controller
(:mod:`forcectrl.controller`) and the plant substeps (:mod:`forcectrl.plant`) — is one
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

import hashlib
import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from forcectrl.analysis import gain_warnings
from forcectrl.cache import (
    CacheError,
    CacheWarning,
    CompileError,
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
from forcectrl.model import RobotModel, load_model
from forcectrl.orientation import orientation_error
from forcectrl.plant import plant_dynamics, rk4_step
from forcectrl.scenario import Scenario, load_scenario

__all__ = ["LOG_FIELDS", "GainWarning", "Result", "RunWarning", "SimulationError",
           "closed_loop_step", "compute_metrics", "controller_params",
           "initial_controller_state", "log_fields", "simulate"]


def log_fields(n: int) -> tuple[tuple[str, int], ...]:
    """Logged signals per sample of an n-joint run and their sizes."""
    return (("t", 1), ("q", n), ("qd", n), ("p", 3), ("p_d", 3), ("f", 3), ("f_d", 3),
            ("u", n), ("theta_hat", 1), ("xi", 3), ("e_o", 3))


#: logged signals per sample and their sizes for a 3-joint arm (see :func:`log_fields`)
LOG_FIELDS = log_fields(3)
_N_PARAMS = N_PARAMS + len(REFERENCE_PARAMS) + 7  # gains and Ts, references, plane


#: flags for the closed-loop library, tried in order. The library is a local cache, so it
#: may use this CPU's instruction set (FMA contraction included: the compiled run then
#: differs from CasADi's virtual machine by rounding only, ~1e-12 in q and f).
_RUN_CFLAGS = (["-O3", "-march=native", "-fPIC", "-shared"], ["-O2", "-fPIC", "-shared"])


class GainWarning(UserWarning):
    """Gains outside the region the paper's theorems prove stable (the run still goes on)."""


class RunWarning(UserWarning):
    """A run that finished without doing what the scenario is for (no contact with the plane)."""


class SimulationError(RuntimeError):
    """A run that cannot go on: singular Jacobian or a diverging (non-finite) state."""


def controller_params(sc: Scenario) -> list[float]:
    """Run-time parameters of :func:`~forcectrl.controller.reference_controller_step`."""
    return [*sc.gains.vector(sc.Ts), sc.contact_threshold, *sc.force.peak,
            *sc.motion.vector(), *sc.R_d.ravel().tolist()]


def _params(sc: Scenario) -> list[float]:
    return controller_params(sc) + sc.environment.vector()


def closed_loop_step(model: RobotModel, sc: Scenario) -> ca.Function:
    """One sample of the closed loop as a CasADi function ``(s, params) -> (s_next, log)``.

    The state is ``s = [q, qd, controller state, t_contact, k]`` (``t_contact = -1`` before
    the trigger, ``k`` the sample index); ``log`` holds :func:`log_fields` at sample k. The
    controller part is :func:`~forcectrl.controller.reference_controller_step`, the same
    function ``forcectrl export-c`` emits for a board.
    """
    terms = model.functions["terms"]
    n = model.n
    ns = 2 * n + N_STATE + 2
    s, prm = ca.SX.sym("s", ns), ca.SX.sym("params", _N_PARAMS)
    nc = _N_PARAMS - 7
    env = prm[nc:]
    z, sc_state = s[:2 * n], s[2 * n:]
    q, qd = z[:n], z[n:]
    out = terms(q=q, qd=qd)
    p = out["p"]
    f = contact_force(p, env[1:4], env[4:7], env[0])              # sensor reading, eq. (7)
    ctrl = reference_controller_step(model, sc.gains.law, sc.force,
                                     orientation=sc.orientation)
    u, sc_next, p_d, f_d = ctrl(q, qd, f, sc_state, prm[:nc])
    # the plant sees the true plane through the same run-time parameters
    rk4 = rk4_step(plant_dynamics(model), sc.Ts, sc.substeps)
    z_next = rk4(z, u, env)
    xc = sc_state[:N_STATE]
    t = sc_state[N_STATE + 1] * prm[PARAMS.index("Ts")]
    R_d = ca.reshape(prm[nc - 9:nc], 3, 3).T
    e_o = orientation_error(R_d=R_d, R_e=out["R"])
    log = ca.vertcat(t, q, qd, p, p_d, f, f_d, u, xc[9], xc[0:3], e_o)
    s_next = ca.vertcat(z_next, sc_next)
    return ca.Function("closed_loop_step", [s, prm], [s_next, log], ["s", "params"],
                       ["s_next", "log"], {"cse": True})


def initial_controller_state(sc: Scenario) -> list[float]:
    """State ``[x, t_contact = -1, k = 0]`` of the reference controller step at t = 0."""
    return [*initial_state(sc.gains), -1.0, 0.0]


def _initial(sc: Scenario) -> np.ndarray:
    return np.array([*sc.q0, *([0.0] * len(sc.q0)), *initial_controller_state(sc)])


def _compiled_run(step: ca.Function, steps: int, key: str) -> ca.Function:
    """``mapaccum`` of the step over all samples, compiled to C and cached by content hash.

    Falls back to CasADi's virtual machine, with a warning, without a C compiler or a
    writable cache (:mod:`forcectrl.cache`).
    """
    acc = step.mapaccum("run", steps, [0], [0])
    s0, prm = ca.MX.sym("s0", step.size1_in(0)), ca.MX.sym("params", step.size1_in(1), steps)
    run = ca.Function("closed_loop_run", [s0, prm], acc(s0, prm), ["s0", "params"],
                      ["s", "log"])
    if compiler() is None:
        return run

    def build(work: Path) -> Path:
        cg = ca.CodeGenerator("run.c")
        cg.add(run)
        cg.generate(str(work) + os.sep)
        return compile_shared(work / "run.c", work / "run.so", _RUN_CFLAGS)

    try:
        _, funcs = load_library("runs", "run", key, build, ["closed_loop_run"])
    except (CacheError, CompileError) as exc:
        warnings.warn(f"the closed loop runs in CasADi's virtual machine: {str(exc)[-2000:]}",
                      CacheWarning, stacklevel=3)
        return run
    return funcs["closed_loop_run"]


def _key(step: ca.Function, steps: int) -> str:
    """Cache key of a compiled run: the step function itself (serialized), the number of
    samples, the compiler flags and the CasADi version, so any change to the model, the
    controller, the references or the plant compiles anew."""
    h = hashlib.sha256(step.serialize().encode())
    h.update(json.dumps([steps, _RUN_CFLAGS, ca.__version__]).encode())
    return h.hexdigest()[:20]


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
        """Figure in the paper's form (path in yz, force along z, theta_hat); saved if path."""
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
    P = np.eye(3) - np.outer(n, n)
    tang = np.abs((r.p_d - r.p) @ P.T).max(axis=1)
    late = r.t >= 1.0
    out["tangential_max_error"] = float(tang[late].max()) if late.any() else None
    out["orientation_max_error"] = (float(np.linalg.norm(r.e_o, axis=1).max())
                                    if sc.orientation == "full" else None)
    return out


def _check_run(model: RobotModel, sc: Scenario, logs: np.ndarray) -> None:
    """Raise SimulationError on the first non-finite sample or singular J, naming the time."""
    bad = np.flatnonzero(~np.all(np.isfinite(logs), axis=1))
    last = bad[0] if bad.size else logs.shape[0]
    n, m = model.n, sc.m
    q = logs[:last, 1:1 + n]
    Jf = model.functions["J" if m == 3 else "Jg"].map(max(last, 1))
    if last:
        Js = np.array(Jf(q.T)).reshape(m, last, n).transpose(1, 0, 2)
        cond = np.linalg.cond(Js)
        over = np.flatnonzero(~(cond <= sc.max_condition))
        if over.size:
            i = over[0]
            raise SimulationError(
                f"{sc.source}: singular Jacobian at t = {logs[i, 0]:.3f} s "
                f"(cond(J) = {cond[i]:.3g} > controller.max_condition = {sc.max_condition:.3g})"
                f", q = {np.round(q[i], 6).tolist()}")
    if bad.size:
        i = bad[0]
        raise SimulationError(f"{sc.source}: the simulation diverged at t = {i * sc.Ts:.3f} s "
                              f"(non-finite state); reduce Ts or the gains")


def simulate(scenario: Scenario | str | Path, engine: str = "compiled",
             **overrides: Any) -> Result:
    """Run a scenario and return its :class:`Result`.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A scenario, a scenario file, or the name of a shipped scenario.
    engine : {"compiled", "loop"}
        ``compiled`` runs the whole scenario as one compiled ``mapaccum`` call (cached in
        the per-user cache, :mod:`forcectrl.cache`); ``loop`` calls the per-sample function
        from Python.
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
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if overrides:
        sc = sc.with_overrides(**overrides)
    model = load_model(sc.robot)
    step = closed_loop_step(model, sc)
    steps = sc.steps
    s0, prm = _initial(sc), np.array(_params(sc))
    fields = log_fields(model.n)
    if engine == "loop":
        logs = np.empty((steps, sum(k for _, k in fields)))
        s = s0
        with np.errstate(all="ignore"):
            for i in range(steps):
                s_next, log = step(s, prm)
                logs[i] = np.asarray(log).ravel()
                s = np.asarray(s_next).ravel()
                if not np.all(np.isfinite(s)):
                    logs[i + 1:] = np.nan
                    break
    elif engine == "compiled":
        run = _compiled_run(step, steps, _key(step, steps))
        _, log = run(s0, ca.repmat(ca.DM(prm), 1, steps))
        logs = np.asarray(log).T
    else:
        raise ValueError(f"engine must be 'compiled' or 'loop', got {engine!r}")
    _check_run(model, sc, logs)
    cols, i = {}, 0
    for name, size in fields:
        cols[name] = logs[:, i] if size == 1 else logs[:, i:i + size]
        i += size
    if sc.gains.law == "known_stiffness":
        cols["theta_hat"] = np.full(steps, 1.0 / sc.gains.k_hat)
    elif sc.gains.law == "regulation":
        cols["theta_hat"] = np.full(steps, np.nan)
    r = Result(sc, **cols)
    r.metrics = compute_metrics(r)
    r.metrics["contact"] = r.metrics["t_contact"] is not None
    r.metrics["warnings"] = found = gain_warnings(sc)
    for w in found:
        warnings.warn(f"{sc.name}: {w}", GainWarning, stacklevel=2)
    if not r.metrics["contact"]:
        msg = (f"no contact: |f| never reached force.contact_threshold = "
               f"{sc.contact_threshold:g} N in {sc.duration:g} s, so the force teeth never "
               f"started and the force metrics are empty (does the motion reach the plane?)")
        r.metrics["warnings"].append(msg)
        warnings.warn(f"{sc.name}: {msg}", RunWarning, stacklevel=2)
    return r
