"""Right numbers, round four (issue 37): each class of the hostile probe as a user meets
it, and the invariance of every metric under a rigid turn of the scenario about the base z
axis."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from forcectrl import simulate
from forcectrl.closedloop.scenario import load_scenario, scenario_file
from forcectrl.symbolic.orientation import matrix_rpy, rpy_matrix
from tests.helpers import REPO

SCENARIOS = sorted(p.stem for p in (REPO / "src" / "forcectrl" / "scenarios").glob("*.yaml"))


def _rz(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def turned(doc: dict, phi: float) -> dict:
    """The scenario ``doc`` turned by ``phi`` about the base z axis, as a whole: the plane,
    the start, the motion, the force, the orientation, and joint 1 (about the base z axis on
    every shipped arm) in the seed and the posture."""
    doc = yaml.safe_load(yaml.safe_dump(doc))
    Rz = _rz(phi)

    def turn(section: str, key: str) -> None:
        if key in doc.get(section, {}):
            doc[section][key] = (Rz @ np.asarray(doc[section][key], dtype=float)).tolist()

    for section, key in (("environment", "normal"), ("environment", "rest_point"),
                         ("start", "point"), ("motion", "displacement"), ("force", "peak"),
                         ("controller", "normal0")):
        turn(section, key)
    start = doc["start"]
    if "rpy" in start:
        start["rpy"] = list(matrix_rpy(Rz @ rpy_matrix(start["rpy"])))
    if "seed" in start:
        start["seed"] = [start["seed"][0] + phi, *start["seed"][1:]]
    posture = doc.get("controller", {}).get("posture", {})
    if "q" in posture:
        posture["q"] = [posture["q"][0] + phi, *posture["q"][1:]]
    return doc


def _numbers(metrics: dict, prefix: str = "") -> dict[str, float]:
    """The metrics' numbers by dotted path (the records that turn with the scenario, the
    start's seed and q and the prior normal, and the warnings' words left out)."""
    out: dict[str, float] = {}
    for k, v in metrics.items():
        path = f"{prefix}{k}"
        if path in ("start", "warnings", "force_axes.normal0"):
            continue
        if isinstance(v, dict):
            out.update(_numbers(v, path + "."))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                if isinstance(x, dict):
                    out.update(_numbers(x, f"{path}[{i}]."))
                elif isinstance(x, int | float) and not isinstance(x, bool):
                    out[f"{path}[{i}]"] = float(x)
        elif isinstance(v, int | float) and not isinstance(v, bool):
            out[path] = float(v)
        elif v is None or isinstance(v, bool | str):
            out[path] = v  # type: ignore[assignment]
    return out


def _run(doc: dict, tmp_path, name: str) -> dict:
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(doc))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(f).metrics


def _assert_same(a: dict, b: dict) -> None:
    na, nb = _numbers(a), _numbers(b)
    assert na.keys() == nb.keys()
    for k in na:
        x, y = na[k], nb[k]
        if isinstance(x, float) and isinstance(y, float):
            assert y == pytest.approx(x, rel=2e-4, abs=1e-9), (k, x, y)
        else:
            assert x == y, (k, x, y)


def _doc(name: str, **edits) -> dict:
    doc = yaml.safe_load(scenario_file(name).read_text())
    doc["robot"] = str(load_scenario(name).robot)
    for path, value in edits.items():
        node = doc
        *head, leaf = path.split(".")
        for key in head:
            node = node.setdefault(key, {})
        node[leaf] = value
    return doc


#: the world of issue 28 on the paper's task: friction, the normal estimated, a posture
WORLDS = {"friction_estimated": ("paper_adaptive", {
    "environment.friction": {"coefficient": 0.5, "slip_velocity": 0.001},
    "controller.force_axes": "estimated"}),
    "panda_posture": ("panda_adaptive", {"controller.posture": {"k": 400.0}})}


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS + list(WORLDS))
def test_every_metric_is_invariant_under_a_turn_about_base_z(name, tmp_path):
    """Every shipped scenario (and the world of friction, an estimated normal and a
    posture), turned 45 degrees about the base z axis as a whole, is the same physical run:
    every number in metrics.json must be the same."""
    base, edits = WORLDS.get(name, (name, {}))
    doc = _doc(base, **{"simulation.duration": 7.0, **edits})
    _assert_same(_run(doc, tmp_path, "a"), _run(turned(doc, math.pi / 4), tmp_path, "b"))


def test_the_in_plane_error_is_a_length_not_a_component(tmp_path):
    """The friction case turned 45 degrees: tangential_max_error was the largest
    base-frame component of the in-plane error, 0.0930 m read 0.0658 m; a length reads the
    same on both, and equals the largest in-plane error recomputed from the trajectory."""
    doc = _doc("paper_adaptive", **{"environment.friction": {"coefficient": 0.5,
                                                             "slip_velocity": 0.001}})
    f = tmp_path / "b.yaml"
    f.write_text(yaml.safe_dump(turned(doc, math.pi / 4)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate(f)
    a = _run(doc, tmp_path, "a")
    assert a["tangential_max_error"] == pytest.approx(0.093, rel=0.05)  # the stall
    assert r.metrics["tangential_max_error"] == pytest.approx(a["tangential_max_error"],
                                                              rel=1e-4)
    n = np.asarray(r.scenario.environment.normal)
    e = (r.p_d - r.p) - np.outer((r.p_d - r.p) @ n, n)
    late = r.t >= 1.0
    assert r.metrics["tangential_max_error"] == pytest.approx(
        np.linalg.norm(e[late], axis=1).max(), rel=1e-12)


def test_normal_final_error_resolves_small_angles_and_the_wrong_side():
    """normal_final_error is atan2(|n_hat x n|, n_hat . n): arccos of the dot read 0 below
    about 1e-8 rad; an estimate pointing into the plane reads pi."""
    from forcectrl.simulate import compute_metrics

    sc = load_scenario("paper_adaptive", {"controller.force_axes": "estimated",
                                          "duration": 0.01})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate(sc)
    for angle in (1e-10, 1e-6, 0.3, math.pi - 1e-9):
        r.n_hat[-1] = [math.sin(angle), 0.0, math.cos(angle)]
        assert compute_metrics(r)["normal_final_error"] == pytest.approx(angle, rel=1e-9)
    r.n_hat[-1] = [0.0, 0.0, -1.0]
    assert compute_metrics(r)["normal_final_error"] == pytest.approx(math.pi)


# ------------------------------------------------------------------ 2. analyze's posture

@pytest.mark.parametrize("k", [100.0, 400.0, 2.5e4])
def test_analyze_reports_the_posture_loops_true_poles(k):
    """The null-space loop with controller.posture is s^2 + kN s + k (not s + kN): its
    poles are the closed-form roots, sampled as the held acceleration it is."""
    from forcectrl.analysis import analyze, position_step_map

    sc = load_scenario("panda_adaptive", {"controller.posture": {"k": k}})
    kN = sc.gains.kN
    (lp,) = [lp for lp in analyze(sc).loops if lp.name.startswith("null space")]
    roots = np.roots([1.0, kN, k])
    assert sorted(lp.poles, key=lambda z: (z.real, z.imag)) == pytest.approx(
        sorted(roots, key=lambda z: (z.real, z.imag)), rel=1e-9)
    z = np.linalg.eigvals(position_step_map(k, kN, sc.Ts))
    assert lp.z_radius == pytest.approx(max(abs(z)), rel=1e-12)


def test_the_shipped_posture_default_is_a_double_pole():
    """kq = kN^2 / 4 by default: a double pole at -kN / 2."""
    from forcectrl.analysis import analyze

    sc = load_scenario("panda_adaptive")
    (lp,) = [lp for lp in analyze(sc).loops if lp.name.startswith("null space")]
    assert [p.real for p in lp.poles] == pytest.approx([-sc.gains.kN / 2] * 2, rel=1e-6)


def test_a_posture_unstable_as_sampled_is_said_so_and_diverges():
    """k = 5e6: stable in continuous time, unstable as sampled at 1 ms (the held
    acceleration needs k Ts < 2 kN). analyze says unstable, naming the loop, and the run
    diverges with that loop named as the cause; analyze called it stable before."""
    from forcectrl.analysis import analyze
    from forcectrl.simulate import SimulationError

    sc = load_scenario("panda_adaptive", {"controller.posture": {"k": 5e6}})
    rep = analyze(sc)
    (lp,) = [lp for lp in rep.loops if lp.name.startswith("null space")]
    assert lp.stable and not lp.z_stable
    assert any(w.startswith("null space with the posture") and "unstable" in w
               for w in rep.warnings)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SimulationError, match=r"diverged.*null space with the posture"):
            simulate(sc, duration=1.0)


# ------------------------------------------------------------ 3-4. the delay, as applied

@pytest.fixture(scope="module")
def smart3_log():
    """smart3's noise-free torques along an 8-s excitation at 1 kHz."""
    from forcectrl import load_model
    from forcectrl.identification.excitation import ExcitationOptions, excite, simulate_log

    m = load_model("smart3")
    ex = excite(m, ExcitationOptions(max_iterations=3, duration=8.0))
    tau, _ = simulate_log(m, ex, 0.0, 0)
    return m, ex, tau


@pytest.mark.parametrize("lag", [30, 60])
def test_delay_auto_finds_a_lag_beyond_its_first_scan(smart3_log, lag):
    """States 30 or 60 ms behind the torques: the first scan (+-20 ms) has its least
    residual at its edge, which was written as 0.02 s with a residual 5 times worse; the scan
    widens, finds the lag to the sample, says so, and the fit is then exact."""
    from forcectrl.identification.identify import IdentifyOptions, Log, identify

    m, ex, tau = smart3_log
    log = Log(ex.t[lag:], ex.q[:-lag], tau[lag:], ex.qd[:-lag], ex.qdd[:-lag])
    res = identify(m, log, method="ols", check_realisable=False,
                   options=IdentifyOptions(delay="auto", offsets=False))
    assert res.delay == pytest.approx(lag * 1e-3, abs=1e-9)
    assert res.relative_error < 1e-9
    assert any("widened" in w for w in res.warnings)


def test_a_fractional_delay_records_the_delay_applied(smart3_log, tmp_path, capsys):
    """--delay 0.0006 on a 1-kHz log shifts one whole sample: the delay recorded (report,
    sensor.yaml) is the 0.001 s applied, and a warning says so."""
    from forcectrl.cli.commands import main
    from forcectrl.identification.excitation import write_csv

    _, ex, tau = smart3_log
    write_csv(tmp_path / "log.csv", ["t", "q1", "q2", "q3", "tau1", "tau2", "tau3"],
              [ex.t, ex.q, tau])
    assert main(["identify", "smart3", str(tmp_path / "log.csv"), "--method", "ols",
                 "--delay", "0.0006", "--out", str(tmp_path / "i")]) == 0
    err = capsys.readouterr().err
    assert "applied in whole samples" in err and "0.001 s" in err
    rep = json.loads((tmp_path / "i" / "report.json").read_text())
    assert rep["sensor"]["delay"] == pytest.approx(0.001, abs=1e-12)
    assert "delay: 0.001" in (tmp_path / "i" / "sensor.yaml").read_text()


# --------------------------------------------------------------- 5. the same log twice

def test_the_same_log_twice_is_refused(smart3_log, tmp_path, capsys):
    """The same path twice, or two paths with the same bytes: stacked twice, the standard
    deviations shrank by sqrt(2). Refused, naming both; nothing written."""
    import shutil

    from forcectrl.cli.commands import main
    from forcectrl.identification.excitation import write_csv

    _, ex, tau = smart3_log
    a = tmp_path / "a.csv"
    write_csv(a, ["t", "q1", "q2", "q3", "tau1", "tau2", "tau3"], [ex.t, ex.q, tau])
    b = tmp_path / "copy.csv"
    shutil.copyfile(a, b)
    for logs in ([a, a], [a, b]):
        out = tmp_path / "out"
        assert main(["identify", "smart3", *map(str, logs), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "the same samples as" in err and str(logs[0]) in err and "give it once" in err
        assert not out.exists()


# ------------------------------------------------------- 6. pose's solutions on the circle

def test_pose_lists_each_configuration_once_however_the_rotation_is_written():
    """A joint without limits at +-pi: the same configuration was listed twice, and the
    count depended on how the one rotation was written (0 or 2 pi). Compared on the circle,
    no two solutions are one configuration, and 0 and 2 pi give the same solutions."""
    from forcectrl import load_model
    from forcectrl.closedloop.pose import find_poses

    m = load_model("puma560")  # no joint limits
    point = [0.5, 0.1, 0.3]

    def circle(a, b):
        d = (np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi
        return np.abs(d).max() < 1e-6

    sets = [find_poses(m, point, rpy) for rpy in ([0, 0, 0], [2 * np.pi, 0, 0],
                                                  [0, 2 * np.pi, -2 * np.pi])]
    for found in sets:
        for i, a in enumerate(found):
            assert not any(circle(a.q, b.q) for b in found[i + 1:])
    counts = {len(f) for f in sets}
    assert len(counts) == 1
    for a in sets[0]:
        assert all(any(circle(a.q, b.q) for b in other) for other in sets[1:])


def test_pose_seed_takes_expressions_of_pi(capsys):
    """--seed took floats only, where --rpy took pi/2."""
    from forcectrl.cli.commands import main

    assert main(["pose", "puma560", "--point", "0.5", "0.1", "0.3", "--seed", "0", "-pi/2",
                 "pi/4", "0", "pi/3", "0"]) == 0
    assert "joint solutions of the point [0.5, 0.1, 0.3]" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:  # refused by the argument parser, naming it
        main(["pose", "puma560", "--point", "0.5", "0.1", "0.3", "--seed", "0", "-pi/2",
              "pi/x", "0", "0", "0"])
    assert exc.value.code == 2 and "pi/x" in capsys.readouterr().err


# ------------------------------------------------------------ 7. a URDF's <limit>

@pytest.mark.parametrize("old, new, reason", [
    ('lower="-6.28318530718" upper="6.28318530718"', 'lower="1" upper="-1"',
     "lower=1 must be <= upper=-1"),
    ('effort="150.0"', 'effort="-150.0"', "effort=-150 must be >= 0"),
    ('velocity="3.15"', 'velocity="-3.15"', "velocity=-3.15 must be >= 0"),
])
def test_a_urdf_limit_that_a_dh_spec_refuses_is_refused(tmp_path, capsys, old, new, reason):
    """lower > upper made simulate run with both stops pressing the joint; a negative
    velocity or effort made excite leave its limits and simulate end in 'math domain
    error'. Refused as a DH spec's limits are, naming the joint."""
    from modelgen.cli import main as modelgen_main

    text = (REPO / "modelgen" / "robots" / "ur5.urdf").read_text()
    assert old in text
    f = tmp_path / "arm.urdf"
    f.write_text(text.replace(old, new, 1))
    assert modelgen_main(["generate", str(f), "--tip", "tool0", "--out",
                          str(tmp_path / "arm")]) == 2
    err = capsys.readouterr().err
    assert "joint 'shoulder_pan_joint' <limit>" in err and reason in err, err
    assert not (tmp_path / "arm").exists()


def test_a_urdf_limit_of_zero_is_no_limit(tmp_path):
    """effort="0" velocity="0", which URDF writers put for "not given": no limit (not a
    limit of 0 that every sample leaves)."""
    from forcectrl import load_model
    from modelgen.cli import main as modelgen_main

    text = (REPO / "modelgen" / "robots" / "ur5.urdf").read_text()
    f = tmp_path / "arm.urdf"
    f.write_text(text.replace('effort="150.0"', 'effort="0"', 1).replace(
        'velocity="3.15"', 'velocity="0"', 1))
    assert modelgen_main(["generate", str(f), "--tip", "tool0", "--out",
                          str(tmp_path / "arm")]) == 0
    lim = load_model(tmp_path / "arm").joint_limits["shoulder_pan_joint"]
    assert "effort" not in lim and "velocity" not in lim and lim["lower"] < lim["upper"]


# ------------------------------------------------------ 8. a start outside the stops

def test_a_start_outside_a_joints_stops_is_refused(tmp_path, capsys):
    """smart3 with joint 2 limited to +-0.5 rad, the paper's start at q2 = 0.895: the stop
    threw the arm at t = 0 and the tool never reached the plane. Refused at validation,
    naming the joint and its limits, as a start behind the plane is."""
    from forcectrl.cli.commands import main
    from tests.helpers import smart3_variant

    def limit(doc):
        doc["joints"][1]["limits"] = {"lower": -0.5, "upper": 0.5}

    sc = smart3_variant(tmp_path, "smart3_tight", limit, 1.0)
    out = tmp_path / "out"
    assert main(["simulate", str(sc), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "start: " in err and "j2 at 0.8947" in err and "[-0.5, 0.5]" in err, err
    assert not out.exists()
    # without the stops the start is the user's to choose
    assert main(["simulate", str(sc), "--set", "plant.joint_stops=false", "--out",
                 str(out), "--quiet"]) == 0


def test_joint_stops_on_an_arm_without_limits_is_refused(capsys, tmp_path):
    """plant.joint_stops: true on an arm without position limits did nothing, silently."""
    from forcectrl.cli.commands import main

    out = tmp_path / "out"
    assert main(["simulate", "paper_adaptive", "--set", "plant.joint_stops=true", "--out",
                 str(out)]) == 2
    assert "plant.joint_stops: true, but" in capsys.readouterr().err
    assert not out.exists()


# ----------------------------------------------------------- 9-10. the sensor file

@pytest.fixture()
def sensor_case(smart3_log, tmp_path):
    """A log of smart3 with offsets, and its sensor.yaml from identify."""
    from forcectrl.cli.commands import main
    from forcectrl.identification.excitation import write_csv

    _, ex, tau = smart3_log
    log = tmp_path / "log.csv"
    write_csv(log, ["t", "q1", "q2", "q3", "tau1", "tau2", "tau3"],
              [ex.t, ex.q, tau + np.array([0.3, -0.2, 0.05])])
    assert main(["identify", "smart3", str(log), "--method", "ols", "--out",
                 str(tmp_path / "first"), "--quiet"]) == 0
    return log, tmp_path / "first" / "sensor.yaml"


@pytest.mark.parametrize("extra, named", [(["--delay", "0"], "--delay"),
                                          (["--offsets"], "--offsets/--no-offsets"),
                                          (["--no-offsets"], "--offsets/--no-offsets")])
def test_sensor_beside_a_contradicting_option_is_refused(sensor_case, tmp_path, capsys,
                                                         extra, named):
    """--sensor won silently over --delay 0 and --offsets: refused, naming both."""
    from forcectrl.cli.commands import main

    log, sensor = sensor_case
    capsys.readouterr()
    assert main(["identify", "smart3", str(log), "--sensor", str(sensor), *extra, "--out",
                 str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "the sensor file gives the delay and the offsets" in err and named in err
    assert not (tmp_path / "x").exists()


def test_sensor_yaml_of_another_robot_or_a_missing_joint_is_refused(sensor_case, tmp_path,
                                                                    capsys):
    """robot: was never read, and a joint missing from offsets: became 0."""
    from forcectrl.cli.commands import main

    log, sensor = sensor_case
    text = sensor.read_text()
    for bad, reason in ((text.replace("robot: smart3", "robot: puma560"),
                         "robot: the calibration of 'puma560', not of 'smart3'"),
                        ("\n".join(ln for ln in text.splitlines() if "j3:" not in ln),
                         "offsets: joint 'j3' is missing")):
        f = tmp_path / "bad.yaml"
        f.write_text(bad)
        capsys.readouterr()
        assert main(["identify", "smart3", str(log), "--sensor", str(f), "--out",
                     str(tmp_path / "x")]) == 2
        assert reason in capsys.readouterr().err


def test_report_says_which_offsets_the_sensor_applied(sensor_case, tmp_path):
    from forcectrl.cli.commands import main

    log, sensor = sensor_case
    assert main(["identify", "smart3", str(log), "--sensor", str(sensor), "--method", "ols",
                 "--out", str(tmp_path / "s"), "--quiet"]) == 0
    given = json.loads((tmp_path / "s" / "report.json").read_text())["sensor"]["given"]
    assert given["file"] == str(sensor)
    from forcectrl.identification.sensor import read_sensor

    applied = read_sensor(sensor, ["j1", "j2", "j3"])
    assert [given["offsets"][j] for j in ("j1", "j2", "j3")] == list(applied.offsets)
    assert given["offsets"]["j1"] == pytest.approx(0.3, abs=0.01)  # the log's own offset


# --------------------------------------------------------------- 11. a dropped row

@pytest.mark.parametrize("dropped, rounded", [([5000], False), ([100, 5000, 7000], False),
                                              ([2000, 2001, 4000, 6000, 9000], False),
                                              ([5000], True)])
def test_a_log_with_dropped_rows_is_read(smart3_log, tmp_path, dropped, rounded):
    """A 1-kHz log with one (two, three, five) dropped rows, or stamps rounded to whole ms:
    refused with 'tau is not finite at sample 9999' (the resampling grid ended 1e-14 past
    the last stamp). It is read, resampled, and identifies as the whole log does."""
    from forcectrl.identification.identify import IdentifyOptions, Log, identify

    m, ex, tau = smart3_log
    keep = np.setdiff1d(np.arange(ex.t.size), dropped)
    t = ex.t[keep] * 1.0000001 if not rounded else np.round(ex.t[keep] * 1e3) / 1e3
    log = Log(t, ex.q[keep], tau[keep], None, None, "dropped.csv")
    res = identify(m, log, method="ols", check_realisable=False,
                   options=IdentifyOptions(offsets=False))
    full = identify(m, Log(ex.t, ex.q, tau, None, None, "whole.csv"), method="ols",
                    check_realisable=False, options=IdentifyOptions(offsets=False))
    assert res.clocks[0]["resampled"]
    np.testing.assert_allclose(res.beta, full.beta, rtol=0,
                               atol=1e-3 * np.abs(full.beta).max())


# ------------------------------------------------------------ 12. the old module paths

def test_importing_an_old_path_leaves_the_public_function(tmp_path):
    """``import forcectrl.identify`` made forcectrl.identify the old module for the whole
    process, and forcectrl.identify(...) then raised TypeError. In a fresh process: the
    alias is in sys.modules only, the public name stays the function, and the warning names
    the release that removes the old path."""
    import subprocess
    import sys

    code = ("import warnings, sys\n"
            "warnings.simplefilter('error', DeprecationWarning)\n"
            "import forcectrl\n"
            "f = forcectrl.identify\n"
            "try:\n"
            "    import forcectrl.identify\n"
            "except DeprecationWarning as w:\n"
            "    print('warned:', w)\n"
            "warnings.simplefilter('ignore', DeprecationWarning)\n"
            "import forcectrl.identify\n"
            "from forcectrl.identify import IdentifyOptions\n"
            "assert forcectrl.identify is f and callable(forcectrl.identify)\n"
            "assert sys.modules['forcectrl.identify'] is "
            "sys.modules['forcectrl.identification.identify']\n"
            "print('ok', IdentifyOptions.__name__)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "removed in forcectrl 0.2.0" in out.stdout and "ok IdentifyOptions" in out.stdout


# ------------------------------------------------- 13. overrides keep the file's folder

@pytest.fixture()
def relative_case(tmp_path):
    """A scenario folder holding a copy of smart3's generated model and a scenario naming it
    by a relative path (robot and plant.robot), run from another folder."""
    import shutil

    folder = tmp_path / "study"
    folder.mkdir()
    shutil.copytree(REPO / "generated" / "smart3", folder / "models" / "smart3")
    doc = _doc("paper_adaptive", **{"simulation.duration": 0.2})
    doc["robot"] = "models/smart3"
    doc["plant"] = {"robot": "./models/smart3", "friction_scale": 1.0}
    (folder / "sc.yaml").write_text(yaml.safe_dump(doc))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    return folder / "sc.yaml", elsewhere


def test_overrides_keep_a_relative_robot_path_the_files(relative_case, monkeypatch,
                                                        capsys):
    """With any --set (and in a sweep, and from Python) the relative robot: and
    plant.robot: paths were read from the current folder, and the source became
    '<file> (with overrides)', which is not a file."""
    from forcectrl.cli.commands import main

    sc, elsewhere = relative_case
    monkeypatch.chdir(elsewhere)
    folder = (sc.parent / "models" / "smart3").resolve()
    for s in (load_scenario(sc, {"gamma": 5e-5}), load_scenario(sc).with_overrides(gamma=5e-5),
              load_scenario(sc, {"gamma": 5e-5}).with_overrides(kP=2000)):
        assert Path(s.robot) == folder and Path(s.plant.robot) == folder
        assert s.source == str(sc)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert simulate(sc, gamma=5e-5).metrics["force_min"] is not None
    assert main(["simulate", str(sc), "--set", "gamma=5e-5", "--out", "o", "--quiet"]) == 0
    assert main(["sweep", str(sc), "--vary", "gamma=4e-5,5e-5", "--out", "w",
                 "--quiet"]) == 0
    capsys.readouterr()


def test_an_override_path_is_the_callers(relative_case, monkeypatch):
    """A relative path given as an override is where the caller is (the command line's
    folder), not the file's."""
    import shutil

    sc, elsewhere = relative_case
    shutil.copytree(REPO / "generated" / "smart3", elsewhere / "mine" / "smart3")
    monkeypatch.chdir(elsewhere)
    s = load_scenario(sc, {"plant.robot": "mine/smart3"})
    assert Path(s.plant.robot) == (elsewhere / "mine" / "smart3").resolve()
    assert Path(s.robot) == (sc.parent / "models" / "smart3").resolve()


# ------------------------------------------------------ 14. a sweep of invalid runs

def test_a_sweep_whose_every_run_is_invalid_fails_naming_the_first_reason(tmp_path, capsys):
    """16 invalid runs printed '16 invalid' and a table of None, exit 0; the reason was
    only in results.csv."""
    from forcectrl.cli.commands import main

    out = tmp_path / "w"
    assert main(["sweep", "paper_adaptive", "--vary", "stiffness=-4:-1:4", "--vary",
                 "gamma=1e-5,2e-5,3e-5,4e-5", "--set", "duration=0.1", "--out", str(out),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "every one of the 16 runs is invalid" in err and "environment.stiffness" in err
    assert not out.exists()


def test_a_sweep_with_some_invalid_runs_says_why(tmp_path, capsys):
    from forcectrl.cli.commands import main

    out = tmp_path / "w"
    assert main(["sweep", "paper_adaptive", "--vary", "stiffness=-1,5000", "--set",
                 "duration=0.1", "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "1 of 2 runs are invalid" in err and "environment.stiffness" in err
    assert (out / "results.csv").is_file()


# ---------------------------------------------------- 15. the untold plane is untold

def test_the_estimated_normals_prior_is_not_the_true_normal(tmp_path):
    """controller.normal0 defaulted to environment.normal: a user testing an unknown plane
    started from the answer. By default the prior is the direction opposite the desired
    force (what the controller knows), recorded as such; a tilted plane's true normal is
    not it."""
    tilt = [math.sin(0.2), 0.0, math.cos(0.2)]
    sc = load_scenario("paper_adaptive", {"controller.force_axes": "estimated",
                                          "environment.normal": tilt})
    assert sc.force_axes.normal0 == pytest.approx((0.0, 0.0, 1.0))  # -peak / |peak|
    assert sc.force_axes.normal0_source == "desired force"
    given = load_scenario("paper_adaptive", {"controller.force_axes": "estimated",
                                             "controller.normal0": tilt})
    assert given.force_axes.normal0 == pytest.approx(tilt)
    assert given.force_axes.normal0_source == "given"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = simulate(sc, duration=0.05).metrics
    assert m["force_axes"] == {"mode": "estimated", "normal0": [0.0, 0.0, 1.0],
                               "normal0_source": "desired force"}


def test_a_zero_desired_force_needs_a_prior_normal(tmp_path):
    from forcectrl.closedloop.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r"controller\.normal0: required"):
        load_scenario("paper_adaptive", {"controller.force_axes": "estimated",
                                         "force.peak": [0, 0, 0]})


# ------------------------------------------------ 16. pose's first suggestion is usable

@pytest.fixture(scope="module")
def ur10(tmp_path_factory):
    """The UR10 of example-robot-data, joint-limited (+-pi), as a new user generates it."""
    from forcectrl import load_model
    from modelgen.cli import main as modelgen_main
    from tests.helpers import example_robot_data

    out = tmp_path_factory.mktemp("ur10") / "ur10"
    urdf = example_robot_data("ur_description/urdf/ur10_joint_limited_robot.urdf")
    assert modelgen_main(["generate", str(urdf), "--tip", "tool0", "--out", str(out)]) == 0
    return load_model(out)


def test_pose_puts_no_link_below_a_urdf_arms_base_plane(ur10):
    """The UR10's first suggestion put the elbow below the base plane (z = -0.03 m): the
    solutions with a link below it come after every clear one, and say why."""
    from forcectrl.closedloop.pose import find_poses

    found = find_poses(ur10, [0.6, 0.2, 0.3], [np.pi, 0, 0])
    clear = [f.clear for f in found]
    assert clear[0] and clear == sorted(clear, reverse=True) and not all(clear)
    assert all(np.asarray(ur10.frames(np.array(f.q)))[2:-1, 2].min() >= -1e-3
               for f in found if f.clear)
    assert all("below the base plane" in f.blocked for f in found if not f.clear)


def test_pose_ranks_by_the_margin_kept_along_the_stroke(ur10, capsys):
    """The best solution at the start (margin 1.42 rad) drives its wrist into a stop along
    the stroke; ranked by the margin along the motion, the first keeps inside its limits all
    the way, checked here by following the stroke with the inverse kinematics."""
    from forcectrl.cli.commands import main
    from forcectrl.closedloop.pose import Motion, _ranges, find_poses, inverse_kinematics

    p0, dp = np.array([0.6, 0.2, 0.3]), np.array([-0.9, 0.7, 0.0])
    stroke = Motion(tuple(tuple(p0 + s * dp) for s in np.linspace(0.1, 1.0, 10)))
    alone = find_poses(ur10, p0, [np.pi, 0, 0])
    along = find_poses(ur10, p0, [np.pi, 0, 0], motion=stroke)
    assert alone[0].q != along[0].q
    lo, hi, _ = _ranges(ur10)
    R = rpy_matrix((np.pi, 0, 0))

    def worst(q):
        q, out = np.array(q), np.inf
        for p in np.linspace(0, 1, 41)[1:]:
            q = inverse_kinematics(ur10, p0 + p * dp, q, R, orientation="full")
            out = min(out, float(np.min(np.minimum(q - lo, hi - q))))
        return out

    assert worst(alone[0].q) < 0 < worst(along[0].q)
    assert main(["pose", str(ur10.folder), "--point", *map(str, p0), "--rpy", "pi", "0", "0",
                 "--along", *map(str, dp)]) == 0
    assert f"{along[0].q[0]:8.4f}" in capsys.readouterr().out.splitlines()[2]


def test_a_seedless_start_takes_the_usable_solution(ur10, tmp_path):
    """A scenario without start.seed takes the first usable solution for its stroke and
    plane."""
    doc = _doc("ur5_adaptive", **{"simulation.duration": 0.1})
    doc["robot"] = str(ur10.folder)
    del doc["start"]["seed"]
    doc["start"]["point"], doc["motion"]["displacement"] = [0.6, 0.2, 0.35], [-0.9, 0.7, 0.0]
    doc["start"]["rpy"] = [math.pi, 0, 0]
    doc["environment"]["rest_point"] = [0, 0, 0.3]
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(doc))
    sc = load_scenario(f)
    assert np.asarray(ur10.frames(np.array(sc.q0)))[2:-1, 2].min() >= -1e-3


# ------------------------------------------------------------------ 17. misleading hints

def test_the_friction_mismatch_warning_names_the_cause_given(tmp_path):
    """With plant.friction_scale = 1 and another plant model, the warning said 'bring the
    scale nearer 1' (and read '1/s over,'): it names the plant model as the cause and does
    not advise the scale."""
    from forcectrl.closedloop.stiffness import plant_warnings
    from tests.helpers import smart3_variant

    def steep(doc):
        for j in doc["joints"]:
            j["coulomb_velocity"] = 1e-5

    sc_file = smart3_variant(tmp_path, "smart3_steep", steep, 0.1)
    plant = str(tmp_path / "smart3_steep")
    sc = load_scenario("paper_adaptive", {"plant.robot": plant})
    (w,) = [w for w in plant_warnings(sc) if "friction differs" in w]
    assert "plant.robot" in w and "friction_scale" not in w and "1/s over" not in w, w
    both = load_scenario("paper_adaptive", {"plant.robot": plant, "plant.friction_scale": 2})
    (w,) = [w for w in plant_warnings(both) if "friction differs" in w]
    assert "bring plant.friction_scale nearer 1" in w and "plant.robot" in w
    assert sc_file.is_file()


def test_modelgen_speaks_of_the_chain_only(tmp_path, capsys):
    """The Baxter's left arm: about 50 note lines and near misses about the right arm's
    joints, which are not on the chain. The snapped angles are one line, of the joints and
    links that shape the model."""
    from modelgen.cli import main as modelgen_main
    from tests.helpers import example_robot_data

    urdf = example_robot_data("baxter_description/urdf/baxter.urdf")
    assert modelgen_main(["generate", str(urdf), "--tip", "left_gripper", "--out",
                          str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    notes = [ln for ln in err.splitlines() if ln.strip().startswith(("note:", "warning:"))]
    assert len(notes) <= 6, notes
    assert sum("snapped" in n for n in notes) == 1
    assert not any("right_" in n for n in notes if "snapped" in n or "near miss" in n)


@pytest.mark.slow
def test_the_stick_slip_warning_says_how_far_to_trust_the_run():
    """mu = 10 over a 1e-6 m/s slip: ROS2 gave 13.00-13.33 N at 4-256 substeps against
    CVODES's 13.62 N, and a largest force error 5.1 % off CVODES's (with libmvec's
    rounding); the warning says to trust the force to about 6 % and how to check."""
    from forcectrl.closedloop.stiffness import STICK_SLIP_ERROR, plant_warnings

    sc = load_scenario("paper_adaptive", {"environment.friction": {
        "coefficient": 10, "slip_velocity": 1e-6}})
    (w,) = [w for w in plant_warnings(sc) if "sticks" in w]
    assert "about 6 % (or 1 % of the peak force" in w and "engine='reference'" in w
    with warnings.catch_warnings():  # the bound holds against CVODES, measured here
        warnings.simplefilter("ignore")
        ros2 = simulate(sc, **{"controller.force_axes": "all"}).metrics
        ref = simulate(sc, engine="reference", **{"controller.force_axes": "all"}).metrics
    for k in ("force_rms_error", "force_max_error", "second_tooth_rms_error"):
        bound = max(STICK_SLIP_ERROR * abs(ref[k]), 0.01 * np.linalg.norm(sc.force.peak))
        assert abs(ros2[k] - ref[k]) <= bound, (k, ros2[k], ref[k])
    mild = load_scenario("paper_adaptive", {"environment.friction": {"coefficient": 0.5},
                                            "controller.force_axes": "normal"})
    assert not [w for w in plant_warnings(mild) if "sticks" in w]


def test_simulate_prints_the_recorded_prior(tmp_path, capsys):
    """The run's record of the prior normal is a vector: the CLI's metrics printer ended in
    'unsupported format string passed to list.__format__'."""
    from forcectrl.cli.commands import main

    assert main(["simulate", "paper_adaptive", "--set", "controller.force_axes=estimated",
                 "--set", "duration=0.05", "--out", str(tmp_path / "o"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "force_axes.normal0       [0, 0, 1]" in out and "desired force" in out


def test_analyze_and_paper_take_set(tmp_path, capsys):
    """--set was missing on analyze and paper (issue 38): it edits the scenario as for
    simulate, and its refusal names the field."""
    from forcectrl.cli.commands import main

    assert main(["analyze", "paper_adaptive", "--set", "lambda3=20", "--json",
                 "--no-figure"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["spr"]["spr"] is True  # 0 < lambda3 < lambda2: the corrected (40) holds
    assert main(["paper", "--set", "stiffness=-1", "--out", str(tmp_path / "p")]) == 2
    assert "environment.stiffness" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()
