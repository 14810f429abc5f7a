"""Adaptation of the arm's dynamic parameters online: Slotine and Li's position loop on the
generated regressor, with physically consistent laws on each link's pseudo-inertia.

The paper's controller (eq. (8)) cancels the arm's dynamics with a model nobody measured.
With ``controller.dynamics`` the position loop is Slotine and Li's (1987) instead, its
parameters adapted online, while the force loop of eqs. (13)-(16), (24)-(26), (14) is
unchanged: it shifts the position reference to ``p_c = p_d + xi`` as it does today.

**The loop** (one sample):

* ``v_r = pd_c + lambda (p_c - p)`` (position rows); ``lambda e_O`` (``full``: the
  quaternion error towards the constant R_d) or ``lambda S e_a`` (``axis``);
* ``qd_r = J^-1 v_r`` (n = m), or ``J^+ v_r + (I - J^+ J) qd_0`` with ``J^+ = J^T (J
  J^T)^-1`` and ``qd_0 = (k / kN) (q_post - q)``, the velocity at which the inverse-dynamics
  loop's null-space law ``-kN qd + k (q_post - q)`` rests (n > m);
* ``qdd_r = d/dt qd_r`` exactly: for n = m ``J^-1 (vd_r - Jdot qd_r)``; for n > m, with
  ``qd_r = qd_0 + J^T w`` and ``J J^T w = v_r - J qd_0``, ``qdd_r = qd_0' + Jdot^T w + J^T
  w'``, ``J J^T w' = vd_r - Jdot qd_0 - J qd_0' - (Jdot J^T + J Jdot^T) w`` (the rate of the
  null-space projector too), so that ``s' = qdd - qdd_r`` (``vd_r`` and ``Jdot`` by forward
  differentiation along (qd, pd_c, pdd_c));
* ``s = qd - qd_r``, ``u = Y(q, qd, qd_r, qdd_r) theta_hat - K_D s + J_p^T f``, with
  ``Y theta = B qdd_r + C(q, qd) qd_r + g + d(qd)`` the generated Slotine-Li regressor
  (``regressor_sl``, C in Christoffel form).

With the true parameters theta, ``B s' + C s + K_D s = Y theta_tilde`` (theta_tilde =
theta_hat - theta; the contact's ``J^T f`` cancels against its feed-forward), so ``V = s^T B
s / 2 + V_theta`` has ``V' = -s^T K_D s`` when ``V_theta' = -theta_tilde^T Y^T s``.

**The laws**, on the standard parameters (m, m c, the inertia about the link frame's
origin) of the adapted links, with ``g = Y^T s`` (+ ``kappa W_f^T e``, composite):

* ``none``: theta_hat fixed (the same loop, no adaptation);
* ``gradient``: ``theta_hat' = -Gamma g`` with ``Gamma = gamma H0^-1``, H0 the Hessian of
  ``-log det L`` at theta_hat(0) (block per link: ``H_ab = tr(L0^-1 E_a L0^-1 E_b)``,
  ``E_a = dL/dtheta_a``), so that gamma is dimensionless; ``V_theta = theta_tilde^T H0
  theta_tilde / (2 gamma)``;
* ``projection``: ``gradient``, then each link projected onto ``L >= eps L0`` in Gamma's
  metric: whitened by ``L0 = C C^T``, the metric is Frobenius's and the projection clips
  the eigenvalues of ``C^-1 L C^-T`` at eps (Jacobi's method, five sweeps);
* ``logdet`` (the default): the natural law on each link's pseudo-inertia
  ``L = [[Sigma, h], [h^T, m]]`` (``Sigma = tr(I)/2 1 - I``), ``L' = -gamma L G L`` with
  G the symmetric matrix of ``tr(G L(theta)) = g^T theta`` (Lee, Wensing and Park 2019;
  Wensing, Kim and Slotine 2018): ``V_theta = sum_i D(L_i || L_hat_i) / gamma``, D the
  log-det Bregman divergence ``log det L_hat - log det L + tr(L_hat^-1 L) - 4``. Positive
  definite by construction.

Rotor inertia and friction (``adapt.rotor``, ``adapt.friction``) adapt as positive
scalars: ``x' = -gamma x^2 g`` (``logdet``, the one-dimensional natural law; discretely
``x+ = x exp(-gamma Ts x g)``), ``-gamma x0^2 g`` kept >= 0 (``gradient``) or >= eps x0
(``projection``).

**Composite** (optional): a prediction error of the filtered torques. With the momentum
regressor ``Y_p theta = B qd`` and ``Y_beta theta = -C^T qd + g + d`` (``Bdot = C + C^T``),
the torques ``tau = u - J_p^T f`` filtered by ``a / (s + a)`` are ``W_f theta`` with ``W_f =
a Y_p + F[Y_beta - a Y_p]``: no acceleration is measured. ``e = W_f theta_hat - tau_f`` and
``g += kappa W_f^T e``.

**Discrete time** (Ts, the controller's sample): the log-det law as a congruence,
``L+ = A L A^T`` with ``A = I - h L G / 2`` (h = gamma Ts), which agrees with
``L - h L G L`` to first order (forward Euler, as the other states advance). ``L G`` is
similar to the symmetric ``L^1/2 G L^1/2``, so its eigenvalues are real and bounded by
``sqrt(tr((L G)^2))``; h is shrunk so that those of ``h L G / 2`` stay within +-1/4
(:func:`_logdet_step`), so A is never singular and every L stays positive definite at every
sample, whatever the step.

Examples
--------
>>> import numpy as np
>>> theta = np.array([2.0, 0.2, 0.0, 0.0, 0.1, 0.0, 0.12, 0.0, 0.0, 0.05])
>>> L = pseudo_inertia(theta)
>>> bool(np.all(np.linalg.eigvalsh(L) > 0)), float(L[3, 3])
(True, 2.0)
>>> np.allclose(theta_from_pseudo(L), theta)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from forcectrl.model.loader import ModelError, RobotModel, _regen_hint
from forcectrl.model.parameters import TENSOR, pseudo_inertia, theta_from_pseudo
from forcectrl.symbolic.linalg import spd_solve
from forcectrl.symbolic.orientation import axis_error, orientation_error

__all__ = ["DYNAMICS_LAWS", "PER_JOINT", "Adapt", "Composite", "DynamicsSettings",
           "adapted_mask", "bregman_logdet", "dynamics_state_size", "initial_dynamics_state",
           "logdet_metric", "parameter_metric", "pseudo_inertia", "slotine_li_step",
           "theta_from_pseudo"]

#: the laws of ``controller.dynamics.law``
DYNAMICS_LAWS = ("none", "gradient", "projection", "logdet")
#: standard parameters per joint (the regressor's: m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz,
#: Izz, Ia, fv, fc)
PER_JOINT = 13
#: sweeps of Jacobi's method in the projection (a 4x4 converges to double precision in 4-5)
_JACOBI_SWEEPS = 5


@dataclass(frozen=True)
class Composite:
    """The composite term of the adaptation: a prediction error of filtered torques."""

    kappa: float
    """Weight of the prediction error beside the tracking error (rad / (s N m))."""
    filter: float
    """Corner frequency of the first-order filter ``a / (s + a)``, Hz (a = 2 pi filter)."""


@dataclass(frozen=True)
class Adapt:
    """Which standard parameters adapt (the others keep the model's values)."""

    links: tuple[int, ...]
    """The links whose parameters adapt (indices from 0)."""
    inertial: bool = True
    """Their ten inertial parameters (m, m c, the inertia about the link frame's origin)."""
    rotor: bool = False
    """Their rotor inertia Ia (kept >= 0)."""
    friction: bool = False
    """Their viscous and Coulomb friction fv, fc (kept >= 0)."""


@dataclass(frozen=True)
class DynamicsSettings:
    """``controller.dynamics``: Slotine and Li's position loop and its adaptation law."""

    law: str
    """``none``, ``gradient``, ``projection`` or ``logdet`` (:data:`DYNAMICS_LAWS`)."""
    gamma: float
    """Adaptation gain (dimensionless: the metric is the log-det Hessian at theta_hat(0))."""
    lam: float
    """lambda (1/s): the reference velocity's pull ``v_r = pd_c + lambda (p_c - p)``."""
    K_D: tuple[tuple[float, ...], ...]
    """The n x n damping of ``-K_D s`` (N m s/rad): ``kd B_hat(q0)`` or the given matrix."""
    kd: float | None
    """The scalar ``controller.dynamics.kd`` (1/s) that gave K_D, None for a matrix."""
    adapt: Adapt
    """Which parameters adapt."""
    composite: Composite | None = None
    """The composite term (None: the tracking error alone)."""
    epsilon: float = 0.01
    """``projection``: the floor ``L >= epsilon L(0)`` of every adapted link."""

    def vector(self) -> list[float]:
        """Run-time parameters: gamma, lambda, K_D (row by row), epsilon, kappa, a."""
        c = self.composite
        return [self.gamma, self.lam, *np.ravel(self.K_D).tolist(), self.epsilon,
                0.0 if c is None else c.kappa, 0.0 if c is None else 2 * np.pi * c.filter]

    def structure(self) -> tuple:
        """What the compiled code depends on: the law, the adapted set, the composite term's
        presence."""
        a = self.adapt
        return (self.law, a.links, a.inertial, a.rotor, a.friction, self.composite is not None)


def adapted_mask(adapt: Adapt, n: int) -> np.ndarray:
    """Which of the 13 n standard parameters adapt (bool)."""
    mask = np.zeros(PER_JOINT * n, dtype=bool)
    for i in adapt.links:
        b = PER_JOINT * i
        mask[b:b + 10] = adapt.inertial
        mask[b + 10] = adapt.rotor
        mask[b + 11:b + 13] = adapt.friction
    return mask


def dynamics_state_size(dyn: DynamicsSettings | None, n: int) -> int:
    """Entries the adaptation adds to the controller's state: theta_hat (13 n) and, with
    the composite term, the filtered regressor (n x 13 n) and torques (n)."""
    if dyn is None:
        return 0
    p = PER_JOINT * n
    return p + (n * p + n if dyn.composite is not None else 0)


def initial_dynamics_state(dyn: DynamicsSettings | None, theta0: np.ndarray) -> list[float]:
    """theta_hat(0) (the controller model's standard parameters) and zero filter states."""
    if dyn is None:
        return []
    n = theta0.size // PER_JOINT
    return [*theta0.tolist(), *([0.0] * (dynamics_state_size(dyn, n) - theta0.size))]


# --- the pseudo-inertia, numbers ------------------------------------------------------------

def _basis() -> np.ndarray:
    """E_a = dL/dtheta_a (10, 4, 4): the pseudo-inertia is linear in theta."""
    return np.array([pseudo_inertia(e) for e in np.eye(10)])


def logdet_metric(theta: np.ndarray) -> np.ndarray:
    """The Hessian of ``-log det L(theta)`` (10 x 10): ``H_ab = tr(L^-1 E_a L^-1 E_b)``."""
    Li = np.linalg.inv(pseudo_inertia(theta))
    P = np.einsum("ij,ajk->aik", Li, _basis())
    return np.einsum("aij,bji->ab", P, P)


def bregman_logdet(L: np.ndarray, L_hat: np.ndarray) -> np.ndarray:
    """``D(L || L_hat) = log det L_hat - log det L + tr(L_hat^-1 L) - 4`` (batched)."""
    return (np.linalg.slogdet(L_hat)[1] - np.linalg.slogdet(L)[1]
            + np.trace(np.linalg.solve(L_hat, L), axis1=-2, axis2=-1) - 4)


def parameter_metric(dyn: DynamicsSettings, theta0: np.ndarray) -> dict[str, np.ndarray]:
    """The constants of the laws, from theta_hat(0): per adapted link the inverse metric
    ``H0^-1`` (``gradient``, ``projection``) and the Cholesky factor C of ``L0 = C C^T``
    (``projection``); per adapted scalar its ``x0^2``.

    Raises
    ------
    ModelError
        When an adapted link's pseudo-inertia at theta_hat(0) is not positive semidefinite
        (no body has it), or, for ``gradient`` and ``projection``, not positive definite (a
        massless or flat link: the metric is not defined there; the log-det law adapts such
        a link in the directions it has, its rank kept), or an adapted scalar is not > 0.
    """
    out: dict[str, Any] = {"Hinv": {}, "C": {}}
    for i in dyn.adapt.links:
        t = theta0[PER_JOINT * i:PER_JOINT * i + 10]
        if not dyn.adapt.inertial:
            continue
        lam = np.linalg.eigvalsh(pseudo_inertia(t))
        tol = 1e-12 * max(1.0, float(np.abs(lam).max()))
        if lam.min() < -tol:
            raise ModelError(f"link {i + 1}'s pseudo-inertia has a negative eigenvalue "
                             f"({lam.min():.3g}) in the controller's model: no body has it")
        if lam.min() > tol:
            out["Hinv"][i] = np.linalg.inv(logdet_metric(t))
            out["C"][i] = np.linalg.cholesky(pseudo_inertia(t))
        elif dyn.law in ("gradient", "projection"):
            raise ModelError(f"link {i + 1}'s pseudo-inertia is singular in the controller's "
                             f"model (smallest eigenvalue {lam.min():.3g}: a massless or flat "
                             f"link), so the {dyn.law} law has no metric there; leave it out "
                             f"of controller.dynamics.adapt.links, or use the logdet law "
                             f"(which adapts it in the directions it has)")
    mask = adapted_mask(dyn.adapt, theta0.size // PER_JOINT)
    for j in np.flatnonzero(mask):
        if j % PER_JOINT >= 10 and not theta0[j] > 0:
            raise ModelError(f"parameter {j % PER_JOINT} of link {j // PER_JOINT + 1} "
                             f"(rotor inertia or friction) is {theta0[j]:g} in the "
                             f"controller's model: a positive scalar adapts only from a "
                             f"positive estimate")
    return out


# --- the pseudo-inertia, symbols ------------------------------------------------------------

def _pseudo_sx(t: ca.SX) -> ca.SX:
    """:func:`pseudo_inertia` of ten symbols."""
    Io = [[None] * 3 for _ in range(3)]
    for k, (r, c) in enumerate(TENSOR):
        Io[r][c] = Io[c][r] = t[4 + k]
    half = (Io[0][0] + Io[1][1] + Io[2][2]) / 2
    L = ca.SX(4, 4)
    for r in range(3):
        for c in range(3):
            L[r, c] = (half if r == c else 0) - Io[r][c]
        L[r, 3] = L[3, r] = t[1 + r]
    L[3, 3] = t[0]
    return L


def _theta_sx(L: ca.SX) -> ca.SX:
    """:func:`theta_from_pseudo` of a symbolic 4 x 4 (its upper triangle is read)."""
    tr = L[0, 0] + L[1, 1] + L[2, 2]
    Io = [[(tr if r == c else 0) - L[min(r, c), max(r, c)] for c in range(3)]
          for r in range(3)]
    return ca.vertcat(L[3, 3], L[0, 3], L[1, 3], L[2, 3], *(Io[r][c] for r, c in TENSOR))


def _dual_sx(g: ca.SX) -> ca.SX:
    """The symmetric G with ``tr(G L(theta)) = g^T theta`` for every theta (4 x 4).

    With ``G_I`` the symmetric matrix of ``tr(G_I I) = g_I^T (Ixx, Ixy, ...)``, the inertia
    block is ``tr(G_I) 1 - G_I`` (since ``I = tr(Sigma) 1 - Sigma``), the first moments
    take ``g_h / 2`` off the diagonal and the mass ``g_m``."""
    GI = [[None] * 3 for _ in range(3)]
    for k, (r, c) in enumerate(TENSOR):
        GI[r][c] = GI[c][r] = g[4 + k] if r == c else g[4 + k] / 2
    tr = GI[0][0] + GI[1][1] + GI[2][2]
    G = ca.SX(4, 4)
    for r in range(3):
        for c in range(3):
            G[r, c] = (tr if r == c else 0) - GI[r][c]
        G[r, 3] = G[3, r] = g[1 + r] / 2
    G[3, 3] = g[0]
    return G


def _logdet_step(t: ca.SX, g: ca.SX, h: ca.SX) -> ca.SX:
    """The change of theta in one sample of ``L' = -gamma L G L`` (h = gamma Ts) as the
    congruence ``A L A^T`` with ``A = I - h' L G / 2``: ``L+ - L = -h' S + h'^2 P S / 4``,
    ``P = L G``, ``S = P L`` (theta is linear in L, so this is theta+ - theta).

    The eigenvalues of ``P`` are real (it is similar to ``L^1/2 G L^1/2``) and bounded by
    ``rho = sqrt(tr(P^2))``, so with ``h' = h / (1 + h^2 rho^2)`` (``h' rho = x / (1 + x^2)
    <= 1/2``) those of ``h' P / 2`` lie within +-1/4: A is never singular and L+ is positive
    definite for every step (``h' = h (1 - O(h^2 rho^2))``: h itself unless one step would
    change L by a fair part of its own size)."""
    L, G = _pseudo_sx(t), _dual_sx(g)
    P = L @ G
    S = ca.SX(4, 4)  # S = P L = L G L, symmetric: its upper triangle, mirrored
    for i in range(4):
        for j in range(i, 4):
            S[i, j] = S[j, i] = ca.dot(P[i, :].T, L[:, j])
    # rho^2 = tr(P^2) = tr(S G): both symmetric, so the sum over their upper triangles
    rho2 = sum((1 if i == j else 2) * S[i, j] * G[i, j] for i in range(4) for j in range(i, 4))
    hh = h / (1 + h * h * rho2)
    return _theta_sx(-hh * S + (hh * hh / 4) * (P @ S))


def _jacobi(M: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Eigenvalues (diagonal, 4) and eigenvectors (columns) of a symmetric 4 x 4 by
    :data:`_JACOBI_SWEEPS` cyclic sweeps of Jacobi rotations (Golub and Van Loan 8.5)."""
    A = [[M[r, c] for c in range(4)] for r in range(4)]
    V = [[ca.SX(1.0 if r == c else 0.0) for c in range(4)] for r in range(4)]
    for _ in range(_JACOBI_SWEEPS):
        for p in range(3):
            for q in range(p + 1, 4):
                d, apq = A[q][q] - A[p][p], A[p][q]
                den = ca.fabs(d) + ca.sqrt(d * d + 4 * apq * apq)
                t = ca.if_else(den > 0, 2 * apq * ca.if_else(d >= 0, 1, -1) / den, 0)
                c = 1 / ca.sqrt(1 + t * t)
                s = t * c
                for r in range(4):  # A J, V J
                    A[r][p], A[r][q] = c * A[r][p] - s * A[r][q], s * A[r][p] + c * A[r][q]
                    V[r][p], V[r][q] = c * V[r][p] - s * V[r][q], s * V[r][p] + c * V[r][q]
                for r in range(4):  # J^T A
                    A[p][r], A[q][r] = c * A[p][r] - s * A[q][r], s * A[p][r] + c * A[q][r]
    return ca.vertcat(*(A[k][k] for k in range(4))), ca.blockcat(V)


def _project(t: ca.SX, C: np.ndarray, eps: ca.SX) -> ca.SX:
    """theta of the nearest ``L >= eps L0`` in the metric of ``L0 = C C^T``: in ``M = C^-1 L
    C^-T`` the metric is Frobenius's, so the eigenvalues of M below eps are raised to it
    (``M + V max(eps - lambda, 0) V^T``: M itself where nothing is below)."""
    Ci = ca.DM(np.linalg.inv(C))
    M = Ci @ _pseudo_sx(t) @ Ci.T
    M = (M + M.T) / 2
    lam, V = _jacobi(M)
    lift = V @ ca.diag(ca.fmax(eps - lam, 0)) @ V.T
    return _theta_sx(ca.DM(C) @ (M + lift) @ ca.DM(C).T)


def _increment(dyn: DynamicsSettings, metric: dict, theta0: np.ndarray, th: ca.SX, g: ca.SX,
               gamma: ca.SX, Ts: ca.SX, eps: ca.SX) -> ca.SX:
    """``theta_hat+ - theta_hat`` of one sample of the law, from the gradient g (13 n)."""
    n = theta0.size // PER_JOINT
    out = [ca.SX(0)] * th.numel()
    if dyn.law == "none":
        return ca.vertcat(*out)
    for i in dyn.adapt.links:
        b = PER_JOINT * i
        ti, gi = th[b:b + 10], g[b:b + 10]
        if dyn.adapt.inertial:
            if dyn.law == "logdet":
                d = _logdet_step(ti, gi, gamma * Ts)
            else:
                d = -gamma * Ts * (ca.DM(metric["Hinv"][i]) @ gi)
                if dyn.law == "projection":
                    d = _project(ti + d, metric["C"][i], eps) - ti
            out[b:b + 10] = [d[k] for k in range(10)]
    for j in np.flatnonzero(adapted_mask(dyn.adapt, n)):
        if j % PER_JOINT < 10:
            continue
        x, x0 = th[int(j)], float(theta0[j])
        if dyn.law == "logdet":
            out[j] = x * (ca.exp(-gamma * Ts * x * g[int(j)]) - 1)
        else:
            floor = eps * x0 if dyn.law == "projection" else 0
            out[j] = ca.fmax(floor, x - gamma * Ts * x0 ** 2 * g[int(j)]) - x
    return ca.vertcat(*out)


# --- the loop ------------------------------------------------------------------------------

def _reference_velocity(model: RobotModel, orientation: str) -> ca.Function:
    """``(q, qd, p_c, pd_c, pdd_c, R_d, q_post, lambda, k_post) -> (qd_r, qdd_r, J_p)``:
    the reference velocity of the task and its exact time derivative (see the module
    docstring)."""
    n = model.n
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    p_c, pd_c, pdd_c = (ca.SX.sym(k, 3) for k in ("p_c", "pd_c", "pdd_c"))
    R_d, q_post = ca.SX.sym("R_d", 3, 3), ca.SX.sym("q_post", n)
    lam, k_post = ca.SX.sym("lambda"), ca.SX.sym("k_post")
    out = model.functions["terms"](q=q, qd=qd)
    J_p = out["J"]
    v, J = pd_c + lam * (p_c - out["p"]), J_p
    if orientation == "full":
        v = ca.vertcat(v, lam * orientation_error(R_d=R_d, R_e=out["R"]))
        J = ca.vertcat(J_p, out["Jg"][3:, :])
    elif orientation == "axis":
        S = out["R"][:, :2].T
        v = ca.vertcat(v, lam * (S @ axis_error(R_d, out["R"])))
        J = ca.vertcat(J_p, S @ out["Jg"][3:, :])
    # the rates along the motion: vd = dv/dt, and Jdot x, Jdot^T y for a held x, y
    vd = ca.jtimes(v, ca.vertcat(q, p_c, pd_c), ca.vertcat(qd, pd_c, pdd_c))
    x, y = ca.SX.sym("x", n), ca.SX.sym("y", J.shape[0])
    Jd_x, JdT_y = ca.jtimes(J @ x, q, qd), ca.jtimes(J.T @ y, q, qd)

    def Jdot(a: ca.SX) -> ca.SX:
        return ca.substitute(Jd_x, x, a)

    def JdotT(b: ca.SX) -> ca.SX:
        return ca.substitute(JdT_y, y, b)

    if J.shape[0] == n:  # qd_r = J^-1 v, qdd_r = J^-1 (vd - Jdot qd_r)
        qd_r = ca.solve(J, v)
        qdd_r = ca.solve(J, vd - Jdot(qd_r))
    else:  # qd_r = qd_0 + J^T w, (J J^T) w = v - J qd_0, and its rate
        qd_0, qd_0d = k_post * (q_post - q), -k_post * qd
        M = J @ J.T
        w = spd_solve(M, v - J @ qd_0)
        qd_r = qd_0 + J.T @ w
        wd = spd_solve(M, vd - Jdot(qd_0) - J @ qd_0d - Jdot(J.T @ w) - J @ JdotT(w))
        qdd_r = qd_0d + JdotT(w) + J.T @ wd
    return ca.Function("reference_velocity",
                       [q, qd, p_c, pd_c, pdd_c, R_d, q_post, lam, k_post], [qd_r, qdd_r, J_p],
                       ["q", "qd", "p_c", "pd_c", "pdd_c", "R_d", "q_post", "lambda",
                        "k_post"], ["qd_r", "qdd_r", "J_p"], {"cse": True})


def _composite(Ysl: ca.Function, q: ca.SX, qd: ca.SX, tau: ca.SX, z: ca.SX, a: ca.SX,
               Ts: ca.SX, p: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The filtered regressor ``W_f = a Y_p + Z`` and torque ``tau_f`` (the states ``z =
    [Z (n x p, column-major), tau_f]``) and the states after the sample (forward Euler of
    ``Z' = a (Y_beta - a Y_p - Z)``, ``tau_f' = a (tau - tau_f)``)."""
    n = q.numel()
    zero = ca.SX.zeros(n)
    g = Ysl(q, zero, zero, zero)
    Y_p = Ysl(q, zero, zero, qd) - g                       # Y_p theta = B qd
    v = ca.SX.sym("v", n)
    Yv = ca.reshape(Ysl(q, zero, zero, v) - g, -1, 1)
    Bdot = ca.reshape(ca.substitute(ca.jtimes(Yv, q, qd), v, qd), n, p)  # (Bdot qd) theta
    Y_beta = Ysl(q, qd, qd, zero) - Bdot                   # -C^T qd + g + d
    Z, tau_f = ca.reshape(z[:n * p], n, p), z[n * p:]
    W_f = a * Y_p + Z
    z_next = ca.vertcat(ca.reshape(Z + Ts * a * (Y_beta - a * Y_p - Z), -1, 1),
                        tau_f + Ts * a * (tau - tau_f))
    return W_f, tau_f, z_next


def slotine_li_step(model: RobotModel, orientation: str, dyn: DynamicsSettings,
                    theta0: np.ndarray) -> ca.Function:
    """The position loop and the adaptation of one sample (see the module docstring).

    Parameters
    ----------
    model : RobotModel
        The controller's model: its ``terms``, ``regressor_sl`` and ``slotine_li``.
    orientation : str
        The task: ``none``, ``full`` or ``axis``.
    dyn : DynamicsSettings
        The law and what adapts (its numbers are run-time parameters).
    theta0 : ndarray
        theta_hat(0) (13 n): the metric's constants come from it.

    Returns
    -------
    casadi.Function
        ``(q, qd, f, p_c, pd_c, pdd_c, R_d, q_post, k_post, Ts, th, dp) -> (u, th_next, s)``
        with ``th`` the adaptation's state (:func:`dynamics_state_size`) and ``dp`` the
        vector :meth:`DynamicsSettings.vector`.

    Raises
    ------
    ModelError
        When the model has no Slotine-Li regressor (generated by an older modelgen) or an
        adapted link no metric (:func:`parameter_metric`).
    """
    if "regressor_sl" not in model.functions:
        raise ModelError(f"{model.folder} has no regressor_sl function (generated before "
                         f"controller.dynamics existed); "
                         f"{_regen_hint(model.folder, model.manifest)}")
    n, p = model.n, PER_JOINT * model.n
    metric = parameter_metric(dyn, theta0)
    q, qd, f = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("f", 3)
    p_c, pd_c, pdd_c = (ca.SX.sym(k, 3) for k in ("p_c", "pd_c", "pdd_c"))
    R_d, q_post, k_post, Ts = (ca.SX.sym("R_d", 3, 3), ca.SX.sym("q_post", n),
                               ca.SX.sym("k_post"), ca.SX.sym("Ts"))
    th = ca.SX.sym("th", dynamics_state_size(dyn, n))
    dp = ca.SX.sym("dp", len(dyn.vector()))
    gamma, lam = dp[0], dp[1]
    K_D = ca.reshape(dp[2:2 + n * n], n, n).T  # row by row
    eps, kappa, a = dp[2 + n * n], dp[3 + n * n], dp[4 + n * n]
    qd_r, qdd_r, J_p = _reference_velocity(model, orientation)(
        q, qd, p_c, pd_c, pdd_c, R_d, q_post, lam, k_post)
    Ysl = model.functions["regressor_sl"]
    theta_hat = th[:p]
    s = qd - qd_r
    if "slotine_li" in model.functions:  # Y theta_hat and Y^T s, in the cheaper form
        tau, grad = model.functions["slotine_li"](q, qd, qd_r, qdd_r, theta_hat, s)
    else:  # a folder from before it: the products with the regressor
        Y = Ysl(q, qd, qd_r, qdd_r)
        tau, grad = Y @ theta_hat, Y.T @ s
    u = tau - K_D @ s + J_p.T @ f
    rest = ca.SX(0, 1)
    if dyn.composite is not None:
        W_f, tau_f, rest = _composite(Ysl, q, qd, u - J_p.T @ f, th[p:], a, Ts, p)
        grad = grad + kappa * (W_f.T @ (W_f @ theta_hat - tau_f))
    th_next = ca.vertcat(
        theta_hat + _increment(dyn, metric, theta0, theta_hat, grad, gamma, Ts, eps), rest)
    return ca.Function("slotine_li_step",
                       [q, qd, f, p_c, pd_c, pdd_c, R_d, q_post, k_post, Ts, th, dp],
                       [u, th_next, s],
                       ["q", "qd", "f", "p_c", "pd_c", "pdd_c", "R_d", "q_post", "k_post", "Ts",
                        "th", "dp"], ["u", "th_next", "s"], {"cse": True})
