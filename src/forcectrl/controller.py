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

from forcectrl.model import ModelError, RobotModel

__all__ = ["LAWS", "N_PARAMS", "N_STATE", "PARAMS", "STATE", "Gains", "controller_function",
           "initial_state"]

LAWS = ("regulation", "known_stiffness", "adaptive")
#: controller state, as laid out by the generated step (``phibar_set`` is 0 before sample 0)
STATE = ("xi_x", "xi_y", "xi_z", "xid_x", "xid_y", "xid_z", "phibar_x", "phibar_y",
         "phibar_z", "theta_hat", "phibar_set")
#: run-time parameter vector of the generated step
PARAMS = ("kP", "kD", "lambda1", "lambda2", "lambda3", "gamma", "k_hat", "Ts")
N_STATE = len(STATE)
N_PARAMS = len(PARAMS)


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
    hint = f"regenerate it with: modelgen generate modelgen/robots/{model.name}.yaml"
    if info is None:
        raise ModelError(f"{model.folder} has no controller step: the controller of eq. (8) "
                         f"needs a 3-joint arm (this one has {model.n}) and a folder made by "
                         f"modelgen >= 0.1; {hint}")
    if tuple(info.get("state", ())) != STATE or tuple(info.get("params", ())) != PARAMS:
        raise ModelError(f"{model.folder}: the controller's state/parameter layout differs "
                         f"from this forcectrl's; {hint}")
    return (model.evaluators if compiled else model.functions)[f"controller_{law}"]
