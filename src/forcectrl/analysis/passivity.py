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
>>> from forcectrl.analysis.passivity import spr_check, kyp_pair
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

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

__all__ = [
    "Condition",
    "KYPResult",
    "SPRResult",
    "kyp_pair",
    "realization",
    "spr_check",
    "theorem1_conditions",
    "theorem2_conditions",
]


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
