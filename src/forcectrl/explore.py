"""Explore closed-loop responses live: a browser app, also a notebook layout (issue 40).

``forcectrl explore SCENARIO`` serves it on 127.0.0.1 (``forcectrl.explore(scenario)``
returns the same layout for JupyterLab). Every run-time value of the scenario's document
gets a control generated from the document itself (:func:`controls`): a slider (ARIA role
``slider``, moved with the arrow keys) and a field for an exact value, a choice for the
force law, the force axes and the integrator. A change re-runs the scenario with that
override (:func:`forcectrl.simulate.run_scenario`) and redraws the paper's panels: the
normal force against f_d, the in-plane error, the height above the plane, theta_hat
against 1/k and the joints, with the metrics and the run's warnings. An invalid value shows
the validation's own message beside its field and keeps the last good result; a diverging
run shows its message. "Save" writes the settings as a scenario YAML to the one file named
when the explorer started (``--save FILE``), and shows the equivalent ``forcectrl simulate
... --set`` command and Python call. The page sets scenario values only: no paths, no
code.

Why Panel: it is the scientific Python ecosystem's maintained app framework on Bokeh; the
same layout is served to a browser and rendered in JupyterLab, its sliders are Bokeh's
(keyboard-reachable, ARIA ``slider``), and the plotted data live in Bokeh data sources that
a test reads back from the page exactly (float64, binary).

It needs the optional extra: ``pip install 'forcectrl[explore]'``.
"""

from __future__ import annotations

import math
import os
import secrets
import socket
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from forcectrl.closedloop.controller import FORCE_AXES, LAWS
from forcectrl.closedloop.integrators import INTEGRATORS
from forcectrl.closedloop.overrides import apply_overrides
from forcectrl.closedloop.scenario import Scenario, ScenarioError, load_scenario
from forcectrl.io.errors import InputError
from forcectrl.simulate import Result, SimulationError, run_scenario

__all__ = ["CHOICES", "Control", "ExploreError", "Explorer", "controls", "explore",
           "free_port", "serve"]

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

    @property
    def css(self) -> str:
        """The CSS class of its widgets in the page (``fc-environment-stiffness``)."""
        return "fc-" + self.path.replace(".", "-").replace("_", "-")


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
    from 0 to twice its value, or +-1 about 0; whole numbers by one) and each choice of
    :data:`CHOICES`; vectors, the robot and the file's own structure are left as they are.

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
        key = path.rsplit(".", 1)[-1]
        if path in CHOICES and isinstance(node, str):
            out.append(Control(path, node, 0, 0, 0, "", CHOICES[path]))
        elif isinstance(node, bool) or not isinstance(node, int | float):
            return
        elif key in _WHOLE:
            out.append(Control(path, node, 0, max(2 * node, 10), 1, ""))
        else:
            v = float(node)
            lo, hi = (0.0, 2 * v) if v > 0 else (2 * v, 0.0) if v < 0 else (-1.0, 1.0)
            out.append(Control(path, node, lo, hi, _nice_step(v), _UNITS.get(key, "")))

    walk(sc.document, "")
    return out


def free_port(host: str = "127.0.0.1") -> int:
    """A free TCP port on ``host``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _panel() -> Any:
    try:
        import panel as pn
    except ImportError:
        raise ExploreError("the explorer needs the optional extra: pip install "
                           "'forcectrl[explore]' (Panel and Bokeh)") from None
    return pn


def _series(r: Result) -> dict[str, dict[str, np.ndarray]]:
    """The plotted data of a run, by data source."""
    sc = r.scenario
    n = np.asarray(sc.environment.normal, dtype=float)
    e = r.p_d - r.p
    tangential = e - np.outer(e @ n, n)
    k = sc.environment.stiffness
    return {
        "force_source": {"t": r.t, "f_n": r.f @ n, "f_d": r.f_d @ n},
        "error_source": {"t": r.t, "e_t": np.linalg.norm(tangential, axis=1)},
        "height_source": {"t": r.t,
                          "h": (r.p - np.asarray(sc.environment.rest_point)) @ n},
        "theta_source": {"t": r.t, "theta_hat": np.asarray(r.theta_hat, dtype=float),
                         "inv_k": np.full(r.t.shape, 1.0 / k)},
        "joints_source": {"t": r.t, **{f"q{i + 1}": r.q[:, i] for i in range(r.q.shape[1])}},
    }


def _metrics_markdown(r: Result) -> str:
    rows = [f"| {k} | {v:.6g} |" for k, v in r.metrics.items()
            if isinstance(v, float) and math.isfinite(v)]
    return "| metric | value |\n|---|---|\n" + "\n".join(rows)


class Explorer:
    """The explorer's state and layout for one scenario (one per browser session).

    Parameters
    ----------
    scenario : Scenario, str or Path
        The scenario explored.
    save : path, optional
        The one file "Save" writes the settings to (a ``.yaml``); None: Save is off.
    """

    def __init__(self, scenario: Scenario | str | Path, save: str | Path | None = None
                 ) -> None:
        pn = _panel()
        self.base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.name = scenario if isinstance(scenario, str) else self.base.source
        self.save_path = None if save is None else Path(save)
        self.overrides: dict[str, Any] = {}
        self.result: Result | None = None
        self.last_seconds = 0.0
        self.controls = controls(self.base)
        self.sources: dict[str, Any] = {}
        self.messages: dict[str, Any] = {}
        self.status = pn.pane.Markdown("", css_classes=["fc-status"])
        self.metrics = pn.pane.Markdown("", css_classes=["fc-metrics"])
        self.warnings = pn.pane.Markdown("", css_classes=["fc-warnings"])
        self.command = pn.pane.Markdown("", css_classes=["fc-command"])
        self.layout = self._build(pn)
        self.run()

    # ------------------------------------------------------------------ running
    def set(self, path: str, value: Any) -> bool:
        """Set one override and re-run; False (the message beside the field, the last good
        result kept) when the value is refused or the run stops."""
        trial = {**self.overrides, path: value}
        try:
            sc = self.base.with_overrides(**trial)
        except (ScenarioError, InputError, ValueError, TypeError) as exc:
            self._message(path, str(exc))
            return False
        self._message(path, "")
        before, self.overrides = self.overrides, trial
        ok = self.run(sc)
        if not ok:
            self.overrides = before
        return ok

    def run(self, sc: Scenario | None = None) -> bool:
        """Run ``sc`` (by default the current settings) and redraw; a run that stops shows
        its message and keeps the last good result."""
        sc = sc or (self.base.with_overrides(**self.overrides) if self.overrides else self.base)
        t0 = time.perf_counter()
        try:
            r = run_scenario(sc)
        except (SimulationError, ScenarioError) as exc:
            self.status.object = f"**The run stopped:** {exc}"
            return False
        self.last_seconds = time.perf_counter() - t0
        self.result = r
        for name, data in _series(r).items():
            self.sources[name].data = data
        self.metrics.object = _metrics_markdown(r)
        warns = r.metrics.get("warnings") or []
        self.warnings.object = "\n".join(f"- {w}" for w in warns) or "no warnings"
        self.status.object = (f"ran in {self.last_seconds * 1e3:.0f} ms; "
                              f"overrides: {self.overrides or 'none'}")
        self.command.object = self.equivalent()
        return True

    def _message(self, path: str, text: str) -> None:
        pane = self.messages.get(path)
        if pane is not None:
            pane.object = f"**{text}**" if text else ""
            pane.visible = bool(text)

    # ------------------------------------------------------------------ files
    def document(self) -> dict:
        """The scenario document with the current settings."""
        return apply_overrides(self.base.document, self.overrides, f"{self.base.source} "
                                                                   f"(explore)")

    def equivalent(self) -> str:
        """The ``forcectrl simulate`` command and the Python call of the current settings."""
        def text(v: Any) -> str:
            return yaml.safe_dump(v, default_flow_style=True).replace("\n...", "").strip()
        sets = " ".join(f"--set {k}={text(v)}" for k, v in self.overrides.items())
        kwargs = ", ".join(f"{k!r}: {v!r}" for k, v in self.overrides.items())
        return (f"`forcectrl simulate {self.name} {sets}`\n\n"
                f"`forcectrl.simulate({str(self.name)!r}, **{{{kwargs}}})`")

    def save(self) -> Path:
        """Write the current settings as a scenario YAML to the file named at the start.

        Raises
        ------
        ExploreError
            Without a file named at the start.
        """
        if self.save_path is None:
            raise ExploreError("no file to save to: start the explorer with --save FILE")
        path = self.save_path
        tmp = path.parent / f".{path.name}.tmp-{secrets.token_hex(6)}"
        tmp.write_text("# written by forcectrl explore\n"
                       + yaml.safe_dump(self.document(), sort_keys=False), encoding="utf-8")
        os.replace(tmp, path)
        self.status.object = f"saved {path}"
        return path

    # ------------------------------------------------------------------ layout
    def _widget(self, pn: Any, c: Control) -> Any:
        """A control's widgets: a slider and an exact field (or a choice), and the message
        beside them."""
        msg = pn.pane.Markdown("", visible=False, css_classes=["fc-message", c.css])
        self.messages[c.path] = msg
        label = f"{c.path}" + (f" ({c.unit})" if c.unit else "")
        if c.choices:
            sel = pn.widgets.Select(name=label, options=list(c.choices), value=c.value,
                                    css_classes=[c.css])
            sel.param.watch(lambda e, p=c.path: self.set(p, e.new), "value")
            return pn.Column(sel, msg)
        cls = pn.widgets.IntSlider if c.step == 1 and c.path.rsplit(".", 1)[-1] in _WHOLE \
            else pn.widgets.FloatSlider
        from bokeh.models import PrintfTickFormatter

        slider = cls(name=label, start=c.start, end=c.end, step=c.step, value=c.value,
                     css_classes=[c.css, "fc-slider"],
                     **({} if cls is pn.widgets.IntSlider
                        else {"format": PrintfTickFormatter(format="%.6g")}))
        exact = pn.widgets.TextInput(name="", value=str(c.value), width=110,
                                     css_classes=[c.css, "fc-exact"])

        def moved(event: Any, p: str = c.path) -> None:
            if self.set(p, event.new):
                exact.value = str(event.new)

        def typed(event: Any, p: str = c.path) -> None:
            try:
                v = yaml.safe_load(event.new)
            except yaml.YAMLError:
                v = event.new
            if self.set(p, v) and isinstance(v, int | float) and c.start <= v <= c.end:
                slider.value = v
        slider.param.watch(moved, "value_throttled" if hasattr(slider, "value_throttled")
                           else "value")
        exact.param.watch(typed, "value")
        return pn.Column(pn.Row(slider, exact), msg)

    def _figure(self, pn: Any, name: str, title: str, ys: list[tuple[str, str]],
                ylabel: str) -> Any:
        from bokeh.models import ColumnDataSource
        from bokeh.plotting import figure

        src = ColumnDataSource(data={"t": [], **{y: [] for y, _ in ys}}, name=name)
        self.sources[name] = src
        fig = figure(title=title, height=220, sizing_mode="stretch_width",
                     x_axis_label="t (s)", y_axis_label=ylabel, name=name + "_figure")
        for (y, legend), color in zip(ys, ("#1f77b4", "#d62728", "#2ca02c", "#9467bd",
                                           "#8c564b", "#e377c2", "#7f7f7f"), strict=False):
            fig.line("t", y, source=src, legend_label=legend, color=color)
        fig.legend.location = "top_left"
        return pn.pane.Bokeh(fig)

    def _build(self, pn: Any) -> Any:
        n = len(self.base.q0)
        figs = [
            self._figure(pn, "force_source", "normal force against f_d",
                         [("f_n", "f n"), ("f_d", "f_d n")], "N"),
            self._figure(pn, "error_source", "in-plane error", [("e_t", "|e_t|")], "m"),
            self._figure(pn, "height_source", "height above the plane", [("h", "h")], "m"),
            self._figure(pn, "theta_source", "theta_hat against 1/k",
                         [("theta_hat", "theta_hat"), ("inv_k", "1/k")], "m/N"),
            self._figure(pn, "joints_source", "joints",
                         [(f"q{i + 1}", f"q{i + 1}") for i in range(n)], "rad or m"),
        ]
        label = {"label": "Save"} if "label" in pn.widgets.Button.param else {"name": "Save"}
        save = pn.widgets.Button(**label, css_classes=["fc-save"],
                                 disabled=self.save_path is None)
        save.on_click(lambda _e: self.save())
        side = pn.Column(*[self._widget(pn, c) for c in self.controls], width=420,
                         scroll=True, height=900)
        main = pn.Column(self.status, *figs, pn.Row(self.metrics, self.warnings),
                         pn.Row(save, self.command), sizing_mode="stretch_width")
        return pn.Row(side, main, sizing_mode="stretch_width")


def explore(scenario: Scenario | str | Path, save: str | Path | None = None) -> Any:
    """The explorer's layout for JupyterLab (a Panel object; display it in a cell).

    Raises
    ------
    ExploreError
        Without the ``[explore]`` extra.
    """
    return Explorer(scenario, save).layout


def serve(scenario: Scenario | str | Path, host: str = "127.0.0.1", port: int | None = None,
          show: bool = True, save: str | Path | None = None) -> None:  # pragma: no cover
    """Serve the explorer (one :class:`Explorer` per browser session) until interrupted,
    printing its URL first."""
    pn = _panel()
    port = port or free_port(host)
    print(f"forcectrl explore: http://{host}:{port}/ (Ctrl-C stops it)", flush=True)
    origins = [f"{host}:{port}", f"localhost:{port}", f"127.0.0.1:{port}"]
    pn.serve({"": lambda: Explorer(scenario, save).layout}, address=host, port=port,
             show=show, websocket_origin=origins, title="forcectrl explore",
             print_url=False)
