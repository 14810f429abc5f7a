"""The closed loop's mechanics: the scenario, the world (the compliant plane, its friction,
joint stops), the paper's controller, the plant and its integrators, one sample of the loop
and its compiled run.

- :mod:`~forcectrl.closedloop.scenario`: scenario files, validated
  (:func:`forcectrl.load_scenario`);
- :mod:`~forcectrl.closedloop.references`: the section-6 references;
- :mod:`~forcectrl.closedloop.controller`: eqs. (8), (10)-(16), (24)-(26);
- :mod:`~forcectrl.closedloop.dynamics`, :mod:`~forcectrl.closedloop.adaptation`: Slotine
  and Li's position loop with the dynamic parameters adapted online
  (``controller.dynamics``), and what a run of it measured;
- :mod:`~forcectrl.closedloop.surface`: the estimated plane normal;
- :mod:`~forcectrl.closedloop.environment`, :mod:`~forcectrl.closedloop.plant`: eqs. (1)
  and (7), friction at the contact, joint stops;
- :mod:`~forcectrl.closedloop.integrators`, :mod:`~forcectrl.closedloop.stiffness`: RK4,
  ROS2, CVODES and the substeps a contact needs;
- :mod:`~forcectrl.closedloop.sample`: one sample of the loop (controller + plant);
- :mod:`~forcectrl.closedloop.runs`: the whole run, compiled and cached;
- :mod:`~forcectrl.closedloop.pose`, :mod:`~forcectrl.closedloop.limits`: start poses and
  joint-limit events.

Imports: :mod:`forcectrl.io`, :mod:`forcectrl.symbolic`, :mod:`forcectrl.model`; never the
analysis, the plots or the orchestration above (:mod:`forcectrl.simulate`).
"""

from forcectrl.closedloop.sample import (
    AUX,
    LOG_FIELDS,
    closed_loop_step,
    controller_params,
    initial_closed_loop_state,
    initial_controller_state,
    log_fields,
    plant_noise,
    run_params,
)

__all__ = ["AUX", "LOG_FIELDS", "closed_loop_step", "controller_params",
           "initial_closed_loop_state", "initial_controller_state", "log_fields", "plant_noise",
           "run_params"]
