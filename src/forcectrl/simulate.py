"""Closed-loop simulation: controller at Ts over the integrated plant, with contact-triggered
teeth; the run's checks, metrics and :class:`Result`.

The whole sample — force sensing, the contact trigger, the references, the controller
(:mod:`forcectrl.closedloop.controller`) and the plant's integration
(:mod:`forcectrl.closedloop.plant`,
:mod:`forcectrl.closedloop.integrators`) — is one
CasADi function of a closed-loop state, composed from the generated model functions. A
run is that function accumulated over all samples (``mapaccum``): one call. The plain
Python loop over the same per-sample functions (``engine="loop"``) is kept as the
reference the compiled run is tested against.

Its own names are :func:`simulate`, :func:`run_scenario`, :class:`Result`,
:func:`compute_metrics` and the warnings :class:`GainWarning` and :class:`RunWarning`. It
also gives, announced here and kept for the code written before the rooms, the closed
loop's building blocks from their homes: :data:`~forcectrl.closedloop.runs.CHUNK`,
:class:`~forcectrl.closedloop.runs.CompiledRun`, :class:`~forcectrl.closedloop.runs.VMRun`,
:func:`~forcectrl.closedloop.runs.compiled_run`,
:func:`~forcectrl.closedloop.runs.run_structure`, :exc:`~forcectrl.closedloop.runs.SimulationError`
(:mod:`forcectrl.closedloop.runs`), :data:`~forcectrl.closedloop.layout.LOG_FIELDS`,
:func:`~forcectrl.closedloop.layout.log_fields` (:mod:`forcectrl.closedloop.layout`),
:func:`~forcectrl.closedloop.sample.closed_loop_step`,
:func:`~forcectrl.closedloop.sample.controller_params` and
:func:`~forcectrl.closedloop.sample.initial_controller_state`
(:mod:`forcectrl.closedloop.sample`). New code imports them from their homes.

Examples
--------
>>> import forcectrl
>>> r = forcectrl.simulate("paper_adaptive", duration=0.5)
>>> r.q.shape
(500, 3)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcectrl.analysis import analyze, gain_warnings
from forcectrl.closedloop.adaptation import dynamics_metrics
from forcectrl.closedloop.integrators import ESTIMATED
from forcectrl.closedloop.layout import log_width
from forcectrl.closedloop.limits import limit_events, limit_warning, stop_events, stop_warning
from forcectrl.closedloop.runs import (
    CHUNK,
    CompiledRun,
    SimulationError,
    VMRun,
    compiled_run,
    has_compiled_run,
    lanes_run,
    run_structure,
)
from forcectrl.closedloop.sample import (
    AUX,
    LOG_FIELDS,
    closed_loop_step,
    controller_params,
    initial_closed_loop_state,
    initial_controller_state,
    log_fields,
    plant_noise,
    run_params,
)
from forcectrl.closedloop.scenario import Scenario, load_scenario
from forcectrl.closedloop.settings import LIMITS
from forcectrl.closedloop.stiffness import (
    explicit_substeps,
    plant_integrator,
    plant_modes,
    plant_warnings,
    resolve_substeps,
    with_substeps,
)
from forcectrl.io.errors import ForcectrlWarning, InputError
from forcectrl.io.progress import as_progress
from forcectrl.model.lanes import LANES
from forcectrl.model.loader import RobotModel, reusing_models

__all__ = [
    "CHUNK",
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
    "lanes_key",
    "log_fields",
    "run_is_compiled",
    "run_lanes",
    "run_scenario",
    "run_structure",
    "simulate",
]


class GainWarning(ForcectrlWarning):
    """Gains outside the region the paper's theorems prove stable (the run still goes on)."""


class RunWarning(ForcectrlWarning):
    """A run that finished without doing what the scenario is for (no contact with the
    plane), or in which a joint left its position, velocity or effort limit."""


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
    half the rotation angle); for the axis task ``z_e x z_d`` (the sine of the approach
    axis' angle, about that axis); for the position task R_d is the identity, so it only
    reports the tool's orientation."""
    n_hat: np.ndarray
    """The normal the force loop acts on (N, 3), after each sample: the online estimate
    for ``controller.force_axes: estimated`` (:mod:`forcectrl.closedloop.surface`), the scenario's
    normal for ``normal``, NaN for ``all``."""
    metrics: dict[str, Any] = field(default_factory=dict)
    """See :func:`compute_metrics`."""
    theta_dyn: np.ndarray | None = None
    """With ``controller.dynamics``: theta_hat of the standard parameters (N, 13 n), in the
    regressor's layout (``m, mx, ..., fc`` link by link), at each sample before its
    update; None otherwise."""
    s_dyn: np.ndarray | None = None
    """With ``controller.dynamics``: the sliding variable ``s = qd - qd_r`` (N, n)."""

    def arrays(self) -> dict[str, np.ndarray]:
        """The logged arrays by name (as saved in trajectory.npz)."""
        return {k: getattr(self, k) for k, _ in log_fields(self.q.shape[1],
                                                           self.theta_dyn is not None)}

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
                           "second_tooth_rms_error": None, "window_truncated": False}
    if hit.size:
        tc = float(r.t[hit[0]])
        out["t_contact"] = tc
        e = fdn - fn
        w = (r.t >= tc - 1e-12) & (r.t <= tc + 6 + 1e-12)
        w2 = (r.t >= tc + 3 - 1e-12) & (r.t <= tc + 6 + 1e-12)
        out["force_rms_error"] = float(np.sqrt(np.mean(e[w] ** 2)))
        # the window is cut short where the run ends before t_contact + 6 s
        out["window_truncated"] = bool(r.t[-1] < tc + 6 - 1e-9)
        out["force_max_error"] = float(np.max(np.abs(e[w])))
        if w2.any():
            out["second_tooth_rms_error"] = float(np.sqrt(np.mean(e[w2] ** 2)))
    out["force_min"] = float(fn.min())
    out["theta_final"] = float(r.theta_hat[-1]) if sc.gains.law == "adaptive" else None
    # theta_hat estimates 1/k (eq. (26)): 1 when the estimate has reached the true stiffness
    out["theta_final_k"] = (out["theta_final"] * sc.environment.stiffness
                            if out["theta_final"] is not None else None)
    P = np.eye(3) - np.outer(n, n)
    # the length of the in-plane error (m): a length, not the largest of its base-frame
    # components, which read up to sqrt(2) low on a plane turned 45 degrees about z
    e_in = np.linalg.norm((r.p_d - r.p) @ P.T, axis=1)
    late = r.t >= 1.0
    out["tangential_max_error"] = float(e_in[late].max()) if late.any() else None
    # RMS over the samples before the contact and from it to the end
    tc = out["t_contact"]
    before = r.t < tc if tc is not None else np.ones(r.t.size, dtype=bool)
    out["in_plane_rms_before_contact"] = (float(np.sqrt(np.mean(e_in[before] ** 2)))
                                          if before.any() else None)
    out["in_plane_rms_after_contact"] = (float(np.sqrt(np.mean(e_in[~before] ** 2)))
                                         if (~before).any() else None)
    # |e_O| (about half the rotation angle) for the pose; |z_e x z_d| (the sine of the
    # approach axis' angle) for the axis task
    out["orientation_max_error"] = (float(np.linalg.norm(r.e_o, axis=1).max())
                                    if sc.orientation != "none" else None)
    # the estimated normal's angle from the plane's true one at the end (rad), as atan2 of
    # |n_hat x n| and n_hat . n: arccos of the dot reads 0 below about 1e-8 rad; pi for an
    # estimate pointing into the plane (the sign matters: it sets where free space is)
    nh = r.n_hat[-1]
    out["normal_final_error"] = (
        float(math.atan2(float(np.linalg.norm(np.cross(nh, n))), float(nh @ n)))
        if sc.force_axes.mode == "estimated" else None)
    return out


def _task_jacobians(model: RobotModel, orientation: str, q: np.ndarray) -> np.ndarray:
    """The m x n task Jacobians (:func:`forcectrl.closedloop.pose.task_jacobian`) at the rows of
    q."""
    k, n = q.shape
    if orientation == "none":
        return np.array(model.functions["J"].map(k)(q.T)).reshape(3, k, n).transpose(1, 0, 2)
    Jg = np.array(model.functions["Jg"].map(k)(q.T)).reshape(6, k, n).transpose(1, 0, 2)
    if orientation == "full":
        return Jg
    R = np.array([model.R(qi) for qi in q])  # axis: [J_p; S J_o], S the tool's x and y rows
    return np.concatenate([Jg[:, :3], np.einsum("kji,kjn->kin", R[:, :, :2], Jg[:, 3:])], 1)


def _check_run(model: RobotModel, sc: Scenario, logs: np.ndarray, offset: int = 0) -> None:
    """Raise SimulationError on the first non-finite sample or singular J, naming the time.

    ``logs`` holds :func:`log_fields` and the :data:`AUX` columns. cond(J) is computed
    exactly only where the logged bound ``trace(J J^T)^m / det(J J^T)`` on cond(J)^2 does
    not already prove it below ``max_condition`` (almost never on a sound run).
    """
    logs = logs.T  # rows: one signal over the samples (contiguous when logs is F-ordered)
    width = logs.shape[0] - AUX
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
        cond = np.linalg.cond(_task_jacobians(model, sc.orientation, q[suspect]))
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
    integrator cannot follow (:mod:`forcectrl.closedloop.stiffness`), a control loop unstable as
    sampled at Ts (:func:`forcectrl.analysis.analyze`), else the gains or the task."""
    plant = plant_warnings(sc)
    if plant:
        return "likely cause: " + plant[0]
    rep = analyze(sc, with_kyp=False)
    if sc.Ts > rep.Ts_max:
        worst = [lp.name for lp in rep.loops if not lp.z_stable]
        which = f" ({'; '.join(worst)})" if worst else ""
        return (f"likely cause: the control loops as sampled are unstable at Ts = {sc.Ts:g} s"
                f"{which}, stable below {rep.Ts_max:.4g} s (forcectrl analyze): reduce Ts "
                f"or the gains")
    plant = (" or the plant section (a payload, scale or delay far from the model)"
             if sc.plant is not None else "")
    return ("the plant's modes are resolved (or integrated implicitly) and the sampled loops "
            "stable at these settings, "
            "so look at the gains and the task (a start far from the reference, a plane the "
            f"path crosses steeply, a torque limit that saturates){plant}")


def simulate(scenario: Scenario | str | Path, engine: str = "compiled", log_every: int = 1,
             progress: bool | Callable | None = None, **overrides: Any) -> Result:
    """Run a scenario and return its :class:`Result`.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A scenario, a scenario file, or the name of a shipped scenario.
    engine : {"compiled", "loop", "reference"}
        ``compiled`` runs the whole scenario as one compiled ``mapaccum`` call (cached in
        the per-user cache, :mod:`forcectrl.model.cache`); ``loop`` calls the per-sample function
        from Python; ``reference`` does so with the plant integrated by CVODES (BDF,
        tolerance 1e-10: :func:`forcectrl.closedloop.integrators.cvodes_step`) instead of the
        scenario's fixed-step integrator, to check it (slow: seconds per simulated
        second).
    log_every : int
        Keep every ``log_every``-th sample in the result (the run is checked at every
        sample; the metrics are computed on the kept ones).
    progress : bool or callable, optional
        The package's progress protocol (:mod:`forcectrl.io.progress`): told
        ``(samples_done, samples)`` after each chunk of the compiled run; True for a bar.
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
    with reusing_models():  # the models are read and checked once per call
        return _simulate(scenario, engine, log_every,
                         None if progress is None else as_progress(progress, "simulate",
                                                                   "sample"), overrides)


def _simulate(scenario: Scenario | str | Path, engine: str, log_every: int,
              progress: Callable[[int, int], None] | None, overrides: dict) -> Result:
    """:func:`simulate`'s steps."""
    if isinstance(scenario, Scenario):
        sc = scenario.with_overrides(**overrides) if overrides else scenario
    else:  # the overrides join the file before it is validated (they may add a field)
        sc = load_scenario(scenario, overrides)
    sc = resolve_substeps(sc)  # a plane the step cannot follow: more substeps, or refused
    # said before the run (a run they predict may diverge), of the plant at the substeps its
    # integration starts from; gain_warnings remembers the analysis, so the run's own
    # metrics reuse it (unless the run needs more substeps)
    start = _integration_start(sc, engine)[0] if engine in ("compiled", "loop") else sc
    before = [w for w in gain_warnings(start) if w.startswith("the plant's")]
    for w in before:
        warnings.warn(f"{sc.name}: {w}", RunWarning, stacklevel=2)
    r = run_scenario(sc, engine, log_every, progress)
    for w in r.metrics["warnings"]:
        if w in before:
            continue
        category = RunWarning if w.startswith(("no contact", "joint ")) else GainWarning
        warnings.warn(f"{sc.name}: {w}", category, stacklevel=2)
    return r


def _run_loop(model: RobotModel, sc: Scenario, engine: str, logs: np.ndarray,
              log_every: int) -> float:
    """The per-sample function called from Python (``loop``; ``reference``: its plant by
    CVODES), every sample checked, the kept ones into ``logs``; returns the sum of the
    plant's error estimates over every sample."""
    step = closed_loop_step(model, sc, "cvodes" if engine == "reference" else None)
    s, prm = initial_closed_loop_state(sc), np.array(run_params(sc))
    full = np.empty((sc.steps, logs.shape[1]))
    noise = plant_noise(sc)
    with np.errstate(all="ignore"):
        for i in range(sc.steps):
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
    return float(np.sum(full[:, -1]))


def _run_compiled(model: RobotModel, sc: Scenario, logs: np.ndarray, log_every: int,
                  progress: Callable[[int, int], None] | None) -> float:
    """The compiled run in chunks of :data:`CHUNK` samples, each checked as it comes, the
    kept samples into ``logs``; returns the sum of the plant's error estimates over every
    sample."""
    run = compiled_run(model, sc)
    steps, prm = sc.steps, np.array(run_params(sc))
    P = np.empty((prm.size, CHUNK), order="F")
    P[:] = prm[:, None]
    noise = plant_noise(sc)
    s, done, error = initial_closed_loop_state(sc), 0, 0.0
    buffers = run.buffers()  # one chunk's memory, reused by the next (a call reads s first)
    while done < steps:
        if noise is not None:
            P[-3:] = noise(CHUNK).T
        S, L = run(s, P, buffers=buffers)
        take = min(CHUNK, steps - done)
        if log_every == 1:  # every sample kept: checked where it lands, signals contiguous
            kept = logs[done:done + take]
            kept[:] = L[:take]
        else:
            kept = np.asfortranarray(L[:take])
            first = -done % log_every  # the first sample of this chunk that is kept
            rows = L[first:take:log_every]
            at = -(-done // log_every)
            logs[at:at + rows.shape[0]] = rows
        _check_run(model, sc, kept, done)
        error += float(np.sum(kept[:, -1]))
        s, done = S[take - 1], done + take  # read (copied) before the next call writes
        if progress is not None:
            progress(done, steps)
    return error


#: the substeps with which a run structure last met its tolerance, keyed as the compiled
#: runs are (:func:`~forcectrl.closedloop.runs.run_structure` at the fewest substeps that
#: resolve the plant's modes, the tolerance): a repeated run starts there instead of
#: searching again
_CHOSEN: dict[tuple, int] = {}
#: the order with which Dormand-Prince's summed estimate falls as the substeps grow
_ESTIMATE_ORDER = 4


def _integrate(sc: Scenario, engine: str, log_every: int,
               progress: Callable[[int, int], None] | None
               ) -> tuple[Scenario, np.ndarray, dict]:
    """Run ``sc``'s plant, its step chosen by its error estimate: without
    ``simulation.substeps``, and with Dormand-Prince, a run whose summed estimate passes
    ``simulation.tolerance`` runs again with the substeps its order predicts (at least
    twice as many), until it meets the tolerance or the limits of a run. Returns the
    scenario as run, the kept logs and the ``integration`` metrics."""
    sc, control, key = _integration_start(sc, engine)
    limit = _substeps_limit(sc)
    width = log_width(sc.model.n, sc.dynamics is not None)
    while True:
        logs = np.empty((-(-sc.steps // log_every), width), order="F")  # signals contiguous
        if engine == "compiled":
            error = _run_compiled(sc.model, sc, logs, log_every, progress)
        else:
            error = _run_loop(sc.model, sc, engine, logs, log_every)
        if not control or error <= sc.tolerance or sc.substeps >= limit:
            break
        grow = (error / sc.tolerance) ** (1 / _ESTIMATE_ORDER) * 1.1
        sc = with_substeps(sc, min(limit, max(2 * sc.substeps, math.ceil(sc.substeps * grow))))
    if control:
        _CHOSEN[key] = sc.substeps
    return sc, logs, _integration_record(sc, engine, error)


def _integration_start(sc: Scenario, engine: str) -> tuple[Scenario, bool, tuple | None]:
    """Where a run's integration starts: the scenario at its first substeps, whether its
    error estimate chooses them (no ``simulation.substeps``, Dormand-Prince) and the key of
    :data:`_CHOSEN` (the structure at the plant's floor and the tolerance)."""
    control = (not sc.substeps_given and plant_integrator(sc) == "dopri5"
               and engine != "reference")
    key = None
    if control:  # from the fewest substeps that resolve the plant's modes, or those found
        sc = with_substeps(sc, explicit_substeps(sc))
        key = (run_structure(sc.model, sc), sc.tolerance)  # the structure at that floor
        if _CHOSEN.get(key, 0) > sc.substeps:
            sc = with_substeps(sc, _CHOSEN[key])
    return sc, control, key


def _substeps_limit(sc: Scenario) -> int:
    """The most substeps a run may take (per sample, and in all)."""
    return min(LIMITS["substeps"], LIMITS["plant_steps"] // max(sc.steps, 1))


def _integration_record(sc: Scenario, engine: str, error: float) -> dict:
    """``metrics.json``'s ``integration`` of a run as run, its summed estimate ``error``."""
    integrator = plant_integrator(sc)
    estimated = integrator in ESTIMATED and engine != "reference"
    return {
        "integrator": "cvodes" if engine == "reference" else integrator,
        "method": _METHODS["cvodes" if engine == "reference" else integrator],
        "substeps": sc.substeps, "substeps_given": sc.substeps_given,
        "steps": sc.steps * sc.substeps, "tolerance": sc.tolerance,
        "error_estimate": error if estimated else None,
        "met": (error <= sc.tolerance) if integrator == "dopri5" and estimated else None}


def _compiled_start(sc: Scenario) -> tuple[Scenario, bool, tuple | None]:
    """:func:`_integration_start` of a compiled run of a validated scenario (its substeps
    resolved for the contact first, as :func:`run_scenario` does)."""
    return _integration_start(resolve_substeps(sc), "compiled")


def lanes_key(sc: Scenario) -> tuple | None:
    """What runs computed together in lanes must share (:func:`run_lanes`): the compiled
    structure at the substeps their integration starts from, and the samples; None for a
    run that goes alone (one that is not validated, or a ``reference`` of CVODES)."""
    try:
        started = _compiled_start(sc)
    except InputError:
        return None  # run alone, to fail with its own message
    start = started[0]
    sc.memo["lanes_start"] = (_CHOSEN.get(started[2]), started)  # for run_lanes, if unchanged
    return (run_structure(start.model, start), start.steps)


def _lanes_start(sc: Scenario) -> tuple[Scenario, bool, tuple | None]:
    """:func:`_integration_start` of a lanes run: the one :func:`lanes_key` found, unless
    the substeps its structure last needed have changed since."""
    memo = sc.memo.pop("lanes_start", None)
    if memo is not None and _CHOSEN.get(memo[1][2]) == memo[0]:
        return memo[1]
    return _compiled_start(sc)


def run_is_compiled(sc: Scenario) -> bool:
    """Whether the compiled run ``sc`` starts with is in this process already (a run of it
    builds nothing: no code generation, no compiler, no library to load)."""
    try:
        start = _compiled_start(sc)[0]
    except InputError:
        return True  # it fails at once, with its own message
    return has_compiled_run(start.model, start)


def run_lanes(scs: Sequence[Scenario]) -> list[Result | SimulationError | None]:
    """Up to :data:`~forcectrl.model.lanes.LANES` validated scenarios of one
    :func:`lanes_key`, run together, each in a lane of one compiled kernel
    (:class:`~forcectrl.closedloop.runs.LanesRun`): each run's :class:`Result` (the
    numbers of :func:`run_scenario`'s to ~1e-13 relative, bit for bit where the lanes call
    the scalar libm), its :class:`SimulationError` (a lane
    that diverges or turns singular stops alone, the others go on), or None for a run to
    give to :func:`run_scenario` (no lanes kernel for the structure, or an error estimate
    over the tolerance: the single run chooses more substeps)."""
    started = [_lanes_start(sc) for sc in scs]
    first = started[0][0]
    run = lanes_run(first.model, first) if 0 < len(scs) <= LANES else None
    if run is None:
        return [None] * len(scs)
    pad = [*range(len(scs))] + [len(scs) - 1] * (LANES - len(scs))  # repeat the last run
    s = np.array([initial_closed_loop_state(started[i][0]) for i in pad])
    P = np.array([run_params(started[i][0]) for i in pad])
    noises = [plant_noise(started[i][0]) for i in pad]
    if any(n is not None for n in noises):
        P = np.ascontiguousarray(np.repeat(P[:, None, :], CHUNK, axis=1))
    total = -(-first.steps // CHUNK) * CHUNK  # the last chunk's samples past the end too
    out = np.empty((LANES, run.nlog, total))  # lane l's log: out[l, :, :steps].T
    done, shown = 0, np.zeros(LANES, bool)
    while done < first.steps and not shown[:len(scs)].all():
        for lane, noise in enumerate(noises):
            if noise is not None:
                P[lane, :, -3:] = noise(CHUNK)
        entering = ~np.isfinite(s).all(axis=1)  # a lane that diverged logs it in this chunk
        s, _ = run(s, P, out, done)
        shown |= entering
        done += min(CHUNK, first.steps - done)
    return [_lane_outcome(sc, control, key, out[i, :, :done].T)
            for i, (sc, control, key) in enumerate(started)]


def _lane_outcome(sc: Scenario, control: bool, key: tuple | None, logs: np.ndarray
                  ) -> Result | SimulationError | None:
    """A lane's run checked as a single run checks it (its first bad sample named), then
    its :class:`Result` or None (:func:`_lane_result`)."""
    try:
        _check_run(sc.model, sc, logs)  # column-major already
    except SimulationError as exc:
        return exc
    error = 0.0  # summed chunk by chunk, in the order of a single run
    for k in range(0, logs.shape[0], CHUNK):
        error += float(np.sum(logs[k:k + CHUNK, -1]))
    return _lane_result(sc, control, key, logs, error)


def _lane_result(sc: Scenario, control: bool, key: tuple | None, logs: np.ndarray,
                 error: float) -> Result | None:
    """A lane's :class:`Result`, as :func:`_integrate` would end with these logs; None
    when its estimate asks for more substeps than it started from."""
    if control and error > sc.tolerance and sc.substeps < _substeps_limit(sc):
        return None
    if control:
        _CHOSEN[key] = sc.substeps
    return _result(sc, logs, _integration_record(sc, "compiled", error))


#: how each integrator's step is chosen, in words (``metrics.json`` ``integration.method``)
_METHODS = {
    "dopri5": "Dormand-Prince 5(4), equal substeps per sample chosen by the run's summed "
              "embedded error estimate",
    "rosenbrock": "ROS2 (linearly implicit), 4 substeps or as the stiff modes need; its "
                  "estimate (the difference to the embedded first-order solution, far above "
                  "the second-order solution's error) is reported, not held to the tolerance",
    "rk4": "RK4, substeps as given or by the contact's floor; no error estimate",
    "cvodes": "CVODES (BDF) at 1e-10 per sample, the reference",
}


def _integration_warnings(sc: Scenario, integration: dict) -> list[str]:
    """A run whose estimate did not meet its tolerance, and what limits it."""
    if integration["met"] is not False:
        return []
    m = plant_modes(sc)
    what = ("stick-slip friction at the contact (its slope mu |f_n| / v_s)"
            if m.contact_friction_rate * m.step > 1e-3 and sc.environment.friction is not None
            else f"the stop of joint {m.stop_joint}" if m.stop_omega > m.contact_omega
            else "the contact with the plane" if m.contact_omega * m.step > 0.1
            else f"friction on joint {m.friction_joint}")
    how = ("ROS2's step is set by the stiff modes, not by the tolerance: give "
           "simulation.substeps, or check against engine='reference'"
           if integration["integrator"] == "rosenbrock" else
           f"the substeps reached the limit of a run ({integration['substeps']})"
           if not sc.substeps_given else "simulation.substeps is given: leave it out or raise it")
    return [f"the plant's integration error estimate {integration['error_estimate']:.3g} "
            f"exceeds simulation.tolerance = {sc.tolerance:g} ({what} limits the step; {how})"]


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
    ScenarioError
        When the plane is too stiff for the given substeps
        (:func:`forcectrl.closedloop.stiffness.resolve_substeps`).
    """
    sc = resolve_substeps(sc)
    if isinstance(log_every, bool) or not isinstance(log_every, int) or log_every < 1:
        raise ValueError(f"log_every must be a whole number >= 1, got {log_every!r}")
    if engine not in ("compiled", "loop", "reference"):
        raise ValueError(f"engine must be 'compiled', 'loop' or 'reference', got {engine!r}")
    sc, logs, integration = _integrate(sc, engine, log_every, progress)
    return _result(sc, logs, integration)


def _result(sc: Scenario, logs: np.ndarray, integration: dict) -> Result:
    """The :class:`Result` of a run as run, from its kept logs and its ``integration``."""
    fields = log_fields(sc.model.n, sc.dynamics is not None)
    kept = logs.shape[0]
    cols, i = {}, 0
    for name, size in fields:
        cols[name] = logs[:, i] if size == 1 else logs[:, i:i + size]
        i += size
    if sc.gains.law == "known_stiffness":
        cols["theta_hat"] = np.full(kept, 1.0 / sc.gains.k_hat)
    elif sc.gains.law == "regulation":
        cols["theta_hat"] = np.full(kept, np.nan)
    if sc.force_axes.mode == "all":  # the paper's loop acts along no normal
        cols["n_hat"] = np.full((kept, 3), np.nan)
    r = Result(sc, **cols)
    r.metrics = compute_metrics(r)
    if sc.dynamics is not None:  # from the log and the plant's own regressor
        r.metrics["dynamics"] = dynamics_metrics(sc, r.t, r.q, r.s_dyn, r.theta_dyn)
    r.metrics["contact"] = r.metrics["t_contact"] is not None
    r.metrics["warnings"] = gain_warnings(sc)
    # where the run started: the inverse kinematics' seed (start.seed, or the one found)
    r.metrics["start"] = {"seed": list(sc.ik_seed), "q": list(sc.q0)}
    if sc.force_axes.mode == "estimated":  # the prior the estimate started from, and whence
        r.metrics["force_axes"] = {"mode": "estimated", "normal0": list(sc.force_axes.normal0),
                                   "normal0_source": sc.force_axes.normal0_source}
    # how the plant was integrated (substeps chosen where the scenario gives none)
    r.metrics["integration"] = integration
    r.metrics["warnings"] += _integration_warnings(sc, integration)
    arm = sc.arm
    r.metrics["limits"] = limit_events(arm.joint_limits, arm.joint_names, r.t, r.q, r.qd, r.u)
    stopped = {arm.joint_names[st.joint] for st in sc.joint_stops}
    # a joint held by its stop passes its position limit by the stop's depth: said once
    r.metrics["warnings"] += [limit_warning(e) for e in r.metrics["limits"]
                              if not (e["kind"] == "position" and e["joint"] in stopped)]
    r.metrics["joint_stops"] = (stop_events(sc.joint_stops, arm.joint_names, r.t, r.q)
                                if sc.joint_stops else None)
    r.metrics["warnings"] += [stop_warning(e) for e in r.metrics["joint_stops"] or ()]
    if r.metrics["window_truncated"]:
        tc = r.metrics["t_contact"]
        r.metrics["warnings"].append(
            f"the metrics window t_contact + 6 s = {tc + 6:g} s passes the run's end at "
            f"{r.t[-1]:g} s: the force metrics cover {r.t[-1] - tc:.3g} s of the 6 (raise "
            f"simulation.duration to at least {tc + 6 + sc.Ts:g} s)")
    if not r.metrics["contact"]:
        r.metrics["warnings"].append(
            f"no contact: |f| never reached force.contact_threshold = "
            f"{sc.contact_threshold:g} N in {sc.duration:g} s, so the force teeth never "
            f"started and the force metrics are empty (does the motion reach the plane?)")
    return r
