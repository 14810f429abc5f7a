"""Start poses (issue 20, item 4): seed-less scenarios find in-limit starts, ``forcectrl
pose`` prints the solutions and the tool frame."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from forcectrl import load_model
from forcectrl.cli.main import main as forcectrl_main
from forcectrl.closedloop.pose import best_pose, find_poses
from forcectrl.closedloop.scenario import load_scenario, shipped_scenario_path
from forcectrl.symbolic.orientation import rpy_matrix


def _seedless(tmp_path, name: str) -> str:
    doc = yaml.safe_load(shipped_scenario_path(name).read_text())
    del doc["start"]["seed"]
    path = tmp_path / f"{name}_noseed.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


@pytest.mark.parametrize("name", ["ur5_adaptive", "panda_adaptive", "paper_adaptive",
                                  "puma560_adaptive"])
def test_a_seedless_scenario_finds_an_in_limit_start(tmp_path, name):
    sc = load_scenario(_seedless(tmp_path, name))
    m = load_model(sc.robot, backend="serialized")
    q0 = np.array(sc.q0)
    assert np.abs(m.fk(q0) - np.array(sc.start_point)).max() < 1e-9
    if sc.start_rpy is not None:
        assert np.abs(m.R(q0) - rpy_matrix(sc.start_rpy)).max() < 1e-9
    for j, q in zip(m.joint_names, q0, strict=True):
        lim = m.joint_limits.get(j, {})
        assert lim.get("lower", -np.inf) <= q <= lim.get("upper", np.inf), (j, q)
    # the best of the solutions the search found
    found = find_poses(m, sc.start_point, sc.start_rpy)
    assert tuple(q0) == found[0].q and len(sc.ik_seed) == m.n


def test_seed_used_is_recorded_in_metrics(tmp_path):
    path = _seedless(tmp_path, "paper_adaptive")
    out = tmp_path / "o"
    assert forcectrl_main(["simulate", path, "--set", "duration=0.1", "--out", str(out),
                           "--no-figure"]) == 0
    start = json.loads((out / "metrics.json").read_text())["start"]
    sc = load_scenario(path)
    assert start == {"seed": list(sc.ik_seed), "q": list(sc.q0)}


def test_pose_prints_solutions_and_the_tool_frame(capsys):
    m = load_model("ur5", backend="serialized")
    point, rpy = [0.4, 0.1, 0.3], [np.pi, 0.0, 0.0]
    assert forcectrl_main(["pose", "ur5", "--point", *map(str, point), "--rpy",
                           *map(str, rpy)]) == 0
    out = capsys.readouterr().out
    assert "joint solution" in out and "tool frame of #1" in out
    best = best_pose(m, point, rpy)
    assert np.abs(np.array(best.R) - rpy_matrix(tuple(rpy))).max() < 1e-9
    z = np.array(best.R)[:, 2]
    assert f"z: [{', '.join(f'{v:7.4f}' for v in z)}]" in out  # pointing down: (0, 0, -1)
    assert z == pytest.approx([0, 0, -1], abs=1e-9)


def test_pose_of_an_unreachable_point_is_exit_2(capsys):
    assert forcectrl_main(["pose", "smart3", "--point", "5", "0", "0"]) == 2
    assert "no joint solution of smart3 reaches the point [5.0, 0.0, 0.0]" in (
        capsys.readouterr().err)


def test_pose_refuses_non_finite_input(capsys):
    assert forcectrl_main(["pose", "smart3", "--point", "nan", "0", "0"]) == 2
    assert "pose: --point: every value must be finite" in capsys.readouterr().err
