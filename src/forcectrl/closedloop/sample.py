"""The closed loop as one CasADi function of a sample: force sensing, the contact trigger,
the references, the controller (:mod:`forcectrl.closedloop.controller`) and the plant's integration
over the sample (:mod:`forcectrl.closedloop.plant`, :mod:`forcectrl.closedloop.integrators`).

:func:`closed_loop_step` is ``(s, params) -> (s_next, log)``; :mod:`forcectrl.closedloop.runs`
accumulates it over all samples and compiles it, :mod:`forcectrl.simulate` runs it.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from forcectrl.closedloop.controller import (
    AXES_PARAMS,
    N_PARAMS,
    N_STATE,
    PARAMS,
    REFERENCE_PARAMS,
    force_axes_state,
    initial_state,
    reference_controller_step,
)
from forcectrl.closedloop.dynamics import PER_JOINT, dynamics_state_size, initial_dynamics_state
from forcectrl.closedloop.environment import contact_force, friction_force
from forcectrl.closedloop.integrators import cvodes_step, dopri5_step, rk4_step, rosenbrock_step
from forcectrl.closedloop.layout import AUX, LOG_FIELDS, log_fields
from forcectrl.closedloop.plant import (
    environment_size,
    mismatched_plant_dynamics,
    mismatched_plant_mechanics,
    plant_dynamics,
    plant_mechanics,
    spd_det,
)
from forcectrl.closedloop.scenario import Scenario
from forcectrl.closedloop.stiffness import plant_integrator
from forcectrl.model.loader import RobotModel
from forcectrl.symbolic.orientation import axis_error, orientation_error

__all__ = ["AUX", "LOG_FIELDS", "closed_loop_step", "controller_params",
           "initial_closed_loop_state", "initial_controller_state", "log_fields", "plant_noise",
           "run_params"]


def controller_params(sc: Scenario) -> list[float]:
    """Run-time parameters of :func:`~forcectrl.closedloop.controller.reference_controller_step`."""
    posture = sc.posture.q if sc.posture is not None else sc.q0  # unused where n = m
    return [*sc.gains.vector(sc.Ts), sc.contact_threshold, *sc.force.peak,
            *sc.motion.vector(), *sc.R_d.ravel().tolist(), *posture, *sc.force_axes.vector(),
            *(sc.dynamics.vector() if sc.dynamics is not None else ())]


def _stop_params(sc: Scenario) -> list[float]:
    """``[lower, upper, stiffness, damping]`` of every joint stop."""
    return [x for st in sc.joint_stops for x in (st.lower, st.upper, st.stiffness,
                                                 st.damping)]


def run_params(sc: Scenario) -> list[float]:
    """A run's parameters: the controller's, the plane's (:meth:`CompliantPlane.vector`),
    the plant section's and the joint stops'."""
    return (controller_params(sc) + sc.environment.vector() + _plant_params(sc, len(sc.q0))
            + _stop_params(sc))


def _layout(sc: Scenario) -> tuple[int, int, int, int]:
    """Sizes of the parameter groups of :func:`run_params`: controller, plane, plant
    section, stops."""
    n = len(sc.q0)
    return (N_PARAMS + len(REFERENCE_PARAMS) + n + len(sc.force_axes.vector())
            + (len(sc.dynamics.vector()) if sc.dynamics is not None else 0),
            environment_size(sc.environment.friction is not None), len(_plant_params(sc, n)),
            4 * len(sc.joint_stops))


def _buffer_size(sc: Scenario, n: int) -> int:
    ps = sc.plant
    return 0 if ps is None else 3 * ps.force_delay + 2 * n * ps.position_delay


def closed_loop_step(model: RobotModel, sc: Scenario, integrator: str | None = None
                     ) -> ca.Function:
    """One sample of the closed loop as a CasADi function ``(s, params) -> (s_next, log)``.

    The state is ``s = [q, qd, controller state, t_contact, k]`` (``t_contact = -1`` before
    the trigger, ``k`` the sample index), followed, with a ``plant`` section, by the delay
    buffers of the force and joint readings (oldest first); ``log`` holds
    :func:`log_fields` at sample k (``f`` the true contact force, ``u`` the torque the plant
    received). The controller part is
    :func:`~forcectrl.closedloop.controller.reference_controller_step`, the same function
    ``forcectrl export-c`` emits for a board; with a ``plant`` section the plant is
    :func:`~forcectrl.closedloop.plant.mismatched_plant_dynamics` of ``plant.robot`` (or the model).
    The plant goes over the sample by ``integrator`` (:mod:`forcectrl.closedloop.integrators`:
    ``dopri5``, ``rk4``, ``rosenbrock`` or the reference ``cvodes``; by default the scenario's,
    :func:`forcectrl.closedloop.stiffness.plant_integrator`).
    """
    plant_model = sc.arm
    sample = _sample_function(model, plant_model, sc)
    plant = _plant_step(plant_model, sc, integrator or plant_integrator(sc))
    sx = plant.is_a("SXFunction")  # a few substeps: one graph, shared subexpressions
    s, prm = sample.sx_in() if sx else sample.mx_in()
    out = sample(s, prm)
    z_next, error = plant(*out[:plant.n_in()])
    log = ca.vertcat(out[-1], error)  # the last AUX column: the plant's error estimate
    return ca.Function("closed_loop_step", [s, prm], [ca.vertcat(z_next, out[-2]), log],
                       ["s", "params"], ["s_next", "log"], {"cse": True} if sx else {})


def _plant_step(plant_model: RobotModel, sc: Scenario, integrator: str) -> ca.Function:
    """The plant over one sample: ``(z, u, env) -> (z_next, error)``, with ``pp`` after
    ``env`` for a scenario with a ``plant`` section and ``sp`` last with joint stops;
    ``error`` the step's error estimate (0 for RK4 and CVODES, which give none)."""
    opts = {"friction": sc.environment.friction is not None,
            "stops": tuple(st.joint for st in sc.joint_stops)}
    if integrator == "rosenbrock":
        mech = (plant_mechanics(plant_model, **opts) if sc.plant is None else
                mismatched_plant_mechanics(plant_model, plant_model.gravity, **opts))
        return rosenbrock_step(mech, sc.Ts, sc.substeps, error=True)
    dyn = (plant_dynamics(plant_model, **opts) if sc.plant is None else
           mismatched_plant_dynamics(plant_model, plant_model.gravity, **opts))
    if integrator == "dopri5":
        return dopri5_step(dyn, sc.Ts, sc.substeps, error=True)
    if integrator == "rk4":
        return _no_estimate(rk4_step(dyn, sc.Ts, sc.substeps))
    if integrator == "cvodes":
        return _no_estimate(cvodes_step(dyn, sc.Ts))
    raise ValueError(f"integrator must be 'dopri5', 'rk4', 'rosenbrock' or 'cvodes', got "
                     f"{integrator!r}")


def _no_estimate(step: ca.Function) -> ca.Function:
    """A step without an error estimate, with ``error = 0`` as its second output."""
    sym = step.sx_in() if step.is_a("SXFunction") else step.mx_in()
    names = [step.name_in(i) for i in range(step.n_in())]
    return ca.Function(step.name(), sym, [step(*sym), 0], names, ["z_next", "error"])


def _sample_function(model: RobotModel, plant_model: RobotModel, sc: Scenario
                     ) -> ca.Function:
    """Everything of a sample but the plant's integration, one SX function:
    ``(s, params) -> (z, u_plant, env[, pp][, sp], rest_next, log)`` with ``rest_next`` the
    controller state and the delay buffers after the sample."""
    n = model.n
    ps = sc.plant
    nb = _buffer_size(sc, n)
    na = force_axes_state(sc.force_axes.mode)
    nx = N_STATE + 2 + na + dynamics_state_size(sc.dynamics, n)  # the controller's state
    s = ca.SX.sym("s", 2 * n + nx + nb)
    nc, ne, npl, nsp = _layout(sc)
    prm = ca.SX.sym("params", nc + ne + npl + nsp)
    env = prm[nc:nc + ne]
    z, sc_state = s[:2 * n], s[2 * n:2 * n + nx]
    q, qd = z[:n], z[n:]
    out = plant_model.functions["terms"](q=q, qd=qd)
    p = out["p"]
    f = contact_force(p, env[1:4], env[4:7], env[0])              # the true force, eq. (7)
    if sc.environment.friction is not None:                        # and the friction
        f = f + friction_force(f, out["J"] @ qd, env[1:4], env[7], env[8])
    ctrl = reference_controller_step(model, sc.gains.law, sc.force,
                                     orientation=sc.orientation, axes=sc.force_axes.mode,
                                     dynamics=sc.dynamics,
                                     theta0=model.parameters.values if sc.dynamics else None)
    consts = [env]
    if ps is None:
        u, sc_next, p_d, f_d, *s_dyn = ctrl(q, qd, f, sc_state, prm[:nc])
        u_plant = u
        buffers = ca.SX(0, 1)
    else:
        extra = prm[nc + ne:nc + ne + npl]
        pp, limit, noise = extra[:6], extra[6:6 + n], extra[6 + n:9 + n]
        f_now, y_now = f + noise, ca.vertcat(q, qd)
        buf = s[2 * n + nx:]
        fb, yb = buf[:3 * ps.force_delay], buf[3 * ps.force_delay:]
        f_seen = fb[:3] if ps.force_delay else f_now
        y_seen = yb[:2 * n] if ps.position_delay else y_now
        buffers = ca.vertcat(fb[3:], f_now if ps.force_delay else ca.SX(0, 1),
                             yb[2 * n:], y_now if ps.position_delay else ca.SX(0, 1))
        u, sc_next, p_d, f_d, *s_dyn = ctrl(y_seen[:n], y_seen[n:], f_seen, sc_state,
                                            prm[:nc])
        u_plant = ca.fmin(ca.fmax(u, -limit), limit)              # saturation
        consts.append(pp)
    if nsp:
        consts.append(prm[nc + ne + npl:])
    xc = sc_state[:N_STATE]
    t = sc_state[N_STATE + 1] * prm[PARAMS.index("Ts")]
    R_d = ca.reshape(prm[N_PARAMS + len(REFERENCE_PARAMS) - 9:N_PARAMS + len(REFERENCE_PARAMS)],
                     3, 3).T
    e_o = (axis_error(R_d, out["R"]) if sc.orientation == "axis" else
           orientation_error(R_d=R_d, R_e=out["R"]))
    J = _task_jacobian(out, sc.orientation)
    M = J @ J.T
    dyn = (sc_state[N_STATE + 2 + na:N_STATE + 2 + na + PER_JOINT * n], *s_dyn) if s_dyn else ()
    log = ca.vertcat(t, q, qd, p, p_d, f, f_d, u_plant, xc[9], xc[0:3], e_o,  # log_fields
                     _acting_normal(sc, sc_next, prm[:nc]), *dyn, ca.trace(M), spd_det(M))  # AUX
    names = ["z", "u", "env", *(["pp"] if ps is not None else []), *(["sp"] if nsp else [])]
    return ca.Function("closed_loop_sample", [s, prm],
                       [z, u_plant, *consts, ca.vertcat(sc_next, buffers), log],
                       ["s", "params"], [*names, "rest_next", "log"], {"cse": True})


def _acting_normal(sc: Scenario, sc_next: ca.SX, prm: ca.SX) -> ca.SX:
    """The normal the force loop acts on after the sample: the estimate n_hat
    (:mod:`forcectrl.closedloop.surface`) for ``estimated``, the scenario's normal for ``normal``,
    NaN
    for ``all`` (the paper's loop has none: zeros, made NaN in the result, so that the run's
    finiteness check reads no NaN)."""
    mode = sc.force_axes.mode
    if mode == "all":
        return ca.DM.zeros(3, 1)
    if mode == "normal":
        return prm[prm.numel() - len(AXES_PARAMS):prm.numel() - len(AXES_PARAMS) + 3]
    return sc_next[N_STATE + 2:N_STATE + 5]


def _task_jacobian(out: dict, orientation: str) -> ca.SX:
    """The task Jacobian from a ``terms`` call (:func:`forcectrl.closedloop.pose.task_jacobian`)."""
    if orientation == "none":
        return out["J"]
    if orientation == "full":
        return out["Jg"]
    return ca.vertcat(out["Jg"][:3, :], out["R"][:, :2].T @ out["Jg"][3:, :])




def initial_controller_state(sc: Scenario) -> list[float]:
    """State ``[x, t_contact = -1, k = 0(, the plane fit's, zeros)]`` of the reference
    controller step at t = 0."""
    est = [0.0] * force_axes_state(sc.force_axes.mode)  # the plane fit's prior
    dyn = (initial_dynamics_state(sc.dynamics, sc.model.parameters.values)
           if sc.dynamics is not None else [])  # theta_hat(0): the model's parameters
    return [*initial_state(sc.gains), -1.0, 0.0, *est, *dyn]


def initial_closed_loop_state(sc: Scenario) -> np.ndarray:
    """The closed-loop state at t = 0: at rest at q0, the delay buffers full of the start
    readings."""
    y0 = [*sc.q0, *([0.0] * len(sc.q0))]
    out = [*y0, *initial_controller_state(sc)]
    ps = sc.plant
    if ps is not None:
        model = sc.arm
        env = sc.environment
        f0 = np.asarray(contact_force(model.fk(sc.q0), np.array(env.normal),
                                      np.array(env.rest_point), env.stiffness)).ravel()
        out += [*f0] * ps.force_delay + y0 * ps.position_delay
    return np.array(out, dtype=float)


def plant_noise(sc: Scenario) -> Callable[[int], np.ndarray] | None:
    """The force-sensor noise of a run, sample after sample: ``draw(k)`` gives the next k
    samples (k x 3), from a generator seeded by ``plant.seed`` (None without noise)."""
    ps = sc.plant
    if ps is None or ps.force_noise_std == 0:
        return None
    rng = np.random.default_rng(ps.seed)
    std = ps.force_noise_std
    return lambda k: std * rng.standard_normal((k, 3))


def _plant_params(sc: Scenario, n: int) -> list[float]:
    """Parameter rows after :data:`_N_PARAMS` of a run with a ``plant`` section: scales and
    payload (6), torque limits (n) and the force noise of the sample (3, filled per
    sample); none without the section."""
    return [] if sc.plant is None else [*sc.plant.vector(n), 0.0, 0.0, 0.0]


