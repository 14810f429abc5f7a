"""A model's dynamic parameters as its manifest records them: the 13 standard parameters per
joint the regressor is linear in, and the base parameters the torques determine.

``Y(q, qd, qdd) theta = rnea(q, qd, qdd) + friction(qd)`` and ``Y_b beta = Y theta`` with
``beta = K theta`` (``RobotModel.regressor``, ``RobotModel.base_regressor``).

Examples
--------
>>> import numpy as np
>>> from forcectrl import load_model
>>> m = load_model("planar2r")
>>> p = m.parameters
>>> p.names[:4]
['m1', 'mx1', 'my1', 'mz1']
>>> b = m.base_parameters
>>> bool(np.allclose(b.map @ p.values, b.values))
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from forcectrl.io.errors import InputError

__all__ = ["TENSOR", "BaseParameters", "ParameterError", "StandardParameters",
           "base_from_manifest", "pseudo_inertia", "required_transmission",
           "standard_from_manifest", "theta_from_pseudo", "transmission_matrix"]


class ParameterError(InputError):
    """The manifest holds no (or damaged) parameter records."""


@dataclass(frozen=True)
class StandardParameters:
    """The standard parameters theta, in the regressor's column order."""

    names: list[str]
    """``m1, mx1, my1, mz1, Ixx1, Ixy1, Iyy1, Ixz1, Iyz1, Izz1, Ia1, fv1, fc1, m2, ...``"""
    values: np.ndarray
    """The spec's values (p,): mass, first moments m c, the inertia about the link frame's
    origin, rotor inertia, viscous and Coulomb friction."""
    per_joint: list[str]
    """The 13 kinds of one joint, in order."""
    coulomb_velocity: np.ndarray
    """Each joint's fixed velocity scale of ``tanh(qd / v_c)`` (n,)."""

    def joint(self, i: int) -> dict[str, float]:
        """Joint i's (from 0) parameters by kind."""
        k = len(self.per_joint)
        return dict(zip(self.per_joint, self.values[i * k:(i + 1) * k].tolist(), strict=True))


@dataclass(frozen=True)
class BaseParameters:
    """The base parameters beta = K theta."""

    names: list[str]
    """Names: the kept standard parameter's, with ``R`` when others are grouped into it."""
    values: np.ndarray
    """beta for the spec's parameters (p_b,)."""
    map: np.ndarray
    """K (p_b x p)."""
    expressions: list[str]
    """Each as a sum of standard parameters (``Izz1 + Iyy2 + 0.18645 m3``)."""
    columns: list[int]
    """The standard parameters kept (``map[:, columns]`` is the identity)."""
    no_effect: list[str]
    """Standard parameters that move no torque."""
    singular_values: tuple[float, float]
    """Smallest kept and largest dropped singular value of the stacked, column-scaled
    regressor, relative to the largest: the rank's gap."""


def _parameters(manifest: dict, where: str) -> dict:
    entry = manifest.get("parameters")
    if not isinstance(entry, dict) or not isinstance(entry.get(where), dict):
        raise ParameterError(f"the manifest has no parameters.{where} (generated before the "
                             f"regressor existed); regenerate the model")
    return entry[where]


def _floats(x: Any, field: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != shape or not np.all(np.isfinite(a)):
        raise ParameterError(f"manifest parameters: {field} is not {shape} finite numbers")
    return a


def _names(x: Any, field: str, count: int) -> list[str]:
    if not (isinstance(x, list) and len(x) == count and all(isinstance(s, str) for s in x)):
        raise ParameterError(f"manifest parameters: {field} is not a list of {count} names")
    return list(x)


def parameter_count(manifest: dict) -> int:
    """p: 13 per joint, and behind a transmission 3 per motor after them (``Im, fvm, fcm``:
    ``standard.motors``)."""
    s = _parameters(manifest, "standard")
    motors = s.get("motors", 0)
    if isinstance(motors, bool) or not isinstance(motors, int) or not 0 <= motors <= 64:
        raise ParameterError("manifest parameters: standard.motors is not a motor count")
    return 13 * int(manifest["n"]) + 3 * motors


def transmission_matrix(manifest: dict) -> np.ndarray | None:
    """The motor-from-joint matrix R of a model behind a transmission (``q_m = R q``,
    ``standard.transmission``, :mod:`modelgen.transmission`), or None for one that drives
    its joints directly."""
    R = _parameters(manifest, "standard").get("transmission")
    if not R:
        return None
    n = int(manifest["n"])
    return _floats(R, "standard.transmission", (n, n))


def required_transmission(manifest: dict, flag: str, where: str = "") -> np.ndarray:
    """R (:func:`transmission_matrix`) for an option that needs it (``flag``, such as
    ``--side motor``); refused, naming the option (and ``where``), on a model that drives its
    joints directly.

    Raises
    ------
    ParameterError
        Without a transmission.
    """
    R = transmission_matrix(manifest)
    if R is None:
        raise ParameterError(f"{where + ': ' if where else ''}{flag} needs a model with a "
                             f"transmission (the spec's transmission section); "
                             f"{manifest.get('robot', 'the model')} drives its joints directly")
    return R


def standard_from_manifest(manifest: dict) -> StandardParameters:
    """The standard parameters recorded in a manifest (checked)."""
    s = _parameters(manifest, "standard")
    n = int(manifest["n"])
    kinds = _names(s.get("per_joint"), "standard.per_joint", 13)
    p = parameter_count(manifest)
    return StandardParameters(_names(s.get("names"), "standard.names", p),
                              _floats(s.get("values"), "standard.values", (p,)), kinds,
                              _floats(s.get("coulomb_velocity"), "standard.coulomb_velocity",
                                      (n,)))


def base_from_manifest(manifest: dict) -> BaseParameters:
    """The base parameters recorded in a manifest (checked)."""
    b = _parameters(manifest, "base")
    p = parameter_count(manifest)
    names = b.get("names")
    pb = len(names) if isinstance(names, list) else -1
    K = _floats(b.get("map"), "base.map", (pb, p))
    cols = b.get("columns")
    if not (isinstance(cols, list) and len(cols) == pb and all(
            isinstance(c, int) and 0 <= c < p for c in cols)):
        raise ParameterError("manifest parameters: base.columns is not a list of column indices")
    sv = _floats(b.get("singular_values"), "base.singular_values", (2,))
    no_effect = b.get("no_effect")
    if not (isinstance(no_effect, list) and all(isinstance(s, str) for s in no_effect)):
        raise ParameterError("manifest parameters: base.no_effect is not a list of names")
    return BaseParameters(_names(names, "base.names", pb),
                          _floats(b.get("values"), "base.values", (pb,)), K,
                          _names(b.get("expressions"), "base.expressions", pb), list(cols),
                          list(no_effect), (float(sv[0]), float(sv[1])))


#: (row, column) of Ixx, Ixy, Iyy, Ixz, Iyz, Izz in the 3x3 tensor (the regressor's order)
TENSOR = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))


def pseudo_inertia(theta: np.ndarray) -> np.ndarray:
    """The pseudo-inertia ``[[Sigma, h], [h^T, m]]`` (..., 4, 4) of standard parameters
    (..., 10): ``Sigma = tr(I)/2 1 - I``, I the inertia about the link frame's origin.

    A body is physical exactly when it is positive semidefinite (Wensing, Kim and Slotine
    2018)."""
    t = np.asarray(theta, dtype=float)
    Io = np.zeros((*t.shape[:-1], 3, 3))
    for k, (r, c) in enumerate(TENSOR):
        Io[..., r, c] = Io[..., c, r] = t[..., 4 + k]
    L = np.zeros((*t.shape[:-1], 4, 4))
    L[..., :3, :3] = (np.trace(Io, axis1=-2, axis2=-1) / 2)[..., None, None] * np.eye(3) - Io
    L[..., :3, 3] = L[..., 3, :3] = t[..., 1:4]
    L[..., 3, 3] = t[..., 0]
    return L


def theta_from_pseudo(L: np.ndarray) -> np.ndarray:
    """The ten standard parameters (..., 10) of a pseudo-inertia (..., 4, 4)."""
    L = np.asarray(L, dtype=float)
    S = L[..., :3, :3]
    Io = np.trace(S, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - S
    parts = [L[..., 3, 3][..., None], L[..., :3, 3]]
    parts += [Io[..., r, c][..., None] for r, c in TENSOR]
    return np.concatenate(parts, axis=-1)
