"""The explorer's controls, generated from a scenario's document (:func:`controls`): a slider and
an exact field for each number, an entry of a vector, the plane's tilt, a choice, and the
run-time values a scenario may lack (:data:`ABSENT`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcectrl.closedloop.controller import FORCE_AXES, LAWS
from forcectrl.closedloop.fields import recording_bounds
from forcectrl.closedloop.integrators import INTEGRATORS
from forcectrl.closedloop.overrides import plain_copy
from forcectrl.closedloop.parsing import scenario_fields
from forcectrl.closedloop.scenario import Scenario
from forcectrl.io.errors import InputError

#: the fields that are a choice among names, and the names
CHOICES: dict[str, tuple[str, ...]] = {
    "controller.law": LAWS, "controller.force_axes": FORCE_AXES,
    "simulation.integrator": ("auto", *INTEGRATORS)}


#: units by a field's last key (the scenario schema's, docs/scenarios.md)
_UNITS = {"stiffness": "N/m", "Ts": "s", "duration": "s", "rise": "s", "hold": "s",
          "fall": "s", "rest": "s", "kP": "1/s^2", "kD": "1/s", "kP_o": "1/s^2",
          "kD_o": "1/s", "kN": "1/s", "lambda1": "1/s^2", "lambda2": "1/s", "lambda3": "1/s",
          "gamma": "m/N/s", "k_hat": "N/m", "theta0": "m/N", "coefficient": "",
          "slip_velocity": "m/s", "mass": "kg", "contact_threshold": "N",
          "force_noise_std": "N", "tolerance": "rad", "max_condition": ""}


#: whole-number fields
_WHOLE = ("teeth", "substeps", "seed", "force_delay", "position_delay")


class ExploreError(InputError):
    """The explorer cannot start: the extra is missing, or a bad ``--save`` or host."""


@dataclass(frozen=True)
class Control:
    """One run-time value of a scenario and its control."""

    path: str
    """The dotted YAML path (an override name, as ``--set`` takes it)."""
    value: Any
    """Its value in the scenario."""
    start: float
    """The slider's lower end."""
    end: float
    """The slider's upper end."""
    step: float
    """The slider's step (a keyboard arrow moves it by one)."""
    unit: str
    """The value's unit ('' where it has none)."""
    choices: tuple[str, ...] = ()
    """The names a choice field takes (empty for a number)."""
    absent: bool = False
    """A value the scenario lacks (:data:`ABSENT`): setting it adds its section or field,
    setting it back to :attr:`value` removes the override again."""

    @property
    def css(self) -> str:
        """The CSS class of its widgets in the page (``fc-environment-stiffness``,
        ``fc-start-point-2`` for ``start.point[2]``, ``fc-environment-normal-tilt-x``)."""
        text = self.path.replace("[", ".").replace("]", "").replace("@", ".")
        return "fc-" + text.replace(".", "-").replace("_", "-")


#: run-time values a scenario may lack, each with the value that means its absence and its
#: slider (start, end, step): friction at the contact, a payload, the sensor's noise and
#: delays, the plant's model errors (``plant`` section, docs/scenarios.md)
ABSENT: dict[str, tuple[float, float, float, float]] = {
    "environment.friction.coefficient": (0.0, 0.0, 1.0, 0.01),
    "plant.payload.mass": (0.0, 0.0, 2.0, 0.05),
    "plant.force_noise_std": (0.0, 0.0, 1.0, 0.02),
    "plant.force_delay": (0, 0, 10, 1),
    "plant.position_delay": (0, 0, 10, 1),
    "plant.inertia_scale": (1.0, 0.5, 1.5, 0.02),
    "plant.friction_scale": (1.0, 0.0, 2.0, 0.05)}


#: what :meth:`Explorer._edit` gives for an override to drop
_REMOVE = object()


#: the plane's tilt controls: the document's normal turned about x, then about y (degrees)
TILTS = ("environment.normal@tilt_x", "environment.normal@tilt_y")


def _nice_step(v: float) -> float:
    """A step of about a fiftieth of ``v``, 1, 2 or 5 times a power of ten."""
    raw = abs(v) / 50 if v else 0.02
    e = math.floor(math.log10(raw))
    for m in (1, 2, 5, 10):
        if m * 10.0 ** e >= raw:
            return m * 10.0 ** e
    return 10.0 ** (e + 1)


def controls(sc: Scenario) -> list[Control]:
    """A control for every run-time value of ``sc``'s document: each number (the slider
    from 0 to twice its value, or +-1 about 0, kept within the bounds the validation checks
    it against: ``> 0`` from one step up, ``>= 0``, its kind's magnitude; whole numbers by
    one), each entry of a
    vector (``start.point[2]``), the plane's tilt about x and y (:data:`TILTS`, in place of
    the normal's entries), each choice of :data:`CHOICES`, and the values of :data:`ABSENT`
    the document lacks; the robot and the file's own structure are left as they are.

    Examples
    --------
    >>> from forcectrl import load_scenario
    >>> c = {c.path: c for c in controls(load_scenario("paper_adaptive"))}
    >>> c["environment.stiffness"].value, c["environment.stiffness"].step
    (5000, 100.0)
    """
    out: list[Control] = []

    def walk(node: Any, path: str) -> None:
        if isinstance(node, Mapping):
            for k, v in node.items():
                walk(v, f"{path}.{k}" if path else str(k))
            return
        if path == "environment.normal":
            out.extend(Control(t, 0.0, -45.0, 45.0, 0.5, "deg") for t in TILTS)
            return
        if isinstance(node, list) and 0 < len(node) <= 16 and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in node):
            for i, v in enumerate(node):
                walk(v, f"{path}[{i}]")
            return
        key = path.rsplit(".", 1)[-1].split("[")[0]
        if path in CHOICES and isinstance(node, str):
            out.append(Control(path, node, 0, 0, 0, "", CHOICES[path]))
        elif isinstance(node, bool) or not isinstance(node, int | float):
            return
        elif key in _WHOLE:
            out.append(Control(path, node, 0, max(2 * node, 10), 1, ""))
        else:
            v = float(node)
            lo, hi = (0.0, 2 * v) if v > 0 else (2 * v, 0.0) if v < 0 else (-1.0, 1.0)
            step = _nice_step(v)
            low, high, excluded = bounds.get(path, (-math.inf, math.inf, False))
            lo, hi = max(lo, low + step if excluded else low), min(hi, high)
            out.append(Control(path, node, lo, max(hi, lo), step, _UNITS.get(key, "")))

    with recording_bounds() as bounds:  # the schema's own checks, read off a validation
        scenario_fields(plain_copy(sc.document), sc.source, sc.name)
    walk(sc.document, "")
    present = {c.path for c in out}
    for path, (neutral, lo, hi, step) in ABSENT.items():
        if path not in present and not _in(sc.document, path):
            out.append(Control(path, neutral, lo, hi, step, _UNITS.get(path.rsplit(".", 1)[-1],
                                                                        ""), absent=True))
    return out


def _in(doc: Any, path: str) -> bool:
    """Whether the document has the dotted ``path``."""
    for key in path.split("."):
        if not isinstance(doc, Mapping) or key not in doc:
            return False
        doc = doc[key]
    return True


def _at(doc: Any, path: str) -> Any:
    """The document's value at the dotted ``path``."""
    for key in path.split("."):
        doc = doc[key]
    return doc


def tilted(normal: Any, tilt_x: float, tilt_y: float) -> list[float]:
    """``normal`` turned by ``tilt_x`` degrees about x, then ``tilt_y`` about y.

    Examples
    --------
    >>> [round(v, 12) for v in tilted([0, 0, 1], 0.0, 90.0)]
    [1.0, 0.0, 0.0]
    """
    a, b = math.radians(tilt_x), math.radians(tilt_y)
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    return (ry @ rx @ np.asarray(normal, dtype=float)).tolist()
