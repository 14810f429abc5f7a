"""The plant: section: model mismatch, payload, sensor noise, delays and saturation."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from forcectrl import ScenarioError, load_model, simulate
from forcectrl.analysis import payload_offset
from forcectrl.closedloop.scenario import parse_scenario, shipped_scenario_path
from forcectrl.model.loader import shipped_root
from forcectrl.sweeps import sweep

FREE = {"environment.rest_point": [0, 0, 0.0], "motion.displacement": [0, 0, 0],
        "duration": 3.0}


def test_neutral_plant_section_changes_nothing():
    """A plant section with neutral values (and the same model as a folder) runs the
    mismatch plant: equal to the plain run to 1e-11."""
    base = simulate("paper_adaptive", duration=4.0)
    same = simulate("paper_adaptive", duration=4.0, inertia_scale=1.0, friction_scale=1.0,
                    **{"plant.robot": str(shipped_root() / "smart3")})
    assert np.abs(same.q - base.q).max() < 1e-11
    assert np.abs(same.f - base.f).max() < 1e-9


def test_noise_is_reproducible_and_seeded():
    kw = {"force_noise_std": 0.3, "duration": 4.0, "contact_threshold": 3.0}
    a = simulate("paper_adaptive", **kw, **{"plant.seed": 7})
    b = simulate("paper_adaptive", **kw, **{"plant.seed": 7})
    c = simulate("paper_adaptive", **kw, **{"plant.seed": 8})
    assert np.array_equal(a.q, b.q) and np.array_equal(a.u, b.u)
    assert not np.array_equal(a.u, c.u)
    loop = simulate("paper_adaptive", engine="loop", **kw, **{"plant.seed": 7})
    assert np.abs(loop.q - a.q).max() < 1e-9  # one noise stream, however the run is cut


def test_payload_sag_is_the_predicted_one():
    """An unmodeled 2 kg payload: the tool sags by -(m/kP) J B^-1 J_c^T g in free space."""
    r = simulate("paper_adaptive", payload={"mass": 2.0, "com": [0.0, 0.0, 0.03]}, **FREE)
    e = (r.p_d - r.p)[-1]
    pred = payload_offset(load_model("smart3"), r.q[-1], 2.0, 2500.0, [0.0, 0.0, 0.03])
    assert e[2] > 0  # below the reference, along gravity
    assert np.abs(e - pred).max() <= 1e-6 * np.abs(pred).max()


def test_heavier_plant_sags_more():
    light = simulate("paper_adaptive", **FREE)
    heavy = simulate("paper_adaptive", inertia_scale=1.2, **FREE)
    assert abs((heavy.p_d - heavy.p)[-1, 2]) > 10 * abs((light.p_d - light.p)[-1, 2])


def test_torque_limit_saturates():
    r = simulate("paper_adaptive", torque_limit=[60.0, 60.0, 60.0], duration=4.0)
    assert np.abs(r.u).max() <= 60.0 and np.isclose(np.abs(r.u).max(), 60.0)


def test_large_delay_is_reported_as_diverged():
    df = sweep("paper_adaptive", {"position_delay": [0, 5, 40]}, progress=False,
               duration=3.0)
    assert list(df.status) == ["ok", "ok", "diverged"]
    assert "diverged at t =" in df.message[2]


@pytest.mark.parametrize(("key", "value", "words"), [
    ("plant.force_delay", -1, "whole number 0..1000"),
    ("plant.position_delay", 1.5, "whole number"),
    ("plant.force_delay", 5000, "0..1000"),
    ("plant.torque_limit", [1.0, 2.0], "list of 3 numbers"),
    ("plant.torque_limit", 0, "> 0"),
    ("plant.payload", {"com": [0, 0, 0]}, "mass"),
    ("plant.payload", {"mass": -1}, ">= 0"),
    ("plant.inertia_scale", 0, "> 0"),
    ("plant.force_noise_std", float("nan"), "finite"),
    ("plant.robot", "planar2r", "2 joints"),
    ("plant.colour", 1, "unknown"),
])
def test_bad_plant_fields_are_named(key, value, words):
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    section, field = key.split(".")
    doc.setdefault(section, {})[field] = value
    with pytest.raises(ScenarioError, match=rf"{key}|{section}") as err:
        parse_scenario(yaml.safe_dump(doc), "bad.yaml", "bad")
    assert words in str(err.value)


def test_payload_mass_is_bounded():
    from forcectrl.closedloop.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError, match=r"plant.payload.mass: 1e\+308 kg is beyond the "
                                            r"1e\+07 kg"):
        load_scenario("paper_adaptive", {"plant.payload.mass": 1e308})
