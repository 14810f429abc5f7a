"""The plant's own fastest time constants, against the step that integrates it.

The plant of eq. (1) is integrated in steps ``h = Ts / substeps``
(:mod:`forcectrl.closedloop.integrators`). Two of its modes can be far faster than anything the
controller does:

* **friction**: the velocity-dependent friction ``d(qd)`` has the Jacobian
  ``D = diag(viscous + coulomb / coulomb_velocity)`` at rest (the slope of the tanh Coulomb
  law is largest there); with the inertia B it damps the joints at the rates ``lambda`` of
  ``D v = lambda B v``. A light wrist with 1 N m of Coulomb friction and
  ``coulomb_velocity`` 0.01 rad/s has lambda = 100 / 1.4e-4 = 7e5 1/s: a time constant of
  1.4 us against a step of 250 us.
* **contact**: the plane of eq. (7) against the task-space mass along its normal,
  ``m_n = 1 / (n^T J B^-1 J^T n)``, oscillates at ``omega = sqrt(k / m_n)``.

RK4 is stable for ``h lambda < 2.785`` on the real axis and ``h omega < 2.828`` on the
imaginary one, and accurate only well inside. The linearly implicit ROS2 holds both modes
in its matrix, so it is stable at any step, and it damps a friction mode it cannot
resolve the way the plant does (the joint sticks). It does not hold the contact, which is
one-sided: a step that starts off the plane has no spring in its matrix, and with ``h
omega`` above 1 the tool bounces off between two samples, so that no sample sees a force
(issue 27: at 7e8 N/m the tool hovered 1 um above the plane with f = 0 while joint 2 pushed
at -408 N m). So the contact is always resolved (:func:`resolve_substeps`): without
``simulation.substeps`` in the scenario a run takes the substeps that give ``h omega <=``
:data:`RESOLVED`; with too few given it is refused, naming the number needed.
``simulation.integrator: auto`` (the default, :func:`plant_integrator`) takes the explicit
Dormand-Prince 5(4) where
``h lambda`` and ``h omega`` are below :data:`RESOLVED` and takes ROS2 elsewhere;
:func:`plant_warnings` warns where the chosen integrator cannot follow a mode, naming the
joint and what to change. They are evaluated at the start configuration, with the plant's
scale factors.

Examples
--------
>>> from forcectrl import load_scenario
>>> modes = plant_modes(load_scenario("paper_adaptive"))
>>> modes.friction_joint, round(modes.step * modes.friction_rate, 3) < RESOLVED
('j3', True)
>>> plant_integrator(load_scenario("paper_adaptive"))
'dopri5'
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import scipy.linalg

from forcectrl.closedloop.scenario import LIMITS, Scenario, ScenarioError

__all__ = [
    "PRACTICAL_SUBSTEPS",
    "RESOLVED",
    "RK4_IMAGINARY",
    "RK4_REAL",
    "PlantModes",
    "contact_substeps",
    "explicit_substeps",
    "plant_integrator",
    "plant_modes",
    "plant_warnings",
    "resolve_substeps",
    "with_substeps",
]

#: RK4's stability bound on the negative real axis, h |lambda|
RK4_REAL = 2.785
#: RK4's stability bound on the imaginary axis, h omega (2 sqrt 2)
RK4_IMAGINARY = 2 * math.sqrt(2)
#: h lambda (or h omega) past which the step no longer resolves the mode
RESOLVED = 1.0
#: most substeps a warning recommends (the run's time grows with them); past them it
#: recommends the implicit integrator
PRACTICAL_SUBSTEPS = 64


@dataclass(frozen=True)
class PlantModes:
    """The plant's fastest modes at the start configuration."""

    friction_rate: float
    """Largest rate of the friction-damped joint motion, 1/s (0 without friction)."""
    friction_joint: str
    """The joint that dominates that mode."""
    contact_omega: float
    """Frequency of the tool on the plane along its normal, rad/s."""
    step: float
    """The integrator's step Ts / substeps, s."""
    integrator: str
    """The integrator a run uses (``dopri5`` or ``rosenbrock``), see :func:`plant_integrator`."""
    residual_rate: float = 0.0
    """Rate of the friction slope the controller's model compensates (eq. (8)) but the
    plant lacks (``plant.friction_scale`` < 1) or the plant has uncompensated (> 1), 1/s:
    a feedback the controller applies only at its samples."""
    contact_friction_rate: float = 0.0
    """Rate of the friction at the contact at rest under the peak force, ``mu |f_peak| /
    v_s`` against the tool's lightest mass in the plane, 1/s (0 without friction)."""
    stop_omega: float = 0.0
    """Frequency of the stiffest joint stop against its joint's inertia,
    ``sqrt(k / B_ii)``, rad/s (0 without stops)."""
    stop_joint: str = ""
    """The joint of that stop."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return asdict(self)


def _friction_slopes(model: Any, n: int) -> np.ndarray:
    """The slope of each joint's friction at rest, by central differences (exact enough:
    the tanh law is smooth on the 1e-7 rad/s scale)."""
    eps = 1e-7
    return np.array([(model.friction(eps * e)[i] - model.friction(-eps * e)[i]) / (2 * eps)
                     for i, e in enumerate(np.eye(n))])


def _fastest(D: np.ndarray, B: np.ndarray, names: list[str]) -> tuple[float, str]:
    """Largest rate of ``D v = lambda B v`` (D diagonal, >= 0) and the joint it moves most."""
    if not np.any(D > 0):
        return 0.0, names[0]
    lam, vec = scipy.linalg.eigh(D, B)
    k = int(np.argmax(lam))
    return float(max(lam[k], 0.0)), names[int(np.argmax(np.abs(vec[:, k])))]


def plant_modes(sc: Scenario) -> PlantModes:
    """The plant's fastest friction and contact modes at ``sc``'s start configuration, and
    the rate of the friction the controller compensates but the plant lacks (computed once
    per scenario: :attr:`Scenario.memo`)."""
    modes = sc.memo.get("plant_modes")
    if modes is None:
        modes = sc.memo["plant_modes"] = _plant_modes(sc)
    return modes


def _plant_modes(sc: Scenario) -> PlantModes:
    rates = sc.memo.get("plant_rates")
    if rates is None:
        rates = sc.memo["plant_rates"] = _remembered_rates(sc)
    rate, joint, omega, residual, slide, stop, stop_joint = rates
    step = sc.Ts / sc.substeps
    integrator = (sc.integrator if sc.integrator != "auto" else
                  "dopri5" if step * max(rate, omega, slide, stop) <= RESOLVED
                  else "rosenbrock")
    return PlantModes(rate, joint, omega, step, integrator, residual, slide, stop, stop_joint)


def with_substeps(sc: Scenario, substeps: int) -> Scenario:
    """``sc`` at other substeps, with the plant's rates it has computed (they do not depend
    on the step: a run whose substeps are chosen computes them once)."""
    out = dataclasses.replace(sc, substeps=substeps)
    if "plant_rates" in sc.memo:
        out.memo["plant_rates"] = sc.memo["plant_rates"]
    return out


#: the rates of :func:`_plant_rates` by what they depend on (a repeated simulate() with
#: other gains, a sweep of the gains: computed once), with the models they were found for
_RATES: dict[tuple, tuple] = {}


def _remembered_rates(sc: Scenario) -> tuple:
    """:func:`_plant_rates`, remembered for the models (by identity: a regenerated model is
    another object), the start, the plant, the plane, the force's peak and the stops."""
    key = (id(sc.arm), id(sc.model), sc.q0, sc.plant, sc.environment, sc.force.peak,
           sc.joint_stops)
    try:
        found = _RATES.get(key)
    except TypeError:  # a field that cannot be a key: computed each time
        return _plant_rates(sc)
    if found is not None and found[0] is sc.arm and found[1] is sc.model:
        return found[2]
    rates = _plant_rates(sc)
    if len(_RATES) >= 1024:
        _RATES.clear()
    _RATES[key] = (sc.arm, sc.model, rates)
    return rates


def _plant_rates(sc: Scenario) -> tuple:
    """The rates and frequencies of :class:`PlantModes` at ``sc``'s start, which the step
    does not change: friction (rate, joint), contact, residual, contact friction, stop
    (frequency, joint)."""
    ps = sc.plant
    arm = sc.arm
    q0 = np.array(sc.q0)
    s_i = ps.inertia_scale if ps is not None else 1.0
    s_f = ps.friction_scale if ps is not None else 1.0
    B = s_i * arm.B(q0)
    slopes = _friction_slopes(arm, arm.n)
    rate, joint = _fastest(s_f * np.diag(slopes), B, arm.joint_names)
    residual = 0.0
    if ps is not None:  # eq. (8) cancels the model's d(qd); the plant has s_f d_plant(qd)
        model = sc.model
        left = _friction_slopes(model, model.n) - s_f * slopes
        residual = _fastest(np.diag(np.abs(left)), B, arm.joint_names)[0]
    env = sc.environment
    n = np.array(env.normal)
    J = arm.J(q0)
    mobility = J @ np.linalg.solve(B, J.T)  # the tool's inverse mass (3 x 3)
    inv_mass = float(n @ mobility @ n)
    omega = math.sqrt(env.stiffness * inv_mass) if inv_mass > 0 else 0.0
    slide = 0.0
    if env.friction is not None:  # the friction's slope at rest, mu |f_n| / v_s, in the plane
        P = np.eye(3) - np.outer(n, n)
        slope = env.friction.coefficient * float(np.linalg.norm(sc.force.peak)) \
            / env.friction.slip_velocity
        slide = slope * float(np.linalg.eigvalsh(P @ mobility @ P).max())
    stop, stop_joint = 0.0, ""
    for st in sc.joint_stops:
        w = math.sqrt(st.stiffness / float(B[st.joint, st.joint]))
        if w > stop:
            stop, stop_joint = w, arm.joint_names[st.joint]
    return rate, joint, omega, residual, slide, stop, stop_joint


def contact_substeps(sc: Scenario, modes: PlantModes | None = None) -> int:
    """The fewest substeps whose step resolves the one-sided modes, the contact and the
    joint stops: ``Ts / substeps x omega <=`` :data:`RESOLVED`."""
    m = modes or plant_modes(sc)
    return max(1, math.ceil(sc.Ts * max(m.contact_omega, m.stop_omega) / RESOLVED
                            * (1 - 1e-12)))


def explicit_substeps(sc: Scenario, modes: PlantModes | None = None) -> int:
    """The fewest substeps whose step resolves every mode of the plant for an explicit
    scheme, ``Ts / substeps x max(rates, omegas) <=`` :data:`RESOLVED`: where a
    Dormand-Prince run starts (the floor its error estimate builds on)."""
    m = modes or plant_modes(sc)
    fastest = max(m.friction_rate, m.contact_omega, m.contact_friction_rate, m.stop_omega)
    return max(1, math.ceil(sc.Ts * fastest / RESOLVED * (1 - 1e-12)))


def resolve_substeps(sc: Scenario) -> Scenario:
    """``sc`` with substeps that resolve the contact with the plane (see the module
    docstring): the same scenario where they do; without ``simulation.substeps`` in it,
    a copy with the fewest that do.

    Raises
    ------
    ScenarioError
        When ``simulation.substeps`` was given and is too few, or the substeps needed
        pass the limits of a run (``simulation.substeps`` 1000, 5e7 plant steps).
    """
    m = plant_modes(sc)
    need = contact_substeps(sc, m)
    if need <= sc.substeps:
        return sc
    if m.stop_omega > m.contact_omega:
        fix = "lower the joints' effort limits (the stop holds the effort within 0.5 mrad)"
        what = (f"the stop of joint {m.stop_joint} oscillates at {m.stop_omega:.4g} rad/s (its "
                f"stiffness against the joint's inertia at the start), too fast for the step "
                f"Ts / substeps = {m.step:.3g} s (h x omega = {m.step * m.stop_omega:.3g} > "
                f"{RESOLVED:g}): the joint would pass through its limit between two samples")
        field = "plant.joint_stops"
    else:
        fix = "lower the stiffness"
        what = (f"the contact with the plane oscillates at {m.contact_omega:.4g} rad/s "
                f"(environment.stiffness = {sc.environment.stiffness:g} N/m against the "
                f"tool's mass along the normal at the start), too fast for the step Ts / "
                f"substeps = {m.step:.3g} s (h x omega = {m.step * m.contact_omega:.3g} > "
                f"{RESOLVED:g}): the tool would bounce off the plane between two samples, and "
                f"no sample would see the force")
        field = "environment.stiffness"
    if sc.substeps_given:
        raise ScenarioError(sc.source, "simulation.substeps",
                            f"{sc.substeps} substeps cannot follow it: {what}; raise it to at "
                            f"least {need}, or leave it out (it is then chosen), or {fix}")
    limit = min(LIMITS["substeps"], LIMITS["plant_steps"] // max(sc.steps, 1))
    if need > limit:
        raise ScenarioError(sc.source, field,
                            f"{what}; resolving it takes {need} substeps, more than the {limit} "
                            f"a run of {sc.steps} samples may take: {fix}, or Ts"
                            + (", or set plant.joint_stops: false" if field.startswith("plant")
                               else ""))
    return with_substeps(sc, need)


def plant_integrator(sc: Scenario, modes: PlantModes | None = None) -> str:
    """The integrator a run of ``sc`` uses: ``simulation.integrator``, or for ``auto``
    ``dopri5`` when its step resolves both modes (``h x rate <=`` :data:`RESOLVED`: the
    paper's scenarios; Dormand-Prince's stability region holds RK4's, whose bounds
    :func:`plant_warnings` checks) and ``rosenbrock`` when it does not."""
    if sc.integrator != "auto":
        return sc.integrator
    return (modes or plant_modes(sc)).integrator


def plant_warnings(sc: Scenario, modes: PlantModes | None = None) -> list[str]:
    """What the chosen integrator, Ts and substeps cannot follow, in words (empty when
    they can): with RK4 a mode its step does not resolve (it may be unstable); with ROS2
    a contact oscillation its step does not resolve (stable, but damped by the method)."""
    m = modes or plant_modes(sc)
    implicit = m.integrator == "rosenbrock"
    out = []
    for what, rate, bound, unit in (
            (f"friction on joint {m.friction_joint}", m.friction_rate, RK4_REAL, "1/s"),
            ("friction at the contact", m.contact_friction_rate, RK4_REAL, "1/s"),
            ("contact with the plane", m.contact_omega, RK4_IMAGINARY, "rad/s"),
            (f"stop of joint {m.stop_joint}", m.stop_omega, RK4_IMAGINARY, "rad/s")):
        h_rate = m.step * rate
        if h_rate <= RESOLVED:
            continue
        if implicit and what.startswith("friction"):
            if what == "friction at the contact":  # held, but its stick-slip approximated
                out.append(_stick_slip_trust(sc, rate, h_rate))
            continue
        need = math.ceil(sc.Ts * rate / RESOLVED)
        more = f"raise simulation.substeps to at least {need}"
        if implicit:  # the contact or a stop (friction is held by the implicit step)
            stop = what.startswith("stop")
            out.append(f"the plant's {what} oscillates at {rate:.3g} {unit}, too fast for the "
                       f"step Ts / substeps = {m.step:.3g} s (h x omega = {h_rate:.3g}): "
                       + ("the joint would pass through its limit" if stop else
                          "the tool would bounce off the plane")
                       + " between samples, unseen, so a run is refused; "
                       + (more + " (or set simulation.substeps to auto: it is then chosen)"
                          if need <= LIMITS["substeps"] else
                          "lower the joints' effort limits or Ts" if stop else
                          "lower the plane's stiffness or Ts"))
            continue
        state = "unstable" if h_rate >= bound else "not resolved"
        fix = ("set simulation.integrator to auto (or rosenbrock): the linearly implicit "
               "integrator is stable at any step" + (f", or {more}"
                                                     if need <= PRACTICAL_SUBSTEPS else ""))
        out.append(f"the plant's {what} has a time constant of {1 / rate:.3g} s ({rate:.3g} "
                   f"{unit}), shorter than the RK4 step Ts / substeps = {m.step:.3g} s "
                   f"(h x rate = {h_rate:.3g}; RK4 is stable below {bound:.3g}): the plant is "
                   f"{state} at these settings; {fix}")
    if sc.Ts * m.residual_rate > RESOLVED:
        out.append(_friction_mismatch(sc, m.residual_rate))
    return out


def _friction_mismatch(sc: Scenario, rate: float) -> str:
    """The warning of a plant whose friction the controller's compensation (eq. (8)) leaves
    uncompensated at a rate the sampled loop cannot follow, naming the cause given: a
    scale away from 1, another plant model, or both."""
    ps = sc.plant
    causes, fixes = [], []
    if ps.friction_scale != 1.0:
        causes.append(f"plant.friction_scale = {ps.friction_scale:g}")
        fixes.append("bring plant.friction_scale nearer 1")
    if ps.robot:
        causes.append(f"plant.robot {ps.robot}, whose friction is not the model's")
        fixes.append("give the controller's model the plant's friction")
    fixes.append("give the model a less steep Coulomb law (a larger coulomb_velocity)")
    return (f"the plant's friction differs from the model's ({'; '.join(causes)}): the "
            f"controller's friction compensation (eq. (8)) leaves an uncompensated friction "
            f"slope of rate {rate:.3g} 1/s, which the controller sees only every Ts = "
            f"{sc.Ts:g} s (Ts x rate = {sc.Ts * rate:.3g}), so the sampled loop may be "
            f"unstable whatever the integrator; " + ", or ".join(fixes))


#: how far a stick-slip run's force metrics under ROS2 are from CVODES's, relative (or 1 %
#: of the peak force, whichever is larger): on the paper's task, mu = 10 over a 1e-6 m/s
#: slip and the force loop on all axes, the force RMS error is 9.44 N (4 substeps) and
#: 9.52 N (64) against 9.85 N, the second tooth's 2.37 against 2.18 N, the largest force
#: error 24.55 against 23.36 N (5.1 %); the stick-slip transitions amplify rounding, so the
#: same run on glibc's vector libm or the scalar one differs by about 1 % of these
STICK_SLIP_ERROR = 0.06


def _stick_slip_trust(sc: Scenario, rate: float, h_rate: float) -> str:
    """How far to trust a run whose contact friction at rest (stick) is far faster than the
    step: the linearly implicit step holds it stable, but it smooths the stick-slip
    transitions, which move the force by a few percent."""
    return (f"the friction at the contact sticks at a rate of {rate:.3g} 1/s (mu |f_peak| / "
            f"slip_velocity against the tool's mass), {h_rate:.3g} times what the step "
            f"Ts / substeps resolves: the linearly implicit step holds it stable but smooths "
            f"its stick-slip transitions, so trust the force metrics to about "
            f"{100 * STICK_SLIP_ERROR:.0f} % (or 1 % of the peak force, whichever is larger; "
            f"more substeps do not close the gap); check "
            f"such a run against CVODES, forcectrl.simulate(scenario, engine='reference')")
