"""The examples in the public modules' docstrings run and print what they claim."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import warnings

import pytest

import forcectrl
import modelgen


def _modules(package) -> list[str]:
    """Every module of a package, subpackages included (the restructuring into rooms made
    the flat listing miss 22 of them), less the entry points that run on import."""
    return sorted(m.name for m in pkgutil.walk_packages(package.__path__, package.__name__ + ".")
                  if not m.name.endswith("__main__"))


MODULES = _modules(modelgen) + _modules(forcectrl)


def _has_examples(module) -> bool:
    """Whether any docstring the doctest finder sees holds a ``>>>`` line."""
    finder = doctest.DocTestFinder()
    return any(t.examples for t in finder.find(module))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    """The module's examples run and pass; a module whose docstrings hold ``>>>`` lines
    but ran none fails (``failed == 0`` passed when nothing ran)."""
    module = importlib.import_module(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"
    raw = "\n".join(filter(None, [module.__doc__ or ""]))
    if _has_examples(module) or ">>>" in raw:
        assert result.attempted > 0, f"{name}: its docstrings hold examples, none ran"
