"""The base regressor stacked over a prepared log, block by block, and reduced as it comes to
the R factor of ``[W_j, y_j]`` of each joint (:class:`Stack`): the memory is that of the
log and one block, whatever its length. :func:`delay_scan` finds the lag between the
torques and the states as the least residual over candidate shifts."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from forcectrl.identification.logfile import LogError
from forcectrl.identification.logprep import BLOCK_BYTES, Prepared
from forcectrl.model.loader import RobotModel

__all__ = ["Stack", "combine", "delay_scan", "stack"]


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
