"""The module paths of the flat layout before the subpackages, for one release.

``import forcectrl.scenario`` (and ``from forcectrl.scenario import ...``) still works: the
finder below imports the module's new home (``forcectrl.closedloop.scenario``), warns with
a ``DeprecationWarning`` naming it and the release that removes it (:data:`REMOVED_IN`),
and makes the old name the same module object in ``sys.modules`` (so a monkeypatch through
either name reaches the same code). The alias lives in ``sys.modules`` only: the package's
own public names stay what they are (``import forcectrl.identify`` once replaced the
function ``forcectrl.identify`` with the module for the whole process). ``forcectrl.model``,
``forcectrl.closedloop`` and ``forcectrl.cli`` are packages now and keep the old modules'
public names. The old paths go in release 0.2.0.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

from forcectrl.io.errors import REMOVED_IN

__all__ = ["MOVED", "REMOVED_IN", "install"]

#: the release that removes the old paths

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
        warnings.warn(f"{spec.name} moved to {self.new}; the old path is removed in "
                      f"forcectrl {REMOVED_IN}", DeprecationWarning, stacklevel=2)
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


class _Package(ModuleType):
    """The ``forcectrl`` package's type: the import system binds a submodule it loads as an
    attribute of its package; neither a submodule (``forcectrl.simulate``) nor an old
    path's alias may replace a public name (the function ``simulate``) there."""

    def __setattr__(self, name: str, value: object) -> None:
        old = self.__dict__.get(name)
        public = name in self.__dict__.get("_LAZY", {})  # loaded on first use (PEP 562)
        if isinstance(value, ModuleType) and (public or (
                f"{self.__name__}.{name}" in MOVED and old is not None
                and not isinstance(old, ModuleType))):
            return  # the submodule ``forcectrl.simulate`` is not the function ``simulate``
        super().__setattr__(name, value)


def install() -> None:
    """Put the finder of the old paths on ``sys.meta_path`` (once), and keep the package's
    public names from being replaced by their aliases."""
    package = sys.modules.get("forcectrl")
    if package is not None and type(package) is ModuleType:
        package.__class__ = _Package
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
