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
    Identify a model's parameters from a log of q and tau
    (:mod:`forcectrl.identification.identify`).
"""

from forcectrl import _moved
from forcectrl.closedloop.scenario import Scenario, ScenarioError, load_scenario
from forcectrl.identification.excitation import excite
from forcectrl.identification.identify import identify
from forcectrl.model.loader import ModelError, RobotModel, load_model
from forcectrl.simulate import Result, SimulationError, simulate
from forcectrl.sweeps import sweep

__version__ = "0.1.0"

_moved.install()  # the flat layout's module paths, for one release (DeprecationWarning)

__all__ = ["ModelError", "Result", "RobotModel", "Scenario", "ScenarioError",
           "SimulationError", "__version__", "excite", "identify", "load_model",
           "load_scenario", "simulate", "sweep"]

