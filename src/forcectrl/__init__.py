"""forcectrl: adaptive parallel force/position control of a manipulator on a compliant plane.

Public API
----------
load_model
    Load a generated robot model (:mod:`forcectrl.model.loader`).
load_scenario
    Read and validate a scenario file (:mod:`forcectrl.closedloop.scenario`).
simulate
    Run a scenario and get a :class:`~forcectrl.simulate.Result` (:mod:`forcectrl.simulate`).
sweep
    Many runs of a scenario as a pandas DataFrame (:mod:`forcectrl.sweeps`).
excite
    An optimised Fourier excitation trajectory (:mod:`forcectrl.identification.excitation`).
identify
    Identify a model's parameters from a log of q and tau, judged on validation logs
    (:mod:`forcectrl.identification.trust`, :mod:`forcectrl.identification.identify`).

The options, results, errors and warnings of these are exported beside them; every error
raised on bad input derives from :class:`InputError`, every warning from
:class:`ForcectrlWarning` (:mod:`forcectrl.io.errors`).

The names load on first use (PEP 562): ``import forcectrl`` runs none of the rooms, so a
caller that needs one room (``modelgen``, reading a YAML file) pays for that one only.

Examples
--------
>>> import forcectrl
>>> sorted(set(forcectrl.__all__) - set(dir(forcectrl)))
[]
>>> forcectrl.InputError.__module__
'forcectrl.io.errors'
"""

from __future__ import annotations

import importlib
from typing import Any

from forcectrl import _moved
from forcectrl._version import __version__

#: public name -> the module that defines it (loaded on first use)
_LAZY = {
    "load_model": "forcectrl.model.loader", "RobotModel": "forcectrl.model.loader",
    "ModelError": "forcectrl.model.loader",
    "load_scenario": "forcectrl.closedloop.scenario", "Scenario": "forcectrl.closedloop.scenario",
    "ScenarioError": "forcectrl.closedloop.scenario",
    "simulate": "forcectrl.simulate", "Result": "forcectrl.simulate",
    "SimulationError": "forcectrl.simulate", "GainWarning": "forcectrl.simulate",
    "RunWarning": "forcectrl.simulate",
    "sweep": "forcectrl.sweeps", "SweepError": "forcectrl.sweeps",
    "explore": "forcectrl.explore", "ExploreError": "forcectrl.explore",
    "excite": "forcectrl.identification.excitation",
    "ExcitationOptions": "forcectrl.identification.excitation",
    "Excitation": "forcectrl.identification.excitation",
    "ExcitationError": "forcectrl.identification.excitation",
    "identify": "forcectrl.identification.trust",
    "IdentifyOptions": "forcectrl.identification.options",
    "Identification": "forcectrl.identification.identify",
    "LogError": "forcectrl.identification.logfile",
    "OutputError": "forcectrl.io.outputs",
    "ForcectrlError": "forcectrl.io.errors", "InputError": "forcectrl.io.errors",
    "ForcectrlWarning": "forcectrl.io.errors",
}

__all__ = ["__version__", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:
    """A public name, imported from its module on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'forcectrl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next access is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


_moved.install()  # the flat layout's module paths, for one release (DeprecationWarning)
