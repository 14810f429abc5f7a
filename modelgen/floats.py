"""Small vector and matrix products whose bits do not depend on the machine.

numpy's ``@``, ``dot`` and ``linalg.norm`` go through BLAS, whose kernels differ between
CPUs (fused multiply-adds, the order of a sum), so a 3-element dot product can differ in
its last bit from one machine to the next, and with it a constant of the generated code.
Every number the generator computes in floating point and writes out (a lumped link's
inertia, a merged fixed transform, a link's inertia about its frame's origin) goes through
these helpers instead: each product is one IEEE multiplication, each sum
:func:`math.fsum`, the correctly rounded sum, so the result is a function of the inputs
alone.

Examples
--------
>>> dot([0.1, 0.2, 0.3], [0.3, 0.2, 0.1]) == math.fsum([0.1 * 0.3, 0.2 * 0.2, 0.3 * 0.1])
True
>>> matmul([[0.0, -1.0], [1.0, 0.0]], [[1.0], [2.0]]).ravel().tolist()
[-2.0, 1.0]
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["dot", "matmul", "norm"]


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    """``sum_i a_i b_i``, correctly rounded from the rounded products."""
    return math.fsum(float(x) * float(y) for x, y in zip(a, b, strict=True))


def norm(a: Sequence[float]) -> float:
    """The Euclidean norm ``sqrt(dot(a, a))``."""
    return math.sqrt(dot(a, a))


def matmul(A: Sequence, B: Sequence) -> np.ndarray:
    """The matrix product of two 2-D arrays (or a 2-D array and a vector), each entry
    :func:`dot` of a row and a column."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    if B.ndim == 1:
        return np.array([dot(row, B) for row in A])
    return np.array([[dot(row, col) for col in B.T] for row in A])
