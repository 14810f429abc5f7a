"""Bad specs: exit status 2, the field path in the message, output folder untouched."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from modelgen.cli import main
from modelgen.spec import load_spec, shipped_spec_path


def _base() -> dict:
    return yaml.safe_load(shipped_spec_path("smart3").read_text())


def _set(doc: dict, path: list, value) -> dict:
    doc = copy.deepcopy(doc)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_DELETE = object()

CASES = [
    # (id, path, value, field named in the message, words of the reason)
    ("unknown-top", ["colour"], "red", "colour", "unknown key"),
    ("unknown-joint", ["joints", 1, "stiffness"], 3.0, "joints[1].stiffness", "unknown key"),
    ("missing-top", ["gravity"], _DELETE, "gravity", "missing"),
    ("missing-joint", ["joints", 2, "mass"], _DELETE, "joints[2].mass", "missing"),
    ("bad-name", ["name"], "Smart-3", "name", "must match"),
    ("bad-convention", ["convention"], "craig", "convention", "standard"),
    ("bad-type", ["joints", 0, "type"], "spherical", "joints[0].type", "revolute"),
    ("short-gravity", ["gravity"], [0, -9.81], "gravity", "expected 3 numbers"),
    ("long-com", ["joints", 1, "com"], [0, 0, 0, 0], "joints[1].com", "expected 3 numbers"),
    ("short-inertia", ["joints", 2, "inertia"], [1, 1, 1], "joints[2].inertia", "expected 6"),
    ("nan", ["joints", 0, "a"], float("nan"), "joints[0].a", "finite"),
    ("inf", ["tool"], [0, 0, float("inf")], "tool[2]", "finite"),
    ("text-number", ["joints", 0, "d"], "tall", "joints[0].d", "expected a number"),
    ("bool-number", ["joints", 0, "mass"], True, "joints[0].mass", "expected a number"),
    ("bad-angle", ["joints", 1, "alpha"], "pi/", "joints[1].alpha", "invalid angle"),
    ("angle-call", ["joints", 1, "alpha"], "sin(pi)", "joints[1].alpha", "invalid angle"),
    ("negative-mass", ["joints", 1, "mass"], -1.0, "joints[1].mass", ">= 0"),
    ("negative-rotor", ["joints", 1, "rotor_inertia"], -0.1, "joints[1].rotor_inertia", ">= 0"),
    ("zero-coulomb-velocity", ["joints", 1, "coulomb_velocity"], 0, "joints[1].coulomb_velocity",
     "> 0"),
    ("not-psd", ["joints", 1, "inertia"], [1, 1, 1, 2, 0, 0], "joints[1].inertia",
     "not positive semi-definite"),
    ("triangle", ["joints", 0, "inertia"], [0, 0.35, 0, 0, 0, 0], "joints[0].inertia",
     "triangle inequality"),
    ("zero-joints", ["joints"], [], "joints", "at least one joint"),
    ("joints-not-list", ["joints"], {"a": 1}, "joints", "expected a list"),
    ("joint-not-mapping", ["joints", 0], [1, 2], "joints[0]", "expected a mapping"),
]


def _write(tmp_path: Path, doc) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize(("case", "path", "value", "field", "reason"), CASES,
                         ids=[c[0] for c in CASES])
def test_bad_spec_exit_2_field_and_untouched_output(case, path, value, field, reason,
                                                    tmp_path, capsys):
    spec = _write(tmp_path, _set(_base(), path, value))
    out = tmp_path / "out"
    out.mkdir()
    (out / "previous.txt").write_text("previous output")
    for verb in (["validate", str(spec)], ["generate", str(spec), "--out", str(out)]):
        assert main(verb) == 2
        err = capsys.readouterr().err
        assert str(spec) in err and f": {field}:" in err and reason in err, err
    assert sorted(p.name for p in out.iterdir()) == ["previous.txt"]
    assert (out / "previous.txt").read_text() == "previous output"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml", "out"]


@pytest.mark.parametrize("text,reason", [
    ("name: [unclosed", "invalid YAML"),
    ("name: a\nname: b\n", "duplicate key"),
    ("- just\n- a list\n", "expected a mapping"),
])
def test_malformed_yaml(text, reason, tmp_path, capsys):
    assert main(["validate", str(_write(tmp_path, text))]) == 2
    assert reason in capsys.readouterr().err


def test_missing_file(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nope.yaml")]) == 2
    assert "cannot read file" in capsys.readouterr().err


def test_defaults_and_angle_expressions(tmp_path):
    doc = _base()
    for key in ("rotor_inertia", "viscous", "coulomb", "coulomb_velocity"):
        del doc["joints"][0][key]
    doc["joints"][1]["alpha"] = "-pi/4 + 2*pi"
    doc["joints"][2]["inertia"] = ["1e-3", 1e-3, 1e-3, 0, 0, 0]  # YAML 1.1 reads 1e-3 as text
    spec = load_spec(_write(tmp_path, doc))
    j0 = spec.joints[0]
    assert (j0.rotor_inertia, j0.viscous, j0.coulomb, j0.coulomb_velocity) == (0, 0, 0, 0.01)
    assert spec.joints[1].alpha == pytest.approx(7 * 3.141592653589793 / 4)
    assert spec.joints[2].inertia[0] == 1e-3


def test_valid_spec_generates(tmp_path, capsys):
    out = tmp_path / "smart3"
    assert main(["generate", str(shipped_spec_path("smart3")), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for fn in ("fk", "J", "Jdot", "B", "C", "g", "friction", "terms"):
        assert f"  {fn} " in text
    assert "ops" in text and "done in" in text
    assert (out / "manifest.json").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["smart3"]  # no temporary folder left
