"""Figures in the paper's form (Figs. 1-2), drawn with matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

if TYPE_CHECKING:
    from forcectrl.simulate import Result

__all__ = ["plot_comparison", "plot_result"]


def _draw(r: Result, axes) -> None:
    sc = r.scenario
    ax_path, ax_f, ax_th = axes
    ax_path.plot(r.p_d[:, 1], r.p_d[:, 2], "k--", label="desired")
    ax_path.plot(r.p[:, 1], r.p[:, 2], "b-", label="actual")
    n, p0 = np.array(sc.environment.normal), np.array(sc.environment.rest_point)
    if abs(n[2]) > 1e-9:  # trace of the rest plane in the yz-plane (x = p(0)_x)
        y = np.array([r.p[:, 1].min() - 0.02, r.p[:, 1].max() + 0.02])
        x0 = r.p[0, 0]
        z = p0[2] - (n[0] * (x0 - p0[0]) + n[1] * (y - p0[1])) / n[2]
        ax_path.plot(y, z, "k-.", label="plane at rest")
    ax_path.set_xlabel("y [m]")
    ax_path.set_ylabel("z [m]")
    ax_path.set_title(f"{sc.name}: path")
    ax_path.legend(fontsize=8)
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_f.plot(r.t, r.f_d[:, 2], "k--", label="desired")
    ax_f.plot(r.t, r.f[:, 2], "b-", label="actual")
    ax_f.set_xlabel("t [s]")
    ax_f.set_ylabel("f_z [N]")
    ax_f.set_title("contact force along z")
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
    for ax in axes:
        ax.grid(True, alpha=0.3)


def plot_result(r: Result, path: str | Path | None = None):
    """Path in the yz-plane, force along z and theta_hat versus time; saved as PNG if path."""
    return plot_comparison([r], path)


def plot_comparison(results: list[Result], path: str | Path | None = None):
    """One row per run, side by side in the paper's form."""
    fig, axes = plt.subplots(len(results), 3, figsize=(15, 4.2 * len(results)), squeeze=False)
    for r, row in zip(results, axes, strict=True):
        _draw(r, row)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
