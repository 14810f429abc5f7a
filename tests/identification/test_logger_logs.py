"""Identification from logs as loggers write them (issue 29): uneven clocks and repeated
samples, a torque sensor's offsets and delay, several logs, the trust warnings, the one
conditioning criterion on an arm with rounded angles, and angles written as pi/2.

References: the true parameters, offsets and delay the logs were simulated with, the same
arm's log written evenly at 1 kHz (the recorded one must validate within 1.5 times it),
and the unscaled condition number as the witness of the old refusal."""

from __future__ import annotations

import importlib
import json
import math

import numpy as np
import pytest
import scipy.signal

from forcectrl import load_model
from forcectrl.cli.commands import main
from forcectrl.identification.excitation import ExcitationOptions, excite, simulate_log, write_csv
from forcectrl.identification.identify import IdentifyOptions, Log, LogError, identify
from forcectrl.identification.logprep import MAX_REPEATS, regularize, shift
from forcectrl.identification.observability import offset_joints, scaled_condition, weak_directions
from forcectrl.identification.sensor import Sensor, read_sensor, read_sensor_text, sensor_yaml
from forcectrl.identification.validation import validate
from modelgen.cli import main as modelgen_main
from tests.helpers import REPO

ident = importlib.import_module("forcectrl.identification.identify")
logprep = importlib.import_module("forcectrl.identification.logprep")
stacking = importlib.import_module("forcectrl.identification.stacking")
estimators = importlib.import_module("forcectrl.identification.estimators")


def recorded(ex, tau, rng, delay=7, offsets=None, qd_noise=0.02, tau_noise=0.01) -> Log:
    """A 1-kHz robot's q, measured qd and tau as an asynchronous logger writes them: steps
    of 0.7 ... 1.3 ms with 1 % of 2 ... 8.8 ms, each sample the robot's latest cycle (so
    about 6 % repeat the one before exactly), the states ``delay`` cycles behind the
    torques, the sensor's offsets on tau, 10-20 Hz noise on the measured qd."""
    q, qd = ex.q, ex.qd
    band = scipy.signal.butter(4, [10, 20], btype="band", fs=1000, output="sos")
    nz = scipy.signal.sosfilt(band, rng.standard_normal(qd.shape), axis=0)
    qd = qd + nz * qd_noise * np.sqrt(np.mean(qd ** 2, axis=0) / np.mean(nz ** 2, axis=0))
    tau = tau + tau_noise * np.sqrt(np.mean(tau ** 2, axis=0)) * rng.standard_normal(tau.shape)
    if offsets is not None:
        tau = tau + offsets
    qs, qds, tau = q[:q.shape[0] - delay], qd[:q.shape[0] - delay], tau[delay:]
    steps = rng.uniform(0.7e-3, 1.3e-3, 3 * ex.t.size)
    big = rng.random(steps.size) < 0.01
    steps[big] = rng.uniform(2e-3, 8.8e-3, big.sum())
    s = np.cumsum(steps)
    s = s[s < (qs.shape[0] - 1) * 1e-3]
    k = np.floor(s / 1e-3 + 1e-9).astype(int)
    return Log(s, qs[k], tau[k], qds[k], None, "recorded")


def _write(path, log: Log) -> None:
    n = log.q.shape[1]
    header = ["t", *(f"q{i + 1}" for i in range(n)), *(f"tau{i + 1}" for i in range(n))]
    cols = [log.t, log.q, log.tau]
    if log.qd is not None:
        header += [f"qd{i + 1}" for i in range(n)]
        cols.append(log.qd)
    write_csv(path, header, cols)


# ------------------------------------------------------------------ the 7-joint log
@pytest.fixture(scope="module")
def panda_logs(tmp_path_factory):
    root = tmp_path_factory.mktemp("panda_logs")
    m = load_model("panda")
    ex = excite(m, ExcitationOptions(max_iterations=10, period=10.0, duration=20.0))
    tau, _ = simulate_log(m, ex, 0.0, 0)
    rng = np.random.default_rng(0)
    offsets = np.random.default_rng(7).uniform(-0.5, 0.5, m.n)
    noise = 0.01 * np.sqrt(np.mean(tau ** 2, axis=0))
    clean = Log(ex.t, ex.q, tau + noise * np.random.default_rng(0).standard_normal(tau.shape),
                ex.qd)
    ex2 = excite(m, ExcitationOptions(max_iterations=0, seed=11, period=10.0))
    tau2, _ = simulate_log(m, ex2, 0.0, 1)
    paths = {"recorded": root / "recorded.csv", "clean": root / "clean.csv",
             "validation": root / "validation.csv"}
    _write(paths["recorded"], recorded(ex, tau, rng, offsets=offsets))
    _write(paths["clean"], clean)
    _write(paths["validation"], Log(ex2.t, ex2.q, tau2))
    return m, paths, offsets, root


@pytest.mark.slow
def test_a_recorded_seven_joint_log_is_identified_as_written(panda_logs, capsys):
    """The log as an asynchronous logger writes it (uneven 0.7-8.8 ms steps, 6 % exact
    repeats, states 7 ms behind the torques, sensor offsets up to 0.5 N m, 10-20 Hz noise on
    the measured qd), from the file, default options and --delay auto: validates within
    1.5 times the same arm's even 1-kHz log (issue 29), finds the delay to a step and the
    offsets to 0.02 N m, and the report says what the clock held."""
    m, paths, offsets, root = panda_logs
    assert main(["identify", "panda", str(paths["clean"]), "--out", str(root / "clean")]) == 0
    assert main(["identify", "panda", str(paths["recorded"]), "--delay", "auto", "--out",
                 str(root / "rec")]) == 0
    capsys.readouterr()
    clean = json.loads((root / "clean" / "report.json").read_text())
    rec = json.loads((root / "rec" / "report.json").read_text())
    # both estimates on the same even validation log (written by no sensor: no offsets, no
    # delay), through the same band
    val = ident.read_log(paths["validation"], m.n)
    err = {k: validate(m, val, np.array([b["estimate"] for b in r["base_parameters"]]),
                       IdentifyOptions(cutoff=clean["cutoff_hz"]))
           for k, r in (("clean", clean), ("recorded", rec))}
    print(f"validation: even log {err['clean']:.4g}, recorded {err['recorded']:.4g}, "
          f"cpu {rec['cpu_seconds']:.2f} s")
    assert err["recorded"] <= 1.5 * err["clean"]
    assert rec["sensor"]["delay"] == pytest.approx(0.007, abs=1.1e-3)
    found = np.array(list(rec["sensor"]["offsets"].values()))
    assert np.abs(found - offsets).max() < 0.02
    clock = rec["clocks"][0]
    assert clock["resampled"] and clock["repeats_dropped"] > 0.05 * clock["samples_read"]
    assert clock["step"]["max"] == pytest.approx(8.8e-3, abs=0.3e-3)
    assert clock["step"]["largest_gap"]["step"] >= clock["step"]["max"]  # a repeat dropped
    assert clock["step"]["median"] == pytest.approx(1e-3, rel=1e-3)
    scan = rec["sensor"]["delay_scan"]
    assert min(scan, key=lambda d: d["relative_error"])["delay"] == rec["sensor"]["delay"]
    assert str(paths["recorded"]) in (root / "rec" / "report.md").read_text()
    sensor = read_sensor(root / "rec" / "sensor.yaml", m.joint_names)
    assert sensor.delay == rec["sensor"]["delay"]


# ------------------------------------------------------------------ the clock
def _sine_log(N=3000, h=1e-3):
    t = np.arange(N) * h
    q = np.column_stack([np.sin(2 * np.pi * 0.5 * t), np.cos(2 * np.pi * 0.3 * t)])
    return Log(t, q, 3 * q + 0.1, 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)[:, None]
               * [1, 0] - 2 * np.pi * 0.3 * np.sin(2 * np.pi * 0.3 * t)[:, None] * [0, 1])


def test_an_even_log_is_kept_bit_for_bit():
    log = _sine_log()
    even, clock = regularize(log)
    assert even is log and not clock["resampled"] and clock["repeats_dropped"] == 0


def test_repeats_are_dropped_and_uneven_steps_resampled():
    """Double reads (runs of up to MAX_REPEATS) and repeated stamps are dropped, a longer
    run (an arm at rest) is kept, and the uneven clock is resampled to the logger's median
    step: q to 1e-8 of the true motion."""
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.7e-3, 1.3e-3, 4000))
    q = np.column_stack([np.sin(2 * np.pi * 0.5 * t), np.cos(2 * np.pi * 0.3 * t)])
    q[100:103] = q[99]               # a double read and two more: dropped (3 <= MAX_REPEATS)
    q[500:510] = q[499]              # at rest for 11 samples: kept
    t[800] = t[799]                  # a repeated stamp
    log = Log(t, q, q.copy())
    even, clock = regularize(log)
    assert MAX_REPEATS == 3 and clock["repeats_dropped"] == 4
    assert clock["resampled"] and np.ptp(np.diff(even.t)) < 1e-12
    assert clock["step"]["median"] == pytest.approx(np.median(np.diff(log.t)[np.diff(log.t) > 0]))
    truth = np.column_stack([np.sin(2 * np.pi * 0.5 * even.t), np.cos(2 * np.pi * 0.3 * even.t)])
    far = (np.abs(even.t[:, None] - t[[99, 499, 800]]).min(axis=1) > 0.02)
    assert np.abs(even.q - truth)[far].max() < 1e-8


@pytest.mark.parametrize("kind, message", [
    ("back", "t is not increasing at sample 1200"),
    ("gap", "t jumps by 0.05 s at sample 2000"),
])
def test_a_clock_that_cannot_be_trusted_is_refused_naming_the_sample(kind, message, tmp_path,
                                                                     capsys):
    log = _sine_log()
    t = log.t.copy()
    if kind == "back":
        t[1200] = t[1198]
    else:
        t[2000:] += 0.049
    path = tmp_path / "log.csv"
    _write(path, Log(t, log.q, log.tau))
    assert main(["identify", "planar2r", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err, err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ the sensor
@pytest.fixture(scope="module")
def smart3_exact():
    m = load_model("smart3")
    ex = excite(m, ExcitationOptions(max_iterations=3, duration=8.0))
    tau, _ = simulate_log(m, ex, 0.0, 0)
    return m, ex, tau


def test_offsets_are_found_and_a_missing_one_biases_the_fit(smart3_exact):
    """Noise-free torques plus offsets: estimated with the parameters, both exact (1e-9);
    without them the fit is biased (the issue's real log: least squares 0.0133 -> 0.0108)."""
    m, ex, tau = smart3_exact
    offsets = np.array([0.3, -0.2, 0.05])
    log = Log(ex.t, ex.q, tau + offsets, ex.qd, ex.qdd)
    res = identify(m, log, method="ols", check_realisable=False)
    np.testing.assert_allclose(res.offsets, offsets, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.beta, m.base_parameters.values, rtol=0,
                               atol=1e-9 * np.abs(m.base_parameters.values).max())
    off = identify(m, log, method="ols", check_realisable=False,
                   options=IdentifyOptions(offsets=False))
    assert off.offsets is None and off.relative_error > 1e3 * res.relative_error


def test_a_delay_is_found_by_the_scan_and_the_fit_is_then_exact(smart3_exact):
    """States logged 6 samples behind the torques: the scan's least residual is at 6 ms,
    and there the fit is exact; at no delay it is not."""
    m, ex, tau = smart3_exact
    d = 6
    log = Log(ex.t[d:], ex.q[:-d], tau[d:], ex.qd[:-d], ex.qdd[:-d])
    res = identify(m, log, method="ols", check_realisable=False,
                   options=IdentifyOptions(delay="auto"))
    assert res.delay == pytest.approx(0.006, abs=1e-9)
    np.testing.assert_allclose(res.beta, m.base_parameters.values, rtol=0,
                               atol=1e-9 * np.abs(m.base_parameters.values).max())
    curve = {round(c["delay"] * 1e3): c["relative_error"] for c in res.delay_scan}
    assert curve[6] < 1e-9 < curve[0] and curve[5] > curve[6] < curve[7]
    assert shift(log, 0.006).t.size == log.t.size - 6


def test_sensor_yaml_is_written_and_used_for_another_log(smart3_exact, tmp_path, capsys):
    """identify writes sensor.yaml (offsets by joint, delay); a second log of the same
    sensor identified with --sensor needs no offsets of its own and gives the same beta; a
    damaged sensor.yaml is named."""
    m, ex, tau = smart3_exact
    offsets = np.array([0.3, -0.2, 0.05])
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    half = ex.t.size // 2
    for path, sl in ((a, slice(0, half)), (b, slice(half, None))):
        write_csv(path, ["t", "q1", "q2", "q3", "tau1", "tau2", "tau3", "qd1", "qd2", "qd3",
                         "qdd1", "qdd2", "qdd3"],
                  [ex.t[sl], ex.q[sl], (tau + offsets)[sl], ex.qd[sl], ex.qdd[sl]])
    assert main(["identify", "smart3", str(a), "--method", "ols", "--out",
                 str(tmp_path / "ia")]) == 0
    sensor = read_sensor(tmp_path / "ia" / "sensor.yaml", m.joint_names)
    np.testing.assert_allclose(sensor.offsets, offsets, atol=1e-8)
    assert main(["identify", "smart3", str(b), "--method", "ols", "--sensor",
                 str(tmp_path / "ia" / "sensor.yaml"), "--out", str(tmp_path / "ib")]) == 0
    rb = json.loads((tmp_path / "ib" / "report.json").read_text())
    got = np.array([p["estimate"] for p in rb["base_parameters"]])
    np.testing.assert_allclose(got, m.base_parameters.values, rtol=0,
                               atol=1e-8 * np.abs(m.base_parameters.values).max())
    assert not (tmp_path / "ib" / "sensor.yaml").exists()  # the given one is not copied
    capsys.readouterr()
    bad = tmp_path / "bad.yaml"
    bad.write_text("offsets: {j1: abc}\n")
    assert main(["identify", "smart3", str(b), "--sensor", str(bad), "--out",
                 str(tmp_path / "ic")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "offsets.j1" in err, err


def test_several_logs_stack_as_one(smart3_exact):
    """Two halves identify as the whole (the stacks' R factors joined)."""
    m, ex, tau = smart3_exact
    h = ex.t.size // 2
    whole = identify(m, Log(ex.t, ex.q, tau, ex.qd, ex.qdd, "whole"), method="ols",
                     check_realisable=False)
    parts = identify(m, [Log(ex.t[:h], ex.q[:h], tau[:h], ex.qd[:h], ex.qdd[:h], "a"),
                         Log(ex.t[h:], ex.q[h:], tau[h:], ex.qd[h:], ex.qdd[h:], "b")],
                     method="ols", check_realisable=False)
    assert parts.samples == whole.samples and [c["log"] for c in parts.clocks] == ["a", "b"]
    np.testing.assert_allclose(parts.beta, whole.beta, rtol=1e-9, atol=1e-12)


def test_offset_of_a_joint_along_gravity_is_not_estimated(tmp_path):
    """A prismatic joint along gravity carries m g, a constant: its offset cannot be told
    from the masses, so it is left out (and said); the revolute joint's is estimated."""
    (tmp_path / "lift.yaml").write_text(
        "name: lift\nconvention: standard\ngravity: [0, 0, -9.81]\ntool: [0.2, 0, 0]\njoints:\n"
        "  - {type: prismatic, a: 0, alpha: 0, d: 0.3, theta: 0, mass: 2.0, com: [0, 0, 0],\n"
        "     inertia: [0.01, 0.01, 0.01, 0, 0, 0], rotor_inertia: 0.0, viscous: 0.1,\n"
        "     coulomb: 0.1}\n"
        "  - {type: revolute, a: 0.3, alpha: 0, d: 0, theta: 0, mass: 1.0, com: [-0.15, 0, 0],\n"
        "     inertia: [0.001, 0.01, 0.01, 0, 0, 0], rotor_inertia: 0.01, viscous: 0.1,\n"
        "     coulomb: 0.1}\n")
    assert modelgen_main(["generate", str(tmp_path / "lift.yaml"), "--out",
                          str(tmp_path / "m")]) == 0
    m = load_model(tmp_path / "m")
    assert offset_joints(m) == [1]


# ------------------------------------------------------------------ trust
def test_all_methods_on_one_stack_and_the_report_says_which_to_trust(tmp_path, capsys):
    """--method all: ols, wls, lmi on one stack, each validated, one recommended; the nominal
    model's validation error beside them; per-joint errors in N m and relative."""
    exc, val, idf = tmp_path / "exc", tmp_path / "val", tmp_path / "idf"
    assert main(["excite", "smart3", "--iterations", "3", "--simulate", "smart3", "--out",
                 str(exc)]) == 0
    assert main(["excite", "smart3", "--iterations", "0", "--seed", "5", "--simulate",
                 "smart3", "--noise", "0.005", "--out", str(val)]) == 0
    assert main(["identify", "smart3", str(exc / "log.csv"), "--method", "all", "--validate",
                 str(val / "log.csv"), "--out", str(idf)]) == 0
    out = capsys.readouterr().out
    rep = json.loads((idf / "report.json").read_text())
    v = rep["validation"]
    assert set(v["methods"]) == {"ols", "wls", "lmi"}
    assert rep["recommended"] == min(v["methods"], key=v["methods"].get)
    assert "recommended" in out and "nominal model" in out
    assert set(v["per_joint"]) == set(load_model("smart3").joint_names)
    for j in v["per_joint"].values():
        assert j["rms"] > 0 and 0 < j["relative"] < 1


def test_a_fit_that_does_not_generalise_is_warned_of(smart3_exact):
    """The trust checks: a validation error far above the training residual, or above the
    nominal model's, is said."""
    from forcectrl.identification.trust import trust as _trust

    m, ex, tau = smart3_exact
    res = identify(m, Log(ex.t, ex.q, tau, ex.qd, ex.qdd), method="ols",
                   check_realisable=False)
    said = _trust(res, {"relative_error": 10 * res.relative_error + 1e-3,
                        "nominal_relative_error": 1e-4,
                        "methods": {"ols": 0.02, "lmi": 0.01}})
    assert any("times the training residual" in w for w in said)
    assert any("no better than the nominal" in w for w in said)
    assert any("lmi predicts best" in w for w in said)
    assert _trust(res, None) and "--validate" in _trust(res, None)[0]


# ------------------------------------------------------------------ one criterion
@pytest.mark.slow
def test_an_arm_with_rounded_angles_goes_through_excite_and_identify(tmp_path, capsys):
    """The SO-101's 1.5708 / 3.14159 (an URDF of this project's, tests/specs): excite finds
    its weak directions, identify takes them from the prior and judges the rest by the
    column-scaled condition number (17-100), never the raw one (1e7, the old refusal)."""
    urdf = REPO / "tests" / "specs" / "so101_rounded.urdf"
    assert modelgen_main(["generate", str(urdf), "--tip", "gripper", "--out",
                          str(tmp_path / "m")]) == 0
    assert main(["excite", str(tmp_path / "m"), "--iterations", "10", "--simulate",
                 str(tmp_path / "m"), "--out", str(tmp_path / "exc")]) == 0
    exc = json.loads((tmp_path / "exc" / "report.json").read_text())
    assert exc["condition_after"] < 200
    assert main(["identify", str(tmp_path / "m"), str(tmp_path / "exc" / "log.csv"),
                 "--out", str(tmp_path / "idf")]) == 0
    rep = json.loads((tmp_path / "idf" / "report.json").read_text())
    assert rep["weak"] and rep["condition_number"] < 200
    m = load_model(tmp_path / "m")
    prep = logprep.prepare(ident.read_log(tmp_path / "exc" / "log.csv", m.n))
    Rc = stacking.stack(m, prep).combined()
    # over every base parameter the raw condition number is 1e7; identify's is the
    # column-scaled one of the directions the torques see (and the sensor's offsets)
    assert np.linalg.cond(Rc[:-1, :-1]) > 1e6
    RT = estimators._triangular(Rc[:-1, :-1] @ weak_directions(m).T, Rc[:-1, -1])[0]
    assert scaled_condition(RT) < 200
    capsys.readouterr()


# ------------------------------------------------------------------ angles
def test_pi_expressions_are_angles_on_every_command_line(tmp_path, capsys):
    """--tool-rpy 0 pi/2 0, pose --rpy pi 0 -pi/2 and --set start.rpy=[pi,0,0] read as the
    numbers; excite --iterations 0 does not call its start optimised."""
    urdf = REPO / "tests" / "specs" / "so101_rounded.urdf"
    for rpy, name in ((["0", "pi/2", "-pi/4"], "e"), ([ "0", repr(math.pi / 2),
                                                        repr(-math.pi / 4)], "n")):
        assert modelgen_main(["generate", str(urdf), "--tip", "gripper", "--tool-rpy", *rpy,
                              "--out", str(tmp_path / name)]) == 0
    e, n = load_model(tmp_path / "e"), load_model(tmp_path / "n")
    q = np.array([0.1, -0.2, 0.3, 0.4, -0.5])
    np.testing.assert_allclose(e.R(q), n.R(q), rtol=0, atol=1e-15)
    capsys.readouterr()
    assert main(["pose", "ur5", "--point", "0.4", "0.1", "0.4", "--rpy", "pi", "0",
                 "-pi/2"]) == 0
    sym = capsys.readouterr().out
    assert main(["pose", "ur5", "--point", "0.4", "0.1", "0.4", "--rpy", repr(math.pi), "0",
                 repr(-math.pi / 2)]) == 0
    assert capsys.readouterr().out == sym
    assert main(["excite", "smart3", "--iterations", "0", "--out", str(tmp_path / "x")]) == 0
    out = capsys.readouterr().out
    assert "optimised" not in out and "--iterations 0" in out
    with pytest.raises(SystemExit) as stop:  # argparse's refusal: exit 2, naming the flag
        main(["pose", "ur5", "--point", "0.4", "0.1", "0.4", "--rpy", "pi", "0", "os.system"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--rpy" in err and "expression of pi" in err


@pytest.mark.parametrize("text, message", [
    ("offsets: {c: 1}\n", "offsets: unknown joint 'c'"),
    ("offsets: {a: 1.0e9}\n", "offsets.a must be a finite number"),
    ("delay: 5\n", "delay must be a number of seconds"),
    ("delay: .nan\n", "delay must be a number of seconds"),
    ("bias: 1\n", "got bias"),
    ("[1, 2]\n", "expected a mapping"),
])
def test_a_bad_sensor_yaml_is_named(text, message):
    with pytest.raises(LogError, match=message) as err:
        read_sensor_text(text, ["a", "b"], "s.yaml")
    assert str(err.value).startswith("s.yaml: ")
    s = Sensor(("a", "b"), (0.5, -0.25), 0.004)
    assert read_sensor_text(sensor_yaml(s, "arm"), ["a", "b"], "s.yaml") == s


def test_validate_takes_the_sensor(smart3_exact):
    m, ex, tau = smart3_exact
    offsets = (0.3, -0.2, 0.05)
    log = Log(ex.t, ex.q, tau + offsets, ex.qd, ex.qdd)
    beta = m.base_parameters.values
    assert validate(m, log, beta) > 1e-3
    assert validate(m, log, beta, sensor=Sensor(tuple(m.joint_names), offsets)) < 1e-12


# ------------------------------------------------------------------ excitation in seconds
def test_the_excitation_gradient_is_exact():
    """The objective's analytic gradient (eigenvalues, the regressor's vector-Jacobian
    product, the basis, _fit's scale and offset) against central differences, on a
    3-joint and a 7-joint arm; its value is log cond, softened, within 0.1 of the exact."""
    exc = importlib.import_module("forcectrl.identification.excitation")
    for name in ("smart3", "panda"):
        m = load_model(name)
        opts = ExcitationOptions()
        n, H = m.n, opts.harmonics
        ranges = exc.joint_ranges(m, opts)
        grid = exc._Basis(H, opts.period, np.linspace(0, opts.period, 1000, endpoint=False))
        ts = exc._Basis(H, opts.period, np.linspace(0, opts.period, 200, endpoint=False))
        T = weak_directions(m).T
        obj = exc._Objective(m, ranges, grid, ts, T, H)
        x = np.random.default_rng(1).normal(size=2 * n * H)
        cost, grad = obj(x)
        exact = math.log(exc._condition(m, *exc._fit(x[:n * H].reshape(n, H),
                                                     x[n * H:].reshape(n, H), ranges, grid),
                                        ts, T))
        assert exact <= cost <= exact + 0.1
        h = 1e-6
        fd = np.array([(obj(x + h * e)[0] - obj(x - h * e)[0]) / (2 * h)
                       for e in np.eye(x.size)])
        assert np.abs(grad - fd).max() <= 1e-5 * np.abs(fd).max(), name


def test_the_standard_deviations_account_for_the_filter():
    """The estimates' standard deviations from filtered residuals: the filter correlates the
    noise over about 1 / sum(h^2) samples (100 at 5 Hz and 1 kHz), and the white-noise
    formula alone reported 10 times too little (so every offset looked significant). Over
    12 noise seeds the spread of the OLS estimates is the reported one within a factor 2."""
    m = load_model("smart3")
    ex = excite(m, ExcitationOptions(max_iterations=3, duration=8.0))
    betas, stds = [], []
    for seed in range(12):
        _, noisy = simulate_log(m, ex, 0.01, seed)
        res = identify(m, Log(ex.t, ex.q, noisy), method="ols", check_realisable=False,
                       options=IdentifyOptions(offsets=False))
        betas.append(res.beta)
        stds.append(res.std)
    ratio = np.std(betas, axis=0, ddof=1) / np.mean(stds, axis=0)
    assert 0.5 < np.median(ratio) < 2, np.median(ratio)
