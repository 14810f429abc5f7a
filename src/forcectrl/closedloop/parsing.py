"""A scenario document validated section by section into the keyword arguments of
:class:`~forcectrl.closedloop.scenario.Scenario` (:func:`scenario_fields`): the
environment, the gains, the force teeth and axes, the simulation, the task, the start
configuration and the posture; the plant and the adaptation in
:mod:`~forcectrl.closedloop.parse_plant`."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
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
from forcectrl.closedloop.environment import CompliantPlane, ContactFriction
from forcectrl.closedloop.fields import _file_of, _num, _section, _unit, _vec
from forcectrl.closedloop.layout import log_width
from forcectrl.closedloop.overrides import plain_copy
from forcectrl.closedloop.parse_plant import (
    _dynamics,
    _joint_stops,
    _load_robot,
    _plant,
    _robot_field,
)
from forcectrl.closedloop.pose import (
    Motion,
    best_pose,
    inverse_kinematics,
    position_limits,
    task_jacobian,
    wrap_angles,
)
from forcectrl.closedloop.references import ForceTeeth, LinearMotion
from forcectrl.closedloop.settings import (
    DEFAULT_TOLERANCE,
    LIMITS,
    MAX_CONDITION,
    MAX_TOLERANCE,
    MIN_TOLERANCE,
    SLIP_VELOCITY,
    ForceAxes,
    Posture,
    ScenarioError,
)
from forcectrl.io.safeyaml import show
from forcectrl.model.loader import RobotModel
from forcectrl.symbolic.orientation import rpy_matrix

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
    """Ts, duration, substeps (and whether they were given), the integrator and the
    tolerance on the plant's integration error."""
    Ts = _num(src, "simulation.Ts", sim_s["Ts"], positive=True)
    duration = _num(src, "simulation.duration", sim_s["duration"], positive=True)
    sub = sim_s.get("substeps", "auto")
    given = sub != "auto"
    # auto: 4, the step by which the integrator is chosen (explicit where it resolves the
    # plant's modes); a Dormand-Prince run then starts from the fewest substeps that do and
    # takes what its tolerance needs (forcectrl.simulate)
    sub = 4 if not given else sub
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
    if integrator not in ("auto", "dopri5", "rk4", "rosenbrock"):
        raise ScenarioError(src, "simulation.integrator",
                            f"must be auto, dopri5, rk4 or rosenbrock, got {show(integrator)}")
    tol = _num(src, "simulation.tolerance", sim_s.get("tolerance", DEFAULT_TOLERANCE),
               positive=True)
    if not MIN_TOLERANCE <= tol <= MAX_TOLERANCE:
        raise ScenarioError(src, "simulation.tolerance",
                            f"must lie in [{MIN_TOLERANCE:g}, {MAX_TOLERANCE:g}] (the bound on "
                            f"the plant's integration error, rad and rad/s), got {tol:g}")
    _check_log_size(src, samples, 3)  # again with the arm's n once the model is loaded
    return Ts, duration, sub, given, integrator, tol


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


def scenario_fields(doc: Any, src: str, name: str) -> dict[str, Any]:
    """Validate a scenario mapping (from YAML, or edited by overrides): the sections in
    turn, then the robot and what depends on it (task, start, posture, plant). Returns the
    keyword arguments of :class:`~forcectrl.closedloop.scenario.Scenario`.

    Raises
    ------
    ScenarioError
        On the first invalid field, naming it.
    """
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
    Ts, duration, sub, given, integrator, tol = _simulation(src, sim_s)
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
    return dict(
        name=name, source=_file_of(src), robot=robot, environment=env, orientation=orientation,
        start_point=start, start_rpy=None if rpy is None else tuple(rpy), ik_seed=seed,
        q0=tuple(q0.tolist()), motion=motion, force=force, contact_threshold=thr, gains=gains,
        max_condition=max_cond, Ts=Ts, substeps=sub, integrator=integrator, duration=duration,
        plant=plant, document=plain_copy(dict(doc)), substeps_given=given, force_axes=axes,
        posture=posture, joint_stops=stops, dynamics=dyn, tolerance=tol, model=model, arm=arm)


def _check_log_size(src: str, samples: float, n: int, dynamics: bool = False) -> None:
    # the adaptation logs theta_hat (13 n) and s (n) too, and takes its gains per sample
    need = samples * (_bytes_per_sample(n) + (8 * (15 * n + n * n + 5) if dynamics else 0))
    if need > LIMITS["log_bytes"]:
        raise ScenarioError(src, "simulation.duration",
                            f"the logs would take {need / 2**20:.0f} MiB "
                            f"(limit {LIMITS['log_bytes'] / 2**20:.0f} MiB)")


def _bytes_per_sample(n: int) -> int:
    """Log and per-sample parameter memory (gains, references, plane) of an n-joint run."""
    return 8 * (log_width(n) + N_PARAMS + len(REFERENCE_PARAMS) + 7)
