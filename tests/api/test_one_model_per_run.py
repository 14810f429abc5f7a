"""A run holds its model (issue 38): the robot name is resolved once, when the scenario is
validated at the facade, and every room below receives the loaded model (``Scenario.model``,
``Scenario.arm``) rather than a name to look up again."""

from __future__ import annotations

import ast
import sys
import warnings
from pathlib import Path

import forcectrl
from forcectrl import simulate

PKG = Path(forcectrl.__file__).resolve().parent

#: the rooms below the facades (simulate, sweeps, analysis, scene, export, the CLI)
BELOW = ("io", "symbolic", "closedloop", "identification")

#: the one place below the facades that turns a name into a model: the scenario's validation
#: of its ``robot`` and ``plant.robot`` fields, which the facades call
RESOLVERS = {("closedloop/parse_plant.py", "_load_robot")}

#: functions that take a robot *name* to write or compare it, not to look a model up
NAMING = {("closedloop/parse_plant.py", "_robot_field"),
          ("closedloop/parse_plant.py", "_robot_problem"),
          ("closedloop/parse_plant.py", "_load_robot"),
          ("identification/identified.py", "identified_name"),
          ("identification/sensor.py", "sensor_yaml"),
          ("identification/sensor.py", "read_sensor_text"),
          ("identification/sensor.py", "read_sensor")}

LOOKUPS = {"load_model", "read_model_manifest", "_load_model"}
NAME_PARAMETERS = {"robot", "robot_name", "name_or_path"}


def _functions():
    for room in BELOW:
        for path in sorted((PKG / room).rglob("*.py")):
            rel = path.relative_to(PKG).as_posix()
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    yield rel, node


def test_no_function_below_the_facades_looks_a_model_up_by_name():
    found = []
    for rel, fn in _functions():
        for node in ast.walk(fn):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(
                    f, ast.Attribute) else None
                if name in LOOKUPS and (rel, fn.name) not in RESOLVERS:
                    found.append(f"{rel}:{node.lineno} {fn.name} calls {name}")
    assert not found, found


def test_no_function_below_the_facades_takes_a_robot_name():
    """The signatures: no parameter named ``robot`` (or ``name_or_path``) below the facades,
    but for the scenario's parsing of its robot fields and the two that write a name."""
    found = [f"{rel}:{fn.lineno} {fn.name}({a.arg})" for rel, fn in _functions()
             for a in [*fn.args.posonlyargs, *fn.args.args, *fn.args.kwonlyargs]
             if a.arg in NAME_PARAMETERS and (rel, fn.name) not in NAMING]
    assert not found, found


def _loads_during(call) -> list[tuple[str, str]]:
    """Who entered ``forcectrl.model.loader.load_model`` during ``call()``."""
    seen = []

    def profile(frame, event, _arg):
        if (event == "call" and frame.f_code.co_name == "load_model"
                and frame.f_globals.get("__name__") == "forcectrl.model.loader"):
            back = frame.f_back
            seen.append((back.f_globals.get("__name__"), back.f_code.co_name))

    sys.setprofile(profile)
    try:
        call()
    finally:
        sys.setprofile(None)
    return seen


def test_a_run_resolves_its_model_once():
    """A repeated ``simulate()`` with an override enters the loader once, from the
    validation; with a ``plant.robot`` twice, once per robot. The rooms below hold the same
    objects the scenario was validated with."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate("paper_adaptive", duration=0.05)
        seen = _loads_during(lambda: simulate("paper_adaptive", duration=0.05, gamma=3.0))
        assert seen == [("forcectrl.closedloop.parse_plant", "_load_robot")], seen
        sc = forcectrl.load_scenario("paper_adaptive")
        other = _loads_during(lambda: sc.with_overrides(**{"plant.robot": "smart3",
                                                           "duration": 0.05}))
        assert len(other) == 2, other
    assert sc.arm is sc.model and sc.model.name == "smart3"
