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

import copy
import dataclasses
import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcectrl.closedloop.controller import (
    FORCE_AXES,
    LAWS,
    N_PARAMS,
    ORIENTATIONS,
    REFERENCE_PARAMS,
    Gains,
    task_dimension,
)
from forcectrl.closedloop.dynamics import (
    DYNAMICS_LAWS,
    Adapt,
    Composite,
    DynamicsSettings,
    parameter_metric,
)
from forcectrl.closedloop.environment import CompliantPlane, ContactFriction
from forcectrl.closedloop.pose import (
    Motion,
    best_pose,
    inverse_kinematics,
    position_limits,
    task_jacobian,
    wrap_angles,
)
from forcectrl.closedloop.references import ForceTeeth, LinearMotion
from forcectrl.io.errors import InputError
from forcectrl.io.exprs import eval_expr
from forcectrl.io.safeyaml import MAX_DEPTH, YamlError, load_yaml, read_limited, show
from forcectrl.model.loader import ModelError, RobotModel, is_model_name, is_model_path, load_model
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

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"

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
    "simulation": (("Ts", "duration"), ("substeps", "integrator")),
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

#: limits on what a scenario may ask for (a run beyond them could not finish or fit)
LIMITS = {
    "samples": 2_000_000,  # control samples, duration / Ts
    "substeps": 1000,  # integrator steps of the plant per sample
    "plant_steps": 50_000_000,  # integrator steps of a run, samples x substeps
    "log_bytes": 1 << 30,  # memory of the logged signals and the per-sample parameters
    "Ts_min": 1e-6,  # s
    "Ts_max": 1.0,  # s
}


def log_width(n: int) -> int:
    """Logged doubles per sample of an n-joint run: t, q, qd, p, p_d, f, f_d, u, theta_hat,
    xi, the orientation error e_O and the acting normal n_hat."""
    return 1 + 3 * n + 5 * 3 + 1 + 3 + 3 + 2  # and the trace and det of J J^T


def _bytes_per_sample(n: int) -> int:
    """Log and per-sample parameter memory (gains, references, plane) of an n-joint run."""
    return 8 * (log_width(n) + N_PARAMS + len(REFERENCE_PARAMS) + 7)


class ScenarioError(InputError):
    """A scenario that cannot be run, with the file, field path and reason."""

    def __init__(self, source: str, field: str, reason: str) -> None:
        self.source, self.field, self.reason = source, field, reason
        super().__init__(f"{source}: {field}: {reason}" if field else f"{source}: {reason}")


@dataclass(frozen=True)
class PlantSettings:
    """How the simulated plant differs from the controller's model (robustness studies).

    The controller keeps the nominal model; every field is optional and sweepable.
    """

    robot: str | None = None
    """Another generated model for the plant (same number of joints), or None."""
    payload_mass: float = 0.0
    """A point mass at the tool (kg), unknown to the controller."""
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where it sits, in the tool frame (m)."""
    inertia_scale: float = 1.0
    """Factor on the plant's B, C qd and g (all masses and inertias scaled)."""
    friction_scale: float = 1.0
    """Factor on the plant's friction torques."""
    force_noise_std: float = 0.0
    """Standard deviation of white noise on each force-sensor axis (N)."""
    seed: int = 0
    """Seed of the noise (reproducible bit for bit)."""
    force_delay: int = 0
    """Samples by which the controller's force reading lags."""
    position_delay: int = 0
    """Samples by which the controller's q, qd readings lag."""
    torque_limit: tuple[float, ...] | None = None
    """Saturation of each joint torque (N m, > 0), or None."""

    def vector(self, n: int) -> list[float]:
        """Run-time values: inertia and friction scales, payload mass and com, limits."""
        limits = self.torque_limit or (1e300,) * n
        return [self.inertia_scale, self.friction_scale, self.payload_mass,
                *self.payload_com, *limits]


@dataclass(frozen=True)
class ForceAxes:
    """Where the force loop of eqs. (13)-(16), (24)-(26) acts
    (:func:`forcectrl.closedloop.controller.reference_controller_step`) and, for ``estimated``, the
    plane fit's settings (:mod:`forcectrl.closedloop.surface`)."""

    mode: str = "all"
    """``all``: on the three axes (the paper); ``normal``: the force error projected on the
    plane's normal; ``estimated``: on a normal the controller estimates online."""
    normal0: tuple[float, float, float] | None = None
    """``normal``: the plane's normal (the scenario's); ``estimated``: the prior normal n0,
    the estimate before the contact (unit); None for ``all``."""
    memory: float = 2.0
    """``estimated``: the time (s) over which old readings fade, lambda = exp(-Ts / memory)."""
    tilt: float = 0.35
    """``estimated``: how far (rad, one standard deviation of the prior, < pi/2) the plane
    may be tilted from n0."""
    velocity: float = 1e-3
    """``estimated``: the speed (m/s) below which the sliding direction is trusted less
    (v0 of the friction's relation)."""
    position_noise: float = 1e-5
    """``estimated``: the tool point's uncertainty (m), the weight of the plane relation."""
    direction_noise: float = 1e-2
    """``estimated``: the uncertainty of the force and velocity directions (rad), the
    weight of the friction's relation."""
    compliance: float = 1e-4
    """``estimated``: the prior contact compliance theta0 (m/N); by default the law's own
    (theta0, 1 / k_hat), its standard deviation three times it."""
    normal0_source: str = "environment"
    """Where ``normal0`` came from: ``given`` (``controller.normal0``), ``desired force``
    (``estimated`` without it: the direction opposite ``force.peak``, what the controller
    knows; never the plane's true normal) or ``environment`` (``normal``: the scenario's
    plane)."""

    def vector(self) -> list[float]:
        """Run-time parameters after the posture
        (:data:`forcectrl.closedloop.surface.ESTIMATOR_PARAMS`):
        none for ``all``."""
        if self.mode == "all":
            return []
        return [*self.normal0, self.memory, self.tilt, self.velocity, self.position_noise,
                self.direction_noise, self.compliance]


@dataclass(frozen=True)
class Posture:
    """The null-space posture of a redundant arm: ``z = -kN qd + k (q - q)`` pulls the
    joints, in the null space of the task, towards ``q``."""

    q: tuple[float, ...]
    """The posture (rad, m), one value per joint."""
    k: float
    """Its stiffness (1/s^2); 0 leaves the null-space damping kN alone."""


@dataclass(frozen=True)
class JointStop:
    """A stop at a joint's position limits: a stiff one-sided spring-damper in the plant
    (:func:`forcectrl.closedloop.plant.plant_dynamics`)."""

    joint: int
    """The joint's index (from 0)."""
    lower: float
    """Its lower limit (rad, m; -1e300 where it has none)."""
    upper: float
    """Its upper limit."""
    stiffness: float
    """N m/rad (N/m): holds the joint's effort (or, without one, ten times its gravity
    torque at the start, at least 10 N m) within :data:`STOP_DEPTH`, or as stiff as the
    plant's step resolves, ``B_ii (0.9 / h)^2``, where that is softer."""
    damping: float
    """N m s/rad: critical, ``2 sqrt(stiffness B_ii(q0))``."""


#: the default slip velocity of the contact's friction law (m/s)
SLIP_VELOCITY = 1e-3
#: how far the effort limit presses a joint into its stop (rad or m)
STOP_DEPTH = 5e-4

#: largest delay, samples (the buffers are part of the compiled run's state)
MAX_DELAY = 1000
#: most values the two delay buffers may hold together (3 per force sample, 2 n per joint
#: sample): the buffers are state of the compiled run, whose build grows with them
#: (measured on smart3: 900 values, 16 s and 0.5 GB; 2700, 38 s and 1.3 GB; 9000, 63 s and
#: 3.6 GB)
MAX_DELAY_VALUES = 1500
#: largest plant.payload.mass, kg (the bound of a link's mass in a robot spec)
MAX_PAYLOAD = 1e7
#: largest controller.max_condition: past it J is numerically singular
MAX_CONDITION = 1e12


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
    """Task orientation: ``none`` (tool position, m = 3) or ``full`` (pose, m = 6)."""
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
    """The plant's integrator: ``auto`` (RK4 where it resolves the plant's modes, else
    the linearly implicit ROS2: :func:`forcectrl.closedloop.stiffness.plant_integrator`), ``rk4`` or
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
    force_axes: ForceAxes = ForceAxes()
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
        """Task dimension: 3 (position) or 6 (pose)."""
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
        return _parse_doc(apply_overrides(self.document, kw, src), src, self.name)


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
    doc = copy.deepcopy(document)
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


#: magnitudes a scenario's numbers may take, as an arm's in SI units (larger ones are a
#: unit mistake and lose all precision: ``sin(1e300)`` keeps no digit of the angle), by
#: kind: (bound, unit); ``modelgen.spec.LIMITS`` bounds a robot spec's the same way
MAGNITUDES = {"length": (1e4, "m"), "angle": (100.0, "rad"), "force": (1e8, "N"),
              "stiffness": (1e15, "N/m"), "time": (1e6, "s"), "torque": (1e10, "N m")}
#: the shortest time of a reference segment or tooth phase (the shortest Ts)
MIN_TIME = 1e-6


def _num(src: str, field: str, v: Any, positive: bool = False, nonneg: bool = False,
         kind: str | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | str):
        raise ScenarioError(src, field, f"expected a number, got {show(v)}")
    if isinstance(v, str) and len(v) > 64:
        raise ScenarioError(src, field, f"expected a number, got {show(v)}")
    try:
        x = float(v)
    except ValueError:
        if kind != "angle":
            raise ScenarioError(src, field, f"expected a number, got {show(v)}") from None
        try:  # an angle may be an expression of pi, as in a robot spec
            x = eval_expr(v)
        except ValueError as exc:
            raise ScenarioError(src, field, f"expected a number or an expression of pi, "
                                            f"got {show(v)} ({exc})") from None
    except OverflowError:
        raise ScenarioError(src, field, f"too large: {show(v, 40)}") from None
    if not math.isfinite(x):
        raise ScenarioError(src, field, f"must be finite, got {x}")
    if positive and x <= 0:
        raise ScenarioError(src, field, f"must be > 0, got {x}")
    if nonneg and x < 0:
        raise ScenarioError(src, field, f"must be >= 0, got {x}")
    if kind is not None:
        bound, unit = MAGNITUDES[kind]
        if abs(x) > bound:
            raise ScenarioError(src, field, f"{x:g} {unit} is beyond the {bound:g} {unit} of "
                                            f"any arm's task (SI units are expected)")
        if kind == "time" and positive and x < MIN_TIME:
            raise ScenarioError(src, field, f"{x:g} s is shorter than {MIN_TIME:g} s, the "
                                            f"shortest sample time")
    return x


def _vec(src: str, field: str, v: Any, n: int | None = 3,
         kind: str | None = None) -> tuple[float, ...]:
    if not isinstance(v, list) or (n is not None and len(v) != n) or len(v) > 64:
        raise ScenarioError(src, field, f"expected a list of {n or 'joint'} numbers, "
                                        f"got {show(v)}")
    return tuple(_num(src, f"{field}[{i}]", x, kind=kind) for i, x in enumerate(v))


def _section(src: str, doc: Any, key: str) -> Mapping[str, Any]:
    node = doc if key == "" else doc[key]
    req, opt = _SCHEMA[key]
    if not isinstance(node, Mapping):
        raise ScenarioError(src, key, f"expected a mapping, got {type(node).__name__}")
    for k in node:
        if k not in req + opt:
            name = show(k, 40) if not isinstance(k, str) else show(k, 40)[1:-1]
            raise ScenarioError(src, f"{key}.{name}" if key else name,
                                f"unknown key (allowed: {', '.join(sorted(req + opt))})")
    for k in req:
        if k not in node:
            raise ScenarioError(src, f"{key}.{k}" if key else k, "missing required field")
    return node


#: start configurations found in this process, by model, start point, seed and rpy (the
#: IK is deterministic; sweeps over gains re-parse the same start thousands of times)
_STARTS: dict[tuple, tuple[RobotModel, np.ndarray, tuple[float, ...]]] = {}


def _start_configuration(model: RobotModel, start: tuple, seed: tuple | None,
                         rpy: tuple | None, orientation: str = "none",
                         motion: Motion | None = None
                         ) -> tuple[np.ndarray, tuple[float, ...]]:
    """The start configuration and the seed it came from: the inverse kinematics from
    ``seed``, or without one the best of several seeded guesses
    (:func:`forcectrl.closedloop.pose.best_pose`) for the task's orientation and its
    ``motion`` (the stroke and the plane: ranked by the margin kept along it, links out of
    the way)."""
    key = (id(model), start, seed, rpy, orientation, motion)
    hit = _STARTS.get(key)
    if hit is not None and hit[0] is model:
        return hit[1].copy(), hit[2]
    if seed is not None:
        R_d = rpy_matrix(rpy) if rpy is not None else None
        q0 = inverse_kinematics(model, np.array(start), np.array(seed), R_d,
                                orientation=orientation)
        # a revolute joint found a whole turn outside its limits is the same place within
        # them (a joint within its limits is left as found)
        wrapped = wrap_angles(model, q0)
        lo, hi = position_limits(model)
        outside = (q0 < lo) | (q0 > hi)
        q0 = np.where(outside, wrapped, q0)
    else:
        best = best_pose(model, start, rpy, orientation=orientation, motion=motion)
        q0, seed = np.array(best.q), best.seed
    if len(_STARTS) > 4096:
        _STARTS.clear()
    _STARTS[key] = (model, q0, seed)
    return q0.copy(), seed


#: what a message's source says of a scenario edited by overrides
_OVERRIDDEN = " (with overrides)"


def _file_of(src: str) -> str:
    """The scenario file of a message's source (``src`` less :data:`_OVERRIDDEN`): the
    folder a relative path in it is read from, overrides or not."""
    return src[:-len(_OVERRIDDEN)] if src.endswith(_OVERRIDDEN) else src


def _robot_field(src: str, field: str, robot: Any) -> str:
    """A scenario's robot field (``robot``, ``plant.robot``): a name, or a folder path made
    absolute relative to the scenario file (with overrides too: they edit the file's
    document, whose paths stay the file's)."""
    problem = _robot_problem(robot)
    if problem:
        raise ScenarioError(src, field, f"{problem}, got {show(robot)}")
    base = Path(_file_of(src))
    if is_model_path(robot) and not Path(robot).is_absolute() and base.is_file():
        robot = str((base.parent / robot).resolve())  # relative to the scenario file
    return robot


def _load_robot(src: str, field: str, robot: str) -> RobotModel:
    """The model of a robot field, every failure named by that field."""
    try:
        return load_model(robot)
    except ModelError as exc:
        raise ScenarioError(src, field, str(exc)) from None
    except OSError as exc:
        raise ScenarioError(src, field, f"cannot be read ({exc.strerror or exc})") from None


def _robot_problem(robot: Any) -> str | None:
    """Why ``robot`` names no generated model (a name or a folder path), or None."""
    if not isinstance(robot, str) or not robot:
        return "expected a robot name or a model folder"
    if "\0" in robot or len(robot) > 4096:
        return "not a usable name or path (NUL character, or longer than 4096)"
    if is_model_path(robot):
        if any(len(part.encode("utf-8", "surrogatepass")) > 255 for part in Path(robot).parts):
            return "a folder name in the path is longer than 255 bytes"
        return None
    if not is_model_name(robot):
        return ("expected a robot name ([a-z][a-z0-9_]*, at most 64 characters) or a "
                "model folder path")
    return None


def parse_scenario(text: str | bytes, source: str = "<string>",
                   name: str = "scenario") -> Scenario:
    """Parse and validate scenario YAML (the schema is in the README).

    Raises
    ------
    ScenarioError
        Naming the source, the field and the reason.
    """
    return _parse_doc(_document(text, source), source, name)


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
    return copy.deepcopy(doc)


def _unit(src: str, field: str, v: Any) -> tuple[float, float, float]:
    x = np.array(_vec(src, field, v))
    big = float(np.max(np.abs(x)))
    size = big * float(np.linalg.norm(x / big)) if big > 0 else 0.0  # no overflow at 1e300
    if abs(size - 1) > 1e-9:
        raise ScenarioError(src, field, f"must be a unit vector, has norm {size:.6g}")
    return tuple(float(c) for c in x)  # type: ignore[return-value]


def _environment(src: str, env_s: Mapping) -> CompliantPlane:
    """The ``environment`` section: the plane of eq. (7) and its friction."""
    friction = None
    if "friction" in env_s:
        fr = env_s["friction"]
        if not isinstance(fr, Mapping) or set(fr) - {"coefficient", "slip_velocity"} or \
                "coefficient" not in fr:
            raise ScenarioError(src, "environment.friction",
                                f"expected a mapping of coefficient (and slip_velocity), got "
                                f"{show(fr)}")
        mu = _num(src, "environment.friction.coefficient", fr["coefficient"], nonneg=True)
        vs = _num(src, "environment.friction.slip_velocity",
                  fr.get("slip_velocity", SLIP_VELOCITY), positive=True)
        if mu > 10:
            raise ScenarioError(src, "environment.friction.coefficient",
                                f"{mu:g} is beyond the 10 of any surface")
        if not 1e-9 <= vs <= 10:
            raise ScenarioError(src, "environment.friction.slip_velocity",
                                f"must be 1e-9 ... 10 m/s, got {vs:g}")
        friction = ContactFriction(mu, vs)
    return CompliantPlane(_unit(src, "environment.normal", env_s["normal"]),
                          _vec(src, "environment.rest_point", env_s["rest_point"],
                               kind="length"),
                          _num(src, "environment.stiffness", env_s["stiffness"],
                               positive=True, kind="stiffness"), friction)


def _gains(src: str, c_s: Mapping) -> Gains:
    """The controller's law and gains."""
    law = c_s["law"]
    if not isinstance(law, str) or law not in LAWS:
        raise ScenarioError(src, "controller.law", f"must be one of {', '.join(LAWS)}, "
                                                   f"got {show(law)}")
    need = {"known_stiffness": ("k_hat",), "adaptive": ("lambda3", "gamma", "theta0")}
    for k in need.get(law, ()):
        if k not in c_s:
            raise ScenarioError(src, f"controller.{k}", f"required by the {law} law")
    g = {k: _num(src, f"controller.{k}", c_s[k], positive=True)
         for k in ("kP", "kD", "lambda1", "lambda2", "lambda3", "gamma", "k_hat", "theta0",
                   "kP_o", "kD_o", "kN")
         if k in c_s}
    return Gains(law=law, **g)


#: ``controller.estimator``: key -> (default or None for the law's, lower, upper bound, unit)
_ESTIMATOR = {"memory": (2.0, 1e-6, 1e6, "s"), "tilt": (0.35, 1e-6, 1.5, "rad"),
              "velocity": (1e-3, 1e-9, 10.0, "m/s"), "position_noise": (1e-5, 1e-12, 1.0, "m"),
              "direction_noise": (1e-2, 1e-9, 1.0, "rad"), "compliance": (None, 1e-15, 1.0, "m/N")}


def _force_axes(src: str, c_s: Mapping, env: CompliantPlane, gains: Gains,
                force: ForceTeeth) -> ForceAxes:
    """``controller.force_axes``, ``normal0`` and the normal estimator's settings. The
    estimated normal's prior is what the controller knows: ``normal0`` as given, else the
    direction opposite the desired force (the tool pushes along -n), never the plane's true
    normal, which the controller is not told."""
    mode = c_s.get("force_axes", "all")
    if not isinstance(mode, str) or mode not in FORCE_AXES:
        raise ScenarioError(src, "controller.force_axes", f"must be one of "
                                                          f"{', '.join(FORCE_AXES)}, got "
                                                          f"{show(mode)}")
    if mode != "estimated":
        for k in ("normal0", "estimator"):
            if k in c_s:
                raise ScenarioError(src, f"controller.{k}", "applies to force_axes: "
                                                            "estimated only")
        return ForceAxes(mode, None if mode == "all" else env.normal)
    if "normal0" in c_s:
        normal0, origin = _unit(src, "controller.normal0", c_s["normal0"]), "given"
    else:
        peak = np.asarray(force.peak, dtype=float)
        size = float(np.linalg.norm(peak))
        if not size > 0:
            raise ScenarioError(src, "controller.normal0", "required for force_axes: "
                                                           "estimated when force.peak is "
                                                           "zero (the prior normal is "
                                                           "otherwise the direction "
                                                           "opposite the desired force)")
        normal0, origin = tuple(float(x) + 0.0 for x in -peak / size), "desired force"
    es = c_s.get("estimator", {})
    if not isinstance(es, Mapping) or set(es) - set(_ESTIMATOR):
        raise ScenarioError(src, "controller.estimator", f"expected a mapping of "
                                                         f"{', '.join(_ESTIMATOR)}, got "
                                                         f"{show(es)}")
    law = {"adaptive": gains.theta0, "known_stiffness": 1 / gains.k_hat if gains.k_hat else 0}
    got = {}
    for k, (default, lo, hi, unit) in _ESTIMATOR.items():
        field = f"controller.estimator.{k}"
        x = _num(src, field, es[k], positive=True) if k in es else default
        if x is None:
            x = law.get(gains.law) or 1e-4
        if not lo <= x <= hi:
            raise ScenarioError(src, field, f"must be {lo:g} ... {hi:g} {unit}, got {x:g}")
        got[k] = x
    return ForceAxes(mode, normal0, **got, normal0_source=origin)


def _force(src: str, f_s: Mapping) -> tuple[ForceTeeth, float]:
    """The force teeth and the contact threshold."""
    teeth = f_s["teeth"]
    if isinstance(teeth, bool) or not isinstance(teeth, int) or not 0 <= teeth <= 10_000:
        raise ScenarioError(src, "force.teeth", f"must be a whole number 0..10000, "
                                                f"got {show(teeth)}")
    times = {k: _num(src, f"force.{k}", f_s.get(k, d), positive=True, kind="time")
             for k, d in (("rise", 1.0), ("hold", 0.5), ("fall", 1.0), ("rest", 0.5))}
    force = ForceTeeth(_vec(src, "force.peak", f_s["peak"], kind="force"), teeth, **times)
    thr = _num(src, "force.contact_threshold", f_s.get("contact_threshold", 1.0), positive=True,
               kind="force")
    return force, thr


def _simulation(src: str, sim_s: Mapping) -> tuple[float, float, int, bool, str]:
    """Ts, duration, substeps (and whether they were given) and the integrator."""
    Ts = _num(src, "simulation.Ts", sim_s["Ts"], positive=True)
    duration = _num(src, "simulation.duration", sim_s["duration"], positive=True)
    sub = sim_s.get("substeps", "auto")
    given = sub != "auto"
    sub = 4 if not given else sub  # auto: 4, or more where the contact needs them
    if isinstance(sub, bool) or not isinstance(sub, int) or not 1 <= sub <= LIMITS["substeps"]:
        raise ScenarioError(src, "simulation.substeps", f"must be auto or a whole number 1.."
                                                        f"{LIMITS['substeps']}, got {show(sub)}")
    if not LIMITS["Ts_min"] <= Ts <= LIMITS["Ts_max"]:
        raise ScenarioError(src, "simulation.Ts", f"must lie in [{LIMITS['Ts_min']:g}, "
                                                  f"{LIMITS['Ts_max']:g}] s, got {Ts:g}")
    if duration < Ts:
        raise ScenarioError(src, "simulation.duration", "shorter than one sample")
    samples = duration / Ts
    if samples > LIMITS["samples"]:
        raise ScenarioError(src, "simulation.duration",
                            f"{samples:.4g} samples (duration / Ts) exceed the limit of "
                            f"{LIMITS['samples']}: shorten the run or raise Ts")
    if samples * sub > LIMITS["plant_steps"]:
        raise ScenarioError(src, "simulation.substeps",
                            f"{samples * sub:.4g} plant steps (samples x substeps) exceed the "
                            f"limit of {LIMITS['plant_steps']:.3g}")
    integrator = sim_s.get("integrator", "auto")
    if integrator not in ("auto", "rk4", "rosenbrock"):
        raise ScenarioError(src, "simulation.integrator",
                            f"must be auto, rk4 or rosenbrock, got {show(integrator)}")
    _check_log_size(src, samples, 3)  # again with the arm's n once the model is loaded
    return Ts, duration, sub, given, integrator


def _check_start_outside(src: str, start: tuple, env: CompliantPlane, force: ForceTeeth,
                         thr: float) -> None:
    depth = float(np.array(env.normal) @ (np.array(start) - np.array(env.rest_point)))
    f_start, f_task = -depth * env.stiffness, max(float(np.linalg.norm(force.peak)), thr)
    if depth < 0 and f_start > f_task:
        raise ScenarioError(src, "start.point",
                            f"lies {-depth:.4g} m behind the surface (n^T (p - p0) = {depth:.4g}"
                            f"): the initial contact force k |n^T (p - p0)| = {f_start:.4g} N "
                            f"exceeds the largest force of the task ({f_task:.4g} N); start in "
                            f"free space, on the side the normal points to")


def _task(src: str, task_s: Mapping, c_s: Mapping, rpy: tuple | None, model: RobotModel
          ) -> str:
    """The task's orientation for this arm (default ``full`` from 6 joints), checked
    against the joints and the fields it needs."""
    n = model.n
    orientation = task_s.get("orientation")
    if orientation is not None and (not isinstance(orientation, str)
                                    or orientation not in ORIENTATIONS):
        raise ScenarioError(src, "task.orientation", f"must be one of "
                                                     f"{', '.join(ORIENTATIONS)}, got "
                                                     f"{show(orientation)}")
    if orientation is None:
        orientation = "full" if n >= 6 else "none"
    m = task_dimension(orientation)
    if n < m:
        raise ScenarioError(src, "task.orientation" if "orientation" in task_s else "robot",
                            f"the {orientation!r} task has m = {m} dimensions but "
                            f"{model.name} has {n} joints (n >= m needed)")
    if orientation != "none":
        if rpy is None:
            raise ScenarioError(src, "start.rpy", f"required by task.orientation: "
                                                  f"{orientation} (the desired tool "
                                                  f"orientation)")
        for k in ("kP_o", "kD_o"):
            if k not in c_s:
                raise ScenarioError(src, f"controller.{k}",
                                    f"required by task.orientation: {orientation}")
    if n > m and "kN" not in c_s:
        raise ScenarioError(src, "controller.kN", f"required for a redundant arm ({n} joints, "
                                                  f"a task of m = {m}): the null-space "
                                                  f"damping, > 0")
    return orientation


def _seed(src: str, start_s: Mapping, model: RobotModel) -> tuple[float, ...] | None:
    if "seed" not in start_s:
        return None
    seed = _vec(src, "start.seed", start_s["seed"], None)
    if len(seed) != model.n:
        raise ScenarioError(src, "start.seed", f"expected {model.n} joint values, got "
                                               f"{len(seed)}")
    for i, (x, j) in enumerate(zip(seed, model.manifest["chain"]["joints"], strict=True)):
        _num(src, f"start.seed[{i}]", x,
             kind="length" if j.get("type") == "prismatic" else "angle")
    return seed


def task_motion(motion: LinearMotion, env: CompliantPlane) -> Motion:
    """What a start without ``start.seed`` is chosen for
    (:func:`forcectrl.closedloop.pose.find_poses`): ten points along the stroke and the
    plane the tool presses on."""
    return Motion.along(motion.start, motion.displacement, (env.normal, env.rest_point))


def _start(src: str, model: RobotModel, start: tuple, seed: tuple | None, rpy: tuple | None,
           orientation: str, max_cond: float, motion: Motion | None = None
           ) -> tuple[np.ndarray, tuple[float, ...]]:
    """The start configuration by inverse kinematics, checked to be regular."""
    aim = rpy if orientation != "none" else None
    what = (f"start point {list(start)} with rpy {list(rpy)}" if aim is not None
            else f"start point {list(start)}")
    try:
        q0, seed = _start_configuration(model, start, seed, aim, orientation, motion)
    except ValueError as exc:
        where = f"from seed {list(seed)}" if seed is not None else "(no start.seed given)"
        raise ScenarioError(src, "start.rpy" if aim is not None else "start.point",
                            f"unreachable {what} {where}: {exc}") from None
    cond = np.linalg.cond(task_jacobian(model, q0, orientation))
    if not cond <= max_cond:
        raise ScenarioError(src, "start" if aim is not None else "start.point",
                            f"the start configuration q = {np.round(q0, 6).tolist()} is "
                            f"singular for the {orientation if aim else 'point'} task "
                            f"(cond(J) = {cond:.3g} > controller.max_condition = "
                            f"{max_cond:.3g})")
    return q0, seed


def _posture(src: str, c_s: Mapping, model: RobotModel, m: int, q0: np.ndarray,
             gains: Gains) -> Posture | None:
    """``controller.posture`` of a redundant arm; by default the start configuration,
    critically damped with the null-space damping (k = kN^2 / 4)."""
    n = model.n
    if "posture" in c_s and n <= m:
        raise ScenarioError(src, "controller.posture", f"applies to a redundant arm only "
                                                       f"(n = {n} joints, a task of m = {m})")
    if n <= m:
        return None
    ps = c_s.get("posture", {})
    if not isinstance(ps, Mapping) or set(ps) - {"q", "k"}:
        raise ScenarioError(src, "controller.posture", f"expected a mapping of q and k, got "
                                                       f"{show(ps)}")
    q = tuple(float(x) for x in q0)
    if "q" in ps:
        q = _vec(src, "controller.posture.q", ps["q"], None)
        if len(q) != n:
            raise ScenarioError(src, "controller.posture.q", f"expected {n} joint values, "
                                                             f"got {len(q)}")
        for i, (x, j) in enumerate(zip(q, model.manifest["chain"]["joints"], strict=True)):
            _num(src, f"controller.posture.q[{i}]", x,
                 kind="length" if j.get("type") == "prismatic" else "angle")
    k = (_num(src, "controller.posture.k", ps["k"], nonneg=True) if "k" in ps
         else gains.kN ** 2 / 4)
    return Posture(q, k)


def _parse_doc(doc: Any, src: str, name: str) -> Scenario:
    """Validate a scenario mapping (from YAML, or edited by overrides): the sections in
    turn, then the robot and what depends on it (task, start, posture, plant)."""
    top = _section(src, doc, "")
    env_s, start_s, mot_s, f_s, c_s, sim_s = (
        _section(src, doc, k) for k in ("environment", "start", "motion", "force",
                                        "controller", "simulation"))
    robot = _robot_field(src, "robot", top["robot"])
    env = _environment(src, env_s)
    gains = _gains(src, c_s)
    force, thr = _force(src, f_s)
    axes = _force_axes(src, c_s, env, gains, force)
    task_s = _section(src, doc, "task") if "task" in top else {}
    rpy = _vec(src, "start.rpy", start_s["rpy"], kind="angle") if "rpy" in start_s else None
    max_cond = _num(src, "controller.max_condition", c_s.get("max_condition", 1e6),
                    positive=True)
    if not 1 <= max_cond <= MAX_CONDITION:
        raise ScenarioError(src, "controller.max_condition", f"must be 1 ... {MAX_CONDITION:g} "
                                                             f"(cond(J) >= 1; past "
                                                             f"{MAX_CONDITION:g} J is singular "
                                                             f"in double precision), got "
                                                             f"{max_cond:g}")
    Ts, duration, sub, given, integrator = _simulation(src, sim_s)
    start = _vec(src, "start.point", start_s["point"], kind="length")
    _check_start_outside(src, start, env, force, thr)
    motion = LinearMotion(start, _vec(src, "motion.displacement", mot_s["displacement"],
                                      kind="length"),
                          _num(src, "motion.duration", mot_s["duration"], positive=True,
                               kind="time"))
    model = _load_robot(src, "robot", robot)
    _check_log_size(src, duration / Ts, model.n)
    orientation = _task(src, task_s, c_s, rpy, model)
    q0, seed = _start(src, model, start, _seed(src, start_s, model), rpy, orientation,
                      max_cond, task_motion(motion, env))
    posture = _posture(src, c_s, model, task_dimension(orientation), q0, gains)
    if posture is not None:
        gains = dataclasses.replace(gains, kq=posture.k)
    plant, arm = _plant(src, doc, top, model)
    stops = _joint_stops(src, doc, top, arm, plant, q0, Ts / sub)
    dyn = _dynamics(src, c_s, model, q0) if "dynamics" in c_s else None
    if dyn is not None:
        _check_log_size(src, duration / Ts, model.n, dynamics=True)
    return Scenario(name, _file_of(src), robot, env, orientation, start,
                    None if rpy is None else tuple(rpy), seed, tuple(q0.tolist()), motion,
                    force, thr, gains, max_cond, Ts, sub, integrator, duration, plant,
                    copy.deepcopy(dict(doc)), given, axes, posture, stops, dyn, model, arm)


def _mapping(src: str, field: str, v: Any, keys: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise ScenarioError(src, field, f"expected a mapping, got {show(v)}")
    for k in v:
        if k not in keys:
            raise ScenarioError(src, f"{field}.{show(k, 40).strip(chr(39))}",
                                f"unknown key (allowed: {', '.join(sorted(keys))})")
    return v


def _flag(src: str, field: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ScenarioError(src, field, f"expected true or false, got {show(v)}")
    return v


def _adapt(src: str, d_s: Mapping, n: int) -> Adapt:
    """``controller.dynamics.adapt``: the links (from 1; all by default) and groups."""
    field = "controller.dynamics.adapt"
    a_s = _mapping(src, field, d_s.get("adapt", {}), _NESTED[("controller", "dynamics",
                                                              "adapt")])
    links = a_s.get("links", list(range(1, n + 1)))
    if (not isinstance(links, list) or not links or len(set(map(str, links))) != len(links)
            or not all(isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= n
                       for i in links)):
        raise ScenarioError(src, f"{field}.links", f"expected a list of distinct link "
                                                   f"numbers 1 ... {n}, got {show(links)}")
    groups = {k: _flag(src, f"{field}.{k}", a_s[k]) for k in ("inertial", "rotor", "friction")
              if k in a_s}
    return Adapt(tuple(sorted(i - 1 for i in links)), **groups)


def _damping(src: str, v: Any, model: RobotModel, q0: np.ndarray
             ) -> tuple[tuple[tuple[float, ...], ...], float | None]:
    """K_D: ``kd B_hat(q0)`` for a number kd (1/s), or a symmetric positive definite n x n
    matrix (N m s/rad)."""
    field, n = "controller.dynamics.kd", model.n
    if not isinstance(v, list):
        kd = _bounded_num(src, field, v)
        return tuple(map(tuple, (kd * np.asarray(model.B(q0))).tolist())), kd
    if len(v) != n or not all(isinstance(r, list) and len(r) == n for r in v):
        raise ScenarioError(src, field, f"expected a number (1/s) or {n} rows of {n} numbers, "
                                        f"got {show(v)}")
    K = np.array([[_num(src, f"{field}[{i}][{j}]", x, kind="torque") for j, x in enumerate(r)]
                  for i, r in enumerate(v)])
    if not np.allclose(K, K.T, rtol=1e-12, atol=0) or np.linalg.eigvalsh(K).min() <= 0:
        raise ScenarioError(src, field, "the matrix must be symmetric positive definite")
    return tuple(map(tuple, K.tolist())), None


#: bounds of ``controller.dynamics``' numbers: past them no sampled loop holds them (a rate
#: of 1e9 1/s is a nanosecond; the gains are dimensionless or per second)
_DYNAMICS_BOUNDS = {"gamma": 1e12, "lambda": 1e9, "kd": 1e9, "kappa": 1e12, "filter": 1e9}


def _bounded_num(src: str, field: str, v: Any) -> float:
    x = _num(src, field, v, positive=True)
    bound = _DYNAMICS_BOUNDS[field.rsplit(".", 1)[-1]]
    if x > bound:
        raise ScenarioError(src, field, f"{x:g} is beyond {bound:g}, more than any sampled "
                                        f"loop can hold (a unit mistake?)")
    return x


def _dynamics(src: str, c_s: Mapping, model: RobotModel, q0: np.ndarray) -> DynamicsSettings:
    """``controller.dynamics``: the Slotine-Li loop's gains, law and adapted set."""
    field = "controller.dynamics"
    d_s = _mapping(src, field, c_s["dynamics"], _NESTED[("controller", "dynamics")])
    for k in ("lambda", "kd"):
        if k not in d_s:
            raise ScenarioError(src, f"{field}.{k}", "missing required field")
    law = d_s.get("law", "logdet")
    if not isinstance(law, str) or law not in DYNAMICS_LAWS:
        raise ScenarioError(src, f"{field}.law", f"must be one of {', '.join(DYNAMICS_LAWS)}, "
                                                 f"got {show(law)}")
    if "regressor_sl" not in model.functions:
        raise ScenarioError(src, field, f"{model.folder} has no Slotine-Li regressor "
                                        f"(regressor_sl): regenerate it with this modelgen")
    if model.parameters.values.size != 13 * model.n:
        raise ScenarioError(src, field, f"{model.folder} has a transmission (motors behind "
                                        f"gears): its motors' parameters are not adapted yet")
    comp = None
    if "composite" in d_s:
        c = _mapping(src, f"{field}.composite", d_s["composite"], ("kappa", "filter"))
        if "kappa" not in c:
            raise ScenarioError(src, f"{field}.composite.kappa", "missing required field")
        comp = Composite(_bounded_num(src, f"{field}.composite.kappa", c["kappa"]),
                         _bounded_num(src, f"{field}.composite.filter", c.get("filter", 5.0)))
    eps = _num(src, f"{field}.epsilon", d_s.get("epsilon", 0.01), positive=True)
    if eps >= 1:
        raise ScenarioError(src, f"{field}.epsilon", f"must be below 1 (L >= epsilon L(0)), "
                                                     f"got {eps:g}")
    K_D, kd = _damping(src, d_s["kd"], model, q0)
    dyn = DynamicsSettings(law, _bounded_num(src, f"{field}.gamma", d_s.get("gamma", 1.0)),
                           _bounded_num(src, f"{field}.lambda", d_s["lambda"]), K_D, kd,
                           _adapt(src, d_s, model.n), comp, eps)
    a = dyn.adapt
    if law != "none" and not (a.inertial or a.rotor or a.friction):
        raise ScenarioError(src, f"{field}.adapt", f"adapts nothing, so the {law} law has "
                                                   f"nothing to do (law: none)")
    try:
        parameter_metric(dyn, model.parameters.values)
    except ModelError as exc:
        raise ScenarioError(src, f"{field}.adapt", str(exc)) from None
    return dyn


def _whole(src: str, field: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ScenarioError(src, field, f"must be a whole number {lo}..{hi}, got {show(v)}")
    return v


def _plant(src: str, doc: Any, top: Mapping, model: RobotModel
           ) -> tuple[PlantSettings | None, RobotModel]:
    """The ``plant`` section (None when absent), and the arm the plant is (``plant.robot``'s
    model, loaded here once, or the controller's model)."""
    if "plant" not in top:
        return None, model
    n = model.n
    ps = _section(src, doc, "plant")
    robot = ps.get("robot")
    arm = model  # the arm the plant is: its limits are the physical ones
    if robot is not None:
        robot = _robot_field(src, "plant.robot", robot)
        arm = other = _load_robot(src, "plant.robot", robot)
        if other.n != n:
            raise ScenarioError(src, "plant.robot", f"has {other.n} joints, the controller's "
                                                    f"model {n}")
    mass, com = 0.0, (0.0, 0.0, 0.0)
    if "payload" in ps:
        pl = ps["payload"]
        if not isinstance(pl, Mapping) or set(pl) - {"mass", "com"} or "mass" not in pl:
            raise ScenarioError(src, "plant.payload", f"expected a mapping with mass and "
                                                      f"optional com, got {show(pl)}")
        mass = _num(src, "plant.payload.mass", pl["mass"], nonneg=True)
        if mass > MAX_PAYLOAD:
            raise ScenarioError(src, "plant.payload.mass", f"{mass:g} kg is beyond the "
                                                           f"{MAX_PAYLOAD:g} kg of any payload "
                                                           f"(SI units are expected)")
        com = _vec(src, "plant.payload.com", pl.get("com", [0, 0, 0]), kind="length")
    limits = None
    if "torque_limit" in ps:
        v = ps["torque_limit"]
        if v == "model":
            limits = _model_efforts(src, arm)
        else:
            limits = (tuple(_num(src, "plant.torque_limit", v, positive=True, kind="torque")
                            for _ in range(n))
                      if not isinstance(v, list) else _vec(src, "plant.torque_limit", v, n,
                                                           kind="torque"))
        if any(x <= 0 for x in limits):
            raise ScenarioError(src, "plant.torque_limit", "every limit must be > 0")
    fd = _whole(src, "plant.force_delay", ps.get("force_delay", 0), 0, MAX_DELAY)
    pd = _whole(src, "plant.position_delay", ps.get("position_delay", 0), 0, MAX_DELAY)
    held = 3 * fd + 2 * n * pd
    if held > MAX_DELAY_VALUES:
        raise ScenarioError(src, "plant.force_delay" if 3 * fd >= 2 * n * pd else
                            "plant.position_delay",
                            f"the delay buffers would hold 3 x {fd} + 2 x {n} x {pd} = {held} "
                            f"values in the compiled run's state; at most {MAX_DELAY_VALUES} "
                            f"fit (building the run takes about 0.1 GB + 0.45 MB and 17 ms "
                            f"per value: {0.1 + 0.00045 * held:.1f} GB here)")
    return PlantSettings(
        robot=robot, payload_mass=mass, payload_com=tuple(com),
        inertia_scale=_num(src, "plant.inertia_scale", ps.get("inertia_scale", 1.0),
                           positive=True),
        friction_scale=_num(src, "plant.friction_scale", ps.get("friction_scale", 1.0),
                            nonneg=True),
        force_noise_std=_num(src, "plant.force_noise_std", ps.get("force_noise_std", 0.0),
                             nonneg=True, kind="force"),
        seed=_whole(src, "plant.seed", ps.get("seed", 0), 0, 2**63 - 1),
        force_delay=fd, position_delay=pd, torque_limit=limits), arm


def _joint_stops(src: str, doc: Any, top: Mapping, arm: RobotModel,
                 plant: PlantSettings | None, q0: np.ndarray, h: float
                 ) -> tuple[JointStop, ...]:
    """``plant.joint_stops``: by default on when the plant's arm has position limits, a
    stop at every joint that has one (:class:`JointStop`), no stiffer than the plant's
    step h resolves (``h sqrt(k / B_ii) <= 0.9``: a light wrist's stop is softer than
    :data:`STOP_DEPTH` under its effort rather than a run's cost)."""
    ps = _section(src, doc, "plant") if "plant" in top else {}
    limits = arm.joint_limits
    limited = [i for i, j in enumerate(arm.joint_names)
               if "lower" in limits.get(j, {}) or "upper" in limits.get(j, {})]
    on = ps.get("joint_stops", bool(limited))
    if not isinstance(on, bool):
        raise ScenarioError(src, "plant.joint_stops", f"must be true or false, got {show(on)}")
    if on and not limited:
        raise ScenarioError(src, "plant.joint_stops", f"true, but the plant's arm {arm.name} "
                                                      f"has no position limits to stop at")
    if not on:
        return ()
    _check_start_within_stops(src, arm, limited, q0)
    scale = plant.inertia_scale if plant is not None else 1.0
    B, g = scale * arm.B(q0), arm.g(q0)
    out = []
    for i in limited:
        lim = limits[arm.joint_names[i]]
        effort = lim.get("effort") or max(10 * abs(float(g[i])), 10.0)
        k = min(float(effort) / STOP_DEPTH, float(B[i, i]) * (0.9 / h) ** 2)
        out.append(JointStop(i, float(lim.get("lower", -1e300)), float(lim.get("upper", 1e300)),
                             k, 2 * math.sqrt(k * float(B[i, i]))))
    return tuple(out)


def _check_start_within_stops(src: str, arm: RobotModel, limited: list[int],
                              q0: np.ndarray) -> None:
    """A start configuration outside a joint's stops is refused: the stop would throw the
    arm at t = 0 (2.8e4 N m on a 7-joint arm) before the task begins."""
    lo, hi = position_limits(arm)
    for i in limited:
        if not lo[i] <= q0[i] <= hi[i]:
            raise ScenarioError(src, "start", f"the start configuration puts joint "
                                              f"{arm.joint_names[i]} at {q0[i]:.6g}, outside "
                                              f"its limits [{lo[i]:g}, {hi[i]:g}]: its stop would "
                                              f"throw the arm at t = 0; give start.seed near "
                                              f"a solution within the limits (forcectrl pose "
                                              f"lists them) or another start")


def _model_efforts(src: str, arm: RobotModel) -> tuple[float, ...]:
    """``plant.torque_limit: model``: the effort limit of every joint of the plant's arm."""
    limits = arm.joint_limits
    missing = [j for j in arm.joint_names if "effort" not in limits.get(j, {})]
    if missing:
        raise ScenarioError(src, "plant.torque_limit",
                            f"'model' needs an effort limit for every joint of {arm.name}; "
                            f"{', '.join(missing)} {'has' if len(missing) == 1 else 'have'} "
                            f"none (a URDF's <limit effort>, or limits.effort in a DH spec)")
    return tuple(float(limits[j]["effort"]) for j in arm.joint_names)


def _check_log_size(src: str, samples: float, n: int, dynamics: bool = False) -> None:
    # the adaptation logs theta_hat (13 n) and s (n) too, and takes its gains per sample
    need = samples * (_bytes_per_sample(n) + (8 * (15 * n + n * n + 5) if dynamics else 0))
    if need > LIMITS["log_bytes"]:
        raise ScenarioError(src, "simulation.duration",
                            f"the logs would take {need / 2**20:.0f} MiB "
                            f"(limit {LIMITS['log_bytes'] / 2**20:.0f} MiB)")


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
    if not overrides:
        return parse_scenario(raw, str(p), p.stem)
    doc = _document(raw, str(p))
    src = f"{p}{_OVERRIDDEN}"
    return _parse_doc(apply_overrides(doc, overrides, src), src, p.stem)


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
