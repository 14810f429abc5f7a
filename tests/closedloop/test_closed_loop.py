"""Closed-loop runs against the paper's theorems, an independent integrator and each other."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import yaml

from forcectrl import ScenarioError, SimulationError, load_model, load_scenario, simulate
from forcectrl.cli.commands import main
from forcectrl.closedloop.controller import controller_function, initial_state
from forcectrl.closedloop.plant import plant_dynamics
from forcectrl.closedloop.references import linear_motion
from forcectrl.closedloop.scenario import parse_scenario, shipped_scenario_path
from forcectrl.io.outputs import plan_output, write_folder
from tests.helpers import assert_scenario_refused


def _doc(name: str = "paper_known_stiffness") -> dict:
    return yaml.safe_load(shipped_scenario_path(name).read_text())


def _scenario(doc: dict):
    return parse_scenario(yaml.safe_dump(doc), "test.yaml", "test")


@pytest.fixture(scope="module")
def paper():
    return {name: simulate(name) for name in ("paper_known_stiffness", "paper_adaptive")}


def test_free_motion_tracks_position():
    doc = _doc()
    doc["environment"]["rest_point"] = [0, 0, 0.0]  # plane out of reach
    doc["simulation"]["duration"] = 3.0
    r = simulate(_scenario(doc), engine="loop")
    late = r.t >= 1.0
    assert np.abs(r.f).max() == 0
    assert np.linalg.norm(r.p_d - r.p, axis=1)[late].max() < 1e-5


def test_theorem1_known_stiffness_converges():
    """k_hat = k, p_d constant along n, constant f_d: f_n -> f_d,n (Theorem 1)."""
    doc = _doc()
    doc["start"]["point"] = [0.80, -0.125, 0.735]   # 5 mm into the plane: in contact at t = 0
    doc["motion"]["displacement"] = [0.0, 0.1, 0.0]  # tangential only
    doc["force"].update({"teeth": 1, "hold": 30.0})  # rises to -40 N in 1 s, then constant
    doc["controller"]["k_hat"] = 5000
    doc["simulation"]["duration"] = 5.0
    r = simulate(_scenario(doc), engine="loop")
    assert r.metrics["t_contact"] == 0.0
    e = r.f_d[:, 2] - r.f[:, 2]
    assert np.abs(e[r.t >= 2.0]).max() < 0.01
    assert np.abs(r.f_d[r.t >= 1.0, 2] + 40).max() < 1e-12


def test_paper_adaptation_beats_mismatched_known_stiffness(paper):
    known, adaptive = paper["paper_known_stiffness"], paper["paper_adaptive"]
    assert adaptive.metrics["force_rms_error"] < known.metrics["force_rms_error"]
    assert adaptive.metrics["second_tooth_rms_error"] < known.metrics["second_tooth_rms_error"]
    th = adaptive.theta_hat
    assert th[0] == pytest.approx(1e-4) and adaptive.metrics["theta_final"] > 1e-4
    assert th.max() > 2e-4  # moves toward (and past) the true compliance 1/k = 2e-4
    for r in paper.values():
        assert r.metrics["tangential_max_error"] < 1e-4
        assert 2.0 < r.metrics["t_contact"] < 4.0


def test_compiled_equals_python_loop(paper):
    compiled = paper["paper_adaptive"]
    loop = simulate("paper_adaptive", engine="loop")
    assert np.abs(compiled.q - loop.q).max() <= 1e-9
    assert np.abs(compiled.f - loop.f).max() <= 1e-9


@pytest.mark.slow
def test_rk4_against_cvodes():
    """Same controller at each sample; plant integrated by CVODES at tight tolerances."""
    sc = load_scenario("paper_adaptive")
    rk4 = simulate(sc, engine="loop")
    model = load_model(sc.robot)
    terms = model.functions["terms"]
    dyn = plant_dynamics(model)
    z, u, env = ca.SX.sym("z", 6), ca.SX.sym("u", 3), ca.SX.sym("env", 7)
    F = ca.integrator("F", "cvodes", {"x": z, "p": ca.vertcat(u, env), "ode": dyn(z, u, env)},
                      0, sc.Ts, {"abstol": 1e-11, "reltol": 1e-11})
    ctrl = controller_function(model, sc.gains.law)
    envv = np.array(sc.environment.vector())
    zk, xc, t_c = np.array([*sc.q0, 0, 0, 0]), np.array(initial_state(sc.gains)), -1.0
    fk = terms
    worst = 0.0
    for k in range(sc.steps):
        t = k * sc.Ts
        p = np.array(fk(zk[:3], zk[3:])[0]).ravel()
        depth = np.dot(sc.environment.normal, p - np.array(sc.environment.rest_point))
        f = sc.environment.stiffness * min(depth, 0.0) * np.array(sc.environment.normal)
        if t_c < 0 and np.linalg.norm(f) >= sc.contact_threshold:
            t_c = t
        refs = [np.array(v).ravel() for v in linear_motion(t, ca.DM(sc.motion.start),
                                                           ca.DM(sc.motion.displacement),
                                                           sc.motion.duration)]
        frefs = [np.array(v).ravel() for v in sc.force(t, t_c)]
        uk, xn = ctrl(zk[:3], zk[3:], f, *refs, *frefs, np.eye(3), xc, sc.gains.vector(sc.Ts),
                      sc.q0)  # the posture: unused where n = m
        worst = max(worst, float(np.abs(f - rk4.f[k]).max()))
        zk = np.array(F(x0=zk, p=np.concatenate([np.array(uk).ravel(), envv]))["xf"]).ravel()
        xc = np.array(xn).ravel()
    assert worst < 0.5, f"RK4 and CVODES forces differ by {worst:.3g} N"


BAD = [
    (["colour"], "red", "colour", "unknown key"),
    (["controller", "kP"], -1, "controller.kP", "> 0"),
    (["controller", "kD"], 0, "controller.kD", "> 0"),
    (["environment", "stiffness"], 0, "environment.stiffness", "> 0"),
    (["environment", "normal"], [0, 0, 2], "environment.normal", "unit vector"),
    (["controller", "law"], "magic", "controller.law", "must be one of"),
    (["simulation", "Ts"], "fast", "simulation.Ts", "expected a number"),
    (["start", "point"], [3.0, 0.0, 0.8], "start.point", "unreachable"),
    (["motion", "duration"], float("nan"), "motion.duration", "finite"),
]


@pytest.mark.parametrize(("path", "value", "field", "reason"), BAD, ids=[b[2] for b in BAD])
def test_bad_scenario_exit_2(path, value, field, reason, tmp_path, capsys):
    doc = _doc()
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    assert_scenario_refused(doc, field, reason, tmp_path, capsys)


def test_missing_field_and_law_specific_gain(tmp_path):
    doc = _doc()
    del doc["motion"]["duration"]
    with pytest.raises(ScenarioError, match="motion.duration: missing"):
        _scenario(doc)
    doc = _doc()
    del doc["controller"]["k_hat"]
    with pytest.raises(ScenarioError, match="controller.k_hat: required by the known_stiff"):
        _scenario(doc)


def test_diverging_run_is_reported_with_time(tmp_path, capsys):
    doc = _doc()
    doc["simulation"].update({"Ts": 0.05, "duration": 3.0, "substeps": 1})
    with pytest.raises(SimulationError, match=r"diverged at t = \d+\.\d+ s|singular Jacobian"):
        simulate(_scenario(doc), engine="loop")
    f = tmp_path / "div.yaml"
    f.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    write_folder(plan_output(out), lambda tmp: (tmp / "keep.txt").write_text("previous"))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["simulate", str(f), "--out", str(out)]) == 3
    assert "t = " in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # previous run intact


def test_singular_jacobian_bound_names_time_and_q():
    doc = _doc()
    doc["simulation"]["duration"] = 0.5
    sc = _scenario(doc)
    cond0 = float(np.linalg.cond(load_model("smart3").J(sc.q0)))
    with pytest.raises(ScenarioError, match="singular"):
        _scenario({**doc, "controller": {**doc["controller"], "max_condition": cond0 * 0.5}})
    # a bound just above the start value is crossed during the motion
    doc["simulation"]["duration"] = 6.0
    doc["controller"]["max_condition"] = cond0 * 1.0001
    with pytest.raises(SimulationError, match=r"singular Jacobian at t = .* q = \["):
        simulate(_scenario(doc), engine="loop")


def test_simulate_cli_writes_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "paper_adaptive", "--out", str(out)]) == 0
    data = np.load(out / "trajectory.npz")
    for k in ("t", "q", "qd", "p", "p_d", "f", "f_d", "u", "theta_hat", "xi"):
        assert k in data
    assert (out / "figure.png").stat().st_size > 10000
    assert "force_rms_error" in (out / "metrics.json").read_text()
