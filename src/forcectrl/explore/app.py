"""The explorer's app: its state, its runs and sweeps, the layout for a browser or JupyterLab
(:class:`Explorer`, :func:`explore`) and the server (:func:`serve`)."""

from __future__ import annotations

import math
import os
import secrets
import socket
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from forcectrl.closedloop.overrides import apply_overrides
from forcectrl.closedloop.runs import announcing_builds
from forcectrl.closedloop.scenario import Scenario, ScenarioError, load_scenario
from forcectrl.explore.background import _COMPILING, _LONG, _scheduler, _Superseded
from forcectrl.explore.controls import (
    _REMOVE,
    _WHOLE,
    TILTS,
    Control,
    ExploreError,
    _at,
    controls,
    tilted,
)
from forcectrl.explore.views import _bounds, _metrics_markdown, _series, _sweep_fields, _view
from forcectrl.io.errors import InputError
from forcectrl.scene import start_scene
from forcectrl.simulate import Result, SimulationError, run_is_compiled, run_scenario
from forcectrl.sweeps import METRICS, sweep

__all__ = ["Explorer", "explore", "free_port", "serve"]


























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
















class Explorer:
    """The explorer's state and layout for one scenario (one per browser session).

    Parameters
    ----------
    scenario : Scenario, str or Path
        The scenario explored.
    save : path, optional
        The one file "Save" writes the settings to (a ``.yaml``); None: Save is off.
    """

    def __init__(self, scenario: Scenario | str | Path, save: str | Path | None = None,
                 background: bool = False) -> None:
        pn = _panel()
        self.background = background
        """Served: a change runs in a worker thread and the page redraws when it ends; a
        newer change supersedes a run in flight (it stops at its next chunk), and a change
        of the compiled structure says that it compiles."""
        self._generation = 0
        self._good: dict[str, Any] = {}
        self._good_tilts = dict.fromkeys(TILTS, 0.0)
        self.superseded = 0
        """Runs stopped in flight by a newer change."""
        self.threads: list[threading.Thread] = []
        """The worker threads started (the last few)."""
        self.base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.name = scenario if isinstance(scenario, str) else self.base.source
        self.save_path = None if save is None else Path(save)
        self.overrides: dict[str, Any] = {}
        self.result: Result | None = None
        self.last_seconds = 0.0
        self.controls = controls(self.base)
        self._by_path = {c.path: c for c in self.controls}
        self.tilts = dict.fromkeys(TILTS, 0.0)
        """The plane's tilt about x and about y now (degrees, :data:`TILTS`)."""
        self.sources: dict[str, Any] = {}
        self.figures: dict[str, Any] = {}
        self.spans: dict[str, list[Any]] = {}
        """Per panel, its horizontal lines (limits, stops, the true normal)."""
        self.pins: dict[str, Any] = {}
        """Per data source, the pinned run's copy (drawn faint, dashed)."""
        self.messages: dict[str, Any] = {}
        self.status = pn.pane.Markdown("", css_classes=["fc-status"])
        self.metrics = pn.pane.Markdown("", css_classes=["fc-metrics"])
        self.warnings = pn.pane.Markdown("", css_classes=["fc-warnings"])
        self.command = pn.pane.Markdown("", css_classes=["fc-command"])
        self.sweep_table: Any = None
        """The last sweep's table (:func:`forcectrl.sweeps.sweep`), or None."""
        self.sweep_progress = pn.indicators.Progress(value=0, max=1, width=300,
                                                     css_classes=["fc-sweep-progress"])
        self.sweep_status = pn.pane.Markdown("", css_classes=["fc-sweep-status"])
        self.layout = self._build(pn)
        self.run()

    # ------------------------------------------------------------------ running
    def set(self, path: str, value: Any) -> bool:
        """Set one control's value and re-run; False (the message beside the field, the last
        good result kept) when the value is refused or the run stops. ``path`` is an
        override name, an entry of a vector (``start.point[2]``) or a tilt (:data:`TILTS`);
        an absent value (:data:`ABSENT`) set back to its neutral value drops its override."""
        try:
            key, edit = self._edit(path, value)
            trial = {k: v for k, v in self.overrides.items() if k != key}
            if edit is not _REMOVE:
                trial[key] = edit
            sc = self.base.with_overrides(**trial) if trial else self.base
        except (ScenarioError, InputError, ValueError, TypeError) as exc:
            self._message(path, str(exc))
            return False
        self._message(path, "")
        if path in TILTS:
            self.tilts[path] = float(value)
        return self._apply(sc, trial)

    def _apply(self, sc: Scenario, trial: dict[str, Any]) -> bool:
        """Make ``trial`` (validated as ``sc``) the settings and run them: served and slow,
        in a worker thread; else here, the last good settings back when the run stops."""
        before, self.overrides = self.overrides, trial
        if self.background and self._doc() is not None and self._in_background(sc):
            self._start(sc)
            return True
        ok = self.run(sc)
        if not ok:
            self.overrides, self.tilts = before, dict(self._good_tilts)
        return ok

    def _edit(self, path: str, value: Any) -> tuple[str, Any]:
        """The override a control's change makes: its name and value (:data:`_REMOVE`:
        drop it)."""
        if path in TILTS:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{path}: expected a number of degrees, got {value!r}")
            tilts = {**self.tilts, path: float(value)}
            return "environment.normal", tilted(_at(self.base.document, "environment.normal"),
                                                tilts[TILTS[0]], tilts[TILTS[1]])
        if path.endswith("]") and "[" in path:
            base, index = path[:-1].split("[")
            vec = list(self.overrides.get(base, _at(self.base.document, base)))
            vec[int(index)] = value
            return base, vec
        c = self._by_path.get(path)
        if c is not None and c.absent and value == c.value:
            return path, _REMOVE
        return path, value

    # ------------------------------------------------------------------ sweeps
    def sweep(self, vary: Mapping[str, Any], metric: str = "force_rms_error") -> Any:
        """Sweep the current settings over ``vary`` (override name -> values, or a range
        ``a:b:n[:log]``; one or two fields) and draw ``metric``: a curve over one field, a
        heat map over two (:func:`forcectrl.sweeps.sweep`, its progress in the page).
        Returns the sweep's table; clicking a run's point (or :meth:`load_run`) loads it.

        Raises
        ------
        ExploreError
            For no field or more than two, a field no scenario value names (a vector's
            entry or a tilt: sweep the whole field by name), a malformed range or a
            metric the table lacks.
        """
        fields = _sweep_fields(vary, metric)
        base = self.base.with_overrides(**self.overrides) if self.overrides else self.base
        self.sweep_progress.value, self.sweep_progress.max = 0, math.prod(map(len,
                                                                              fields.values()))
        table = sweep(base, fields, progress=self._sweep_told)
        self._sweep_done(table, list(fields), metric)
        return table

    def _sweep_told(self, done: int, total: int, message: str = "") -> None:
        self.sweep_progress.max, self.sweep_progress.value = max(total, 1), done
        self.sweep_status.object = f"sweep: {done} of {total} runs {message}".strip()

    def _sweep_done(self, table: Any, fields: list[str], metric: str) -> None:
        self.sweep_table = table
        self._draw_sweep(table, fields, metric)
        ok = int((table.status == "ok").sum())
        self.sweep_status.object = (f"sweep: {len(table)} runs, {ok} ok; click a point to "
                                    f"load its run")

    def start_sweep(self, vary: Mapping[str, Any], metric: str = "force_rms_error") -> None:
        """:meth:`sweep` from the page: served, in a worker thread, its progress bar moving
        as the runs end (else as :meth:`sweep`). Bad fields or ranges say why in the page."""
        doc = self._doc() if self.background else None
        try:
            fields = _sweep_fields(vary, metric)
            base = self.base.with_overrides(**self.overrides) if self.overrides else self.base
            if doc is None:
                self.sweep(fields, metric)
                return
        except (ExploreError, ScenarioError) as exc:
            self.sweep_status.object = f"**The sweep cannot run:** {exc}"
            return

        on_page = _scheduler(doc)

        def told(done: int, total: int, message: str = "") -> None:
            on_page(lambda: self._sweep_told(done, total, message))

        def work() -> None:
            try:
                table = sweep(base, fields, progress=told)
            except (ExploreError, ScenarioError) as exc:
                text = f"**The sweep cannot run:** {exc}"
                on_page(lambda: setattr(self.sweep_status, "object", text))
                return
            on_page(lambda: self._sweep_done(table, list(fields), metric))

        self.sweep_status.object = f"sweep: 0 of {math.prod(map(len, fields.values()))} runs"
        thread = threading.Thread(target=work, daemon=True, name="forcectrl-explore-sweep")
        self.threads = [*self.threads[-7:], thread]
        thread.start()

    def load_run(self, i: int) -> bool:
        """Load run ``i`` of the last sweep: its varied values become the settings."""
        row = self.sweep_table.iloc[i]
        fields = [c for c in self.sweep_table.columns if c not in (*METRICS, "status",
                                                                     "message")]
        edits = {k: (v.item() if hasattr(v, "item") else v) for k, v in row[fields].items()}
        trial = {**self.overrides, **edits}
        try:
            sc = self.base.with_overrides(**trial)
        except (ScenarioError, InputError, ValueError, TypeError) as exc:
            self.status.object = f"**Run {i} cannot be loaded:** {exc}"
            return False
        return self._apply(sc, trial)

    def _draw_sweep(self, table: Any, fields: list[str], metric: str) -> None:
        """The sweep's source: a point per run (x, y, the metric and its colour)."""
        from bokeh.palettes import Viridis256

        values = np.array([np.nan if v is None else float(v) for v in table[metric]])
        finite = values[np.isfinite(values)]
        lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        frac = np.clip((values - lo) / ((hi - lo) or 1.0), 0, 1)
        colors = [Viridis256[int(f * 255)] if np.isfinite(f) else "#cccccc" for f in frac]
        x = table[fields[0]].astype(float).to_numpy()
        y = values if len(fields) == 1 else table[fields[1]].astype(float).to_numpy()
        self.sweep_source.data = {"x": x, "y": y, "metric": values, "color": colors,
                                  "run": np.arange(len(table))}
        fig = self.sweep_figure
        fig.title.text = (f"{metric} over {fields[0]}" if len(fields) == 1 else
                          f"{metric} over {fields[0]} and {fields[1]} ({lo:.3g} to {hi:.3g})")
        fig.xaxis.axis_label = fields[0]
        fig.yaxis.axis_label = metric if len(fields) == 1 else fields[1]

    # ------------------------------------------------------------------ the arm in 3-D
    def show_time(self, t: float | None = None) -> None:
        """The 3-D view at time ``t`` of the current run (default: where its scrubber is):
        the arm's link frames (the plant's arm, ``frames(q(t))``), the tool's trace up to
        ``t``, the plane's patch and the path, projected orthographically from the view's
        azimuth and elevation (degrees)."""
        r = self.result
        if r is None:
            return
        if t is None:
            t = self.scene_time.value
        i = int(np.clip(np.searchsorted(r.t, t - 1e-12), 0, len(r.t) - 1))
        arm = r.scenario.arm
        skeleton = np.asarray(arm.frames(r.q[i]), dtype=float)
        scene = start_scene(r.scenario)
        view = _view(self.scene_azimuth.value, self.scene_elevation.value)
        project = lambda pts: np.asarray(pts, dtype=float) @ view.T  # noqa: E731
        every = max(1, (i + 1) // 1000)  # at most ~1000 points of the trace to the page
        arm2, trace2 = project(skeleton), project(r.p[:i + 1:every])
        plane2, path2 = project(np.vstack([scene.plane, scene.plane[:1]])), project(scene.path)
        self.scene_sources["arm"].data = {"x": arm2[:, 0], "y": arm2[:, 1]}
        self.scene_sources["trace"].data = {"x": trace2[:, 0], "y": trace2[:, 1]}
        self.scene_sources["plane"].data = {"x": plane2[:, 0], "y": plane2[:, 1]}
        self.scene_sources["path"].data = {"x": path2[:, 0], "y": path2[:, 1]}
        self.scene_figure.title.text = (f"the arm at t = {r.t[i]:.3f} s (azimuth "
                                        f"{self.scene_azimuth.value:g} deg, elevation "
                                        f"{self.scene_elevation.value:g} deg)")

    def _scene_view(self, pn: Any) -> Any:
        """The 3-D view's figure, its time scrubber and its view angles."""
        from bokeh.models import ColumnDataSource
        from bokeh.plotting import figure

        fig = figure(title="the arm", height=420, width=420, match_aspect=True,
                     name="scene_figure", tools="pan,wheel_zoom,reset")
        fig.axis.visible = False
        self.scene_sources = {k: ColumnDataSource(data={"x": [], "y": []}, name=f"scene_{k}")
                              for k in ("arm", "trace", "plane", "path")}
        fig.patch("x", "y", source=self.scene_sources["plane"], color="orange", alpha=0.25)
        fig.line("x", "y", source=self.scene_sources["path"], color="black", line_dash="dashed")
        fig.line("x", "y", source=self.scene_sources["trace"], color="#d62728", width=2)
        fig.line("x", "y", source=self.scene_sources["arm"], color="#444444", width=5)
        fig.scatter("x", "y", source=self.scene_sources["arm"], color="#444444", size=8)
        self.scene_figure = fig
        duration = float(self.base.duration)
        self.scene_time = pn.widgets.FloatSlider(name="time (s)", start=0.0, end=duration,
                                                 step=max(self.base.Ts, duration / 500),
                                                 value=duration, css_classes=["fc-scene-time"])
        self.scene_azimuth = pn.widgets.FloatSlider(name="azimuth (deg)", start=-180, end=180,
                                                    step=5, value=-60.0,
                                                    css_classes=["fc-scene-azimuth"])
        self.scene_elevation = pn.widgets.FloatSlider(name="elevation (deg)", start=-90,
                                                      end=90, step=5, value=20.0,
                                                      css_classes=["fc-scene-elevation"])
        for w in (self.scene_time, self.scene_azimuth, self.scene_elevation):
            w.param.watch(lambda _e: self.show_time(), "value")
        return pn.Column("### The arm", pn.pane.Bokeh(fig), self.scene_time,
                         pn.Row(self.scene_azimuth, self.scene_elevation))

    def pin(self) -> None:
        """Keep the run drawn now as a faint overlay (the next runs draw over it)."""
        for name, src in self.sources.items():
            self.pins[name].data = dict(src.data)

    def unpin(self) -> None:
        """Drop the pinned overlay."""
        for src in self.pins.values():
            src.data = {k: [] for k in src.data}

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
        self._show(r, time.perf_counter() - t0)
        return True

    def _in_background(self, sc: Scenario) -> bool:
        """Whether a served change runs in a worker thread: when its closed loop is not
        compiled in this process yet (it compiles: seconds) or the run is long (over
        :data:`_LONG` joint-samples, about 0.1 s). A short run goes in the page's own
        callback: its redraw then reaches the page 30-40 ms sooner than from a thread's
        next-tick callback, and no newer change can come while it runs."""
        return sc.steps * sc.model.n > _LONG or not run_is_compiled(sc)

    def _doc(self) -> Any:
        """The served page's document (None in JupyterLab or without a server)."""
        import panel as pn

        return pn.state.curdoc

    def _start(self, sc: Scenario) -> None:
        """Run ``sc`` in a worker thread; its result is drawn on the page's next tick
        unless a newer change came first (:attr:`background`)."""
        self._generation += 1
        gen, on_page = self._generation, _scheduler(self._doc())

        def later(fn: Any, *args: Any) -> None:
            on_page(lambda: fn(gen, *args))

        def check(_done: int, _total: int, _message: str = "") -> None:
            if gen != self._generation:
                raise _Superseded

        def work() -> None:
            t0 = time.perf_counter()
            try:
                with announcing_builds(lambda: later(self._say, _COMPILING)):
                    r = run_scenario(sc, progress=check)
            except _Superseded:
                self.superseded += 1
                return
            except (SimulationError, ScenarioError) as exc:
                later(self._failed, exc)
                return
            later(self._finish, r, time.perf_counter() - t0)

        # no "running" message: a status change re-lays the page out (tens of ms)
        thread = threading.Thread(target=work, daemon=True, name="forcectrl-explore-run")
        self.threads = [*self.threads[-7:], thread]
        thread.start()

    def _say(self, gen: int, text: str) -> None:
        if gen == self._generation:
            self.status.object = text

    def _finish(self, gen: int, r: Result, seconds: float) -> None:
        if gen == self._generation:
            self._show(r, seconds)

    def _failed(self, gen: int, exc: Exception) -> None:
        if gen == self._generation:  # the last good settings again
            self.status.object = f"**The run stopped:** {exc}"
            self.overrides, self.tilts = dict(self._good), dict(self._good_tilts)

    def _show(self, r: Result, seconds: float) -> None:
        """Draw the run ``r`` (it took ``seconds``) as the current one."""
        self.last_seconds = seconds
        self.result = r
        self._good, self._good_tilts = dict(self.overrides), dict(self.tilts)
        for name, data in _series(r).items():
            self.sources[name].data = data
        self._draw_bounds(r)
        self.metrics.object = _metrics_markdown(r)
        warns = r.metrics.get("warnings") or []
        self.warnings.object = "\n".join(f"- {w}" for w in warns) or "no warnings"
        self.status.object = (f"ran in {self.last_seconds * 1e3:.0f} ms; "
                              f"overrides: {self.overrides or 'none'}")
        self.command.object = self.equivalent()
        self.show_time()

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
        pin = ColumnDataSource(data={"t": [], **{y: [] for y, _ in ys}}, name=name + "_pin")
        self.sources[name], self.pins[name] = src, pin
        fig = figure(title=title, height=220, sizing_mode="stretch_width",
                     x_axis_label="t (s)", y_axis_label=ylabel, name=name + "_figure")
        for (y, legend), color in zip(ys, ("#1f77b4", "#d62728", "#2ca02c", "#9467bd",
                                           "#8c564b", "#e377c2", "#7f7f7f"), strict=False):
            fig.line("t", y, source=pin, color=color, alpha=0.35, line_dash="dashed")
            fig.line("t", y, source=src, legend_label=legend, color=color)
        fig.legend.location = "top_left"
        self.figures[name] = fig
        return pn.pane.Bokeh(fig)

    def _draw_bounds(self, r: Result) -> None:
        """The panels' horizontal lines of run ``r`` (:func:`_bounds`): Bokeh spans, moved
        in place (nothing sent but their positions), hidden where a line is absent."""
        from bokeh.models import Span

        for name, values in _bounds(r).items():
            spans = self.spans.setdefault(name, [])
            fig = self.figures[name]
            while len(spans) < len(values):
                span = Span(location=0.0, dimension="width", line_dash="dashed",
                            line_color="#888888", line_width=1)
                fig.add_layout(span)
                spans.append(span)
            for span, v in zip(spans, values, strict=False):
                span.visible = bool(np.isfinite(v))
                span.location = float(v) if np.isfinite(v) else 0.0

    def _sweep_view(self, pn: Any) -> Any:
        """The sweep's fields, ranges and metric, its button, progress and figure (a point
        per run, coloured by the metric; a click loads the run)."""
        from bokeh.models import ColumnDataSource, TapTool
        from bokeh.plotting import figure

        names = [c.path for c in self.controls if not c.choices and "[" not in c.path
                 and "@" not in c.path]
        first = next((c for c in self.controls if c.path == "environment.stiffness"),
                     self.controls[0])
        field1 = pn.widgets.Select(name="sweep field", options=names, value=first.path,
                                   css_classes=["fc-sweep-field1"])
        v = float(first.value or 1.0)
        range1 = pn.widgets.TextInput(name="values (a:b:n, a:b:n:log or v1,v2,...)",
                                      value=f"{v / 2:g}:{2 * v:g}:9",
                                      css_classes=["fc-sweep-range1"])
        field2 = pn.widgets.Select(name="second field", options=["(none)", *names],
                                   value="(none)", css_classes=["fc-sweep-field2"])
        range2 = pn.widgets.TextInput(name="its values", value="",
                                      css_classes=["fc-sweep-range2"])
        numbers = [m for m in METRICS if m not in ("contact", "window_truncated")]
        metric = pn.widgets.Select(name="metric", options=numbers, value="force_rms_error",
                                   css_classes=["fc-sweep-metric"])
        label = "label" if "label" in pn.widgets.Button.param else "name"
        go = pn.widgets.Button(**{label: "Run sweep"}, css_classes=["fc-sweep-run"])

        def run(_event: Any) -> None:
            vary = {field1.value: range1.value}
            if field2.value != "(none)":
                vary[field2.value] = range2.value
            self.start_sweep(vary, metric.value)
        go.on_click(run)
        self.sweep_source = ColumnDataSource(
            data={"x": [], "y": [], "metric": [], "color": [], "run": []}, name="sweep_source")
        self.sweep_figure = figure(title="sweep", height=300, sizing_mode="stretch_width",
                                   name="sweep_figure", tools="tap,pan,wheel_zoom,reset")
        self.sweep_figure.scatter("x", "y", source=self.sweep_source, color="color", size=12)
        self.sweep_figure.select_one(TapTool).mode = "replace"

        def tapped(_attr: str, _old: Any, new: list[int]) -> None:
            if new:
                self.load_run(int(self.sweep_source.data["run"][new[0]]))
        self.sweep_source.selected.on_change("indices", tapped)
        return pn.Column("### Sweep", pn.Row(field1, range1), pn.Row(field2, range2),
                         pn.Row(metric, go, self.sweep_progress), self.sweep_status,
                         pn.pane.Bokeh(self.sweep_figure), sizing_mode="stretch_width")

    def _build(self, pn: Any) -> Any:
        n = len(self.base.q0)
        scene = self._scene_view(pn)
        figs = [
            self._figure(pn, "force_source", "normal force against f_d",
                         [("f_n", "f n"), ("f_d", "f_d n")], "N"),
            self._figure(pn, "error_source", "in-plane error", [("e_t", "|e_t|")], "m"),
            self._figure(pn, "height_source", "height above the plane", [("h", "h")], "m"),
            self._figure(pn, "theta_source", "theta_hat against 1/k",
                         [("theta_hat", "theta_hat"), ("inv_k", "1/k")], "m/N"),
            self._figure(pn, "joints_source", "joints against their limits and stops",
                         [(f"q{i + 1}", f"q{i + 1}") for i in range(n)], "rad or m"),
        ]
        # the other panels in tabs drawn when opened (a closed tab's data are not sent: a
        # slider's redraw carries the open panels' only)
        more = [("torques", self._figure(pn, "torques_source", "torques against their limits",
                                         [(f"u{i + 1}", f"u{i + 1}") for i in range(n)],
                                         "N m or N")),
                ("normal estimate", self._figure(
                    pn, "normal_source", "the normal estimate against the plane's",
                    [(f"n{i + 1}", f"n_hat {'xyz'[i]}") for i in range(3)], ""))]
        if self.base.dynamics is not None:  # the adaptive-dynamics law's own panels
            more += [
                ("adapted parameters", self._figure(
                    pn, "params_source", "adapted parameters (relative)",
                    [("error", "|theta_hat - theta| / |theta|"),
                     ("drift", "|theta_hat - theta_hat(0)| / |theta_hat(0)|")], "")),
                ("Lyapunov", self._figure(pn, "lyapunov_source", "Lyapunov function",
                                          [("V", "V"), ("balance", "V + int s^T K_D s")],
                                          "N m")),
            ]
        figs.append(pn.Tabs(("(closed)", pn.pane.Markdown("open a tab to draw it")), *more,
                            dynamic=True, css_classes=["fc-more"]))
        label = {"label": "Save"} if "label" in pn.widgets.Button.param else {"name": "Save"}
        save = pn.widgets.Button(**label, css_classes=["fc-save"],
                                 disabled=self.save_path is None)
        save.on_click(lambda _e: self.save())
        pin = pn.widgets.Button(**{k: "Pin" for k in label}, css_classes=["fc-pin"])
        pin.on_click(lambda _e: self.pin())
        unpin = pn.widgets.Button(**{k: "Unpin" for k in label}, css_classes=["fc-unpin"])
        unpin.on_click(lambda _e: self.unpin())
        side = pn.Column(*[self._widget(pn, c) for c in self.controls], width=420,
                         scroll=True, height=900)
        side = pn.Column(side, scene, width=440)
        main = pn.Column(self.status, *figs, pn.Row(self.metrics, self.warnings),
                         pn.Row(save, pin, unpin, self.command), self._sweep_view(pn),
                         sizing_mode="stretch_width")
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
    pn.serve({"": lambda: Explorer(scenario, save, background=True).layout}, address=host,
             port=port, show=show, websocket_origin=origins, title="forcectrl explore",
             print_url=False)
