"""Scenario files: robot, environment, task, controller and simulation settings.

A scenario is YAML, validated as strictly as a robot spec: unknown keys, missing fields,
non-finite numbers, non-positive gains or stiffness and an unreachable start point are
reported with the file, the field path and the reason (:class:`ScenarioError`).

Examples
--------
>>> from forcectrl.scenario import load_scenario, shipped_scenario_path
>>> sc = load_scenario(shipped_scenario_path("paper_adaptive"))
>>> sc.gains.law, sc.Ts
('adaptive', 0.001)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from forcectrl.controller import LAWS, Gains
from forcectrl.environment import CompliantPlane
from forcectrl.model import ModelError, RobotModel, load_model
from forcectrl.references import ForceTeeth, LinearMotion

__all__ = [
    "SCENARIOS_DIR",
    "Scenario",
    "ScenarioError",
    "inverse_kinematics",
    "load_scenario",
    "parse_scenario",
    "shipped_scenario_path",
]

SCENARIOS_DIR = Path(__file__).resolve().parent / "scenarios"

_SCHEMA: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "": (("robot", "environment", "start", "motion", "force", "controller", "simulation"), ()),
    "environment": (("normal", "rest_point", "stiffness"), ()),
    "start": (("point", "seed"), ()),
    "motion": (("displacement", "duration"), ()),
    "force": (("peak", "teeth"), ("contact_threshold", "rise", "hold", "fall", "rest")),
    "controller": (("law", "kP", "kD", "lambda1", "lambda2"),
                   ("lambda3", "gamma", "k_hat", "theta0", "max_condition")),
    "simulation": (("Ts", "duration"), ("substeps",)),
}


class ScenarioError(ValueError):
    """A scenario that cannot be run, with the file, field path and reason."""

    def __init__(self, source: str, field: str, reason: str) -> None:
        self.source, self.field, self.reason = source, field, reason
        super().__init__(f"{source}: {field}: {reason}" if field else f"{source}: {reason}")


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
    start_point: tuple[float, float, float]
    """Start position of the tool point (m); the arm starts at rest there."""
    ik_seed: tuple[float, ...]
    """Seed of the inverse kinematics for the start configuration."""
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
    """RK4 steps of the plant per sample."""
    duration: float
    """Simulated time (s)."""

    @property
    def steps(self) -> int:
        """Number of control samples."""
        return round(self.duration / self.Ts)

    def with_overrides(self, **kw: Any) -> Scenario:
        """A copy with fields replaced: scenario fields, gain fields or ``stiffness``."""
        gains = {k: kw.pop(k) for k in list(kw) if k in Gains.__dataclass_fields__}
        env = {k: kw.pop(k) for k in list(kw) if k in ("stiffness", "normal", "rest_point")}
        out = replace(self, **kw)
        if gains:
            out = replace(out, gains=replace(out.gains, **gains))
        if env:
            out = replace(out, environment=replace(out.environment, **env))
        return out


def _num(src: str, field: str, v: Any, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | str):
        raise ScenarioError(src, field, f"expected a number, got {v!r}")
    try:
        x = float(v)
    except ValueError:
        raise ScenarioError(src, field, f"expected a number, got {v!r}") from None
    if not math.isfinite(x):
        raise ScenarioError(src, field, f"must be finite, got {x}")
    if positive and x <= 0:
        raise ScenarioError(src, field, f"must be > 0, got {x}")
    if nonneg and x < 0:
        raise ScenarioError(src, field, f"must be >= 0, got {x}")
    return x


def _vec(src: str, field: str, v: Any, n: int | None = 3) -> tuple[float, ...]:
    if not isinstance(v, list) or (n is not None and len(v) != n):
        raise ScenarioError(src, field, f"expected a list of {n} numbers, got {v!r}")
    return tuple(_num(src, f"{field}[{i}]", x) for i, x in enumerate(v))


def _section(src: str, doc: Any, key: str) -> Mapping[str, Any]:
    node = doc if key == "" else doc[key]
    req, opt = _SCHEMA[key]
    if not isinstance(node, Mapping):
        raise ScenarioError(src, key, f"expected a mapping, got {type(node).__name__}")
    for k in node:
        if k not in req + opt:
            raise ScenarioError(src, f"{key}.{k}" if key else str(k),
                                f"unknown key (allowed: {', '.join(sorted(req + opt))})")
    for k in req:
        if k not in node:
            raise ScenarioError(src, f"{key}.{k}" if key else k, "missing required field")
    return node


def inverse_kinematics(model: RobotModel, target: np.ndarray, seed: np.ndarray,
                       tol: float = 1e-12, max_iter: int = 100) -> np.ndarray:
    """Newton iterations on fk(q) = target from ``seed`` (least squares for n != 3).

    Raises
    ------
    ValueError
        If the iteration does not reach ``target`` (an unreachable point or a singular
        Jacobian on the way).
    """
    q = np.array(seed, dtype=float)
    for _ in range(max_iter):
        err = target - model.fk(q)
        if np.linalg.norm(err) < tol:
            return q
        J = model.J(q)
        if np.linalg.cond(J) > 1e10:
            raise ValueError(f"singular Jacobian at q = {np.round(q, 6).tolist()}")
        step = np.linalg.lstsq(J, err, rcond=None)[0]
        q = q + step * min(1.0, 0.5 / max(np.linalg.norm(step), 1e-300))
    raise ValueError(f"Newton did not converge (residual {np.linalg.norm(err):.3g} m "
                     f"after {max_iter} iterations)")


def parse_scenario(text: str, source: str = "<string>", name: str = "scenario") -> Scenario:
    """Parse and validate scenario YAML (see the shipped files for the schema)."""
    src = source
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(src, "", f"invalid YAML: {exc}") from None
    top = _section(src, doc, "")
    env_s, start_s, mot_s, f_s, c_s, sim_s = (
        _section(src, doc, k) for k in ("environment", "start", "motion", "force",
                                        "controller", "simulation"))
    robot = top["robot"]
    if not isinstance(robot, str) or not robot:
        raise ScenarioError(src, "robot", f"expected a robot name, got {robot!r}")
    normal = np.array(_vec(src, "environment.normal", env_s["normal"]))
    if abs(np.linalg.norm(normal) - 1) > 1e-9:
        raise ScenarioError(src, "environment.normal",
                            f"must be a unit vector, has norm {np.linalg.norm(normal):.6g}")
    env = CompliantPlane(tuple(normal), _vec(src, "environment.rest_point", env_s["rest_point"]),
                         _num(src, "environment.stiffness", env_s["stiffness"], positive=True))
    law = c_s["law"]
    if law not in LAWS:
        raise ScenarioError(src, "controller.law", f"must be one of {', '.join(LAWS)}, "
                                                   f"got {law!r}")
    need = {"known_stiffness": ("k_hat",), "adaptive": ("lambda3", "gamma", "theta0")}
    for k in need.get(law, ()):
        if k not in c_s:
            raise ScenarioError(src, f"controller.{k}", f"required by the {law} law")
    g = {k: _num(src, f"controller.{k}", c_s[k], positive=True)
         for k in ("kP", "kD", "lambda1", "lambda2", "lambda3", "gamma", "k_hat", "theta0")
         if k in c_s}
    gains = Gains(law=law, **g)
    max_cond = _num(src, "controller.max_condition", c_s.get("max_condition", 1e6),
                    positive=True)
    teeth = f_s["teeth"]
    if isinstance(teeth, bool) or not isinstance(teeth, int) or teeth < 0:
        raise ScenarioError(src, "force.teeth", f"must be a whole number >= 0, got {teeth!r}")
    times = {k: _num(src, f"force.{k}", f_s.get(k, d), positive=True)
             for k, d in (("rise", 1.0), ("hold", 0.5), ("fall", 1.0), ("rest", 0.5))}
    force = ForceTeeth(_vec(src, "force.peak", f_s["peak"]), teeth, **times)
    thr = _num(src, "force.contact_threshold", f_s.get("contact_threshold", 1.0), positive=True)
    Ts = _num(src, "simulation.Ts", sim_s["Ts"], positive=True)
    duration = _num(src, "simulation.duration", sim_s["duration"], positive=True)
    sub = sim_s.get("substeps", 4)
    if isinstance(sub, bool) or not isinstance(sub, int) or sub < 1:
        raise ScenarioError(src, "simulation.substeps", f"must be a whole number >= 1, "
                                                        f"got {sub!r}")
    if duration < Ts:
        raise ScenarioError(src, "simulation.duration", "shorter than one sample")
    start = _vec(src, "start.point", start_s["point"])
    motion = LinearMotion(start, _vec(src, "motion.displacement", mot_s["displacement"]),
                          _num(src, "motion.duration", mot_s["duration"], positive=True))
    try:
        model = load_model(robot)
    except ModelError as exc:
        raise ScenarioError(src, "robot", str(exc)) from None
    if model.n != 3:
        raise ScenarioError(src, "robot", f"the controller needs a 3-joint arm (square J), "
                                          f"{robot} has {model.n} joints")
    seed = _vec(src, "start.seed", start_s["seed"], None)
    if len(seed) != model.n:
        raise ScenarioError(src, "start.seed", f"expected {model.n} joint values, "
                                               f"got {len(seed)}")
    try:
        q0 = inverse_kinematics(model, np.array(start), np.array(seed))
    except ValueError as exc:
        raise ScenarioError(src, "start.point", f"unreachable start point {list(start)} "
                                                f"from seed {list(seed)}: {exc}") from None
    cond = np.linalg.cond(model.J(q0))
    if cond > max_cond:
        raise ScenarioError(src, "start.point", f"the start configuration is singular "
                                                f"(cond(J) = {cond:.3g} > {max_cond:.3g})")
    return Scenario(name, src, robot, env, start, seed, tuple(q0.tolist()), motion, force,
                    thr, gains, max_cond, Ts, sub, duration)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (a path, or the name of a shipped scenario)."""
    p = Path(path)
    if not p.exists() and not p.suffix and (SCENARIOS_DIR / f"{p}.yaml").is_file():
        p = SCENARIOS_DIR / f"{p}.yaml"
    try:
        text = p.read_text()
    except OSError as exc:
        raise ScenarioError(str(p), "", f"cannot read file ({exc.strerror})") from None
    return parse_scenario(text, str(p), p.stem)


def shipped_scenario_path(name: str) -> Path:
    """Path of a shipped scenario by name."""
    return SCENARIOS_DIR / f"{name}.yaml"
