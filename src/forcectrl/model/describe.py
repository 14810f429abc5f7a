"""A generated arm described from its folder alone: per joint its type, axis, limits, mass,
centre of mass, rotor inertia and friction, and the tool frame at q = 0
(``forcectrl info ROBOT --joints``). Reads the manifest and evaluates the serialized ``fk``,
``R`` and ``Jg`` in CasADi's virtual machine: nothing is compiled."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from forcectrl.model.parameters import standard_from_manifest
from forcectrl.symbolic.orientation import matrix_rpy

__all__ = ["JointInfo", "ToolFrame", "describe_joints", "tool_frame_at_zero"]


@dataclass(frozen=True)
class JointInfo:
    """One joint of the chain, at q = 0."""

    name: str
    """The joint's name (the URDF's, or ``j1`` ... for a DH spec)."""
    type: str
    """``revolute`` or ``prismatic``."""
    axis: tuple[float, float, float]
    """Unit axis in the base frame at q = 0 (rotation axis, or direction of travel)."""
    limits: dict[str, float] | None
    """``lower``, ``upper`` (rad or m), ``velocity``, ``effort``; None where not given."""
    mass: float
    """Mass of the link the joint moves (kg; lumped fixed links included)."""
    com: tuple[float, float, float] | None
    """Its centre of mass in the link's frame (m); None for a massless link."""
    rotor_inertia: float
    """Ia: the rotor inertia reflected to the joint (kg m^2, or kg for a prismatic joint)."""
    viscous: float
    """fv: viscous friction (N m s/rad or N s/m)."""
    coulomb: float
    """fc: Coulomb friction (N m or N)."""


@dataclass(frozen=True)
class ToolFrame:
    """The tool frame at q = 0 in the base frame."""

    p: tuple[float, float, float]
    """The tool point (m)."""
    rpy: tuple[float, float, float]
    """Its orientation, ``Rz(yaw) Ry(pitch) Rx(roll)`` (rad)."""


def _load(folder: Path, manifest: dict, name: str) -> ca.Function:
    return ca.Function.load(str(folder / manifest["functions"][name]["serialized"]))


def describe_joints(folder: Path, manifest: dict) -> list[JointInfo]:
    """The joints of a checked model folder (:func:`forcectrl.model.read_model_manifest`)."""
    n = int(manifest["n"])
    Jg = np.asarray(_load(folder, manifest, "Jg")(np.zeros(n)))
    std = standard_from_manifest(manifest)
    per = {k: i for i, k in enumerate(std.per_joint)}
    out = []
    for i, j in enumerate(manifest["chain"]["joints"]):
        kind = j.get("type", "revolute")
        column = Jg[3:, i] if kind != "prismatic" else Jg[:3, i]
        norm = float(np.linalg.norm(column))
        axis = tuple(float(x) / norm if norm > 0 else 0.0 for x in column)
        v = std.values[13 * i:13 * (i + 1)]
        m = float(v[per["m"]])
        com = (tuple(float(v[per[k]]) / m for k in ("mx", "my", "mz")) if m > 0 else None)
        limits = j.get("limits")
        out.append(JointInfo(j["name"], kind, tuple(0.0 if abs(a) < 1e-15 else a
                                                    for a in axis),
                             dict(limits) if isinstance(limits, dict) else None, m, com,
                             float(v[per["Ia"]]), float(v[per["fv"]]), float(v[per["fc"]])))
    return out


def tool_frame_at_zero(folder: Path, manifest: dict) -> ToolFrame:
    """``fk`` and the rotation ``R`` of the tool at q = 0, as point and rpy."""
    n = int(manifest["n"])
    p = np.asarray(_load(folder, manifest, "fk")(np.zeros(n))).ravel()
    R = np.asarray(_load(folder, manifest, "R")(np.zeros(n)))
    return ToolFrame(tuple(float(x) for x in p), matrix_rpy(R))
