"""The estimators of the base parameters from a :class:`~forcectrl.identification.stacking.Stack`:
least squares (``ols``), weighted least squares (``wls``) and the physically consistent
semidefinite program (``lmi``, Wensing, Kim and Slotine 2017; Clarabel through cvxpy), with
the torque scale that makes the problem independent of the torques' unit."""

from __future__ import annotations

import math
import warnings

import numpy as np
import scipy.linalg
import scipy.signal

from forcectrl.identification.logfile import LogError
from forcectrl.identification.logprep import _TOL
from forcectrl.identification.observability import scaled_condition, weak_directions
from forcectrl.identification.options import IdentifyOptions
from forcectrl.identification.stacking import Stack, _r_factor
from forcectrl.model.loader import RobotModel
from forcectrl.model.parameters import pseudo_inertia

__all__ = ["pseudo_inertias", "relative_error"]

#: torques below this fraction of what the prior predicts are no measurement
_NEAR_ZERO = 1e-6


def pseudo_inertias(theta: np.ndarray, n: int) -> list[np.ndarray]:
    """Each link's 4x4 pseudo-inertia ``[[tr(I)/2 1 - I, h], [h^T, m]]`` from theta
    (:func:`forcectrl.model.parameters.pseudo_inertia`)."""
    return [pseudo_inertia(np.asarray(theta[13 * i:13 * i + 10], dtype=float))
            for i in range(n)]


def relative_error(tau: np.ndarray, predicted: np.ndarray) -> float:
    """``||tau - predicted|| / ||tau||`` (Frobenius, over all samples and joints)."""
    return float(np.linalg.norm(tau - predicted) / np.linalg.norm(tau))


# ---------------------------------------------------------------------- estimation
class _SolverFailed(Exception):
    """Clarabel gave no solution (its status or message)."""


def _lmi(RK: np.ndarray | None, z: np.ndarray | None, K: np.ndarray, prior: np.ndarray,
         n: int, margin: float, weight: float | np.ndarray, beta: np.ndarray | None = None,
         status: list[str] | None = None, free: int = 0) -> np.ndarray | None:
    """The LMI problem: argmin ||R K theta - z||^2 / ||z||^2 + sum_j weight_j (theta_j -
    prior_j)^2 over physically consistent theta (``weight`` a number or one per
    parameter), with ``W = Q R`` and ``z = Q^T y`` (the same
    minimiser as ``||W K theta - y||^2``); or, with ``beta``, any consistent theta with
    K theta = beta (None when there is none). ``free`` unconstrained unknowns (the
    sensor's offsets) follow theta in RK's columns and in the result.

    Raises
    ------
    _SolverFailed
        When Clarabel returns no solution (the fit; the feasibility check returns None).
    """
    import cvxpy as cp

    p = K.shape[1]
    theta = cp.Variable(p)
    cons = []
    for i in range(n):
        t = theta[13 * i:13 * (i + 1)]
        I = cp.bmat([[t[4], t[5], t[7]], [t[5], t[6], t[8]], [t[7], t[8], t[9]]])
        S = 0.5 * cp.trace(I) * np.eye(3) - I
        h = cp.reshape(t[1:4], (3, 1), order="F")
        J = cp.bmat([[S, h], [h.T, cp.reshape(t[0], (1, 1), order="F")]])
        cons += [0.5 * (J + J.T) >> (margin * np.eye(4)), t[10] >= 0, t[11] >= 0, t[12] >= 0]
    if p > 13 * n:  # a transmission's motors: inertia and friction, never negative
        cons.append(theta[13 * n:] >= 0)
    with warnings.catch_warnings():  # "may be inaccurate": the status says so, and is reported
        warnings.simplefilter("ignore", UserWarning)
        if beta is not None:
            scale = np.maximum(np.abs(beta), 1e-9 * max(float(np.abs(beta).max()), 1e-300))
            prob = cp.Problem(cp.Minimize(cp.sum_squares(cp.multiply(1 / scale,
                                                                     K @ theta - beta))), cons)
            try:
                prob.solve(solver=cp.CLARABEL, **_TOL)
            except cp.error.SolverError:
                return None
            ok = (prob.status in ("optimal", "optimal_inaccurate")
                  and prob.value < 1e-10 * len(beta))
            return theta.value if ok else None
        s = float(np.linalg.norm(z)) or 1.0
        offsets = cp.Variable(free) if free else None
        x = cp.hstack([theta, offsets]) if free else theta
        pull = cp.multiply(np.sqrt(np.broadcast_to(weight, (p,))), theta - prior)
        obj = cp.sum_squares((RK @ x - z) / s) + cp.sum_squares(pull)
        prob = cp.Problem(cp.Minimize(obj), cons)
        try:
            prob.solve(solver=cp.CLARABEL, **_TOL)
        except cp.error.SolverError as exc:
            raise _SolverFailed(str(exc).strip().splitlines()[-1][:200]) from None
    (status if status is not None else []).append(str(prob.status))
    if theta.value is None:
        raise _SolverFailed(f"status {prob.status}")
    return np.asarray(x.value)


def _triangular(W: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R and z = Q^T y of ``W = Q R``, from the R factor of ``[W, y]`` alone (Q is never
    formed): ``||W x - y||^2 = ||R x - z||^2 + const``."""
    p = W.shape[1]
    Ra = _r_factor(np.column_stack([W, y]))
    return Ra[:p, :p], Ra[:p, p]


def _torque_scale(model: RobotModel, st: Stack, RW: np.ndarray, source: str) -> float:
    """c = ||tau|| / ||W beta_prior||: the unit of the log's torques against the prior's
    (refusing torques that are zero or far below any the prior predicts)."""
    yy = float(np.sum(st.y_squared))
    predicted = float(np.linalg.norm(RW @ model.base_parameters.values))
    if not yy > 0:
        raise LogError(f"{source}: the torques are all zero (after the filter): nothing to "
                       f"identify")
    if predicted == 0:
        return 1.0
    c = math.sqrt(yy) / predicted
    if c < _NEAR_ZERO:
        raise LogError(f"{source}: the torques are near zero: {c:.3g} times what "
                       f"{model.name}'s parameters predict along this trajectory (RMS "
                       f"{math.sqrt(yy / (st.samples * model.n)):.3g}); not a torque "
                       f"measurement in any unit")
    return c


def _reduced(RW: np.ndarray, z: np.ndarray, T: np.ndarray, beta0: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """R and z of the least squares for u in ``beta = beta0 + T u``, ``||R_W beta - z||``:
    the R factor of ``R_W T`` (its condition number, the covariance) and the right side."""
    return _triangular(RW @ T, z - RW @ beta0)


def _cond(R: np.ndarray) -> float:
    sv = np.linalg.svd(R, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf


def _estimate(model: RobotModel, st: Stack, methods: tuple[str, ...], opts: IdentifyOptions,
              source: str, offsets: list[int]) -> dict:
    """The estimates of ``W x = y`` by each of ``methods``, x = [beta; o] with o the
    offsets of the joints ``offsets`` (their columns follow the base parameters in the
    stack): per method ``{beta, offsets, theta, std, offsets_std, solver}``, and the OLS
    beta, the scaled condition number, the weak base parameters and the torque scale."""
    base = model.base_parameters
    n, pb = model.n, len(base.names)
    no = st.R.shape[-1] - 1 - pb  # offset columns in the stack (n or 0)
    Rc = st.combined()
    RW, z = Rc[:-1, :-1], Rc[:-1, -1]
    c = _torque_scale(model, st, RW[:, :pb], source)
    # x = x0 + T u: u the identifiable combinations; the weak directions from the prior, the
    # offsets of joints whose offset the arm's own torques mimic (0)
    weak = weak_directions(model)
    T = scipy.linalg.block_diag(weak.T, np.eye(no)[:, offsets] if no else np.zeros((0, 0)))
    x0 = np.concatenate([c * base.values, np.zeros(no)])
    RA, zA = _reduced(RW, z, T, x0)
    cond = scaled_condition(RA)
    if not cond <= opts.max_condition:
        raise LogError(f"{source}: the excitation is too poor: the stacked base regressor "
                       f"has condition number {cond:.3g} > {opts.max_condition:.3g} (columns "
                       f"scaled to unit norm; some base parameters are not excited: a longer "
                       f"or richer excitation, forcectrl excite --harmonics or --period)")
    x_ols = x0 + T @ scipy.linalg.solve_triangular(RA, zA)
    out = {"ols_beta": x_ols[:pb], "cond": cond, "weak": list(weak.names), "scale": c}
    for method in methods:
        x, weights, Rw, solver = x_ols, np.ones(n), RA, None
        if method == "wls":
            rss = st.rss(x_ols) / st.samples
            std = np.sqrt(np.maximum(rss - st.residual_means(x_ols) ** 2, 0.0))
            weights = 1.0 / np.maximum(std, 1e-12 * st.tau_max)
            Rcw = st.combined(weights)
            Rw, zw = _reduced(Rcw[:-1, :-1], Rcw[:-1, -1], T, x0)
            x = x0 + T @ scipy.linalg.solve_triangular(Rw, zw)
        theta = None
        if method == "lmi":
            x, theta, solver = _lmi_estimate(model, RW, z, c, no, offsets, opts, source)
        dof = max(n * st.samples - T.shape[1], 1)
        # the residual's variance, over the samples it is correlated across (the filter's)
        s2 = float(np.sum(weights ** 2 * st.rss(x))) / dof / st.noise_gain
        Rinv = scipy.linalg.solve_triangular(Rw, np.eye(T.shape[1]))
        cov = s2 * (T @ Rinv @ Rinv.T @ T.T)  # s^2 T (A^T A)^-1 T^T, A = W T = Q R
        std = np.sqrt(np.maximum(np.diag(cov), 0))
        out[method] = {"x": x, "beta": x[:pb], "theta": theta, "std": std[:pb],
                       "offsets": x[pb:], "offsets_std": std[pb:], "solver": solver}
    return out


def _pull_scale(RK: np.ndarray, n: int) -> np.ndarray:
    """Per standard parameter, the scale of the pull towards the prior: the mean squared
    norm of the links' columns of ``R K`` (the data's weight of a typical parameter), and a
    motor's parameter its own column's, where larger. A motor's columns are its gear ratio
    squared (``N^2``, thousands) times a joint's: in the mean they would pull every link's
    parameter 1e6 times harder than the data's weight of it, and a geared arm's LMI would
    stay near the prior (a TX40-like arm's noise-free log: residual 0.0102 against 1e-5)."""
    d = np.sum(RK ** 2, axis=0)
    links = float(np.mean(d[:13 * n])) or 1.0
    w = np.full(d.shape, links)
    w[13 * n:] = np.maximum(d[13 * n:], links)
    return w


def _lmi_estimate(model: RobotModel, RW: np.ndarray, z: np.ndarray, c: float, no: int,
                  offsets: list[int], opts: IdentifyOptions, source: str
                  ) -> tuple[np.ndarray, np.ndarray, str | None]:
    """The LMI fit's x = [K theta; o], theta and Clarabel's status, solved for theta / c:
    the same problem whatever the torques' unit (o free on the joints ``offsets``, 0 on
    the others' of the ``no`` offset columns)."""
    base, prior = model.base_parameters, model.parameters.values
    p = base.map.shape[1]
    E = np.eye(no)[:, offsets] if no else np.zeros((0, 0))
    K = scipy.linalg.block_diag(base.map, E) if no else base.map
    RK = RW @ K
    s = float(z @ z) / c ** 2 or 1.0
    solver: list[str] = []
    try:
        v = c * _lmi(RK, z / c, base.map, prior, model.n, opts.margin,
                     opts.regularization * _pull_scale(RK[:, :p], model.n) / s,
                     status=solver, free=E.shape[1])
    except _SolverFailed as exc:
        raise LogError(f"{source}: the physically consistent (LMI) fit failed: Clarabel "
                       f"found no solution ({exc}); try --method ols or wls, or a "
                       f"smaller --margin") from None
    theta = v[:p]
    return (np.concatenate([base.map @ theta, E @ v[p:]]), theta,
            solver[0] if solver else None)
