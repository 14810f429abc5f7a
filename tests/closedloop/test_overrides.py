"""Overrides as a user reads the YAML: any dotted path to a leaf, applied to the document
before it is validated, for --set, --vary and Python alike (issue 20, item 5)."""

from __future__ import annotations

import pytest
import yaml

from forcectrl import simulate
from forcectrl.cli.commands import main as forcectrl_main
from forcectrl.closedloop.scenario import ScenarioError, load_scenario, shipped_scenario_path
from forcectrl.sweeps import sweep


def test_nested_payload_mass_from_python_cli_and_mapping_agree(tmp_path, capsys):
    by_path = simulate("paper_adaptive", duration=4.0, **{"plant.payload.mass": 2.0})
    by_map = simulate("paper_adaptive", duration=4.0, payload={"mass": 2.0})
    plain = simulate("paper_adaptive", duration=4.0)
    assert by_path.metrics == by_map.metrics
    assert by_path.metrics["force_rms_error"] != plain.metrics["force_rms_error"]
    out = tmp_path / "o"
    assert forcectrl_main(["simulate", "paper_adaptive", "--set", "plant.payload.mass=2",
                           "--set", "duration=4", "--out", str(out), "--no-figure"]) == 0
    import json

    got = json.loads((out / "metrics.json").read_text())
    assert got["force_rms_error"] == pytest.approx(by_path.metrics["force_rms_error"],
                                                   rel=1e-12)


def test_sweep_over_a_nested_field_has_a_flat_column(tmp_path):
    df = sweep("paper_adaptive", {"plant.payload.mass": [0.0, 2.5, 5.0]}, duration=4.0,
               progress=False)
    assert list(df.columns[:1]) == ["plant.payload.mass"]
    assert df["plant.payload.mass"].tolist() == [0.0, 2.5, 5.0]
    for m, rms in zip(df["plant.payload.mass"], df["force_rms_error"], strict=True):
        one = simulate("paper_adaptive", duration=4.0, **{"plant.payload.mass": m})
        assert rms == pytest.approx(one.metrics["force_rms_error"], rel=1e-12)  # lanes
    out = tmp_path / "s"
    assert forcectrl_main(["sweep", "paper_adaptive", "--vary", "plant.payload.mass=0:5:3",
                           "--set", "duration=4", "--out", str(out), "--quiet"]) == 0
    import pandas as pd

    assert pd.read_parquet(out / "results.parquet")["plant.payload.mass"].tolist() == [
        0.0, 2.5, 5.0]


def test_an_override_may_add_a_required_field(tmp_path, capsys):
    doc = yaml.safe_load(shipped_scenario_path("panda_adaptive").read_text())
    del doc["controller"]["kN"]
    path = tmp_path / "nokn.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError, match="controller.kN: required"):
        load_scenario(path)
    assert load_scenario(path, {"kN": 20}).gains.kN == 20
    assert simulate(path, kN=20, duration=0.05).metrics["contact"] is False
    assert forcectrl_main(["simulate", str(path), "--set", "kN=20", "--set", "duration=0.05",
                           "--out", str(tmp_path / "o"), "--no-figure"]) == 0


@pytest.mark.parametrize("key, needle", [
    ("plant.payload.bogus", "unknown override"),
    ("environment.stiffness.x", "unknown override"),
    ("plant", "unknown override"),
    ("a.b.c.d", "unknown override"),
])
def test_unknown_paths_are_refused_naming_them(key, needle):
    with pytest.raises(ScenarioError, match=needle) as err:
        load_scenario("paper_adaptive", {key: 1})
    assert key in str(err.value) and "plant.payload.mass" in str(err.value)


def test_a_path_through_a_value_that_is_not_a_mapping(tmp_path):
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["plant"] = {"payload": 5}
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError, match=r"plant.payload: is 5, not a mapping"):
        load_scenario(path, {"plant.payload.mass": 1.0})
