"""modelgen: from a robot's DH spec or URDF to verified dynamics, CasADi functions and C code.

Public API
----------
load_robot
    Any robot description (DH spec, URDF robot spec, URDF file) as its :class:`Chain`
    (:mod:`modelgen.robot`, :mod:`modelgen.urdf`, :mod:`modelgen.chain`).
load_spec, parse_spec, SpecError
    Read and validate a DH robot spec (:mod:`modelgen.spec`).
derive_casadi, derive_sympy
    Symbolic p, J, Jdot, B, C, g, d (:mod:`modelgen.derive`).
generate
    Emit ``generated/<robot>/`` (:mod:`modelgen.emit`).
"""

__version__ = "0.1.0"

from modelgen.chain import Chain
from modelgen.derive import SymbolicModel, derive_casadi, derive_sympy
from modelgen.emit import generate
from modelgen.robot import load_robot
from modelgen.spec import RobotSpec, SpecError, load_spec, parse_spec

__all__ = [
    "Chain",
    "RobotSpec",
    "SpecError",
    "SymbolicModel",
    "__version__",
    "derive_casadi",
    "derive_sympy",
    "generate",
    "load_robot",
    "load_spec",
    "parse_spec",
]
