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
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.linalg
import scipy.signal

from forcectrl.identification.logfile import Log, LogError, check_log, read_log
from forcectrl.identification.logprep import bandwidth, delay_samples, regularize, shift
from forcectrl.identification.observability import offset_joints, scaled_condition, weak_directions
from forcectrl.identification.sensor import MAX_DELAY, Sensor
from forcectrl.model.loader import RobotModel
from forcectrl.model.parameters import pseudo_inertia

__all__ = [
    "METHODS",
    "Identification",
    "IdentifyOptions",
    "Log",
    "LogError",
    "Prepared",
    "Stack",
    "check_log",
    "combine",
    "default_cutoff",
    "delay_scan",
    "edge",
    "identify",
    "log_warnings",
    "prepare",
    "pseudo_inertias",
    "read_log",
    "relative_error",
    "stack",
    "transient",
    "validate",
    "validation",
    "validation_errors",
    "validation_stack",
    "zero_phase_kernel",
]

METHODS = ("lmi", "ols", "wls")
#: bytes of the base regressor of one block (the filter's working copies come on top)
BLOCK_BYTES = 32 << 20
#: samples of the torque and prediction kept for the figure at most
FIGURE_SAMPLES = 50_000
#: torques below this fraction of what the prior predicts are no measurement
_NEAR_ZERO = 1e-6
#: a torque scale outside [1 / _UNIT_WARN, _UNIT_WARN] is worth a warning about units
_UNIT_WARN = 5.0


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of :func:`identify`."""

    method: str = "lmi"
    """``lmi`` (physically consistent standard parameters), ``ols`` or ``wls``."""
    cutoff: float | None = None
    """Low-pass cutoff (Hz) of q and tau; default :data:`BAND_MARGIN` times the band of the
    excitation (:func:`forcectrl.identification.logprep.bandwidth`), within 1 Hz ... min(20 Hz, 0.2
    x the
    sample rate)."""
    order: int = 4
    """Butterworth filter order."""
    margin: float = 1e-6
    """Smallest pseudo-inertia eigenvalue of an LMI estimate (kg m^2, in the prior's units)."""
    regularization: float = 1e-5
    """Weight of the pull towards the prior, relative to the data term's scale."""
    max_condition: float = 1e4
    """Refuse an excitation whose stacked base regressor, its columns scaled to unit norm
    (:func:`forcectrl.identification.observability.scaled_condition`), is worse conditioned."""
    offsets: bool = True
    """Estimate a constant torque offset per joint with the parameters (a sensor's
    calibration, :mod:`forcectrl.identification.sensor`)."""
    delay: float | str = 0.0
    """How far the states lag the torques (s), or ``auto``: the delay that minimises the
    OLS residual over -``max_delay`` ... ``max_delay`` (:func:`delay_scan`)."""
    max_delay: float = 0.02
    """The range of the ``auto`` delay's scan (s)."""

    def check(self) -> None:
        """Raise LogError naming a setting out of its range."""
        if self.method not in METHODS:
            raise LogError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        for name, lo, hi in (("margin", 0.0, 1.0), ("regularization", 0.0, 1e6),
                             ("max_condition", 1.0, 1e12)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise LogError(f"{name} must be {lo:g} ... {hi:g}, got {v!r}")
        if self.cutoff is not None and not (isinstance(self.cutoff, int | float)
                                            and math.isfinite(self.cutoff) and self.cutoff > 0):
            raise LogError(f"cutoff must be a positive frequency (Hz), got {self.cutoff!r}")
        if isinstance(self.order, bool) or not (isinstance(self.order, int)
                                                and 1 <= self.order <= 10):
            raise LogError(f"order must be 1 ... 10, got {self.order!r}")
        if not isinstance(self.offsets, bool):
            raise LogError(f"offsets must be true or false, got {self.offsets!r}")
        d = self.delay
        if not (d == "auto" or (isinstance(d, int | float) and not isinstance(d, bool)
                                and math.isfinite(d) and abs(d) <= MAX_DELAY)):
            raise LogError(f"delay must be auto or seconds, |delay| <= {MAX_DELAY:g}, got "
                           f"{d!r}")
        if not (isinstance(self.max_delay, int | float) and 0 < self.max_delay <= MAX_DELAY):
            raise LogError(f"max_delay must be 0 ... {MAX_DELAY:g} s, got {self.max_delay!r}")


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


# ---------------------------------------------------------------------- preparation
#: the default cutoff is this many times the excitation's band
# (forcectrl.identification.logprep.bandwidth)
BAND_MARGIN = 10.0
#: the default cutoff's floor (Hz)
_MIN_CUTOFF = 1.0
#: samples are dropped at each end until the zero-phase filter's step response is within
#: this of 1 (the start-up the edge leaves in the filtered signals, measured on the filter)
_EDGE_TOL = 1e-4
#: Clarabel's tolerances (tighter than its defaults: the estimates are compared to 1e-6)
_TOL = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9}


def zero_phase_kernel(sos: np.ndarray, pad: int) -> np.ndarray:
    """The impulse response of the zero-phase filter ``sos`` (``sosfiltfilt``), centred
    at index ``2 pad`` of ``4 pad + 1`` samples (``pad``: its :func:`transient`)."""
    x = np.zeros(4 * pad + 1)
    x[2 * pad] = 1.0
    return scipy.signal.sosfiltfilt(sos, x, padlen=0)


def edge(sos: np.ndarray, tol: float = _EDGE_TOL, pad: int | None = None) -> int:
    """Samples from an end of a log after which the zero-phase filter ``sos``
    (``sosfiltfilt``) has settled: its step response stays within ``tol`` of 1. Measured on
    the filter (its kernel), so a low cutoff drops what it needs and no more (about 3.3
    periods of the cutoff for the 4th-order Butterworth at 1e-4). ``pad``: the filter's
    :func:`transient`, if known."""
    P = transient(sos) if pad is None else pad
    tail = np.abs(1.0 - np.cumsum(zero_phase_kernel(sos, P))[2 * P:])
    above = np.flatnonzero(tail > tol)
    return int(above[-1]) + 1 if above.size else 1


def transient(sos: np.ndarray, tol: float = 1e-14, cap: int = 1 << 24) -> int:
    """Samples after which the impulse response of the filter ``sos`` stays below ``tol``
    of its peak: how far a block's edge reaches into its rows (at most ``cap``: a log's
    length, beyond which the whole log is one block anyway)."""
    length = 256
    while True:
        x = np.zeros(length)
        x[0] = 1.0
        h = np.abs(scipy.signal.sosfilt(sos, x))
        peak = float(h.max())
        above = np.nonzero(h > tol * peak)[0]
        if above[-1] < length // 2:
            return min(int(above[-1]) + 1, cap)
        if length >= cap:
            return cap
        length *= 4


@dataclass(frozen=True)
class Prepared:
    """A log ready for the regressor (:func:`prepare`): the filter and the samples used.

    The filtered signals are computed block by block (:meth:`states`, :meth:`block`), never
    for the whole log at once.
    """

    log: Log
    """The log as read."""
    cutoff: float | None
    """The low-pass cutoff (Hz); None: measured qd, qdd were used unfiltered."""
    sos: np.ndarray | None
    """The Butterworth filter (second-order sections), or None."""
    keep: tuple[int, int]
    """First and past-the-last sample used (the filter's ends dropped)."""
    pad: int
    """Samples of the filter's transient (:func:`transient`; 0 without a filter)."""
    offsets: bool = False
    """Whether the regressor carries a constant column per joint (the sensor's offsets,
    after the base parameters)."""

    @cached_property
    def noise_gain(self) -> float:
        """``sum(h^2)`` of the zero-phase filter's impulse response h: the share of white
        noise's variance it passes (1 without a filter; 0.01 at 5 Hz and 1 kHz)."""
        if self.sos is None:
            return 1.0
        return float(np.sum(zero_phase_kernel(self.sos, self.pad) ** 2))

    @property
    def samples(self) -> int:
        """Samples used."""
        return self.keep[1] - self.keep[0]

    @property
    def t(self) -> np.ndarray:
        """Times of the samples used."""
        return self.log.t[self.keep[0]:self.keep[1]]

    def _window(self, a: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
        """q, qd, qdd on the rows [w0, w1) around [a, b) that a block's filter needs, from
        the raw q over its transient beyond them (or the log's ends)."""
        log, N = self.log, self.log.t.size
        if self.sos is None:
            return log.q[a:b], log.qd[a:b], log.qdd[a:b], a, b
        P = self.pad
        w0, w1 = max(0, a - P), min(N, b + P)
        s0, s1 = max(0, w0 - P - 2), min(N, w1 + P + 2)
        h = float(np.median(np.diff(log.t[s0:s1])))
        with np.errstate(all="ignore"):  # overflow is checked by name
            q = self._zero_phase(log.q[s0:s1])
            qd = (self._zero_phase(log.qd[s0:s1]) if log.qd is not None
                  else np.gradient(q, h, axis=0))
            qdd = np.gradient(qd, h, axis=0)
        cut = slice(w0 - s0, w1 - s0)
        return q[cut], qd[cut], qdd[cut], w0, w1

    def _zero_phase(self, x: np.ndarray) -> np.ndarray:
        """``x`` through the zero-phase filter, its ends padded by odd reflection over the
        filter's transient (so the filter starts up in the padding)."""
        return scipy.signal.sosfiltfilt(self.sos, x, axis=0, padlen=min(self.pad, len(x) - 1))

    def _filtered(self, x: np.ndarray, a: int, b: int, w0: int) -> np.ndarray:
        """``x`` (rows w0 ...) through the zero-phase filter, rows [a, b)."""
        if self.sos is None:
            return x
        with np.errstate(all="ignore"):
            return self._zero_phase(x)[a - w0:b - w0]

    def states(self, a: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd and the filtered tau of the samples [a, b) (log indices)."""
        q, qd, qdd, w0, _ = self._window(a, b)
        tau = self._filtered(self.log.tau[w0:w0 + len(q)], a, b, w0)
        s = slice(a - w0, b - w0)
        return q[s], qd[s], qdd[s], tau

    def block(self, model: RobotModel, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        """The base regressor (b - a, n, p_b) and tau (b - a, n) of the samples [a, b),
        both through the same filter (Gautier's parallel filtering).

        Raises
        ------
        LogError
            When the states or the regressor overflow (not a joint trajectory).
        """
        q, qd, qdd, w0, w1 = self._window(a, b)
        for name, v in (("q", q), ("qd", qd), ("qdd", qdd)):
            if not np.all(np.isfinite(v)):
                raise self._overflow(name)
        W = self._filtered(model.base_regressor(q, qd, qdd), a, b, w0)
        tau = self._filtered(self.log.tau[w0:w1], a, b, w0)
        if not (np.all(np.isfinite(W)) and np.all(np.isfinite(tau))):
            raise self._overflow("the regressor" if np.all(np.isfinite(tau)) else "tau")
        if self.offsets:  # a constant per joint: the filter passes it as it is
            n = model.n
            W = np.concatenate([W, np.broadcast_to(np.eye(n), (b - a, n, n))], axis=2)
        return W, tau

    def _overflow(self, name: str) -> LogError:
        log = self.log
        return LogError(f"{log.source}: {name} overflows when filtered and differentiated "
                        f"(q up to {np.abs(log.q).max():.3g}, tau up to "
                        f"{np.abs(log.tau).max():.3g}): not a joint trajectory")

    def blocks(self, model: RobotModel, block_bytes: int = BLOCK_BYTES
               ) -> Iterator[tuple[int, int]]:
        """The samples used in blocks [a, b) of at most ``block_bytes`` of regressor."""
        pb = len(model.base_parameters.names) + (model.n if self.offsets else 0)
        rows = max(4 * self.pad, block_bytes // (8 * model.n * pb) - 2 * self.pad, 1024)
        lo, hi = self.keep
        for a in range(lo, hi, rows):
            yield a, min(hi, a + rows)

    @cached_property
    def q(self) -> np.ndarray:
        """Low-passed q of the samples used (the whole array, computed on first use)."""
        return self.states(*self.keep)[0]

    @cached_property
    def tau(self) -> np.ndarray:
        """Filtered tau of the samples used (the whole array, computed on first use)."""
        return self.states(*self.keep)[3]


def default_cutoff(logs: list[Log]) -> tuple[float, str]:
    """The default cutoff of evenly spaced logs, and where it came from: :data:`BAND_MARGIN`
    times the widest band of their excitations
    (:func:`forcectrl.identification.logprep.bandwidth`), at
    least 1 Hz and at most min(20 Hz, 0.2 x the slowest sample rate)."""
    rate = min(1.0 / float(np.median(np.diff(log.t))) for log in logs)
    top = min(20.0, 0.2 * rate)
    band = max(bandwidth(log) for log in logs)
    if band == 0:  # no motion: no band to go by (and nothing to identify, said later)
        return top, f"the log does not move: min(20 Hz, 0.2 x the sample rate) = {top:g} Hz"
    fc = min(top, max(_MIN_CUTOFF, BAND_MARGIN * band))
    return fc, (f"{BAND_MARGIN:g} x the excitation's band {band:.3g} Hz (99.9 % of q's power), "
                f"within {_MIN_CUTOFF:g} ... {top:g} Hz")


def prepare(log: Log, cutoff: float | None = None, order: int = 4, offsets: bool = False
            ) -> Prepared:
    """The log (evenly spaced: :func:`forcectrl.identification.logprep.regularize`) ready for the
    regressor.

    Measured qd and qdd are used as they are. Missing ones come from the low-passed q by
    central differences. Then the regressor and tau both go through the same zero-phase
    low-pass (Gautier's parallel filtering: the relation ``tau = Y_b beta`` is linear, so
    it holds for the filtered sides, where the noise is smaller, also across the steps of
    the Coulomb law that a filtered tau alone would smear), its ends padded by odd
    reflection, and :func:`edge` samples are dropped at each end, where the filter's
    start-up still shows. ``cutoff`` None: :func:`default_cutoff`.

    Raises
    ------
    LogError
        A cutoff beyond half the sample rate, or too few samples for the filter.
    """
    check_log(log)
    N = log.t.size
    if log.qd is not None and log.qdd is not None:
        return Prepared(log, None, None, (0, N), 0, offsets)
    rate = 1.0 / float(np.median(np.diff(log.t)))
    fc = default_cutoff([log])[0] if cutoff is None else float(cutoff)
    if not 0 < fc < 0.5 * rate:
        raise LogError(f"{log.source}: the cutoff {fc:g} Hz must be between 0 and half the "
                       f"sample rate ({0.5 * rate:g} Hz)")
    sos = scipy.signal.butter(order, fc, fs=rate, output="sos")
    pad = transient(sos)
    drop = edge(sos, pad=pad)
    if N <= 2 * drop + 3 * (order + 1):
        raise LogError(f"{log.source}: {N} samples are too few to filter at "
                       f"{fc:g} Hz (the filter's ends drop {drop} samples each)")
    return Prepared(log, fc, sos, (drop, N - drop), min(pad, N), offsets)


# ---------------------------------------------------------------------- the stack
@dataclass
class Stack:
    """The filtered base-regressor stack ``W beta = y`` of a log, kept as the R factor of
    ``[W_j, y_j]`` of every joint j (the rows of joint j's torque), never as rows: for any
    beta, ``||W_j beta - y_j||^2 = ||R_j [beta; -1]||^2``, and any per-joint weighting of
    the rows is the R factor of the weighted R_j stacked."""

    R: np.ndarray
    """(n, p_b + 1, p_b + 1), upper triangular."""
    sums: np.ndarray
    """(n, p_b + 1): the column sums of ``[W_j, y_j]`` (for the residuals' means)."""
    samples: int
    """Samples stacked."""
    tau_max: float
    """The largest |y|."""
    noise_gain: float = 1.0
    """How much of white noise's variance the filter passes, ``sum(h^2)`` of its zero-phase
    impulse response (1 unfiltered; :attr:`Prepared.noise_gain`, samples-weighted over
    logs). The filtered residuals are correlated over about ``1 / noise_gain`` samples, so
    the estimates' variance from them is that many times the white-noise formula's."""

    def combined(self, weights: np.ndarray | None = None) -> np.ndarray:
        """The R factor of the whole stack, joint j's rows weighted by ``weights[j]``."""
        R = self.R if weights is None else self.R * np.asarray(weights)[:, None, None]
        return _r_factor(R.reshape(-1, R.shape[-1]))

    def rss(self, beta: np.ndarray) -> np.ndarray:
        """Per joint, the residual sum of squares ``||W_j beta - y_j||^2`` (n)."""
        x = np.append(np.asarray(beta, dtype=float), -1.0)
        return np.sum((self.R @ x) ** 2, axis=1)

    def residual_means(self, beta: np.ndarray) -> np.ndarray:
        """Per joint, the mean of ``y_j - W_j beta`` over the samples (n)."""
        x = np.append(np.asarray(beta, dtype=float), -1.0)
        return -(self.sums @ x) / max(self.samples, 1)

    @property
    def y_squared(self) -> np.ndarray:
        """Per joint, ``||y_j||^2`` (n)."""
        return np.sum(self.R[:, :, -1] ** 2, axis=1)


def _r_factor(A: np.ndarray) -> np.ndarray:
    """The square upper-triangular R of ``A = Q R`` (zero rows where A has fewer rows)."""
    k = A.shape[1]
    R = scipy.linalg.qr(A, mode="r", check_finite=False)[0][:k]
    return R if R.shape[0] == k else np.vstack([R, np.zeros((k - R.shape[0], k))])


def stack(model: RobotModel, prep: Prepared,
          progress: Callable[[int, int], None] | None = None,
          block_bytes: int = BLOCK_BYTES) -> Stack:
    """The :class:`Stack` of a prepared log, block by block (``progress(done, total)``
    samples after each)."""
    n = model.n
    pb = len(model.base_parameters.names) + (n if prep.offsets else 0)
    R = np.zeros((n, pb + 1, pb + 1))
    sums = np.zeros((n, pb + 1))
    tau_max = 0.0
    for a, b in prep.blocks(model, block_bytes):
        W, tau = prep.block(model, a, b)
        for j in range(n):
            rows = np.column_stack([W[:, j, :], tau[:, j]])
            R[j] = _r_factor(np.vstack([R[j], rows]))
            sums[j] += rows.sum(axis=0)
        tau_max = max(tau_max, float(np.abs(tau).max()))
        if progress is not None:
            progress(b - prep.keep[0], prep.samples)
    if not np.all(np.isfinite(R)):
        raise LogError(f"{prep.log.source}: the stacked regressor and torques overflow "
                       f"(torques up to {np.abs(prep.log.tau).max():.3g}): not a log in any "
                       f"unit")
    return Stack(R, sums, prep.samples, tau_max, prep.noise_gain)


def combine(stacks: list[Stack]) -> Stack:
    """One :class:`Stack` of several logs' stacks (their rows together)."""
    if len(stacks) == 1:
        return stacks[0]
    R = np.stack([_r_factor(np.vstack([st.R[j] for st in stacks]))
                  for j in range(stacks[0].R.shape[0])])
    samples = sum(st.samples for st in stacks)
    return Stack(R, sum(st.sums for st in stacks), samples, max(st.tau_max for st in stacks),
                 sum(st.noise_gain * st.samples for st in stacks) / max(samples, 1))


def delay_scan(model: RobotModel, preps: list[Prepared], shifts: range
               ) -> tuple[np.ndarray, np.ndarray]:
    """The OLS residual of the stacked logs with the torques paired with the states
    ``s`` samples later, for each s in ``shifts``: ``(rss, ||y||^2)`` per shift, over the
    logs and joints (one beta for all). One regressor per block serves every shift: the R
    factor of ``[W, y(s_1), ..., y(s_k)]`` holds each shift's residual in its last columns."""
    k = len(shifts)
    lo, hi = min(shifts), max(shifts)
    rss, yy = np.zeros(k), np.zeros(k)
    Rs = []
    for prep in preps:
        pb = None
        R = None
        a0, b0 = prep.keep[0] + max(hi, 0), prep.keep[1] + min(lo, 0)
        if b0 - a0 < 16:
            raise LogError(f"{prep.log.source}: too short for a delay scan of "
                           f"{lo}...{hi} samples")
        for a, b in prep.blocks(model):
            a, b = max(a, a0), min(b, b0)
            if b <= a:
                continue
            W, _ = prep.block(model, a, b)
            tau = prep.states(a - hi, b - lo)[3]  # rows a - hi ... b - lo
            Y = np.stack([tau[hi - s:hi - s + b - a] for s in shifts], axis=2)
            if R is None:
                pb = W.shape[2]
                R = np.zeros((model.n, pb + k, pb + k))
            for j in range(model.n):
                R[j] = _r_factor(np.vstack([R[j], np.column_stack([W[:, j], Y[:, j]])]))
        if R is None:
            continue
        Rs.append(R.reshape(-1, pb + k))
    if not Rs:
        return rss, yy
    # one beta for every joint and log: the R factor of all the joints' rows together
    R = _r_factor(np.vstack(Rs))
    pb = R.shape[0] - k
    for i in range(k):
        col = R[:pb + i + 1, pb + i]
        rss[i] = float(np.sum(col[pb:] ** 2))
        yy[i] = float(np.sum(col ** 2))
    return rss, yy


def pseudo_inertias(theta: np.ndarray, n: int) -> list[np.ndarray]:
    """Each link's 4x4 pseudo-inertia ``[[tr(I)/2 1 - I, h], [h^T, m]]`` from theta
    (:func:`forcectrl.model.parameters.pseudo_inertia`)."""
    return [pseudo_inertia(np.asarray(theta[13 * i:13 * i + 10], dtype=float))
            for i in range(n)]


def relative_error(tau: np.ndarray, predicted: np.ndarray) -> float:
    """``||tau - predicted|| / ||tau||`` (Frobenius, over all samples and joints)."""
    return float(np.linalg.norm(tau - predicted) / np.linalg.norm(tau))


# ---------------------------------------------------------------------- estimation
class _SolverFailed(Exception):
    """Clarabel gave no solution (its status or message)."""


def _lmi(RK: np.ndarray | None, z: np.ndarray | None, K: np.ndarray, prior: np.ndarray,
         n: int, margin: float, weight: float | np.ndarray, beta: np.ndarray | None = None,
         status: list[str] | None = None, free: int = 0) -> np.ndarray | None:
    """The LMI problem: argmin ||R K theta - z||^2 / ||z||^2 + sum_j weight_j (theta_j -
    prior_j)^2 over physically consistent theta (``weight`` a number or one per
    parameter), with ``W = Q R`` and ``z = Q^T y`` (the same
    minimiser as ``||W K theta - y||^2``); or, with ``beta``, any consistent theta with
    K theta = beta (None when there is none). ``free`` unconstrained unknowns (the
    sensor's offsets) follow theta in RK's columns and in the result.

    Raises
    ------
    _SolverFailed
        When Clarabel returns no solution (the fit; the feasibility check returns None).
    """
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
    if p > 13 * n:  # a transmission's motors: inertia and friction, never negative
        cons.append(theta[13 * n:] >= 0)
    with warnings.catch_warnings():  # "may be inaccurate": the status says so, and is reported
        warnings.simplefilter("ignore", UserWarning)
        if beta is not None:
            scale = np.maximum(np.abs(beta), 1e-9 * max(float(np.abs(beta).max()), 1e-300))
            prob = cp.Problem(cp.Minimize(cp.sum_squares(cp.multiply(1 / scale,
                                                                     K @ theta - beta))), cons)
            try:
                prob.solve(solver=cp.CLARABEL, **_TOL)
            except cp.error.SolverError:
                return None
            ok = (prob.status in ("optimal", "optimal_inaccurate")
                  and prob.value < 1e-10 * len(beta))
            return theta.value if ok else None
        s = float(np.linalg.norm(z)) or 1.0
        offsets = cp.Variable(free) if free else None
        x = cp.hstack([theta, offsets]) if free else theta
        pull = cp.multiply(np.sqrt(np.broadcast_to(weight, (p,))), theta - prior)
        obj = cp.sum_squares((RK @ x - z) / s) + cp.sum_squares(pull)
        prob = cp.Problem(cp.Minimize(obj), cons)
        try:
            prob.solve(solver=cp.CLARABEL, **_TOL)
        except cp.error.SolverError as exc:
            raise _SolverFailed(str(exc).strip().splitlines()[-1][:200]) from None
    (status if status is not None else []).append(str(prob.status))
    if theta.value is None:
        raise _SolverFailed(f"status {prob.status}")
    return np.asarray(x.value)


def _triangular(W: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R and z = Q^T y of ``W = Q R``, from the R factor of ``[W, y]`` alone (Q is never
    formed): ``||W x - y||^2 = ||R x - z||^2 + const``."""
    p = W.shape[1]
    Ra = _r_factor(np.column_stack([W, y]))
    return Ra[:p, :p], Ra[:p, p]


def _torque_scale(model: RobotModel, st: Stack, RW: np.ndarray, source: str) -> float:
    """c = ||tau|| / ||W beta_prior||: the unit of the log's torques against the prior's
    (refusing torques that are zero or far below any the prior predicts)."""
    yy = float(np.sum(st.y_squared))
    predicted = float(np.linalg.norm(RW @ model.base_parameters.values))
    if not yy > 0:
        raise LogError(f"{source}: the torques are all zero (after the filter): nothing to "
                       f"identify")
    if predicted == 0:
        return 1.0
    c = math.sqrt(yy) / predicted
    if c < _NEAR_ZERO:
        raise LogError(f"{source}: the torques are near zero: {c:.3g} times what "
                       f"{model.name}'s parameters predict along this trajectory (RMS "
                       f"{math.sqrt(yy / (st.samples * model.n)):.3g}); not a torque "
                       f"measurement in any unit")
    return c


def _reduced(RW: np.ndarray, z: np.ndarray, T: np.ndarray, beta0: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """R and z of the least squares for u in ``beta = beta0 + T u``, ``||R_W beta - z||``:
    the R factor of ``R_W T`` (its condition number, the covariance) and the right side."""
    return _triangular(RW @ T, z - RW @ beta0)


def _cond(R: np.ndarray) -> float:
    sv = np.linalg.svd(R, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf


def _estimate(model: RobotModel, st: Stack, methods: tuple[str, ...], opts: IdentifyOptions,
              source: str, offsets: list[int]) -> dict:
    """The estimates of ``W x = y`` by each of ``methods``, x = [beta; o] with o the
    offsets of the joints ``offsets`` (their columns follow the base parameters in the
    stack): per method ``{beta, offsets, theta, std, offsets_std, solver}``, and the OLS
    beta, the scaled condition number, the weak base parameters and the torque scale."""
    base = model.base_parameters
    n, pb = model.n, len(base.names)
    no = st.R.shape[-1] - 1 - pb  # offset columns in the stack (n or 0)
    Rc = st.combined()
    RW, z = Rc[:-1, :-1], Rc[:-1, -1]
    c = _torque_scale(model, st, RW[:, :pb], source)
    # x = x0 + T u: u the identifiable combinations; the weak directions from the prior, the
    # offsets of joints whose offset the arm's own torques mimic (0)
    weak = weak_directions(model)
    T = scipy.linalg.block_diag(weak.T, np.eye(no)[:, offsets] if no else np.zeros((0, 0)))
    x0 = np.concatenate([c * base.values, np.zeros(no)])
    RA, zA = _reduced(RW, z, T, x0)
    cond = scaled_condition(RA)
    if not cond <= opts.max_condition:
        raise LogError(f"{source}: the excitation is too poor: the stacked base regressor "
                       f"has condition number {cond:.3g} > {opts.max_condition:.3g} (columns "
                       f"scaled to unit norm; some base parameters are not excited: a longer "
                       f"or richer excitation, forcectrl excite --harmonics or --period)")
    x_ols = x0 + T @ scipy.linalg.solve_triangular(RA, zA)
    out = {"ols_beta": x_ols[:pb], "cond": cond, "weak": list(weak.names), "scale": c}
    for method in methods:
        x, weights, Rw, solver = x_ols, np.ones(n), RA, None
        if method == "wls":
            rss = st.rss(x_ols) / st.samples
            std = np.sqrt(np.maximum(rss - st.residual_means(x_ols) ** 2, 0.0))
            weights = 1.0 / np.maximum(std, 1e-12 * st.tau_max)
            Rcw = st.combined(weights)
            Rw, zw = _reduced(Rcw[:-1, :-1], Rcw[:-1, -1], T, x0)
            x = x0 + T @ scipy.linalg.solve_triangular(Rw, zw)
        theta = None
        if method == "lmi":
            x, theta, solver = _lmi_estimate(model, RW, z, c, no, offsets, opts, source)
        dof = max(n * st.samples - T.shape[1], 1)
        # the residual's variance, over the samples it is correlated across (the filter's)
        s2 = float(np.sum(weights ** 2 * st.rss(x))) / dof / st.noise_gain
        Rinv = scipy.linalg.solve_triangular(Rw, np.eye(T.shape[1]))
        cov = s2 * (T @ Rinv @ Rinv.T @ T.T)  # s^2 T (A^T A)^-1 T^T, A = W T = Q R
        std = np.sqrt(np.maximum(np.diag(cov), 0))
        out[method] = {"x": x, "beta": x[:pb], "theta": theta, "std": std[:pb],
                       "offsets": x[pb:], "offsets_std": std[pb:], "solver": solver}
    return out


def _pull_scale(RK: np.ndarray, n: int) -> np.ndarray:
    """Per standard parameter, the scale of the pull towards the prior: the mean squared
    norm of the links' columns of ``R K`` (the data's weight of a typical parameter), and a
    motor's parameter its own column's, where larger. A motor's columns are its gear ratio
    squared (``N^2``, thousands) times a joint's: in the mean they would pull every link's
    parameter 1e6 times harder than the data's weight of it, and a geared arm's LMI would
    stay near the prior (a TX40-like arm's noise-free log: residual 0.0102 against 1e-5)."""
    d = np.sum(RK ** 2, axis=0)
    links = float(np.mean(d[:13 * n])) or 1.0
    w = np.full(d.shape, links)
    w[13 * n:] = np.maximum(d[13 * n:], links)
    return w


def _lmi_estimate(model: RobotModel, RW: np.ndarray, z: np.ndarray, c: float, no: int,
                  offsets: list[int], opts: IdentifyOptions, source: str
                  ) -> tuple[np.ndarray, np.ndarray, str | None]:
    """The LMI fit's x = [K theta; o], theta and Clarabel's status, solved for theta / c:
    the same problem whatever the torques' unit (o free on the joints ``offsets``, 0 on
    the others' of the ``no`` offset columns)."""
    base, prior = model.base_parameters, model.parameters.values
    p = base.map.shape[1]
    E = np.eye(no)[:, offsets] if no else np.zeros((0, 0))
    K = scipy.linalg.block_diag(base.map, E) if no else base.map
    RK = RW @ K
    s = float(z @ z) / c ** 2 or 1.0
    solver: list[str] = []
    try:
        v = c * _lmi(RK, z / c, base.map, prior, model.n, opts.margin,
                     opts.regularization * _pull_scale(RK[:, :p], model.n) / s,
                     status=solver, free=E.shape[1])
    except _SolverFailed as exc:
        raise LogError(f"{source}: the physically consistent (LMI) fit failed: Clarabel "
                       f"found no solution ({exc}); try --method ols or wls, or a "
                       f"smaller --margin") from None
    theta = v[:p]
    return (np.concatenate([base.map @ theta, E @ v[p:]]), theta,
            solver[0] if solver else None)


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


def validation_stack(model: RobotModel, logs: Log | str | Path | list,
                     options: IdentifyOptions | None = None, delay: float = 0.0) -> Stack:
    """The stack of validation logs, prepared as :func:`identify` does (``options.cutoff``:
    pass the identification's, so both sides see the same band; the torques paired with
    the states ``delay`` later), with a column of ones per joint after the base parameters,
    so that any sensor offsets are evaluated on it too (:func:`validation_errors`)."""
    opts = options or IdentifyOptions()
    evens = [shift(lg, delay) for lg in _read_logs(model, logs)[0]]
    cutoff = opts.cutoff if opts.cutoff is not None else default_cutoff(evens)[0]
    return combine([stack(model, prepare(lg, cutoff, opts.order, offsets=True))
                    for lg in evens])


def validation_errors(st: Stack, beta: np.ndarray, offsets: Sequence[float] | None = None
                      ) -> dict:
    """How well base parameters ``beta`` (and the sensor's ``offsets``, 0 if None) predict
    the torques of a :func:`validation_stack`: ``relative_error`` ``||tau - o - Y_b beta|| /
    ||tau - o||`` over every log and joint, and per joint ``rms`` (N m) and ``relative``
    (its RMS error over its RMS torque)."""
    n = st.R.shape[0]
    o = np.zeros(n) if offsets is None else np.asarray(offsets, dtype=float)
    rss = st.rss(np.concatenate([np.asarray(beta, dtype=float), o]))
    yy = st.rss(np.zeros(st.R.shape[-1] - 1 - n).tolist() + o.tolist())  # ||tau - o||^2
    return {"relative_error": float(math.sqrt(rss.sum() / yy.sum())),
            "rms": np.sqrt(rss / st.samples), "relative": np.sqrt(rss / np.maximum(yy, 1e-300))}


def validation(model: RobotModel, logs: Log | str | Path | list, beta: np.ndarray,
               options: IdentifyOptions | None = None, sensor: Sensor | None = None
               ) -> dict:
    """How well base parameters ``beta`` predict the torques of other logs (validation
    trajectories), prepared as :func:`identify` does, the sensor's calibration taken off
    (:func:`validation_stack`, :func:`validation_errors`)."""
    st = validation_stack(model, logs, options, sensor.delay if sensor is not None else 0.0)
    return validation_errors(st, beta, sensor.offsets if sensor is not None else None)


def validate(model: RobotModel, log: Log | str | Path | list, beta: np.ndarray,
             options: IdentifyOptions | None = None, sensor: Sensor | None = None) -> float:
    """The relative torque error ``||tau - Y_b beta|| / ||tau||`` of base parameters ``beta``
    on other logs (:func:`validation`)."""
    return validation(model, log, beta, options, sensor)["relative_error"]
