"""Issue 36's identification defects: the nominal model is scored once, on its own (no
identified offsets), the same whichever method; the advice names only what was not tried;
``--method all`` reports every method's estimates and validation, and which it chose and
why."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forcectrl import load_model
from forcectrl.cli.commands import main
from forcectrl.identification.excitation import ExcitationOptions, excite, simulate_log, write_csv
from forcectrl.identification.identify import Log, identify
from forcectrl.identification.trust import nominal_unit
from forcectrl.identification.trust import trust as _trust
from forcectrl.identification.validation import validation


@pytest.fixture(scope="module")
def offset_logs(tmp_path_factory):
    """A training and a validation log of smart3 with torque offsets and noise, and a
    plant 10 % heavier than the model, so the methods and the nominal model differ."""
    root = tmp_path_factory.mktemp("offset_logs")
    m = load_model("smart3")
    offsets = np.array([0.8, -0.5, 0.3])
    paths = []
    for name, seed, iters in (("train", 0, 3), ("val", 5, 0)):
        ex = excite(m, ExcitationOptions(max_iterations=iters, seed=seed, duration=8.0))
        tau, _ = simulate_log(m, ex, 0.0, seed)
        rng = np.random.default_rng(seed)
        tau = 1.1 * tau + offsets + 0.02 * rng.standard_normal(tau.shape)
        path = root / f"{name}.csv"
        n = m.n
        write_csv(path, ["t", *(f"q{i + 1}" for i in range(n)), *(f"tau{i + 1}" for i in
                                                                range(n))], [ex.t, ex.q, tau])
        paths.append(path)
    return m, paths


def _report(tmp_path, m, train, val, method, *extra):
    out = tmp_path / f"idf-{method}"
    assert main(["identify", m.name, str(train), "--method", method, "--validate", str(val),
                 "--out", str(out), "--quiet", *extra]) == 0
    return json.loads((out / "report.json").read_text())


def test_the_nominal_model_is_scored_once_on_its_own(offset_logs, tmp_path, capsys):
    m, (train, val) = offset_logs
    reps = {k: _report(tmp_path, m, train, val, k) for k in ("lmi", "ols", "wls", "all")}
    nominal = {k: r["validation"]["nominal_relative_error"] for k, r in reps.items()}
    assert len(set(nominal.values())) == 1, nominal
    # the independent score: the spec's base parameters, no offsets, the same band
    cutoff = reps["lmi"]["cutoff_hz"]
    from forcectrl.identification.identify import IdentifyOptions

    ref = validation(m, [str(val)], m.base_parameters.values,
                     IdentifyOptions(cutoff=cutoff))["relative_error"]
    assert nominal["lmi"] == pytest.approx(ref, rel=1e-12)
    capsys.readouterr()


def test_nominal_unit_is_a_power_of_ten():
    assert nominal_unit(0.93) == 1.0 and nominal_unit(1.08) == 1.0
    assert nominal_unit(98.0) == 100.0 and nominal_unit(0.011) == 0.01


def test_method_all_reports_every_method_and_why(offset_logs, tmp_path):
    m, (train, val) = offset_logs
    rep = _report(tmp_path, m, train, val, "all")
    assert set(rep["methods"]) == {"ols", "wls", "lmi"}
    for k, block in rep["methods"].items():
        assert set(block["base_parameters"]) == set(m.base_parameters.names), k
        assert block["validation_relative_error"] == rep["validation"]["methods"][k]
        assert set(block["offsets"]) == set(m.joint_names)
    errs = rep["validation"]["methods"]
    assert rep["chosen"]["method"] == min(errs, key=errs.get) == rep["recommended"]
    assert "least validation error" in rep["chosen"]["why"]
    # the estimates in the report are the methods' own, not copies of the chosen one
    ols = [p["estimate"] for p in rep["methods"]["ols"]["base_parameters"].values()]
    lmi = [p["estimate"] for p in rep["methods"]["lmi"]["base_parameters"].values()]
    assert ols != lmi


def test_method_all_without_validation_says_why_lmi(offset_logs, tmp_path):
    m, (train, _) = offset_logs
    out = tmp_path / "idf"
    assert main(["identify", m.name, str(train), "--method", "all", "--out", str(out),
                 "--quiet"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["chosen"]["method"] == "lmi" and "no --validate log" in rep["chosen"]["why"]
    assert all(b["validation_relative_error"] is None for b in rep["methods"].values())


def test_the_advice_names_only_what_was_not_tried():
    m = load_model("smart3")
    ex = excite(m, ExcitationOptions(max_iterations=0, duration=6.0))
    tau, _ = simulate_log(m, ex, 0.0, 0)
    res = identify(m, Log(ex.t, ex.q, tau, ex.qd, ex.qdd), method="lmi")
    v = {"relative_error": 10 * res.relative_error + 1e-3, "nominal_relative_error": 1.0}

    def advice(method, delay):
        (w,) = [x for x in _trust(res, v, method, delay) if "training residual" in x]
        return w

    assert "--method lmi" not in advice("lmi", 0.0) and "--delay auto" in advice("lmi", 0.0)
    assert "--method lmi" not in advice("all", "auto")
    assert "--delay auto" not in advice("all", "auto")
    assert "--method lmi" in advice("ols", "auto") and "a richer excitation" in advice(
        "ols", "auto")


def test_a_log_without_a_time_column_takes_its_rate(tmp_path, capsys):
    """--rate HZ: a log recorded without a time column (a drive's recorder) identifies as
    the same log with t = k / HZ; without --rate it is refused naming the option, and a log
    with a time column is refused with it."""
    m = load_model("smart3")
    ex = excite(m, ExcitationOptions(max_iterations=0, duration=6.0))
    tau, _ = simulate_log(m, ex, 0.0, 0)
    n = m.n
    qs, taus = [f"q{i + 1}" for i in range(n)], [f"tau{i + 1}" for i in range(n)]
    timed, bare = tmp_path / "timed.csv", tmp_path / "bare.csv"
    write_csv(timed, ["t", *qs, *taus], [ex.t, ex.q, tau])
    write_csv(bare, [*qs, *taus], [ex.q, tau])
    rate = 1.0 / float(ex.t[1] - ex.t[0])
    assert main(["identify", "smart3", str(timed), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert main(["identify", "smart3", str(bare), "--rate", repr(rate), "--out",
                 str(tmp_path / "b"), "--quiet"]) == 0
    a = json.loads((tmp_path / "a" / "report.json").read_text())
    b = json.loads((tmp_path / "b" / "report.json").read_text())
    for pa, pb in zip(a["base_parameters"], b["base_parameters"], strict=True):
        assert pb["estimate"] == pytest.approx(pa["estimate"], rel=1e-9, abs=1e-12)
    capsys.readouterr()
    assert main(["identify", "smart3", str(bare), "--out", str(tmp_path / "c")]) == 2
    assert "column t is missing" in capsys.readouterr().err
    assert main(["identify", "smart3", str(timed), "--rate", "1000", "--out",
                 str(tmp_path / "d")]) == 2
    assert "has a time column t" in capsys.readouterr().err
    assert not (tmp_path / "c").exists() and not (tmp_path / "d").exists()


@pytest.mark.parametrize("method", ["lmi", "all"])
def test_the_api_returns_the_verdict_the_cli_prints(tmp_path, capsys, method):
    """The identification policy lives in the API (issue 38): forcectrl.identify(...,
    validate=) returns the validation, the trust warnings and (all) the choice, the same as
    `forcectrl identify --validate` writes in report.json."""
    import forcectrl
    from forcectrl.cli.commands import main

    for out, seed, it in (("exc", 0, 3), ("val", 5, 0)):
        assert main(["excite", "smart3", "--iterations", str(it), "--seed", str(seed),
                     "--simulate", "smart3", "--noise", "0.01", "--out",
                     str(tmp_path / out), "--quiet"]) == 0
    log, val = str(tmp_path / "exc" / "log.csv"), str(tmp_path / "val" / "log.csv")
    assert main(["identify", "smart3", log, "--validate", val, "--method", method, "--out",
                 str(tmp_path / "idf"), "--quiet"]) == 0
    capsys.readouterr()
    rep = json.loads((tmp_path / "idf" / "report.json").read_text())
    res = forcectrl.identify(forcectrl.load_model("smart3"), [log], method, validate=[val])
    assert res.validation["relative_error"] == pytest.approx(
        rep["validation"]["relative_error"], rel=1e-9)
    assert res.validation["nominal_relative_error"] == pytest.approx(
        rep["validation"]["nominal_relative_error"], rel=1e-9)
    assert res.warnings == rep["warnings"]
    if method == "all":
        assert res.chosen == rep["chosen"]
        assert res.validation["methods"] == pytest.approx(rep["validation"]["methods"])
    else:
        assert res.chosen is None
