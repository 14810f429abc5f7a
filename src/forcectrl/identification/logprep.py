"""Logs as loggers write them: an uneven clock, repeated samples, a delay, and the band the
excitation occupies.

A real arm's log is seldom the evenly spaced series a zero-phase filter needs. A logger
that samples a 1-kHz controller asynchronously writes steps of 0.7 ... 9 ms and, where it
sampled twice between two controller cycles, the same q and qd again (with a torque that
may be half-updated). :func:`regularize` makes such a log evenly spaced:

1. a sample whose q (and qd, when logged) repeats the previous sample's exactly, in a run of
   at most :data:`MAX_REPEATS` (a logger's double read; a longer run is an arm at rest, and
   is kept), or whose stamp repeats the previous one, is dropped;
2. a step longer than :data:`MAX_STEP` times the median step is a clock that cannot be
   trusted there (a pause, a lost connection): the log is refused, naming the sample;
3. when the remaining steps are uneven (by more than 1e-3 of the median) every column is
   resampled onto the grid ``t0 + k h`` (h the median step of the stamps as written, the
   logger's rate): q by a not-a-knot cubic spline (``scipy.interpolate.CubicSpline``: C2,
   so its second difference is smooth, and 4e-7 of the amplitude for a 2-Hz motion over
   the 0.7 ... 9 ms steps of an asynchronous logger), the noisy columns (tau, measured qd
   and qdd) by Akima's local interpolation (``Akima1DInterpolator``), which follows the
   samples without the overshoot a cubic spline draws through noise across a gap (3e-4
   of the amplitude at 2 Hz across the 9-ms gaps, far below a torque sensor's noise).

Nothing is recovered inside a gap: its samples are interpolated from its ends. On a
simulated 7-joint excitation with 1 % torque noise logged that way the spline through the
torques raised the validation error from 0.70e-3 to 0.96e-3; Akima's keeps 0.69e-3
(uniform 1-kHz logging of the same data: 0.49e-3). Noise is not filtered by this step:
the filter of :func:`forcectrl.identification.logprep.prepare` does that, on q and tau alike. A
log whose
steps are even already is returned as it is, bit for bit.

:func:`bandwidth` measures the band of the excitation from the spectrum of q: the default
cutoff of the identification's filter is a margin above it (the harmonics of an
``excite`` trajectory, or of any recorded one), rather than a fixed 20 Hz that lets the
sensors' noise through.

Examples
--------
>>> import numpy as np
>>> from forcectrl.identification.logfile import Log
>>> t = np.cumsum(np.r_[0, np.random.default_rng(0).uniform(0.7e-3, 1.3e-3, 1999)])
>>> q = np.sin(2 * np.pi * 0.5 * t)[:, None]
>>> log, clock = regularize(Log(t, q, np.cos(t)[:, None]))
>>> clock["resampled"], abs(clock["step"]["median"] - 1e-3) < 1e-4
(True, True)
>>> round(bandwidth(log), 2)
0.5
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np
import scipy.interpolate
import scipy.linalg
import scipy.signal

from forcectrl.identification.logfile import Log, LogError, check_log
from forcectrl.model.loader import RobotModel

__all__ = [
    "BAND_MARGIN",
    "BLOCK_BYTES",
    "INTERPOLATION",
    "MAX_REPEATS",
    "MAX_STEP",
    "Prepared",
    "bandwidth",
    "default_cutoff",
    "delay_samples",
    "edge",
    "prepare",
    "regularize",
    "shift",
    "transient",
    "zero_phase_kernel",
]

#: bytes of the base regressor of one block (the filter's working copies come on top)
BLOCK_BYTES = 32 << 20

#: the longest run of exact repeats that is a logger's double read (longer: the arm rests)
MAX_REPEATS = 3
#: a step this many times the median step is a gap the clock cannot be trusted across
MAX_STEP = 10.0
#: steps within this fraction of the median are even
_EVEN = 1e-3
#: a step past this many times the median counts as a gap in the report
_GAP = 1.5
#: how a resampled log's columns were interpolated (the report's words)
INTERPOLATION = "q: cubic spline; tau, qd, qdd: Akima"


def _repeats(log: Log) -> np.ndarray:
    """Which samples to drop: an exact repeat of the previous sample's q (and qd), in a run
    of at most :data:`MAX_REPEATS`, or a repeated stamp."""
    same = np.all(log.q[1:] == log.q[:-1], axis=1)
    if log.qd is not None:
        same &= np.all(log.qd[1:] == log.qd[:-1], axis=1)
    drop = np.zeros(log.t.size, dtype=bool)
    # runs of repeats: drop only the short ones
    edges = np.flatnonzero(np.diff(np.r_[0, same.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if b - a <= MAX_REPEATS:
            drop[a + 1:b + 1] = True
    drop[1:] |= np.diff(log.t) == 0
    return drop


def _take(log: Log, keep: np.ndarray) -> Log:
    """The log's samples at ``keep`` (a mask or indices)."""
    return replace(log, t=log.t[keep], q=log.q[keep], tau=log.tau[keep],
                   qd=None if log.qd is None else log.qd[keep],
                   qdd=None if log.qdd is None else log.qdd[keep])


def _step_stats(steps: np.ndarray, dt: np.ndarray, h: float, t: np.ndarray
                ) -> dict[str, Any]:
    """The steps as written (median, min, max; a repeated stamp's 0 left out) and the gaps
    left once the repeats are dropped (steps over 1.5 times the median, and the largest)."""
    gaps = np.flatnonzero(dt > _GAP * h)
    k = int(np.argmax(dt))
    written = steps[steps > 0]
    return {"median": h, "min": float(written.min()), "max": float(written.max()),
            "gaps": int(gaps.size),
            "largest_gap": ({"t": float(t[k]), "step": float(dt[k])} if gaps.size else None)}


def regularize(log: Log) -> tuple[Log, dict[str, Any]]:
    """The log on an even clock, and what was found and done (see the module docstring).

    Returns
    -------
    log : Log
        Evenly spaced (the same object when it was already).
    clock : dict
        ``samples_read``, ``repeats_dropped``, ``step`` (median, min and max of the steps
        as written; the count of gaps, steps over 1.5 times the median once the repeats
        are dropped, and the largest of them: ``{t, step}``), ``resampled``,
        ``interpolation`` and ``samples`` (after).

    Raises
    ------
    LogError
        t decreasing, or a step over :data:`MAX_STEP` times the median (naming the sample).
    """
    check_log(log, even=False)
    read = log.t.size
    drop = _repeats(log)
    # the logger's step: the median of the stamps as written (a dropped repeat's time passed)
    steps = np.diff(log.t)
    h = float(np.median(steps[steps > 0]))
    kept = _take(log, ~drop) if drop.any() else log
    if kept.t.size < 2:
        raise LogError(f"{log.source}: every sample repeats the first: no motion")
    dt = np.diff(kept.t)
    far = np.flatnonzero(dt > MAX_STEP * h)
    if far.size:
        k = int(far[0])
        index = int(np.flatnonzero(~drop)[k + 1])
        raise LogError(f"{log.source}: t jumps by {dt[k]:g} s at sample {index} (t = "
                       f"{kept.t[k + 1]:g}), {dt[k] / h:.3g} times the median step {h:g} s: "
                       f"the clock cannot be bridged there (over {MAX_STEP:g} times); split "
                       f"the log at the gap and pass the parts as several logs")
    clock: dict[str, Any] = {"samples_read": read, "repeats_dropped": int(drop.sum()),
                             "step": _step_stats(steps, dt, h, kept.t), "resampled": False,
                             "interpolation": None, "samples": kept.t.size}
    if np.max(np.abs(dt - h)) <= _EVEN * h:
        return kept, clock
    grid = kept.t[0] + h * np.arange(int(np.floor((kept.t[-1] - kept.t[0]) / h + 1e-9)) + 1)
    # the last point may land a rounding (1e-14 s) past the last stamp, where the
    # interpolants return NaN: a log with one dropped row was refused as "not finite"
    grid = np.minimum(grid, kept.t[-1])

    def smooth(x: np.ndarray) -> np.ndarray:  # q: C2, accurate where it is smooth
        return scipy.interpolate.CubicSpline(kept.t, x, axis=0)(grid)

    def local(x: np.ndarray | None) -> np.ndarray | None:  # noisy: no overshoot in a gap
        return (None if x is None else
                scipy.interpolate.Akima1DInterpolator(kept.t, x, axis=0)(grid))

    out = Log(grid, smooth(kept.q), local(kept.tau), local(kept.qd), local(kept.qdd),
              log.source)
    clock.update(resampled=True, interpolation=INTERPOLATION, samples=int(grid.size))
    return out, clock


def delay_samples(log: Log, delay: float) -> tuple[int, float]:
    """``delay`` as :func:`shift` applies it: whole samples of the log's (even) clock, and
    that clock's step (s)."""
    h = float(np.median(np.diff(log.t)))
    return round(delay / h), h


def shift(log: Log, delay: float) -> Log:
    """Pair each torque with the state ``delay`` seconds later (``delay`` > 0: the states
    lag the torques, as a position and velocity pipeline behind a torque sensor does; < 0:
    the torques lag), rounded to whole samples of the even clock
    (:func:`delay_samples`); the samples without a partner are dropped."""
    s, _ = delay_samples(log, delay)
    if s == 0:
        return log
    N = log.t.size
    if abs(s) >= N - 1:
        raise LogError(f"{log.source}: a delay of {delay:g} s is longer than the log")
    a, b = (s, N) if s > 0 else (0, N + s)   # the states' rows
    ta, tb = (0, N - s) if s > 0 else (-s, N)  # the torques' rows
    return Log(log.t[ta:tb], log.q[a:b], log.tau[ta:tb],
               None if log.qd is None else log.qd[a:b],
               None if log.qdd is None else log.qdd[a:b], log.source)


def bandwidth(log: Log, share: float = 0.999) -> float:
    """The frequency (Hz) below which ``share`` of the power of q's motion lies (each joint's
    q less its straight line from the first to the last sample, in proportion to its own
    power; an evenly spaced log). 0 for a log without motion."""
    q = log.q - np.linspace(log.q[0], log.q[-1], log.t.size)
    h = float(np.median(np.diff(log.t)))
    P = np.abs(np.fft.rfft(q, axis=0)) ** 2
    P[0] = 0.0
    total = P.sum(axis=0)
    moving = total > 0
    if not moving.any():
        return 0.0
    c = np.cumsum(P[:, moving] / total[moving], axis=0).mean(axis=1)
    f = np.fft.rfftfreq(log.t.size, h)
    return float(f[min(int(np.searchsorted(c, share)), f.size - 1)])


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
