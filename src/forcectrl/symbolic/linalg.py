"""Small symmetric solves written out entry by entry, for CasADi expressions.

The inertia matrices of eq. (1) and the implicit integrator's matrices are small and
positive definite at every state: an unpivoted LDL^T factorization, written out as SX
operations, takes fewer operations than :func:`casadi.solve` (QR) and folds away the
structural zeros. The generator (the controller's dynamically consistent inverse, the
forward dynamics) and the runtime (the plant, the ROS2 step) share these.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["ldl", "ldl_solve", "spd_det", "spd_solve"]


def ldl(A: ca.SX) -> tuple[list[list[ca.SX]], list[ca.SX]]:
    """Unpivoted ``A = L D L^T`` of a symmetric matrix, entry by entry: the strictly lower
    part of L (``L[i][j]``, i > j) and the pivots D."""
    n = A.shape[0]
    L: list[list[ca.SX]] = [[None] * n for _ in range(n)]  # type: ignore[list-item]
    D: list[ca.SX] = [None] * n  # type: ignore[list-item]
    for j in range(n):
        D[j] = A[j, j] - sum((L[j][k] ** 2 * D[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)),
                                     ca.SX(0))) / D[j]
    return L, D


def spd_det(A: ca.SX) -> ca.SX:
    """det A of a symmetric positive semi-definite A: the product of its LDL^T pivots (NaN
    or <= 0 when A is singular)."""
    _, D = ldl(A)
    det = D[0]
    for d in D[1:]:
        det = det * d
    return det


def ldl_solve(L: list[list[ca.SX]], D: list[ca.SX], b: ca.SX) -> ca.SX:
    """Solve ``L D L^T x = b`` by forward and back substitution (``L, D`` of :func:`ldl`);
    ``b`` may have several columns."""
    n = len(D)
    zero = ca.SX.zeros(1, b.shape[1])
    y = [None] * n
    for i in range(n):
        y[i] = b[i, :] - sum((L[i][k] * y[k] for k in range(i)), zero)
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), zero)
    return ca.vertcat(*x)


def spd_solve(A: ca.SX, b: ca.SX) -> ca.SX:
    """Solve A x = b for a symmetric positive-definite A by an unpivoted LDL^T factorization.

    Written out entry by entry: fewer operations than :func:`casadi.solve` (QR) for the
    small inertia matrices of eq. (1), which are positive definite at every q. ``b`` may
    have several columns (one factorization serves them all).
    """
    L, D = ldl(A)
    return ldl_solve(L, D, b)
