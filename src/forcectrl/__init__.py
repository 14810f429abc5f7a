"""forcectrl: adaptive parallel force/position control of a manipulator on a compliant plane.

Public API
----------
load_model
    Load a generated robot model (:mod:`forcectrl.model`).
"""

from forcectrl.model import ModelError, RobotModel, load_model

__version__ = "0.1.0"

__all__ = ["ModelError", "RobotModel", "__version__", "load_model"]
