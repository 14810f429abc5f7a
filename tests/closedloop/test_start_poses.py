"""Start poses (issue 20, item 4): seed-less scenarios find in-limit starts, ``forcectrl
pose`` prints the solutions and the tool frame."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from forcectrl import load_model
from forcectrl.cli.commands import main as forcectrl_main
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
    from forcectrl.closedloop.scenario import task_motion

    found = find_poses(m, sc.start_point, sc.start_rpy,
                       motion=task_motion(sc.motion, sc.environment))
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


# ------------------------------------------------------------------ issue 31: wrap, rank, turn

def _limited(m, lower, upper):
    """The same arm with other position limits (the manifest's chain, nothing compiled)."""
    import copy
    import dataclasses

    manifest = copy.deepcopy(m.manifest)
    for j, lo, hi in zip(manifest["chain"]["joints"], lower, upper, strict=True):
        j["limits"] = {"lower": float(lo), "upper": float(hi), "velocity": 3.0, "effort": 100}
    return dataclasses.replace(m, manifest=manifest)


def test_angles_are_reported_inside_the_limits_by_whole_turns():
    """A solution 2 pi outside a joint's limits is the same pose inside them: reported
    there, judged there, and ranked by its margin."""
    from forcectrl.closedloop.pose import wrap_angles

    m = load_model("ur5", backend="serialized")
    q = np.array([0.3, -1.0, 1.2, -5.64, 1.5708, 7.0])
    w = wrap_angles(m, q)
    assert w[3] == pytest.approx(-5.64 + 2 * np.pi) and w[5] == pytest.approx(7.0 - 2 * np.pi)
    assert np.abs(m.fk(w) - m.fk(q)).max() < 1e-12
    assert np.abs(m.R(w) - m.R(q)).max() < 1e-12
    narrow = _limited(m, [-np.pi] * 6, [np.pi] * 6)
    for f in find_poses(narrow, [0.4, 0.1, 0.3], [np.pi, 0, 0]):
        assert np.all(np.abs(f.q) <= np.pi) and f.within_limits
    found = find_poses(m, [0.4, 0.1, 0.3], [np.pi, 0, 0])
    # the clear ones first (no link below the URDF arm's base plane), each set by margin
    for clear in (True, False):
        margins = [round(f.margin, 9) for f in found if f.within_limits and f.clear is clear]
        assert margins == sorted(margins, reverse=True)
    assert [f.clear for f in found] == sorted((f.clear for f in found), reverse=True)


def test_pose_finds_the_pi_turn_when_only_it_is_inside_the_limits(capsys, monkeypatch):
    """A UR5 whose limits admit one branch, with the last joint half a turn away: the
    asked tool frame has no solution inside the limits, the same approach axis turned by
    pi about the tool's z has one; ``forcectrl pose`` says so and gives its rpy and seed."""
    from forcectrl.closedloop.pose import matrix_rpy, turned_poses

    m = load_model("ur5", backend="serialized")
    q_star = np.array([-0.0229, -1.2911, 1.5895, 1.2723, 1.5708, 1.5479])
    point, rpy = m.fk(q_star), matrix_rpy(m.R(q_star))
    inside = q_star.copy()
    inside[5] -= np.pi  # the branch's last joint half a turn away: only the turn reaches it
    arm = _limited(m, inside - 0.3, inside + 0.3)
    assert not any(f.within_limits for f in find_poses(arm, point, rpy))
    angle, turned, found = turned_poses(arm, point, rpy)
    assert angle == pytest.approx(np.pi) and found[0].within_limits
    assert np.abs(np.array(found[0].q) - inside).max() < 1e-6
    R = rpy_matrix(turned)
    assert np.abs(R[:, 2] - m.R(q_star)[:, 2]).max() < 1e-9  # the approach axis kept
    monkeypatch.setattr("forcectrl.cli.verbs.load_model", lambda name: arm)
    assert forcectrl_main(["pose", "ur5", "--point", *map(str, point), "--rpy",
                           *map(str, rpy)]) == 0
    out = capsys.readouterr().out
    assert "0 inside the limits" in out and "turned by pi about its own z axis" in out
    assert "start.rpy for a scenario: [" in out
    seed = [float(x) for x in out.split("start.seed for a scenario: [")[1].split("]")[0]
            .split(",")]
    assert np.abs(np.array(seed) - inside).max() < 1e-5


def test_pose_says_how_many_it_found_and_prints(capsys):
    assert forcectrl_main(["pose", "ur5", "--point", "0.4", "0.1", "0.3", "--rpy", "pi", "0",
                           "0", "--max", "3"]) == 0
    out = capsys.readouterr().out
    header = out.splitlines()[0]
    assert "8 joint solutions" in header and "8 inside the limits" in header
    assert "the best 3 below (--max N for more)" in header
    rows = [line for line in out.splitlines() if line.strip()[:2].strip().isdigit()]
    assert len(rows) == 3
