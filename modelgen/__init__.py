"""modelgen: from a robot's DH spec to verified dynamics, CasADi functions and C code.

Public API
----------
load_spec, parse_spec, SpecError
    Read and validate a robot spec (:mod:`modelgen.spec`).
derive_casadi, derive_sympy
    Symbolic p, J, Jdot, B, C, g, d (:mod:`modelgen.derive`).
generate
    Emit ``generated/<robot>/`` (:mod:`modelgen.emit`).
"""

__version__ = "0.1.0"

from modelgen.derive import SymbolicModel, derive_casadi, derive_sympy
from modelgen.emit import generate
from modelgen.spec import RobotSpec, SpecError, load_spec, parse_spec

__all__ = [
    "RobotSpec",
    "SpecError",
    "SymbolicModel",
    "__version__",
    "derive_casadi",
    "derive_sympy",
    "generate",
    "load_spec",
    "parse_spec",
]
