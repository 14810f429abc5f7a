"""What the explorer draws of a run: the paper's panels' data (:func:`_series`), the adaptive
dynamics' panels, the metrics table, the 3-D view's projection and a sweep's fields."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from forcectrl.closedloop.adaptation import lyapunov, true_parameters
from forcectrl.closedloop.dynamics import adapted_mask
from forcectrl.explore.controls import ExploreError
from forcectrl.simulate import Result
from forcectrl.sweeps import METRICS, parse_range


def _series(r: Result) -> dict[str, dict[str, np.ndarray]]:
    """The plotted data of a run, by data source."""
    sc = r.scenario
    n = np.asarray(sc.environment.normal, dtype=float)
    e = r.p_d - r.p
    tangential = e - np.outer(e @ n, n)
    k = sc.environment.stiffness
    return {
        "force_source": {"t": r.t, "f_n": r.f @ n, "f_d": r.f_d @ n},
        "error_source": {"t": r.t, "e_t": np.linalg.norm(tangential, axis=1)},
        "height_source": {"t": r.t,
                          "h": (r.p - np.asarray(sc.environment.rest_point)) @ n},
        "theta_source": {"t": r.t, "theta_hat": np.asarray(r.theta_hat, dtype=float),
                         "inv_k": np.full(r.t.shape, 1.0 / k)},
        "joints_source": {"t": r.t, **{f"q{i + 1}": r.q[:, i] for i in range(r.q.shape[1])}},
        "torques_source": {"t": r.t, **{f"u{i + 1}": r.u[:, i] for i in range(r.u.shape[1])}},
        "normal_source": {"t": r.t, **{f"n{i + 1}": np.asarray(r.n_hat, dtype=float)[:, i]
                                       for i in range(3)}},
        **(_dynamics_series(r) if sc.dynamics is not None else {}),
    }


def _dynamics_series(r: Result) -> dict[str, dict[str, np.ndarray]]:
    """With ``controller.dynamics``: the adapted parameters' error and drift, and the
    Lyapunov function V with V + the dissipated int s^T K_D s (a balance the sampling
    breaks only slightly: :func:`forcectrl.closedloop.adaptation.lyapunov`); NaN where
    the plant's true parameters are unknown."""
    sc = r.scenario
    th = np.asarray(r.theta_dyn, dtype=float)
    drift = np.linalg.norm(th - th[0], axis=1) / np.linalg.norm(th[0])
    theta = true_parameters(sc)
    nan = np.full(r.t.shape, np.nan)
    if theta is None:
        return {"params_source": {"t": r.t, "error": nan, "drift": drift},
                "lyapunov_source": {"t": r.t, "V": nan, "balance": nan}}
    mask = adapted_mask(sc.dynamics.adapt, len(sc.q0))
    error = np.linalg.norm((th - theta)[:, mask], axis=1) / np.linalg.norm(theta[mask])
    lyap = lyapunov(sc, r.t, r.q, np.asarray(r.s_dyn, dtype=float), th, theta)
    return {"params_source": {"t": r.t, "error": error, "drift": drift},
            "lyapunov_source": {"t": r.t, "V": lyap["V"],
                                "balance": lyap["V"] + lyap["dissipated"]}}


def _bounds(r: Result) -> dict[str, list[float]]:
    """The horizontal lines of a run's panels, by data source: each joint's position limits
    and its stop's (``plant.joint_stops``) beside the joints, the torque each joint may get
    (``plant.torque_limit``, else its effort limit, +-) beside the torques, and the plane's
    true normal beside its estimate; NaN where a line is absent (not drawn)."""
    sc = r.scenario
    arm = sc.arm
    limits = arm.joint_limits
    n = len(sc.q0)
    nan = float("nan")
    joints = []
    for name in arm.joint_names[:n]:
        lim = limits.get(name, {})
        joints += [lim.get("lower", nan), lim.get("upper", nan)]
    stops = [nan] * (2 * n)
    for st in sc.joint_stops:
        stops[2 * st.joint:2 * st.joint + 2] = [st.lower, st.upper]
    given = sc.plant.torque_limit if sc.plant is not None else None
    torques = []
    for i, name in enumerate(arm.joint_names[:n]):
        bound = given[i] if given else limits.get(name, {}).get("effort", nan)
        torques += [-bound, bound]
    return {"joints_source": joints + stops, "torques_source": torques,
            "normal_source": [float(v) for v in sc.environment.normal]}


def _metrics_markdown(r: Result) -> str:
    rows = [f"| {k} | {v:.6g} |" for k, v in r.metrics.items()
            if isinstance(v, float) and math.isfinite(v)]
    return "| metric | value |\n|---|---|\n" + "\n".join(rows)


def _view(azimuth: float, elevation: float) -> np.ndarray:
    """The orthographic projection (2 x 3) of a view from ``azimuth`` about z and
    ``elevation`` above the x-y plane (degrees): the screen's x and y axes in the base frame.

    Examples
    --------
    >>> (_view(0.0, 0.0).round(12) + 0.0).tolist()  # from +x: the screen shows y and z
    [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    a, e = math.radians(azimuth), math.radians(elevation)
    return np.array([[-math.sin(a), math.cos(a), 0.0],
                     [-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)]])


def _sweep_fields(vary: Mapping[str, Any], metric: str) -> dict[str, Any]:
    """``vary`` checked for :meth:`Explorer.sweep`."""
    if not 1 <= len(vary) <= 2:
        raise ExploreError(f"a sweep in the explorer varies one or two fields, got {len(vary)}")
    for k in vary:
        if not isinstance(k, str) or "[" in k or "@" in k:
            raise ExploreError(f"{k!r}: sweep a field by its override name (a vector as a "
                               f"whole, the normal rather than a tilt)")
    if metric not in METRICS or metric in ("contact", "window_truncated"):
        raise ExploreError(f"metric must be one of the sweep's numbers, got {metric!r}")
    for k, v in vary.items():
        if not isinstance(v, str | list | tuple | np.ndarray):
            raise ExploreError(f"{k}: expected a range (a:b:n, a:b:n:log or v1,v2,...) or a "
                               f"list of values, got {v!r}")
    try:
        fields = {k: parse_range(v) if isinstance(v, str) else list(v) for k, v in vary.items()}
    except (ValueError, TypeError) as exc:
        raise ExploreError(f"sweep range: {exc}") from None
    runs = math.prod(len(v) for v in fields.values())
    if not 1 <= runs <= PAGE_RUNS:
        raise ExploreError(f"a sweep from the page runs 1 to {PAGE_RUNS} runs, these values "
                           f"make {runs} (forcectrl sweep runs more, without the page)")
    return fields


#: most runs of a sweep started from the explorer (about 5 s of the 10-s paper scenario on
#: two cores)
PAGE_RUNS = 2000
