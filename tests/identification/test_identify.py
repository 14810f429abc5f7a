"""Identification (issue 22): excitation, OLS/WLS/LMI estimates, the identified spec that
modelgen regenerates, and the refusals of bad logs.

References: the true parameters the logs were simulated with (the base parameters of the
"true" arm's manifest), issue 22's figures for the validation torque error (a Puma 560
OLS identification: 4.4e-4 to 8.1e-4 with 1 % torque noise), and the pseudo-inertia
condition of physical consistency (Wensing et al. 2017)."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from forcectrl import load_model
from forcectrl.cli.commands import main
from forcectrl.identification.estimators import pseudo_inertias
from forcectrl.identification.excitation import (
    ExcitationOptions,
    excite,
    joint_ranges,
    simulate_log,
    write_csv,
)
from forcectrl.identification.identified import identified_files
from forcectrl.identification.identify import IdentifyOptions, Log, identify, read_log
from forcectrl.identification.sensor import read_sensor
from forcectrl.identification.validation import validate
from modelgen.cli import main as modelgen_main

#: issue 22: the worst validation error of the reference identification, times 2
VALIDATION_BOUND = 2 * 8.1e-4


def _logs(name: str, iterations: int = 15):
    m = load_model(name)
    ex = excite(m, ExcitationOptions(max_iterations=iterations))
    clean, noisy = simulate_log(m, ex, 0.01, 0)
    ex2 = excite(m, ExcitationOptions(max_iterations=0, seed=11))
    clean2, _ = simulate_log(m, ex2, 0.0, 1)
    return m, ex, clean, noisy, Log(ex2.t, ex2.q, clean2, source="validation")


@pytest.fixture(scope="module")
def puma():
    return _logs("puma560")


def test_noise_free_identification_recovers_beta(puma):
    m, ex, clean, _, _ = puma
    beta = m.base_parameters.values
    res = identify(m, Log(ex.t, ex.q, clean, ex.qd, ex.qdd), method="ols")
    np.testing.assert_allclose(res.beta, beta, rtol=1e-9, atol=1e-9 * np.abs(beta).max())
    assert res.ols_realisable  # the true parameters are physical
    # from q alone (filtered, differentiated): the filter's error only
    res = identify(m, Log(ex.t, ex.q, clean), method="ols", check_realisable=False)
    np.testing.assert_allclose(res.beta, beta, rtol=0, atol=1e-5 * np.abs(beta).max())


@pytest.mark.parametrize("method", ["ols", "wls", "lmi"])
def test_one_percent_noise_puma560(puma, method):
    m, ex, _, noisy, val = puma
    res = identify(m, Log(ex.t, ex.q, noisy), method=method, check_realisable=False)
    assert 1 < res.condition < 200
    err = validate(m, val, res.beta)
    assert err < VALIDATION_BOUND, (method, err, res.condition)
    assert np.all(np.isfinite(res.std)) and np.all(res.std > 0)


@pytest.mark.slow
def test_one_percent_noise_panda():
    m, ex, _, noisy, val = _logs("panda")
    for method in ("ols", "lmi"):
        res = identify(m, Log(ex.t, ex.q, noisy), method=method, check_realisable=False)
        err = validate(m, val, res.beta)
        assert err < VALIDATION_BOUND, (method, err, res.condition)


def test_lmi_estimate_is_physically_consistent(puma):
    m, ex, _, noisy, _ = puma
    margin = 1e-4
    res = identify(m, Log(ex.t, ex.q, noisy), options=IdentifyOptions(margin=margin))
    eig = [np.linalg.eigvalsh(J).min() for J in pseudo_inertias(res.theta, m.n)]
    assert min(eig) >= margin * (1 - 1e-6)
    assert res.min_eigenvalues == pytest.approx(eig)
    assert np.all(res.theta[10::13] >= -1e-9) and np.all(res.theta[11::13] >= -1e-9)
    assert np.all(res.theta[12::13] >= -1e-9)
    np.testing.assert_allclose(res.beta, m.base_parameters.map @ res.theta)


def test_cli_excite_identify_regenerate(tmp_path):
    """The loop of the README: excite with a simulated log, identify with a validation log,
    and modelgen validates and regenerates the identified spec; the regenerated model's
    validation error is the report's."""
    exc, val, idf = tmp_path / "exc", tmp_path / "val", tmp_path / "idf"
    assert main(["excite", "smart3", "--iterations", "5", "--simulate", "smart3",
                 "--out", str(exc)]) == 0
    rep = json.loads((exc / "report.json").read_text())
    assert rep["condition_after"] <= rep["condition_before"]
    assert main(["excite", "smart3", "--iterations", "0", "--seed", "3", "--simulate",
                 "smart3", "--noise", "0", "--out", str(val)]) == 0
    header = (exc / "excitation.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "qdd1", "qdd2", "qdd3"]
    assert main(["identify", "smart3", str(exc / "log.csv"), "--validate",
                 str(val / "log.csv"), "--out", str(idf)]) == 0
    for name in ("identified.yaml", "report.json", "report.md", "torques.png"):
        assert (idf / name).is_file()
    assert (idf / "torques.png").read_bytes()[:4] == b"\x89PNG"
    report = json.loads((idf / "report.json").read_text())
    assert min(report["pseudo_inertia_min_eigenvalues"]) >= 1e-6 * (1 - 1e-6)
    assert modelgen_main(["validate", str(idf / "identified.yaml")]) == 0
    gen = tmp_path / "gen"
    assert modelgen_main(["generate", str(idf / "identified.yaml"), "--out", str(gen)]) == 0
    m = load_model(gen)
    theta = np.array(list(report["standard_parameters"].values()))
    np.testing.assert_allclose(m.parameters.values, theta, rtol=1e-12, atol=1e-15)
    # validated as identify does: the identification's band, the sensor.yaml it wrote
    sensor = read_sensor(idf / "sensor.yaml", m.joint_names)
    err = validate(m, read_log(val / "log.csv", 3), m.base_parameters.values,
                   IdentifyOptions(cutoff=report["cutoff_hz"]), sensor)
    assert err == pytest.approx(report["validation"]["relative_error"], rel=1e-9)
    assert err < report["validation"]["nominal_relative_error"] or err < 1e-3


@pytest.mark.slow
def test_identified_urdf_robot_regenerates(tmp_path):
    """A URDF robot: a URDF copy with the identified <inertial>s and a URDF robot spec with
    the friction and rotor inertia; the regenerated model has the identified parameters."""
    m = load_model("ur5")
    ex = excite(m, ExcitationOptions(max_iterations=3, harmonics=4))
    rng = np.random.default_rng(0)
    clean, _ = simulate_log(m, ex, 0.0, 0)
    res = identify(m, Log(ex.t, ex.q, clean + 1e-3 * rng.standard_normal(clean.shape),
                          ex.qd, ex.qdd), check_realisable=False)
    files = identified_files(m, res.theta, "log.csv", "lmi")
    assert set(files) == {"identified.yaml", "identified.urdf"}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    gen = tmp_path / "gen"
    assert modelgen_main(["generate", str(tmp_path / "identified.yaml"), "--out", str(gen)]) == 0
    g = load_model(gen)
    np.testing.assert_allclose(g.parameters.values, res.theta, rtol=1e-9, atol=1e-12)
    q = ex.q[:5]
    np.testing.assert_allclose(g.fk(q), m.fk(q), atol=1e-12)  # the same kinematics


def test_excitation_keeps_the_limits():
    m = load_model("ur5")
    opts = ExcitationOptions(max_iterations=2, harmonics=3, velocity_limit=0.8,
                             acceleration_limit=2.0)
    ex = excite(m, opts)
    for i, r in enumerate(joint_ranges(m, opts)):
        assert r["lower"] - 1e-12 <= ex.q[:, i].min() and ex.q[:, i].max() <= r["upper"] + 1e-12
        assert np.abs(ex.qd[:, i]).max() <= r["velocity"] * (1 + 1e-3)
        assert np.abs(ex.qdd[:, i]).max() <= r["acceleration"] * (1 + 1e-3)
    # analytic derivatives: finite differences of q agree
    h = ex.t[1] - ex.t[0]
    np.testing.assert_allclose(np.gradient(ex.q, h, axis=0)[1:-1], ex.qd[1:-1], atol=1e-5)


def _write_log(path: Path, t, q, tau, header=None):
    n = q.shape[1]
    write_csv(path, header or ["t", *(f"q{i + 1}" for i in range(n)),
                               *(f"tau{i + 1}" for i in range(n))], [t, q, tau])


@pytest.fixture(scope="module")
def smart3_log():
    m = load_model("smart3")
    ex = excite(m, ExcitationOptions(max_iterations=0, duration=4.0))
    tau, _ = simulate_log(m, ex, 0.0, 0)
    return ex.t, ex.q, tau


def _bad(kind, t, q, tau, path: Path):
    t, q, tau = t.copy(), q.copy(), tau.copy()
    if kind == "columns":
        _write_log(path, t, q[:, :2], tau[:, :2])
    elif kind == "names":
        _write_log(path, t, q, tau, ["t", "q1", "q2", "q3", "tau1", "tau2", "torque3"])
    elif kind == "order":
        t[100], t[101] = t[101], t[100]
        _write_log(path, t, q, tau)
    elif kind == "gap":  # a clock that stops for 50 steps: not to be bridged
        t[200:] += 0.05
        _write_log(path, t, q, tau)
    elif kind == "nan":
        tau[50, 1] = np.nan
        _write_log(path, t, q, tau)
    elif kind == "few":
        _write_log(path, t[:15], q[:15], tau[:15])
    elif kind == "poor":
        q[:] = q[0]  # the arm stands still: nothing but gravity at one pose
        _write_log(path, t, q, tau)
    else:
        _write_log(path, t, q, tau)


@pytest.mark.parametrize("kind, message", [
    ("columns", "column q3 is missing"),
    ("names", "column 'torque3' is not one of"),
    ("order", "t is not increasing at sample 101"),
    ("gap", "t jumps by 0.051 s at sample 200"),
    ("nan", "tau is not finite at sample 50"),
    ("few", "15 samples; the 22 base parameters need at least 22"),
    ("poor", "the excitation is too poor"),
    ("large", "larger than"),
])
def test_bad_logs_exit_2_and_write_nothing(kind, message, smart3_log, tmp_path, capsys,
                                          monkeypatch):
    log = tmp_path / "log.csv"
    _bad(kind, *smart3_log, log)
    if kind == "large":
        monkeypatch.setattr(importlib.import_module("forcectrl.identification.logfile"),
                            "max_file_bytes", lambda n: 1000)
    out = tmp_path / "out"
    assert main(["identify", "smart3", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(log) in err, err
    assert not out.exists()


def test_npz_logs_are_read(smart3_log, tmp_path):
    t, q, tau = smart3_log
    np.savez(tmp_path / "log.npz", t=t, q=q, tau=tau)
    a = read_log(tmp_path / "log.npz", 3)
    np.testing.assert_array_equal(a.q, q)
    np.savez(tmp_path / "bad.npz", t=t, q=q[:, :2], tau=tau)
    with pytest.raises(ValueError, match=r"q has shape \(\d+, 2\), expected \(\d+, 3\)"):
        read_log(tmp_path / "bad.npz", 3)


_LUMPED_URDF = """<?xml version="1.0"?>
<robot name="lumparm">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2.0"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="1.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.15 0 0"/><mass value="1.0"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="sensor"><inertial><origin xyz="0 0.05 0"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="tool"><inertial><origin xyz="0.02 0 0"/><mass value="0.4"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="2" effort="100"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="2" effort="100"/></joint>
  <joint name="sensor_mount" type="fixed"><parent link="l2"/><child link="sensor"/>
    <origin xyz="0.1 0 0.05"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="2" effort="100"/></joint>
  <joint name="flange" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0.3 0 0"/></joint>
</robot>
"""


def test_identified_urdf_empties_the_lumped_links(tmp_path):
    """Links the front end lumps into a moving one (a sensor on a branch, a tool behind a
    fixed joint) lose their <inertial> in identified.urdf, the moving link carries the
    identified body: the regenerated chain has exactly the identified parameters."""
    (tmp_path / "lumparm.urdf").write_text(_LUMPED_URDF)
    assert modelgen_main(["generate", str(tmp_path / "lumparm.urdf"), "--tip", "tool",
                          "--out", str(tmp_path / "m")]) == 0
    m = load_model(tmp_path / "m")
    lumped = [b["lumped"] for b in m.manifest["chain"]["bodies"]]
    assert lumped == [[], ["sensor"], ["tool"]]
    ex = excite(m, ExcitationOptions(max_iterations=0, harmonics=3, period=4.0))
    theta = m.parameters.values.copy()  # another consistent arm: links scaled, with friction
    for i, scale in enumerate((1.2, 0.9, 1.1)):
        theta[13 * i:13 * i + 10] *= scale
        theta[13 * i + 10:13 * i + 13] = (0.05, 0.5, 0.3)
    tau = m.regressor(ex.q, ex.qd, ex.qdd) @ theta
    res = identify(m, Log(ex.t, ex.q, tau, ex.qd, ex.qdd), check_realisable=False,
                   options=IdentifyOptions(regularization=1e-12, offsets=False))  # exact
    files = identified_files(m, res.theta, "log.csv", "lmi")
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    text = files["identified.urdf"].decode()
    assert text.count("<inertial>") == 3  # l1, l2, l3; sensor and tool emptied
    assert modelgen_main(["generate", str(tmp_path / "identified.yaml"),
                          "--out", str(tmp_path / "g")]) == 0
    g = load_model(tmp_path / "g")
    np.testing.assert_allclose(g.parameters.values, res.theta, rtol=1e-9, atol=1e-12)
    beta = m.base_parameters.map @ theta
    np.testing.assert_allclose(g.base_parameters.values, beta, rtol=0,
                               atol=1e-6 * np.abs(beta).max())


def test_weak_directions_are_taken_from_the_prior(tmp_path):
    """An axis 3.7e-6 rad off perpendicular (``rpy="1.5708 0 0"``, as in the xArm7's URDF)
    keeps a link's inertia about it and the next rotor inertia apart by 1e-6 of the torques:
    the rank is clear, but no excitation sees that direction. It is found, left out of the
    condition number, and taken from the prior (scaled to the log's torque unit); the rest
    is identified."""
    from forcectrl.identification.observability import weak_directions

    assert weak_directions(load_model("puma560")).names == []
    (tmp_path / "w.urdf").write_text(_LUMPED_URDF.replace('rpy="1.5707963267948966 0 0"',
                                                           'rpy="1.5708 0 0"'))
    assert modelgen_main(["generate", str(tmp_path / "w.urdf"), "--tip", "tool",
                          "--out", str(tmp_path / "m")]) == 0
    m = load_model(tmp_path / "m")
    weak = weak_directions(m)
    assert weak.names and max(weak.singular_values) < 1e-4
    ex = excite(m, ExcitationOptions(max_iterations=2, harmonics=3, period=4.0))
    assert ex.condition_after < 1e3  # the rest is well conditioned
    theta = m.parameters.values.copy()
    for i, scale in enumerate((1.2, 0.9, 1.1)):
        theta[13 * i:13 * i + 10] *= scale
    tau = m.regressor(ex.q, ex.qd, ex.qdd) @ theta
    res = identify(m, Log(ex.t, ex.q, tau, ex.qd, ex.qdd), method="ols",
                   check_realisable=False)
    assert res.weak == weak.names and res.condition < 1e3
    assert res.relative_error < 1e-6  # the weak direction moves no torque worth the name
    P = weak.T @ weak.T.T  # projector on what the torques see
    beta_true, prior = m.base_parameters.map @ theta, m.base_parameters.values
    np.testing.assert_allclose(P @ res.beta, P @ beta_true, rtol=0,
                               atol=1e-7 * np.abs(beta_true).max())
    # the weak part is the prior's, in the log's torque unit (c = ||tau|| / ||W beta_prior||)
    c = res.torque_scale
    assert 0.5 < c < 2
    np.testing.assert_allclose(res.beta - P @ res.beta, c * (prior - P @ prior), atol=1e-12)
