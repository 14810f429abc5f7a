"""The module paths of the flat layout before the subpackages, for one release.

``import forcectrl.scenario`` (and ``from forcectrl.scenario import ...``) still works: the
finder below imports the module's new home (``forcectrl.closedloop.scenario``), warns with
a ``DeprecationWarning`` naming it, and makes the old name the same module object (so a
monkeypatch through either name reaches the same code). ``forcectrl.model``,
``forcectrl.closedloop`` and ``forcectrl.cli`` are packages now and keep the old modules'
public names. The old paths go in the next release.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

__all__ = ["MOVED", "install"]

#: old module -> where it lives now
MOVED = {
    "forcectrl.cache": "forcectrl.model.cache",
    "forcectrl.controller": "forcectrl.closedloop.controller",
    "forcectrl.environment": "forcectrl.closedloop.environment",
    "forcectrl.excitation": "forcectrl.identification.excitation",
    "forcectrl.exprs": "forcectrl.io.exprs",
    "forcectrl.fastcall": "forcectrl.model.calls",
    "forcectrl.identcli": "forcectrl.cli.identify",
    "forcectrl.identified": "forcectrl.identification.identified",
    "forcectrl.identify": "forcectrl.identification.identify",
    "forcectrl.integrators": "forcectrl.closedloop.integrators",
    "forcectrl.integrity": "forcectrl.io.integrity",
    "forcectrl.lanes": "forcectrl.model.lanes",
    "forcectrl.layout": "forcectrl.symbolic.layout",
    "forcectrl.limits": "forcectrl.closedloop.limits",
    "forcectrl.linalg": "forcectrl.symbolic.linalg",
    "forcectrl.logfile": "forcectrl.identification.logfile",
    "forcectrl.logprep": "forcectrl.identification.logprep",
    "forcectrl.observability": "forcectrl.identification.observability",
    "forcectrl.orientation": "forcectrl.symbolic.orientation",
    "forcectrl.outputs": "forcectrl.io.outputs",
    "forcectrl.parameters": "forcectrl.model.parameters",
    "forcectrl.plant": "forcectrl.closedloop.plant",
    "forcectrl.pose": "forcectrl.closedloop.pose",
    "forcectrl.progress": "forcectrl.io.progress",
    "forcectrl.references": "forcectrl.closedloop.references",
    "forcectrl.runs": "forcectrl.closedloop.runs",
    "forcectrl.safeio": "forcectrl.io.safeio",
    "forcectrl.safeyaml": "forcectrl.io.safeyaml",
    "forcectrl.scenario": "forcectrl.closedloop.scenario",
    "forcectrl.sensor": "forcectrl.identification.sensor",
    "forcectrl.stiffness": "forcectrl.closedloop.stiffness",
    "forcectrl.surface": "forcectrl.closedloop.surface",
    "forcectrl.textsafe": "forcectrl.io.textsafe",
}


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(f"{spec.name} moved to {self.new}; the old path goes in the next "
                      f"release", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(self.new)
        sys.modules[spec.name] = module
        return module

    def exec_module(self, module: ModuleType) -> None:
        """The module ran when its new path was imported."""


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(new))


def install() -> None:
    """Put the finder of the old paths on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
