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
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from forcectrl.model import ModelError, RobotModel, _regen_hint
from forcectrl.references import ForceTeeth, linear_motion

__all__ = ["LAWS", "N_PARAMS", "N_STATE", "PARAMS", "REFERENCE_PARAMS", "STATE", "Gains",
           "controller_function", "initial_state", "reference_controller_step"]

LAWS = ("regulation", "known_stiffness", "adaptive")
#: controller state, as laid out by the generated step (``phibar_set`` is 0 before sample 0)
STATE = ("xi_x", "xi_y", "xi_z", "xid_x", "xid_y", "xid_z", "phibar_x", "phibar_y",
         "phibar_z", "theta_hat", "phibar_set")
#: run-time parameter vector of the generated step
PARAMS = ("kP", "kD", "lambda1", "lambda2", "lambda3", "gamma", "k_hat", "Ts")
N_STATE = len(STATE)
N_PARAMS = len(PARAMS)
#: parameters of the references, after :data:`PARAMS` in :func:`reference_controller_step`
REFERENCE_PARAMS = ("contact_threshold", "force_peak_x", "force_peak_y", "force_peak_z",
                    "motion_start_x", "motion_start_y", "motion_start_z",
                    "motion_displacement_x", "motion_displacement_y", "motion_displacement_z",
                    "motion_duration")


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

    def vector(self, Ts: float) -> list[float]:
        """The run-time parameter vector :data:`PARAMS` for sample time ``Ts`` (s)."""
        return [self.kP, self.kD, self.lambda1, self.lambda2, self.lambda3, self.gamma,
                self.k_hat, Ts]


def initial_state(gains: Gains) -> list[float]:
    """Controller state at t = 0: xi = xi' = 0, phibar set at the first sample, theta_hat(0)."""
    return [0.0] * 9 + [gains.theta0, 0.0]


def controller_function(model: RobotModel, law: str, compiled: bool = False) -> ca.Function:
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

    Returns
    -------
    casadi.Function
        ``(q, qd, f, p_d, pd_d, pdd_d, f_d, fd_d, fdd_d, x, params) -> (u, x_next)``: eq. (8)
        with (10)-(12), (14) and the force law; ``f`` is the measured force on the
        environment, ``x`` the controller state (:data:`STATE`), ``params`` the vector
        :data:`PARAMS` (see :meth:`Gains.vector`).

    Raises
    ------
    ModelError
        If the folder has no controller step (an arm with n != 3 joints, or a folder
        generated before controllers were emitted) or a different state/parameter layout.
    """
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    info = model.manifest.get("controller")
    hint = _regen_hint(model.folder, model.manifest)
    if info is None:
        raise ModelError(f"{model.folder} has no controller step: the controller of eq. (8) "
                         f"needs a 3-joint arm (this one has {model.n}) and a folder made by "
                         f"modelgen >= 0.1; {hint}")
    if tuple(info.get("state", ())) != STATE or tuple(info.get("params", ())) != PARAMS:
        raise ModelError(f"{model.folder}: the controller's state/parameter layout differs "
                         f"from this forcectrl's; {hint}")
    return (model.evaluators if compiled else model.functions)[f"controller_{law}"]


def reference_controller_step(model: RobotModel, law: str, teeth: ForceTeeth,
                              name: str = "reference_controller_step") -> ca.Function:
    """The controller as deployed: contact trigger, references and the generated step.

    One sample: the contact trigger (first sample with ``|f| >= contact_threshold``), the
    quintic position segment and the force teeth of section 6 with their analytic
    derivatives, then ``controller_<law>`` (eqs. (8), (10)-(16), (24)-(26)). The tooth
    timing (rise, hold, fall, rest, number of teeth) is fixed by ``teeth``; the gains, the
    sample time, the threshold, the tooth peak and the segment are run-time parameters.

    Returns
    -------
    casadi.Function
        ``(q, qd, f, s, params) -> (u, s_next, p_d, f_d)`` with ``s = [x (STATE), t_contact,
        k]`` (``t_contact = -1`` before the trigger, ``k`` the sample index, t = k Ts) and
        ``params = [PARAMS, REFERENCE_PARAMS]``.
    """
    ctrl = controller_function(model, law)
    n = model.n
    q, qd, f = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("f", 3)
    s = ca.SX.sym("s", N_STATE + 2)
    prm = ca.SX.sym("params", N_PARAMS + len(REFERENCE_PARAMS))
    gains, Ts = prm[0:N_PARAMS], prm[N_PARAMS - 1]
    thr, peak = prm[N_PARAMS], prm[N_PARAMS + 1:N_PARAMS + 4]
    start, disp, T = prm[N_PARAMS + 4:N_PARAMS + 7], prm[N_PARAMS + 7:N_PARAMS + 10], prm[-1]
    x, t_c, k = s[0:N_STATE], s[N_STATE], s[N_STATE + 1]
    t = k * Ts
    t_c = ca.if_else(ca.logic_and(t_c < 0, ca.norm_2(f) >= thr), t, t_c)
    p_d, pd_d, pdd_d = linear_motion(t, start, disp, T)
    f_d, fd_d, fdd_d = teeth(t, t_c, peak)
    u, x_next = ctrl(q, qd, f, p_d, pd_d, pdd_d, f_d, fd_d, fdd_d, x, gains)
    return ca.Function(name, [q, qd, f, s, prm], [u, ca.vertcat(x_next, t_c, k + 1), p_d, f_d],
                       ["q", "qd", "f", "s", "params"], ["u", "s_next", "p_d", "f_d"],
                       {"cse": True})
