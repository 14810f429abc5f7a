"""The examples in the public modules' docstrings run and print what they claim."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import warnings

import pytest

import forcectrl
import modelgen

MODULES = sorted(
    [f"modelgen.{m.name}" for m in pkgutil.iter_modules(modelgen.__path__)]
    + [f"forcectrl.{m.name}" for m in pkgutil.iter_modules(forcectrl.__path__)])


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"
