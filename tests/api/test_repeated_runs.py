"""A repeated run pays for nothing it already knows (issue 30): the scenario's YAML is
parsed once per content, a changed file is read anew, the model folder is checked once
per call, the plant's modes once per scenario, and ``forcectrl info`` compiles nothing.

References: the results of the same runs without the caches (equal bit for bit), and the
call counts of the functions that do the work."""

from __future__ import annotations

import importlib

import numpy as np
import yaml

from forcectrl import load_scenario, simulate
from forcectrl.cli.commands import main
from forcectrl.closedloop.scenario import shipped_scenario_path
from forcectrl.closedloop.stiffness import plant_modes

model_mod = importlib.import_module("forcectrl.model.loader")
scenario_mod = importlib.import_module("forcectrl.closedloop.scenario")


def test_a_call_checks_its_model_once(monkeypatch):
    calls = []
    real = model_mod._load_model
    monkeypatch.setattr(model_mod, "_load_model", lambda *a: calls.append(a) or real(*a))
    simulate("paper_adaptive", duration=3.0)
    assert len(calls) == 1  # before: six loads (scenario, stops, modes, run, limits, ...)
    simulate("paper_adaptive", duration=3.0)
    assert len(calls) == 2  # and again on the next call: an edited folder is seen


def test_the_plant_modes_are_computed_once_per_scenario(monkeypatch):
    stiffness = importlib.import_module("forcectrl.closedloop.stiffness")
    calls = []
    real = stiffness._plant_rates
    monkeypatch.setattr(stiffness, "_plant_rates", lambda sc: calls.append(sc) or real(sc))
    monkeypatch.setattr(scenario_mod, "_VALIDATED", {})  # a scenario validated afresh
    monkeypatch.setattr(stiffness, "_RATES", {})  # and its rates never computed
    sc = load_scenario("paper_adaptive")
    assert plant_modes(sc) is plant_modes(sc) and len(calls) == 1
    other = sc.with_overrides(stiffness=8000)  # another plane: its own modes
    assert plant_modes(other).contact_omega > plant_modes(sc).contact_omega
    assert len(calls) == 2
    # other gains (a repeated simulate(), a sweep of a gain): the same plant, its rates
    # remembered, and the same numbers as computed afresh
    gains = sc.with_overrides(gamma=2 * sc.gains.gamma, kP=1.1 * sc.gains.kP)
    assert plant_modes(gains) == plant_modes(sc) and len(calls) == 2
    assert gains.memo["plant_rates"] == real(gains)
    # the same scenario at other substeps (a run whose substeps are chosen): the rates
    # carried over, the step its own
    finer = stiffness.with_substeps(sc, 2 * sc.substeps)
    assert plant_modes(finer).step == plant_modes(sc).step / 2 and len(calls) == 2


def test_a_scenario_file_is_parsed_once_per_content(tmp_path, monkeypatch):
    parsed = []
    real = scenario_mod.load_yaml
    monkeypatch.setattr(scenario_mod, "load_yaml", lambda t: parsed.append(1) or real(t))
    scenario_mod._DOCUMENTS.clear()
    path = tmp_path / "s.yaml"
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    path.write_text(yaml.safe_dump(doc))
    a = load_scenario(path)
    b = load_scenario(path, {"gamma": 5e-5})
    assert len(parsed) == 1 and b.gains.gamma == 5e-5 and a.gains.gamma != 5e-5
    doc["controller"]["gamma"] = 7e-5  # the file changes: read anew
    path.write_text(yaml.safe_dump(doc))
    assert load_scenario(path).gains.gamma == 7e-5 and len(parsed) == 2
    # the cached document is never the one a run edits
    load_scenario(path, {"controller.kP": 2000.0})
    assert load_scenario(path).gains.kP == doc["controller"]["kP"]


def test_repeated_runs_give_the_same_numbers():
    first = simulate("paper_adaptive", gamma=5e-5, duration=4.0)
    again = simulate("paper_adaptive", gamma=5e-5, duration=4.0)
    assert np.array_equal(first.f, again.f) and first.metrics == again.metrics


def test_info_compiles_nothing(monkeypatch, capsys):
    def no(*a, **k):
        raise AssertionError("info compiled or loaded a model")

    monkeypatch.setattr(model_mod, "_load_model", no)
    assert main(["info", "panda"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("panda: 7 joints") and " ops " in out


def test_info_joints_against_pinocchio(monkeypatch, capsys):
    """``info --joints`` on the UR5 (compiling nothing): each joint's mass, centre of mass
    and limits are the URDF's as Pinocchio reads them, its axis at q = 0 is Pinocchio's
    joint axis in the world frame, and the tool frame is Pinocchio's ``tool0``."""
    import pinocchio as pin
    import pytest

    from forcectrl.model.describe import describe_joints, tool_frame_at_zero
    from forcectrl.model.loader import read_model_manifest
    from forcectrl.symbolic.orientation import rpy_matrix
    from tests.helpers import example_robot_data

    def no(*a, **k):
        raise AssertionError("info --joints compiled or loaded a model")

    monkeypatch.setattr(model_mod, "_load_model", no)
    assert main(["info", "ur5", "--joints"]) == 0
    out = capsys.readouterr().out
    assert "shoulder_pan_joint" in out and "tool frame at q = 0: p = [" in out
    pm = pin.buildModelFromUrdf(str(example_robot_data("ur_description/urdf/ur5_robot.urdf")))
    pd = pm.createData()
    q0 = pin.neutral(pm)
    pin.forwardKinematics(pm, pd, q0)
    pin.updateFramePlacements(pm, pd)
    folder, manifest = read_model_manifest("ur5")
    joints = describe_joints(folder, manifest)
    assert len(joints) == 6
    for j in joints:
        jid = pm.getJointId(j.name)
        inertia = pm.inertias[jid]
        assert j.mass == pytest.approx(inertia.mass, rel=1e-12)
        assert np.abs(np.array(j.com) - inertia.lever).max() < 1e-12, j.name
        J = pin.computeJointJacobian(pm, pd, q0, jid)  # LOCAL: the motion subspace
        w_axis = pd.oMi[jid].rotation @ J[3:, pm.joints[jid].idx_v]
        # the generator snaps the URDF's 1.57079632679 to pi/2 (off by 4.9e-12)
        assert np.abs(np.array(j.axis) - w_axis).max() < 1e-10, j.name
        assert j.limits["lower"] == pytest.approx(pm.lowerPositionLimit[jid - 1])
        assert j.limits["upper"] == pytest.approx(pm.upperPositionLimit[jid - 1])
        assert j.limits["effort"] == pytest.approx(pm.effortLimit[jid - 1])
    tool = tool_frame_at_zero(folder, manifest)
    frame = pd.oMf[pm.getFrameId("tool0")]
    assert np.abs(np.array(tool.p) - frame.translation).max() < 1e-10
    assert np.abs(rpy_matrix(tool.rpy) - frame.rotation).max() < 1e-10


def test_a_run_with_other_gains_analyzes_its_gains_once(monkeypatch):
    """simulate() says the plant's warnings before the run at the substeps its integration
    starts from, the ones the run's metrics list: one stability analysis per call, not one
    at the default substeps and another at the chosen ones (issue 39); a loop whose gains
    did not change is not solved again, and the warnings equal a fresh analysis's."""
    report = importlib.import_module("forcectrl.analysis.report")
    loops = importlib.import_module("forcectrl.analysis.loops")
    calls = []
    real = report.analyze
    monkeypatch.setattr(report, "analyze", lambda sc, **kw: calls.append(sc) or real(sc, **kw))
    gamma = load_scenario("paper_adaptive").gains.gamma
    simulate("paper_adaptive", duration=3.0, gamma=1.1 * gamma)
    assert len(calls) == 1
    r = simulate("paper_adaptive", duration=3.0, gamma=1.2 * gamma)
    assert len(calls) == 2
    cached = real(r.scenario, with_kyp=False)  # its unchanged loops remembered
    for fn in ("position_loop", "contact_loop", "filter_loop", "force_loop_known_stiffness",
               "orientation_loop", "null_space_loop"):  # solved afresh, as never before
        plain = getattr(loops, fn).__wrapped__
        for mod in (loops, report):
            if hasattr(mod, fn):
                monkeypatch.setattr(mod, fn, plain)
    again = real(r.scenario, with_kyp=False)
    assert [(lp.name, lp.z_poles, lp.poles) for lp in again.loops] == [
        (lp.name, lp.z_poles, lp.poles) for lp in cached.loops]
    assert cached.warnings == again.warnings
    assert r.metrics["warnings"][:len(again.warnings)] == again.warnings


def test_a_runs_chunks_reuse_their_memory_with_the_same_numbers():
    """A compiled run's chunks write into one set of buffers (issue 39: fresh work, state
    and log memory every chunk was 1.2 MB of new pages each time for the paper's arm): the
    chunk after the first reads its start from the buffers it then overwrites, and gives
    the numbers of fresh memory, bit for bit; buffers of another shape are refused."""
    import pytest

    from forcectrl.closedloop.runs import CHUNK, compiled_run
    from forcectrl.closedloop.sample import initial_closed_loop_state, run_params
    from forcectrl.closedloop.stiffness import resolve_substeps

    sc = resolve_substeps(load_scenario("paper_adaptive"))
    run = compiled_run(sc.model, sc)
    if not hasattr(run, "_f"):
        pytest.skip("no C compiler: the run is CasADi's virtual machine")
    P = np.asfortranarray(np.repeat(np.array(run_params(sc))[:, None], CHUNK, axis=1))
    s0 = initial_closed_loop_state(sc)
    S1, L1 = run(s0, P)
    S2, L2 = run(S1[-1], P)
    buffers = run.buffers()
    A, LA = run(s0, P, buffers=buffers)
    assert np.array_equal(A, S1) and np.array_equal(LA, L1)
    B, LB = run(A[-1], P, buffers=buffers)  # s0 a row of the memory being written
    assert np.array_equal(B, S2) and np.array_equal(LB, L2)
    with pytest.raises(ValueError, match="buffers"):
        run(s0, P, buffers=(buffers[0][:-1], buffers[1], buffers[2]))
