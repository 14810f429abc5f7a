"""The layout of the generated controller step: its force laws, task orientations, state
and run-time parameters.

modelgen emits the steps with this layout (:mod:`modelgen.controller`) and the runtime
loads them by it (:mod:`forcectrl.closedloop.controller`), so both read it from here. The module
imports nothing of the runtime: a change to the loader, the plant or the cache does not
change what the generator writes.
"""

from __future__ import annotations

__all__ = ["LAWS", "N_PARAMS", "N_STATE", "ORIENTATIONS", "PARAMS", "STATE",
           "controller_name", "task_dimension"]

LAWS = ("regulation", "known_stiffness", "adaptive")
#: task orientation modes: ``none`` (position, m = 3), ``full`` (pose, m = 6), ``axis``
#: (position and the tool's approach axis, its roll left free, m = 5)
ORIENTATIONS = ("none", "full", "axis")
#: controller state, as laid out by the generated step (``phibar_set`` is 0 before sample 0)
STATE = ("xi_x", "xi_y", "xi_z", "xid_x", "xid_y", "xid_z", "phibar_x", "phibar_y",
         "phibar_z", "theta_hat", "phibar_set")
#: run-time parameter vector of the generated step (``kq``: the null-space posture's
#: stiffness; the posture itself is the step's input ``q_post``)
PARAMS = ("kP", "kD", "lambda1", "lambda2", "lambda3", "gamma", "k_hat", "Ts", "kP_o", "kD_o",
          "kN", "kq")
N_STATE = len(STATE)
N_PARAMS = len(PARAMS)


def task_dimension(orientation: str) -> int:
    """m: 3 for the position task (``none``), 6 for the pose (``full``), 5 for the position
    and approach axis (``axis``)."""
    return {"none": 3, "full": 6, "axis": 5}[orientation]


def controller_name(law: str, orientation: str = "none") -> str:
    """The generated step's name: ``controller_<law>`` for the position task,
    ``controller_<law>_<orientation>`` otherwise."""
    return f"controller_{law}" + ("" if orientation == "none" else f"_{orientation}")
