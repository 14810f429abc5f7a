"""Scenario files: robot, environment, task, controller and simulation settings.

A scenario is YAML, validated as strictly as a robot spec: unknown keys, missing fields,
non-finite numbers, non-positive gains or stiffness and an unreachable start point are
reported with the file, the field path and the reason (:class:`ScenarioError`).

Examples
--------
>>> from forcectrl.closedloop.scenario import load_scenario, shipped_scenario_path
>>> sc = load_scenario(shipped_scenario_path("paper_adaptive"))
>>> sc.gains.law, sc.Ts
('adaptive', 0.001)
"""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcectrl.closedloop.controller import (
    Gains,
    task_dimension,
)
from forcectrl.closedloop.dynamics import (
    DynamicsSettings,
)
from forcectrl.closedloop.environment import CompliantPlane
from forcectrl.closedloop.layout import log_width
from forcectrl.closedloop.overrides import (
    _OVERRIDDEN,
    OVERRIDES,
    apply_overrides,
    override_path,
    plain_copy,
)
from forcectrl.closedloop.parse_plant import same_models
from forcectrl.closedloop.parsing import scenario_fields, task_motion
from forcectrl.closedloop.pose import (
    inverse_kinematics,
)
from forcectrl.closedloop.references import ForceTeeth, LinearMotion
from forcectrl.closedloop.settings import (
    LIMITS,
    MAX_CONDITION,
    MAX_DELAY,
    MAX_DELAY_VALUES,
    MAX_PAYLOAD,
    ForceAxes,
    JointStop,
    PlantSettings,
    Posture,
    ScenarioError,
)
from forcectrl.io.safeyaml import YamlError, load_yaml, read_limited
from forcectrl.model.loader import RobotModel
from forcectrl.symbolic.orientation import rpy_matrix

__all__ = [
    "LIMITS",
    "MAX_CONDITION",
    "MAX_DELAY",
    "MAX_DELAY_VALUES",
    "MAX_PAYLOAD",
    "OVERRIDES",
    "SCENARIOS_DIR",
    "PlantSettings",
    "Scenario",
    "ScenarioError",
    "apply_overrides",
    "inverse_kinematics",
    "load_scenario",
    "log_width",
    "override_path",
    "parse_scenario",
    "scenario_file",
    "shipped_scenario_path",
    "task_motion",
]

#: the shipped scenarios, the package resource ``forcectrl/scenarios``
SCENARIOS_DIR = Path(str(importlib.resources.files("forcectrl").joinpath("scenarios")))


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    """Scenario name (the file stem)."""
    source: str
    """The file it came from."""
    robot: str
    """Generated robot model name or folder."""
    environment: CompliantPlane
    """The compliant plane (eq. (7))."""
    orientation: str
    """Task orientation: ``none`` (tool position, m = 3), ``axis`` (position and the tool's
    approach axis, m = 5) or ``full`` (pose, m = 6)."""
    start_point: tuple[float, float, float]
    """Start position of the tool point (m); the arm starts at rest there."""
    start_rpy: tuple[float, float, float] | None
    """Desired (and start) tool orientation as roll, pitch, yaw (rad), ``full`` only."""
    ik_seed: tuple[float, ...]
    """Seed of the inverse kinematics for the start configuration: ``start.seed``, or the
    one :func:`forcectrl.closedloop.pose.best_pose` found without it."""
    q0: tuple[float, ...]
    """Start configuration found by inverse kinematics."""
    motion: LinearMotion
    """Position reference."""
    force: ForceTeeth
    """Force reference."""
    contact_threshold: float
    """Force magnitude (N) whose first sample triggers the teeth."""
    gains: Gains
    """Controller gains and force law."""
    max_condition: float
    """Largest allowed condition number of J before the run stops."""
    Ts: float
    """Control sample time (s)."""
    substeps: int
    """Integrator steps of the plant per sample."""
    integrator: str
    """The plant's integrator: ``auto`` (Dormand-Prince 5(4) where an explicit step
    resolves the plant's modes, else the linearly implicit ROS2:
    :func:`forcectrl.closedloop.stiffness.plant_integrator`), ``dopri5``, ``rk4`` or
    ``rosenbrock`` (:mod:`forcectrl.closedloop.integrators`)."""
    duration: float
    """Simulated time (s)."""
    plant: PlantSettings | None = None
    """Plant mismatch, noise, delays and saturation (None: the plant is the model)."""
    document: dict = field(default_factory=dict, repr=False, compare=False)
    """The scenario as read (the YAML mapping), which overrides edit and re-validate."""
    substeps_given: bool = True
    """Whether ``simulation.substeps`` was given as a number; without it (or with
    ``auto``) a run takes 4, or more where the step must resolve the contact with the plane
    (:func:`forcectrl.closedloop.stiffness.resolve_substeps`)."""
    force_axes: ForceAxes = field(default_factory=ForceAxes)
    """Where the force loop acts, and the normal estimator's settings."""
    posture: Posture | None = None
    """The null-space posture of a redundant arm (None for n = m)."""
    joint_stops: tuple[JointStop, ...] = ()
    """The plant's joint stops (``plant.joint_stops``)."""
    dynamics: DynamicsSettings | None = None
    """Slotine and Li's position loop with adapted dynamic parameters
    (``controller.dynamics``, :mod:`forcectrl.closedloop.dynamics`); None: eq. (8)'s inverse
    dynamics on the model as generated."""
    model: RobotModel | None = field(default=None, compare=False, repr=False)
    """The controller's model, loaded from ``robot`` once, when the scenario is validated:
    every room of a run uses this object (none looks the name up again)."""
    arm: RobotModel | None = field(default=None, compare=False, repr=False)
    """The arm the plant is: ``plant.robot``'s model, or :attr:`model` (loaded with it)."""
    tolerance: float = 1e-6
    """The bound on the plant's integration error over the run (``simulation.tolerance``;
    rad and rad/s, relative where a value is larger than 1): without
    ``simulation.substeps`` the run takes the substeps whose error estimate meets it
    (:func:`forcectrl.simulate.run_scenario`)."""
    memo: dict = field(default_factory=dict, init=False, compare=False, repr=False)
    """Values derived from the scenario alone, kept once computed (its plant's modes,
    :func:`forcectrl.closedloop.stiffness.plant_modes`): a scenario never changes, and a copy with
    other values (:meth:`with_overrides`, ``dataclasses.replace``) starts with none."""

    @property
    def steps(self) -> int:
        """Number of control samples."""
        return round(self.duration / self.Ts)

    @property
    def m(self) -> int:
        """Task dimension: 3 (position), 5 (position and approach axis) or 6 (pose)."""
        return task_dimension(self.orientation)

    @property
    def R_d(self) -> np.ndarray:
        """Desired tool rotation (3x3): ``Rz(yaw) Ry(pitch) Rx(roll)`` of ``start.rpy``, the
        identity for the position task (unused there)."""
        return np.eye(3) if self.start_rpy is None else rpy_matrix(self.start_rpy)

    def with_overrides(self, **kw: Any) -> Scenario:
        """A copy with fields replaced, validated exactly as the YAML file is.

        Keys are dotted YAML paths (``environment.stiffness``, ``controller.gamma``) or the
        short names of :data:`OVERRIDES` (``stiffness``, ``gamma``, ``Ts``, ``duration``...).

        Raises
        ------
        ScenarioError
            For an unknown key (the message lists the accepted names) or a value the YAML
            file could not have either.
        """
        src = self.source + _OVERRIDDEN
        return Scenario(**scenario_fields(apply_overrides(self.document, kw, src), src,
                                         self.name))


def parse_scenario(text: str | bytes, source: str = "<string>",
                   name: str = "scenario") -> Scenario:
    """Parse and validate scenario YAML (the schema is in the README).

    Raises
    ------
    ScenarioError
        Naming the source, the field and the reason.
    """
    return Scenario(**scenario_fields(_document(text, source), source, name))


#: parsed scenario documents by the sha256 of their bytes: a repeated run (a notebook, a
#: sweep) re-reads the file, not its YAML
_DOCUMENTS: dict[str, Any] = {}


def _document(text: str | bytes, source: str) -> Any:
    """The YAML document of ``text`` (a copy of the one parsed before for the same bytes)."""
    data = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else bytes(text)
    key = hashlib.sha256(data).hexdigest()
    doc = _DOCUMENTS.get(key)
    if doc is None:
        try:
            doc = load_yaml(text)
        except YamlError as exc:
            raise ScenarioError(source, "", str(exc)) from None
        if len(_DOCUMENTS) > 256:
            _DOCUMENTS.clear()
        _DOCUMENTS[key] = doc
    return plain_copy(doc)


def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario file (a path, or the name of a shipped scenario).

    ``overrides`` (names as :meth:`Scenario.with_overrides` takes them) are applied to the
    document before it is validated (:func:`apply_overrides`), so they may add a field
    the file lacks."""
    p = scenario_file(path)
    try:
        raw = read_limited(p)
    except YamlError as exc:
        raise ScenarioError(str(path), "", str(exc)) from None
    except (OSError, ValueError) as exc:
        shipped = ""
        if isinstance(exc, FileNotFoundError) and not p.suffix:
            names = sorted(f.stem for f in SCENARIOS_DIR.glob("*.yaml"))
            shipped = f"; not a shipped scenario either (shipped: {', '.join(names)})"
        raise ScenarioError(str(path), "", f"cannot read file "
                                           f"({getattr(exc, 'strerror', None) or exc})"
                                           f"{shipped}") from None
    key = _validated_key(raw, p, overrides)
    hit = _VALIDATED.get(key) if key is not None else None
    if hit is not None and same_models(hit):
        return hit
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        if not overrides:
            sc = parse_scenario(raw, str(p), p.stem)
        else:
            src = f"{p}{_OVERRIDDEN}"
            sc = Scenario(**scenario_fields(apply_overrides(_document(raw, str(p)), overrides,
                                                            src), src, p.stem))
    for w in said:  # said again, as if not recorded
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    if key is not None and not said:  # a validation that warns is redone (and warns) each time
        if len(_VALIDATED) >= 64:
            _VALIDATED.pop(next(iter(_VALIDATED)))
        _VALIDATED[key] = sc
    return sc


#: validated scenarios by the file's path and bytes and the overrides (:func:`_validated_key`):
#: a repeated ``simulate(name, gain=...)`` validates a document once, not once per call
_VALIDATED: dict[tuple, Scenario] = {}


def _validated_key(raw: bytes, path: Path, overrides: Mapping[str, Any] | None
                   ) -> tuple | None:
    """The key of a validation: the file's resolved path (a robot path in it is relative to
    it), the sha256 of its bytes and the overrides as JSON (None when they are not plain
    JSON values: no memo)."""
    try:
        edits = json.dumps(dict(overrides or {}), sort_keys=True, allow_nan=True)
    except (TypeError, ValueError):
        return None
    try:
        here = os.getcwd()
    except OSError:  # the working folder is gone: no memo
        return None
    return (str(path.resolve()), hashlib.sha256(raw).hexdigest(), edits, here)


def scenario_file(path: str | Path) -> Path:
    """The file a scenario argument names: the path itself, or the shipped scenario of
    that name (a bare name with no such file)."""
    p = Path(path)
    if not p.exists() and not p.suffix and (SCENARIOS_DIR / f"{p}.yaml").is_file():
        return SCENARIOS_DIR / f"{p}.yaml"
    return p


def shipped_scenario_path(name: str) -> Path:
    """Path of a shipped scenario by name."""
    return SCENARIOS_DIR / f"{name}.yaml"
