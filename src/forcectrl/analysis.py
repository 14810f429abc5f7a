"""Stability analysis of the force/position loops: the theorems' conditions, SPR and KYP.

The adaptive law's proof (section 5) rests on the transfer function of eq. (37),

    G(s) = c^T (sI - A)^-1 b1 = k lambda1 (s + lambda3) / (s^2 + lambda2 s + lambda1),

being strictly positive real (SPR), so that the Kalman-Yakubovich-Popov lemma gives a
symmetric positive-definite P and a positive-definite Q with A^T P + P A = -Q (41) and
P b1 = c (42) for the realization (32)-(36). On the imaginary axis

    Re G(jw) = k lambda1 [lambda1 lambda3 + w^2 (lambda2 - lambda3)]
               / |lambda1 - w^2 + j lambda2 w|^2,

so SPR needs 0 < lambda3 < lambda2: the printed condition (40), lambda3 > lambda2, is
reversed (``../shared/paper-errata.md``) and the paper's own gains (lambda2 = 30,
lambda3 = 45) lie outside the proven region.

Examples
--------
>>> from forcectrl.analysis import spr_check, kyp_pair
>>> r = spr_check(180, 30, 45)
>>> r.spr, round(r.band[0], 2), r.band[1]
(False, 23.24, inf)
>>> spr_check(180, 30, 20).spr
True
>>> kyp = kyp_pair(180, 30, 20, k=5000)
>>> bool(kyp.exists and kyp.residual_lyapunov < 1e-9 and kyp.residual_kyp < 1e-9)
True
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from forcectrl.closedloop.scenario import Scenario
from forcectrl.closedloop.stiffness import (
    RK4_IMAGINARY,
    RK4_REAL,
    PlantModes,
    plant_modes,
    plant_warnings,
)
from forcectrl.model.loader import RobotModel

__all__ = [
    "AnalysisReport",
    "Condition",
    "KYPResult",
    "LoopPoles",
    "SPRResult",
    "analyze",
    "axes_statement",
    "contact_loop",
    "contact_step_map",
    "dynamics_statement",
    "filter_loop",
    "force_loop_known_stiffness",
    "gain_warnings",
    "kyp_pair",
    "largest_stable_Ts",
    "null_space_loop",
    "orientation_loop",
    "payload_offset",
    "position_loop",
    "position_step_map",
    "realization",
    "slotine_li_loop",
    "spr_check",
    "theorem1_conditions",
    "theorem2_conditions",
]


# --------------------------------------------------------------------------- SPR and KYP

def realization(lambda1: float, lambda2: float, lambda3: float,
                k: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The minimal realization (32)-(36): ``A``, ``b1``, ``b2``, ``c``.

    ``A = [[0, -lambda1], [1, -lambda2]]``, ``b1 = [k lambda1 lambda3, k lambda1]``,
    ``b2 = [1, 0]``, ``c = [0, 1]``; ``c^T (sI - A)^-1 b1`` is G(s) of eq. (37).
    """
    A = np.array([[0.0, -lambda1], [1.0, -lambda2]])
    b1 = np.array([k * lambda1 * lambda3, k * lambda1])
    return A, b1, np.array([1.0, 0.0]), np.array([0.0, 1.0])


def re_G(w: np.ndarray | float, lambda1: float, lambda2: float, lambda3: float,
         k: float = 1.0) -> np.ndarray:
    """Re G(jw) of eq. (37) (closed form, see the module docstring)."""
    w = np.asarray(w, dtype=float)
    num = k * lambda1 * (lambda1 * lambda3 + w**2 * (lambda2 - lambda3))
    return num / ((lambda1 - w**2) ** 2 + (lambda2 * w) ** 2)


@dataclass(frozen=True)
class SPRResult:
    """Outcome of :func:`spr_check` for G(s) of eq. (37)."""

    lambda1: float
    """Force-filter gain lambda1."""
    lambda2: float
    """Force-filter damping lambda2 (1/s)."""
    lambda3: float
    """Filter pole lambda3 of eq. (25) (1/s)."""
    k: float
    """Contact stiffness k (N/m), a positive gain of G."""
    hurwitz: bool
    """The denominator s^2 + lambda2 s + lambda1 has both roots in the open left half-plane."""
    positive_on_axis: bool
    """Re G(jw) > 0 for every finite w >= 0 (decided from the numerator's coefficients)."""
    high_frequency: bool
    """lim_{w->inf} w^2 Re G(jw) = k lambda1 (lambda2 - lambda3) > 0."""
    spr: bool
    """All three hold: G is strictly positive real (Khalil, Lemma 6.1)."""
    numerator: tuple[float, float]
    """Re G(jw) |D(jw)|^2 = a + b w^2: the coefficients (a, b)."""
    band: tuple[float, float] | None
    """Frequencies (rad/s) where Re G(jw) <= 0, ``(w_lo, w_hi)`` (``inf`` allowed), or None."""
    sweep_min: float
    """Smallest Re G(jw) over a logarithmic sweep (a numerical cross-check)."""
    reasons: tuple[str, ...] = ()
    """Why G is not SPR, in words (empty when it is)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (``inf`` as the string ``"inf"``)."""
        d = asdict(self)
        if self.band is not None:
            d["band"] = [b if math.isfinite(b) else "inf" for b in self.band]
        d["reasons"] = list(self.reasons)
        d["numerator"] = list(self.numerator)
        return d


def _sweep(lambda1: float, lambda2: float, lambda3: float,
           band: tuple[float, float] | None) -> np.ndarray:
    w = np.logspace(-3, 5, 4001)
    extra = [x for x in (band or ()) if math.isfinite(x) and x > 0]
    extra += [math.sqrt(lambda1)] if lambda1 > 0 else []
    return np.unique(np.concatenate([w, extra, [0.0]]))


def spr_check(lambda1: float, lambda2: float, lambda3: float, k: float = 1.0) -> SPRResult:
    """Decide whether G(s) = k lambda1 (s + lambda3) / (s^2 + lambda2 s + lambda1) is SPR.

    Implements the conditions behind eqs. (37)-(40) with the corrected (40): G is SPR iff
    the denominator is Hurwitz (lambda1 > 0, lambda2 > 0), Re G(jw) > 0 for all w, and
    ``lim w^2 Re G(jw) > 0``. The sign of ``Re G(jw) |D(jw)|^2 = a + b w^2`` with
    ``a = k lambda1^2 lambda3`` and ``b = k lambda1 (lambda2 - lambda3)`` decides the axis
    condition exactly; a logarithmic sweep is recorded as a cross-check.

    Parameters
    ----------
    lambda1, lambda2, lambda3 : float
        The gains of eqs. (14) and (25).
    k : float
        Contact stiffness (only its sign matters for SPR).

    Returns
    -------
    SPRResult
        With ``band`` the frequency interval where Re G(jw) <= 0 when the axis condition
        fails (e.g. ``(23.24, inf)`` for the paper's lambda1 = 180, lambda2 = 30,
        lambda3 = 45).
    """
    l1, l2, l3 = float(lambda1), float(lambda2), float(lambda3)
    hurwitz = l1 > 0 and l2 > 0
    a, b = k * l1 * l1 * l3, k * l1 * (l2 - l3)
    # a + b x over x = w^2 >= 0
    band: tuple[float, float] | None
    if a > 0 and b >= 0:
        band = None
    elif a > 0 and b < 0:
        band = (math.sqrt(a / -b), math.inf)
    elif a <= 0 and b > 0:
        band = (0.0, math.sqrt(-a / b))
    else:  # a <= 0 and b <= 0
        band = (0.0, math.inf)
    positive = band is None
    high = b > 0
    reasons = []
    if not hurwitz:
        reasons.append(f"s^2 + lambda2 s + lambda1 is not Hurwitz (needs lambda1 > 0 and "
                       f"lambda2 > 0; lambda1 = {l1:g}, lambda2 = {l2:g})")
    if band is not None:
        lo, hi = band
        where = (f"for w >= {lo:.4g} rad/s" if math.isinf(hi) and lo > 0 else
                 "at every w" if math.isinf(hi) else
                 f"for {lo:.4g} <= w <= {hi:.4g} rad/s")
        reasons.append(f"Re G(jw) <= 0 {where}")
    if not high:
        reasons.append(f"lim w^2 Re G(jw) = k lambda1 (lambda2 - lambda3) = {b:.4g} is not > 0 "
                       f"(needs lambda3 < lambda2)")
    if l3 <= 0:
        reasons.append(f"lambda3 = {l3:g} must be > 0")
    spr = hurwitz and positive and high
    w = _sweep(l1, l2, l3, band)
    with np.errstate(divide="ignore", invalid="ignore"):
        vals = re_G(w, l1, l2, l3, k)
    sweep_min = float(np.nanmin(vals)) if np.isfinite(vals).any() else math.nan
    return SPRResult(l1, l2, l3, float(k), hurwitz, positive, high, spr, (a, b), band,
                     sweep_min, tuple(reasons) if not spr else ())


@dataclass(frozen=True)
class KYPResult:
    """Outcome of :func:`kyp_pair`: the matrices of eqs. (41)-(42), or why none exist."""

    exists: bool
    """A pair (P, Q) was found (G is SPR)."""
    P: np.ndarray | None
    """Symmetric positive-definite P with P b1 = c (42)."""
    Q: np.ndarray | None
    """Positive-definite Q = -(A^T P + P A) (41)."""
    p: float | None
    """Largest eigenvalue of P (the p of eq. (44))."""
    q: float | None
    """Smallest eigenvalue of Q (the q of eq. (44))."""
    mu_min: float | None
    """p^2 / q: any mu above it makes Vdot <= 0 in eq. (44)."""
    residual_lyapunov: float | None
    """max |A^T P + P A + Q|."""
    residual_kyp: float | None
    """max |P b1 - c|."""
    statement: str
    """A sentence stating the result."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        d = asdict(self)
        for key in ("P", "Q"):
            if d[key] is not None:
                d[key] = np.asarray(d[key]).tolist()
        return d


def kyp_pair(lambda1: float, lambda2: float, lambda3: float, k: float = 1.0) -> KYPResult:
    """A KYP pair (P, Q) of eqs. (41)-(42) for the realization (32)-(36), and mu of (44).

    P b1 = c fixes two of P's three entries; the free entry ``t = P[0, 1]`` is chosen to
    maximize the smallest eigenvalue of Q subject to P > 0 (a bounded scalar search), so
    the returned Q is as well conditioned as this family allows.

    Returns
    -------
    KYPResult
        ``exists = False`` with the reason when G of eq. (37) is not SPR (by the KYP lemma
        no such pair exists then).
    """
    spr = spr_check(lambda1, lambda2, lambda3, k)
    if not spr.spr:
        return KYPResult(False, None, None, None, None, None, None, None,
                         "no symmetric P > 0, Q > 0 with A^T P + P A = -Q and P b1 = c exist: "
                         "G(s) of eq. (37) is not strictly positive real ("
                         + "; ".join(spr.reasons) + ")")
    A, b1, _, c = realization(lambda1, lambda2, lambda3, k)
    beta1, beta2 = b1

    def P_of(t: float) -> np.ndarray:
        # P b1 = c: p11 beta1 + t beta2 = 0, t beta1 + p22 beta2 = 1
        return np.array([[-t * beta2 / beta1, t], [t, (1 - t * beta1) / beta2]])

    def margin(t: float) -> float:
        P = P_of(t)
        Q = -(A.T @ P + P @ A)
        return min(np.linalg.eigvalsh(P).min(), np.linalg.eigvalsh(Q).min())

    # P > 0 needs t < 0 (p11 > 0); scan decades for a feasible start, then refine.
    ts = -np.logspace(-16, 4, 400) / max(abs(beta1), abs(beta2), 1.0)
    vals = np.array([margin(t) for t in ts])
    i = int(np.argmax(vals))
    lo, hi = ts[min(i + 1, len(ts) - 1)], ts[max(i - 1, 0)]
    res = minimize_scalar(lambda t: -margin(t), bounds=(lo, hi), method="bounded",
                          options={"xatol": abs(ts[i]) * 1e-10})
    t = res.x if -res.fun >= vals[i] else ts[i]
    if margin(t) <= 0:
        return KYPResult(False, None, None, None, None, None, None, None,
                         "G(s) is SPR but the search found no positive-definite pair "
                         "(numerically ill-conditioned gains)")
    P = P_of(t)
    P = (P + P.T) / 2
    Q = -(A.T @ P + P @ A)
    p, q = float(np.linalg.eigvalsh(P).max()), float(np.linalg.eigvalsh(Q).min())
    r_lyap = float(np.abs(A.T @ P + P @ A + Q).max())
    r_kyp = float(np.abs(P @ b1 - c).max())
    return KYPResult(True, P, Q, p, q, p * p / q, r_lyap, r_kyp,
                     f"P > 0 and Q > 0 satisfy (41)-(42) (residuals {r_lyap:.1e}, {r_kyp:.1e}); "
                     f"any mu > p^2/q = {p * p / q:.4g} gives Vdot <= 0 in (44)")


# --------------------------------------------------------------------------- theorems, poles

@dataclass(frozen=True)
class Condition:
    """One hypothesis of a theorem and whether the gains meet it."""

    name: str
    """The hypothesis, e.g. ``0 < lambda3 < lambda2``."""
    holds: bool
    """Whether it holds."""
    detail: str
    """The values it was checked on."""


def theorem1_conditions(kP: float, kD: float, lambda1: float, lambda2: float) -> list[Condition]:
    """Hypotheses of Theorem 1 (known stiffness): kP, kD, lambda1, lambda2 > 0."""
    return [Condition(f"{n} > 0", v > 0, f"{n} = {v:g}")
            for n, v in (("kP", kP), ("kD", kD), ("lambda1", lambda1), ("lambda2", lambda2))]


def theorem2_conditions(kP: float, kD: float, gamma: float, lambda1: float, lambda2: float,
                        lambda3: float) -> list[Condition]:
    """Hypotheses of Theorem 2 (adaptive), with (40) corrected to 0 < lambda3 < lambda2."""
    out = [Condition(f"{n} > 0", v > 0, f"{n} = {v:g}")
           for n, v in (("kP", kP), ("kD", kD), ("gamma", gamma), ("lambda1", lambda1),
                        ("lambda2", lambda2))]
    out.append(Condition("0 < lambda3 < lambda2 (corrected (40))", 0 < lambda3 < lambda2,
                         f"lambda3 = {lambda3:g}, lambda2 = {lambda2:g}"))
    return out


@dataclass(frozen=True)
class LoopPoles:
    """Poles of one loop, continuous and as simulated at Ts (sampled data).

    The sampled loop is the one the simulation runs: the plant is continuous under a
    zero-order hold (exact inverse dynamics make the task space a double integrator,
    ``p'' = a`` with ``a`` held over each sample), the controller's states advance by forward
    Euler, and the force is read at the sample instants.
    """

    name: str
    """Which loop."""
    polynomial: tuple[float, ...]
    """Continuous characteristic polynomial, highest power first (1, a1, ..., a0)."""
    poles: tuple[complex, ...]
    """Continuous-time poles."""
    stable: bool
    """All poles in the open left half-plane."""
    Ts: float
    """Sample time (s)."""
    z_poles: tuple[complex, ...]
    """Eigenvalues of the sampled loop's one-sample map at Ts."""
    z_stable: bool
    """All z-poles strictly inside the unit circle."""
    z_radius: float
    """Largest |z|."""
    step_map: Any = field(default=None, repr=False, compare=False)
    """The sampled loop's one-sample map, Ts -> matrix (for :attr:`Ts_max`)."""

    @property
    def Ts_max(self) -> float:
        """Largest Ts keeping the sampled loop stable (inf if none was found up to 10 s).

        Found by :func:`largest_stable_Ts` on first use only: the warnings of every
        ``simulate`` need |z| at the scenario's Ts, not the limit of a stable loop.
        """
        if "_Ts_max" not in self.__dict__:
            limit = math.inf if self.step_map is None else largest_stable_Ts(self.step_map)
            object.__setattr__(self, "_Ts_max", limit)
        return self.__dict__["_Ts_max"]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (complex numbers as [re, im])."""
        d = {k: v for k, v in asdict(self).items() if k != "step_map"}
        d["poles"] = [[z.real, z.imag] for z in self.poles]
        d["z_poles"] = [[z.real, z.imag] for z in self.z_poles]
        d["Ts_max"] = self.Ts_max if math.isfinite(self.Ts_max) else "inf"
        return d


def _radius(M: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def largest_stable_Ts(step_map: Any, hi: float = 10.0) -> float:
    """Largest Ts with the spectral radius of ``step_map(Ts)`` below 1 (bisection).

    The stable set is taken from 0 up: a log scan from 1e-6 s finds the first unstable Ts,
    bisection refines the edge to 1e-9 relative. Returns inf when none is unstable up to ``hi``.
    """
    grid = np.geomspace(1e-6, hi, 150)
    prev = 0.0
    for T in grid:
        if _radius(step_map(T)) >= 1.0:
            lo, up = prev, float(T)
            for _ in range(80):
                mid = 0.5 * (lo + up)
                if _radius(step_map(mid)) >= 1.0:
                    up = mid
                else:
                    lo = mid
                if up - lo <= 1e-9 * up:
                    break
            return lo
        prev = float(T)
    return math.inf


def _loop(name: str, A: np.ndarray, step_map: Any, Ts: float) -> LoopPoles:
    poly = tuple(float(c) for c in np.real(np.poly(A)))
    poles = tuple(complex(v) for v in np.linalg.eigvals(A))
    z = tuple(complex(v) for v in np.linalg.eigvals(step_map(Ts)))
    radius = max(abs(v) for v in z)
    return LoopPoles(name, poly, poles, all(v.real < 0 for v in poles), Ts, z, radius < 1,
                     radius, step_map)


def position_step_map(kP: float, kD: float, Ts: float) -> np.ndarray:
    """One sample of the position loop: ``[e, e']`` under ZOH of ``a = -kP e - kD e'``."""
    T = Ts
    return np.array([[1 - kP * T * T / 2, T - kD * T * T / 2], [-kP * T, 1 - kD * T]])


def position_loop(kP: float, kD: float, Ts: float) -> LoopPoles:
    """Position error dynamics (17)-(18), s^2 + kD s + kP, and its sampled loop.

    Sampled: ``e`` is a double integrator under a zero-order hold of ``a = -kP e - kD e'``;
    its one-sample map is :func:`position_step_map`, stable for ``Ts < 2 / kD`` when
    ``kP = kD^2 / 4`` (Jury: ``1 + trace + det = 4 - 2 kD Ts``).
    """
    A = np.array([[0.0, 1.0], [-kP, -kD]])
    return _loop("position, eqs. (17)-(18)", A, lambda T: position_step_map(kP, kD, T), Ts)


def orientation_loop(kP_o: float, kD_o: float, Ts: float) -> LoopPoles:
    """Orientation error dynamics of the full-pose task, linearized: s^2 + kD_o s + kP_o / 2.

    With ``a_o = -kD_o omega + kP_o e_O`` and a constant R_d, ``omega' = a_o``; e_O, the
    vector part of the error quaternion, moves as ``e_O' = -(eta I - [eps]x) omega / 2``,
    about ``-omega / 2`` near the goal, so ``e_O'' + kD_o e_O' + (kP_o / 2) e_O = 0``: the
    position loop's polynomial with half the stiffness (the 1/2 of the quaternion
    kinematics). Sampled as that loop (:func:`position_step_map`).
    """
    A = np.array([[0.0, 1.0], [-kP_o / 2, -kD_o]])
    return _loop("orientation, s^2 + kD_o s + kP_o / 2", A,
                 lambda T: position_step_map(kP_o / 2, kD_o, T), Ts)


def null_space_loop(kN: float, Ts: float, kq: float = 0.0) -> LoopPoles:
    """Joint motion in the null space of a redundant arm, ``qdd = -kN qd + kq (q_post - q)``
    projected on it (``controller.posture``): ``s^2 + kN s + kq``, the shipped default
    ``kq = kN^2 / 4`` a double pole at ``-kN / 2``; without a posture (``kq = 0``) the
    velocity loop ``s + kN``.

    Sampled: the commanded acceleration is held over the sample, as the position loop's
    (:func:`position_step_map` with ``kP = kq``, ``kD = kN``); ``s + kN`` as
    ``qd_{k+1} = (1 - kN Ts) qd_k``, stable for ``Ts < 2 / kN``.

    Examples
    --------
    >>> lp = null_space_loop(20.0, 1e-3, kq=100.0)
    >>> [round(p.real, 9) for p in lp.poles], lp.z_stable
    ([-10.0, -10.0], True)
    >>> null_space_loop(20.0, 1e-3, kq=1e7).z_stable
    False
    """
    if kq > 0:
        A = np.array([[0.0, 1.0], [-kq, -kN]])
        return _loop(f"null space with the posture, s^2 + kN s + k = s^2 + {kN:.4g} s + "
                     f"{kq:.4g}", A, lambda T: position_step_map(kq, kN, T), Ts)
    return _loop("null space, s + kN", np.array([[-kN]]),
                 lambda T: np.array([[1 - kN * T]]), Ts)


def contact_step_map(kP: float, kD: float, lambda1: float, lambda2: float, kg: float,
                     Ts: float) -> np.ndarray:
    """One sample of the loop along the normal in contact, state ``[x, x', xi, xi']``.

    ``x`` is the penetration n^T (p - p0) (f_n = k x), references constant, and the force
    action ``f_c = -kg x`` with ``kg = k g`` (g = 1/k_hat for (15), 1 for (13), theta_hat for
    (24) frozen). Controller: xi'' = -lambda2 xi' + lambda1 f_c (14) and a = a_p + a_f of
    (10)-(12), xi by forward Euler; plant: x'' = a under a zero-order hold.
    """
    T = Ts
    # xidd = -l2 xid - l1 kg x ; a = -kD v - kP x + xidd + kD xid + kP xi
    xidd = np.array([-lambda1 * kg, 0.0, 0.0, -lambda2])
    a = np.array([-kP, -kD, kP, kD]) + xidd
    M = np.zeros((4, 4))
    M[0] = np.array([1.0, T, 0.0, 0.0]) + T * T / 2 * a
    M[1] = np.array([0.0, 1.0, 0.0, 0.0]) + T * a
    M[2] = np.array([0.0, 0.0, 1.0, T])
    M[3] = np.array([0.0, 0.0, 0.0, 1.0]) + T * xidd
    return M


def contact_loop(kP: float, kD: float, lambda1: float, lambda2: float, kg: float, Ts: float,
                 name: str) -> LoopPoles:
    """The loop along the normal in contact (:func:`contact_step_map`).

    Continuous poles: those of the position loop, s^2 + kD s + kP, and of the force loop,
    s^2 + lambda2 s + kg lambda1 (eq. (23) when kg = k/k_hat = 1), since a_f cancels the
    position dynamics (section 3).
    """
    xidd = np.array([-lambda1 * kg, 0.0, 0.0, -lambda2])
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    A[1] = np.array([-kP, -kD, kP, kD]) + xidd
    A[3] = xidd
    return _loop(name, A, lambda T: contact_step_map(kP, kD, lambda1, lambda2, kg, T), Ts)


def force_loop_known_stiffness(kP: float, kD: float, lambda1: float, lambda2: float,
                               ratio: float, Ts: float, name: str | None = None) -> LoopPoles:
    """Force loop of the known-stiffness law with k_hat != k, in contact.

    Substituting f_c = phi / k_hat (15)-(16) and (22) into (14) gives
    ``f~'' + lambda2 f~' + (k/k_hat) lambda1 f~ = (1 - k/k_hat)(fdd_d + lambda2 fd_d) + eps'``,
    which is eq. (23) when k_hat = k: the force poles are those of s^2 + lambda2 s + r lambda1
    with ``r = k / k_hat``. The sampled loop is :func:`contact_step_map` with kg = r.
    """
    return contact_loop(kP, kD, lambda1, lambda2, ratio, Ts,
                        name or f"contact, known stiffness, k/k_hat = {ratio:.4g}")


def filter_loop(lambda3: float, Ts: float) -> LoopPoles:
    """The phibar filter (25), s + lambda3, by forward Euler: z = 1 - Ts lambda3."""
    A = np.array([[-lambda3]])
    return _loop("phibar filter, eq. (25)", A, lambda T: np.array([[1 - T * lambda3]]), Ts)


# --------------------------------------------------------------------------- report

@dataclass
class AnalysisReport:
    """Everything :func:`analyze` finds for one scenario."""

    scenario: str
    """Scenario name."""
    law: str
    """Force law."""
    theorem: str
    """``Theorem 1``, ``Theorem 2`` or ``none`` (regulation has no theorem in the paper)."""
    conditions: list[Condition]
    """The theorem's hypotheses."""
    spr: SPRResult | None
    """SPR of eq. (37) (adaptive law)."""
    kyp: KYPResult | None
    """KYP pair (adaptive law)."""
    loops: list[LoopPoles]
    """Position loop and contact loop poles (continuous and sampled)."""

    @property
    def Ts_max(self) -> float:
        """Largest stable sample time over all loops (s)."""
        return min(lp.Ts_max for lp in self.loops)
    warnings: list[str] = field(default_factory=list)
    """Gains outside the proven region, an unstable discretization, or plant modes the RK4
    step cannot resolve, in words."""
    plant: PlantModes | None = None
    """The plant's fastest friction and contact modes and the integrator's step
    (:mod:`forcectrl.closedloop.stiffness`)."""
    force_axes: str = "all"
    """Where the force loop acts (``controller.force_axes``)."""
    force_axes_statement: str = ""
    """What the analysis proves, and does not, about the force axes (:func:`axes_statement`)."""
    dynamics_statement: str = ""
    """With ``controller.dynamics``: what the analysis proves, and does not, about the
    adaptive position loop (:func:`dynamics_statement`)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {"scenario": self.scenario, "law": self.law, "theorem": self.theorem,
                "conditions": [asdict(c) for c in self.conditions],
                "spr": self.spr.to_dict() if self.spr else None,
                "kyp": self.kyp.to_dict() if self.kyp else None,
                "loops": [lp.to_dict() for lp in self.loops],
                "plant": self.plant.to_dict() if self.plant else None,
                "force_axes": {"mode": self.force_axes,
                               "statement": self.force_axes_statement},
                "dynamics": self.dynamics_statement or None,
                "warnings": list(self.warnings)}

    def to_markdown(self) -> str:
        """A readable report."""
        out = [f"# Stability analysis: {self.scenario} ({self.law} law)", ""]
        if self.conditions:
            out += [f"## Hypotheses of {self.theorem}", "", "| condition | holds | values |",
                    "|---|---|---|"]
            out += [f"| {c.name} | {'yes' if c.holds else '**no**'} | {c.detail} |"
                    for c in self.conditions]
            out.append("")
        if self.spr is not None:
            s = self.spr
            a, b = s.numerator
            out += ["## Strict positive realness of G(s), eq. (37)", "",
                    f"G(s) = {s.k:g} * {s.lambda1:g} (s + {s.lambda3:g}) / "
                    f"(s^2 + {s.lambda2:g} s + {s.lambda1:g})", "",
                    f"- denominator Hurwitz: {'yes' if s.hurwitz else 'no'}",
                    f"- Re G(jw) |D(jw)|^2 = {a:.6g} {'-' if b < 0 else '+'} {abs(b):.6g} w^2: "
                    f"{'> 0 for all w' if s.positive_on_axis else 'not > 0 everywhere'}",
                    f"- lim w^2 Re G(jw) = {b:.6g}: {'> 0' if s.high_frequency else 'not > 0'}",
                    f"- sweep (1e-3 ... 1e5 rad/s): min Re G(jw) = {s.sweep_min:.4g}",
                    f"- **SPR: {'yes' if s.spr else 'no'}**"]
            if s.band is not None:
                lo, hi = s.band
                out.append(f"- violating band: {lo:.4g} <= w <= "
                           f"{'inf' if math.isinf(hi) else f'{hi:.4g}'} rad/s")
            out.append("")
        if self.kyp is not None:
            out += ["## KYP pair, eqs. (41)-(42)", "", self.kyp.statement]
            if self.kyp.exists:
                out += ["", f"P = {np.array2string(self.kyp.P, precision=6)}",
                        f"Q = {np.array2string(self.kyp.Q, precision=6)}",
                        f"p = {self.kyp.p:.6g}, q = {self.kyp.q:.6g}, "
                        f"mu > {self.kyp.mu_min:.6g}"]
            out.append("")
        limit = min(lp.Ts_max for lp in self.loops)
        out += ["## Loop poles", "", "Sampled loop: the plant under a zero-order hold, the "
                "controller states by forward Euler, the force read at the samples. Largest "
                f"stable Ts over all loops: {'inf' if math.isinf(limit) else f'{limit:.4g} s'}.",
                "", f"| loop | poles (s) | stable | z-poles (Ts = {self.loops[0].Ts:g} s) | "
                "max abs z | Ts limit |", "|---|---|---|---|---|---|"]
        for lp in self.loops:
            ps = ", ".join(_complex_text(p, 4) for p in lp.poles)
            zs = ", ".join(_complex_text(z, 6) for z in lp.z_poles)
            lim = "inf" if math.isinf(lp.Ts_max) else f"{lp.Ts_max:.4g} s"
            out.append(f"| {lp.name} | {ps} | {'yes' if lp.stable else '**no**'} | {zs} | "
                       f"{lp.z_radius:.6f}{'' if lp.z_stable else ' (**unstable**)'} | {lim} |")
        out.append("")
        if self.plant is not None:
            pm = self.plant
            how = (f"RK4 (stable for h x rate < {RK4_REAL:g} on the real axis, "
                   f"{RK4_IMAGINARY:.4g} on the imaginary one)" if pm.integrator == "rk4" else
                   "the linearly implicit ROS2 (stable at any step)")
            out += ["## Plant", "", f"Integrator: {how}, step Ts / substeps = {pm.step:.4g} s; "
                    "a mode is resolved for h x rate below 1.", "",
                    "| mode | rate | time constant | h x rate |", "|---|---|---|---|"]
            rows = [(f"friction, joint {pm.friction_joint}", pm.friction_rate),
                    ("contact along the normal", pm.contact_omega)]
            if pm.contact_friction_rate:
                rows.append(("friction at the contact (at rest, peak force)",
                             pm.contact_friction_rate))
            if pm.stop_omega:
                rows.append((f"joint stop, joint {pm.stop_joint} (the stiffest)", pm.stop_omega))
            for name, rate in rows:
                tc = "-" if rate == 0 else f"{1 / rate:.4g} s"
                out.append(f"| {name} | {rate:.4g} | {tc} | {pm.step * rate:.4g} |")
            out.append("")
        if self.force_axes_statement:
            out += ["## Force axes", "", f"`{self.force_axes}`: {self.force_axes_statement}", ""]
        if self.dynamics_statement:
            out += ["## Adapted dynamics", "", self.dynamics_statement, ""]
        out += ["## Warnings", ""] + ([f"- {w}" for w in self.warnings] or ["none"])
        return "\n".join(out) + "\n"


def axes_statement(mode: str, friction: float | None) -> str:
    """What the loop analysis proves about the force axes ``mode`` (``all``, ``normal``,
    ``estimated``) on a plane with friction coefficient ``friction`` (None: frictionless),
    and what it does not."""
    if mode == "all":
        text = ("the force loop acts on all three axes, as in the paper: the theorems and "
                "loop poles above hold as stated on a frictionless plane.")
        if friction:
            text += (f" With friction at the contact (mu = {friction:g}) the friction's "
                     f"tangential force enters the force error, and the force filter's "
                     f"integral action xi pushes against the position loop along the motion "
                     f"(the motion stalls); the theorems do not cover it. force_axes: normal "
                     f"(or estimated) removes it.")
        return text
    text = ("the force error is projected on one direction nu: along nu the loop is the "
            "paper's, with the plane's stiffness along its normal (the theorems and the loop "
            "poles above hold along nu); across nu the tool is position-controlled by eq. "
            "(11) alone (the position loop's poles). Friction at the contact acts across the "
            "normal and is cancelled by the J^T f feed-forward of eq. (8).")
    if mode == "normal":
        return "nu is the scenario's normal n; " + text
    return ("nu is the controller's own estimate n_hat, a recursive least-squares fit of the "
            "plane and its compliance to p, J qd and f (forcectrl.closedloop.surface); with "
            "n_hat at the true normal, " + text + " Not proven here: that n_hat converges (it "
            "does under the fit's assumptions, a compliant plane and friction along the sliding "
            "velocity, when the task separates the tilt from the compliance: a motion along "
            "each tangent at constant force, or a force change at rest), nor the loop's "
            "stability while n_hat moves. An estimate off by an angle e leaves about e times "
            "the position error along the normal as an error in the plane.")


def analyze(sc: Scenario, with_kyp: bool = True) -> AnalysisReport:
    """Check a scenario's gains against Theorems 1 and 2 and the discrete implementation.

    Parameters
    ----------
    sc : Scenario
        A loaded scenario (its gains, law, true stiffness and Ts are used).
    with_kyp : bool
        Search for the KYP pair (adaptive law). The warnings do not depend on it, so
        :func:`gain_warnings` skips the search (it is most of the cost).
    """
    g, k = sc.gains, sc.environment.stiffness
    loops, dyn_text = [position_loop(g.kP, g.kD, sc.Ts)], ""
    if sc.dynamics is not None:  # the force loop sees Slotine-Li's loop as this PD
        kds = _slotine_li_rates(sc)
        loops = [slotine_li_loop(sc.dynamics.lam, kd, sc.Ts) for kd in kds]
        g = dataclasses.replace(g, kP=sc.dynamics.lam * kds[0], kD=sc.dynamics.lam + kds[0])
        dyn_text = dynamics_statement(sc, kds)
    spr = kyp = None
    warn: list[str] = []
    if g.law == "known_stiffness":
        theorem, conds = "Theorem 1", theorem1_conditions(g.kP, g.kD, g.lambda1, g.lambda2)
        ratio = k / g.k_hat
        loops.append(force_loop_known_stiffness(g.kP, g.kD, g.lambda1, g.lambda2, ratio,
                                                sc.Ts))
        if not math.isclose(ratio, 1.0, rel_tol=1e-9):
            warn.append(f"k_hat = {g.k_hat:g} N/m differs from the true stiffness {k:g} N/m "
                        f"(k/k_hat = {ratio:.4g}): Theorem 1 assumes k known; the force loop "
                        f"s^2 + {g.lambda2:g} s + {ratio * g.lambda1:.4g} is stable but the "
                        f"force error is driven by (1 - k/k_hat)(fdd_d + lambda2 fd_d)")
    elif g.law == "adaptive":
        theorem = "Theorem 2"
        conds = theorem2_conditions(g.kP, g.kD, g.gamma, g.lambda1, g.lambda2, g.lambda3)
        spr = spr_check(g.lambda1, g.lambda2, g.lambda3, k)
        kyp = kyp_pair(g.lambda1, g.lambda2, g.lambda3, k) if with_kyp else None
        loops.append(contact_loop(g.kP, g.kD, g.lambda1, g.lambda2, k * g.theta0, sc.Ts,
                                  f"contact, adaptive at theta_hat(0): k theta0 = "
                                  f"{k * g.theta0:.4g}"))
        loops.append(contact_loop(g.kP, g.kD, g.lambda1, g.lambda2, 1.0, sc.Ts,
                                  "contact, adaptive at theta_hat = 1/k, eq. (23)"))
        loops.append(filter_loop(g.lambda3, sc.Ts))
        if not spr.spr:
            warn.append("gains outside the proven region of Theorem 2: G(s) of eq. (37) is "
                        "not strictly positive real (" + "; ".join(spr.reasons) + "); the "
                        "corrected condition (40) is 0 < lambda3 < lambda2 (lambda3 = "
                        f"{g.lambda3:g}, lambda2 = {g.lambda2:g}). The run is an experiment "
                        "the theorem does not cover.")
    else:
        theorem, conds = "none", []
        loops.append(contact_loop(g.kP, g.kD, g.lambda1, g.lambda2, k, sc.Ts,
                                  "contact, regulation (13), k lambda1"))
    if sc.dynamics is not None:
        loops += _slotine_li_pose_loops(sc)
    elif sc.orientation == "full":
        loops.append(orientation_loop(g.kP_o, g.kD_o, sc.Ts))
    if sc.dynamics is None and len(sc.q0) > sc.m:
        loops.append(null_space_loop(g.kN, sc.Ts, g.kq))
    for c in conds:
        if not c.holds and "lambda3" not in c.name:
            warn.append(f"{theorem} needs {c.name} ({c.detail})")
    for lp in loops:
        if not lp.z_stable:
            warn.append(f"{lp.name}: the loop as sampled at Ts = {sc.Ts:g} s (zero-order hold, "
                        f"controller by forward Euler) is unstable (max |z| = "
                        f"{lp.z_radius:.4g}); Ts must be below {lp.Ts_max:.4g} s")
    modes = plant_modes(sc)
    warn += plant_warnings(sc, modes)
    fr = sc.environment.friction
    if fr is not None and fr.coefficient > 0 and sc.force_axes.mode == "all":
        warn.append(f"friction at the contact (mu = {fr.coefficient:g}) with the force loop on "
                    f"all axes: the tangential friction force is a force error the integral "
                    f"action xi turns against the motion; set controller.force_axes to normal "
                    f"(or estimated)")
    statement = axes_statement(sc.force_axes.mode, fr.coefficient if fr is not None else None)
    return AnalysisReport(sc.name, g.law, theorem, conds, spr, kyp, loops, warn, modes,
                          sc.force_axes.mode, statement, dyn_text)


def _slotine_li_pose_loops(sc: Scenario) -> list[LoopPoles]:
    """Slotine and Li's orientation loop, ``(s + lambda/2)(s + kd)`` (the quaternion's 1/2:
    ``s^2 + kD_o s + kP_o / 2`` with ``kP_o = lambda kd``, ``kD_o = kd + lambda / 2``), and
    for a redundant arm its null-space loop ``(s + kd)(s + k / kN)``."""
    g, lam, kd = sc.gains, sc.dynamics.lam, _slotine_li_rates(sc)[0]
    loops = []
    if sc.orientation == "full":
        loops.append(orientation_loop(lam * kd, kd + lam / 2, sc.Ts))
    if len(sc.q0) > sc.m:
        k_post = g.kq / g.kN if g.kN > 0 else 0.0
        lp = position_loop(kd * k_post, kd + k_post, sc.Ts)
        loops.append(dataclasses.replace(lp, name=f"null space, (s + kd)(s + k / kN) = "
                                                  f"(s + {kd:.4g})(s + {k_post:.4g})"))
    return loops


def _slotine_li_rates(sc: Scenario) -> list[float]:
    """The damping rates of Slotine and Li's loop at the start: the eigenvalues of
    ``B_hat(q0)^-1 K_D`` (all kd for ``K_D = kd B_hat(q0)``), smallest first (the first and
    the last, or the one)."""
    if sc.dynamics.kd is not None:
        return [sc.dynamics.kd]
    B = np.asarray(sc.model.B(np.array(sc.q0)))
    lam = np.sort(np.real(np.linalg.eigvals(np.linalg.solve(B, np.asarray(sc.dynamics.K_D)))))
    return [float(lam[0])] if math.isclose(lam[0], lam[-1]) else [float(lam[0]),
                                                                  float(lam[-1])]


def slotine_li_loop(lam: float, kd: float, Ts: float) -> LoopPoles:
    """Slotine and Li's position loop with the exact model, ``(s + lambda)(s + kd)``.

    With ``s = qd - qd_r`` and ``qdd = qdd_r - kd s`` (``B^-1 K_D = kd`` at the start), the
    task error ``e = p - p_c`` obeys ``e'' + (lambda + kd) e' + lambda kd e = 0``: the PD loop
    of eqs. (17)-(18) with ``kP = lambda kd``, ``kD = lambda + kd``, sampled the same way
    (the acceleration computed at the sample and held: :func:`position_step_map`).
    """
    lp = position_loop(lam * kd, lam + kd, Ts)
    return dataclasses.replace(lp, name=f"position, Slotine-Li (s + lambda)(s + kd) = "
                                        f"(s + {lam:.4g})(s + {kd:.4g})")


def dynamics_statement(sc: Scenario, kds: list[float]) -> str:
    """What the analysis proves about the adaptive position loop (``controller.dynamics``)
    and what it does not."""
    d = sc.dynamics
    rates = " to ".join(f"{x:.4g}" for x in kds)
    return (
        f"the position loop is Slotine and Li's with the {d.law} law (lambda = {d.lam:g} 1/s, "
        f"damping rates {rates} 1/s). Proven, in continuous time, with the plant's parameters "
        f"inside the adapted set (rigid links, a payload on the last link) and the contact "
        f"force fed forward exactly: V = s^T B s / 2 + V_theta has V' = -s^T K_D s <= 0, so s "
        f"-> 0, the tracking error e (e' + lambda e = J s) -> 0 and theta_hat stays bounded "
        f"(Slotine and Li 1987); the log-det law keeps every pseudo-inertia positive definite "
        f"(Lee, Wensing and Park 2019). With the exact model the loop is the PD of eqs. "
        f"(17)-(18) with kP = lambda kd, kD = lambda + kd, and the force loop's theorems and "
        f"poles above are evaluated at those gains. Not proven: the loop as sampled (zero-order "
        f"hold, one step of the law per sample; the run's dynamics.lyapunov.balance_error "
        f"measures what the sampling adds to V, and it halves with Ts); that theta_hat "
        f"converges to the true parameters (that needs persistent excitation, and parameters "
        f"without effect never move); the force loop while theta_hat moves (Theorems 1-2 "
        f"assume an exact inverse dynamics; the residual s acts on them as a disturbance); and "
        f"anything the parameters cannot represent (friction not adapted, joint flexibility, "
        f"noise and delays of a plant section).")


def payload_offset(model: RobotModel, q: Sequence[float], mass: float, kP: float,
                   com: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Static tool-position error p_d - p that an unmodeled point payload causes in free
    space, for the position task on a square J.

    The controller cancels the model's gravity only; at rest the plant needs
    ``B qdd_c = -m J_c^T g`` more, which the position action can only supply as
    ``kP (p_d - p) = J qdd_c``: ``p_d - p = -(m / kP) J B^-1 J_c^T g``, with J_c the
    Jacobian of the payload point (``com`` in the tool frame) and g the gravity vector. The
    tool sags along g.
    """
    q = np.asarray(q, dtype=float)
    J, B, R, Jg = model.J(q), model.B(q), model.R(q), model.Jg(q)
    r = R @ np.asarray(com, dtype=float)
    rx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    Jc = J - rx @ Jg[3:]
    return -(mass / kP) * J @ np.linalg.solve(B, Jc.T @ model.gravity)


def gain_warnings(sc: Scenario) -> list[str]:
    """The warnings of :func:`analyze` alone (used by ``forcectrl simulate``; remembered
    for the values they depend on, so repeated runs and sweeps pay once)."""
    key = (sc.name, sc.gains, sc.environment, sc.Ts, sc.substeps, sc.integrator,
           sc.orientation, sc.m, sc.robot, sc.plant, sc.q0, sc.force_axes, sc.joint_stops,
           sc.force)
    found = _WARNINGS.get(key)
    if found is None:
        found = analyze(sc, with_kyp=False).warnings
        if len(_WARNINGS) > 4096:
            _WARNINGS.clear()
        _WARNINGS[key] = found
    return list(found)


_WARNINGS: dict[tuple, list[str]] = {}


def _complex_text(x: complex, digits: int) -> str:
    """A pole for a report: real where its imaginary part is rounding (a double pole at -45
    comes out of the eigenvalue solver as -45 +- 6e-7j), else ``a+bj``."""
    x = complex(x)
    if abs(x.imag) <= 1e-6 * max(1.0, abs(x)):
        return f"{x.real:.{digits}g}"
    return f"{x:.{digits}g}"
