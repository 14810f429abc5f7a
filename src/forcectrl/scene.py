"""A scenario's start as a picture: the arm at q0, its tool frame, the plane and the path.

``forcectrl show`` draws it so that a user sees at a glance where the arm starts and where
the tool points before running anything (a gripper whose axis is the tool's -x, a plane on
the wrong side). The skeleton joins the origins of the arm's link frames (the generated
``frames`` function); the tool frame's axes are the columns of ``R(q0)``.

Examples
--------
>>> from forcectrl import load_scenario
>>> s = start_scene(load_scenario("panda_adaptive"))
>>> s.skeleton.shape, bool(s.tool_axes[:, 2] @ s.normal < -0.99)  # the tool's z points down
((9, 3), True)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from forcectrl.closedloop.scenario import Scenario
from forcectrl.plots import plane_frame

__all__ = ["AXIS_COLORS", "StartScene", "describe", "plot_start", "start_scene"]

#: colours of the tool frame's x, y, z axes
AXIS_COLORS = ("tab:red", "tab:green", "tab:blue")


@dataclass(frozen=True)
class StartScene:
    """What the picture of a scenario's start shows (base frame, m)."""

    name: str
    """The scenario's name."""
    robot: str
    """The model's name."""
    q0: np.ndarray
    """The start configuration (n,)."""
    skeleton: np.ndarray
    """Base origin, link-frame origins and tool point at q0, (n + 2, 3)."""
    tool_axes: np.ndarray
    """The tool frame's unit axes as columns (3, 3): ``R(q0)``."""
    axis_length: float
    """Length the axes are drawn with (a fifth of the arm's extent)."""
    normal: np.ndarray
    """The plane's unit normal (3,)."""
    plane: np.ndarray
    """Corners of the patch of the plane drawn around the path, (4, 3)."""
    path: np.ndarray
    """The reference segment's start and end, (2, 3)."""


def start_scene(sc: Scenario) -> StartScene:
    """The arm of ``sc`` at its start configuration, with the plane and the path."""
    model = sc.model
    q0 = np.array(sc.q0)
    skeleton = model.frames(q0)
    start = np.array(sc.motion.start)
    path = np.array([start, start + np.array(sc.motion.displacement)])
    p0 = np.array(sc.environment.rest_point)
    t, n = plane_frame(np.array(sc.environment.normal), path[1] - path[0])
    s = np.cross(n, t)
    mid = path.mean(axis=0)
    center = mid - n * float(n @ (mid - p0))  # the path's middle on the plane
    extent = float(np.max(np.linalg.norm(skeleton - skeleton[0], axis=1)))
    half = max(0.6 * float(np.linalg.norm(path[1] - path[0])), 0.15 * extent, 0.05)
    plane = np.array([center + a * half * t + b * half * s
                      for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return StartScene(sc.name, model.name, q0, skeleton, model.R(q0),
                      max(0.2 * extent, 0.02), n, plane, path)


def describe(scene: StartScene) -> str:
    """The start in words: the configuration, the tool point and the tool axes against
    the plane's normal (which of them points into the plane)."""
    lines = [f"{scene.name}: {scene.robot} at q0 = {_rounded(scene.q0)}",
             f"tool point {_rounded(scene.skeleton[-1])} m"]
    for i, axis in enumerate("xyz"):
        a = scene.tool_axes[:, i]
        c = float(a @ scene.normal)
        how = ("into the plane" if c < -0.99 else "away from the plane" if c > 0.99 else
               f"at {np.degrees(np.arccos(np.clip(-c, -1, 1))):.1f} deg from the plane's "
               f"inward normal")
        lines.append(f"tool {axis} axis {_rounded(a)}: {how}")
    return "\n".join(lines)


def _rounded(v: np.ndarray, digits: int = 4) -> list[float]:
    """``v`` rounded for printing, a negative zero (the sign of a round-off, which differs
    between machines) printed as 0.0."""
    return (np.round(v, digits) + 0.0).tolist()


def plot_start(scene: StartScene, path: str | Path | None = None):
    """A 3-D picture of :func:`start_scene`, saved as PNG if ``path``; returns the figure.

    The tool axes are lines with the ``gid`` ``tool-x``, ``tool-y``, ``tool-z``; the
    skeleton's is ``skeleton``, the path's ``path``.
    """
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    sk = scene.skeleton
    ax.plot(*sk.T, "o-", color="0.3", lw=3, ms=5, gid="skeleton", label="links (frame origins)")
    ax.plot(*sk[0], "ks", ms=8)
    tip = sk[-1]
    for i, (axis, color) in enumerate(zip("xyz", AXIS_COLORS, strict=True)):
        end = tip + scene.axis_length * scene.tool_axes[:, i]
        ax.plot(*np.array([tip, end]).T, "-", color=color, lw=2.5, gid=f"tool-{axis}",
                label=f"tool {axis}")
        ax.text(*end, axis, color=color, fontsize=11, fontweight="bold")
    ax.add_collection3d(Poly3DCollection([scene.plane], alpha=0.25, facecolor="tab:orange",
                                         edgecolor="tab:orange"))
    ax.plot(*scene.path.T, "k--", lw=1.5, gid="path", label="reference path")
    ax.plot(*scene.path[0], "k.", ms=8)
    pts = np.vstack([sk, scene.plane, scene.path, tip + scene.axis_length * scene.tool_axes.T])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, span = (lo + hi) / 2, max(float(np.max(hi - lo)), 1e-3) / 2
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(mid[2] - span, mid[2] + span)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{scene.name}: {scene.robot} at the start\n"
                 f"q0 = {np.round(scene.q0, 3).tolist()} rad", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    if path is not None:
        fig.savefig(path, dpi=110, format="png")
        plt.close(fig)
    return fig
