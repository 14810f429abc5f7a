"""Figures in the paper's form (Figs. 1-2) and of the SPR condition of eq. (37), drawn with
matplotlib's Agg backend.

Imports run one way: the simulation's :class:`~forcectrl.simulate.Result` imports this
module to draw itself, so a run is typed here by what a figure reads of it (:class:`Run`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from forcectrl.analysis.passivity import SPRResult, re_G

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Run", "plane_frame", "plot_comparison", "plot_dynamics", "plot_result", "plot_spr",
           "plot_sweep"]


class Run(Protocol):
    """What a figure reads of a simulated run (a :class:`forcectrl.simulate.Result`)."""

    scenario: Any
    """The scenario that was run."""
    t: np.ndarray
    """Sample times (N,)."""
    p: np.ndarray
    """Tool position (N, 3)."""
    p_d: np.ndarray
    """Desired position (N, 3)."""
    f: np.ndarray
    """Contact force (N, 3)."""
    f_d: np.ndarray
    """Desired force (N, 3)."""
    theta_hat: np.ndarray
    """Compliance estimate (N,)."""
    e_o: np.ndarray
    """Orientation error (N, 3)."""


def plane_frame(normal: np.ndarray, along: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangent t (``along`` projected on the plane, or any in-plane direction) and n.

    The figures use the plane's own frame, so that a tilted plane is drawn as it is: the
    path as (t^T (p - p0), n^T (p - p0)) and the force as its normal component n^T f.
    """
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    t = np.asarray(along, dtype=float) - n * float(n @ np.asarray(along, dtype=float))
    if np.linalg.norm(t) < 1e-12:  # motion along the normal: any in-plane direction
        t = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    return t / np.linalg.norm(t), n


def _draw(r: Run, axes) -> None:
    sc = r.scenario
    ax_path, ax_f, ax_th = axes[:3]
    p0 = np.array(sc.environment.rest_point)
    t, n = plane_frame(np.array(sc.environment.normal), np.array(sc.motion.displacement))
    for traj, style, label in ((r.p_d, "k--", "desired"), (r.p, "b-", "actual")):
        rel = traj - p0
        ax_path.plot(rel @ t, rel @ n, style, label=label)
    span = (r.p - p0) @ t
    ax_path.plot([span.min() - 0.02, span.max() + 0.02], [0, 0], "k-.", label="plane at rest")
    ax_path.set_xlabel("along the motion, in the plane: t^T (p - p0) [m]")
    ax_path.set_ylabel("height above the plane: n^T (p - p0) [m]")
    ax_path.set_title(f"{sc.name}: path in the plane's frame")
    ax_path.legend(fontsize=8)
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_f.plot(r.t, r.f_d @ n, "k--", label="desired")
    ax_f.plot(r.t, r.f @ n, "b-", label="actual")
    ax_f.set_xlabel("t [s]")
    ax_f.set_ylabel("normal force n^T f [N]")
    ax_f.set_title(f"contact force along n = {np.round(n, 3).tolist()}")
    ax_f.legend(fontsize=8)
    if sc.gains.law == "regulation":
        ax_th.text(0.5, 0.5, "regulation law (13):\nno stiffness estimate", ha="center",
                   va="center", transform=ax_th.transAxes)
    else:
        label = "theta_hat" if sc.gains.law == "adaptive" else "1/k_hat (fixed, eq. (15))"
        ax_th.plot(r.t, r.theta_hat, "b-", label=label)
        ax_th.axhline(1 / sc.environment.stiffness, color="k", ls="--", label="1/k (true)")
        ax_th.legend(fontsize=8)
    ax_th.set_xlabel("t [s]")
    ax_th.set_ylabel("theta_hat [m/N]")
    ax_th.set_title("compliance estimate")
    if len(axes) > 3:
        ax_o = axes[3]
        if sc.orientation == "full":
            for k, (axis, color) in enumerate(zip("xyz", "rgb", strict=True)):
                ax_o.plot(r.t, r.e_o[:, k], color=color, label=f"e_O,{axis}")
            ax_o.plot(r.t, np.linalg.norm(r.e_o, axis=1), "k-", lw=0.8, label="|e_O|")
            ax_o.legend(fontsize=8)
        else:
            ax_o.text(0.5, 0.5, "position task:\norientation free", ha="center",
                      va="center", transform=ax_o.transAxes)
        ax_o.set_xlabel("t [s]")
        ax_o.set_ylabel("e_O [rad]")
        ax_o.set_title("orientation error (quaternion vector part)")
    for ax in axes:
        ax.grid(True, alpha=0.3)


def plot_result(r: Run, path: str | Path | None = None):
    """Path and normal force in the plane's frame, theta_hat versus time, and for the
    full-pose task the orientation error; PNG if path."""
    return plot_comparison([r], path)


def plot_comparison(results: list[Run], path: str | Path | None = None):
    """One row per run, side by side in the paper's form (a fourth panel, the orientation
    error, when any run holds the full pose)."""
    cols = 4 if any(r.scenario.orientation == "full" for r in results) else 3
    fig, axes = plt.subplots(len(results), cols, figsize=(5 * cols, 4.2 * len(results)),
                             squeeze=False)
    for r, row in zip(results, axes, strict=True):
        _draw(r, row)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def _log_axis(values: np.ndarray) -> bool:
    v = np.asarray(values, dtype=float)
    return bool(v.size > 2 and np.all(v > 0) and v.max() / v.min() > 20)


#: units of the metrics and of the fields most often varied, for axis labels
UNITS = {"t_contact": "s", "force_rms_error": "N", "force_max_error": "N",
         "second_tooth_rms_error": "N", "force_min": "N", "theta_final": "m/N",
         "theta_final_k": "theta_final x k, 1 at the true stiffness",
         "tangential_max_error": "m", "orientation_max_error": "rad",
         "normal_final_error": "rad",
         "stiffness": "N/m", "environment.stiffness": "N/m", "k_hat": "N/m",
         "controller.k_hat": "N/m", "theta0": "m/N", "Ts": "s", "simulation.Ts": "s",
         "duration": "s", "kP": "1/s^2", "kD": "1/s", "lambda2": "1/s", "lambda3": "1/s",
         "kP_o": "1/s^2", "kD_o": "1/s", "kN": "1/s", "payload": "kg",
         "plant.payload.mass": "kg", "force_noise_std": "N", "plant.force_noise_std": "N",
         "force_delay": "samples", "position_delay": "samples", "torque_limit": "N m"}


def _label(name: str) -> str:
    unit = UNITS.get(name)
    return f"{name} ({unit})" if unit else name


def plot_sweep(df: pd.DataFrame, keys: list[str], metric: str,
               path: str | Path | None = None, scenario: str | None = None):
    """One metric of a sweep: a line over one varied field, a heatmap over two (cells of
    runs that did not finish stay blank); for more fields, lines over the first, one per
    combination of the others (at most 12). Axes and colour bar carry units (:data:`UNITS`),
    the title names the scenario. PNG if path."""
    import pandas as pd

    fig, ax = plt.subplots(figsize=(7, 4.8))
    df = df.assign(**{metric: pd.to_numeric(df[metric], errors="coerce")})
    numeric = [k for k in keys if pd.api.types.is_numeric_dtype(df[k])
               and not pd.api.types.is_bool_dtype(df[k])]
    if len(keys) == 2 and len(numeric) == 2:
        table = df.pivot_table(index=keys[1], columns=keys[0], values=metric, aggfunc="first")
        x, y = table.columns.to_numpy(dtype=float), table.index.to_numpy(dtype=float)
        mesh = ax.pcolormesh(np.arange(x.size + 1), np.arange(y.size + 1),
                             table.to_numpy(dtype=float), shading="flat")
        fig.colorbar(mesh, ax=ax, label=_label(metric))
        step_x, step_y = max(1, x.size // 8), max(1, y.size // 8)
        ax.set_xticks(np.arange(x.size)[::step_x] + 0.5, [f"{v:.3g}" for v in x[::step_x]])
        ax.set_yticks(np.arange(y.size)[::step_y] + 0.5, [f"{v:.3g}" for v in y[::step_y]])
        ax.tick_params(axis="x", labelrotation=30)
        ax.set_xlabel(_label(keys[0]))
        ax.set_ylabel(_label(keys[1]))
    else:
        first, rest = keys[0], keys[1:]
        groups = list(df.groupby(rest, sort=False)) if rest else [((), df)]
        for label, part in groups[:12]:
            name = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                             for k, v in zip(rest, np.atleast_1d(label), strict=False))
            x = part[first] if first in numeric else part[first].astype(str)
            ax.plot(x, part[metric], "o-", ms=3, label=name or None)
        if rest:
            ax.legend(fontsize=7)
        if first in numeric and _log_axis(df[first]):
            ax.set_xscale("log")
        ax.set_xlabel(_label(first))
        ax.set_ylabel(_label(metric))
        ax.grid(True, alpha=0.3)
    ax.set_title(f"sweep of {scenario}: {metric}" if scenario else f"sweep: {metric}")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=100)
        plt.close(fig)
    return fig


def plot_spr(spr: SPRResult, path: str | Path | None = None):
    """Re G(jw) of eq. (37) over w (log axis), the violating band shaded; PNG if path.

    Linear y axes throughout (a symmetric-log axis bends the curve where it crosses its
    linear threshold, which reads as a feature). Re G(0) = k lambda3 dwarfs a negative lobe,
    so when there is one a second panel shows it at its own scale.
    """
    w = np.logspace(-2, 4, 2000)
    vals = re_G(w, spr.lambda1, spr.lambda2, spr.lambda3, spr.k)
    lobe = spr.band is not None and bool(np.any(vals < 0))
    fig, axes = plt.subplots(2 if lobe else 1, 1, figsize=(7.5, 6.4 if lobe else 4.2),
                             sharex=True, squeeze=False)
    label = None
    if spr.band is not None:
        lo, hi = spr.band
        label = (f"Re G <= 0 (w >= {lo:.3g} rad/s)" if math.isinf(hi)
                 else f"Re G <= 0 ({lo:.3g} .. {hi:.3g} rad/s)")
    for i, ax in enumerate(axes[:, 0]):
        ax.semilogx(w, vals, "b-", label="Re G(jw)")
        ax.axhline(0, color="k", lw=0.8)
        if spr.band is not None:
            ax.axvspan(max(lo, w[0]), min(hi, w[-1]), color="r", alpha=0.15, label=label)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_ylabel("Re G(jw)" if i == 0 else "Re G(jw), the negative lobe")
    if lobe:
        low = float(vals.min())
        axes[1, 0].set_ylim(1.4 * low, -1.4 * low)
    axes[-1, 0].set_xlabel("w [rad/s]")
    axes[0, 0].set_title(f"eq. (37): lambda1 = {spr.lambda1:g}, lambda2 = {spr.lambda2:g}, "
                         f"lambda3 = {spr.lambda3:g}, k = {spr.k:g}: "
                         f"{'SPR' if spr.spr else 'not SPR'}")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def plot_dynamics(r: Any, path: str | Path | None = None):
    """The adaptation of a run with ``controller.dynamics``: the adapted links' masses
    against the plant's (dashed), each adapted link's pseudo-inertia against its start (the
    smallest eigenvalue of ``L0^-1/2 L_hat L0^-1/2``: > 0 is physical), and the Lyapunov
    function V with ``V(0) - int s^T K_D s``, which it follows in continuous time
    (:mod:`forcectrl.closedloop.adaptation`); PNG if path."""
    from forcectrl.closedloop.adaptation import lyapunov, pseudo_inertia_ratios, true_parameters
    from forcectrl.closedloop.dynamics import PER_JOINT

    sc, th = r.scenario, r.theta_dyn
    dyn = sc.dynamics
    theta = true_parameters(sc)
    fig, (ax_m, ax_l, ax_v) = plt.subplots(1, 3, figsize=(15, 4.2))
    for i in dyn.adapt.links:
        b = PER_JOINT * i
        line, = ax_m.plot(r.t, th[:, b], label=f"m{i + 1}")
        if theta is not None:
            ax_m.axhline(theta[b], ls="--", color=line.get_color(), lw=0.8)
    for i, lam in pseudo_inertia_ratios(dyn, th).items():  # a singular link has none
        ax_l.plot(r.t, lam, label=f"link {i + 1}")
    ax_m.set_title(f"adapted masses ({dyn.law}; dashed: the plant's)")
    ax_m.set_ylabel("kg")
    ax_l.set_title("min eig of L0^-1/2 L_hat L0^-1/2")
    ax_l.axhline(0, color="k", lw=0.8)
    if theta is not None:
        lyap = lyapunov(sc, r.t, r.q, r.s_dyn, th, theta)
        if not np.all(np.isfinite(lyap["V"])):
            lyap = None  # a singular true link: its divergence is infinite
    if theta is not None and lyap is not None:
        ax_v.plot(r.t, lyap["V"], label="V = s^T B s / 2 + V_theta")
        ax_v.plot(r.t, lyap["V"][0] - lyap["dissipated"], "--",
                  label="V(0) - int s^T K_D s")
        ax_v.legend()
    ax_v.set_title("Lyapunov function")
    ax_v.set_ylabel("J")
    for ax in (ax_m, ax_l, ax_v):
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
    ax_m.legend()
    ax_l.legend()
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
