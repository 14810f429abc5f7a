"""The explorer without a browser (issue 40): controls generated from each shipped scenario,
a change re-runs and redraws what simulate() gives, a bad value keeps the last result, Save
writes a scenario the CLI runs to the same metrics, and the verb's safety checks."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

import forcectrl
from forcectrl.cli.commands import main
from forcectrl.closedloop.scenario import SCENARIOS_DIR
from forcectrl.explore import ABSENT, TILTS, ExploreError, Explorer, _series, controls, tilted

SHIPPED = sorted(p.stem for p in SCENARIOS_DIR.glob("*.yaml"))


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _changed(c):
    """A value one step away from ``c``'s (within its slider)."""
    return c.value + c.step if c.value + c.step <= c.end else c.value - c.step


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_loads_and_one_value_can_be_changed(name):
    e = Explorer(name)
    paths = {c.path: c for c in e.controls}
    assert "environment.stiffness" in paths and "controller.kP" in paths
    c = paths["environment.stiffness"]
    assert e.set(c.path, _changed(c))
    want = _series(forcectrl.simulate(name, **{c.path: _changed(c)}))
    for source, data in want.items():
        for key, values in data.items():
            np.testing.assert_array_equal(np.asarray(e.sources[source].data[key]), values)


def test_the_controls_come_from_the_document():
    """Every number of the scenario's document has a control (not a hand list), the
    choices their names, the units their schema's."""
    sc = forcectrl.load_scenario("panda_adaptive")
    got = {c.path: c for c in controls(sc)}

    def numbers(node, path=""):
        if isinstance(node, dict):
            for k, v in node.items():
                yield from numbers(v, f"{path}.{k}" if path else k)
        elif isinstance(node, int | float) and not isinstance(node, bool):
            yield path
    assert set(numbers(sc.document)) <= set(got)
    assert got["controller.law"].choices == ("known_stiffness", "adaptive", "regulation") or \
        "adaptive" in got["controller.law"].choices
    assert got["environment.stiffness"].unit == "N/m"
    # the sliders keep within the validation's own bounds: > 0 from one step up, and a
    # stiffness at the slider's low end is one the validation takes
    for path in ("environment.stiffness", "controller.kP", "simulation.Ts",
                 "force.contact_threshold"):
        assert got[path].start == got[path].step > 0, path
    ok = sc.with_overrides(**{"environment.stiffness": got["environment.stiffness"].start})
    assert ok.environment.stiffness == 100.0


def test_an_invalid_value_shows_the_validations_message_and_keeps_the_result():
    e = Explorer("paper_adaptive")
    before = np.asarray(e.sources["force_source"].data["f_n"]).copy()
    assert not e.set("environment.stiffness", -5)
    msg = e.messages["environment.stiffness"]
    assert msg.visible and "environment.stiffness" in msg.object and "> 0" in msg.object
    np.testing.assert_array_equal(e.sources["force_source"].data["f_n"], before)
    assert e.set("environment.stiffness", 6000) and not msg.visible


def test_a_diverging_run_shows_its_message():
    e = Explorer("paper_adaptive")
    assert not e.set("controller.kP", 1e9)
    assert "The run stopped" in e.status.object and "diverged" in e.status.object


def test_save_writes_a_scenario_the_cli_runs_to_the_same_metrics(tmp_path, capsys):
    target = tmp_path / "mine.yaml"
    e = Explorer("paper_adaptive", save=target)
    assert e.set("environment.stiffness", 5100) and e.set("controller.kP", 2600.0)
    e.save()
    doc = yaml.safe_load(target.read_text())
    assert doc["environment"]["stiffness"] == 5100 and doc["controller"]["kP"] == 2600.0
    assert "--set environment.stiffness=5100 --set controller.kP=2600.0" in e.command.object
    assert main(["simulate", str(target), "--out", str(tmp_path / "run"), "--quiet",
                 "--no-figure"]) == 0
    ran = json.loads((tmp_path / "run" / "metrics.json").read_text())
    for key, value in e.result.metrics.items():
        if isinstance(value, float) and np.isfinite(value):
            assert ran[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key


def test_the_verb_refuses_a_remote_host_and_a_bad_save(tmp_path, capsys):
    assert main(["explore", "paper_adaptive", "--host", "0.0.0.0", "--no-browser"]) == 2
    assert "--allow-remote" in capsys.readouterr().err
    assert main(["explore", "paper_adaptive", "--save", str(tmp_path / "x.txt"),
                 "--no-browser"]) == 2
    assert "ending in .yaml" in capsys.readouterr().err
    mine = tmp_path / "mine.yaml"
    mine.write_text("someone's\n")
    assert main(["explore", "paper_adaptive", "--save", str(mine), "--no-browser"]) == 2
    assert "exists" in capsys.readouterr().err and mine.read_text() == "someone's\n"
    scen = Path(forcectrl.closedloop.scenario.scenario_file("paper_adaptive"))
    assert main(["explore", str(scen), "--save", str(scen), "--force", "--no-browser"]) == 2
    assert "the scenario being explored" in capsys.readouterr().err


def test_without_the_extra_the_verb_says_how_to_install_it(monkeypatch, capsys):
    import builtins

    real = builtins.__import__

    def no_panel(name, *a, **kw):
        if name == "panel" or name.startswith("panel."):
            raise ImportError("No module named 'panel'")
        return real(name, *a, **kw)
    monkeypatch.setattr(builtins, "__import__", no_panel)
    assert main(["explore", "paper_adaptive", "--no-browser"]) == 2
    assert "pip install 'forcectrl[explore]'" in capsys.readouterr().err


def _drawn(e):
    return {s: {k: np.asarray(v) for k, v in src.data.items()} for s, src in e.sources.items()}


def _equal_to_simulate(e, name, overrides):
    want = _series(forcectrl.simulate(name, **overrides))
    got = _drawn(e)
    for source, data in want.items():
        for key, values in data.items():
            np.testing.assert_array_equal(got[source][key], values, err_msg=f"{source}.{key}")


def test_the_planes_tilt_a_vectors_entry_and_absent_sections_have_controls():
    """The plane tilts about x and y (the document's normal turned, as simulate() with
    that normal gives), a vector's entry moves alone, and friction, a payload, noise and
    delays the scenario lacks are offered: set, they add their field; set back to their
    neutral value, the override is dropped."""
    e = Explorer("paper_adaptive")
    paths = {c.path: c for c in e.controls}
    for p in ("environment.rest_point[2]", "start.point[0]", "force.peak[2]",
              *TILTS, *ABSENT):
        assert p in paths, p
    assert all(paths[p].absent for p in ABSENT) and not paths["start.point[0]"].absent
    assert e.set(TILTS[0], 10.0) and e.set(TILTS[1], -5.0)
    normal = tilted([0, 0, 1], 10.0, -5.0)
    assert e.overrides == {"environment.normal": normal}
    assert abs(np.degrees(np.arccos(normal[2])) - np.degrees(np.arccos(
        np.cos(np.radians(10)) * np.cos(np.radians(5))))) < 1e-9
    _equal_to_simulate(e, "paper_adaptive", {"environment.normal": normal})
    assert e.set("environment.rest_point[2]", 0.735)
    assert e.overrides["environment.rest_point"] == [0, 0, 0.735]
    assert e.set("environment.friction.coefficient", 0.3) and e.set("plant.force_delay", 2)
    assert e.result.scenario.environment.friction.coefficient == 0.3
    assert e.result.scenario.plant.force_delay == 2
    assert e.set("environment.friction.coefficient", 0.0)
    assert "environment.friction.coefficient" not in e.overrides
    assert e.result.scenario.environment.friction is None
    assert not e.set(TILTS[0], "steep") and "degrees" in e.messages[TILTS[0]].object


def test_pin_keeps_a_run_as_an_overlay():
    e = Explorer("paper_adaptive")
    first = _drawn(e)
    e.pin()
    assert e.set("environment.stiffness", 8000)
    for source, data in first.items():
        for key, values in data.items():
            np.testing.assert_array_equal(np.asarray(e.pins[source].data[key]), values)
    assert not np.array_equal(np.asarray(e.sources["force_source"].data["f_n"]),
                              first["force_source"]["f_n"])
    e.unpin()
    assert all(len(v) == 0 for src in e.pins.values() for v in src.data.values())


def test_a_sweep_draws_its_metric_and_a_click_loads_its_run():
    """A sweep of the current settings (the plane's stiffness) draws a point per run with
    the table's metric; a second field gives a map; loading a run shows simulate()'s."""
    e = Explorer("paper_adaptive")
    assert e.set("controller.kP", 2600.0)
    table = e.sweep({"environment.stiffness": "4000:8000:3"})
    assert list(table["environment.stiffness"]) == [4000.0, 6000.0, 8000.0]
    assert list(table.status) == ["ok"] * 3
    src = e.sweep_source.data
    np.testing.assert_array_equal(src["x"], [4000.0, 6000.0, 8000.0])
    np.testing.assert_array_equal(src["y"], table["force_rms_error"].to_numpy(float))
    one = forcectrl.simulate("paper_adaptive", **{"controller.kP": 2600.0,
                                                  "environment.stiffness": 6000.0})
    assert table["force_rms_error"][1] == pytest.approx(one.metrics["force_rms_error"],
                                                        rel=1e-12)
    assert e.sweep_progress.value == e.sweep_progress.max == 3
    e.sweep_source.selected.indices = [1]  # a click on the second point
    assert e.overrides == {"controller.kP": 2600.0, "environment.stiffness": 6000.0}
    _equal_to_simulate(e, "paper_adaptive", e.overrides)
    two = e.sweep({"environment.stiffness": [5000, 7000], "controller.gamma": "2e-5:4e-5:2"},
                  "theta_final")
    assert len(two) == 4 and len(e.sweep_source.data["x"]) == 4
    np.testing.assert_array_equal(e.sweep_source.data["y"], two["controller.gamma"])
    for bad in ({}, {"start.point[2]": "0.7:0.8:3"}, {"environment.stiffness": "1:2"}):
        with pytest.raises(ExploreError):
            e.sweep(bad)


def test_the_arm_moves_at_the_time_scrubber():
    """The 3-D view at time t draws the plant arm's link frames at q(t), projected along
    the view; the trace is the tool's path up to t."""
    e = Explorer("paper_adaptive")
    r = e.result
    e.scene_azimuth.value, e.scene_elevation.value = 0.0, 0.0  # from +x: y and z
    e.show_time(2.0)
    i = int(np.searchsorted(r.t, 2.0 - 1e-12))
    frames = np.asarray(r.scenario.arm.frames(r.q[i]))
    np.testing.assert_allclose(e.scene_sources["arm"].data["x"], frames[:, 1], atol=1e-15)
    np.testing.assert_allclose(e.scene_sources["arm"].data["y"], frames[:, 2], atol=1e-15)
    trace = e.scene_sources["trace"].data
    assert trace["x"][-1] == pytest.approx(r.p[i, 1], abs=1e-15) or len(trace["x"]) < i + 1
    assert "t = 2.000 s" in e.scene_figure.title.text
    e.scene_time.value = 5.0  # the scrubber redraws
    assert "t = 5.000 s" in e.scene_figure.title.text


def test_adapted_dynamics_have_their_panels():
    """With controller.dynamics, the adapted parameters and the Lyapunov function are
    drawn as forcectrl.closedloop.adaptation computes them."""
    from forcectrl.closedloop.adaptation import lyapunov, true_parameters

    dyn = {"law": "logdet", "gamma": 1, "lambda": 50, "kd": 50}
    sc = forcectrl.load_scenario("paper_adaptive", {"controller.dynamics": dyn,
                                                    "plant.payload.mass": 0.3,
                                                    "duration": 3.0})
    e = Explorer(sc)
    r = e.result
    theta = true_parameters(r.scenario)
    lyap = lyapunov(r.scenario, r.t, r.q, r.s_dyn, r.theta_dyn, theta)
    np.testing.assert_array_equal(e.sources["lyapunov_source"].data["V"], lyap["V"])
    th = np.asarray(r.theta_dyn)
    np.testing.assert_allclose(e.sources["params_source"].data["drift"],
                               np.linalg.norm(th - th[0], axis=1) / np.linalg.norm(th[0]))
    assert e.sources["params_source"].data["error"][0] > 0  # the payload: a model error


class _Doc:
    """A served page's document: the callbacks put on its next tick, run on request."""

    def __init__(self):
        self.ticks = []

    def add_next_tick_callback(self, fn):
        self.ticks.append(fn)

    def tick(self):
        ticks, self.ticks = self.ticks, []
        for fn in ticks:
            fn()


def test_served_a_newer_change_supersedes_a_run_in_flight(monkeypatch):
    """Served, a change runs in a worker thread: a second change while the first runs
    stops the first at its next chunk, and only the second is drawn (simulate()'s)."""
    import importlib
    import threading

    app = importlib.import_module("forcectrl.explore.app")

    e = Explorer("paper_adaptive", background=True)
    doc = _Doc()
    monkeypatch.setattr(e, "_doc", lambda: doc)
    monkeypatch.setattr(e, "_in_background", lambda sc: True)  # a long run, as it were
    gate, real = threading.Event(), app.run_scenario

    def held(sc, **kw):  # the first run waits until the second change came
        if sc.environment.stiffness == 6000:
            gate.wait(30)
        return real(sc, **kw)
    monkeypatch.setattr(app, "run_scenario", held)
    assert e.set("environment.stiffness", 6000) and e.set("environment.stiffness", 7000)
    gate.set()
    for t in e.threads:
        t.join(60)
    doc.tick()
    assert e.superseded == 1 and e.overrides == {"environment.stiffness": 7000}
    _equal_to_simulate(e, "paper_adaptive", {"environment.stiffness": 7000})
    assert e.set("controller.kP", 1e9)  # diverges in its thread: the last good settings
    for t in e.threads:
        t.join(60)
    doc.tick()
    assert "The run stopped" in e.status.object
    assert e.overrides == {"environment.stiffness": 7000}


def test_served_a_new_structure_says_it_compiles(monkeypatch):
    """A change whose compiled run is not in the process (a new structure) runs in a
    thread and says on the page that it compiles; its result then replaces the message.
    A short run of a compiled structure goes in the page's callback."""
    import importlib

    runs = importlib.import_module("forcectrl.closedloop.runs")
    simulate_mod = importlib.import_module("forcectrl.simulate")
    e = Explorer("paper_adaptive", background=True)
    doc = _Doc()
    monkeypatch.setattr(e, "_doc", lambda: doc)
    real = simulate_mod.compiled_run

    def building(model, sc):  # as a cache miss does: the build is announced first
        tell = runs._ON_BUILD.get()
        assert tell is not None, "the explorer's run announces no build"
        tell()
        return real(model, sc)
    monkeypatch.setattr(simulate_mod, "compiled_run", building)
    said = []
    real_say = e._say
    monkeypatch.setattr(e, "_say", lambda gen, text: said.append(text) or real_say(gen, text))
    assert not e._in_background(e.base.with_overrides(**{"environment.stiffness": 6000}))
    fresh = e.base.with_overrides(**{"simulation.Ts": 0.002, "force.teeth": 3})
    assert e._in_background(fresh)  # no run of this structure compiled yet
    assert e.set("simulation.Ts", 0.002)
    for t in e.threads:
        t.join(120)
    doc.tick()
    assert any(text.startswith("compiling the closed loop") for text in said), said
    assert e.result.scenario.Ts == 0.002 and e.status.object.startswith("ran in")


def test_joints_torques_and_the_normal_estimate_are_drawn_against_their_bounds():
    """The joints beside their URDF limits and stops, the torques beside their effort
    limits, the normal estimate beside the plane's normal (spans, hidden where absent)."""
    e = Explorer("ur5_adaptive")
    r = e.result
    arm = r.scenario.arm
    lim = arm.joint_limits[arm.joint_names[1]]
    shown = [s.location for s in e.spans["joints_source"] if s.visible]
    assert lim["lower"] in shown and lim["upper"] in shown
    efforts = [s.location for s in e.spans["torques_source"] if s.visible]
    assert lim["effort"] in efforts and -lim["effort"] in efforts
    np.testing.assert_array_equal(e.sources["torques_source"].data["u2"], r.u[:, 1])
    assert [s.location for s in e.spans["normal_source"]] == list(
        map(float, r.scenario.environment.normal))
    paper = Explorer("paper_adaptive")  # a DH arm: no limits, so no lines
    assert not any(s.visible for s in paper.spans["joints_source"])
    assert paper.set("controller.force_axes", "estimated")
    np.testing.assert_array_equal(paper.sources["normal_source"].data["n3"],
                                  paper.result.n_hat[:, 2])
