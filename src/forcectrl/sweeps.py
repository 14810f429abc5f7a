"""Parameter sweeps: many runs of one scenario, on all local cores or on a Dask cluster.

:func:`sweep` varies any scenario field (the override names of
:meth:`forcectrl.closedloop.scenario.Scenario.with_overrides`: short names such as ``stiffness``,
``gamma``, ``kP`` or dotted YAML paths such as ``environment.stiffness``) over a grid or
along zipped lists and returns a pandas DataFrame with one row per run: the varied values,
every metric of :func:`forcectrl.simulate.compute_metrics`, a ``status`` (``ok``,
``diverged``, ``singular``, ``no_contact`` or ``invalid``) and its ``message``. A failing run
never stops the sweep.

Runs that differ only in run-time values (gains, stiffness, plane, start, tooth peak,
threshold) share one compiled run (:func:`forcectrl.closedloop.runs.compiled_run`), and a
local sweep of :data:`LANES_MIN_RUNS` runs or more runs them four at a time, each in a lane
of one compiled kernel (:func:`forcectrl.simulate.run_lanes`: the numbers
:func:`~forcectrl.simulate` gives alone, to ~1e-13 relative; a run that diverges stops
alone). The compiled calls release the GIL, so the groups run on a pool of threads, one per
core.
With ``scheduler`` the runs go to a Dask distributed cluster in batches; each worker loads
(or compiles) the model and the run itself, and a robot given as a folder is sent along
with the batch, so nothing assumes a shared file system.

Examples
--------
>>> from forcectrl.sweeps import sweep
>>> df = sweep("paper_adaptive", {"gamma": [2e-5, 4e-5]}, duration=4.0, progress=False)
>>> df[["gamma", "status"]].values.tolist()
[[2e-05, 'ok'], [4e-05, 'ok']]
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from forcectrl.closedloop.parsing import scenario_fields
from forcectrl.closedloop.runs import announcing_builds
from forcectrl.closedloop.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    override_path,
)
from forcectrl.io.errors import InputError
from forcectrl.io.progress import Progress, as_progress
from forcectrl.io.safeyaml import YamlError, load_yaml, show
from forcectrl.model.lanes import LANES
from forcectrl.model.loader import is_model_path, reusing_models
from forcectrl.simulate import Result, SimulationError, lanes_key, run_lanes, run_scenario

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["LANES_MIN_RUNS", "MAX_RUNS", "MAX_VALUES", "METRICS", "MODES", "STATUSES",
           "SweepError", "parse_range", "runs_of", "sweep"]

MODES = ("grid", "zip")
STATUSES = ("ok", "diverged", "singular", "no_contact", "invalid")
#: metric columns of the results, in order (see forcectrl.simulate.compute_metrics)
METRICS = ("t_contact", "force_rms_error", "force_max_error", "second_tooth_rms_error",
           "force_min", "theta_final", "theta_final_k", "tangential_max_error",
           "in_plane_rms_before_contact", "in_plane_rms_after_contact",
           "orientation_max_error", "normal_final_error", "contact", "window_truncated",
           "dynamics.torque_prediction_error", "dynamics.min_pseudo_inertia")
#: the fewest runs of a sweep that go in lanes (:func:`forcectrl.simulate.run_lanes`):
#: a smaller sweep runs them one by one, as building a structure's lanes library (1 s for
#: the paper's arm, tens of seconds for a 7-joint one, once per cache) would cost more than
#: the lanes save (about 3 ms a run of the paper's 10-s scenario)
LANES_MIN_RUNS = 64
#: runs per task sent to a Dask worker
_BATCH = 25
#: most runs of one sweep (about 30 min at the 55 runs/s of the 10-s paper scenario on two
#: cores; the list of runs is counted before it is built)
MAX_RUNS = 100_000
#: most values of one varied field
MAX_VALUES = 100_000


class SweepError(InputError):
    """A sweep that cannot start: a malformed grid, no Dask installed, or no scheduler at
    the address."""


def parse_range(text: str) -> list[Any]:
    """Values of a ``--vary`` right-hand side.

    ``a:b:n`` gives n values from a to b evenly spaced, ``a:b:n:log`` log-spaced;
    ``v1,v2,...`` the values as written (numbers where they parse, else strings; a value in
    brackets is YAML, so that a point is one value: ``[0.8,-0.1,0.8],[0.8,-0.2,0.8]`` is
    two); a single value, itself.

    Raises
    ------
    ValueError
        For a malformed range (n < 1, non-finite ends, log of a non-positive end) or
        bracketed value.
    """
    text = text.strip()
    if ":" in text and not text.startswith(("[", "{")):
        parts = text.split(":")
        if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != "log"):
            raise ValueError(f"{text!r}: a range is a:b:n or a:b:n:log")
        try:
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise ValueError(f"{text!r}: a range is a:b:n with numbers a, b and a whole "
                             f"number n") from None
        if n < 1 or n > MAX_VALUES or not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError(f"{show(text)}: needs finite ends and 1 <= n <= {MAX_VALUES}")
        if len(parts) == 4:
            if a <= 0 or b <= 0:
                raise ValueError(f"{text!r}: a log range needs ends > 0")
            return np.geomspace(a, b, n).tolist()
        return np.linspace(a, b, n).tolist()
    parts = _top_level(text)
    empty = [i + 1 for i, v in enumerate(parts) if not v.strip()]
    if empty:
        raise ValueError(f"{show(text)}: value {empty[0]} of the list is empty")
    if len(parts) > MAX_VALUES:
        raise ValueError(f"more than {MAX_VALUES} values")
    return [_value(v) for v in parts]


def _top_level(text: str) -> list[str]:
    """``text`` cut at the commas outside brackets."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth = max(depth - 1, 0)
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def _value(text: str) -> Any:
    text = text.strip()
    if text.startswith(("[", "{")):
        try:
            return load_yaml(text)
        except YamlError as exc:
            raise ValueError(f"{show(text)}: {exc}") from None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def runs_of(vary: Mapping[str, Sequence[Any]], mode: str = "grid") -> list[dict[str, Any]]:
    """The override sets of a sweep: the grid (every combination, the last key fastest) or
    the zip (the i-th value of every key).

    The number of runs is counted before any list is built: at most :data:`MAX_VALUES`
    values a field and :data:`MAX_RUNS` runs.

    Raises
    ------
    SweepError
        For an unknown mode, no field, a field without values or with too many, zipped
        fields of unequal length, or more runs than :data:`MAX_RUNS`.
    """
    if mode not in MODES:
        raise SweepError(f"mode must be one of {MODES}, got {mode!r}")
    if not vary:
        raise SweepError("vary: give at least one field and its values")
    keys = list(vary)
    values = []
    for k in keys:
        v = vary[k]
        if isinstance(v, str | bytes) or not isinstance(v, Iterable):
            raise SweepError(f"vary[{k!r}]: expected a list of values, got {show(v)}")
        v = list(itertools.islice(v, MAX_VALUES + 1))
        if not v:
            raise SweepError(f"vary[{k!r}]: no values")
        if len(v) > MAX_VALUES:
            raise SweepError(f"vary[{k!r}]: more than {MAX_VALUES} values")
        values.append(v)
    if mode == "zip":
        if len({len(v) for v in values}) != 1:
            raise SweepError("zip mode: every field needs as many values ("
                             + ", ".join(f"{k}: {len(v)}" for k, v in zip(keys, values,
                                                                         strict=True))
                             + ")")
        count = len(values[0])
    else:
        count = math.prod(len(v) for v in values)
    if count > MAX_RUNS:
        raise SweepError(f"{count:.3g} runs ({' x '.join(str(len(v)) for v in values)}); at "
                         f"most {MAX_RUNS} runs are made in one sweep: split it, or use "
                         f"--mode zip")
    combos = zip(*values, strict=True) if mode == "zip" else itertools.product(*values)
    return [dict(zip(keys, c, strict=True)) for c in combos]


def _status(exc: Exception | None, metrics: dict | None) -> str:
    if exc is not None:
        return "invalid" if isinstance(exc, ScenarioError) else exc.kind
    return "ok" if metrics.get("contact") else "no_contact"


def _metric(metrics: dict[str, Any] | None, key: str) -> Any:
    """A metric by name, ``dynamics.<entry>`` inside its section (None where absent: a
    run without ``controller.dynamics``, or one that failed)."""
    section, _, entry = key.rpartition(".")
    node = (metrics or {}).get(section) if section else metrics
    return (node or {}).get(entry)


def _one(base: Scenario, overrides: dict[str, Any], sc: Scenario | Exception | None = None,
         outcome: Result | Exception | None = None) -> dict[str, Any]:
    """One row: run ``base`` with ``overrides`` (the scenario ``sc`` already made of them,
    and the ``outcome`` of its run in lanes, when given); every failure becomes a status."""
    row: dict[str, Any] = dict(overrides)
    metrics: dict[str, Any] | None = None
    exc: Exception | None = None
    try:
        if sc is None:
            sc = base.with_overrides(**overrides) if overrides else base
        if isinstance(sc, Exception):
            raise sc
        if outcome is None:
            outcome = run_scenario(sc)
        if isinstance(outcome, Exception):
            raise outcome
        metrics = outcome.metrics
    except (ScenarioError, SimulationError) as e:
        exc = e
    row.update({k: _metric(metrics, k) for k in METRICS})
    row["status"] = _status(exc, metrics)
    row["message"] = str(exc) if exc is not None else "; ".join(metrics.get("warnings", []))
    return row


def _prepared(base: Scenario, overrides: dict[str, Any]) -> Scenario | ScenarioError:
    """The scenario of one run, or why its overrides make none."""
    try:
        return base.with_overrides(**overrides) if overrides else base
    except ScenarioError as exc:
        return exc


def _lanes_groups(base: Scenario, runs: list[dict], scs: list) -> Iterator[list[int]]:
    """The runs, each made a scenario into ``scs`` as it comes, in groups of up to
    :data:`~forcectrl.model.lanes.LANES` that share a compiled structure and their samples
    (:func:`~forcectrl.simulate.lanes_key`): a group is given as soon as it is full (its
    runs go while the next are validated), the rest at the end; a run that cannot share
    goes alone."""
    groups: dict[Any, list[int]] = {}
    for i, overrides in enumerate(runs):
        sc = scs[i] = _prepared(base, overrides)
        key = lanes_key(sc) if isinstance(sc, Scenario) else None
        if key is None:
            yield [i]
            continue
        group = groups.setdefault(key, [])
        group.append(i)
        if len(group) == LANES:
            yield groups.pop(key)
    yield from groups.values()


def _progress(total: int, progress: bool | Callable | None):
    """The sweep's bar: tqdm for ``True``, a :class:`~forcectrl.io.progress.Progress`
    callable told each run and each compile, or None."""
    if progress is None or progress is False:
        return None
    if progress is True:
        from tqdm.auto import tqdm

        return tqdm(total=total, unit="run", desc="sweep", smoothing=0.1)
    return _Told(as_progress(progress), total)


class _Told:
    """A :class:`~forcectrl.io.progress.Progress` callable behind the tqdm calls a sweep
    makes: runs done of the total, and the compile messages."""

    def __init__(self, tell: Progress, total: int) -> None:
        self.tell, self.total, self.n = tell, total, 0

    def update(self, k: int) -> None:
        self.n += k
        self.tell(self.n, self.total)

    def set_description_str(self, text: str, refresh: bool = True) -> None:
        self.tell(self.n, self.total, text)

    def refresh(self) -> None:
        pass

    def close(self) -> None:
        pass


def _local(base: Scenario, runs: list[dict], workers: int, bar) -> list[dict]:
    rows: list[dict | None] = [None] * len(runs)
    lock = threading.Lock()

    models: dict = {}  # the sweep's models, read and checked once for all its runs
    built = [0]

    def tell() -> None:  # a run of a new structure is compiled, once, for all its runs
        with lock:
            built[0] += 1
            if bar is not None:
                bar.set_description_str(f"sweep (compiling closed loop #{built[0]}, once "
                                        f"for every run of its structure)")
                bar.refresh()

    scs: list[Scenario | ScenarioError | None] = [None] * len(runs)

    lanes = len(runs) >= LANES_MIN_RUNS

    def task(group: list[int]) -> None:
        with reusing_models(models), announcing_builds(tell):
            outcomes = (run_lanes([scs[i] for i in group]) if lanes and len(group) > 1
                        else [None] * len(group))  # a lane of one costs as much as four
            for i, outcome in zip(group, outcomes, strict=True):
                rows[i] = _one(base, runs[i], scs[i], outcome)
        if bar is not None and built[0]:
            with lock:
                bar.set_description_str(f"sweep ({built[0]} closed loop(s) compiled)",
                                        refresh=False)
        if bar is not None:
            with lock:
                bar.update(len(group))

    with reusing_models(models):  # the runs validated here, while the groups before run
        groups = _lanes_groups(base, runs, scs)
        if workers == 1:
            for group in groups:
                task(group)
            return rows  # type: ignore[return-value]
        # the first group builds (or loads) the compiled runs before the pool starts
        task(next(groups))
        pool = ThreadPoolExecutor(max_workers=workers)
        try:
            for fut in [pool.submit(task, g) for g in groups]:
                fut.result()
        except BaseException:  # Ctrl-C: drop the queued runs, let the running ones end
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
    return rows  # type: ignore[return-value]


# ----------------------------------------------------------------------------- Dask

def _folder_payload(robot: str | None) -> dict[str, bytes] | None:
    """The generated folder of a robot given as a path, to send to workers (None for a
    robot found by name, which every worker resolves itself)."""
    if robot is None or not is_model_path(robot):
        return None
    folder = Path(robot)
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _robot_payload(sc: Scenario) -> dict[str, dict[str, bytes] | None]:
    """The model folders a worker needs: the controller's and the plant's."""
    return {"robot": _folder_payload(sc.robot),
            "plant": _folder_payload(sc.plant.robot if sc.plant is not None else None)}


def _materialize(payload: dict[str, bytes]) -> str:
    """Write a sent model folder on a worker (once per content) and return its path."""
    digest = hashlib.sha256(payload.get("manifest.json", b"")).hexdigest()[:16]
    root = Path(tempfile.gettempdir()) / f"forcectrl-worker-{os.getuid()}" / digest
    name = root / "model"
    if not (name / "manifest.json").is_file():
        tmp = root / f".tmp-{os.getpid()}-{threading.get_ident()}"
        tmp.mkdir(parents=True, exist_ok=True)
        for fname, data in payload.items():
            (tmp / fname).write_bytes(data)
        try:
            os.replace(tmp, name)
        except OSError:  # another task of this worker won the race
            pass
    return str(name)


def _remote_batch(document: dict, source: str, name: str,
                  payload: dict[str, dict[str, bytes] | None], runs: list[dict]) -> list[dict]:
    """A batch of runs on a worker: the scenario rebuilt from its document, with the sent
    model folders written locally."""
    doc = dict(document)
    if payload["robot"] is not None:
        doc["robot"] = _materialize(payload["robot"])
    if payload["plant"] is not None:
        doc["plant"] = {**doc["plant"], "robot": _materialize(payload["plant"])}
    base = Scenario(**scenario_fields(doc, source, name))
    return [_one(base, r) for r in runs]


def _cluster(base: Scenario, runs: list[dict], scheduler: str, workers: int | None,
             bar) -> list[dict]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SweepError("a Dask scheduler needs the cluster extra: "
                         "pip install 'forcectrl[cluster]'") from None
    cluster = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=30)
    except Exception as exc:  # distributed raises many kinds (TypeError for tls:// ...)
        if cluster is not None:
            cluster.close()
        raise SweepError(f"no Dask scheduler at {show(scheduler)}: "
                         f"{type(exc).__name__}: {show(str(exc), 300)}") from None
    doc = dict(base.document)
    payload = _robot_payload(base)
    doc["robot"] = base.robot
    if base.plant is not None and base.plant.robot is not None:
        doc["plant"] = {**doc["plant"], "robot": base.plant.robot}
    try:
        batches = [runs[i:i + _BATCH] for i in range(0, len(runs), _BATCH)]
        futures = {client.submit(_remote_batch, doc, base.source, base.name, payload, b,
                                 pure=False): k for k, b in enumerate(batches)}
        results: list[list[dict] | None] = [None] * len(batches)
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            if bar is not None:
                bar.update(len(batches[futures[fut]]))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return [row for batch in results for row in batch]  # type: ignore[union-attr]


def sweep(scenario: Scenario | str | Path, vary: Mapping[str, Sequence[Any]],
          mode: str = "grid", workers: int | None = None, scheduler: str | None = None,
          progress: bool | Callable | None = True, **overrides: Any) -> pd.DataFrame:
    """Run ``scenario`` once per combination of ``vary`` and tabulate the metrics.

    Parameters
    ----------
    scenario : Scenario, str or Path
        The base scenario (a file, a shipped name or a loaded Scenario).
    vary : mapping
        Override name (short or dotted, as :meth:`Scenario.with_overrides` takes) -> the
        values it takes.
    mode : {"grid", "zip"}
        Every combination, or the i-th value of each field together.
    workers : int, optional
        Threads of the local sweep (default: the CPU count), or Dask worker processes of
        ``scheduler="local"``.
    scheduler : str, optional
        ``"local"`` (a Dask ``LocalCluster``) or a scheduler address (``tcp://HOST:8786``);
        None runs on this machine's threads.
    progress : bool or callable
        True: a tqdm progress bar (runs done, runs/s, ETA); a callable of the package's
        progress protocol (:mod:`forcectrl.io.progress`) is told ``(runs_done, runs,
        message)``; False or None: nothing.
    **overrides
        Overrides applied to every run (``duration=4.0``).

    Returns
    -------
    pandas.DataFrame
        One row per run, in the order of the runs: the varied fields, :data:`METRICS`,
        ``status`` (:data:`STATUSES`) and ``message`` (the error, or the run's warnings).

    Raises
    ------
    ScenarioError
        If the base scenario, a fixed override, or an override *name* is invalid (an
        invalid *value* only marks its run ``invalid``).
    """
    if isinstance(scenario, Scenario):
        base = scenario.with_overrides(**overrides) if overrides else scenario
    else:
        base = load_scenario(scenario, overrides)
    runs = runs_of(vary, mode)
    for key in runs[0]:  # names are checked up front: a typo is not 1000 invalid runs
        override_path(key, f"{base.source} (sweep)")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    bar = _progress(len(runs), progress)
    try:
        if scheduler is None:
            rows = _local(base, runs, workers or os.cpu_count() or 1, bar)
        else:
            rows = _cluster(base, runs, scheduler, workers, bar)
    finally:
        if bar is not None:
            bar.close()
    import pandas as pd  # on first use: ``import forcectrl`` stays light

    columns = [*runs[0], *METRICS, "status", "message"]
    return pd.DataFrame(rows, columns=columns)
