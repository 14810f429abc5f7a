"""Identification of a generated model's dynamic parameters from measured joint torques.

The measured torques are linear in the parameters: ``tau = Y(q, qd, qdd) theta =
Y_b(q, qd, qdd) beta`` (:mod:`forcectrl.model.parameters`). From a log of q and tau
(:mod:`forcectrl.identification.logfile`):

0. each log is put on an even clock (:func:`forcectrl.identification.logprep.regularize`: repeats
   dropped, uneven steps resampled, a gap refused), a known sensor calibration taken off
   (:mod:`forcectrl.identification.sensor`) and the torques paired with the states ``delay`` later
   (given,
   or the least residual of :func:`delay_scan`);
1. velocities and accelerations missing from the log are estimated by a zero-phase
   Butterworth low-pass (``scipy.signal.sosfiltfilt``) of q and central differences, at a
   cutoff from the excitation's band (:func:`default_cutoff`); tau goes through the same
   filter, so that nothing shifts in time; the ends, where the filter starts, are dropped
   (:func:`edge`, measured on the filter);
2. the base regressor is stacked over the samples (batched calls of the generated C) and
   reduced as it comes, block by block, to the R factor of ``[W_j, y_j]`` of each joint j
   (:class:`Stack`): the memory is that of the log and one block, whatever its length.
   Each block's filter runs over the block and the filter's transient on both sides
   (measured from the filter's impulse response, :func:`transient`), so blocks give the
   rows of the whole log to 1e-13;
   With ``offsets`` the regressor carries a column of ones per joint after the base
   parameters: the torque sensor's constant offsets, estimated with them;
3. directions of beta the torques barely see
(:func:`forcectrl.identification.observability.weak_directions`,
   none on the shipped arms) are taken from the prior, ``beta = c beta_prior + T u``, and u
   is estimated, with c the torque scale below;
4. one of:

   * ``ols``: least squares for beta, with the covariance ``s^2 (W^T W)^-1`` from the
     residual;
   * ``wls``: the same with each joint's rows weighted by the inverse of its OLS residual's
     standard deviation;
   * ``lmi`` (default): the standard parameters theta that fit the torques best with every
     link physically consistent, its 4x4 pseudo-inertia ``[[tr(I)/2 1 - I, h], [h^T, m]]``
     (I about the link frame's origin, h = m c) at least ``margin`` times the identity,
     rotor inertia and friction non-negative, plus a small regularisation towards the
     model's own parameters (the prior) that fixes the directions the data cannot see
     (Wensing, Kim, Slotine 2017); a semidefinite program solved by Clarabel through cvxpy.

**Units.** The torques may be in any unit (N cm, N mm, kN m): the LMI is solved for
``theta / c``, with ``c = ||tau|| / ||W beta_prior||`` the ratio of the measured torques to
those the prior predicts along the trajectory, its prior and margin in the prior's units;
so the problem the solver sees is the same whatever the unit, the estimate is c times the
one in N m to the solver's precision, and c is reported (with a warning when it is far
from 1). Torques that are all zero, or below 1e-6 of what the prior predicts, are refused.

Examples
--------
>>> import numpy as np
>>> from forcectrl import load_model
>>> from forcectrl.identification.identify import Log, identify
>>> m = load_model("planar2r")
>>> t = np.arange(2000) / 200.0
>>> q = np.column_stack([np.sin(t), np.cos(0.7 * t)])
>>> qd = np.column_stack([np.cos(t), -0.7 * np.sin(0.7 * t)])
>>> qdd = np.column_stack([-np.sin(t), -0.49 * np.cos(0.7 * t)])
>>> tau = m.rnea(q, qd, qdd) + m.friction(qd)
>>> res = identify(m, Log(t, q, tau, qd, qdd), method="ols")
>>> bool(np.allclose(res.beta, m.base_parameters.values, rtol=1e-6, atol=1e-9))
True
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from forcectrl.identification.estimators import _estimate, _lmi, pseudo_inertias
from forcectrl.identification.logfile import Log, LogError, check_log, read_log
from forcectrl.identification.logprep import (
    Prepared,
    default_cutoff,
    delay_samples,
    prepare,
    regularize,
    shift,
)
from forcectrl.identification.observability import offset_joints
from forcectrl.identification.options import METHODS, IdentifyOptions
from forcectrl.identification.sensor import MAX_DELAY, Sensor
from forcectrl.identification.stacking import Stack, combine, delay_scan, stack
from forcectrl.model.loader import RobotModel

__all__ = [
    "METHODS",
    "Identification",
    "IdentifyOptions",
    "Log",
    "LogError",
    "check_log",
    "identify",
    "log_warnings",
    "read_log",
]

#: samples of the torque and prediction kept for the figure at most
FIGURE_SAMPLES = 50_000
#: a torque scale outside [1 / _UNIT_WARN, _UNIT_WARN] is worth a warning about units
_UNIT_WARN = 5.0




@dataclass
class Identification:
    """Estimates and their quality."""

    method: str
    """The method used."""
    beta: np.ndarray
    """Base parameter estimates (p_b)."""
    std: np.ndarray
    """Their standard deviations from the residual covariance (p_b)."""
    theta: np.ndarray | None
    """Standard parameter estimates (p) for ``lmi``; None for ``ols``/``wls``."""
    condition: float
    """cond(W) of the stacked base regressor."""
    samples: int
    """Samples used (after the filter's ends were dropped)."""
    residual_rms: np.ndarray
    """Per joint RMS of measured minus predicted torque (n)."""
    relative_error: float
    """||tau - W beta|| / ||tau|| over the samples used."""
    ols_realisable: bool | None
    """Whether some physically consistent theta gives the OLS beta (None: not checked)."""
    min_eigenvalues: list[float] = field(default_factory=list)
    """Per link, the smallest eigenvalue of the pseudo-inertia of theta (lmi)."""
    seconds: float = 0.0
    """CPU time of the identification."""
    cutoff: float | None = None
    """The low-pass cutoff used (Hz)."""
    data: dict = field(default_factory=dict, repr=False)
    """t, measured and predicted tau of the samples used, every k-th of at most
    :data:`FIGURE_SAMPLES` (for figures)."""
    solver_status: str | None = None
    """Clarabel's status for ``lmi`` (``optimal``, or ``optimal_inaccurate`` when it stopped
    short of the tolerances, 1e-9)."""
    weak: list[str] = field(default_factory=list)
    """Base parameters in directions the torques barely see
    (:func:`forcectrl.identification.observability.weak_directions`): those directions are taken
    from the
    prior, and the condition number is that of the rest."""
    torque_scale: float = 1.0
    """c: the measured torques over those the prior predicts along the trajectory, ``||tau||
    / ||W beta_prior||`` (about 1 in N m with a fair prior; 100 in N cm)."""
    warnings: list[str] = field(default_factory=list)
    """What the user should know about the log or the estimate (units, ...)."""
    offsets: np.ndarray | None = None
    """The torque sensor's offset per joint (n; 0 where not estimated), None without
    ``offsets``."""
    offsets_std: np.ndarray | None = None
    """Their standard deviations."""
    delay: float = 0.0
    """The delay the torques were paired with the states at (s)."""
    delay_scan: list[dict] = field(default_factory=list)
    """``auto``: the scan, ``[{delay, relative_error}]`` of the OLS fit at each delay."""
    clocks: list[dict] = field(default_factory=list)
    """Per log, what :func:`forcectrl.identification.logprep.regularize` found and did (``log`` its
    name)."""
    cutoff_source: str = ""
    """Where the cutoff came from (given, or the excitation's band)."""
    estimates: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    """The base parameters of every method solved on the same stack (``ols`` always)."""
    sensor: Sensor | None = None
    """The sensor calibration used or found (offsets and delay), for :func:`validate`."""
    offset_joints: list[str] = field(default_factory=list)
    """The joints whose offset was estimated: the others' were within :data:`SIGNIFICANT`
    standard deviations of 0 (or cannot be told from the arm's torques) and are 0."""
    validation: dict | None = None
    """With validation logs (:func:`forcectrl.identification.trust.identify`): each
    method's and the nominal model's error on them (``relative_error``,
    ``nominal_relative_error``, ``per_joint``, ``methods``); None without."""
    chosen: dict | None = None
    """With ``method="all"`` and validation logs: the method recommended and why."""
















































def _figure_data(model: RobotModel, preps: list[Prepared], x: np.ndarray) -> dict:
    """t, tau and the predicted tau of every k-th sample used (at most
    :data:`FIGURE_SAMPLES` over all logs), computed block by block; the logs one after the
    other on the time axis."""
    every = max(1, math.ceil(sum(p.samples for p in preps) / FIGURE_SAMPLES))
    ts, taus, preds, move = [], [], [], 0.0
    for k, prep in enumerate(preps):
        if k:  # the next log starts a step after the last one's end
            h = float(prep.log.t[1] - prep.log.t[0])
            move = float(ts[-1][-1]) + h - float(prep.log.t[prep.keep[0]])
        for a, b in prep.blocks(model):
            W, tau = prep.block(model, a, b)
            first = (-(a - prep.keep[0])) % every
            ts.append(prep.log.t[a + first:b:every] + move)
            taus.append(tau[first::every])
            preds.append(W[first::every] @ x)
    return {"t": np.concatenate(ts), "tau": np.concatenate(taus),
            "predicted": np.concatenate(preds), "every": every}


def _unit_warnings(model: RobotModel, c: float) -> list[str]:
    if 1 / _UNIT_WARN <= c <= _UNIT_WARN:
        return []
    return [f"the torques are {c:.3g} times what {model.name}'s parameters predict along "
            f"this trajectory: are they in N m (N for a prismatic joint)? The fit is the same "
            f"in any unit, but the identified spec is in the log's"]


#: sample rates (Hz) outside which a log's clock is probably not in seconds
_RATES = (10.0, 1e5)


def log_warnings(model: RobotModel, log: Log) -> list[str]:
    """Signs that a log's time or angles are not in seconds and radians: a sample rate
    outside 10 Hz ... 100 kHz (a 1-kHz logger writing milliseconds reads as 1 Hz), a
    revolute joint far outside its position limits or beyond 4 pi (degrees)."""
    out = []
    rate = 1.0 / float(np.median(np.diff(log.t)))
    if not _RATES[0] <= rate <= _RATES[1]:
        out.append(f"the log's sample rate is {rate:.4g} Hz: is t in seconds (a 1-kHz "
                   f"logger writing milliseconds reads as 1 Hz)?")
    limits = model.joint_limits
    for i, j in enumerate(model.manifest["chain"]["joints"]):
        if j.get("type") == "prismatic":
            continue
        lo, hi = float(log.q[:, i].min()), float(log.q[:, i].max())
        lim = limits.get(j["name"], {})
        if "lower" in lim and "upper" in lim:
            span = lim["upper"] - lim["lower"]
            far = lo < lim["lower"] - 0.5 * span or hi > lim["upper"] + 0.5 * span
            where = f"its limits [{lim['lower']:.4g}, {lim['upper']:.4g}]"
        else:
            far, where = max(abs(lo), abs(hi)) > 4 * math.pi, "4 pi"
        if far:
            out.append(f"joint {j['name']}'s q reaches [{lo:.4g}, {hi:.4g}] rad, far beyond "
                       f"{where}: is q in radians (not degrees)?")
    return out


def _read_logs(model: RobotModel, logs: Log | str | Path | list) -> tuple[list[Log], list[dict]]:
    """Each log read (a path) and on an even clock
    (:func:`forcectrl.identification.logprep.regularize`),
    with what was found and done."""
    items = list(logs) if isinstance(logs, list | tuple) else [logs]
    if not items:
        raise LogError("no log given")
    out, clocks = [], []
    seen: dict[str, str] = {}
    for item in items:
        log = item if isinstance(item, Log) else read_log(item, model.n)
        check_log(log, model.n, even=False)
        key = _log_digest(log)
        if key in seen:
            raise LogError(f"{log.source}: the same samples as {seen[key]} (the same file "
                           f"given twice, or a copy of it): stacked twice, a log makes the "
                           f"standard deviations sqrt(2) too small; give it once")
        seen[key] = log.source
        even, clock = regularize(log)
        out.append(even)
        clocks.append({"log": log.source, **clock})
    return out, clocks


def _log_digest(log: Log) -> str:
    """The sha256 of a log's samples (t, q, tau and the rates it holds), whatever file or
    name they came from."""
    h = hashlib.sha256()
    for a in (log.t, log.q, log.tau, log.qd, log.qdd):
        h.update(b"-" if a is None else np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()


def _calibrated(log: Log, sensor: Sensor) -> Log:
    """The log with the sensor's offsets taken off its torques, and its delay applied."""
    tau = log.tau - np.asarray(sensor.offsets)
    return shift(Log(log.t, log.q, tau, log.qd, log.qdd, log.source), sensor.delay)


def _delay(model: RobotModel, logs: list[Log], cutoff: float | None, opts: IdentifyOptions,
           offsets: bool) -> tuple[float, list[dict], list[str]]:
    """The delay given, or (``auto``) the one of least OLS residual over the scan, and what
    the user should know of it.

    The scan is -``max_delay`` ... ``max_delay`` in whole samples. A minimum at its edge is
    no minimum: the scan widens, doubling, on a coarse grid of about 80 shifts, up to
    :data:`MAX_DELAY` or a quarter of the shortest log, and is refined to the sample around
    the coarse minimum; a minimum still at the edge is said, with how to widen it."""
    if opts.delay != "auto":
        return float(opts.delay), [], []
    h = max(float(np.median(np.diff(log.t))) for log in logs)
    preps = [prepare(log, cutoff, opts.order, offsets) for log in logs]

    def scan(shifts: range) -> list[tuple[int, float]]:
        rss, yy = delay_scan(model, preps, shifts)
        return list(zip(shifts, np.sqrt(rss / np.maximum(yy, 1e-300)).tolist(), strict=True))

    S = max(1, round(opts.max_delay / h))
    points = scan(range(-S, S + 1))
    best = min(points, key=lambda p: p[1])[0]
    limit = max(S, min(round(MAX_DELAY / h), min(p.samples for p in preps) // 4))
    while abs(best) == S and S < limit:
        S = min(2 * S, limit)
        stride = max(1, S // 40)
        coarse = scan(range(-S, S + 1, stride))
        best = min(coarse, key=lambda p: p[1])[0]
        points += coarse
        if abs(best) < S - stride or S == limit:
            fine = scan(range(max(best - stride, -S), min(best + stride, S) + 1))
            points += fine
            best = min(fine, key=lambda p: p[1])[0]
    curve = [{"delay": k * h, "relative_error": r}
             for k, r in sorted(dict(points).items())]
    notes = []
    if abs(best) >= S:
        notes.append(f"--delay auto: the least residual sits at the edge of the scan, "
                     f"{best * h:+g} s, the widest this log allows (a quarter of its length, "
                     f"at most {MAX_DELAY:g} s): the true delay may lie beyond it; give it "
                     f"with --delay SECONDS, or a longer log")
    elif S > round(opts.max_delay / h):
        notes.append(f"--delay auto: the least residual lay beyond the first scan's "
                     f"+-{opts.max_delay:g} s; the scan widened to +-{S * h:g} s and found "
                     f"{best * h:+g} s")
    return best * h, curve, notes


def _applied_delay(logs: list[Log], delay: float) -> tuple[float, list[str]]:
    """The delay as :func:`forcectrl.identification.logprep.shift` applies it, in whole
    samples of each log's clock, and a note where that is not the delay asked for."""
    if delay == 0 or not logs:
        return delay, []
    s, h = delay_samples(logs[0], delay)
    applied = s * h
    if abs(applied - delay) <= 1e-9 * h:
        return delay, []
    return applied, [f"the delay {delay:g} s is applied in whole samples of the log's clock: "
                     f"{s} of {h:g} s, {applied:g} s, which is what is recorded"]


def identify(model: RobotModel, log: Log | str | Path | list, method: str = "lmi",
             options: IdentifyOptions | None = None, check_realisable: bool = True,
             progress: Callable[[int, int], None] | None = None,
             sensor: Sensor | None = None) -> Identification:
    """Identify ``model``'s parameters from one log or several (see the module docstring).

    Parameters
    ----------
    model : RobotModel
        The generated model whose kinematics the log belongs to; its parameters are the
        prior of ``lmi``.
    log : Log or path, or a list of them
        The measurements (:func:`read_log` for a file), as recorded: each is put on an even
        clock on its own (:func:`forcectrl.identification.logprep.regularize`), filtered with its
        own
        edges, and the stacks are joined.
    method : {"lmi", "ols", "wls", "all"}
        Overrides ``options.method``; ``all`` solves the three on the same stack (the
        result is the LMI's; :attr:`Identification.estimates` holds each).
    options : IdentifyOptions, optional
        Filter, offsets, delay, margin, regularisation, condition limit.
    check_realisable : bool
        Also check whether the OLS estimate is physically realisable (an SDP feasibility
        problem).
    progress : callable, optional
        ``progress(samples_done, samples)`` as the stack is built.
    sensor : Sensor, optional
        A known calibration (:mod:`forcectrl.identification.sensor`): its offsets are taken off the
        torques and its delay applied; nothing of the sensor is estimated then.

    Raises
    ------
    LogError
        A log that cannot be used (columns, values, a clock with a gap, too few samples,
        poor excitation, torques that are zero), or a fit the solver could not make.
    """
    c0 = time.process_time()
    opts = options or IdentifyOptions()
    opts.check()
    if method not in (*METHODS, "all"):
        raise LogError(f"method must be one of {', '.join(METHODS)} or all, got {method!r}")
    ready = _ready(model, log, opts, sensor)
    st = combine(_stacks(model, ready.preps, progress))
    off = _significant_offsets(model, st, opts, ready) if ready.offsets else []
    est = _estimate(model, st, METHODS if method == "all" else (method,), opts, ready.source,
                    off)
    main = est["lmi" if method == "all" else method]
    realisable = None
    if check_realisable:
        # in the prior's units, as the fit: the same problem whatever the torques' unit
        realisable = _lmi(None, None, model.base_parameters.map, model.parameters.values,
                          model.n, 0.0, 0.0, beta=est["ols_beta"] / est["scale"]) is not None
    return _result(model, "lmi" if method == "all" else method, ready, st, est, main, off,
                   realisable, sensor, time.process_time() - c0)


#: an offset estimate below this many of its standard deviations is noise: left at 0
SIGNIFICANT = 3.0


def _significant_offsets(model: RobotModel, st: Stack, opts: IdentifyOptions, ready: _Ready
                         ) -> list[int]:
    """The joints whose offset is estimated: those the arm's torques cannot mimic
    (:func:`forcectrl.identification.observability.offset_joints`) whose OLS estimate is over
    :data:`SIGNIFICANT` standard deviations. An offset within its noise only trades with the
    parameters (gravity's, on a short log), so it is left at 0."""
    can = offset_joints(model)
    if not can:
        return []
    first = _estimate(model, st, ("ols",), opts, ready.source, can)["ols"]
    return [j for j in can if abs(first["offsets"][j]) > SIGNIFICANT * first["offsets_std"][j]]


@dataclass(frozen=True)
class _Ready:
    """The logs prepared for the stack, and what was found and chosen on the way."""

    preps: list[Prepared]
    clocks: list[dict]
    source: str
    cutoff: float | None
    cutoff_source: str
    delay: float
    scan: list[dict]
    offsets: bool
    notes: list[str] = field(default_factory=list)


def _ready(model: RobotModel, log: Log | str | Path | list, opts: IdentifyOptions,
           sensor: Sensor | None) -> _Ready:
    """Read, regularise and calibrate the logs, choose the cutoff and the delay, prepare."""
    logs, clocks = _read_logs(model, log)
    source = ", ".join(lg.source for lg in logs)
    if sensor is not None:
        logs = [_calibrated(lg, sensor) for lg in logs]
    pb = len(model.base_parameters.names)
    filtered = any(lg.qd is None or lg.qdd is None for lg in logs)
    cutoff, cutoff_source = ((float(opts.cutoff), "given") if opts.cutoff is not None
                             else default_cutoff(logs) if filtered else (None, "none"))
    use_offsets = opts.offsets and sensor is None
    delay, scan, notes = ((sensor.delay, [], []) if sensor is not None
                          else _delay(model, logs, cutoff, opts, use_offsets))
    delay, rounded = _applied_delay(logs, delay)
    notes += rounded
    if sensor is None:
        logs = [shift(lg, delay) for lg in logs]
    preps = []
    for lg in logs:
        if lg.t.size < pb:
            raise LogError(f"{lg.source}: {lg.t.size} samples; the {pb} base parameters need "
                           f"at least {pb}")
        preps.append(prepare(lg, cutoff, opts.order, use_offsets))
    total = sum(p.samples for p in preps)
    if total < pb:
        raise LogError(f"{source}: {total} samples are left after the filter's ends; the "
                       f"{pb} base parameters need at least {pb}")
    return _Ready(preps, clocks, source, cutoff, cutoff_source, delay, scan, use_offsets,
                  notes)


def _result(model: RobotModel, method: str, ready: _Ready, st: Stack, est: dict, main: dict,
            off: list[int], realisable: bool | None, sensor: Sensor | None,
            seconds: float) -> Identification:
    """The :class:`Identification` of an estimate: residuals, the sensor found, warnings."""
    n, x, theta = model.n, main["x"], main["theta"]
    eig = ([float(np.linalg.eigvalsh(J).min()) for J in pseudo_inertias(theta, n)]
           if theta is not None else [])
    rss = st.rss(x)
    offsets = (main["offsets"] if ready.offsets else
               sensor.offsets if sensor is not None else np.zeros(n))
    found = Sensor(tuple(model.joint_names), tuple(float(v) for v in offsets), ready.delay)
    warn = list(ready.notes) + [w for p in ready.preps for w in log_warnings(model, p.log)]
    warn += _unit_warnings(model, est["scale"])
    if ready.offsets:
        can = offset_joints(model)
        mimic = [model.joint_names[j] for j in range(n) if j not in can]
        if mimic:
            warn.append(f"no offset is estimated on {', '.join(mimic)}: the arm's own torques "
                        f"there include a constant (gravity along a prismatic joint), which "
                        f"an offset cannot be told from")

    return Identification(
        method, main["beta"], main["std"], theta, est["cond"], st.samples,
        np.sqrt(rss / st.samples), float(math.sqrt(rss.sum() / st.y_squared.sum())),
        realisable, eig, seconds, ready.cutoff, _figure_data(model, ready.preps, x),
        main["solver"], est["weak"], est["scale"], warn,
        main["offsets"] if ready.offsets else None,
        main["offsets_std"] if ready.offsets else None, ready.delay, ready.scan, ready.clocks,
        ready.cutoff_source, {m: est[m] for m in METHODS if m in est}, found,
        [model.joint_names[j] for j in off])


def _stacks(model: RobotModel, preps: list[Prepared],
            progress: Callable[[int, int], None] | None) -> list[Stack]:
    """Each prepared log's stack, the progress counted over all of them."""
    total, done, out = sum(p.samples for p in preps), 0, []
    for prep in preps:
        tick = None if progress is None else (lambda k, _t, d=done: progress(d + k, total))
        out.append(stack(model, prep, tick))
        done += prep.samples
    return out








