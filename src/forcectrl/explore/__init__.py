"""Explore closed-loop responses live: a browser app, also a notebook layout (issue 40).

``forcectrl explore SCENARIO`` serves it on 127.0.0.1 (``forcectrl.explore(scenario)``
returns the same layout for JupyterLab). Every run-time value of the scenario's document
gets a control generated from the document itself (:func:`controls`): a slider (ARIA role
``slider``, moved with the arrow keys) and a field for an exact value, one per entry of a
vector, two tilts of the plane, a choice for the force law, the force axes and the
integrator, and the friction, payload, noise and delays a scenario may lack
(:data:`ABSENT`). A change re-runs the scenario with that override
(:func:`forcectrl.simulate.run_scenario`; served, in a worker thread, a newer change
superseding a run in flight) and redraws the paper's panels: the normal force against
f_d, the in-plane error, the height above the plane, theta_hat against 1/k and the joints,
with the metrics and the run's warnings; the adapted parameters and the Lyapunov function
with ``controller.dynamics``; the arm in 3-D at a time scrubber; a pinned run as an
overlay; and a sweep of one or two fields drawn as a curve or a map, a click loading its
run. An invalid value shows the validation's own message beside its field and keeps the
last good result; a diverging run shows its message. "Save" writes the settings as a
scenario YAML to the one file named when the explorer started (``--save FILE``), and shows
the equivalent ``forcectrl simulate ... --set`` command and Python call. The page sets
scenario values only: no paths, no code.

Why Panel: it is the scientific Python ecosystem's maintained app framework on Bokeh; the
same layout is served to a browser and rendered in JupyterLab, its sliders are Bokeh's
(keyboard-reachable, ARIA ``slider``), and the plotted data live in Bokeh data sources that
a test reads back from the page exactly (float64, binary).

It needs the optional extra: ``pip install 'forcectrl[explore]'``.
"""

from forcectrl.explore.app import Explorer, explore, free_port, serve
from forcectrl.explore.controls import (
    ABSENT,
    CHOICES,
    TILTS,
    Control,
    ExploreError,
    controls,
    tilted,
)
from forcectrl.explore.views import _series

__all__ = ["ABSENT", "CHOICES", "TILTS", "Control", "ExploreError", "Explorer", "_series",
           "controls", "explore", "free_port", "serve", "tilted"]
