"""Every input gets a clear answer: the hostile specs, scenarios and overrides of issue 10,
then fuzzing of all three paths (every outcome is valid or the declared error, with a short
message, quickly)."""

from __future__ import annotations

import copy
import math
import time
import warnings

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forcectrl import ScenarioError, load_scenario, simulate
from forcectrl.cli.commands import main as forcectrl_main
from forcectrl.closedloop.scenario import parse_scenario, shipped_scenario_path
from modelgen.cli import main as modelgen_main
from modelgen.emit import generate
from modelgen.spec import RobotSpec, SpecError, load_spec, parse_spec, shipped_spec_path

MAX_MESSAGE = 2000
SPEC = yaml.safe_load(shipped_spec_path("planar2r").read_text())
SCEN = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())

BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
    for p, c in zip("abcdefgh", "bcdefghi", strict=True))


def _edited(base, path, value):
    """YAML of ``base`` with the field at ``path`` set to ``value``."""
    doc = copy.deepcopy(base)
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return yaml.safe_dump(doc, allow_unicode=True)


def _spec_text(path, value):
    return _edited(SPEC, path, value)


def _refused(fn, text, error, field=None):
    t0 = time.process_time()
    with pytest.raises(error) as err:
        fn(text)
    assert time.process_time() - t0 < 5.0
    msg = str(err.value)
    assert len(msg) <= MAX_MESSAGE, len(msg)
    if field is not None:
        assert f": {field}: " in msg, msg
    return msg


@pytest.mark.parametrize(("path", "value", "field", "words"), [
    (["joints", 0, "alpha"], "10**400", "joints[0].alpha", "overflows"),
    (["joints", 0, "alpha"], "(-1)**0.5", "joints[0].alpha", "not a real number"),
    (["joints", 0, "alpha"], "-" * 1000 + "1", "joints[0].alpha", "longer than"),
    (["joints", 0, "alpha"], "(" * 150 + "1" + ")" * 150, "joints[0].alpha", "longer than"),
    (["joints", 0, "a"], 10**400, "joints[0].a", "too large"),
    (["name"], "pl\n", "name", "must match"),
    (["name"], "pl__x", "name", "double underscore"),
    (["name"], "x_", "name", "double underscore or end"),
    (["name"], "a" * 300, "name", "at most 64"),
    (["joints", 0, "mass"], [[[[1]]]], "joints[0].mass", "expected a number"),
    (["tool_rpy"], "pi/2", "tool_rpy", "expected [roll, pitch, yaw]"),
    (["tool_rpy"], [0, "10**400", 0], "tool_rpy[1]", "overflows"),
])
def test_hostile_spec_values(path, value, field, words):
    msg = _refused(parse_spec, _spec_text(path, value), SpecError, field)
    assert words in msg, msg


@pytest.mark.parametrize(("text", "words"), [
    (BOMB, "aliases"),
    ("? [a, b]\n: 1\n", "keys must be plain values"),
    ("x:\n" + "".join("  " * i + "- \n" for i in range(1, 100)), "nested deeper"),
    ("[" * 5000 + "]" * 5000, "nested deeper"),
    ("name: a\nname: b\n", "duplicate key 'name'"),
    ("!!python/object/apply:os.system ['echo hacked']", "invalid YAML"),
    (b"name: \xff\xfe\n", "not UTF-8"),
    ("x" * (2 << 20), "at most"),
])
def test_hostile_spec_documents(text, words):
    assert words in _refused(parse_spec, text, SpecError)


def test_alias_bomb_is_refused_by_both_clis_quickly(tmp_path, capsys):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(BOMB)
    t0 = time.process_time()
    assert modelgen_main(["validate", str(bomb)]) == 2
    assert forcectrl_main(["analyze", str(bomb)]) == 2
    assert forcectrl_main(["simulate", str(bomb), "--out", str(tmp_path / "o")]) == 2
    assert time.process_time() - t0 < 5
    err = capsys.readouterr().err
    assert err.count("aliases (*name) are not allowed") == 3 and len(err) < 3 * MAX_MESSAGE


def test_unreadable_inputs_are_named(tmp_path, capsys):
    assert modelgen_main(["validate", str(tmp_path)]) == 2  # a folder
    assert "not a regular file" in capsys.readouterr().err
    assert modelgen_main(["validate", str(tmp_path / "nope.yaml")]) == 2
    assert forcectrl_main(["analyze", "/dev/zero"]) == 2
    assert "not a regular file" in capsys.readouterr().err


def _scen_text(path, value):
    return _edited(SCEN, path, value)


@pytest.mark.parametrize(("path", "value", "field", "words"), [
    (["environment", "stiffness"], 10**400, "environment.stiffness", "too large"),
    (["force", "teeth"], 10**30, "force.teeth", "0..10000"),
    (["robot"], "smart3\0", "robot", "NUL"),
    (["robot"], "r" * 300, "robot", "at most 64"),
    (["robot"], "./" + "d" * 300 + "/x", "robot", "255 bytes"),
    (["simulation", "duration"], 1e9, "simulation.duration", "samples"),
    (["simulation", "substeps"], 100000, "simulation.substeps", "1..1000"),
    (["simulation", "Ts"], 1e-300, "simulation.Ts", "must lie in"),
    (["start", "point"], [0.8, -0.125, 0.0], "start.point", "behind the surface"),
    (["controller", "law"], ["adaptive"], "controller.law", "must be one of"),
])
def test_hostile_scenario_values(path, value, field, words):
    msg = _refused(parse_scenario, _scen_text(path, value), ScenarioError, field)
    assert words in msg, msg


@pytest.mark.parametrize(("text", "words"), [
    ("robot: smart3\nrobot: smart3\n", "duplicate key 'robot'"),
    (b"robot: sm\xe9rt3\n", "not UTF-8"),
    ("robot: \ud800\n", "not UTF-8"),
    ("[" * 5000 + "]" * 5000, "nested deeper"),
    (BOMB, "aliases"),
])
def test_hostile_scenario_documents(text, words):
    assert words in _refused(parse_scenario, text, ScenarioError)


def test_non_utf8_scenario_file(tmp_path, capsys):
    f = tmp_path / "latin1.yaml"
    f.write_bytes(_scen_text(["robot"], "smart3").replace("robot", "r\xf6bot").encode("latin-1"))
    assert forcectrl_main(["analyze", str(f)]) == 2
    assert "not UTF-8" in capsys.readouterr().err


@pytest.mark.parametrize(("overrides", "field", "words"), [
    ({"gama": 1e-5}, "gama", "unknown override (accepted: Ts, "),
    ({"stiffness": -5}, "environment.stiffness", "must be > 0"),
    ({"stiffness": 0}, "environment.stiffness", "must be > 0"),
    ({"Ts": 0}, "simulation.Ts", "must be > 0"),
    ({"Ts": float("nan")}, "simulation.Ts", "must be finite"),
    ({"duration": 0}, "simulation.duration", "must be > 0"),
    ({"kP": -1}, "controller.kP", "must be > 0"),
    ({"normal": (0, 0, 2)}, "environment.normal", "unit vector"),
    ({"contact_threshold": float("nan")}, "force.contact_threshold", "must be finite"),
    ({"law": "known_stiffness"}, "controller.k_hat", "required by the known_stiffness law"),
    ({"environment.stiffness": "soft"}, "environment.stiffness", "expected a number"),
    ({"controller.nope": 1}, "controller.nope", "unknown override"),
    ({"start.point": np.array([0.8, -0.125, 0.2])}, "start.point", "behind the surface"),
])
def test_overrides_get_the_yaml_checks(overrides, field, words):
    with pytest.raises(ScenarioError) as err:
        simulate("paper_adaptive", **overrides)
    msg = str(err.value)
    assert f"(with overrides): {field}: " in msg and words in msg, msg


def test_dotted_and_short_overrides_agree():
    sc = load_scenario("paper_adaptive")
    a = sc.with_overrides(stiffness=6000.0, gamma=2e-5, duration=1.0)
    b = sc.with_overrides(**{"environment.stiffness": 6000, "controller.gamma": 2e-5,
                             "simulation.duration": 1})
    assert a == b and a.environment.stiffness == 6000 and a.gains.gamma == 2e-5
    assert a.steps == 1000 and sc.steps == 10000  # the original is unchanged
    m = sc.with_overrides(**{"motion.duration": 2.0})
    assert m.motion.duration == 2.0 and m.duration == sc.duration


def test_numeric_angle_near_pi_fraction_warns(tmp_path, capsys):
    text = _spec_text(["joints", 1, "alpha"], 1.5708)
    spec = parse_spec(text)
    assert any("joints[1].alpha: 1.5708 is within 0.0001 of pi/2" in w for w in spec.warnings)
    assert not parse_spec(_spec_text(["joints", 1, "alpha"], "pi/2")).warnings
    assert not parse_spec(_spec_text(["joints", 1, "alpha"], math.pi / 2)).warnings
    f = tmp_path / "near.yaml"
    f.write_text(text)
    assert modelgen_main(["validate", str(f)]) == 0
    assert "warning:" in capsys.readouterr().err


def test_inertia_as_mapping_equals_list():
    as_list = parse_spec(_spec_text(["joints", 0, "inertia"], [0.01, 0.17, 0.17, 0.001, 0, 0]))
    as_map = parse_spec(_spec_text(["joints", 0, "inertia"], {
        "xx": 0.01, "yy": 0.17, "zz": 0.17, "xy": 0.001, "xz": 0, "yz": 0}))
    assert as_list.joints[0].inertia == as_map.joints[0].inertia
    msg = _refused(parse_spec, _spec_text(["joints", 0, "inertia"], {"ixx": 1}), SpecError)
    assert "joints[0].inertia.ixx: unknown key" in msg


def test_op_count_of_a_frictionless_robot_is_not_negative(tmp_path):
    doc = copy.deepcopy(SPEC)
    for j in doc["joints"]:
        for k in ("viscous", "coulomb"):
            j.pop(k)
    (tmp_path / "nofric.yaml").write_text(yaml.safe_dump(doc))
    res = generate(load_spec(tmp_path / "nofric.yaml"), tmp_path / "out")
    assert res.op_counts["friction"] == 0 and min(res.op_counts.values()) >= 0


# ------------------------------------------------------------------------------ fuzzing
_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(10**500), max_value=10**500),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(min_value=-1e-300, max_value=1e-300),
    st.text(max_size=40), st.sampled_from(["pi/2", "-pi", "1e-3", "1e999", "(-1)**0.5",
                                           "10**400", "nan", "inf", "pi*" * 30 + "1", "\0",
                                           "revolute", "adaptive", "smart3", "__import__"]))
_values = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=8), st.dictionaries(st.text(max_size=12), inner, max_size=6)),
    max_leaves=30)


def _paths(doc, prefix=()):
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


SPEC_PATHS, SCEN_PATHS = _paths(SPEC), _paths(SCEN)


def _mutate(base, paths, data):
    doc = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        node = doc
        try:
            for k in path[:-1]:
                node = node[k]
            if data.draw(st.booleans()) and isinstance(node, dict):
                node.pop(path[-1], None)
            else:
                node[path[-1]] = data.draw(_values)
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation removed the way there
    return doc


def _dump(doc, data):
    try:
        text = yaml.safe_dump(doc, allow_unicode=data.draw(st.booleans()))
    except (yaml.YAMLError, ValueError, OverflowError):
        text = repr(doc)
    if data.draw(st.booleans()):  # raw damage: cut, splice, repeat
        i = data.draw(st.integers(0, len(text)))
        text = text[:i] + data.draw(st.sampled_from(["", "*x", "&x ", "? [a]", "\t", ":", "!!"
                                                     "python/name:os.system", "\ud800", "{"]))
    return text


def _outcome(fn, text, error):
    try:
        return fn(text)
    except error as exc:
        assert len(str(exc)) <= MAX_MESSAGE, str(exc)[:300]
        return None


def _fuzz(n):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=list(HealthCheck))


def _spec_case(data):
    text = _dump(_mutate(SPEC, SPEC_PATHS, data), data)
    out = _outcome(parse_spec, text, SpecError)
    assert out is None or isinstance(out, RobotSpec)


def _scenario_case(data):
    text = _dump(_mutate(SCEN, SCEN_PATHS, data), data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _outcome(parse_scenario, text, ScenarioError)


_SHORT = sorted({"stiffness", "gamma", "kP", "kD", "Ts", "duration", "law", "normal",
                 "contact_threshold", "peak", "teeth", "substeps", "environment.stiffness",
                 "controller.gamma", "start.point", "nope", "plant.force_noise_std"})
BASE = load_scenario("paper_adaptive")


def _override_case(data):
    kw = data.draw(st.dictionaries(st.sampled_from(_SHORT), _values, max_size=3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            BASE.with_overrides(**kw)
        except ScenarioError as exc:
            assert len(str(exc)) <= MAX_MESSAGE


def _fuzz_test(case, examples: int, slow: bool = False):
    """A hypothesis test running ``case`` on ``examples`` drawn cases."""
    @_fuzz(examples)
    @given(st.data())
    def test(data):
        case(data)

    return pytest.mark.slow(test) if slow else test


# a quick profile in the default suite; 10,000 cases in the slow one
test_fuzz_spec_quick = _fuzz_test(_spec_case, 150)
test_fuzz_scenario_quick = _fuzz_test(_scenario_case, 100)
test_fuzz_overrides_quick = _fuzz_test(_override_case, 100)
test_fuzz_spec_many = _fuzz_test(_spec_case, 5000, slow=True)
test_fuzz_scenario_many = _fuzz_test(_scenario_case, 3500, slow=True)
test_fuzz_overrides_many = _fuzz_test(_override_case, 1500, slow=True)
