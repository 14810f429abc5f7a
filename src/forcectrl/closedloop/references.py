"""Reference trajectories of section 6: a quintic straight-line motion and force teeth.

All functions work on numbers and on CasADi symbols alike (they use ``casadi`` operations),
so the same code feeds the Python loop and the compiled closed-loop graph.

Examples
--------
>>> from forcectrl.closedloop.references import quintic
>>> [float(v) for v in quintic(0.5)]
[0.5, 1.875, 0.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

__all__ = ["ForceTeeth", "LinearMotion", "linear_motion", "quintic"]


def quintic(tau: Any) -> tuple[Any, Any, Any]:
    """5th-order time law s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1], clamped outside.

    Returns s, ds/dtau, d2s/dtau2; null first and second derivatives at both ends.
    """
    t = ca.fmin(ca.fmax(tau, 0), 1)
    inside = ca.logic_and(tau > 0, tau < 1)
    s = t**3 * (10 + t * (-15 + 6 * t))
    ds = ca.if_else(inside, 30 * t**2 * (1 - t) ** 2, 0)
    dds = ca.if_else(inside, 60 * t * (1 - t) * (1 - 2 * t), 0)
    return s, ds, dds


@dataclass(frozen=True)
class LinearMotion:
    """Straight segment from ``start`` by ``displacement`` in ``duration`` s (quintic law)."""

    start: tuple[float, float, float]
    """Start point (m, base frame)."""
    displacement: tuple[float, float, float]
    """Displacement vector (m)."""
    duration: float
    """Duration of the motion (s)."""

    def __call__(self, t: Any) -> tuple[Any, Any, Any]:
        """p_d, its first and second time derivatives at time t."""
        return linear_motion(t, ca.DM(self.start), ca.DM(self.displacement), self.duration)

    def vector(self) -> list[float]:
        """Run-time parameters: start (3), displacement (3), duration."""
        return [*self.start, *self.displacement, self.duration]


def linear_motion(t: Any, start: Any, displacement: Any, duration: Any) -> tuple[Any, Any, Any]:
    """p_d, pd_d, pdd_d of a straight segment with the quintic law (numbers or symbols)."""
    s, ds, dds = quintic(t / duration)
    return start + s * displacement, ds / duration * displacement, \
        dds / duration**2 * displacement


@dataclass(frozen=True)
class ForceTeeth:
    """A train of force teeth triggered at contact (section 6).

    Each tooth rises from 0 to ``peak`` in ``rise`` s (quintic law), holds ``hold`` s,
    falls back to 0 in ``fall`` s, then rests ``rest`` s; ``teeth`` teeth in all.
    Before the trigger the reference is zero.
    """

    peak: tuple[float, float, float]
    """Force vector F at the top of a tooth (N)."""
    teeth: int
    """Number of teeth."""
    rise: float = 1.0
    """Rise time (s)."""
    hold: float = 0.5
    """Time at the peak (s)."""
    fall: float = 1.0
    """Fall time (s)."""
    rest: float = 0.5
    """Rest between teeth (s)."""

    @property
    def period(self) -> float:
        """Length of one tooth including its rest (s)."""
        return self.rise + self.hold + self.fall + self.rest

    def __call__(self, t: Any, t_contact: Any, peak: Any = None) -> tuple[Any, Any, Any]:
        """f_d, its first and second derivatives; ``t_contact < 0`` means not yet triggered.

        ``peak`` overrides the peak vector (for a symbolic run-time parameter).
        """
        tau = t - t_contact
        k = ca.floor(tau / self.period)
        local = tau - k * self.period
        active = ca.logic_and(ca.logic_and(t_contact >= 0, tau >= 0), k < self.teeth)
        up, dup, ddup = quintic(local / self.rise)
        dn, ddn, dddn = quintic((local - self.rise - self.hold) / self.fall)
        level = up - dn
        d1 = dup / self.rise - ddn / self.fall
        d2 = ddup / self.rise**2 - dddn / self.fall**2
        F = ca.DM(self.peak) if peak is None else peak
        return (ca.if_else(active, level, 0) * F, ca.if_else(active, d1, 0) * F,
                ca.if_else(active, d2, 0) * F)
