"""Identification of a generated model's dynamic parameters from measured joint torques.

The measured torques are linear in the parameters: ``tau = Y(q, qd, qdd) theta =
Y_b(q, qd, qdd) beta`` (:mod:`forcectrl.parameters`). From a log of q and tau:

1. velocities and accelerations missing from the log are estimated by a zero-phase
   Butterworth low-pass (``scipy.signal.filtfilt``) of q and central differences; tau goes
   through the same filter, so that nothing shifts in time; the ends, where the filter
   starts, are dropped;
2. the base regressor is stacked over the samples (batched calls of the generated C),
   ``W beta = y``; directions of beta the torques barely see
   (:func:`forcectrl.observability.weak_directions`, none on the shipped arms) are taken
   from the prior, ``beta = beta_prior + T u``, and u is estimated;
3. one of:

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

Examples
--------
>>> import numpy as np
>>> from forcectrl import load_model
>>> from forcectrl.identify import Log, identify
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

import csv
import io
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import scipy.signal

from forcectrl.model import RobotModel
from forcectrl.observability import weak_directions
from forcectrl.safeio import read_bounded

__all__ = [
    "METHODS",
    "Identification",
    "IdentifyOptions",
    "Log",
    "LogError",
    "Prepared",
    "identify",
    "predict",
    "prepare",
    "pseudo_inertias",
    "read_log",
    "regressor_stack",
    "relative_error",
    "validate",
]

METHODS = ("lmi", "ols", "wls")
#: largest log file read (bytes)
MAX_LOG_BYTES = 512 << 20


class LogError(ValueError):
    """A log that cannot be used: the message names the file, column or sample."""


@dataclass(frozen=True)
class Log:
    """Measured samples: t (N,), q and tau (N, n), optionally qd and qdd (N, n)."""

    t: np.ndarray
    """Sample times (s), increasing, evenly spaced."""
    q: np.ndarray
    """Joint positions."""
    tau: np.ndarray
    """Joint torques (forces for prismatic joints)."""
    qd: np.ndarray | None = None
    """Joint velocities, if measured."""
    qdd: np.ndarray | None = None
    """Joint accelerations, if measured."""
    source: str = "log"
    """Where it came from, for messages."""


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of :func:`identify`."""

    method: str = "lmi"
    """``lmi`` (physically consistent standard parameters), ``ols`` or ``wls``."""
    cutoff: float | None = None
    """Low-pass cutoff (Hz) of q and tau; default min(20 Hz, 0.2 x the sample rate)."""
    order: int = 4
    """Butterworth filter order."""
    margin: float = 1e-6
    """Smallest pseudo-inertia eigenvalue of an LMI estimate (kg m^2)."""
    regularization: float = 1e-5
    """Weight of the pull towards the prior, relative to the data term's scale."""
    max_condition: float = 1e4
    """Refuse an excitation whose stacked base regressor is worse conditioned."""

    def check(self) -> None:
        """Raise LogError naming a setting out of its range."""
        if self.method not in METHODS:
            raise LogError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        for name, lo, hi in (("margin", 0.0, 1.0), ("regularization", 0.0, 1e6),
                             ("max_condition", 1.0, 1e12)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise LogError(f"{name} must be {lo:g} ... {hi:g}, got {v!r}")
        if self.cutoff is not None and not (math.isfinite(self.cutoff) and self.cutoff > 0):
            raise LogError(f"cutoff must be a positive frequency (Hz), got {self.cutoff!r}")
        if not (isinstance(self.order, int) and 1 <= self.order <= 10):
            raise LogError(f"order must be 1 ... 10, got {self.order!r}")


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
    """t, measured and predicted tau of the samples used (for figures)."""
    solver_status: str | None = None
    """Clarabel's status for ``lmi`` (``optimal``, or ``optimal_inaccurate`` when it stopped
    short of the tolerances, 1e-9)."""
    weak: list[str] = field(default_factory=list)
    """Base parameters in directions the torques barely see
    (:func:`forcectrl.observability.weak_directions`): those directions are taken from the prior,
    and the condition number is that of the rest."""


def _columns(header: list[str], n: int, source: str) -> dict[str, list[int]]:
    names = [h.strip() for h in header]
    want = {"t": ["t"], "q": [f"q{i + 1}" for i in range(n)],
            "tau": [f"tau{i + 1}" for i in range(n)]}
    opt = {"qd": [f"qd{i + 1}" for i in range(n)], "qdd": [f"qdd{i + 1}" for i in range(n)]}
    known = {c for cols in (*want.values(), *opt.values()) for c in cols}
    extra = [c for c in names if c not in known]
    if extra:
        raise LogError(f"{source}: column {extra[0]!r} is not one of t, q1..q{n}, tau1..tau{n}, "
                       f"qd1..qd{n}, qdd1..qdd{n} (the model has n = {n} joints)")
    if len(set(names)) != len(names):
        raise LogError(f"{source}: a column name appears twice")
    out = {}
    for key, cols in want.items():
        missing = [c for c in cols if c not in names]
        if missing:
            raise LogError(f"{source}: column {missing[0]} is missing (the model has n = {n} "
                           f"joints: t, q1..q{n}, tau1..tau{n})")
        out[key] = [names.index(c) for c in cols]
    for key, cols in opt.items():
        present = [c for c in cols if c in names]
        if present and len(present) != n:
            raise LogError(f"{source}: {key} columns must be all of {cols[0]}..{cols[-1]} or none")
        if present:
            out[key] = [names.index(c) for c in cols]
    return out


def _read_csv(data: bytes, n: int, source: str) -> dict[str, np.ndarray]:
    text = data.decode("utf-8", errors="strict")
    lines = text.splitlines()
    if not lines:
        raise LogError(f"{source}: empty file")
    header = next(csv.reader([lines[0]]))
    cols = _columns(header, n, source)
    try:
        arr = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise LogError(f"{source}: not a table of numbers ({str(exc).splitlines()[0]})") from None
    if arr.shape[1] != len(header):
        raise LogError(f"{source}: {arr.shape[1]} values per row, the header names "
                       f"{len(header)} columns")
    return {k: arr[:, idx] if k != "t" else arr[:, idx[0]] for k, idx in cols.items()}


def _read_npz(data: bytes, n: int, source: str) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            got = {k: np.asarray(z[k], dtype=float) for k in z.files}
    except (ValueError, OSError) as exc:
        raise LogError(f"{source}: not a readable NPZ ({exc})") from None
    for k in ("t", "q", "tau"):
        if k not in got:
            raise LogError(f"{source}: array {k!r} is missing (t, q, tau; optionally qd, qdd)")
    extra = sorted(set(got) - {"t", "q", "tau", "qd", "qdd"})
    if extra:
        raise LogError(f"{source}: array {extra[0]!r} is not one of t, q, tau, qd, qdd")
    N = got["t"].shape[0] if got["t"].ndim == 1 else -1
    for k, v in got.items():
        shape = (N,) if k == "t" else (N, n)
        if v.shape != shape:
            raise LogError(f"{source}: {k} has shape {v.shape}, expected {shape} (n = {n})")
    return got


def read_log(path: str | Path, n: int) -> Log:
    """Read a CSV (header ``t, q1..qn, tau1..taun``, optionally ``qd*``, ``qdd*``) or NPZ
    (``t, q, tau``, optionally ``qd, qdd``) log of an n-joint arm, checked.

    Raises
    ------
    LogError
        Wrong columns for n, non-finite values, t not increasing or uneven, too large.
    """
    path = Path(path)
    source = str(path)
    try:
        data = read_bounded(path, MAX_LOG_BYTES)
    except OSError as exc:  # unreadable, not a regular file, larger than MAX_LOG_BYTES
        raise LogError(f"{source}: cannot be read ({exc.strerror or exc})") from None
    got = (_read_npz(data, n, source) if data[:4] == b"PK\x03\x04"
           else _read_csv(data, n, source))
    log = Log(got["t"], got["q"], got["tau"], got.get("qd"), got.get("qdd"), source)
    check_log(log)
    return log


def check_log(log: Log) -> None:
    """Raise LogError for NaN or inf, or t that is not increasing and evenly spaced."""
    for k in ("t", "q", "tau", "qd", "qdd"):
        v = getattr(log, k)
        if v is None:
            continue
        bad = np.argwhere(~np.isfinite(v))
        if bad.size:
            row = int(bad[0][0])
            raise LogError(f"{log.source}: {k} is not finite at sample {row} "
                           f"(t = {log.t[row] if np.isfinite(log.t[row]) else 'nan'})")
    if log.t.size < 2:
        raise LogError(f"{log.source}: {log.t.size} samples")
    dt = np.diff(log.t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise LogError(f"{log.source}: t is not increasing at sample {k + 1} "
                       f"(t = {log.t[k + 1]:g} after {log.t[k]:g})")
    h = float(np.median(dt))
    if np.max(np.abs(dt - h)) > 1e-3 * h:
        k = int(np.argmax(np.abs(dt - h)))
        raise LogError(f"{log.source}: t is unevenly spaced at sample {k + 1} (step "
                       f"{dt[k]:g} s, the median step is {h:g} s); resample the log first")


def _lowpass(x: np.ndarray, cutoff: float, rate: float, order: int) -> np.ndarray:
    sos = scipy.signal.butter(order, cutoff, fs=rate, output="sos")
    return scipy.signal.sosfiltfilt(sos, x, axis=0)


@dataclass(frozen=True)
class Prepared:
    """A log ready for the regressor (:func:`prepare`)."""

    t: np.ndarray
    """Sample times."""
    q: np.ndarray
    """Joint positions (low-passed)."""
    qd: np.ndarray
    """Velocities."""
    qdd: np.ndarray
    """Accelerations."""
    tau: np.ndarray
    """Torques, filtered as the regressor's columns are."""
    cutoff: float | None
    """The low-pass cutoff (Hz); None: measured qd, qdd were used unfiltered."""
    filter: Any = None
    """The zero-phase filter applied along time to tau and to every regressor column, then
    the ends dropped (None: identity)."""


def prepare(log: Log, cutoff: float | None = None, order: int = 4) -> Prepared:
    """The log ready for the regressor.

    Measured qd and qdd are used as they are. Missing ones come from the low-passed q by
    central differences. Then the regressor and tau both go through the same zero-phase
    low-pass (Gautier's parallel filtering: the relation ``tau = Y_b beta`` is linear, so
    it holds for the filtered sides, where the noise is smaller, also across the steps of
    the Coulomb law that a filtered tau alone would smear), and ``ceil(6 rate / cutoff)``
    samples are dropped at each end (:data:`_EDGE` periods of the cutoff, where the
    filter's start-up still shows in the second derivative: 2e-5 rad/s^2 on a Puma 560
    excitation at 1 kHz, 20 Hz).
    """
    h = float(np.median(np.diff(log.t)))
    rate = 1.0 / h
    if log.qd is not None and log.qdd is not None:
        return Prepared(log.t, log.q, log.qd, log.qdd, log.tau, None)
    fc = min(20.0, 0.2 * rate) if cutoff is None else float(cutoff)
    if not 0 < fc < 0.5 * rate:
        raise LogError(f"{log.source}: the cutoff {fc:g} Hz must be between 0 and half the "
                       f"sample rate ({0.5 * rate:g} Hz)")
    drop = math.ceil(_EDGE * rate / fc)
    if log.t.size <= 2 * drop + 3 * (order + 1):
        raise LogError(f"{log.source}: {log.t.size} samples are too few to filter at "
                       f"{fc:g} Hz (the filter's ends drop {drop} samples each)")
    sos = scipy.signal.butter(order, fc, fs=rate, output="sos")
    keep = slice(drop, log.t.size - drop)

    def filt(x: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            return scipy.signal.sosfiltfilt(sos, x, axis=0)[keep]

    with np.errstate(all="ignore"):  # overflow is checked below, by name
        q = scipy.signal.sosfiltfilt(sos, log.q, axis=0)
        qd = (scipy.signal.sosfiltfilt(sos, log.qd, axis=0) if log.qd is not None
              else np.gradient(q, h, axis=0))
        qdd = np.gradient(qd, h, axis=0)
    out = Prepared(log.t[keep], q, qd, qdd, filt(log.tau), fc, filt)
    for name in ("q", "qd", "qdd", "tau"):
        if not np.all(np.isfinite(getattr(out, name))):
            raise LogError(f"{log.source}: {name} overflows when filtered and differentiated "
                           f"(q up to {np.abs(log.q).max():.3g}, tau up to "
                           f"{np.abs(log.tau).max():.3g}): not a joint trajectory")
    return out


def pseudo_inertias(theta: np.ndarray, n: int) -> list[np.ndarray]:
    """Each link's 4x4 pseudo-inertia ``[[tr(I)/2 1 - I, h], [h^T, m]]`` from theta."""
    out = []
    for i in range(n):
        t = theta[13 * i:13 * (i + 1)]
        m, h = t[0], t[1:4]
        ixx, ixy, iyy, ixz, iyz, izz = t[4:10]
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        S = 0.5 * np.trace(I) * np.eye(3) - I
        out.append(np.block([[S, h[:, None]], [h[None, :], np.array([[m]])]]))
    return out


def relative_error(tau: np.ndarray, predicted: np.ndarray) -> float:
    """``||tau - predicted|| / ||tau||`` (Frobenius, over all samples and joints)."""
    return float(np.linalg.norm(tau - predicted) / np.linalg.norm(tau))


#: periods of the cutoff frequency dropped at each end of a filtered log
_EDGE = 6
#: Clarabel's tolerances (tighter than its defaults: the estimates are compared to 1e-6)
_TOL = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9}


def _lmi(RK: np.ndarray | None, z: np.ndarray | None, K: np.ndarray, prior: np.ndarray,
         n: int, margin: float, weight: float, beta: np.ndarray | None = None,
         status: list[str] | None = None) -> np.ndarray | None:
    """The LMI problem: argmin ||R K theta - z||^2 + weight ||theta - prior||^2 over
    physically consistent theta, with ``W = Q R`` and ``z = Q^T y`` (the same minimiser as
    ``||W K theta - y||^2``); or, with ``beta``, any consistent theta with K theta = beta
    (None when there is none)."""
    import cvxpy as cp

    p = K.shape[1]
    theta = cp.Variable(p)
    cons = []
    for i in range(n):
        t = theta[13 * i:13 * (i + 1)]
        I = cp.bmat([[t[4], t[5], t[7]], [t[5], t[6], t[8]], [t[7], t[8], t[9]]])
        S = 0.5 * cp.trace(I) * np.eye(3) - I
        h = cp.reshape(t[1:4], (3, 1), order="F")
        J = cp.bmat([[S, h], [h.T, cp.reshape(t[0], (1, 1), order="F")]])
        cons += [0.5 * (J + J.T) >> (margin * np.eye(4)), t[10] >= 0, t[11] >= 0, t[12] >= 0]
    if beta is not None:
        scale = np.maximum(np.abs(beta), 1e-9)
        prob = cp.Problem(cp.Minimize(cp.sum_squares(cp.multiply(1 / scale, K @ theta - beta))),
                          cons)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.CLARABEL, **_TOL)
        ok = prob.status in ("optimal", "optimal_inaccurate") and prob.value < 1e-10 * len(beta)
        return theta.value if ok else None
    status = [] if status is None else status
    s = float(np.linalg.norm(z)) or 1.0
    obj = cp.sum_squares((RK @ theta - z) / s) + weight * cp.sum_squares(theta - prior)
    prob = cp.Problem(cp.Minimize(obj), cons)
    with warnings.catch_warnings():  # "may be inaccurate": the status says so, and is reported
        warnings.simplefilter("ignore", UserWarning)
        prob.solve(solver=cp.CLARABEL, **_TOL)
    status.append(str(prob.status))
    if theta.value is None:
        raise LogError(f"the physically consistent fit failed ({prob.status})")
    return np.asarray(theta.value)


def _triangular(W: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R and z = Q^T y of ``W = Q R``, from the R factor of ``[W, y]`` alone (Q is never
    formed): ``||W x - y||^2 = ||R x - z||^2 + const``."""
    p = W.shape[1]
    Ra = scipy.linalg.qr(np.column_stack([W, y]), mode="r", check_finite=False)[0]
    return Ra[:p, :p], Ra[:p, p]


def regressor_stack(model: RobotModel, prep: Prepared) -> np.ndarray:
    """The base regressor at the prepared samples, (N, n, p_b), through the same filter as
    the prepared tau (:func:`prepare`)."""
    W3 = model.base_regressor(prep.q, prep.qd, prep.qdd)
    return W3 if prep.filter is None else prep.filter(W3)


def _estimate(model: RobotModel, W: np.ndarray, y: np.ndarray, method: str,
              opts: IdentifyOptions, source: str) -> dict:
    """The estimate of ``W beta = y`` by ``method``: beta, the OLS beta, theta (lmi), the
    standard deviations, cond, the solver's status and the weak base parameters."""
    base, prior = model.base_parameters, model.parameters.values
    n = model.n
    tau = y.reshape(-1, n)
    # beta = prior + T u: u the identifiable combinations (T = 1 unless some are weak)
    weak = weak_directions(model)
    T, beta_prior = weak.T, base.values
    A, y0 = W @ T, y - W @ beta_prior
    R, z = _triangular(A, y0)  # one factorisation: condition, estimate and covariance
    sv = np.linalg.svd(R, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if not cond <= opts.max_condition:
        raise LogError(f"{source}: the excitation is too poor: the stacked base regressor "
                       f"has condition number {cond:.3g} > {opts.max_condition:.3g} (some base "
                       f"parameters are not excited; use forcectrl excite)")
    beta_ols = beta_prior + T @ scipy.linalg.solve_triangular(R, z)
    beta, weights, Rw = beta_ols, np.ones(n), R
    if method == "wls":
        r = (y - W @ beta_ols).reshape(-1, n)
        weights = 1.0 / np.maximum(r.std(axis=0), 1e-12 * np.abs(tau).max())
        w = np.tile(weights, tau.shape[0])
        Rw, zw = _triangular(A * w[:, None], y0 * w)
        beta = beta_prior + T @ scipy.linalg.solve_triangular(Rw, zw)
    theta, solver = None, []
    if method == "lmi":
        # the data term ||W K theta - y||^2 through W's R factor: with T = 1 that is R, and
        # Q^T y = z + R prior; with weak directions W is factorised on its own
        Rf, zf = (R, z + R @ beta_prior) if not weak.names else _triangular(W, y)
        RK = Rf @ base.map
        scale = float(np.mean(np.sum(RK ** 2, axis=0))) or 1.0
        s = float(zf @ zf) or 1.0
        theta = _lmi(RK, zf, base.map, prior, n, opts.margin, opts.regularization * scale / s,
                     status=solver)
        beta = base.map @ theta
    resid = (y - W @ beta).reshape(-1, n)
    dof = max(W.shape[0] - T.shape[1], 1)
    s2 = float(np.sum((resid * weights) ** 2)) / dof
    Rinv = scipy.linalg.solve_triangular(Rw, np.eye(T.shape[1]))
    cov = s2 * (T @ Rinv @ Rinv.T @ T.T)  # s^2 T (A^T A)^-1 T^T, A = W T = Q R
    return {"beta": beta, "beta_ols": beta_ols, "theta": theta,
            "std": np.sqrt(np.maximum(np.diag(cov), 0)), "cond": cond,
            "solver": solver[0] if solver else None, "weak": list(weak.names)}


def identify(model: RobotModel, log: Log | str | Path, method: str = "lmi",
             options: IdentifyOptions | None = None, check_realisable: bool = True
             ) -> Identification:
    """Identify ``model``'s parameters from ``log`` (see the module docstring).

    Parameters
    ----------
    model : RobotModel
        The generated model whose kinematics the log belongs to; its parameters are the
        prior of ``lmi``.
    log : Log or path
        The measurements (:func:`read_log` for a file).
    method : {"lmi", "ols", "wls"}
        Overrides ``options.method``.
    options : IdentifyOptions, optional
        Filter, margin, regularisation, condition limit.
    check_realisable : bool
        Also check whether the OLS estimate is physically realisable (an SDP feasibility
        problem).

    Raises
    ------
    LogError
        A log that cannot be used (columns, values, too few samples, poor excitation).
    """
    c0 = time.process_time()
    opts = options or IdentifyOptions()
    opts.check()
    if method not in METHODS:
        raise LogError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if not isinstance(log, Log):
        log = read_log(log, model.n)
    check_log(log)
    base = model.base_parameters
    prior = model.parameters.values
    pb, n = len(base.names), model.n
    if log.t.size < pb:
        raise LogError(f"{log.source}: {log.t.size} samples; the {pb} base parameters need at "
                       f"least {pb}")
    prep = prepare(log, opts.cutoff, opts.order)
    t, tau, fc = prep.t, prep.tau, prep.cutoff
    if t.size < pb:
        raise LogError(f"{log.source}: {t.size} samples are left after the filter's ends; the "
                       f"{pb} base parameters need at least {pb}")
    W = regressor_stack(model, prep).reshape(-1, pb)
    y = tau.reshape(-1)
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(y))):
        raise LogError(f"{log.source}: the regressor overflows on these samples (q, qd or qdd "
                       f"far beyond a joint's range)")
    est = _estimate(model, W, y, method, opts, log.source)
    beta, beta_ols, theta = est["beta"], est["beta_ols"], est["theta"]
    realisable = None
    if check_realisable:
        realisable = _lmi(None, None, base.map, prior, n, 0.0, 0.0, beta=beta_ols) is not None
    eig = ([float(np.linalg.eigvalsh(J).min()) for J in pseudo_inertias(theta, n)]
           if theta is not None else [])
    pred = (W @ beta).reshape(-1, n)
    return Identification(method, beta, est["std"], theta, est["cond"], int(t.size),
                          np.sqrt(np.mean((tau - pred) ** 2, axis=0)),
                          relative_error(tau, pred), realisable, eig,
                          time.process_time() - c0, fc,
                          {"t": t, "tau": tau, "predicted": pred}, est["solver"],
                          est["weak"])


def predict(model: RobotModel, log: Log, beta: np.ndarray, options: IdentifyOptions | None = None
            ) -> tuple[Prepared, np.ndarray]:
    """The log prepared as :func:`identify` does, and the torques ``Y_b beta`` predicted there
    (filtered in the same way), (N, n)."""
    opts = options or IdentifyOptions()
    check_log(log)
    prep = prepare(log, opts.cutoff, opts.order)
    return prep, regressor_stack(model, prep) @ np.asarray(beta, dtype=float)


def validate(model: RobotModel, log: Log | str | Path, beta: np.ndarray,
             options: IdentifyOptions | None = None) -> float:
    """The relative torque error ``||tau - Y_b beta|| / ||tau||`` of base parameters ``beta``
    on a second log (a validation trajectory), prepared as :func:`identify` does."""
    if not isinstance(log, Log):
        log = read_log(log, model.n)
    prep, pred = predict(model, log, beta, options)
    return relative_error(prep.tau, pred)
