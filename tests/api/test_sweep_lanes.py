"""Sweeps in lanes (issue 39): runs of one compiled structure go four to a kernel, each in
a lane (:func:`forcectrl.simulate.run_lanes`); each row is the run's own ``simulate()`` to
1e-12 (bit for bit where the lanes and the single run call the same libm), and a lane
that diverges stops alone."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import forcectrl.sweeps as SW
from forcectrl import load_scenario, simulate
from forcectrl.closedloop.runs import compiled_run, lanes_run
from forcectrl.closedloop.stiffness import resolve_substeps
from forcectrl.simulate import Result, SimulationError, lanes_key, run_lanes, run_scenario
from forcectrl.sweeps import METRICS, sweep

pytestmark = pytest.mark.needs_cc

#: a short run: every lane still crosses a chunk boundary (CHUNK = 1000 samples)
DURATION = 3.5


def _spy(monkeypatch) -> list:
    """The outcomes run_lanes gave the sweep, group by group (lanes for a sweep of any
    size: by default one of fewer than LANES_MIN_RUNS runs goes one by one)."""
    monkeypatch.setattr(SW, "LANES_MIN_RUNS", 1)
    seen: list = []

    def spy(scs):
        out = run_lanes(scs)
        seen.append(out)
        return out

    monkeypatch.setattr(SW, "run_lanes", spy)
    return seen


#: how far a lane may be from its single run (issue 39); 0 where the lanes are exact
RTOL = 1e-12


def _exact() -> bool:
    """Whether this machine's lanes and single runs call the same libm (then a lane equals
    its single run bit for bit): both glibc's vector libm, or both the scalar one."""
    sc = resolve_substeps(load_scenario("paper_adaptive"))
    run = lanes_run(sc.model, sc)
    assert run is not None, "no lanes run on a machine with a C compiler"
    return run.libmvec == compiled_run(sc.model, sc).libmvec


def _same(a, b, exact: bool) -> bool:
    """Equal (to RTOL unless ``exact``), NaN equal to NaN and to None (a missing metric)."""
    missing = lambda x: x is None or (isinstance(x, float) and np.isnan(x))  # noqa: E731
    if missing(a) or missing(b):
        return missing(a) and missing(b)
    if exact or isinstance(a, bool | str) or isinstance(b, bool | str):
        return a == b
    return abs(a - b) <= RTOL * max(abs(a), abs(b), 1e-300) + 1e-15


def _close(a: np.ndarray, b: np.ndarray, exact: bool) -> bool:
    """Arrays equal (NaN where NaN), to RTOL of each signal's largest value unless exact."""
    if exact:
        return np.array_equal(a, b, equal_nan=True)
    scale = np.nanmax(np.abs(b), axis=0) if b.ndim > 1 else np.nanmax(np.abs(b))
    return bool(np.all(np.isnan(a) == np.isnan(b))
                and np.all(np.nan_to_num(np.abs(a - b)) <= RTOL * np.maximum(scale, 1.0)))


def test_lanes_give_each_run_its_single_run():
    exact = _exact()
    base = load_scenario("paper_adaptive").with_overrides(duration=DURATION)
    scs = [base.with_overrides(stiffness=k, gamma=g)
           for k, g in ((2500, 4e-5), (6000, 2e-5), (12000, 6e-5), (20000, 4e-5))]
    assert len({lanes_key(sc) for sc in scs}) == 1  # one structure: one kernel for all
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = run_lanes(scs)
        alone = [run_scenario(sc) for sc in scs]
    assert all(isinstance(r, Result) for r in got), got
    for r, one in zip(got, alone, strict=True):
        for name in ("q", "qd", "f", "u", "theta_hat"):
            assert _close(getattr(r, name), getattr(one, name), exact), name
        assert _same(r.metrics["integration"].pop("error_estimate"),
                     one.metrics["integration"].pop("error_estimate"), exact)
        assert r.metrics["integration"] == one.metrics["integration"]
        assert all(_same(r.metrics.get(k), one.metrics.get(k), exact)
                   for k in METRICS if "." not in k)


def test_sweep_rows_from_lanes_equal_simulate(monkeypatch):
    """Five runs: a group of four in lanes and one alone; every row equals simulate()."""
    exact = _exact()
    seen = _spy(monkeypatch)
    ks = [2500.0, 5000.0, 9000.0, 14000.0, 20000.0]
    df = sweep("paper_adaptive", {"stiffness": ks}, progress=False, duration=DURATION)
    assert [len(g) for g in seen] == [4] and all(isinstance(r, Result) for r in seen[0])
    for k, (_, row) in zip(ks, df.iterrows(), strict=True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = simulate("paper_adaptive", stiffness=k, duration=DURATION).metrics
        for key in METRICS:
            section, _, entry = key.rpartition(".")
            want = (m.get(section) or {}).get(entry) if section else m.get(key)
            assert _same(row[key], want, exact), (k, key, row[key], want)
        assert row["status"] == "ok"


def test_a_diverging_lane_stops_alone_with_its_status(monkeypatch):
    """kP = 1e6 diverges at 0.146 s, in the second lane; the lanes beside it go on to the
    end with the numbers they have alone, and its row says what simulate() says."""
    exact = _exact()
    seen = _spy(monkeypatch)
    kps = [1000.0, 1e6, 1500.0, 1200.0]
    base = load_scenario("paper_adaptive")
    df = sweep("paper_adaptive", {"kP": kps}, progress=False,
               duration=DURATION)
    assert [len(g) for g in seen] == [4]
    assert isinstance(seen[0][1], SimulationError)
    assert list(df.status) == ["ok", "diverged", "ok", "ok"]
    with pytest.raises(SimulationError) as err:
        simulate(base, kP=1e6, duration=DURATION)
    assert df.message[1] == str(err.value)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in (0, 2, 3):
            one = simulate(base, kP=kps[i], duration=DURATION)
            assert _close(seen[0][i].f, one.f, exact) and _close(seen[0][i].q, one.q, exact)


def test_a_small_sweep_runs_one_by_one(monkeypatch):
    """Fewer than LANES_MIN_RUNS runs: no lanes library is built for them."""
    calls = []
    monkeypatch.setattr(SW, "run_lanes", lambda scs: calls.append(scs) or run_lanes(scs))
    df = sweep("paper_adaptive", {"stiffness": [4000.0, 6000.0]}, progress=False,
               duration=DURATION)
    assert list(df.status) == ["ok", "ok"] and calls == []
    assert SW.LANES_MIN_RUNS > 2


def test_lanes_on_the_scalar_libm_are_bit_for_bit(monkeypatch):
    """Built without the vector libm (as where it does not link), the lanes and the single
    runs make the same operations with the same scalar libm calls: the same numbers, bit
    for bit."""
    import importlib

    runs = importlib.import_module("forcectrl.closedloop.runs")
    for name in ("_LANES_CFLAGS", "_RUN_CFLAGS"):  # the scalar libm only (the run's key
        monkeypatch.setattr(runs, name, runs._SCALAR_CFLAGS)  # holds its flags)
    monkeypatch.setattr(runs, "_LANES_DIGEST", runs._LANES_DIGEST + "-scalar-libm")
    monkeypatch.setattr(runs, "_LANE_RUNS", {})
    monkeypatch.setattr(runs, "_RUNS", {})
    base = load_scenario("paper_adaptive").with_overrides(duration=DURATION)
    scs = [base.with_overrides(stiffness=k) for k in (3000, 9000, 15000)]
    run = lanes_run(scs[0].model, scs[0])
    assert run is not None and not run.libmvec
    assert not compiled_run(scs[0].model, resolve_substeps(scs[0])).libmvec
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = run_lanes(scs)
        for r, sc in zip(got, scs, strict=True):
            one = run_scenario(sc)
            for name in ("q", "qd", "f", "u", "theta_hat"):
                assert np.array_equal(getattr(r, name), getattr(one, name)), name
            assert r.metrics["integration"] == one.metrics["integration"]
