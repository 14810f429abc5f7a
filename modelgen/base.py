"""Base parameters: the combinations of the standard parameters that the joint torques
determine.

The regressor Y (n x p) of :mod:`modelgen.regressor` has dependent columns: a joint that
only turns about a vertical axis sees no first moment of its link, a parameter of link j+1
moves the torques exactly as a combination of link j's. Stacked at seeded random states,
``W = [Y(x_1); ...; Y(x_N)]`` has the rank p_b of the base parameters (with probability 1).

* The rank is read off W's singular values (columns scaled to unit norm), with the gap
  between the smallest kept and the largest dropped one reported; a gap under
  :data:`MIN_GAP`, or a kept value under :data:`MIN_KEPT`, is refused, naming them.
* The independent columns are chosen by QR of W in a fixed priority order, a column
  pivoted to the end when it lies in the span of those before it (to :data:`DEPENDENT`
  relative). The order (``priority``; :func:`modelgen.regressor.priority`) is link by link
  from the base, and in a link the rotational inertia and first moments before Iyy, mz and
  m, so that the groups are those of Khalil's rules: a link's Iyy, mz and m and the
  parameters of the links after it are grouped into a kept parameter of an earlier one
  (``Izz1R = Izz1 + Iyy2 + 0.18645 m3 + ...``, ``Ixx2R = Ixx2 - Iyy2``).
* With W = [W_b, W_d] (kept, dropped), ``W_d = W_b K_d``, so ``Y theta = Y_b beta`` with
  ``beta = theta_b + K_d theta_d = K theta``.

The decisions (which columns move no torque, the rank, the columns kept) are taken in double
precision, where the gaps make them clear. The numbers recorded (K, beta, the expressions)
must come out byte for byte the same on every machine, which LAPACK's least squares does not
give (its last bits depend on the CPU's kernels): K_d is solved from the regressor evaluated
at :data:`modelgen.mpeval.DIGITS` digits (:func:`exact_map`), where the dependence is exact to
about 1e-38, and then rounded to double; round-off (entries below :data:`_SNAP` of the
largest) is zero. The singular values are recorded to 3 significant digits, a dropped one
below :data:`ROUNDOFF` (round-off of the double-precision stack) as 0.

Examples
--------
>>> import casadi as ca
>>> from modelgen.chain import from_dh
>>> from modelgen.regressor import parameter_names, parameter_values, regressor
>>> from modelgen.spec import load_spec, shipped_spec_path
>>> ch = from_dh(load_spec(shipped_spec_path("planar2r")))
>>> q, qd, qdd = (ca.SX.sym(s, 2) for s in ("q", "qd", "qdd"))
>>> Y = ca.Function("Y", [q, qd, qdd], [regressor(ch, q, qd, qdd)])
>>> b = base_parameters(Y, parameter_names(2), parameter_values(ch))
>>> len(b.names), b.no_effect[:6]
(11, ['mz1', 'Ixx1', 'Ixy1', 'Iyy1', 'Ixz1', 'Iyz1'])
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import casadi as ca
import numpy as np
import scipy.linalg

from forcectrl.io.errors import InputError
from modelgen import mpeval

__all__ = [
    "DEPENDENT",
    "MIN_GAP",
    "MIN_KEPT",
    "ROUNDOFF",
    "BaseParameterError",
    "BaseParameters",
    "base_parameters",
    "exact_map",
    "expression",
]

#: a column is dependent when its residual after the columns before it is below this, in
#: units of its norm (unit-norm columns)
DEPENDENT = 1e-8
#: the smallest ratio between the smallest kept and the largest dropped singular value of
#: the stacked, column-scaled regressor that counts as a clear rank
MIN_GAP = 1e4
#: the smallest kept singular value (relative) that counts as clear: 100 times the rank
#: threshold DEPENDENT
MIN_KEPT = 1e-6
#: a column whose largest entry over the stacked states is below this (relative to the
#: largest of W) moves no torque
_ZERO = 1e-13
#: a dropped singular value (relative) below this is the round-off of the double-precision
#: stack (about 1e-16 on every shipped arm), recorded as 0
ROUNDOFF = 1e-12
#: an entry of K_d below this, relative to the largest (at least 1), is zero: what the
#: exact elimination leaves of a cancellation, or a constant such as cos(pi/2) in double
_SNAP = 1e-10
#: residual of the exact elimination (relative) that counts as an exact dependence
_EXACT = 1e-25


class BaseParameterError(InputError):
    """The stacked regressor's rank is not clear (no gap in its singular values)."""


@dataclass(frozen=True)
class BaseParameters:
    """The base parameters of a regressor, ``beta = K theta``."""

    names: list[str]
    """Base parameter names: the kept standard parameter's name, with ``R`` appended when
    others are grouped into it (``Izz1R``)."""
    columns: list[int]
    """The standard parameters kept (indices into theta), in order."""
    K: np.ndarray
    """The map (p_b x p): ``beta = K theta``; ``K[:, columns]`` is the identity."""
    values: np.ndarray
    """beta for the given standard parameters (p_b)."""
    expressions: list[str]
    """Each base parameter as a sum of standard ones (``Izz1 + Iyy2 + 0.18645 m3``)."""
    no_effect: list[str]
    """Standard parameters that move no joint torque (their column of Y is zero)."""
    singular_values: tuple[float, float]
    """Smallest kept and largest dropped singular value of the column-scaled stacked
    regressor, relative to the largest (0 when nothing is dropped)."""
    states: int
    """Random states the regressor was stacked at."""

    @property
    def gap(self) -> float:
        """Ratio of the smallest kept to the largest dropped singular value (inf: none
        dropped)."""
        kept, dropped = self.singular_values
        return math.inf if dropped == 0 else kept / dropped


def _states(n: int, count: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [np.concatenate([rng.uniform(-math.pi, math.pi, n), rng.normal(0, 1.5, n),
                            rng.normal(0, 3, n)]) for _ in range(count)]


def stacked(Y: ca.Function, states: list[np.ndarray]) -> np.ndarray:
    """W: Y evaluated at ``states`` (each q, qd, qdd concatenated), stacked row-wise."""
    n = Y.size1_in(0)
    X = np.array(states).T
    f = Y.map(len(states))
    W = np.array(f(X[:n], X[n:2 * n], X[2 * n:]))  # n x (p N)
    p = Y.size2_out(0)
    return W.reshape(n, len(states), p).transpose(1, 0, 2).reshape(-1, p)


def _select(Wn: np.ndarray, live: list[int]) -> list[int]:
    """The columns of unit-norm Wn (among ``live``) not in the span of those kept before."""
    Q = np.zeros((Wn.shape[0], 0))
    kept = []
    for j in live:
        r = Wn[:, j] - Q @ (Q.T @ Wn[:, j])
        r = r - Q @ (Q.T @ r)  # twice is enough (Kahan)
        if np.linalg.norm(r) > DEPENDENT:
            Q = np.column_stack([Q, r / np.linalg.norm(r)])
            kept.append(j)
    return kept


def base_parameters(Y: ca.Function, names: list[str], values: np.ndarray, seed: int = 0,
                    states: int | None = None, priority: list[int] | None = None
                    ) -> BaseParameters:
    """The base parameters of the regressor function ``Y(q, qd, qdd)`` (n x p).

    Parameters
    ----------
    Y : casadi.Function
        The regressor (:func:`modelgen.regressor.regressor`).
    names, values : list of str, array
        The standard parameters' names and values (p each).
    seed : int
        Seed of the random states.
    states : int, optional
        How many; default enough for 4 p rows.
    priority : list of int, optional
        The order in which columns are offered to the QR (a permutation of range(p));
        default the parameters' order. The base parameters are listed in this order.

    Raises
    ------
    BaseParameterError
        When the kept and dropped singular values are not separated by :data:`MIN_GAP`,
        or the QR selection disagrees with the singular values' rank.
    """
    n, p = Y.size1_in(0), Y.size2_out(0)
    count = states or max(20, math.ceil(4 * p / n))
    W = stacked(Y, _states(n, count, seed))
    scale = np.abs(W).max(axis=0)
    live = [j for j in range(p) if scale[j] > _ZERO * max(scale.max(), 1e-300)]
    norms = np.linalg.norm(W, axis=0)
    Wn = W[:, live] / norms[live]
    sv = scipy.linalg.svdvals(Wn)
    sv = sv / sv[0]
    rank = int(np.sum(sv > DEPENDENT))
    kept_sv = float(sv[rank - 1])
    dropped_sv = float(sv[rank]) if rank < len(sv) else 0.0
    if kept_sv < MIN_KEPT or (dropped_sv and kept_sv / dropped_sv < MIN_GAP):
        raise BaseParameterError(
            f"the regressor stacked at {count} random states has no clear rank: singular "
            f"values {kept_sv:.3g} (smallest kept) and {dropped_sv:.3g} (largest dropped) "
            f"relative to the largest: the kept ones must be above {MIN_KEPT:.0e} and a gap "
            f"of {MIN_GAP:.0e} from the dropped ones")
    Wfull = np.zeros_like(W)
    Wfull[:, live] = W[:, live] / norms[live]
    order = list(range(p)) if priority is None else list(priority)
    if sorted(order) != list(range(p)):
        raise ValueError(f"priority must be a permutation of range({p})")
    kept = _select(Wfull, [j for j in order if j in set(live)])
    if len(kept) != rank:
        raise BaseParameterError(f"QR keeps {len(kept)} columns, the singular values say "
                                 f"rank {rank}: the rank is not clear")
    dropped = [j for j in live if j not in kept]
    ctx = mpeval.context()
    Kd = exact_map(Y, kept, dropped, _states(n, count, seed), ctx) if dropped else []
    big = max([ctx.one] + [abs(x) for row in Kd for x in row])
    Kd = [[x if abs(x) >= _SNAP * big else ctx.zero for x in row] for row in Kd]
    K = np.zeros((rank, p))
    K[np.arange(rank), kept] = 1.0
    for i, row in enumerate(Kd):
        K[i, dropped] = [float(x) for x in row]
    theta = [ctx.mpf(float(v)) for v in values]
    beta = np.array([float(theta[kept[i]] + ctx.fsum(x * theta[d] for x, d in
                                                      zip(Kd[i], dropped, strict=True)))
                     if Kd else float(theta[kept[i]]) for i in range(rank)])
    exprs = [expression(K[i], names) for i in range(rank)]
    base_names = [names[j] + ("R" if np.count_nonzero(K[i]) > 1 else "")
                  for i, j in enumerate(kept)]
    return BaseParameters(base_names, kept, K, beta, exprs,
                          [names[j] for j in range(p) if j not in live],
                          _recorded(kept_sv, dropped_sv), count)


def _recorded(kept: float, dropped: float) -> tuple[float, float]:
    """The singular values as recorded: 3 significant digits (their last bits are the
    machine's), a dropped one of round-off size as 0."""
    def digits(x: float, k: int) -> float:
        return float(f"{x:.{k}g}")

    return digits(kept, 3), 0.0 if dropped < ROUNDOFF else digits(dropped, 2)


def exact_map(Y: ca.Function, kept: list[int], dropped: list[int],
              states: list[np.ndarray], ctx=None) -> list[list]:
    """K_d with ``W_d = W_b K_d``, from Y evaluated in arbitrary precision
    (:func:`modelgen.mpeval.evaluate`) at ``states``: Gaussian elimination of the stacked
    rows with partial pivoting on the kept columns (every choice made on mpmath numbers,
    so the same on every machine), states taken in order until the kept columns have full
    rank with a margin of two states. Where the dropped columns depend on the kept ones
    only approximately (the remaining rows do not vanish to :data:`_EXACT`), K_d is their
    least-squares fit over every state, also in arbitrary precision.

    Returns
    -------
    list of lists
        K_d (len(kept) x len(dropped)) as mpmath numbers of ``ctx``.

    Raises
    ------
    BaseParameterError
        When the kept columns have no full rank at these states.
    """
    ctx = ctx or mpeval.context()
    n = Y.size1_in(0)
    rows_of, cols = _mp_rows(Y, kept + dropped, n, ctx), len(kept) + len(dropped)
    pb, rows = len(kept), []
    for used, x in enumerate(states, 1):
        rows += rows_of(x)
        if len(rows) < pb + 2 * n:
            continue
        K, residual = _eliminate([r[:] for r in rows], pb, cols, ctx)
        if K is None:
            continue  # not full rank yet: another state
        if residual <= _EXACT:
            return K
        for y in states[used:]:  # dependent only approximately: fit over every state
            rows += rows_of(y)
        return _least_squares(rows, pb, cols, ctx)
    raise BaseParameterError(f"the {pb} kept columns have no full rank at {len(states)} "
                             f"random states in exact arithmetic")


def _mp_rows(Y: ca.Function, columns: list[int], n: int, ctx):
    """A function of a state giving Y's n rows there, restricted to ``columns``, in
    arbitrary precision."""
    sp = Y.sparsity_out(0)
    r, c = sp.get_triplet()
    where = {j: k for k, j in enumerate(columns)}

    def rows(x: np.ndarray) -> list[list]:
        vals = mpeval.evaluate(Y, [x[:n], x[n:2 * n], x[2 * n:]], ctx)[0]
        out = [[ctx.zero] * len(columns) for _ in range(n)]
        for v, ri, ci in zip(vals, r, c, strict=True):
            if ci in where:
                out[ri][where[ci]] = v
        return out

    return rows


def _eliminate(M: list[list], pb: int, cols: int, ctx) -> tuple[list[list] | None, float]:
    """Row-pivoted elimination of ``M`` on its first ``pb`` columns and the solution of the
    pivot rows for the others; the largest remaining entry of the rest (relative to the
    largest entry of M) measures how exactly the others depend on the first ``pb``."""
    scale = max((abs(x) for row in M for x in row), default=ctx.zero) or ctx.one
    for k in range(pb):
        piv = max(range(k, len(M)), key=lambda i: abs(M[i][k]))
        if abs(M[piv][k]) <= _EXACT * scale:
            return None, 1.0
        M[k], M[piv] = M[piv], M[k]
        top, inv = M[k], 1 / M[k][k]
        for row in M[k + 1:]:
            f = row[k] * inv
            if f:
                for j in range(k, cols):
                    row[j] -= f * top[j]
    K = [[ctx.zero] * (cols - pb) for _ in range(pb)]
    for d in range(cols - pb):
        for k in reversed(range(pb)):
            s = M[k][pb + d] - ctx.fsum(M[k][j] * K[j][d] for j in range(k + 1, pb))
            K[k][d] = s / M[k][k]
    rest = max((abs(x) for row in M[pb:] for x in row[pb:]), default=ctx.zero)
    return K, float(rest / scale)


def _least_squares(rows: list[list], pb: int, cols: int, ctx) -> list[list]:
    """K_d minimising ``||W_b K_d - W_d||`` over ``rows`` (normal equations, arbitrary
    precision)."""
    A = ctx.matrix([[ctx.fsum(r[i] * r[j] for r in rows) for j in range(pb)]
                    for i in range(pb)])
    out = []
    for d in range(pb, cols):
        b = ctx.matrix([ctx.fsum(r[i] * r[d] for r in rows) for i in range(pb)])
        out.append(ctx.lu_solve(A, b))
    return [[out[d][i] for d in range(cols - pb)] for i in range(pb)]


def _coefficient(c: float) -> str:
    """A readable coefficient: exact where it is a short decimal, a small fraction or a
    multiple of pi, else 10 significant digits."""
    for base, suffix in ((1.0, ""), (math.pi, " pi")):
        frac = Fraction(c / base).limit_denominator(1000)
        if abs(float(frac) * base - c) <= 1e-12 * max(1.0, abs(c)):
            if frac.denominator == 1:
                return f"{frac.numerator}{suffix}"
            return f"{frac.numerator}/{frac.denominator}{suffix}"
    text = f"{c:.10g}"
    return text


def expression(row: np.ndarray, names: list[str]) -> str:
    """``sum_j row_j names_j`` as text, in the parameters' order (coefficients of 1 left
    out)."""
    out = []
    for c, name in zip(row, names, strict=True):
        if c == 0:
            continue
        coef = _coefficient(abs(float(c)))
        term = name if coef == "1" else f"{coef} {name}"
        out.append(("- " if c < 0 else "+ ") + term)
    text = " ".join(out)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]
