"""Fast repeated runs, chunked long runs and parameter sweeps (local threads and Dask)."""

from __future__ import annotations

import importlib
import json

import numpy as np
import pandas as pd
import pytest

from forcectrl import ScenarioError, load_model, load_scenario, simulate
from forcectrl.cli.commands import main
from forcectrl.model.loader import shipped_root
from forcectrl.sweeps import METRICS, parse_range, runs_of, sweep

SIM = importlib.import_module("forcectrl.simulate")
RUNS = importlib.import_module("forcectrl.closedloop.runs")


def test_repeated_runs_reuse_the_compiled_run(monkeypatch):
    """A second run with other run-time values builds no graph (closed_loop_step is not
    called) and gives what a fresh process would (checked against the loop engine)."""
    simulate("paper_adaptive", duration=1.2)

    def no_graph(*_a, **_k):
        raise AssertionError("the closed-loop graph was rebuilt")

    monkeypatch.setattr(RUNS, "closed_loop_step", no_graph)
    r = simulate("paper_adaptive", duration=1.2, gamma=7e-5, stiffness=9000.0, kP=1600,
                 **{"start.point": [0.80, -0.12, 0.79]})
    monkeypatch.undo()
    ref = simulate("paper_adaptive", duration=1.2, gamma=7e-5, stiffness=9000.0, kP=1600,
                   engine="loop", **{"start.point": [0.80, -0.12, 0.79]})
    assert np.abs(r.q - ref.q).max() <= 1e-9 and np.abs(r.f - ref.f).max() <= 1e-9


def test_structure_names_what_changes_the_code():
    sc = load_scenario("paper_adaptive")
    model = load_model(sc.robot)
    base = SIM.run_structure(model, sc)
    assert SIM.run_structure(model, sc.with_overrides(gamma=1e-5, duration=3.0)) == base
    assert SIM.run_structure(model, sc.with_overrides(Ts=2e-3)) != base
    assert SIM.run_structure(model, sc.with_overrides(law="regulation")) != base
    assert SIM.run_structure(model, sc.with_overrides(hold=0.7)) != base


@pytest.mark.parametrize("duration", [0.4, 2.345])
def test_chunked_run_equals_the_loop_for_any_duration(duration):
    a = simulate("paper_adaptive", duration=duration)
    b = simulate("paper_adaptive", duration=duration, engine="loop")
    assert a.t.shape == b.t.shape == (round(duration / 1e-3),)
    assert np.abs(a.q - b.q).max() <= 1e-9


def test_log_every_keeps_every_nth_sample():
    full = simulate("paper_adaptive", duration=2.5)
    thin = simulate("paper_adaptive", duration=2.5, log_every=7)
    assert np.array_equal(thin.t, full.t[::7]) and np.array_equal(thin.f, full.f[::7])


def test_divergence_in_a_later_chunk_names_its_time():
    with pytest.raises(SIM.SimulationError, match=r"diverged at t = (\d+\.\d+) s") as err:
        simulate("paper_adaptive", duration=3.0, Ts=0.03)
    t = float(err.value.args[0].split("t = ")[1].split(" s")[0])
    assert 0 < t < 3.0


def test_parse_range():
    assert parse_range("1:3:3") == [1.0, 2.0, 3.0]
    assert np.allclose(parse_range("1e-5:1e-3:3:log"), [1e-5, 1e-4, 1e-3])
    assert parse_range("2500,5000") == [2500, 5000]
    assert parse_range("regulation,adaptive") == ["regulation", "adaptive"]
    for bad in ("1:2", "1:2:0", "0:1:3:log", "a:b:3", "1:2:3:lin"):
        with pytest.raises(ValueError):
            parse_range(bad)


def test_grid_and_zip():
    assert runs_of({"a": [1, 2], "b": [3, 4, 5]}) == [
        {"a": 1, "b": 3}, {"a": 1, "b": 4}, {"a": 1, "b": 5},
        {"a": 2, "b": 3}, {"a": 2, "b": 4}, {"a": 2, "b": 5}]
    assert runs_of({"a": [1, 2], "b": [3, 4]}, "zip") == [{"a": 1, "b": 3}, {"a": 2, "b": 4}]
    with pytest.raises(ValueError, match="as many values"):
        runs_of({"a": [1, 2], "b": [3]}, "zip")


def test_sweep_rows_equal_single_runs_and_failures_are_rows():
    """Every status in one sweep; each row equals its own simulate() call."""
    vary = {"Ts": [1e-3, 0.03, 1e-3, 1e-3, 1e-3],
            "max_condition": [1e6, 1e6, 1.78, 1e6, 1e6],  # start 1.777, later 1.786
            "environment.rest_point": [[0, 0, 0.74]] * 3 + [[0, 0, 0.0], [0, 0, 0.74]],
            "stiffness": [5000, 5000, 5000, 5000, -1]}
    df = sweep("paper_adaptive", vary, mode="zip", progress=False, duration=3.5)
    assert list(df.status) == ["ok", "diverged", "singular", "no_contact", "invalid"]
    assert "stiffness" in df.message[4] and "singular" in df.message[2]
    assert list(df.columns) == [*vary, *METRICS, "status", "message"]
    one = simulate("paper_adaptive", duration=3.5)
    for k in METRICS:
        section, _, entry = k.rpartition(".")  # dynamics.<entry>: None without the section
        want = (one.metrics.get(section) or {}).get(entry) if section else one.metrics[k]
        got = df[k][0]
        if isinstance(want, float) and not isinstance(want, bool):  # lanes: to 1e-12
            assert got == pytest.approx(want, rel=1e-12, abs=1e-15, nan_ok=True), k
        else:
            assert got == want or (want is None and got is None), k


def test_threads_give_the_same_results_as_one():
    vary = {"gamma": [2e-5, 4e-5, 8e-5], "stiffness": [4000.0, 8000.0]}
    one = sweep("paper_adaptive", vary, workers=1, progress=False, duration=4.0)
    two = sweep("paper_adaptive", vary, workers=2, progress=False, duration=4.0)
    pd.testing.assert_frame_equal(one, two)
    r = simulate("paper_adaptive", duration=4.0, gamma=8e-5, stiffness=8000.0)
    assert abs(two.force_rms_error.iloc[5] - r.metrics["force_rms_error"]) <= 1e-9


def test_unknown_override_name_stops_the_sweep_before_any_run():
    with pytest.raises(ScenarioError, match="colour: unknown override"):
        sweep("paper_adaptive", {"colour": ["red"]}, progress=False)


@pytest.mark.slow
def test_dask_local_cluster_equals_the_local_sweep():
    """A LocalCluster of 2 worker processes, the robot and the plant's robot given as folder
    paths (sent to the workers with the tasks), gives the local sweep's results exactly."""
    pytest.importorskip("distributed")
    vary = {"gamma": [2e-5, 4e-5, 8e-5], "stiffness": [4000.0, 8000.0]}
    fixed = {"duration": 4.0, "robot": str(shipped_root() / "smart3"),
             "plant.robot": str(shipped_root() / "smart3"), "plant.inertia_scale": 1.1}
    local = sweep("paper_adaptive", vary, progress=False, **fixed)
    dask = sweep("paper_adaptive", vary, scheduler="local", workers=2, progress=False,
                 **fixed)
    pd.testing.assert_frame_equal(local, dask)
    assert (dask.status == "ok").all()


def test_sweep_cli_writes_tables_and_figures(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "paper_adaptive", "--vary", "gamma=2e-5:8e-5:3:log",
                 "--vary", "stiffness=4000,8000", "--set", "duration=3.5", "--out", str(out),
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "6 runs: 6 ok" in text
    df = pd.read_parquet(out / "results.parquet")
    assert len(df) == 6 and (out / "results.csv").is_file()
    assert (out / "force_rms_error.png").is_file()
    assert pd.read_csv(out / "results.csv").shape == df.shape


@pytest.mark.parametrize("args", [["--vary", "gamma"], ["--vary", "gamma=1:2"],
                                  ["--vary", "colour=1,2"], ["--vary", "gamma=1", "--set",
                                                              "kP"]])
def test_sweep_cli_bad_input_exit_2_nothing_written(args, tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "paper_adaptive", *args, "--out", str(out), "--quiet"]) == 2
    assert "forcectrl: error:" in capsys.readouterr().err
    assert not out.exists()


def test_simulate_cli_set_no_figure_log_every(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "paper_adaptive", "--set", "duration=3.2", "--set",
                 "environment.stiffness=8000", "--no-figure", "--log-every", "10",
                 "--out", str(out), "--quiet"]) == 0
    assert not (out / "figure.png").exists()
    data = np.load(out / "trajectory.npz")
    assert data["t"].shape == (320,) and data["t"][1] == pytest.approx(0.01)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["contact"]
    assert main(["simulate", "paper_adaptive", "--set", "stiffness=-3", "--out",
                 str(tmp_path / "x")]) == 2
    assert "environment.stiffness" in capsys.readouterr().err


def test_unusable_scheduler_is_exit_2_and_a_failed_run_still_exit_3(tmp_path, capsys):
    """A scheduler address that cannot be used is a usage error naming it (2); a run that
    stops in the simulate verb stays a run error (3)."""
    pytest.importorskip("distributed")
    out = tmp_path / "sw"
    assert main(["sweep", "paper_adaptive", "--vary", "gamma=1e-5", "--scheduler",
                 "nonsense://x", "--out", str(out), "--quiet"]) == 2
    assert "no Dask scheduler at 'nonsense://x'" in capsys.readouterr().err
    assert not out.exists()
    assert main(["simulate", "paper_adaptive", "--set", "Ts=0.05", "--set", "substeps=1",
                 "--set", "duration=3.0", "--out", str(tmp_path / "x"), "--quiet"]) == 3
