"""Motors behind gears, and coupled joints: the ``transmission`` section of a robot spec.

Industrial arms drive their joints through gears, and a wrist's motors often turn several
joints at once (a Staubli TX40's motor 6 turns joints 5 and 6: ``q_m6 = 32 (q5 + q6)``).
With R the motor-from-joint matrix, ``q_m = R q``, ``R = diag(ratios)`` plus the
``coupling`` entries, and per motor an inertia ``I_m``, a viscous ``fv_m`` and a Coulomb
``fc_m`` friction on the motor side, the arm's eq. (1) gains

* ``R^T diag(I_m) R`` in B (a constant: no Coriolis term),
* ``R^T f_m(R qd)`` in the friction, ``f_m,i(w) = fv_m,i w + fc_m,i tanh(w / v_m,i)`` with the
  motor's velocity scale ``v_m,i = |ratio_i| coulomb_velocity_i`` (the joint's scale seen
  from the motor, so that an uncoupled motor's Coulomb term is exactly a joint's),

and the motor torques are ``tau_m = R^-T tau``. A joint's own ``rotor_inertia``,
``viscous`` and ``coulomb`` stay joint-side terms beside these.

Schema (every list one entry a joint, motor i driving joint i through ``ratios[i]``)::

    transmission:
      ratios: [-100, 100, 50, 50, 32, 32]   # signed gear ratios, none 0
      coupling:                             # optional: q_m,motor += ratio * q_joint
        - {motor: 6, joint: 5, ratio: 32}   # (1-based, as the joints)
      motor_inertia: [3.0e-4, ...]          # optional (0), kg m^2, motor side
      motor_viscous: [1.0e-3, ...]          # optional (0), N m s/rad
      motor_coulomb: [0.05, ...]            # optional (0), N m
      motor_speed_limit: [300, ...]         # optional (none), rad/s, motor side: what
                                            # ``excite`` keeps |R qd| within

Examples
--------
>>> t = Transmission(((2.0, 0.0), (1.0, 3.0)), (0.1, 0.2), (0.0, 0.0), (0.0, 0.0),
...                  (0.02, 0.03))
>>> inertia_term(t).round(12).tolist()
[[0.6, 0.6], [0.6, 1.8]]
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["KEYS", "MOTOR_KINDS", "Transmission", "inertia_term", "motor_friction",
           "motor_inertia_torque", "parse_transmission"]

#: the keys of ``transmission``
KEYS = ("ratios", "coupling", "motor_inertia", "motor_viscous", "motor_coulomb",
        "motor_speed_limit")
#: the standard parameters of one motor, after the joints' in the regressor's columns
MOTOR_KINDS = ("Im", "fvm", "fcm")
#: largest |ratio| and cond(R) accepted
_MAX_RATIO = 1e5
_MAX_COND = 1e12


@dataclass(frozen=True)
class Transmission:
    """A validated ``transmission`` section."""

    R: tuple[tuple[float, ...], ...]
    """The motor-from-joint matrix, ``q_m = R q`` (n x n, row i motor i)."""
    motor_inertia: tuple[float, ...]
    """I_m per motor, kg m^2, motor side."""
    motor_viscous: tuple[float, ...]
    """fv_m per motor, N m s/rad, motor side."""
    motor_coulomb: tuple[float, ...]
    """fc_m per motor, N m, motor side."""
    motor_velocity: tuple[float, ...]
    """v_m per motor (rad/s): ``|ratio| coulomb_velocity`` of its joint."""
    motor_speed_limit: tuple[float, ...] | None = None
    """Largest |qd_m| per motor (rad/s, motor side), or None where the spec gives none."""

    @property
    def matrix(self) -> np.ndarray:
        """R as an array."""
        return np.array(self.R, dtype=float)

    def values(self) -> list[float]:
        """The motors' standard parameters, motor by motor: ``Im, fvm, fcm``."""
        return [x for i in range(len(self.R)) for x in (
            self.motor_inertia[i], self.motor_viscous[i], self.motor_coulomb[i])]


def inertia_term(t: Transmission) -> np.ndarray:
    """``R^T diag(I_m) R``: what the motors add to B."""
    R = t.matrix
    return R.T @ np.diag(t.motor_inertia) @ R


def motor_friction(t: Transmission, qd: ca.SX, params: ca.SX | None = None) -> ca.SX:
    """``R^T f_m(R qd)``: the motors' friction seen at the joints; with ``params`` (3 per
    motor, :data:`MOTOR_KINDS`) symbols in place of the spec's values."""
    R = ca.DM(t.matrix)
    w = R @ qd
    n = len(t.R)
    f = []
    for i in range(n):
        fv = t.motor_viscous[i] if params is None else params[3 * i + 1]
        fc = t.motor_coulomb[i] if params is None else params[3 * i + 2]
        f.append(fv * w[i] + fc * ca.tanh(w[i] / t.motor_velocity[i]))
    return R.T @ ca.vertcat(*f)


def motor_inertia_torque(t: Transmission, qdd: ca.SX, params: ca.SX | None = None) -> ca.SX:
    """``R^T diag(I_m) R qdd``, with ``params`` symbols in place of the inertias."""
    R = ca.DM(t.matrix)
    a = R @ qdd
    n = len(t.R)
    im = [t.motor_inertia[i] if params is None else params[3 * i] for i in range(n)]
    return R.T @ ca.vertcat(*(im[i] * a[i] for i in range(n)))


def parse_transmission(chk: Any, value: Any, n: int, coulomb_velocity: list[float]
                       ) -> Transmission:
    """Validate ``transmission`` for an n-joint arm (``chk``: the spec's checker, whose
    ``fail(field, reason)`` names the field)."""
    f = "transmission"
    if not isinstance(value, Mapping):
        raise chk.fail(f, f"expected a mapping of {', '.join(KEYS)}, got "
                          f"{type(value).__name__}")
    for k in value:
        if k not in KEYS:
            raise chk.fail(f"{f}.{k}", f"unknown key (allowed: {', '.join(KEYS)})")
    if "ratios" not in value:
        raise chk.fail(f"{f}.ratios", "missing required field (one gear ratio per joint)")

    def numbers(key: str, default: float | None, nonneg: bool) -> list[float]:
        v = value.get(key)
        if v is None:
            return [default] * n  # type: ignore[list-item]
        if not isinstance(v, list) or len(v) != n:
            raise chk.fail(f"{f}.{key}", f"expected a list of {n} numbers (one per joint), "
                                         f"got {v!r}"[:200])
        out = [chk.number(x, f"{f}.{key}[{i}]") for i, x in enumerate(v)]
        for i, x in enumerate(out):
            if nonneg and x < 0:
                raise chk.fail(f"{f}.{key}[{i}]", f"must be >= 0, got {x:g}")
            if abs(x) > _MAX_RATIO:
                raise chk.fail(f"{f}.{key}[{i}]", f"{x:g} is beyond {_MAX_RATIO:g}")
        return out

    ratios = numbers("ratios", None, False)
    speed = None
    if value.get("motor_speed_limit") is not None:
        speed = tuple(numbers("motor_speed_limit", None, True))
        for i, x in enumerate(speed):
            if not x > 0:
                raise chk.fail(f"{f}.motor_speed_limit[{i}]", f"must be > 0, got {x:g}")
    for i, x in enumerate(ratios):
        if x == 0:
            raise chk.fail(f"{f}.ratios[{i}]", "a gear ratio of 0 drives nothing")
    R = np.diag(ratios)
    couplings = value.get("coupling") or []
    if not isinstance(couplings, list):
        raise chk.fail(f"{f}.coupling", "expected a list of {motor, joint, ratio}")
    for k, c in enumerate(couplings):
        fk = f"{f}.coupling[{k}]"
        if not isinstance(c, Mapping) or set(c) != {"motor", "joint", "ratio"}:
            raise chk.fail(fk, "expected a mapping of motor, joint and ratio")
        for key in ("motor", "joint"):
            x = c[key]
            if isinstance(x, bool) or not isinstance(x, int) or not 1 <= x <= n:
                raise chk.fail(f"{fk}.{key}", f"must be a joint number 1 ... {n}, got {x!r}")
        if c["motor"] == c["joint"]:
            raise chk.fail(fk, "a motor's own joint takes its ratio from ratios")
        r = chk.number(c["ratio"], f"{fk}.ratio")
        if r == 0 or abs(r) > _MAX_RATIO:
            raise chk.fail(f"{fk}.ratio", f"must be nonzero and at most {_MAX_RATIO:g}, got "
                                          f"{r:g}")
        R[c["motor"] - 1, c["joint"] - 1] += r
    cond = np.linalg.cond(R)
    if not cond < _MAX_COND:
        raise chk.fail(f"{f}.coupling", f"the motor-from-joint matrix R is singular (cond "
                                        f"{cond:.3g}): the motors cannot move the joints "
                                        f"independently")
    return Transmission(tuple(map(tuple, R.tolist())),
                        tuple(numbers("motor_inertia", 0.0, True)),
                        tuple(numbers("motor_viscous", 0.0, True)),
                        tuple(numbers("motor_coulomb", 0.0, True)),
                        tuple(abs(r) * v for r, v in zip(ratios, coulomb_velocity,
                                                         strict=True)),
                        speed)
