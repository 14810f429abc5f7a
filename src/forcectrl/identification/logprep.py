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
the filter of :func:`forcectrl.identification.identify.prepare` does that, on q and tau alike. A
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

from dataclasses import replace
from typing import Any

import numpy as np
import scipy.interpolate

from forcectrl.identification.logfile import Log, LogError, check_log

__all__ = ["INTERPOLATION", "MAX_REPEATS", "MAX_STEP", "bandwidth", "delay_samples", "regularize",
           "shift"]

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
