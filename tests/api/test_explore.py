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
from forcectrl.explore import Explorer, _series, controls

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
