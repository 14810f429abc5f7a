"""A scenario's schema (its sections and keys) and the overrides that edit its document
before it is validated again: dotted YAML paths and the short names of :data:`OVERRIDES`."""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from forcectrl.closedloop.settings import ScenarioError
from forcectrl.io.safeyaml import MAX_DEPTH, show
from forcectrl.model.loader import is_model_path

#: the types a YAML document's values have (:func:`forcectrl.io.safeyaml.load_yaml`)
_ATOMS = (str, int, float, bool, type(None))


def plain_copy(doc: Any) -> Any:
    """A copy of a plain document (mappings, lists and scalars, as YAML gives them, where
    an override may put a numpy array), several times cheaper than ``copy.deepcopy``, which
    takes what it does not know."""
    if isinstance(doc, dict):
        return {k: v if isinstance(v, _ATOMS) else plain_copy(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [v if isinstance(v, _ATOMS) else plain_copy(v) for v in doc]
    if isinstance(doc, _ATOMS):
        return doc
    return copy.deepcopy(doc)


_SCHEMA: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "": (("robot", "environment", "start", "motion", "force", "controller", "simulation"),
         ("task", "plant")),
    "plant": ((), ("robot", "payload", "inertia_scale", "friction_scale", "force_noise_std",
                   "seed", "force_delay", "position_delay", "torque_limit", "joint_stops")),
    "task": ((), ("orientation",)),
    "environment": (("normal", "rest_point", "stiffness"), ("friction",)),
    "start": (("point",), ("seed", "rpy")),
    "motion": (("displacement", "duration"), ()),
    "force": (("peak", "teeth"), ("contact_threshold", "rise", "hold", "fall", "rest")),
    "controller": (("law", "kP", "kD", "lambda1", "lambda2"),
                   ("lambda3", "gamma", "k_hat", "theta0", "max_condition", "kP_o", "kD_o",
                    "kN", "force_axes", "normal0", "estimator", "posture", "dynamics")),
    "simulation": (("Ts", "duration"), ("substeps", "integrator", "tolerance")),
}


def _override_names() -> dict[str, str]:
    """Short override name -> dotted YAML path: every key that names one field only.

    ``duration`` is the simulated time (``simulation.duration``); the reference segment's is
    ``motion.duration``.
    """
    seen: dict[str, list[str]] = {}
    for section, (req, opt) in _SCHEMA.items():
        for key in req + opt:
            if section:
                seen.setdefault(key, []).append(f"{section}.{key}")
    out = {k: v[0] for k, v in seen.items() if len(v) == 1}
    out["duration"] = "simulation.duration"
    out["robot"] = "robot"
    out["seed"] = "start.seed"  # the noise seed is plant.seed
    return out


#: override names accepted by :meth:`Scenario.with_overrides` besides the dotted YAML paths
OVERRIDES: dict[str, str] = _override_names()


#: mapping-valued fields whose keys are override paths too (``plant.payload.mass``)
_NESTED: dict[tuple[str, str], tuple[str, ...]] = {
    ("plant", "payload"): ("mass", "com"),
    ("environment", "friction"): ("coefficient", "slip_velocity"),
    ("controller", "posture"): ("q", "k"),
    ("controller", "dynamics"): ("law", "gamma", "lambda", "kd", "epsilon", "composite",
                                 "adapt"),
    ("controller", "dynamics", "composite"): ("kappa", "filter"),
    ("controller", "dynamics", "adapt"): ("links", "inertial", "rotor", "friction"),
}


def override_path(key: str, source: str = "<overrides>") -> tuple[str, ...]:
    """The YAML path of an override name: a short name of :data:`OVERRIDES` or a dotted path
    to a leaf of the document (``environment.stiffness``, ``plant.payload.mass``, ``robot``).

    Raises
    ------
    ScenarioError
        For an unknown name, listing the accepted ones.
    """
    parts = tuple(OVERRIDES.get(key, key).split(".")) if isinstance(key, str) else ("",)
    top = _SCHEMA[""][0] + _SCHEMA[""][1]
    if len(parts) == 1:
        ok = parts[0] in top and parts[0] not in _SCHEMA
    else:
        sec = _SCHEMA.get(parts[0]) if parts[0] else None
        ok = sec is not None and parts[1] in sec[0] + sec[1] and all(
            parts[k] in _NESTED.get(parts[:k], ()) for k in range(2, len(parts)))
    if not ok:
        raise ScenarioError(source, str(key), "unknown override (accepted: "
                                              f"{', '.join(sorted(OVERRIDES))}, or a dotted "
                                              f"YAML path to a leaf such as "
                                              f"environment.stiffness or plant.payload.mass)")
    return parts


def apply_overrides(document: Any, overrides: Mapping[str, Any], source: str) -> Any:
    """A copy of a scenario document with every override set at its YAML path, creating the
    sections and mappings on the way, before anything is validated (so an override may add
    a field the file lacks, such as ``controller.kN``). A relative folder path given for
    ``robot`` or ``plant.robot`` here is the caller's (the current folder's); the file's own
    stay relative to the file.

    Raises
    ------
    ScenarioError
        For an unknown name, a path through a value that is not a mapping, or a value
        nested deeper than a YAML document may be.
    """
    doc = plain_copy(document)
    if not isinstance(doc, dict):
        return doc  # the validation names what is wrong with the document itself
    for key, value in overrides.items():
        path = override_path(key, source)
        node = doc
        for i, part in enumerate(path[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ScenarioError(source, ".".join(path[:i + 1]),
                                    f"is {show(nxt)}, not a mapping, so {key} cannot be set")
            node = nxt
        value = _plain(value, source, str(key))
        if (tuple(path) in (("robot",), ("plant", "robot")) and isinstance(value, str)
                and is_model_path(value) and not Path(value).is_absolute()):
            value = str(Path(value).resolve())  # given here: relative to where it is given
        node[path[-1]] = value
    return doc


def _plain(value: Any, src: str, key: str, depth: int = 0) -> Any:
    """numpy scalars and arrays, tuples -> the plain values YAML would give; a value nested
    deeper than a YAML document may be (a list that holds itself) is refused."""
    if depth > MAX_DEPTH:
        raise ScenarioError(src, key, f"the value is nested deeper than {MAX_DEPTH} levels "
                                      f"(a list or mapping that holds itself?)")
    if isinstance(value, np.ndarray):
        if value.size > 1_000_000:
            raise ScenarioError(src, key, f"an array of {value.size} values is no field's value")
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple | list):
        return [_plain(v, src, key, depth + 1) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v, src, key, depth + 1) for k, v in value.items()}
    return value


#: what a message's source says of a scenario edited by overrides
_OVERRIDDEN = " (with overrides)"
