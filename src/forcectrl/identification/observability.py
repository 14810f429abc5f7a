"""Which directions of a model's base parameters its torques see.

The base parameters have a clear rank (:mod:`modelgen.base`), but a direction can be seen
so little that no excitation identifies it: an axis a few microradians off perpendicular to
another (a URDF's ``rpy="1.5708 0 0"``, as in the xArm7's) keeps a link's inertia about it
apart from the rotor inertia by 1e-6 of the torques only. :func:`weak_directions` finds such
directions from the base regressor at seeded random states; excitation
(:mod:`forcectrl.identification.excitation`) conditions the rest, identification
(:mod:`forcectrl.identification.identify`) estimates the rest and takes the weak ones from the
prior.

Examples
--------
>>> from forcectrl import load_model
>>> w = weak_directions(load_model("puma560"))
>>> w.names, w.T.shape
([], (52, 52))
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["WEAK", "WeakDirections", "offset_joints", "scaled_condition", "weak_directions"]


#: a base-parameter direction whose singular value (column-scaled, relative to the largest)
#: is below this is *weak*: the torques see it so little that no excitation identifies it
WEAK = 1e-4


@dataclass(frozen=True)
class WeakDirections:
    """Directions of the base parameters the torques barely see, and the rest.

    ``beta = beta0 + T u``: an estimate fits u (the identifiable combinations) and takes the
    weak directions from the prior ``beta0``. Without weak directions T is the identity.
    """

    T: np.ndarray
    """p_b x r: the identifiable directions in beta space."""
    names: list[str]
    """Base parameters with a share of the weak directions (empty: none)."""
    singular_values: list[float]
    """The weak directions' singular values (column-scaled, relative to the largest)."""


_WEAK: dict[str, WeakDirections] = {}


def scaled_condition(A: np.ndarray) -> float:
    """The condition number of A with its columns scaled to unit norm: the one criterion of
    conditioning of :mod:`forcectrl.identification.excitation`,
    :mod:`forcectrl.identification.identify` and
    :func:`weak_directions` (a parameter of small torques is not badly conditioned for
    being small; for an R factor of W the column norms are W's). inf when A is singular."""
    c = np.linalg.norm(A, axis=0)
    if not np.all(c > 0):
        return math.inf
    sv = np.linalg.svd(A / c, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf


def _random_regressor(model: Any, count: int, seed: int) -> np.ndarray:
    """The base regressor at ``count`` seeded random states, (count, n, p_b)."""
    rng = np.random.default_rng(seed)
    n = model.n
    return model.base_regressor(rng.uniform(-np.pi, np.pi, (count, n)),
                                rng.normal(0, 1.5, (count, n)), rng.normal(0, 3, (count, n)))


def offset_joints(model: Any, count: int = 200, seed: int = 0) -> list[int]:
    """The joints whose torque sensor's constant offset the arm's own torques cannot
    mimic: those where a constant torque is no combination of the base regressor's
    columns at ``count`` seeded random states (a prismatic joint along gravity has ``m g``
    there, constant: its offset cannot be told from the masses above it)."""
    W = _random_regressor(model, count, seed)
    k, n, pb = W.shape
    A = W.reshape(-1, pb)
    A = A / np.maximum(np.linalg.norm(A, axis=0), 1e-300)
    out = []
    for j in range(n):
        e = np.zeros((k, n))
        e[:, j] = 1.0
        e = e.ravel()
        x = np.linalg.lstsq(A, e, rcond=None)[0]
        if np.linalg.norm(A @ x - e) > WEAK * np.linalg.norm(e):
            out.append(j)
    return out


def weak_directions(model: Any, count: int = 200, seed: int = 0) -> WeakDirections:
    """The weak directions of a model's base parameters (:data:`WEAK`), from its base
    regressor stacked at ``count`` seeded random states, columns scaled to unit norm.

    Parameters
    ----------
    model : RobotModel
        A generated model with a base regressor.
    count, seed : int
        Random states and their seed.
    """
    key = str(model.manifest.get("manifest_sha256")) + str(model.folder)
    if key in _WEAK:
        return _WEAK[key]
    W = _random_regressor(model, count, seed)
    W = W.reshape(-1, W.shape[-1])
    c = np.linalg.norm(W, axis=0)
    _, s, vt = np.linalg.svd(W / c, full_matrices=False)
    s = s / s[0]
    weak = s < WEAK
    names = model.base_parameters.names
    if not weak.any():
        out = WeakDirections(np.eye(len(names)), [], [])
    else:
        Vw = vt[weak]
        share = np.abs(Vw).max(axis=0)
        # an orthonormal basis (in beta) of what the torques see: cond(W T) is then W's own
        # condition number on that subspace
        T = np.linalg.qr((vt[~weak] / c).T)[0]
        out = WeakDirections(T, [nm for nm, x in zip(names, share, strict=True) if x > 0.05],
                             s[weak].tolist())
    if len(_WEAK) > 64:
        _WEAK.clear()
    _WEAK[key] = out
    return out
