"""Joint limits count (issue 20, item 3): a run that leaves one warns and records it,
``plant.torque_limit: model`` saturates at the efforts, and ``export-c`` takes its default
``u_max`` from them."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import yaml

from forcectrl import load_model, simulate
from forcectrl.closedloop.scenario import ScenarioError, load_scenario
from forcectrl.export import default_bounds
from forcectrl.simulate import RunWarning
from modelgen.spec import SpecError, parse_spec, shipped_spec_path
from tests.helpers import smart3_variant

# the unlimited run peaks at |u| = 12.5, 200, 38.5 N m: j2's effort binds, j2's velocity is
# slower than the motion needs
LIMITS = [{"lower": -3.0, "upper": 3.0, "velocity": 5.0, "effort": 100.0},
          {"velocity": 0.01, "effort": 150.0},
          {"upper": 0.5, "effort": 80.0}]
EFFORTS = [100.0, 150.0, 80.0]


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    """smart3 with limits in its DH spec, generated, and a short scenario on it."""
    def edit(doc):
        for j, lim in zip(doc["joints"], LIMITS, strict=True):
            j["limits"] = lim

    return smart3_variant(tmp_path_factory.mktemp("limits"), "smart3_limits", edit, 4.0)


def test_dh_limits_reach_the_model(limited):
    m = load_model(load_scenario(limited).robot, backend="serialized")
    assert m.joint_limits == {f"j{i + 1}": lim for i, lim in enumerate(LIMITS)}


def test_a_run_that_leaves_a_limit_warns_and_records_it(limited):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        r = simulate(limited)
    ev = {(e["joint"], e["kind"]): e for e in r.metrics["limits"]}
    assert ("j2", "velocity") in ev
    e = ev[("j2", "velocity")]
    k = int(np.argmax(np.abs(r.qd[:, 1]) > 0.01))  # the first sample past the limit
    assert e["t"] == r.t[k] and e["value"] == r.qd[k, 1] and e["limit"] == 0.01
    assert abs(e["worst"]) == np.abs(r.qd[:, 1]).max()
    assert ("j1", "position") not in ev  # never left [-3, 3]
    text = [str(w.message) for w in got if issubclass(w.category, RunWarning)]
    assert any("joint j2 left its velocity limit at t = " in t for t in text), text


def test_torque_limit_model_saturates_at_the_efforts(limited):
    free = simulate(limited)
    sat = simulate(limited, **{"plant.torque_limit": "model"})
    listed = simulate(limited, **{"plant.torque_limit": EFFORTS})
    assert np.abs(free.u[:, 1]).max() > EFFORTS[1]  # the run asks more than j2 can give
    assert [e["joint"] for e in free.metrics["limits"] if e["kind"] == "effort"] == ["j2"]
    assert np.all(np.abs(sat.u).max(axis=0) <= EFFORTS)
    assert np.abs(sat.u[:, 1]).max() == EFFORTS[1]
    assert np.array_equal(sat.u, listed.u)
    assert not [e for e in sat.metrics["limits"] if e["kind"] == "effort"]


def test_torque_limit_model_needs_every_effort():
    with pytest.raises(ScenarioError, match=r"plant.torque_limit: 'model' needs an effort "
                                            r"limit for every joint of smart3; j1, j2, j3 have"):
        load_scenario("paper_adaptive", {"plant.torque_limit": "model"})


def test_export_u_max_defaults_to_the_largest_effort(limited):
    assert default_bounds(load_scenario(limited))[0] == 150.0
    assert default_bounds(load_scenario("paper_adaptive"))[0] == 1e5
    assert default_bounds(load_scenario("ur5_adaptive"))[0] == 150.0  # the UR5's <limit>


@pytest.mark.parametrize("lim, field", [
    ({"lower": 1.0, "upper": 0.0}, "joints[0].limits.lower: must be <= upper"),
    ({"velocity": 0}, "joints[0].limits.velocity: must be > 0"),
    ({"effort": -1}, "joints[0].limits.effort: must be > 0"),
    ({"upper": 1e9}, "joints[0].limits.upper: 1e+09 rad is beyond"),
    ({"speed": 1}, "joints[0].limits.speed: unknown key"),
])
def test_bad_dh_limits_are_refused(lim, field):
    doc = yaml.safe_load(shipped_spec_path("smart3").read_text())
    doc["joints"][0]["limits"] = lim
    with pytest.raises(SpecError, match=field.replace("[", r"\[").replace("]", r"\]")
                       .replace("+", r"\+")):
        parse_spec(yaml.safe_dump(doc))
