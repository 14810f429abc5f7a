"""Exact trigonometric-polynomial backend: canonical, compact forms of p, J, Jdot, B, C, g.

Every term of eqs. (1)-(2) except friction is a polynomial in ``s_i = sin(theta_i)``,
``c_i = cos(theta_i)`` (revolute joints, theta_i the full DH angle), ``x_i = d_i``
(prismatic joints) and ``qd_i``. This backend runs the same derivation as the CasADi and
SymPy backends over the ring of such polynomials with exact rational coefficients (the
decimal values of the robot description), reducing ``s_i^2 -> 1 - c_i^2`` after every product. The
result is canonical: whatever cancels mathematically cancels exactly (for instance B
loses every trace of q_1 and identical-but-differently-written terms merge), and all the
constant factors of a monomial fold into one coefficient. Converting the polynomials to
CasADi with shared monomials gives far fewer operations than the expression trees of the
spatial recursions.

Constant angles that are not multiples of pi/2 (twists such as 0.3 rad) are extra ring
generators ``sa``, ``ca`` with the same reduction, so the identity sa^2 + ca^2 = 1 also
holds exactly; their values are substituted only when converting to CasADi.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import casadi as ca
import sympy as sp

from forcectrl.io.errors import ForcectrlError
from modelgen.chain import Chain
from modelgen.symbolic import Backend, _snap

__all__ = ["ExpansionBudgetExceeded", "PolyBackend", "PolyMat"]


class ExpansionBudgetExceeded(ForcectrlError, RuntimeError):
    """The expanded form grew past its budget: it cannot win against the recursive one."""


class PolyMat:
    """Dense matrix of ring elements with the operations the derivation uses."""

    def __init__(self, rows: list[list[Any]], bk: PolyBackend) -> None:
        self.rows = rows
        self.bk = bk

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rows), len(self.rows[0]) if self.rows else 0

    def __getitem__(self, idx: Any) -> Any:
        if isinstance(idx, tuple):
            return self.rows[idx[0]][idx[1]]
        _r, c = self.shape
        return self.rows[idx][0] if c == 1 else self.rows[0][idx]

    def __setitem__(self, idx: tuple[int, int], value: Any) -> None:
        self.rows[idx[0]][idx[1]] = self.bk.elem(value)

    @property
    def T(self) -> PolyMat:
        r, c = self.shape
        return PolyMat([[self.rows[i][j] for i in range(r)] for j in range(c)], self.bk)

    def _zip(self, other: PolyMat, op: Any) -> PolyMat:
        return PolyMat([[op(a, b) for a, b in zip(ra, rb, strict=True)]
                        for ra, rb in zip(self.rows, other.rows, strict=True)], self.bk)

    def __add__(self, other: PolyMat) -> PolyMat:
        return self._zip(other, lambda a, b: a + b)

    def __sub__(self, other: PolyMat) -> PolyMat:
        return self._zip(other, lambda a, b: a - b)

    def __neg__(self) -> PolyMat:
        return PolyMat([[-a for a in row] for row in self.rows], self.bk)

    def __mul__(self, k: Any) -> PolyMat:
        k = self.bk.elem(k)
        return PolyMat([[self.bk.reduce(a * k) for a in row] for row in self.rows], self.bk)

    __rmul__ = __mul__

    def __matmul__(self, other: PolyMat) -> PolyMat:
        r, n = self.shape
        n2, c = other.shape
        assert n == n2, (self.shape, other.shape)
        zero = self.bk.ring.zero
        out = []
        for i in range(r):
            row = []
            for j in range(c):
                acc = zero
                for k in range(n):
                    a, b = self.rows[i][k], other.rows[k][j]
                    if a and b:
                        acc = acc + a * b
                row.append(self.bk.reduce(acc))
            out.append(row)
        return PolyMat(out, self.bk)


class _JointVar:
    """The joint variable q_i; ``q_i + offset`` is the full DH angle or offset."""

    def __init__(self, i: int, kind: str, bk: PolyBackend) -> None:
        self.i, self.kind, self.bk = i, kind, bk

    def __add__(self, _offset: Any) -> Any:
        # the ring generators stand for the full angle (revolute) or offset (prismatic)
        return self if self.kind == "revolute" else self.bk.elem(self)


class PolyBackend(Backend):
    """Backend over exact polynomials in sin/cos of the joint angles (see module doc)."""

    name = "poly"

    def __init__(self, chain: Chain, budget: int | None = None) -> None:
        self.chain = chain
        self.budget = budget
        """Largest number of polynomial terms the derivation may process (None: no limit)."""
        self.work = 0
        """Polynomial terms processed so far."""
        self.largest = 0
        """Terms of the largest polynomial so far."""
        names: list[str] = []
        self._joint_gens: list[tuple[int, ...]] = []
        for i, j in enumerate(chain.joints):
            if j.type == "revolute":
                self._joint_gens.append((len(names), len(names) + 1))
                names += [f"s{i}", f"c{i}"]
            else:
                self._joint_gens.append((len(names),))
                names.append(f"x{i}")
        # one generator pair per constant angle up to sign (sin(-a) = -sin(a)), so that a
        # rotation and its inverse (a URDF joint axis) cancel exactly
        self._const_gens: dict[float, tuple[int, int]] = {}
        for rot in chain.rotations():
            a = abs(rot.angle)
            if not self._special(a) and a not in self._const_gens:
                self._const_gens[a] = (len(names), len(names) + 1)
                names += [f"sa{len(self._const_gens)}", f"ca{len(self._const_gens)}"]
        self._qd0 = len(names)
        names += [f"qd{i}" for i in range(chain.n)]
        self.ring, *self.gens = sp.ring(names, sp.QQ, sp.lex)
        self.relations = []
        for pair in [g for g in self._joint_gens if len(g) == 2] + list(self._const_gens.values()):
            s, c = self.gens[pair[0]], self.gens[pair[1]]
            self.relations.append((pair[0], s**2 + c**2 - 1))
        self._rel_polys = [r for _, r in self.relations]
        self._rel_idx = [i for i, _ in self.relations]

    @staticmethod
    def _special(a: float) -> bool:
        return all(v in (0.0, 1.0, -1.0) for v in (_snap(math.sin(a)), _snap(math.cos(a))))

    # ---------------------------------------------------------------- ring helpers
    def elem(self, x: Any) -> Any:
        """Ring element from a number, a joint variable or a ring element."""
        if isinstance(x, _JointVar):
            if x.kind != "prismatic":
                raise TypeError("a revolute joint variable only enters through sin/cos")
            return self.gens[self._joint_gens[x.i][0]]
        if isinstance(x, int | float):
            return self.ring(self.ring.domain.convert(Fraction(repr(float(x)))))
        return x

    def reduce(self, p: Any) -> Any:
        """Normal form modulo s^2 + c^2 - 1 for every sine/cosine pair.

        Every polynomial of the derivation passes here after its product, so this is where
        the work is counted against the expansion budget (:attr:`budget`, in terms).
        """
        if not p:
            return p
        self.work += len(p)
        self.largest = max(self.largest, len(p))
        if self.budget is not None and self.largest > self.budget:
            raise ExpansionBudgetExceeded(
                f"an entry of the expanded form of {self.chain.name} passed {self.budget:,} terms")
        if not any(m[i] >= 2 for m in p.monoms() for i in self._rel_idx):
            return p
        return p.rem(self._rel_polys)

    def _d_dq(self, p: Any, i: int) -> Any:
        g = self._joint_gens[i]
        if len(g) == 1:
            return p.diff(self.gens[g[0]])
        s, c = self.gens[g[0]], self.gens[g[1]]
        return self.reduce(p.diff(s) * c - p.diff(c) * s)

    # ---------------------------------------------------------------- Backend interface
    def sym(self, name: str, n: int) -> Any:
        if name == "q":
            return [_JointVar(i, j.type, self) for i, j in enumerate(self.chain.joints)]
        return PolyMat([[self.gens[self._qd0 + i]] for i in range(n)], self)

    def num(self, x: float) -> Any:
        return self.elem(float(x))

    def sincos_const(self, value: float, text: str) -> tuple[Any, Any]:
        if abs(value) in self._const_gens:
            s, c = self._const_gens[abs(value)]
            return (self.gens[s] if value > 0 else -self.gens[s]), self.gens[c]
        return self.num(_snap(math.sin(value))), self.num(_snap(math.cos(value)))

    def angle(self, value: float, text: str) -> Any:
        return value

    def sin(self, x: Any) -> Any:
        return self.gens[self._joint_gens[x.i][0]]

    def cos(self, x: Any) -> Any:
        return self.gens[self._joint_gens[x.i][1]]

    def tanh(self, x: Any) -> Any:
        raise TypeError("friction is not polynomial; derive it with the CasADi backend")

    def mat(self, rows: list[list[Any]]) -> PolyMat:
        return PolyMat([[self.reduce(self.elem(e)) for e in row] for row in rows], self)

    def jacobian(self, f: PolyMat, x: Any) -> PolyMat:
        r, _ = f.shape
        return PolyMat([[self._d_dq(f[i, 0], k) for k in range(len(x))] for i in range(r)], self)

    def jtimes(self, f: PolyMat, x: Any, v: PolyMat) -> PolyMat:
        r, c = f.shape
        out = []
        for i in range(r):
            row = []
            for j in range(c):
                acc = self.ring.zero
                for k in range(len(x)):
                    acc = acc + self._d_dq(f[i, j], k) * v[k, 0]
                row.append(self.reduce(acc))
            out.append(row)
        return PolyMat(out, self)

    # ---------------------------------------------------------------- conversion
    def to_casadi(self, mats: list[PolyMat], q: ca.SX, qd: ca.SX) -> list[ca.SX]:
        """CasADi expressions of polynomial matrices, sharing monomials between all entries."""
        env: list[Any] = [None] * len(self.gens)
        for i, j in enumerate(self.chain.joints):
            g = self._joint_gens[i]
            angle = q[i] + j.offset if j.offset else q[i]
            if j.type == "revolute":
                env[g[0]], env[g[1]] = ca.sin(angle), ca.cos(angle)
            else:
                env[g[0]] = angle
        for value, (s, c) in self._const_gens.items():
            env[s], env[c] = math.sin(value), math.cos(value)
        for i in range(self.chain.n):
            env[self._qd0 + i] = qd[i]
        monos: dict[tuple[int, ...], Any] = {}

        def mono(e: tuple[int, ...]) -> Any:
            if e in monos:
                return monos[e]
            k = max(i for i, p in enumerate(e) if p)
            prev = (*e[:k], e[k] - 1, *e[k + 1:])
            val = env[k] if not any(prev) else mono(prev) * env[k]
            monos[e] = val
            return val

        def horner(terms: dict[tuple[int, ...], float]) -> Any:
            """Greedy multivariate Horner form: factor out the most frequent generator.

            Joint velocities go first: the terms are polynomials of low degree in qd with
            trigonometric coefficients (C, Jdot, nle), and factoring the velocity monomials
            out before the sines and cosines shares more (puma560 C: 1146 ops, 1760 with
            plain frequency order).
            """
            const = terms.pop(next((e for e in terms if not any(e)), None), 0.0)
            if not terms:
                return const
            counts: dict[int, int] = {}
            for e in terms:
                for k, p in enumerate(e):
                    if p:
                        counts[k] = counts.get(k, 0) + 1
            velocities = [k for k in counts if k >= self._qd0]
            v = max(sorted(velocities or counts), key=lambda k: counts[k])
            if counts[v] == 1 and len(terms) == 1:
                (e, c), = terms.items()
                m = mono(e)
                term = m if c == 1 else -m if c == -1 else c * m
                return term + const if const else term
            inner, rest = {}, {}
            for e, c in terms.items():
                if e[v]:
                    inner[(*e[:v], e[v] - 1, *e[v + 1:])] = c
                else:
                    rest[e] = c
            expr = env[v] * horner(inner)
            if rest:
                expr = expr + horner(rest)
            return expr + const if const else expr

        def poly(p: Any) -> Any:
            if not p:
                return ca.SX(0)
            return horner({e: float(c) for e, c in p.terms()})

        out = []
        for m in mats:
            r, c = m.shape
            out.append(ca.vertcat(*[ca.horzcat(*[poly(m[i, j]) for j in range(c)])
                                    for i in range(r)]))
        return out
