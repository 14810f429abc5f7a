"""What a run with adapted dynamics (``controller.dynamics``) measured: the plant's true
parameters, the Lyapunov function of the adaptation and the run's ``dynamics`` metrics.

Everything here is recomputed from the run's log (``theta_dyn``, ``s_dyn``, ``q``) and the
plant's own generated regressor, independently of the compiled step:

* the true standard parameters theta (13 n): the plant's model (``plant.robot`` or the
  scenario's), its ``inertia_scale`` on the ten inertial parameters and the rotor inertia,
  its ``friction_scale`` on fv and fc, and the payload, a point mass m at ``r`` in the last
  link's frame (the tool frame's place there: the manifest's ``tool_in_link``), adding
  ``(m, m r, m (|r|^2 1 - r r^T))`` to the last link's;
* ``V = s^T B s / 2 + V_theta`` with B the plant's true inertia (``s^T B s = s^T (Y(q, 0, s)
  - Y(q, 0, 0)) theta``) and V_theta the law's (:mod:`forcectrl.closedloop.dynamics`); in
  continuous time ``V' = -s^T K_D s``, so ``V(t) - V(0) + int_0^t s^T K_D s`` measures what
  the sampling (and any mismatch the adaptation cannot represent) leaks.

Examples
--------
>>> import numpy as np
>>> point_mass_parameters(2.0, np.array([0.0, 0.0, 0.5]))[:4].tolist()
[2.0, 0.0, 0.0, 1.0]
"""

from __future__ import annotations

from typing import Any

import numpy as np

from forcectrl.closedloop.dynamics import (
    PER_JOINT,
    DynamicsSettings,
    adapted_mask,
    bregman_logdet,
    logdet_metric,
    pseudo_inertia,
)
from forcectrl.closedloop.scenario import Scenario
from forcectrl.model.loader import RobotModel

__all__ = ["dynamics_metrics", "lyapunov", "point_mass_parameters", "prediction_states",
           "pseudo_inertia_ratios", "true_parameters"]

#: random states of the torque prediction error
PREDICTION_STATES = 200


def point_mass_parameters(mass: float, r: np.ndarray) -> np.ndarray:
    """The ten standard parameters of a point mass at r (link frame): ``m, m r`` and the
    inertia about the origin ``m (|r|^2 1 - r r^T)`` (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)."""
    r = np.asarray(r, dtype=float)
    I = mass * (r @ r * np.eye(3) - np.outer(r, r))
    return np.array([mass, *(mass * r), I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]])


def true_parameters(sc: Scenario) -> np.ndarray | None:
    """The plant's standard parameters (13 n), as the module docstring says; None when a
    payload sits on a model whose manifest does not say where the tool is (generated
    before ``tool_in_link`` was recorded)."""
    arm = sc.arm
    theta = np.array(arm.parameters.values, dtype=float)
    ps = sc.plant
    if ps is None:
        return theta
    n = arm.n
    for i in range(n):
        b = PER_JOINT * i
        theta[b:b + 11] *= ps.inertia_scale
        theta[b + 11:b + 13] *= ps.friction_scale
    if ps.payload_mass > 0:
        tool = arm.manifest["parameters"]["standard"].get("tool_in_link")
        if tool is None:
            return None
        r = np.array(tool["p"]) + np.array(tool["R"]) @ np.array(ps.payload_com)
        b = PER_JOINT * (n - 1)
        theta[b:b + 10] += point_mass_parameters(ps.payload_mass, r)
    return theta


def prediction_states(arm: RobotModel, count: int = PREDICTION_STATES, seed: int = 0
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded random (q, qd, qdd): q uniform within each joint's limits (+-pi where it has
    none), qd and qdd uniform in +-1 rad/s and rad/s^2."""
    rng = np.random.default_rng(seed)
    n = arm.n
    lo, hi = np.full(n, -np.pi), np.full(n, np.pi)
    for i, name in enumerate(arm.joint_names):
        lim = arm.joint_limits.get(name, {})
        lo[i], hi[i] = lim.get("lower", lo[i]), lim.get("upper", hi[i])
    return (rng.uniform(lo, hi, (count, n)), rng.uniform(-1, 1, (count, n)),
            rng.uniform(-1, 1, (count, n)))


def _theta_energy(dyn: DynamicsSettings, theta_hat: np.ndarray, theta: np.ndarray,
                  theta0: np.ndarray) -> np.ndarray:
    """V_theta of the law at each row of theta_hat (N, 13 n): the log-det Bregman divergence
    (``logdet``), the quadratic form of the metric at theta_hat(0) (``gradient``,
    ``projection``), divided by gamma; zero for ``none``."""
    N = theta_hat.shape[0]
    V = np.zeros(N)
    if dyn.law == "none":
        return V
    n = theta.size // PER_JOINT
    for i in dyn.adapt.links:
        b = PER_JOINT * i
        if dyn.adapt.inertial:
            if dyn.law == "logdet":
                try:
                    V += bregman_logdet(pseudo_inertia(theta[b:b + 10]),
                                        pseudo_inertia(theta_hat[:, b:b + 10]))
                except np.linalg.LinAlgError:  # a singular (massless) link: no divergence
                    V += np.inf
            else:
                d = theta_hat[:, b:b + 10] - theta[b:b + 10]
                V += 0.5 * np.einsum("ka,ab,kb->k", d, logdet_metric(theta0[b:b + 10]), d)
    for j in np.flatnonzero(adapted_mask(dyn.adapt, n)):
        if j % PER_JOINT < 10:
            continue
        x, xh = theta[j], theta_hat[:, j]
        V += (x / xh - np.log(x / xh) - 1 if dyn.law == "logdet"
              else 0.5 * (xh - x) ** 2 / theta0[j] ** 2)
    return V / dyn.gamma


def _inertia_times(arm: RobotModel, q: np.ndarray, s: np.ndarray, theta: np.ndarray
                   ) -> np.ndarray:
    """``B(q) s`` (N, n) of the arm with parameters theta: ``Y(q, 0, s) theta - Y(q, 0, 0)
    theta``, by the generated ``slotine_li`` (Y theta without forming Y), or the regressor
    in blocks for a folder without it."""
    zero = np.zeros_like(q)
    if "slotine_li" in arm.functions:
        th = np.broadcast_to(theta, (q.shape[0], theta.size))
        a, b = (arm.calls.call("slotine_li", (q, zero, zero, x, th, zero))[0] for x in (s, zero))
        return a - b
    out = np.empty_like(q)
    for k in range(0, q.shape[0], 2000):
        w = slice(k, k + 2000)
        out[w] = (arm.regressor(q[w], zero[w], s[w]) - arm.regressor(q[w], zero[w], zero[w])
                  ) @ theta
    return out


def lyapunov(sc: Scenario, t: np.ndarray, q: np.ndarray, s: np.ndarray,
             theta_hat: np.ndarray, theta: np.ndarray) -> dict[str, np.ndarray]:
    """``V`` (N), ``V_theta`` (N) and the cumulative ``dissipated`` (N) = int_0^t s^T K_D s
    (trapezoids over the logged samples) of a run (see the module docstring)."""
    dyn = sc.dynamics
    kin = 0.5 * np.einsum("ki,ki->k", s, _inertia_times(sc.arm, q, s, theta))
    V_theta = _theta_energy(dyn, theta_hat, theta, theta_hat[0])
    K = np.asarray(dyn.K_D)
    rate = np.einsum("ki,ij,kj->k", s, K, s)
    dissipated = np.concatenate([[0.0], np.cumsum(np.diff(t) * (rate[1:] + rate[:-1]) / 2)])
    return {"V": kin + V_theta, "V_theta": V_theta, "dissipated": dissipated}


def pseudo_inertia_ratios(dyn: DynamicsSettings, theta_hat: np.ndarray
                          ) -> dict[int, np.ndarray]:
    """Per adapted link (index from 0), the smallest eigenvalue of ``L0^-1/2 L_hat L0^-1/2``
    at each sample (1 while theta_hat = theta_hat(0); <= 0 is not physical); a singular
    link (the log-det law keeps its rank) has no ratio and is left out."""
    out: dict[int, np.ndarray] = {}
    if not dyn.adapt.inertial:
        return out
    for i in dyn.adapt.links:
        b = PER_JOINT * i
        try:
            Ci = np.linalg.inv(np.linalg.cholesky(pseudo_inertia(theta_hat[0, b:b + 10])))
        except np.linalg.LinAlgError:
            continue
        M = Ci @ pseudo_inertia(theta_hat[:, b:b + 10]) @ Ci.T
        out[i] = np.linalg.eigvalsh(M).min(axis=1)
    return out


def _min_pseudo_inertia(dyn: DynamicsSettings, theta_hat: np.ndarray) -> float | None:
    """The smallest :func:`pseudo_inertia_ratios` over the samples and the links (None
    without one)."""
    ratios = pseudo_inertia_ratios(dyn, theta_hat)
    return min(float(r.min()) for r in ratios.values()) if ratios else None


def dynamics_metrics(sc: Scenario, t: np.ndarray, q: np.ndarray, s: np.ndarray,
                     theta_hat: np.ndarray) -> dict[str, Any]:
    """The ``dynamics`` entry of a run's metrics.

    ``torque_prediction_error`` (at the end; ``..._initial`` at theta_hat(0)):
    ``|Y (theta_hat - theta)| / |Y theta|`` over :data:`PREDICTION_STATES` random states
    within the plant's limits (:func:`prediction_states`), Y the plant's regressor and theta
    its true parameters; ``parameter_error``: ``|theta_hat - theta| / |theta|`` over the
    adapted parameters (standard units mixed: kg, kg m, kg m^2); ``parameter_drift``:
    ``|theta_hat(T) - theta_hat(0)| / |theta_hat(0)|``; ``min_pseudo_inertia``
    (:func:`_min_pseudo_inertia`); ``lyapunov``: V at the start and end, the dissipated
    ``int s^T K_D s`` and ``balance_error = (V(T) - V(0) + dissipated) / (V(0) +
    dissipated)``, the energy the sampling added relative to all the balance accounts for
    (None with a composite term, whose own dissipation ``kappa |W_f theta_tilde|^2`` is not
    logged, for ``none``, whose V is fed by the model's error, and where a true link is
    singular, whose log-det divergence is infinite).
    """
    dyn = sc.dynamics
    theta = true_parameters(sc)
    mask = adapted_mask(dyn.adapt, len(sc.q0))
    out: dict[str, Any] = {
        "law": dyn.law,
        "adapted": int(mask.sum()),
        "parameter_drift": float(np.linalg.norm(theta_hat[-1] - theta_hat[0])
                                 / np.linalg.norm(theta_hat[0])),
        "min_pseudo_inertia": _min_pseudo_inertia(dyn, theta_hat),
        "torque_prediction_error": None, "torque_prediction_error_initial": None,
        "parameter_error": None, "lyapunov": None,
    }
    if theta is None:
        return out
    arm = sc.arm
    Y = arm.regressor(*prediction_states(arm)).reshape(-1, theta.size)
    ref = np.linalg.norm(Y @ theta)
    out["torque_prediction_error"] = float(np.linalg.norm(Y @ (theta_hat[-1] - theta)) / ref)
    out["torque_prediction_error_initial"] = float(np.linalg.norm(Y @ (theta_hat[0] - theta))
                                                   / ref)
    out["parameter_error"] = float(np.linalg.norm((theta_hat[-1] - theta)[mask])
                                   / np.linalg.norm(theta[mask]))
    lyap = lyapunov(sc, t, q, s, theta_hat, theta)
    V, D = lyap["V"], lyap["dissipated"][-1]
    balance = (None if dyn.composite is not None or dyn.law == "none"
               or not np.isfinite(V[0] + V[-1]) or V[0] + D <= 0
               else float((V[-1] - V[0] + D) / (V[0] + D)))
    out["lyapunov"] = {"V0": float(V[0]), "V_end": float(V[-1]), "dissipated": float(D),
                       "balance_error": balance}
    return out
