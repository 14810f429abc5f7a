"""Inverse-dynamics parallel force/position controller (sections 3-5): gains and the step.

The control step itself is generated code: modelgen emits one step per force law into
``generated/<robot>/`` (``controller_<law>``), which the simulation composes with the plant
and which an embedded target compiles; this module holds the gains, the state layout and
the lookup of the generated step. One control sample (Ts) is eq. (8) with the parallel
action (10)-(12), the force filter (14) and one of three force laws:

* ``regulation``: f_c = f_tilde (eq. (13));
* ``known_stiffness``: f_c = phi / k_hat with phi = f_tilde + (fdd_d + lambda2 fd_d) / lambda1
  (eqs. (15)-(16));
* ``adaptive``: f_c = theta_hat phi + theta_hat' phibar, phibar' + lambda3 phibar = phi with
  phibar(0) = phi(0), theta_hat' = gamma phibar^T f_tilde (eqs. (24)-(26)).

The controller states (xi, xi', phibar, theta_hat) advance by forward Euler at Ts.
Equation (11) is implemented in its corrected form (``../shared/paper-errata.md``):
a_p = pdd_d + kD (pd_d - pdot) + kP (p_d - p).

Any arm with n >= 3 joints: the task is the tool position (orientation ``none``, m = 3) or
the full pose (``full``, m = 6, n >= 6) with ``a_o = -kD_o omega + kP_o e_O`` towards a
constant R_d; for n > m the joint acceleration is resolved by the dynamically consistent
inverse with null-space damping kN (see :mod:`modelgen.controller` for the law).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from forcectrl.closedloop.dynamics import DynamicsSettings, dynamics_state_size, slotine_li_step
from forcectrl.closedloop.references import ForceTeeth, linear_motion
from forcectrl.closedloop.surface import ESTIMATOR_PARAMS, estimator_state_size, plane_normal_step
from forcectrl.model.loader import ModelError, RobotModel, _regen_hint
from forcectrl.symbolic.forcelaw import force_filter, force_state_next
from forcectrl.symbolic.layout import (
    LAWS,
    N_PARAMS,
    N_STATE,
    ORIENTATIONS,
    PARAMS,
    STATE,
    controller_name,
    task_dimension,
)

__all__ = ["AXES_PARAMS", "FORCE_AXES", "LAWS", "N_PARAMS", "N_STATE", "ORIENTATIONS", "PARAMS",
           "REFERENCE_PARAMS", "STATE", "Gains", "controller_function", "controller_name",
           "dynamics_controller",
           "force_axes_state", "initial_state", "reference_controller_step", "task_dimension"]

#: parameters of the references, after :data:`PARAMS` in :func:`reference_controller_step`
REFERENCE_PARAMS = ("contact_threshold", "force_peak_x", "force_peak_y", "force_peak_z",
                    "motion_start_x", "motion_start_y", "motion_start_z",
                    "motion_displacement_x", "motion_displacement_y", "motion_displacement_z",
                    "motion_duration", *(f"R_d_{i}{j}" for i in range(3) for j in range(3)))


@dataclass(frozen=True)
class Gains:
    """Controller gains and settings (paper section 6 values in the shipped scenarios)."""

    law: str
    """Force law: ``regulation``, ``known_stiffness`` or ``adaptive``."""
    kP: float
    """Position stiffness of eq. (11)-(12) (1/s^2)."""
    kD: float
    """Position damping of eq. (11)-(12) (1/s)."""
    lambda1: float
    """Force-filter gain of eq. (14)."""
    lambda2: float
    """Force-filter damping of eq. (14) (1/s)."""
    lambda3: float = 0.0
    """Filter pole of eq. (25) (1/s), adaptive law only."""
    gamma: float = 0.0
    """Adaptation gain of eq. (26), adaptive law only."""
    k_hat: float = 0.0
    """Stiffness estimate (N/m) for the known-stiffness law."""
    theta0: float = 0.0
    """Initial compliance estimate theta_hat(0) (m/N), adaptive law only."""
    kP_o: float = 0.0
    """Orientation stiffness of ``a_o = -kD_o omega + kP_o e_O`` (1/s^2), full-pose task."""
    kD_o: float = 0.0
    """Orientation damping (1/s), full-pose task."""
    kN: float = 0.0
    """Null-space joint damping of ``(I - J_B+ J)(-kN qd + kq (q_post - q))`` (1/s), arms
    with n > m."""
    kq: float = 0.0
    """Null-space posture stiffness (1/s^2), arms with n > m (the scenario's
    ``controller.posture.k``)."""

    def vector(self, Ts: float) -> list[float]:
        """The run-time parameter vector :data:`PARAMS` for sample time ``Ts`` (s)."""
        return [self.kP, self.kD, self.lambda1, self.lambda2, self.lambda3, self.gamma,
                self.k_hat, Ts, self.kP_o, self.kD_o, self.kN, self.kq]


def initial_state(gains: Gains) -> list[float]:
    """Controller state at t = 0: xi = xi' = 0, phibar set at the first sample, theta_hat(0)."""
    return [0.0] * 9 + [gains.theta0, 0.0]


def controller_function(model: RobotModel, law: str, compiled: bool = False,
                        orientation: str = "none") -> ca.Function:
    """The generated control step of ``law`` for a loaded model.

    Parameters
    ----------
    model : RobotModel
        A model loaded with :func:`forcectrl.load_model`.
    law : str
        One of :data:`LAWS`.
    compiled : bool
        Return the compiled C function (``model.evaluators``) instead of the serialized,
        SX-composable one.
    orientation : {"none", "full"}
        The task: tool position only, or the full pose (arms with n >= 6).

    Returns
    -------
    casadi.Function
        ``(q, qd, f, p_d, pd_d, pdd_d, f_d, fd_d, fdd_d, R_d, x, params, q_post) -> (u,
        x_next)``:
        eq. (8) with (10)-(12), (14) and the force law; ``f`` is the measured force on the
        environment, ``R_d`` the desired tool rotation (used by ``full`` only), ``x`` the
        controller state (:data:`STATE`), ``params`` the vector :data:`PARAMS` (see
        :meth:`Gains.vector`).

    Raises
    ------
    ModelError
        If the folder has no such controller step (an arm with fewer joints than the task
        has dimensions, or a folder generated by an older modelgen) or a different
        state/parameter layout.
    """
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be one of {ORIENTATIONS}, got {orientation!r}")
    info = model.manifest.get("controller")
    hint = _regen_hint(model.folder, model.manifest)
    if info is None:
        raise ModelError(f"{model.folder} has no controller step: the controller of eq. (8) "
                         f"needs an arm of 3 joints or more (this one has {model.n}) and a "
                         f"folder made by modelgen >= 0.1; {hint}")
    if tuple(info.get("state", ())) != STATE or tuple(info.get("params", ())) != PARAMS:
        raise ModelError(f"{model.folder}: the controller's state/parameter layout differs "
                         f"from this forcectrl's; {hint}")
    if orientation not in info.get("orientations", ()):
        raise ModelError(f"{model.folder}: no {orientation!r} controller step: the task has "
                         f"m = {task_dimension(orientation)} dimensions and the arm "
                         f"{model.n} joints")
    funcs = model.evaluators if compiled else model.functions
    name = controller_name(law, orientation)
    if name not in funcs or law not in info.get("laws", ()):
        raise ModelError(f"{model.folder}: the manifest lists no {name} step (the controller "
                         f"section names laws {info.get('laws')}); {hint}")
    return funcs[name]


#: run-time parameters of the force axes after the posture (``normal`` and ``estimated``
#: only): :data:`forcectrl.closedloop.surface.ESTIMATOR_PARAMS`
AXES_PARAMS = ESTIMATOR_PARAMS
#: where the force loop acts
FORCE_AXES = ("all", "normal", "estimated")


def force_axes_state(axes: str) -> int:
    """Entries the force axes add to the reference step's state: for ``estimated``, the
    plane fit's (:func:`forcectrl.closedloop.surface.estimator_state_size`); none otherwise."""
    return estimator_state_size() if axes == "estimated" else 0


def _along(nu: ca.SX, x: ca.SX) -> ca.SX:
    """The controller state with its force-filter vectors xi, xi', phibar projected on nu."""
    return ca.vertcat(*(ca.dot(nu, x[i:i + 3]) * nu for i in (0, 3, 6)), x[9:])


def dynamics_controller(model: RobotModel, law: str, orientation: str,
                        dyn: DynamicsSettings, theta0: np.ndarray) -> ca.Function:
    """The controller step with Slotine and Li's position loop in place of eq. (8)'s inverse
    dynamics (:mod:`forcectrl.closedloop.dynamics`): the force law and filter of eqs.
    (13)-(16), (24)-(26), (14) (:func:`forcectrl.symbolic.forcelaw.force_filter`) shift the
    reference to ``p_c = p_d + xi``, which the adaptive position loop tracks.

    Returns
    -------
    casadi.Function
        The generated step's inputs (:func:`controller_function`) followed by ``th`` (the
        adaptation's state) and ``dp`` (:meth:`DynamicsSettings.vector`); outputs ``u,
        x_next, th_next, s`` (s the sliding variable ``qd - qd_r``).
    """
    ref = controller_function(model, law, orientation=orientation)  # its layout, checked
    ins = ref.sx_in()
    q, qd, f, p_d, pd_d, pdd_d, f_d, fd_d, fdd_d, R_d, x, prm, q_post = ins
    n = model.n
    th = ca.SX.sym("th", dynamics_state_size(dyn, n))
    dp = ca.SX.sym("dp", len(dyn.vector()))
    l1, l2, l3, gamma, k_hat, Ts, kN, kq = (prm[PARAMS.index(k)] for k in (
        "lambda1", "lambda2", "lambda3", "gamma", "k_hat", "Ts", "kN", "kq"))
    ff = force_filter(law, f, f_d, fd_d, fdd_d, x, l1, l2, l3, gamma, k_hat)
    k_post = ca.if_else(kN > 0, kq / ca.fmax(kN, 1e-300), 0)
    u, th_next, s = slotine_li_step(model, orientation, dyn, theta0)(
        q, qd, f, p_d + ff.xi, pd_d + ff.xid, pdd_d + ff.xidd, R_d, q_post, k_post, Ts, th, dp)
    return ca.Function("dynamics_controller", [*ins, th, dp],
                       [u, force_state_next(ff, Ts), th_next, s],
                       [*(ref.name_in(i) for i in range(ref.n_in())), "th", "dp"],
                       ["u", "x_next", "th_next", "s"], {"cse": True})


class _Step:
    """The controller step a reference step calls: the generated one, or the Slotine-Li
    loop with its state ``th`` and parameters ``dp`` (then it also gives s)."""

    def __init__(self, model: RobotModel, law: str, orientation: str,
                 dyn: DynamicsSettings | None, theta0: np.ndarray | None) -> None:
        self.dyn = dyn
        self.fn = (controller_function(model, law, orientation=orientation) if dyn is None
                   else dynamics_controller(model, law, orientation, dyn, theta0))

    def __call__(self, *args: ca.SX, th: ca.SX, dp: ca.SX) -> tuple[ca.SX, ...]:
        """``(u, x_next, th_next, s)`` (the last two empty without adaptation)."""
        if self.dyn is None:
            u, x_next = self.fn(*args)
            return u, x_next, ca.SX(0, 1), ca.SX(0, 1)
        return tuple(self.fn(*args, th, dp))


def reference_controller_step(model: RobotModel, law: str, teeth: ForceTeeth,
                              name: str = "reference_controller_step",
                              orientation: str = "none", axes: str = "all",
                              dynamics: DynamicsSettings | None = None,
                              theta0: np.ndarray | None = None) -> ca.Function:
    """The controller as deployed: contact trigger, references and the generated step.

    One sample: the contact trigger (first sample with ``|f| >= contact_threshold``), the
    quintic position segment and the force teeth of section 6 with their analytic
    derivatives, then ``controller_<law>`` (eqs. (8), (10)-(16), (24)-(26)). The tooth
    timing (rise, hold, fall, rest, number of teeth) is fixed by ``teeth``; the gains, the
    sample time, the threshold, the tooth peak, the segment and the desired orientation
    are run-time parameters.

    With ``axes`` other than ``all`` the force loop acts along one direction nu only:

    * ``normal``: nu is a run-time parameter (the plane's normal);
    * ``estimated``: nu is the controller's own estimate, the plane fit of
      :mod:`forcectrl.closedloop.surface` (its state after ``k``), started at the parameter n0; the
      controller never reads the plane.

    The desired force becomes ``(nu0^T f_d) nu`` (its derivatives likewise; nu0 the
    parameter: the desired force's magnitude along the estimate), the measured force in
    the error ``(nu^T f) nu``, so that the force error is ``nu nu^T`` times the paper's
    wherever eqs. (13)-(16), (24)-(26) use it; the feed-forward ``J_p^T f`` of eq. (8)
    keeps the whole measured force (it cancels the friction the tool feels).

    With ``dynamics`` (``controller.dynamics``) the position loop is Slotine and Li's with
    adapted parameters (:func:`dynamics_controller`): its state (from theta_hat(0) =
    ``theta0``) follows the others in ``s``, its parameters follow the others in
    ``params``, and a fifth output gives the sliding variable s.

    Returns
    -------
    casadi.Function
        ``(q, qd, f, s, params) -> (u, s_next, p_d, f_d[, s_dyn])`` with ``s = [x (STATE),
        t_contact, k(, the estimator's state)(, the adaptation's)]`` (``t_contact = -1``
        before the trigger, ``k`` the sample index, t = k Ts) and ``params = [PARAMS,
        REFERENCE_PARAMS, q_post (n)(, AXES_PARAMS)(, DynamicsSettings.vector)]`` (R_d row
        by row; q_post the null-space posture, used where n > m); ``f_d`` is the desired
        force the loop tracks.
    """
    # longer than 80 lines with its docstring (the body is 45): one symbolic sample written
    # in the order it runs, the parameter vector sliced once; split, the slices would be
    # written twice
    if axes not in FORCE_AXES:
        raise ValueError(f"axes must be one of {FORCE_AXES}, got {axes!r}")
    ctrl = _Step(model, law, orientation, dynamics, theta0)
    n = model.n
    q, qd, f = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("f", 3)
    na = force_axes_state(axes)
    nd = dynamics_state_size(dynamics, n)
    s = ca.SX.sym("s", N_STATE + 2 + na + nd)
    npa = N_PARAMS + len(REFERENCE_PARAMS) + n + (len(AXES_PARAMS) if axes != "all" else 0)
    prm = ca.SX.sym("params", npa + (len(dynamics.vector()) if dynamics is not None else 0))
    th, dp = s[N_STATE + 2 + na:], prm[npa:]
    outs = ["u", "s_next", "p_d", "f_d", *(["s_dyn"] if dynamics is not None else [])]
    gains, Ts = prm[0:N_PARAMS], prm[PARAMS.index("Ts")]
    r = N_PARAMS
    thr, peak = prm[r], prm[r + 1:r + 4]
    start, disp, T = prm[r + 4:r + 7], prm[r + 7:r + 10], prm[r + 10]
    R_d = ca.reshape(prm[r + 11:r + 20], 3, 3).T  # row by row
    q_post = prm[r + 20:r + 20 + n]
    x, t_c, k = s[0:N_STATE], s[N_STATE], s[N_STATE + 1]
    t = k * Ts
    t_c = ca.if_else(ca.logic_and(t_c < 0, ca.norm_2(f) >= thr), t, t_c)
    p_d, pd_d, pdd_d = linear_motion(t, start, disp, T)
    f_d, fd_d, fdd_d = teeth(t, t_c, peak)
    rest, f_in = ca.vertcat(t_c, k + 1), f
    if axes != "all":
        a = r + len(REFERENCE_PARAMS) + n
        nu, est = _acting_axis(model, axes, s[N_STATE + 2:N_STATE + 2 + na],
                               prm[a:a + len(AXES_PARAMS)], q, qd, f, Ts, thr, t_c)
        rest, nu0 = ca.vertcat(rest, est), prm[a:a + 3]
        f_in = ca.dot(nu, f) * nu
        f_d, fd_d, fdd_d = (ca.dot(nu0, v) * nu for v in (f_d, fd_d, fdd_d))
        # the force filter's states xi, xi' and phibar lie along the axis: kept there as it
        # turns (a part left behind would act across the plane, against the position loop)
        x = _along(nu, x)
    u, x_next, th_next, sl = ctrl(q, qd, f_in, p_d, pd_d, pdd_d, f_d, fd_d, fdd_d, R_d, x,
                                  gains, q_post, th=th, dp=dp)
    if axes != "all":
        u = u + model.functions["J"](q).T @ (f - f_in)  # eq. (8)'s J^T f, the whole force
        x_next = _along(nu, x_next)
    return ca.Function(name, [q, qd, f, s, prm],
                       [u, ca.vertcat(x_next, rest, th_next), p_d, f_d,
                        *([sl] if dynamics is not None else [])],
                       ["q", "qd", "f", "s", "params"], outs, {"cse": True})


def _acting_axis(model: RobotModel, axes: str, est: ca.SX, prm: ca.SX, q: ca.SX, qd: ca.SX,
                 f: ca.SX, Ts: ca.SX, thr: ca.SX, t_c: ca.SX) -> tuple[ca.SX, ca.SX]:
    """The direction nu the force loop acts along and the plane fit's state after the
    sample: ``normal``, the parameter (no state); ``estimated``, the fit's estimate
    (:func:`forcectrl.closedloop.surface.plane_normal_step`)."""
    if axes == "normal":
        return prm[0:3], ca.SX(0, 1)
    return plane_normal_step(est, t_c < 0, model.functions["fk"](q),
                             model.functions["J"](q) @ qd, f, prm, Ts, thr)
