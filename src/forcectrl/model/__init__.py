"""The model at run time: a generated folder loaded, checked and called.

- :mod:`~forcectrl.model.loader`: :func:`load_model` (find, check the seal and staleness,
  compile) and :class:`RobotModel`, the numpy-returning methods of eqs. (1)-(2);
- :mod:`~forcectrl.model.calls`: the direct calls of the compiled C, single and batched;
- :mod:`~forcectrl.model.lanes`: the batched kernels, four samples per vector;
- :mod:`~forcectrl.model.cache`: the per-user cache of compiled libraries;
- :mod:`~forcectrl.model.parameters`: the standard and base dynamic parameters;
- ``csrc/``: the C compiled beside the generated functions.

Imports: :mod:`forcectrl.io`; nothing above it.
"""

from forcectrl.model.loader import (
    MODEL_FUNCTIONS,
    ModelError,
    RobotModel,
    StaleSpecWarning,
    is_model_name,
    is_model_path,
    load_model,
    model_candidates,
    read_model_manifest,
    reusing_models,
    shipped_root,
)

__all__ = ["MODEL_FUNCTIONS", "ModelError", "RobotModel", "StaleSpecWarning", "is_model_name",
           "is_model_path", "load_model", "model_candidates", "read_model_manifest",
           "reusing_models", "shipped_root"]
