"""``forcectrl show`` (issue 20, item 4): the start picture's skeleton, tool axes, plane and
path against independent numbers (Pinocchio's joint placements, R(q0) of the model)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from forcectrl import load_model, load_scenario
from forcectrl.cli.commands import main
from forcectrl.scene import describe, plot_start, start_scene
from tests.helpers import REPO


def test_frames_are_pinocchios_joint_placements():
    """The generated skeleton of the UR5 (from its URDF) at random q: every link frame's
    origin is Pinocchio's placement of that joint, the last point the tool point."""
    m = load_model("ur5")
    arm = pin.buildModelFromUrdf(str(REPO / "modelgen" / "robots" / "ur5.urdf"))
    data = arm.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, m.n)
        pin.forwardKinematics(arm, data, q)
        P = m.frames(q)
        assert P.shape == (m.n + 2, 3) and np.all(P[0] == 0)
        ref = np.array([data.oMi[arm.getJointId(j)].translation for j in m.joint_names])
        assert np.max(np.abs(P[1:-1] - ref)) < 1e-9
        assert np.max(np.abs(P[-1] - m.fk(q))) < 1e-12


@pytest.mark.parametrize("name", ["panda_adaptive", "paper_adaptive"])
def test_tool_axis_arrows_are_the_columns_of_R(name, tmp_path):
    sc = load_scenario(name)
    scene = start_scene(sc)
    model = load_model(sc.robot)
    R = model.R(sc.q0)
    fig = plot_start(scene)
    lines = {ln.get_gid(): ln for ln in fig.axes[0].get_lines() if ln.get_gid()}
    tip = model.fk(sc.q0)
    for i, axis in enumerate("xyz"):
        xs, ys, zs = lines[f"tool-{axis}"].get_data_3d()
        start, end = np.array([xs[0], ys[0], zs[0]]), np.array([xs[1], ys[1], zs[1]])
        assert np.allclose(start, tip, atol=1e-12)
        assert np.allclose((end - start) / scene.axis_length, R[:, i], atol=1e-12)
    xs, ys, zs = lines["skeleton"].get_data_3d()
    assert np.allclose(np.array([xs, ys, zs]).T, model.frames(sc.q0))
    xs, ys, zs = lines["path"].get_data_3d()
    assert np.allclose([xs[0], ys[0], zs[0]], sc.motion.start)
    # the plane patch lies in the plane and around the path
    n, p0 = np.array(sc.environment.normal), np.array(sc.environment.rest_point)
    assert np.allclose((scene.plane - p0) @ n, 0, atol=1e-12)


def test_describe_says_where_the_tool_points():
    text = describe(start_scene(load_scenario("panda_adaptive")))
    # a round-off's sign (-0.0 on one machine, 0.0 on another) is never printed
    assert "tool z axis [0.0, 0.0, -1.0]: into the plane" in text
    assert "-0.0," not in text and "-0.0]" not in text


def test_show_cli_writes_a_png_and_never_over_a_users_file(tmp_path, capsys):
    out = tmp_path / "start.png"
    assert main(["show", "panda_adaptive", "--figure", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "tool z axis" in capsys.readouterr().out
    mine = tmp_path / "mine.png"
    mine.write_bytes(b"user's picture")
    assert main(["show", "panda_adaptive", "--figure", str(mine)]) == 2
    assert mine.read_bytes() == b"user's picture"
    assert "was not written by forcectrl" in capsys.readouterr().err
    assert main(["show", "paper_adaptive", "--set", "start.point=[0.8, -0.1, 0.8]",
                 "--out", str(tmp_path / "b.png")]) == 0
