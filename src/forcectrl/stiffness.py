"""The plant's own fastest time constants, against the step that integrates it.

The plant of eq. (1) is integrated by RK4 with the step ``h = Ts / substeps``. Two of its
modes can be far faster than anything the controller does:

* **friction**: the velocity-dependent friction ``d(qd)`` has the Jacobian
  ``D = diag(viscous + coulomb / coulomb_velocity)`` at rest (the slope of the tanh Coulomb
  law is largest there); with the inertia B it damps the joints at the rates ``lambda`` of
  ``D v = lambda B v``. A light wrist with 1 N m of Coulomb friction and
  ``coulomb_velocity`` 0.01 rad/s has lambda = 100 / 1.4e-4 = 7e5 1/s: a time constant of
  1.4 us against an RK4 step of 250 us.
* **contact**: the plane of eq. (7) against the task-space mass along its normal,
  ``m_n = 1 / (n^T J B^-1 J^T n)``, oscillates at ``omega = sqrt(k / m_n)``.

RK4 is stable for ``h lambda < 2.785`` on the real axis and ``h omega < 2.828`` on the
imaginary one, and accurate only well inside; :func:`plant_warnings` warns when ``h lambda``
or ``h omega`` exceeds :data:`RESOLVED` (the step is then longer than the time constant),
naming the joint and what to change. They are evaluated at the start configuration, with
the plant's scale factors.

Examples
--------
>>> from forcectrl import load_scenario
>>> modes = plant_modes(load_scenario("paper_adaptive"))
>>> modes.friction_joint, round(modes.step * modes.friction_rate, 3) < RESOLVED
('j3', True)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import scipy.linalg

from forcectrl.model import load_model
from forcectrl.scenario import LIMITS, Scenario

__all__ = ["PRACTICAL_SUBSTEPS", "RESOLVED", "RK4_IMAGINARY", "RK4_REAL", "PlantModes",
           "plant_modes", "plant_warnings"]

#: RK4's stability bound on the negative real axis, h |lambda|
RK4_REAL = 2.785
#: RK4's stability bound on the imaginary axis, h omega (2 sqrt 2)
RK4_IMAGINARY = 2 * math.sqrt(2)
#: h lambda (or h omega) past which the step no longer resolves the mode
RESOLVED = 1.0
#: most substeps a warning recommends: the compiled run unrolls each substep (a copy of the
#: plant's code), so far more do not compile in reasonable time and memory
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
    """The RK4 step Ts / substeps, s."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return asdict(self)


def _friction_slopes(model: Any, n: int) -> np.ndarray:
    """The slope of each joint's friction at rest, by central differences (exact enough:
    the tanh law is smooth on the 1e-7 rad/s scale)."""
    eps = 1e-7
    return np.array([(model.friction(eps * e)[i] - model.friction(-eps * e)[i]) / (2 * eps)
                     for i, e in enumerate(np.eye(n))])


def plant_modes(sc: Scenario) -> PlantModes:
    """The plant's fastest friction and contact modes at ``sc``'s start configuration."""
    ps = sc.plant
    arm = load_model(ps.robot if ps is not None and ps.robot else sc.robot)
    q0 = np.array(sc.q0)
    s_i = ps.inertia_scale if ps is not None else 1.0
    s_f = ps.friction_scale if ps is not None else 1.0
    B = s_i * arm.B(q0)
    D = s_f * np.diag(_friction_slopes(arm, arm.n))
    rate, joint = 0.0, arm.joint_names[0]
    if np.any(D > 0):
        lam, vec = scipy.linalg.eigh(D, B)
        k = int(np.argmax(lam))
        rate = float(max(lam[k], 0.0))
        joint = arm.joint_names[int(np.argmax(np.abs(vec[:, k])))]
    n = np.array(sc.environment.normal)
    J = arm.J(q0)
    inv_mass = float(n @ J @ np.linalg.solve(B, J.T) @ n)
    omega = math.sqrt(sc.environment.stiffness * inv_mass) if inv_mass > 0 else 0.0
    return PlantModes(rate, joint, omega, sc.Ts / sc.substeps)


def plant_warnings(sc: Scenario, modes: PlantModes | None = None) -> list[str]:
    """What the chosen Ts and substeps cannot resolve, in words (empty when they can)."""
    m = modes or plant_modes(sc)
    out = []
    most = min(LIMITS["substeps"], PRACTICAL_SUBSTEPS)
    for what, rate, bound, unit in (
            (f"friction on joint {m.friction_joint}", m.friction_rate, RK4_REAL, "1/s"),
            ("contact with the plane", m.contact_omega, RK4_IMAGINARY, "rad/s")):
        h_rate = m.step * rate
        if h_rate <= RESOLVED:
            continue
        need = math.ceil(sc.Ts * rate / RESOLVED)
        state = "unstable" if h_rate >= bound else "not resolved"
        fix = (f"raise simulation.substeps to at least {need}" if need <= most else
               f"it would take {need} substeps, past the {most} a compiled run can unroll "
               f"(each substep is a copy of the plant in the generated code): "
               + ("make the joint's Coulomb law less steep (a larger coulomb_velocity) or its "
                  "inertia larger (rotor_inertia)" if what.startswith("friction") else
                  "lower the plane's stiffness or Ts"))
        out.append(f"the plant's {what} has a time constant of {1 / rate:.3g} s ({rate:.3g} "
                   f"{unit}), shorter than the RK4 step Ts / substeps = {m.step:.3g} s "
                   f"(h x rate = {h_rate:.3g}; RK4 is stable below {bound:.3g}): the plant is "
                   f"{state} at these settings; {fix}")
    return out
