"""A scenario's robot fields, its ``plant`` section (payload, scales, noise, delays, torque
limits), the plant's joint stops and the ``controller.dynamics`` section."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from forcectrl.closedloop.dynamics import (
    DYNAMICS_LAWS,
    Adapt,
    Composite,
    DynamicsSettings,
    parameter_metric,
)
from forcectrl.closedloop.fields import (
    _bounded_num,
    _file_of,
    _flag,
    _mapping,
    _num,
    _section,
    _vec,
    _whole,
)
from forcectrl.closedloop.overrides import _NESTED
from forcectrl.closedloop.pose import (
    position_limits,
)
from forcectrl.closedloop.settings import (
    MAX_DELAY,
    MAX_DELAY_VALUES,
    MAX_PAYLOAD,
    STOP_DEPTH,
    JointStop,
    PlantSettings,
    ScenarioError,
)
from forcectrl.io.safeyaml import show
from forcectrl.model.loader import ModelError, RobotModel, is_model_name, is_model_path, load_model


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


def same_models(sc: Any) -> bool:
    """Whether looking a validated scenario's robots up again gives the models it holds
    (:func:`forcectrl.closedloop.scenario.load_scenario`'s memo: a folder regenerated,
    damaged or gone since gives another model, or fails, and the scenario is validated
    again)."""
    try:
        if _load_robot("", "robot", sc.robot) is not sc.model:
            return False
        arm = sc.plant.robot if sc.plant is not None and sc.plant.robot else None
        return arm is None or _load_robot("", "plant.robot", arm) is sc.arm
    except ScenarioError:
        return False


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
