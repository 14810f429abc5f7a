"""The compliant environment of eq. (7): an elastic plane, frictionless as in the paper or
with Coulomb friction at the contact.

The force the tool exerts on the environment is eq. (7)'s normal force plus, with
friction, a tangential force along the tool's sliding velocity:

    f = f_n n + mu |f_n| tanh(|v_t| / v_s) v_t / |v_t|,   f_n = k min(n^T (p - p0), 0)

with v_t = (1 - n n^T) pdot the tool point's velocity in the plane (the tool drags the
surface along v_t); the force sensor measures the sum, the plant feels its opposite. The
tanh regularises the Coulomb law over the slip velocity v_s (its slope ``mu |f_n| / v_s``
at rest is stiff: the plant's integrators hold it, :mod:`forcectrl.closedloop.integrators`). The
controller is not told the plane.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

__all__ = ["CompliantPlane", "ContactFriction", "contact_force", "friction_force"]


def contact_force(p: Any, normal: Any, rest_point: Any, stiffness: Any) -> Any:
    """Eq. (7): ``k n n^T (p - p0)`` while ``n^T (p - p0) < 0``, else 0 (numbers or symbols)."""
    depth = ca.dot(normal, p - rest_point)
    return stiffness * ca.fmin(depth, 0) * normal


def friction_force(f_normal: Any, pdot: Any, normal: Any, mu: Any, v_s: Any) -> Any:
    """The friction the tool exerts on the environment: ``mu |f_n| tanh(|v_t| / v_s)
    v_t / |v_t|`` with ``f_n = n^T f_normal`` and ``v_t = (1 - n n^T) pdot`` (numbers or
    symbols). Smooth at rest (``|v_t|`` is taken as ``sqrt(v_t^T v_t + (1e-6 v_s)^2)``,
    which changes the force by 1e-12 of itself), its slope there ``mu |f_n| / v_s``."""
    v_t = pdot - ca.dot(normal, pdot) * normal
    speed = ca.sqrt(ca.dot(v_t, v_t) + (1e-6 * v_s) ** 2)
    return mu * ca.fabs(ca.dot(normal, f_normal)) * ca.tanh(speed / v_s) / speed * v_t


@dataclass(frozen=True)
class ContactFriction:
    """Coulomb friction at the contact, regularised over a slip velocity."""

    coefficient: float
    """mu >= 0: the friction force over the normal force when sliding."""
    slip_velocity: float
    """v_s > 0 (m/s): the sliding speed over which the force reaches tanh(1) = 76 % of
    mu |f_n|."""


@dataclass(frozen=True)
class CompliantPlane:
    """Plane with unit normal ``normal``, rest point ``rest_point``, stiffness k and,
    optionally, friction.

    The force exerted by the end effector on the plane is
    ``f = k n n^T (p - p0)`` while ``n^T (p - p0) < 0`` (in contact), else 0 (eq. (7)),
    plus the friction of :func:`friction_force` with ``friction``.
    The controller is not told ``normal``.
    """

    normal: tuple[float, float, float]
    """Unit normal n, pointing out of the surface (towards free space)."""
    rest_point: tuple[float, float, float]
    """A point p0 of the undeformed plane (m)."""
    stiffness: float
    """Contact stiffness k (N/m)."""
    friction: ContactFriction | None = None
    """Friction at the contact; None: frictionless, as in the paper."""

    def penetration(self, p: Any) -> Any:
        """Signed distance n^T (p - p0); negative inside the surface."""
        return ca.dot(ca.DM(self.normal), p - ca.DM(self.rest_point))

    def force(self, p: Any, pdot: Any = None) -> Any:
        """Contact force on the environment (3-vector): eq. (7), plus the friction at the
        tool velocity ``pdot`` with ``friction``."""
        n = ca.DM(self.normal)
        f = contact_force(p, n, ca.DM(self.rest_point), self.stiffness)
        if self.friction is None or pdot is None:
            return f
        return f + friction_force(f, pdot, n, self.friction.coefficient,
                                  self.friction.slip_velocity)

    def vector(self) -> list[float]:
        """Run-time parameters: k, n (3), p0 (3), and with friction mu, v_s."""
        out = [self.stiffness, *self.normal, *self.rest_point]
        if self.friction is not None:
            out += [self.friction.coefficient, self.friction.slip_velocity]
        return out
