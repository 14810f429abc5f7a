"""The sampled loops a scenario closes, as discrete-time poles (:class:`LoopPoles`): the
position and orientation loops of eq. (8) with the PD of eq. (10), the null-space posture,
the contact with the plane, the force loop of the known-stiffness law, the velocity
filter, and Slotine and Li's loop of the adapted dynamics; the largest stable sample time
of each.

Examples
--------
>>> from forcectrl.analysis.loops import position_loop
>>> position_loop(2500.0, 100.0, 1e-3).stable
True"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from forcectrl.closedloop.scenario import Scenario

__all__ = [
    "LoopPoles",
    "contact_loop",
    "contact_step_map",
    "filter_loop",
    "force_loop_known_stiffness",
    "largest_stable_Ts",
    "null_space_loop",
    "orientation_loop",
    "position_loop",
    "position_step_map",
    "slotine_li_loop",
]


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


def _remembered(fn):
    """``fn`` (a loop of scalar gains) remembered for its arguments: a repeated simulate()
    or a sweep changes a gain or two, and the other loops are the same (a call with an
    argument that cannot be a key, an array, is not remembered)."""
    cached = functools.lru_cache(maxsize=4096)(fn)

    @functools.wraps(fn)
    def call(*args: Any, **kwargs: Any) -> LoopPoles:
        try:
            return cached(*args, **kwargs)
        except TypeError:  # unhashable
            return fn(*args, **kwargs)

    return call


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


@_remembered
def position_loop(kP: float, kD: float, Ts: float) -> LoopPoles:
    """Position error dynamics (17)-(18), s^2 + kD s + kP, and its sampled loop.

    Sampled: ``e`` is a double integrator under a zero-order hold of ``a = -kP e - kD e'``;
    its one-sample map is :func:`position_step_map`, stable for ``Ts < 2 / kD`` when
    ``kP = kD^2 / 4`` (Jury: ``1 + trace + det = 4 - 2 kD Ts``).
    """
    A = np.array([[0.0, 1.0], [-kP, -kD]])
    return _loop("position, eqs. (17)-(18)", A, lambda T: position_step_map(kP, kD, T), Ts)


@_remembered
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


@_remembered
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


@_remembered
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


@_remembered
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


@_remembered
def filter_loop(lambda3: float, Ts: float) -> LoopPoles:
    """The phibar filter (25), s + lambda3, by forward Euler: z = 1 - Ts lambda3."""
    A = np.array([[-lambda3]])
    return _loop("phibar filter, eq. (25)", A, lambda T: np.array([[1 - T * lambda3]]), Ts)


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


@_remembered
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
