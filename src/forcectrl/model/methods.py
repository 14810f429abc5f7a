"""The calling half of :class:`~forcectrl.model.loader.RobotModel`: the eqs. (1)-(2) terms as
numpy-returning methods, each a call of the model's generated function through
:class:`~forcectrl.model.calls.ModelCalls` (single samples, batches, ``out=``,
``workers=``). The loading and checking half is :mod:`forcectrl.model.loader`."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from forcectrl.model.calls import ModelCalls, Workers

__all__ = ["ModelMethods"]


class ModelMethods:
    """The methods of a loaded model; a subclass provides ``calls`` (the
    :class:`~forcectrl.model.calls.ModelCalls` of its functions) and ``_has(name)`` (raise
    when the folder lacks a function)."""

    calls: ModelCalls

    def _has(self, name: str) -> None:
        """Raise if the model has no function ``name`` (the subclass says how)."""

    def fk(self, q: ArrayLike, out: np.ndarray | None = None,
           workers: Workers = "auto") -> np.ndarray:
        """Tool-point position p(q) in the base frame, shape (3,)."""
        return self.calls.call1("fk", (q,), out, workers)

    def J(self, q: ArrayLike, out: np.ndarray | None = None,
          workers: Workers = "auto") -> np.ndarray:
        """Translational Jacobian (3, n) of eq. (2): pdot = J(q) qd."""
        return self.calls.call1("J", (q,), out, workers)

    def Jdot(self, q: ArrayLike, qd: ArrayLike, out: np.ndarray | None = None,
             workers: Workers = "auto") -> np.ndarray:
        """Time derivative of the Jacobian (3, n)."""
        return self.calls.call1("Jdot", (q, qd), out, workers)

    def B(self, q: ArrayLike, out: np.ndarray | None = None,
          workers: Workers = "auto") -> np.ndarray:
        """Inertia matrix (n, n) of eq. (1), rotor inertia included."""
        return self.calls.call1("B", (q,), out, workers)

    def C(self, q: ArrayLike, qd: ArrayLike, out: np.ndarray | None = None,
          workers: Workers = "auto") -> np.ndarray:
        """Coriolis/centrifugal matrix (n, n) of eq. (1), Christoffel form."""
        return self.calls.call1("C", (q, qd), out, workers)

    def g(self, q: ArrayLike, out: np.ndarray | None = None,
          workers: Workers = "auto") -> np.ndarray:
        """Gravity torques (n,) of eq. (1)."""
        return self.calls.call1("g", (q,), out, workers)

    def friction(self, qd: ArrayLike, out: np.ndarray | None = None,
                 workers: Workers = "auto") -> np.ndarray:
        """Friction torques d(qd), shape (n,), of eq. (1)."""
        return self.calls.call1("friction", (qd,), out, workers)

    def R(self, q: ArrayLike, out: np.ndarray | None = None,
          workers: Workers = "auto") -> np.ndarray:
        """Tool frame rotation (3, 3) in the base frame."""
        return self.calls.call1("R", (q,), out, workers)

    def Jg(self, q: ArrayLike, out: np.ndarray | None = None,
           workers: Workers = "auto") -> np.ndarray:
        """Geometric Jacobian (6, n) of the tool frame, base frame, linear rows on top."""
        return self.calls.call1("Jg", (q,), out, workers)

    def Jg_drift(self, q: ArrayLike, qd: ArrayLike, out: np.ndarray | None = None,
                 workers: Workers = "auto") -> np.ndarray:
        """Jg_dot qd, shape (6,): classical linear and angular acceleration at qdd = 0."""
        return self.calls.call1("Jg_drift", (q, qd), out, workers)

    def frames(self, q: ArrayLike, out: np.ndarray | None = None,
               workers: Workers = "auto") -> np.ndarray:
        """The arm's skeleton at q, shape (n + 2, 3): the base origin, the origin of every
        link frame (base to tip) and the tool point, base frame."""
        return self.calls.call1("frames", (q,), out, workers)

    def nle(self, q: ArrayLike, qd: ArrayLike, out: np.ndarray | None = None,
            workers: Workers = "auto") -> np.ndarray:
        """Nonlinear effects C(q, qd) qd + g(q), shape (n,)."""
        return self.calls.call1("nle", (q, qd), out, workers)

    def rnea(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, out: np.ndarray | None = None,
             workers: Workers = "auto") -> np.ndarray:
        """Inverse dynamics B qdd + C qd + g of eq. (1) (friction excluded), shape (n,)."""
        return self.calls.call1("rnea", (q, qd, qdd), out, workers)

    def fd(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike, out: np.ndarray | None = None,
           workers: Workers = "auto") -> np.ndarray:
        """Forward dynamics qdd = B^-1 (tau - C qd - g) (friction excluded), shape (n,)."""
        return self.calls.call1("fd", (q, qd, tau), out, workers)

    def regressor(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike,
                  out: np.ndarray | None = None, workers: Workers = "auto") -> np.ndarray:
        """The regressor Y (n, 13 n): ``Y theta = rnea(q, qd, qdd) + friction(qd)`` with
        theta the standard parameters (:attr:`parameters`)."""
        self._has("regressor")
        return self.calls.call1("regressor", (q, qd, qdd), out, workers)

    def base_regressor(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike,
                       out: np.ndarray | None = None, workers: Workers = "auto") -> np.ndarray:
        """The base regressor Y_b (n, p_b): ``Y_b beta = Y theta`` with ``beta = K theta``
        (:attr:`base_parameters`)."""
        self._has("base_regressor")
        return self.calls.call1("base_regressor", (q, qd, qdd), out, workers)

    def regressor_sl(self, q: ArrayLike, qd: ArrayLike, qd_r: ArrayLike, qdd_r: ArrayLike,
                     out: np.ndarray | None = None, workers: Workers = "auto") -> np.ndarray:
        """Slotine and Li's regressor Y (n, 13 n): ``Y theta = B qdd_r + C(q, qd) qd_r + g +
        friction(qd)``, C the Christoffel matrix (so ``Bdot - 2C`` is skew); with ``qd_r =
        qd`` it is :meth:`regressor`."""
        self._has("regressor_sl")
        return self.calls.call1("regressor_sl", (q, qd, qd_r, qdd_r), out, workers)

    def terms(self, q: ArrayLike, qd: ArrayLike,
              workers: Workers = "auto") -> dict[str, np.ndarray]:
        """p, J, Jdot, B, C, g (and R, Jg, Jg_drift) in one call, by name."""
        f = self.functions["terms"]
        res = self.calls.call("terms", (q, qd), None, workers)
        return {f.name_out(j): r for j, r in enumerate(res)}
