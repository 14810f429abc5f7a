"""The compliant environment of eq. (7): a frictionless elastic plane."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

__all__ = ["CompliantPlane", "contact_force"]


def contact_force(p: Any, normal: Any, rest_point: Any, stiffness: Any) -> Any:
    """Eq. (7): ``k n n^T (p - p0)`` while ``n^T (p - p0) < 0``, else 0 (numbers or symbols)."""
    depth = ca.dot(normal, p - rest_point)
    return stiffness * ca.fmin(depth, 0) * normal


@dataclass(frozen=True)
class CompliantPlane:
    """Frictionless plane with unit normal ``normal``, rest point ``rest_point``, stiffness k.

    The force exerted by the end effector on the plane is
    ``f = k n n^T (p - p0)`` while ``n^T (p - p0) < 0`` (in contact), else 0 (eq. (7)).
    The controller is not told ``normal``.
    """

    normal: tuple[float, float, float]
    """Unit normal n, pointing out of the surface (towards free space)."""
    rest_point: tuple[float, float, float]
    """A point p0 of the undeformed plane (m)."""
    stiffness: float
    """Contact stiffness k (N/m)."""

    def penetration(self, p: Any) -> Any:
        """Signed distance n^T (p - p0); negative inside the surface."""
        return ca.dot(ca.DM(self.normal), p - ca.DM(self.rest_point))

    def force(self, p: Any) -> Any:
        """Contact force of eq. (7) on the environment (3-vector)."""
        return contact_force(p, ca.DM(self.normal), ca.DM(self.rest_point), self.stiffness)

    def vector(self) -> list[float]:
        """Run-time parameters: k, n (3), p0 (3)."""
        return [self.stiffness, *self.normal, *self.rest_point]
