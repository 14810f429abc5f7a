"""One error root (issue 38): every error the packages raise on purpose derives from
ForcectrlError, every one on bad input from InputError (raised here through the tools, not
only constructed), every warning from ForcectrlWarning; each keeps its old built-in base."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import warnings

import pytest

import forcectrl
import modelgen
from forcectrl.io.errors import ForcectrlError, ForcectrlWarning, InputError


def _classes():
    for package in (forcectrl, modelgen):
        for m in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if m.name.endswith("__main__"):
                continue
            module = importlib.import_module(m.name)
            for _, cls in inspect.getmembers(module, inspect.isclass):
                if cls.__module__ == module.__name__ and issubclass(cls, BaseException | Warning):
                    yield cls


def test_every_error_and_warning_class_has_the_one_root():
    found = list(_classes())
    assert len(found) >= 20
    for cls in found:
        if cls.__name__.startswith("_"):
            continue  # private control flow (_SolverFailed), never seen outside its module
        root = ForcectrlWarning if issubclass(cls, Warning) else ForcectrlError
        assert issubclass(cls, root), cls


def test_the_old_bases_hold():
    from forcectrl.model.cache import CacheError, CompileError

    assert issubclass(forcectrl.ModelError, RuntimeError)
    assert issubclass(forcectrl.SimulationError, RuntimeError)
    assert issubclass(forcectrl.ScenarioError, ValueError)
    assert issubclass(CacheError, OSError) and issubclass(CompileError, RuntimeError)


def _spec_error(tmp_path):
    from modelgen.spec import load_spec

    f = tmp_path / "bad.yaml"
    f.write_text("name: x\nconvention: standard\n")
    load_spec(f)


def _scenario_error(tmp_path):
    forcectrl.load_scenario("paper_adaptive", {"environment.stiffness": -1})


def _log_error(tmp_path):
    from forcectrl.identification.logfile import read_log

    f = tmp_path / "log.csv"
    f.write_text("t,q1\n0,1\n")
    read_log(f, 3)


def _output_error(tmp_path):
    from forcectrl.io.outputs import plan_output

    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "notes.txt").write_text("someone's")
    plan_output(tmp_path / "theirs")


def _yaml_error(tmp_path):
    from forcectrl.io.safeyaml import load_yaml

    load_yaml("a: &x 1\nb: *x\n")


def _model_error(tmp_path):
    forcectrl.load_model(tmp_path)


def _simulation_error(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        forcectrl.simulate("paper_adaptive", duration=1.0, **{"controller.kP": 1e9})


def _sweep_error(tmp_path):
    forcectrl.sweep("paper_adaptive", {"no_such_field": [1, 2]})


def _excitation_error(tmp_path):
    from forcectrl.identification.excitation import ExcitationOptions

    ExcitationOptions(period=-1.0).check(3)


def _parameter_error(tmp_path):
    from forcectrl.model.parameters import standard_from_manifest

    standard_from_manifest({"n": 3, "parameters": {"standard": {"names": []}}})


@pytest.mark.parametrize("raise_it", [_spec_error, _scenario_error, _log_error, _output_error,
                                      _yaml_error, _model_error, _simulation_error,
                                      _sweep_error, _excitation_error, _parameter_error])
def test_bad_input_raises_an_input_error(raise_it, tmp_path):
    with pytest.raises(InputError) as exc:
        raise_it(tmp_path)
    assert str(exc.value)  # says why


def test_the_warnings_are_forcectrl_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        forcectrl.simulate("paper_adaptive", duration=0.1)
    ours = [w for w in caught if w.category.__module__.startswith("forcectrl")]
    assert ours and all(issubclass(w.category, ForcectrlWarning) for w in ours)
