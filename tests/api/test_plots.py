"""Figures of a tilted plane show the normal force and the path in the plane's own frame."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from forcectrl import simulate
from forcectrl.plots import plane_frame, plot_result

N = np.array([0.0, -0.6, 0.8])


def test_tilted_plane_figure_uses_the_plane_frame(tmp_path):
    r = simulate("paper_adaptive", normal=N.tolist(), rest_point=[0.8, 0.0, 0.74],
                 peak=(-40 * N).tolist())
    assert r.metrics["contact"] and r.metrics["force_rms_error"] < 40
    np.testing.assert_allclose(np.cross(r.f, N), 0, atol=1e-9)  # the force is along n
    fig = plot_result(r)
    ax_path, ax_f, _ = fig.axes
    desired, actual = ax_f.lines[:2]
    np.testing.assert_allclose(actual.get_ydata(), r.f @ N, rtol=1e-12)
    np.testing.assert_allclose(desired.get_ydata(), r.f_d @ N, rtol=1e-12)
    assert np.abs(r.f @ N).max() > 30 and "normal force" in ax_f.get_ylabel()
    t, n = plane_frame(N, np.array(r.scenario.motion.displacement))
    assert abs(t @ n) < 1e-12 and abs(np.linalg.norm(t) - 1) < 1e-12
    path = ax_path.lines[1]
    rel = r.p - np.array([0.8, 0.0, 0.74])
    np.testing.assert_allclose(path.get_xdata(), rel @ t, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(path.get_ydata(), rel @ n, rtol=1e-12, atol=1e-15)
    plane = ax_path.lines[2]
    assert list(plane.get_ydata()) == [0, 0]
    fig.savefig(tmp_path / "tilted.png")
    plt.close(fig)
    assert (tmp_path / "tilted.png").stat().st_size > 10000
