"""Excitation trajectories for identification: finite Fourier series (Swevers et al. 1997)
optimised for the condition number of the stacked base regressor.

Joint i follows, with ``w = 2 pi / period``,

    q_i(t) = c_i + s_i sum_{l=1..H} (a_il / (w l)) sin(w l t) - (b_il / (w l)) cos(w l t)

so that q, qd and qdd are analytic and periodic. For given coefficients a, b the offset
c_i and scale s_i are the largest that keep the joint inside its position range and its
velocity and acceleration limits (checked on a fine grid of the period): every candidate
the optimiser tries is feasible, and it minimises ``log cond(W_b)``, W_b the base regressor
(:attr:`forcectrl.model.loader.RobotModel.base_regressor`) stacked at ``samples`` points of one
period, its columns scaled to unit norm and restricted to the directions the torques see
(:func:`forcectrl.identification.observability.weak_directions`), by L-BFGS from seeded random
coefficients with the objective's exact gradient (:class:`_Objective`; the max and min
eigenvalues softened by a log-sum-exp, where the exact cond is not smooth).

Examples
--------
>>> from forcectrl import load_model
>>> from forcectrl.identification.excitation import ExcitationOptions, excite
>>> ex = excite(load_model("planar2r"), ExcitationOptions(harmonics=2, max_iterations=3))
>>> ex.q.shape[1], bool(ex.condition_after <= ex.condition_before)
(2, True)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.optimize
import threadpoolctl

from forcectrl.identification.logfile import MAX_SAMPLES, max_samples
from forcectrl.identification.observability import weak_directions
from forcectrl.io.errors import REMOVED_IN, InputError
from forcectrl.io.progress import as_progress
from forcectrl.model.loader import RobotModel
from forcectrl.model.parameters import transmission_matrix

__all__ = ["Excitation", "ExcitationError", "ExcitationOptions", "excite", "fourier",
           "joint_ranges", "motor_speed_shares", "plot_excitation", "simulate_log", "write_csv"]


class ExcitationError(InputError):
    """Options that admit no excitation (a zero range, a bad count)."""


#: the largest value of each option, as an arm's (a larger one is a unit mistake)
_BOUNDS = {"period": (3600.0, "s"), "rate": (1e6, "Hz"), "position_range": (100.0, "rad"),
           "prismatic_range": (1e4, "m"), "velocity_limit": (1e4, "rad/s"),
           "acceleration_limit": (1e6, "rad/s^2")}


@dataclass(frozen=True)
class ExcitationOptions:
    """Settings of :func:`excite`."""

    harmonics: int = 5
    """Harmonics H of the Fourier series per joint."""
    period: float = 10.0
    """Period of the series (s); the base frequency is 1 / period."""
    duration: float | None = None
    """Length of the written trajectory (s); default one period."""
    rate: float = 1000.0
    """Sample rate of the written trajectory (Hz)."""
    position_range: float = 1.5
    """Half-range around 0 of a revolute joint without position limits (rad)."""
    prismatic_range: float = 0.1
    """Half-range around 0 of a prismatic joint without position limits (m)."""
    velocity_limit: float = 1.5
    """Largest |qd| (rad/s, m/s for a prismatic joint x 0.1); a URDF velocity limit below
    it is used instead."""
    acceleration_limit: float = 5.0
    """Largest |qdd| (rad/s^2, m/s^2 for a prismatic joint x 0.1)."""
    samples: int = 200
    """Points of one period the regressor is stacked at for the condition number."""
    max_iterations: int = 60
    """L-BFGS iterations of the optimisation (0: the random start is kept)."""
    seed: int = 0
    """Seed of the random start coefficients."""

    def check(self, n: int | None = None) -> None:
        """Raise ExcitationError naming an impossible setting (with ``n`` joints, also a
        trajectory longer than a log of n joints may be:
        :func:`forcectrl.identification.logfile.max_samples`,
        so that ``identify`` reads back every log ``excite`` writes)."""
        for name in ("period", "rate", "position_range", "prismatic_range", "velocity_limit",
                     "acceleration_limit"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ExcitationError(f"{name} must be a positive number, got {v!r}")
            bound, unit = _BOUNDS[name]
            if v > bound:
                raise ExcitationError(f"{name} {v:g} {unit} is beyond the {bound:g} {unit} of "
                                      f"any arm (SI units are expected)")
        if self.duration is not None and not (math.isfinite(self.duration)
                                              and 0 < self.duration <= 3600):
            raise ExcitationError(f"duration must be in (0, 3600] s, got {self.duration!r}")
        if not 1 <= self.harmonics <= 50:
            raise ExcitationError(f"harmonics must be 1 ... 50, got {self.harmonics}")
        if not 10 <= self.samples <= 100_000:
            raise ExcitationError(f"samples must be 10 ... 100000, got {self.samples}")
        if not 0 <= self.max_iterations <= 10_000:
            raise ExcitationError(f"max_iterations must be 0 ... 10000, got "
                                  f"{self.max_iterations}")
        limit = MAX_SAMPLES if n is None else max_samples(n)
        written = (self.duration or self.period) * self.rate
        if written > limit:
            raise ExcitationError(f"duration x rate must be at most {limit} samples (the most "
                                  f"a log{'' if n is None else f' of {n} joints'} may hold), "
                                  f"got {written:.4g}")
        if written < 2:
            raise ExcitationError(f"duration x rate gives {written:.3g} samples; at least 2 "
                                  f"are needed")
        if self.harmonics / self.period > self.rate / 4:
            raise ExcitationError(f"the highest harmonic, {self.harmonics} / period = "
                                  f"{self.harmonics / self.period:.4g} Hz, must be at most a "
                                  f"quarter of the sample rate ({self.rate / 4:g} Hz): a "
                                  f"longer period, fewer harmonics or a higher rate")


@dataclass
class Excitation:
    """An excitation trajectory and how it was found."""

    t: np.ndarray
    """Sample times (N,)."""
    q: np.ndarray
    """Joint positions (N, n)."""
    qd: np.ndarray
    """Joint velocities (N, n)."""
    qdd: np.ndarray
    """Joint accelerations (N, n)."""
    a: np.ndarray
    """Sine coefficients (n, H), scaled."""
    b: np.ndarray
    """Cosine coefficients (n, H), scaled."""
    offset: np.ndarray
    """Offsets c (n,)."""
    condition_before: float
    """cond(W_b) of the random start."""
    condition_after: float
    """cond(W_b) after the optimisation."""
    options: ExcitationOptions
    """The settings."""
    ranges: dict = field(default_factory=dict)
    """Per joint: position range, velocity and acceleration limits used."""

    def report(self) -> dict:
        """What ``excite`` writes as report.json."""
        return {"condition_before": self.condition_before,
                "condition_after": self.condition_after, "options": asdict(self.options),
                "samples_written": int(self.t.size), "limits": self.ranges["joints"],
                "weak": self.ranges.get("weak", []),
                "coefficients": {"a": self.a.tolist(), "b": self.b.tolist(),
                                 "offset": self.offset.tolist()},
                "reached": {"q_min": self.q.min(axis=0).tolist(),
                            "q_max": self.q.max(axis=0).tolist(),
                            "qd_max": np.abs(self.qd).max(axis=0).tolist(),
                            "qdd_max": np.abs(self.qdd).max(axis=0).tolist(),
                            **({"motor_speed_max": np.abs(self.qd @ self.ranges["R"].T)
                                .max(axis=0).tolist()} if "R" in self.ranges else {})}}


class _Basis:
    """The series' sines and cosines at fixed times: q, qd, qdd are matrix products."""

    def __init__(self, H: int, period: float, t: np.ndarray) -> None:
        w = 2 * math.pi / period
        ell = np.arange(1, H + 1)
        ph = np.outer(t, ell) * w  # (N, H)
        s, c = np.sin(ph), np.cos(ph)
        self.qs, self.qc = s / (w * ell), -c / (w * ell)
        self.ds, self.dc = c, s
        self.as_, self.ac = -s * (w * ell), c * (w * ell)

    def __call__(self, a: np.ndarray, b: np.ndarray, offset: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (offset + self.qs @ a.T + self.qc @ b.T, self.ds @ a.T + self.dc @ b.T,
                self.as_ @ a.T + self.ac @ b.T)


def fourier(a: np.ndarray, b: np.ndarray, offset: np.ndarray, period: float, t: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, qd, qdd (len(t), n) of the series with coefficients a, b (n, H) and offsets (n,)."""
    return _Basis(a.shape[1], period, np.asarray(t, dtype=float))(a, b, offset)


def joint_ranges(model: RobotModel, opts: ExcitationOptions) -> list[dict]:
    """Per joint: ``lower``, ``upper``, ``velocity``, ``acceleration`` the trajectory keeps to
    (the manifest's URDF limits where given, else the options)."""
    limits = model.joint_limits
    out = []
    for j in model.manifest["chain"]["joints"]:
        prismatic = j.get("type") == "prismatic"
        half = opts.prismatic_range if prismatic else opts.position_range
        unit = 0.1 if prismatic else 1.0
        lim = limits.get(j["name"], {})
        lo, hi = float(lim.get("lower", -half)), float(lim.get("upper", half))
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi - lo > 2 * half:
            mid = 0.5 * (lo + hi) if math.isfinite(lo + hi) else 0.0
            lo, hi = max(lo, mid - half), min(hi, mid + half)
        if not hi > lo:
            raise ExcitationError(f"joint {j['name']!r}: its position range [{lo}, {hi}] is "
                                  f"empty")
        vel = min(opts.velocity_limit * unit, float(lim.get("velocity", math.inf)) or math.inf)
        out.append({"joint": j["name"], "lower": lo, "upper": hi, "velocity": vel,
                    "acceleration": opts.acceleration_limit * unit})
    for row, v in zip(out, motor_speed_shares(model), strict=True):
        if v < row["velocity"]:
            row["velocity"], row["velocity_from"] = v, "motor_speed_limit"
    return out


def motor_speed_shares(model: RobotModel) -> np.ndarray:
    """Per joint, the largest |qd_j| that keeps every motor within its speed limit
    (``transmission.motor_speed_limit``) whatever the other joints do: motor i's limit
    ``v_i`` shared as ``|qd_j| <= v_i / sum_k |R_ik|`` among the joints it turns, so
    ``|R qd|_i <= sum_k |R_ik| |qd_k| <= v_i``; inf without limits."""
    n = model.n
    R = transmission_matrix(model.manifest)
    limit = model.manifest.get("parameters", {}).get("standard", {}).get("motor_speed_limit")
    if R is None or not limit:
        return np.full(n, math.inf)
    share = np.asarray(limit, dtype=float) / np.abs(R).sum(axis=1)
    return np.array([share[R[:, j] != 0].min() for j in range(n)])


def _fit(a: np.ndarray, b: np.ndarray, ranges: list[dict], grid: _Basis
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scaled coefficients and offsets: per joint the largest scale within the limits on
    ``grid``, centred in the position range."""
    q, qd, qdd = grid(a, b, np.zeros(len(ranges)))
    lo = np.array([r["lower"] for r in ranges])
    hi = np.array([r["upper"] for r in ranges])
    vel = np.array([r["velocity"] for r in ranges])
    acc = np.array([r["acceleration"] for r in ranges])
    span = np.maximum(q.max(axis=0) - q.min(axis=0), 1e-300)
    s = np.min([0.98 * (hi - lo) / span, 0.98 * vel / np.maximum(np.abs(qd).max(axis=0), 1e-300),
                0.98 * acc / np.maximum(np.abs(qdd).max(axis=0), 1e-300)], axis=0)
    offset = 0.5 * (lo + hi) - s * 0.5 * (q.max(axis=0) + q.min(axis=0))
    return a * s[:, None], b * s[:, None], offset


def _condition(model: RobotModel, a, b, offset, basis: _Basis, T: np.ndarray) -> float:
    q, qd, qdd = basis(a, b, offset)
    W = model.base_regressor(q, qd, qdd).reshape(-1, len(model.base_parameters.names)) @ T
    G = W.T @ W
    d = np.sqrt(np.diag(G))
    if not np.all(d > 0):
        return math.inf
    # columns scaled to unit norm, as forcectrl.identification.observability.scaled_condition
    ev = np.linalg.eigvalsh(G / np.outer(d, d))  # squared singular values (cond to ~1e7)
    return float(math.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else math.inf


#: how sharply the optimised objective's soft max and min follow the exact ones
SOFTNESS = 40.0
#: L-BFGS's memory (corrections kept)
_MEMORY = 30


class _Objective:
    """``log cond`` (its max and min eigenvalues softened: :data:`SOFTNESS`) of the
    column-scaled stacked base regressor as a function of the raw
    coefficients x = [a; b] (n x H each, before :func:`_fit`'s scaling), and its exact
    gradient: a reverse pass through the eigenvalues of the scaled Gram matrix, the
    regressor (one vector-Jacobian product of the generated ``base_regressor`` per point,
    by CasADi) and the Fourier basis, with :func:`_fit`'s scale and offset differentiated
    through the constraint and the grid point that set them. 60 L-BFGS iterations on the
    Panda take 1-2 s instead of the 25 s of finite differences (checked against central
    differences in ``tests/identification/test_logger_logs.py``)."""

    def __init__(self, model: RobotModel, ranges: list[dict], grid: _Basis, ts: _Basis,
                 T: np.ndarray, H: int) -> None:
        self.model, self.ranges, self.grid, self.ts, self.T, self.H = (model, ranges, grid,
                                                                        ts, T, H)
        n, pb = model.n, len(model.base_parameters.names)
        f = model.functions["base_regressor"]
        q, qd, qdd = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd"))
        A = ca.SX.sym("A", n, pb)
        g = ca.gradient(ca.sum1(ca.sum2(A * f(q, qd, qdd))), ca.vertcat(q, qd, qdd))
        self.vjp = ca.Function("vjp", [q, qd, qdd, A], [g]).map(ts.qs.shape[0])
        self.lo = np.array([r["lower"] for r in ranges])
        self.hi = np.array([r["upper"] for r in ranges])
        self.vel = np.array([r["velocity"] for r in ranges])
        self.acc = np.array([r["acceleration"] for r in ranges])

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        n, H = self.model.n, self.H
        a_raw, b_raw = x[:n * H].reshape(n, H), x[n * H:].reshape(n, H)
        a, b, offset = _fit(a_raw, b_raw, self.ranges, self.grid)
        q, qd, qdd = self.ts(a, b, offset)
        N, pb = q.shape[0], len(self.model.base_parameters.names)
        W = self.model.base_regressor(q, qd, qdd).reshape(-1, pb) @ self.T
        G = W.T @ W
        d = np.sqrt(np.diag(G))
        if not np.all(d > 0):
            return _SINGULAR, np.zeros_like(x)
        lam, V = np.linalg.eigh(G / np.outer(d, d))
        if not lam[0] > 0:
            return _SINGULAR, np.zeros_like(x)
        # log cond = (log lam_max - log lam_min) / 2 with the max and min softened (log-sum-exp
        # at SOFTNESS): the exact one is not smooth where eigenvalues cross, and L-BFGS stalls
        # on it (Panda, 60 iterations: 6.67, against 6.13 softened and 6.14 by finite
        # differences of the exact one)
        L = np.log(lam)
        up, down = np.exp(SOFTNESS * (L - L[-1])), np.exp(-SOFTNESS * (L - L[0]))
        cost = 0.5 * (L[-1] - L[0] + (np.log(up.sum()) + np.log(down.sum())) / SOFTNESS)
        c = 0.5 * (up / up.sum() - down / down.sum()) / lam  # d cost / d lam_k
        # d lam_k / dW = 2 [(W y) y^T - lam_k W diag(y^2)], y = D^-1 v_k (columns scaled)
        Y = V / d[:, None]
        gW = 2 * (W @ (Y * c) @ Y.T - W * ((Y ** 2) @ (c * lam)))
        adj = (gW @ self.T.T).reshape(N, n, pb)
        # the mapped function takes the points' adjoints side by side: [A_0, A_1, ...]
        g = np.asarray(self.vjp(q.T, qd.T, qdd.T, adj.transpose(1, 0, 2).reshape(n, N * pb)))
        gq, gqd, gqdd = g[:n].T, g[n:2 * n].T, g[2 * n:].T
        return cost, self._chain(a_raw, b_raw, gq, gqd, gqdd)

    def _chain(self, a_raw: np.ndarray, b_raw: np.ndarray, gq: np.ndarray, gqd: np.ndarray,
               gqdd: np.ndarray) -> np.ndarray:
        """The gradient over the raw coefficients from the one over q, qd, qdd at the
        points: through the basis, the scale s and the offset of :func:`_fit`."""
        n = a_raw.shape[0]
        gr, ts = self.grid, self.ts
        zero = np.zeros(n)
        Q, QD, QDD = gr(a_raw, b_raw, zero)           # the raw series on the grid
        Qt, QDt, QDDt = ts(a_raw, b_raw, zero)        # and at the points
        iM, im = Q.argmax(axis=0), Q.argmin(axis=0)
        span = np.maximum(Q.max(axis=0) - Q.min(axis=0), 1e-300)
        iv, ia = np.abs(QD).argmax(axis=0), np.abs(QDD).argmax(axis=0)
        vmax = np.maximum(np.abs(QD).max(axis=0), 1e-300)
        amax = np.maximum(np.abs(QDD).max(axis=0), 1e-300)
        ratios = np.array([0.98 * (self.hi - self.lo) / span, 0.98 * self.vel / vmax,
                           0.98 * self.acc / amax])
        active = ratios.argmin(axis=0)
        s = ratios.min(axis=0)
        c = 0.5 * (Q.max(axis=0) + Q.min(axis=0))
        g_s = (np.sum(gq * (Qt - c), axis=0) + np.sum(gqd * QDt, axis=0)
               + np.sum(gqdd * QDDt, axis=0))
        g_c = -s * gq.sum(axis=0)
        out = []
        for P, D, A, Pg, Dg, Ag in ((ts.qs, ts.ds, ts.as_, gr.qs, gr.ds, gr.as_),
                                    (ts.qc, ts.dc, ts.ac, gr.qc, gr.dc, gr.ac)):
            direct = s[:, None] * (gq.T @ P + gqd.T @ D + gqdd.T @ A)     # (n, H)
            j = np.arange(n)
            dc = 0.5 * (Pg[iM] + Pg[im])                                  # (n, H)
            ds = np.where(active[:, None] == 0, -(ratios[0] / span)[:, None]
                          * (Pg[iM] - Pg[im]),
                          np.where(active[:, None] == 1,
                                   -(ratios[1] / vmax * np.sign(QD[iv, j]))[:, None] * Dg[iv],
                                   -(ratios[2] / amax * np.sign(QDD[ia, j]))[:, None]
                                   * Ag[ia]))
            out.append(direct + g_s[:, None] * ds + g_c[:, None] * dc)
        return np.concatenate([out[0].ravel(), out[1].ravel()])


#: the cost of a singular stack (log cond of a numerically singular one is below 40)
_SINGULAR = 1e3


def _cond(cost: float) -> float:
    """cond(W_b) from the cost log cond (inf for a singular stack)."""
    return math.inf if cost >= _SINGULAR else math.exp(cost)


def excite(model: RobotModel, options: ExcitationOptions | None = None,
           progress: bool | Callable | None = None, *,
           opts: ExcitationOptions | None = None) -> Excitation:
    """An optimised Fourier excitation for ``model`` (see the module docstring).

    Parameters
    ----------
    model : RobotModel
        The generated model whose base regressor is conditioned.
    options : ExcitationOptions, optional
        Settings (defaults: 5 harmonics, 10-s period, 1 kHz). ``opts=``, its old name,
        still works with a DeprecationWarning until forcectrl 0.2.0.
    progress : bool or callable, optional
        The package's progress protocol (:mod:`forcectrl.io.progress`): told
        ``(iteration, max_iterations, "iteration k: cond(W_b) = ...")`` every 10
        iterations.
    """
    if opts is not None:
        warnings.warn(f"excite(opts=...) is now excite(options=...); opts= will be removed "
                      f"in forcectrl {REMOVED_IN}", DeprecationWarning, stacklevel=2)
        options = options or opts
    opts = options or ExcitationOptions()
    opts.check(model.n)
    tell = as_progress(progress, "excite", "iteration")
    n, H = model.n, opts.harmonics
    ranges = joint_ranges(model, opts)
    grid = _Basis(H, opts.period, np.linspace(0, opts.period, 1000, endpoint=False))
    ts = _Basis(H, opts.period, np.linspace(0, opts.period, opts.samples, endpoint=False))
    rng = np.random.default_rng(opts.seed)
    x0 = rng.normal(size=2 * n * H)
    weak = weak_directions(model)  # what no excitation can see is left out of cond
    T = weak.T

    def parts(x: np.ndarray):
        return _fit(x[:n * H].reshape(n, H), x[n * H:].reshape(n, H), ranges, grid)

    def cost(x: np.ndarray) -> float:
        c = _condition(model, *parts(x), ts, T)
        return math.log(c) if math.isfinite(c) and c > 0 else _SINGULAR

    before = _cond(cost(x0))
    count = [0]

    def step(xk: np.ndarray) -> None:
        count[0] += 1
        if count[0] % 10 == 0:
            tell(count[0], opts.max_iterations,
                 f"iteration {count[0]}: cond(W_b) = {_cond(cost(xk)):.4g}")

    x = x0
    if opts.max_iterations:
        objective = _Objective(model, ranges, grid, ts, T, H)
        # hundreds of products of 1400 x 62 matrices: BLAS threads only spin on them (22 ms
        # a cost on a busy 2-core machine against 1.5 ms on one thread, the same numbers)
        with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
            res = scipy.optimize.minimize(objective, x0, jac=True, method="L-BFGS-B",
                                          callback=step,
                                          options={"maxiter": opts.max_iterations,
                                                   "maxcor": _MEMORY})
        x = res.x if res.fun <= cost(x0) else x0
    a, b, offset = parts(x)
    after = _cond(cost(x))
    duration = opts.duration or opts.period
    t = np.arange(round(duration * opts.rate)) / opts.rate
    q, qd, qdd = fourier(a, b, offset, opts.period, t)
    R = transmission_matrix(model.manifest)
    return Excitation(t, q, qd, qdd, a, b, offset, before, after, opts,
                      {"joints": ranges, "weak": list(weak.names),
                       **({"R": R} if R is not None else {})})


def write_csv(path: Path, header: list[str], columns: list[np.ndarray]) -> None:
    """A CSV of float columns with a header line (17 significant digits)."""
    data = np.column_stack(columns)
    np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.17g")


def simulate_log(plant: RobotModel, ex: Excitation, noise: float, seed: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Torques of the "true" arm ``plant`` along ``ex`` (rnea + friction), and the same with
    seeded Gaussian noise of ``noise`` times each joint's RMS torque: (clean, noisy)."""
    tau = plant.rnea(ex.q, ex.qd, ex.qdd) + plant.friction(ex.qd)
    rms = np.sqrt(np.mean(tau ** 2, axis=0))
    rng = np.random.default_rng(seed)
    return tau, tau + noise * rms * rng.standard_normal(tau.shape)


def plot_excitation(ex: Excitation, path: Path, names: list[str]) -> None:
    """q and qd of every joint over the trajectory (PNG, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i, name in enumerate(names):
        axes[0].plot(ex.t, ex.q[:, i], lw=1, label=name)
        axes[1].plot(ex.t, ex.qd[:, i], lw=1)
    axes[0].set_ylabel("q (rad or m)")
    axes[1].set_ylabel("qd (rad/s or m/s)")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, ncol=min(len(names), 7), loc="upper right")
    axes[0].set_title(f"Fourier excitation, {ex.options.harmonics} harmonics: cond(W_b) "
                      f"{ex.condition_before:.4g} -> {ex.condition_after:.4g}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
